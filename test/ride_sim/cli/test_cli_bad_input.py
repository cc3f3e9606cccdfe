"""Every kind of configuration mistake: one line naming file, key and value, exit code 2.

In-process through ride_sim.cli.main (the console script's function), so that each case takes a
fraction of a second; the cases through the installed ``ride-sim`` executable, a read-only mount
and a full tmpfs are in test/system/ride_sim/cli/test_cli_bad_input.py.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from cli_checks import refused
from readonly_fs import read_only_folder
from yaml_inputs import alias_bomb

from ride_sim.app import limits
from ride_sim.cli import main

# issue 13, items 6-8: hostile files, output paths, limits, silent acceptance


@pytest.fixture
def files(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    return tmp_path, a_file


HOSTILE_YAML = {
    "binary": (bytes(range(256)) * 8, "binary data"),
    "latin1": ("bodies:\n  w: {label: Stra\xdfe}\n".encode("latin-1"), "not UTF-8"),
    "brackets": ("[" * 5000 + "]" * 5000, "nested more than 100 levels"),
    "bomb": (alias_bomb(), "alias"),
    "recursive": ("a: &a [1, *a]\n", "refers to the collection"),
    "huge": ("a: " + "x" * (1 << 20) + "\n", "at most"),
}


@pytest.fixture(scope="module")
def warm():
    """Import what the commands import once, so that the timed cases time the refusal only."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(["model", "info", "quarter_car_2dof"])
        main(["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.01"])


@pytest.mark.parametrize("case", sorted(HOSTILE_YAML))
@pytest.mark.parametrize("kind", ["model", "road", "controller", "params"])
def test_hostile_yaml_files_are_one_line_without_expanding_them(capsys, tmp_path, warm, case, kind):
    data, words = HOSTILE_YAML[case]
    path = tmp_path / f"{kind}.yaml"
    (path.write_bytes if isinstance(data, bytes) else path.write_text)(data)
    argv = {"model": ["model", "info", path],
            "road": ["simulate", "-m", "quarter_car_2dof", "-r", path, "--duration", "0.1"],
            "controller": ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "-c", path, "--duration", "0.1"],
            "params": ["run", "--params-file", path, "--bag", tmp_path / "bag"]}[kind]
    # CPU time, not wall time: a busy machine stretches the wall clock, not this process's work.
    # An expanded hostile file would take minutes of CPU; the refusal takes milliseconds.
    started = time.process_time()
    refused(capsys, argv, path, words)
    assert time.process_time() - started < 10.0
    assert not (tmp_path / "bag").exists()


def test_alias_bomb_in_a_set_value(capsys):
    value = "{" + alias_bomb().replace("\n", ", ") + "}"
    refused(capsys, ["model", "info", "quarter_car", "--set", f"parameters.x={value}"], "--set parameters.x", "alias")


def test_unreadable_bag_folder(capsys, tmp_path, monkeypatch):
    import os

    bag = tmp_path / "bag"
    bag.mkdir()
    real = os.listdir

    def deny(p="."):  # root reads any folder, so the denial is simulated
        if os.fspath(p) == str(bag):
            raise PermissionError(13, "Permission denied", str(bag))
        return real(p)

    monkeypatch.setattr(os, "listdir", deny)
    refused(capsys, ["analyse", bag], bag, "Permission denied")
    refused(capsys, ["play", bag], bag, "Permission denied")


def test_bag_folders_that_are_no_bags(capsys, tmp_path):
    odd = tmp_path / "odd"
    (odd / "metadata.yaml").mkdir(parents=True)
    refused(capsys, ["analyse", odd], odd)
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "metadata.yaml").write_bytes(bytes(range(256)) * 4)
    refused(capsys, ["analyse", garbage], garbage)


# -- output paths: a file, a missing folder, a read-only file system -----------------------------

