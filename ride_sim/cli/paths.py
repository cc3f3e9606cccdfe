"""Output and input paths of the command line, checked up front: one line naming the path.

Every option that writes (``--out``, ``--bag``, ``--log-dir``, ``--plot``, ``--write``) goes
through :func:`output_file` or :func:`output_folder` before any work starts, and every bag read
through :func:`input_path`. The rules, the same for every command:

- a file (``--out FILE``, ``--plot``, ``--write``) goes into a folder that exists: a missing
  folder is refused (a typo must not create a tree); a folder (``--bag``, ``--log-dir``,
  ``analyse --out DIR``) is created with its parents;
- a path component that is a file, a read-only file system, a folder without write permission
  is refused;
- an existing file is not replaced without ``--overwrite``; a folder is not given where a file
  is expected, nor a file where a folder is;
- a file's suffix must be one its writer produces (``.npz``, ``.csv``, ``.png`` ...), so that
  the path printed is the path written;
- every file is written whole or not at all (:func:`ride_sim.core.files.atomic_output`): to a
  hidden temporary name in the same folder, renamed into place once complete. A full disk or any
  failure part way leaves no partial file, and an old file replaced with ``--overwrite`` stays
  intact until then.

Errors are :class:`~ride_sim.core.errors.ConfigError` with ``source="argument"`` and the option as the
key: ``ride-sim: error: argument: --out: ...``.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Iterable

from ride_sim.core.errors import ConfigError


OVERWRITE = "--overwrite"


def _error(option: str, message: str) -> ConfigError:
    return ConfigError(message, source="argument", key=option)


def read_only(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is on a file system mounted read-only."""
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        return False


def _ancestor(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def check_writable_folder(folder: Path, option: str, shown: str) -> None:
    """``folder`` (existing) accepts new files: not read-only, write permission."""
    if read_only(folder):
        raise _error(option, f"cannot write '{shown}': '{folder}' is on a read-only file system")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise _error(option, f"cannot write '{shown}': no write permission in '{folder}'")


def _prepare_parent(path: Path, option: str, shown: str, create: bool = True, must_exist: bool = False) -> None:
    """The folder ``path`` goes in exists (or is created) and is writable."""
    parent = path.parent
    base = _ancestor(parent)
    if not base.is_dir():
        raise _error(option, f"cannot write '{shown}': '{base}' is a file, not a folder")
    if must_exist and base != parent:
        raise _error(option, f"cannot write '{shown}': folder '{parent}' does not exist")
    check_writable_folder(base, option, shown)
    if create and base != parent:
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _error(option, f"cannot create folder '{parent}' ({_reason(exc)})") from None


def _reason(exc: OSError) -> str:
    if exc.errno == errno.EROFS:
        return "read-only file system"
    return exc.strerror or str(exc)


def output_file(path: str | os.PathLike, *, option: str, overwrite: bool = False,
                suffixes: Iterable[str] | None = None, replaceable: bool = False) -> Path:
    """A file the command will write, checked before any work: see the module docstring.

    ``replaceable``: an existing file may be updated without ``--overwrite`` (the caller merges).
    """
    text = os.fspath(path)
    if not text.strip():
        raise _error(option, "empty path")
    out = Path(text).expanduser()
    if suffixes is not None:
        allowed = [s.lower() for s in suffixes]
        if out.suffix.lower() not in allowed:
            raise _error(option, f"expected a {' or '.join(allowed)} file, got '{text}'")
    if os.path.lexists(out):
        if out.is_dir():
            raise _error(option, f"'{text}' is a folder; give a file name")
        if not out.is_file():
            raise _error(option, f"'{text}' exists and is not a regular file")
        if not overwrite and not replaceable:
            raise _error(option, f"'{text}' exists (use {OVERWRITE} to replace it)")
        if read_only(out.parent) or not os.access(out, os.W_OK):
            why = "read-only file system" if read_only(out.parent) else "no write permission"
            raise _error(option, f"cannot write '{text}' ({why})")
    _prepare_parent(out, option, text, create=False, must_exist=True)
    return out


def output_folder(path: str | os.PathLike, *, option: str, create: bool = True) -> Path:
    """A folder the command writes files into (created with its parents): not a file, writable."""
    text = os.fspath(path)
    if not text.strip():
        raise _error(option, "empty path")
    folder = Path(text).expanduser()
    if os.path.lexists(folder):
        if not folder.is_dir():
            raise _error(option, f"'{text}' is a file, not a folder")
        check_writable_folder(folder, option, text)
        return folder
    _prepare_parent(folder, option, text, create=create)
    if create:
        try:
            folder.mkdir(exist_ok=True)
        except OSError as exc:
            raise _error(option, f"cannot create folder '{text}' ({_reason(exc)})") from None
    return folder


def bag_folder(path: str | os.PathLike, *, option: str = "--bag", overwrite: bool = False) -> Path:
    """A bag folder a run will create (not created here): a folder may be replaced only with
    ``--overwrite`` and only when it is a bag (or empty); its parent must be writable."""
    text = os.fspath(path)
    if not text.strip():
        raise _error(option, "empty path")
    bag = Path(text).expanduser()
    if os.path.lexists(bag):
        if not bag.is_dir():
            raise _error(option, f"'{text}' is a file, not a bag folder")
        if not overwrite:
            raise _error(option, f"bag '{text}' exists (use {OVERWRITE} to replace it)")
        if not (bag / "metadata.yaml").exists() and any(bag.iterdir()):
            raise _error(option, f"'{text}' exists and is not a bag: refusing to delete it")
        check_writable_folder(bag.parent if str(bag.parent) else Path("."), option, text)
        return bag
    _prepare_parent(bag, option, text, create=False)
    return bag


def input_path(path: str | os.PathLike, *, option: str, what: str = "bag") -> Path:
    """A file or folder the command reads: it exists and can be read (a folder: listed)."""
    text = os.fspath(path)
    p = Path(text).expanduser()
    if not os.path.lexists(p):
        raise _error(option, f"no such {what} '{text}'")
    if not p.exists():
        raise _error(option, f"'{text}' is a broken symbolic link")
    if p.is_dir():
        try:
            os.listdir(p)
        except OSError as exc:
            raise _error(option, f"cannot read {what} folder '{text}' ({_reason(exc)})") from None
        if not os.access(p, os.R_OK | os.X_OK):
            raise _error(option, f"cannot read {what} folder '{text}' (permission denied)")
    elif p.is_file():
        try:
            with open(p, "rb"):
                pass
        except OSError as exc:
            raise _error(option, f"cannot read {what} '{text}' ({_reason(exc)})") from None
    else:
        raise _error(option, f"'{text}' is not a regular file or folder")
    return p


def write_error(path: str | os.PathLike, exc: OSError) -> ConfigError:
    """An OSError while writing ``path`` as a one-line error naming it."""
    return ConfigError(f"cannot write ({_reason(exc)})", source=os.fspath(path))
