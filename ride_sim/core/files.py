"""Files written whole or not at all (:func:`atomic_output`).

A file is written to a hidden temporary name in the same folder and renamed into place once
complete: a full disk or any failure part way leaves no partial file, and an old file replaced
stays intact until then. Every writer of ride_sim goes through :func:`atomic_output`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` when the block succeeds.

    The rename follows an fsync; when the block raises, the temporary file is removed. The
    temporary name keeps the suffix (``.x.csv.partial-k3j2.csv``), so that writers which choose the
    format by suffix (matplotlib, numpy) write the same format. An existing ``path`` is replaced
    only by the rename, so it is intact until the new file is complete; the new file gets the
    permissions of the file it replaces, or those a new file gets (the umask).

    Args:
        path: the file to write.

    Yields:
        The temporary path to write the whole file to.

    >>> import tempfile; folder = Path(tempfile.mkdtemp())
    >>> with atomic_output(folder / "a.txt") as tmp:
    ...     _ = tmp.write_text("whole")
    >>> (folder / "a.txt").read_text(), sorted(p.name for p in folder.iterdir())
    ('whole', ['a.txt'])
    """
    final = Path(path)
    folder = final.parent
    fd, name = tempfile.mkstemp(
        dir=folder if str(folder) else ".", prefix=f".{final.name}.partial-", suffix=final.suffix
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:  # on disk before the rename: a crash leaves the old file or the new one
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            mode = os.stat(final).st_mode & 0o7777
        except OSError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """``Path(path).write_text(text)``, whole or not at all (:func:`atomic_output`)."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """``Path(path).write_bytes(data)``, whole or not at all (:func:`atomic_output`)."""
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