def output_cases(tmp_path, a_file, ro):
    """(argv, path named) for every output option, each pointing at a bad place."""
    sim = ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.1"]
    info = ["model", "info", "half_car"]
    tune = ["tune", "optimise", "-m", "quarter_car_2dof", "--measure", "body.z.vel", "--actuator", "suspension",
            "--realisations", "1", "--duration", "0.5", "--max-evaluations", "1", "--target", "body", "-q"]
    run = ["run", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.1"]
    road = ["road", "export", "flat", "--model", "quarter_car_2dof", "--duration", "1", "--rate", "10"]
    bag = tmp_path / "no_bag"
    bag.mkdir(exist_ok=True)
    cases = []
    for where, name in ((a_file / "x", "file"), (tmp_path / "missing" / "x", "missing"), (ro / "x", "read-only")):
        cases += [
            (sim + ["--out", f"{where}.npz"], f"{where}.npz", name),
            (info + ["--plot", f"{where}.png"], f"{where}.png", name),
            (tune + ["--write", f"{where}.yaml"], f"{where}.yaml", name),
            (road + ["--out", f"{where}.csv"], f"{where}.csv", name),
            (["analyse", bag, "--out", where], where, name),
            (run + ["--bag", where], where, name),
            (run + ["--bag", tmp_path / "b", "--log-dir", where], where, name),
        ]
    return [c for c in cases if not (c[2] == "missing" and c[0][0] in ("run", "analyse"))]  # folders: created


def test_every_output_option_pointing_at_a_bad_place(capsys, files, monkeypatch):
    tmp_path, a_file = files
    with read_only_folder(tmp_path, monkeypatch) as (ro, _real):
        for argv, path, why in output_cases(tmp_path, a_file, ro):
            words = {"file": "is a file, not a folder", "missing": "does not exist",
                     "read-only": "read-only file system"}[why]
            refused(capsys, argv, path, words)
    assert not (tmp_path / "b").exists() and not (tmp_path / "missing").exists()


def test_outputs_of_the_wrong_kind(capsys, files):
    tmp_path, a_file = files
    refused(capsys, ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--out", tmp_path], "--out", "expected a .npz")
    refused(capsys, ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--out", tmp_path / "run"], ".npz")
    refused(capsys, ["model", "info", "half_car", "--plot", tmp_path / "plot"], "--plot", ".png")
    refused(capsys, ["analyse", tmp_path, "--out", a_file], "--out", "is a file, not a folder")
    refused(capsys, ["run", "-m", "quarter_car_2dof", "-r", "flat", "--bag", a_file], "--bag", "is a file")


# -- nothing is overwritten without --overwrite ------------------------------------------------

def test_simulate_and_road_export_do_not_overwrite_without_the_flag(capsys, tmp_path):
    npz = tmp_path / "run.npz"
    sim = ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.1", "--out", npz]
    assert main([str(a) for a in sim]) == 0
    first = npz.read_bytes()
    refused(capsys, sim, npz, "exists (use --overwrite")
    assert npz.read_bytes() == first
    assert main([str(a) for a in sim + ["--duration", "0.2", "--overwrite"]]) == 0
    assert npz.read_bytes() != first

    csv = tmp_path / "road.csv"
    csv.write_text("mine\n")
    road = ["road", "export", "flat", "--model", "quarter_car_2dof", "--duration", "1", "--rate", "10", "--out", csv]
    refused(capsys, road, csv, "--overwrite")
    assert csv.read_text() == "mine\n"
    assert main([str(a) for a in road + ["--overwrite"]]) == 0 and csv.read_text().startswith("t,")


def test_plot_analysis_and_tuned_gains_are_not_overwritten_without_the_flag(capsys, tmp_path):
    import shutil

    from ride_sim.core.config import config_root

    png = tmp_path / "p.png"
    png.write_bytes(b"mine")
    refused(capsys, ["model", "info", "half_car", "--plot", png], png, "--overwrite")
    out = tmp_path / "analysis"
    out.mkdir()
    (out / "analysis.md").write_text("an earlier analysis")
    refused(capsys, ["analyse", tmp_path, "--out", out], out, "holds an analysis already", "--overwrite")
    tuned = tmp_path / "pid_tuned.yaml"
    shutil.copy(config_root() / "controllers" / "pid_tuned.yaml", tuned)
    refused(capsys, ["tune", "optimise", "-m", "quarter_car", "--write", tuned, "--max-evaluations", "1", "-q"],
            tuned, "quarter_car", "--overwrite")
    passive = tmp_path / "passive.yaml"
    passive.write_text("mine\n")
    refused(capsys, ["tune", "passive", "-m", "quarter_car", "--write", passive, "-q"], passive, "--overwrite")
    assert passive.read_text() == "mine\n" and png.read_bytes() == b"mine"


# -- silent acceptance --------------------------------------------------------------------------

@pytest.mark.parametrize("argv, words", [
    (["tune", "zn", "-m", "quarter_car", "--k-min", "10", "--k-max", "1"], ["--k-min 10", "--k-max 1"]),
    (["tune", "optimise", "-m", "quarter_car", "--max-evaluations", "0"], ["--max-evaluations", "0"]),
    (["tune", "optimise", "-m", "quarter_car", "--max-evaluations", "-5"], ["--max-evaluations", "-5"]),
    (["tune", "passive", "-m", "quarter_car", "--max-evaluations", "0"], ["--max-evaluations", "0"]),
    (["tune", "optimise", "-m", "quarter_car", "--fade-in", "-3"], ["--fade-in", "-3"]),
    (["run", "-m", "quarter_car", "-r", "flat", "--bag", "b", "--compare", ","], ["--compare", "','"]),
    (["run", "-m", "quarter_car", "-r", "flat", "--bag", "b", "--compare", ",,"], ["--compare"]),
    (["run", "-m", "quarter_car", "-r", "flat", "--bag", "b", "--compare", "passive,"], ["--compare", "empty"]),
    (["run", "-m", "quarter_car", "-r", "flat", "--bag", "b", "--compare", "lqr,lqr"], ["--compare", "'lqr' twice"]),
    (["play", "nowhere"], ["BAG", "nowhere"]),
])
def test_arguments_that_used_to_run_anyway(capsys, argv, words):
    refused(capsys, argv, *words)


def test_road_csv_with_an_absurd_elevation(capsys, tmp_path):
    csv = tmp_path / "profile.csv"
    csv.write_text("distance_m,elevation_m\n0,0\n1,0.01\n2,1e300\n3,0\n")
    road = tmp_path / "road.yaml"
    road.write_text(f"type: measured\nfile: {csv}\n")
    for argv in (["simulate", "-m", "quarter_car", "-r", road, "--duration", "1"],
                 ["road", "export", road, "--model", "quarter_car", "--duration", "1", "--rate", "10",
                  "--out", tmp_path / "x.csv"],
                 ["run", "-m", "quarter_car", "-r", road, "--duration", "1", "--bag", tmp_path / "bag"]):
        refused(capsys, argv, csv, "line 4", "1e300")
    assert not (tmp_path / "bag").exists() and not (tmp_path / "x.csv").exists()
    csv.write_text("0,0\n1,0.01\n1.0000000001,0\n")
    refused(capsys, ["simulate", "-m", "quarter_car", "-r", road, "--duration", "1"], csv, "line 3", "apart")


@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:invalid value encountered")
def test_simulate_that_goes_non_finite_fails_with_one_line(capsys, tmp_path, warm):
    road = tmp_path / "sine.yaml"
    road.write_text("type: sine\nspeed_m_s: 20\namplitude_m: 1.0e307\nwavelength_m: 10\nstart_m: 0\n")
    out = tmp_path / "x.npz"
    line = refused(capsys, ["simulate", "-m", "quarter_car", "-r", road, "--duration", "0.2", "--out", out],
                   "not finite", "t = ", "nothing written", code=1)
    assert "inf" not in line.split("(first")[0]
    assert not out.exists()


# -- limits before work starts ------------------------------------------------------------------

@pytest.mark.parametrize("argv, words", [
    (["simulate", "--duration", "1e9"], ["--duration 1e+09 s", "--rate 1000 Hz", "memory"]),
    (["simulate", "--rate", "1e7"], ["--rate 1e+07 Hz", "50,000,000 steps", "GB of memory"]),
    (["simulate", "--actuator-delay", "1000000", "-c", "pid_seed"], ["--actuator-delay 1000000", "longer than the run"]),
    (["simulate", "--actuator-delay", "1000000", "-c", "pid_seed", "--duration", "2000"],
     ["--actuator-delay 1000000", "states", "memory"]),
    (["simulate", "--actuator-delay", "5000", "-c", "lqr", "--duration", "20"],
     ["--actuator-delay 5000", "10,014 states", "--allow-large"]),  # two actuators: 14 + 2 x 5000
    (["run", "--duration", "1e9", "--bag", "{tmp}/bag"], ["--bag", "1e+12 steps", "free in"]),
    (["run", "--rate", "1e7", "--bag", "{tmp}/bag"], ["--bag", "50,000,000 steps"]),
    (["run", "--duration", "1e5", "--bag", "{tmp}/bag", "--allow-large"], ["--bag", "100,000,000 steps", "free in"]),
    (["tune", "optimise", "--duration", "1e6", "--realisations", "100"], ["--duration 1e+06 s x --realisations 100"]),
])
def test_unbounded_work_is_refused_before_it_starts(capsys, tmp_path, warm, argv, words):
    head = 2 if argv[0] == "tune" else 1
    base = ["-m", "quarter_car"] + ([] if argv[0] == "tune" else ["-r", "flat"])
    argv = [*argv[:head], *base, *(a.replace("{tmp}", str(tmp_path)) for a in argv[head:])]
    started = time.process_time()  # CPU, as above: the refused work would take hours of it
    refused(capsys, argv, *words)
    assert time.process_time() - started < 20.0
    assert not (tmp_path / "bag").exists()


def test_run_refuses_a_bag_larger_than_the_free_disk(capsys, tmp_path, monkeypatch):
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(limits.shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 10**8, 10**8))
    refused(capsys, ["run", "-m", "quarter_car", "-r", "flat", "--duration", "60", "--bag", tmp_path / "bag"],
            "--bag", "MB free in", str(tmp_path))
    # one 20 s bag (about 23 MB) fits in the 33 MB left above the reserve, two do not
    refused(capsys, ["run", "-m", "quarter_car", "-r", "flat", "--duration", "20", "--bag", tmp_path / "cmp",
                     "--compare", "passive,pid_seed"], "runs before it")


def test_allow_large_lifts_the_budget(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MAX_STEPS", 100)
    sim = ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.5"]
    refused(capsys, sim, "500 steps", "limit of 100 steps", "--allow-large")
    assert main(sim + ["--allow-large"]) == 0

    import ride_sim.app.cosim as cosim

    calls = []

    def fake_run(config, bag, **kwargs):
        calls.append(bag)
        return cosim.RunOutcome(Path(bag), config, {"steps": config.n_steps}, {"/clock": 1}, {"/clock": 1}, tmp_path)

    monkeypatch.setattr(cosim, "run", fake_run)
    run = ["run", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.5", "--bag", str(tmp_path / "bag")]
    refused(capsys, run, "500 steps", "--allow-large")
    assert not calls
    assert main(run + ["--allow-large"]) == 0 and calls == [tmp_path / "bag"]


# ----------------------------------------------------------------------------------------------
# issue 30, item 6: half-written outputs. Every file is written to a temporary name beside it and
# renamed into place when complete (ride_sim.core.files.atomic_output): a full disk leaves the old file
# (replaced with --overwrite) intact and no partial file.

def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def _enospc_after_half(real):
    """A writer that writes part of its file, then fails as a full disk does."""
    import errno
    import os

    def write(*args, **kwargs):
        real(*args, **kwargs)
        target = next(a for a in args if isinstance(a, (str, os.PathLike)))  # Figure.savefig: after self
        with open(target, "r+b") as f:
            f.truncate(max(os.path.getsize(target) // 2, 1))
        raise OSError(errno.ENOSPC, "No space left on device", str(target))
    return write


def test_every_file_writer_failing_part_way_leaves_the_old_file(capsys, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    import ride_road.export as road_export
    from ride_sim.core import engine

    old = b"the old file"
    cases = [
        ("savefig", Figure, "savefig", ["model", "info", "half_car", "--plot", tmp_path / "m.png", "--overwrite"]),
        ("savefig", Figure, "savefig", ["road", "show", "seed_sine_bump", "--model", "quarter_car", "--duration", "3",
                                        "--rate", "100", "--out", tmp_path / "r.png", "--overwrite"]),
        ("savetxt", road_export.np, "savetxt", ["road", "export", "seed_sine_bump", "--model", "quarter_car",
                                                "--duration", "2", "--rate", "100", "--out", tmp_path / "r.csv",
                                                "--overwrite"]),
        ("savez", engine.np, "savez_compressed", ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration",
                                                  "0.1", "--out", tmp_path / "s.npz", "--overwrite"]),
    ]
    for _, owner, attr, argv in cases:
        out = argv[argv.index("--overwrite") - 1]
        out.write_bytes(old)
        with monkeypatch.context() as m:
            m.setattr(owner, attr, _enospc_after_half(getattr(owner, attr)))
            try:
                rc = main([str(a) for a in argv])
            except SystemExit as exc:
                rc = exc.code
        err = capsys.readouterr().err
        assert rc in (1, 2) and "No space left on device" in err and "Traceback" not in err, (argv, err)
        assert out.read_bytes() == old, argv
    assert _names(tmp_path) == ["m.png", "r.csv", "r.png", "s.npz"]  # nothing partial beside them


def test_tuned_passive_parameters_and_the_analysis_are_written_whole(capsys, tmp_path, monkeypatch):
    import errno

    import ride_sim.cli.paths as paths

    real = paths.os.replace

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    passive = tmp_path / "passive.yaml"
    passive.write_text("mine\n")
    monkeypatch.setattr(paths.os, "replace", full)
    try:
        rc = main(["tune", "passive", "-m", "quarter_car", "--write", str(passive), "--overwrite", "-q",
                   "--max-evaluations", "1", "--no-verify"])
    except SystemExit as exc:
        rc = exc.code
    monkeypatch.setattr(paths.os, "replace", real)
    err = capsys.readouterr().err
    assert rc in (1, 2) and "No space left on device" in err, err
    assert passive.read_text() == "mine\n" and _names(tmp_path) == ["passive.yaml"]


# ----------------------------------------------------------------------------------------------
# issue 30, items 7 and 8: messages that mislead and silent acceptance. One line naming the key and
# value, exit 2, nothing written.

@pytest.mark.parametrize("setting, words", [
    ("bodies.body.mass_kg=1e-30", ["bodies.body.mass_kg", "1e-30 kg", "plausible range 0.001-1e+06 kg"]),
    ("links.tyre.stiffness_n_m=1e30", ["links.tyre.stiffness_n_m", "1e+30 N/m", "plausible range 1-1e+10 N/m"]),
    ("bodies.body.mass_kg=0x10", ["--set bodies.body.mass_kg", "'0x10' is not a decimal number", "e.g. 16"]),
    ("bodies.body.mass_kg=010", ["--set bodies.body.mass_kg", "'010'"]),
    ("bodies.body.mass_kg=0b11", ["--set bodies.body.mass_kg", "'0b11'"]),
    ("bodies.body.mass_kg=0o17", ["--set bodies.body.mass_kg", "'0o17'"]),
    ("bodies.body.mass_kg=.inf", ["--set bodies.body.mass_kg", "'.inf'"]),
    ("links.tyre.damping_n_s_m=nan", ["--set links.tyre.damping_n_s_m", "'nan'"]),
    ("bodies.body={mass_kg: 5}", ["--set bodies.body", "lacks group, label", "--set bodies.body.mass_kg="]),
])
def test_set_values_that_used_to_mislead_or_pass(capsys, tmp_path, setting, words):
    out = tmp_path / "x.npz"
    line = refused(capsys, ["simulate", "-m", "quarter_car", "-r", "flat", "--duration", "0.1", "--set", setting,
                            "--out", out], *words)
    assert "unstable" not in line and "unrestrained" not in line
    assert not out.exists()


def test_a_whole_body_given_by_set_is_taken():
    from ride_sim.core.model import load_model

    before = load_model("quarter_car")
    after = load_model("quarter_car", {"bodies.body": {"mass_kg": 300, "label": "b", "group": "vehicle"}})
    lighter = next(b.mass_kg for b in before.bodies if b.name == "body") - 300
    assert after.total_weight_n == pytest.approx(before.total_weight_n - lighter * 9.80665)


@pytest.mark.parametrize("kind", ["model", "road", "controller", "params"])
def test_a_key_given_twice_in_any_file(capsys, tmp_path, kind):
    text = {"model": "name: m\nbodies:\n  b: {mass_kg: 10}\n  b: {mass_kg: 20}\n",
            "road": "type: sine\namplitude_m: 0.01\nwavelength_m: 5\nspeed_m_s: 10\nstart_m: 0\namplitude_m: 0.5\n",
            "controller": "type: skyhook\ndamping_n_s_m: 1000\ndamping_n_s_m: 2000\n",
            "params": "/**:\n  ros__parameters:\n    duration_s: 1.0\n    duration_s: 2.0\n"}[kind]
    line, key, first = {"model": (4, "b", 3), "road": (6, "amplitude_m", 2), "controller": (3, "damping_n_s_m", 2),
                        "params": (4, "duration_s", 3)}[kind]
    path = tmp_path / f"{kind}.yaml"
    path.write_text(text)
    argv = {"model": ["model", "info", path],
            "road": ["simulate", "-m", "quarter_car_2dof", "-r", path, "--duration", "0.1"],
            "controller": ["simulate", "-m", "quarter_car_2dof", "-r", "flat", "-c", path, "--duration", "0.1"],
            "params": ["run", "--params-file", path, "--bag", tmp_path / "bag"]}[kind]
    refused(capsys, argv, path, f"line {line}: key '{key}' given twice (first on line {first}")
    assert not (tmp_path / "bag").exists()


def test_run_without_road_says_which_road_and_model_it_takes(capsys, tmp_path, monkeypatch):
    import ride_sim.app.cosim as cosim

    calls = []

    def fake_run(config, bag, **kwargs):
        calls.append(config)
        return cosim.RunOutcome(Path(bag), config, {"steps": config.n_steps}, {"/clock": 1}, {"/clock": 1}, tmp_path)

    monkeypatch.setattr(cosim, "run", fake_run)
    assert main(["run", "--duration", "0.1", "--bag", str(tmp_path / "bag"), "-q"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[:2] == ["model: quarter_car (default; --model to choose)",
                       "road: seed_sine_bump (default; --road to choose)"]
    assert calls[0].road == "seed_sine_bump"
    assert main(["run", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.1", "--bag", str(tmp_path / "b2"),
                 "-q"]) == 0
    assert "(default;" not in capsys.readouterr().out
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    road: flat\n")
    assert main(["run", "--params-file", str(params), "--duration", "0.1", "--bag", str(tmp_path / "b3"), "-q"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "model: quarter_car (default; --model to choose)"


@pytest.mark.parametrize("args, words", [
    (["--seed", str(2**70)], ["road_seed", str(2**70), "64-bit integer"]),
    (["--seed", "-5"], ["road_seed", "-5"]),
    (["--sensor-seed", str(2**64)], ["sensor_seed", str(2**64)]),
    (["--clock-period", str(2**63)], ["clock_period_steps"]),
])
def test_bad_run_parameters_are_refused_before_any_node_starts(capsys, tmp_path, monkeypatch, args, words):
    import ride_sim.app.cosim as cosim

    def no_nodes(*a, **k):
        raise AssertionError("a node was started")

    monkeypatch.setattr(cosim, "run", no_nodes)
    refused(capsys, ["run", "-m", "quarter_car", "-r", "flat", "--duration", "0.1", "--bag", tmp_path / "bag", *args],
            *words)
    assert not (tmp_path / "bag").exists()


def test_road_show_refuses_a_psd_of_too_few_samples(capsys, tmp_path):
    out = tmp_path / "r.png"
    refused(capsys, ["road", "show", "seed_sine_bump", "--model", "quarter_car", "--duration", "1", "--rate", "1",
                     "--out", out], "2 samples (1 s at 1 Hz)", "at least 256", "--duration", "--rate")
    refused(capsys, ["road", "show", "seed_sine_bump", "--model", "quarter_car", "--duration", "2.54", "--rate", "100",
                     "--out", out], "255 samples")
    assert not out.exists()
    assert main(["road", "show", "seed_sine_bump", "--model", "quarter_car", "--duration", "2.55", "--rate", "100",
                 "--out", str(out)]) == 0 and out.stat().st_size > 0


@pytest.mark.parametrize("controllers, words", [
    ("nosuch", ["unknown controller 'nosuch'", "known: ", "pid_seed", "skyhook"]),
    ("passive,pid_sed", ["unknown controller 'pid_sed'", "did you mean 'pid_seed'?"]),
    ("passive,pid_seed,passive", ["'passive' twice"]),
    ("passive,,lqr", ["empty controller name"]),
    ("skyhook,passive", ["must start with passive"]),
    ("./lqr.yaml", ["unknown controller './lqr.yaml'"]),
])
def test_report_seed_checks_the_controllers_before_creating_its_folder(capsys, tmp_path, controllers, words):
    out = tmp_path / "report"
    refused(capsys, ["report", "seed", "--quick", "--out", out, "--controllers", controllers], "--controllers", *words)
    assert not out.exists()


def test_a_refused_analysis_leaves_no_out_folder(capsys, tmp_path):
    bag = tmp_path / "not_a_bag"
    bag.mkdir()
    refused(capsys, ["analyse", bag, "--out", tmp_path / "analysis"], bag, "not a rosbag2 bag")
    assert not (tmp_path / "analysis").exists()
