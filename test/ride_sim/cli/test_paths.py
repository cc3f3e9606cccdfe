"""ride_sim.cli.paths (output and input paths checked up front) and ride_sim.core.console (fresh lines)."""

from __future__ import annotations

import io
import os

import pytest
from readonly_fs import read_only_folder

from ride_sim.core import console, files
from ride_sim.cli import paths
from ride_sim.core.errors import ConfigError


def message(fn, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as err:
        fn(*args, **kwargs)
    text = str(err.value)
    assert "\n" not in text
    return text


def test_output_file_rules(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert paths.output_file(tmp_path / "x.npz", option="--out", suffixes=(".npz",)) == tmp_path / "x.npz"
    assert "argument: --out: expected a .npz file" in message(paths.output_file, tmp_path / "x", option="--out",
                                                             suffixes=(".npz",))
    assert f"'{a_file}' is a file, not a folder" in message(paths.output_file, a_file / "x.npz", option="--out")
    assert "does not exist" in message(paths.output_file, tmp_path / "missing" / "x.npz", option="--out")
    assert not (tmp_path / "missing").exists()  # a typo creates nothing
    assert "is a folder; give a file name" in message(paths.output_file, tmp_path, option="--out")
    assert "exists (use --overwrite to replace it)" in message(paths.output_file, a_file, option="--out")
    assert paths.output_file(a_file, option="--out", overwrite=True) == a_file
    assert paths.output_file(a_file, option="--write", replaceable=True) == a_file
    assert "empty path" in message(paths.output_file, "", option="--out")


def test_output_folder_and_bag_folder_rules(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    made = paths.output_folder(tmp_path / "new" / "deeper", option="--out")
    assert made.is_dir()  # folders are created with their parents
    assert "is a file, not a folder" in message(paths.output_folder, a_file, option="--log-dir")
    assert f"'{a_file}' is a file" in message(paths.output_folder, a_file / "logs", option="--log-dir")
    not_made = paths.output_folder(tmp_path / "later", option="--log-dir", create=False)
    assert not not_made.exists()

    assert paths.bag_folder(tmp_path / "x" / "bag", option="--bag") == tmp_path / "x" / "bag"
    assert not (tmp_path / "x").exists()  # the run creates it
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    assert "exists (use --overwrite" in message(paths.bag_folder, bag)
    assert paths.bag_folder(bag, overwrite=True) == bag
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert "is not a bag: refusing to delete it" in message(paths.bag_folder, other, overwrite=True)
    assert "is a file, not a bag folder" in message(paths.bag_folder, a_file, overwrite=True)


def test_read_only_file_system(tmp_path, monkeypatch):
    with read_only_folder(tmp_path, monkeypatch) as (ro, _real):
        for fn, target in ((paths.output_file, ro / "x.npz"), (paths.output_folder, ro / "dir"),
                           (paths.bag_folder, ro / "sub" / "bag")):
            text = message(fn, target, option="--out")
            assert "read-only file system" in text and str(ro) in text


def test_input_path(tmp_path, monkeypatch):
    assert "no such bag" in message(paths.input_path, tmp_path / "none", option="BAG")
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "gone")
    assert "broken symbolic link" in message(paths.input_path, link, option="BAG")
    folder = tmp_path / "bag"
    folder.mkdir()
    assert paths.input_path(folder, option="BAG") == folder
    real = os.listdir

    def deny(p="."):
        if os.fspath(p) == str(folder):
            raise PermissionError(13, "Permission denied", str(folder))
        return real(p)

    monkeypatch.setattr(os, "listdir", deny)
    assert f"cannot read bag folder '{folder}' (Permission denied)" in message(paths.input_path, folder, option="BAG")


def test_error_after_progress_starts_on_a_fresh_line():
    err = io.StringIO()
    console.progress("  1.00 / 30 s simulated", err)
    console.progress("  2.00 / 30 s simulated", err)
    console.error("run: the plant node stopped", err)
    assert err.getvalue() == "\r  1.00 / 30 s simulated\r  2.00 / 30 s simulated\nride-sim: error: run: the plant node stopped\n"
    console.error("again", err)  # no progress line open: no empty line
    assert err.getvalue().endswith("stopped\nride-sim: error: again\n")


def test_a_line_on_another_stream_also_ends_the_progress_line():
    err, out = io.StringIO(), io.StringIO()
    console.progress("  5 / 30 s", err)
    console.warning("the controller node died", out)
    assert err.getvalue() == "\r  5 / 30 s\n" and out.getvalue() == "ride-sim: warning: the controller node died\n"


# -- atomic_output: whole files or none ------------------------------------------------------

def test_atomic_output_renames_a_complete_file_into_place(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    os.chmod(target, 0o640)
    with files.atomic_output(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".csv" and tmp != target
        tmp.write_text("new\n")
        assert target.read_text() == "old\n"  # untouched until the block ends
    assert target.read_text() == "new\n" and sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    assert os.stat(target).st_mode & 0o777 == 0o640  # the replaced file's permissions
    fresh = files.write_text_atomic(tmp_path / "fresh.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(fresh).st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_atomic_output_that_fails_leaves_the_old_file_and_no_partial_one(tmp_path):
    import errno

    target = tmp_path / "out.png"
    target.write_bytes(b"old")
    with pytest.raises(OSError) as err:
        with files.atomic_output(target) as tmp:
            tmp.write_bytes(b"half of it")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert err.value.errno == errno.ENOSPC
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    with pytest.raises(OSError):
        with files.atomic_output(tmp_path / "new.png") as tmp:
            raise OSError(errno.EIO, "I/O error")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
