"""road export / road show command functions."""

from __future__ import annotations

import argparse
import types

import numpy as np
import pytest

from ride_road import Contact, load_road
from ride_sim.cli import road as road_commands
from ride_sim.cli.road import add_road_commands
from ride_sim.core.errors import ConfigError

FAKE_CONTACTS = [Contact("front", 1.25), Contact("rear", -1.25)]     # wheelbase 2.5 m


@pytest.fixture
def fake_model(monkeypatch):
    """A stand-in for the model loader the road commands use."""
    def load_model(name):
        if name != "fake_half_car":
            raise ConfigError(f"unknown model '{name}'")
        return types.SimpleNamespace(contacts=list(FAKE_CONTACTS))

    monkeypatch.setattr(road_commands, "load_model", load_model)
    return "fake_half_car"


def run(argv):
    parser = argparse.ArgumentParser(prog="ride-sim")
    add_road_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_export_writes_t_and_one_column_per_contact(tmp_path, fake_model):
    out = tmp_path / "road.csv"
    assert run(["road", "export", "seed_sine_bump", "--model", fake_model, "--duration", "1",
                "--rate", "1000", "--out", str(out)]) == 0
    header, data = read_csv(out)
    assert header == ["t", "front", "rear"]
    assert data.shape == (1001, 3)
    np.testing.assert_allclose(data[:, 0], np.arange(1001) / 1000.0, atol=1e-12)
    z, _ = load_road("seed_sine_bump").sample(data[:, 0], FAKE_CONTACTS)
    np.testing.assert_allclose(data[:, 1:].T, z, rtol=1e-9, atol=1e-12)
    assert data[:, 1].max() == pytest.approx(0.05, rel=1e-9)
    lag = 125                                                           # 2.5 m / 20 m/s at 1 kHz
    np.testing.assert_allclose(data[lag:, 2], data[:-lag, 1], atol=1e-12)


def test_export_seed_and_speed_options(tmp_path, fake_model):
    a, b, c = (tmp_path / f"{x}.csv" for x in "abc")
    common = ["--model", fake_model, "--duration", "0.5", "--rate", "200"]
    run(["road", "export", "iso8608_B", *common, "--out", str(a)])
    run(["road", "export", "iso8608_B", *common, "--seed", "8", "--out", str(b)])
    run(["road", "export", "seed_sine_bump", *common, "--speed", "10", "--out", str(c)])
    za, zb = read_csv(a)[1], read_csv(b)[1]
    assert not np.allclose(za[:, 1], zb[:, 1])
    zc = read_csv(c)[1]
    assert np.all(zc[:, 1] == 0.0)                     # at 10 m/s the bump (at 10 m) is reached at 1 s


def test_show_writes_a_png(tmp_path, fake_model):
    out = tmp_path / "road.png"
    assert run(["road", "show", "iso8608_C", "--model", fake_model, "--duration", "10", "--rate", "200",
                "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bump = tmp_path / "bump.png"
    assert run(["road", "show", "seed_sine_bump", "--model", fake_model, "--duration", "1", "--rate", "500",
                "--out", str(bump)]) == 0
    assert bump.stat().st_size > 1000


@pytest.mark.parametrize("change, key", [
    ({"--duration": "0"}, "--duration"),
    ({"--rate": "-5"}, "--rate"),
    ({"--out": "/no/such/folder/x.csv"}, "--out"),
    ({"--out": "road.txt"}, "--out"),
    ({"--speed": "-1"}, "speed_m_s"),
])
def test_bad_arguments_raise_config_errors(tmp_path, fake_model, change, key):
    opts = {"--model": fake_model, "--duration": "1", "--rate": "100", "--out": str(tmp_path / "x.csv")}
    opts.update(change)
    argv = ["road", "export", "seed_sine_bump"] + [v for kv in opts.items() for v in kv]
    with pytest.raises(ConfigError) as info:
        run(argv)
    assert info.value.key == key


def test_unknown_road_and_model(tmp_path, fake_model):
    with pytest.raises(ConfigError, match="unknown road"):
        run(["road", "export", "moon_surface", "--model", fake_model, "--duration", "1", "--rate", "10",
             "--out", str(tmp_path / "x.csv")])
    with pytest.raises(ConfigError, match="unknown model"):
        run(["road", "export", "flat", "--model", "tricycle", "--duration", "1", "--rate", "10",
             "--out", str(tmp_path / "x.csv")])


def test_help_texts(capsys):
    for argv in (["road", "--help"], ["road", "export", "--help"], ["road", "show", "--help"]):
        with pytest.raises(SystemExit) as info:
            run(argv)
        assert info.value.code == 0
    text = capsys.readouterr().out
    assert "--model" in text and "--out" in text and "PSD" in text


def test_export_against_the_real_half_car_model(tmp_path):
    from ride_sim.core.model import load_model

    contacts = load_model("half_car").contacts
    out = tmp_path / "half.csv"
    assert run(["road", "export", "seed_sine_bump", "--model", "half_car", "--duration", "1", "--rate", "1000",
                "--out", str(out)]) == 0
    header, data = read_csv(out)
    assert header == ["t", *(c.name for c in contacts)]
    z, _ = load_road("seed_sine_bump").sample(data[:, 0], contacts)
    np.testing.assert_allclose(data[:, 1:].T, z, rtol=1e-9, atol=1e-12)


def test_the_help_states_ride_roads_psd_minimum():
    # the command module does not import ride_road at import time (`--help` answers at once): its copy must agree
    from ride_road.export import MIN_PSD_SAMPLES

    assert road_commands.MIN_PSD_SAMPLES == MIN_PSD_SAMPLES
