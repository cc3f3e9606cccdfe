"""Measured profiles from CSV: parsing, errors naming the line, interpolation and the ends."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from ride_road import Contact, build_road, load_road
from ride_road.measured import read_profile_csv
from ride_sim.core.errors import ConfigError


def write(tmp_path, text, name="road.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_header_comments_blank_lines_and_extra_columns(tmp_path):
    path = write(tmp_path, "# profilometer run 3\n\nlane, elevation_m, distance_m\n"
                           "1, 0.001, 0.0   # start\n1, -0.002, 0.5\n\n1, 0.004, 1.5\n")
    d, z = read_profile_csv(path)
    np.testing.assert_array_equal(d, [0.0, 0.5, 1.5])
    np.testing.assert_array_equal(z, [0.001, -0.002, 0.004])
    d2, z2 = read_profile_csv(write(tmp_path, "0,0.001\n0.5,-0.002\n1.5,0.004\n", "plain.csv"))
    np.testing.assert_array_equal(d2, d) and np.testing.assert_array_equal(z2, z)


@pytest.mark.parametrize("text, line, words", [
    ("distance_m,elevation_m\n0,0\n1,0.01\n2,abc\n", 4, "elevation 'abc' is not a number"),
    ("0,0\n1,0.01,7\n", 2, "expected 2 values, got 3"),
    ("# c\n0,0\n1,0.01\n\n# c\n3.4,0\n3.2,0.0\n", 7, "distance 3.2 is not greater than the previous 3.4"),
    ("0,0\n1,0.01\n1,0.02\n", 3, "distance 1 is not greater than the previous 1"),
    ("0,0\n1,nan\n", 2, "elevation nan is not finite"),
    ("0,0\ninf,0.1\n", 2, "distance inf is not finite"),
    ("distance,height\n0,0\n", 1, "header must name distance_m and elevation_m"),
    ("0,0\n,0.1\n", 2, "distance '' is not a number"),
])
def test_bad_files_name_the_file_and_line(tmp_path, text, line, words):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        read_profile_csv(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {line}: "), message
    assert words in message


def test_too_few_points(tmp_path):
    with pytest.raises(ConfigError, match="at least two"):
        read_profile_csv(write(tmp_path, "distance_m,elevation_m\n0,0\n"))


def test_build_errors_from_a_description_name_the_csv_line(tmp_path):
    write(tmp_path, "0,0\n1,0.01\n0.5,0\n")
    (tmp_path / "r.yaml").write_text("type: measured\nfile: road.csv\n")
    with pytest.raises(ConfigError, match=r"road\.csv: line 3: distance 0\.5 is not greater than the previous 1"):
        load_road(tmp_path / "r.yaml")


def test_linear_interpolation_slope_and_ends(tmp_path):
    write(tmp_path, "distance_m,elevation_m\n2,0.01\n3,0.03\n5,-0.01\n")
    yaml = tmp_path / "r.yaml"
    yaml.write_text("type: measured\nfile: road.csv\nspeed_m_s: 2.0\n")
    road = load_road(yaml)
    t = np.array([0.0, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0])          # d = 0, 2, 2.5, 3, 4, 5, 6
    z, zdot = road.sample(t, [Contact("w")])
    np.testing.assert_allclose(z[0], [0.01, 0.01, 0.02, 0.03, 0.01, -0.01, -0.01], atol=1e-15)
    # slope ahead at the points: 0.02/m, 0.02, -0.02, -0.02, 0 beyond; times V = 2 m/s
    np.testing.assert_allclose(zdot[0], [0.0, 0.04, 0.04, -0.04, -0.04, 0.0, 0.0], atol=1e-15)
    zero = build_road({"type": "measured", "file": str(tmp_path / "road.csv"), "beyond_ends": "zero",
                       "distance_offset_m": 1.0, "speed_m_s": 1.0})
    z, _ = zero.sample(np.array([0.0, 0.99, 1.0, 4.0, 4.01]), [Contact("w")])   # file distance = d + 1
    np.testing.assert_allclose(z[0], [0.0, 0.0, 0.01, -0.01, 0.0], atol=1e-15)


def test_rate_at_samples_on_the_points_is_the_slope_ahead(tmp_path):
    # 1 kHz at 20 m/s lands (up to rounding) on every 0.1 m point: no random left/right pick
    d = np.arange(0, 51) * 0.1
    z = 0.01 * np.sin(d)
    write(tmp_path, "\n".join(f"{a:.1f},{b:.17g}" for a, b in zip(d, z)))
    road = build_road({"type": "measured", "file": str(tmp_path / "road.csv"), "speed_m_s": 20.0})
    t = np.arange(0, 250) / 1000.0
    _, zdot = road.sample(t, [Contact("w")])
    k = np.floor(np.arange(250) * 0.02 / 0.1 + 1e-9).astype(int)
    ahead = (z[k + 1] - z[k]) / (d[k + 1] - d[k]) * 20.0
    np.testing.assert_allclose(zdot[0], ahead, rtol=1e-9)


def test_relative_path_sha256_and_spec_round_trip(tmp_path):
    sub = tmp_path / "roads"
    sub.mkdir()
    csv = write(sub, "0,0\n10,0.05\n")
    (sub / "r.yaml").write_text("type: measured\nfile: road.csv\n")
    road = load_road(sub / "r.yaml")
    spec = road.spec
    assert spec["file"] == str(csv.resolve())
    assert spec["sha256"] == hashlib.sha256(csv.read_bytes()).hexdigest()
    again = build_road(spec)                            # from anywhere: absolute path, checked data
    t = np.linspace(0, 1, 11)
    assert np.array_equal(again.sample(t, [Contact("w")])[0], road.sample(t, [Contact("w")])[0])
    csv.write_text("0,0\n10,0.06\n")
    with pytest.raises(ConfigError) as info:
        build_road(spec, source="run.yaml")
    assert info.value.key == "sha256"


def test_missing_file_and_bad_keys(tmp_path):
    with pytest.raises(ConfigError) as info:
        build_road({"type": "measured", "file": str(tmp_path / "nope.csv")}, source="x.yaml")
    assert info.value.key == "file" and "nope.csv" in str(info.value)
    write(tmp_path, "0,0\n1,0\n")
    with pytest.raises(ConfigError) as info:
        build_road({"type": "measured", "file": str(tmp_path / "road.csv"), "beyond_ends": "wrap"})
    assert info.value.key == "beyond_ends"


def test_shipped_example_loads_next_to_its_csv():
    road = load_road("measured_example")
    assert road.spec["file"].endswith("config/roads/measured_example.csv")
    z, _ = road.sample(np.linspace(0, 5, 501), [Contact("w")])
    assert z[0, 0] == 0.0 and 0.005 < np.abs(z).max() < 0.05
