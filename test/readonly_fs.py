"""A read-only folder for the tests of output paths.

Where the test may mount (root in a sandbox), a real read-only bind mount of a fresh folder:
writes fail with EROFS as on any read-only file system, and a child process sees it too. Where
it may not, ``ride_sim.cli.paths.read_only`` is made to say so for that folder (in this process
only: ``real`` is False, and subprocess tests skip).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from pathlib import Path


@contextlib.contextmanager
def read_only_folder(base: Path, monkeypatch):
    folder = base / "read_only"
    folder.mkdir()
    mounted = False
    mount = shutil.which("mount")
    if mount and os.geteuid() == 0:
        proc = subprocess.run([mount, "--bind", "-o", "ro", str(folder), str(folder)], capture_output=True, timeout=10)
        if proc.returncode == 0:
            probe = folder / ".probe"
            try:
                probe.write_text("x")
            except OSError:
                mounted = True  # the write failed: a real read-only file system
            else:  # a bind mount that is not read-only (old kernels): undo it
                probe.unlink()
                subprocess.run(["umount", str(folder)], capture_output=True, timeout=10)
    if not mounted:
        import ride_sim.cli.paths as paths

        real = paths.read_only
        inside = str(folder.resolve())
        monkeypatch.setattr(paths, "read_only", lambda p: str(Path(p).resolve()).startswith(inside) or real(p))
    try:
        yield folder, mounted
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], capture_output=True, timeout=10)
