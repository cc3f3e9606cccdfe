"""ride_sim.core.files' atomic output on a disk that really fills up: a 4 MiB tmpfs
(``small_disk``, root only; the injected failures: test/ride_sim/cli/test_paths.py)."""

from __future__ import annotations

import pytest

from ride_sim.core import files


def test_atomic_output_on_a_disk_that_really_fills_up(small_disk):
    target = small_disk / "big.bin"
    target.write_bytes(b"old")
    with pytest.raises(OSError) as err:
        files.write_bytes_atomic(target, bytes(8 * 1024 * 1024))  # 8 MiB on a 4 MiB tmpfs
    assert err.value.errno == 28  # ENOSPC
    assert target.read_bytes() == b"old" and sorted(p.name for p in small_disk.iterdir()) == ["big.bin"]
