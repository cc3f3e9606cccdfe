"""ISO 8608 random roads against closed forms: ensemble PSD, variance, the noise convention.

The references are computed here from the standard's formulas (standards.md), not taken from
the code: Gd(n) = Gd(n0) (n / n0)^-2 with n0 = 0.1 cycles/m and the class geometric means
16e-6 * 4^i m^3; the band variance Gd(n0) n0^2 (1 / n_lo - 1 / n_hi); the filtered noise's own
PSD Gd(n0) n0^2 / (n00^2 + n^2) and variance pi n0^2 Gd(n0) / (2 n00).

PSD estimate: Welch (Hann, 50 % overlap) of each realisation over distance, averaged over the
ensemble. Two segment lengths: 100 m (resolution 0.01 cycles/m) below 0.5 cycles/m, where the
spectrum is steep and needs the resolution, and 20 m (0.05 cycles/m, five times the averages)
above, where resolution is not needed and scatter would dominate. Sub-bands checked:

- harmonic vs ISO, 0.05-2.5 cycles/m: the Hann window's main lobe is +-2 bins (+-0.02 cycles/m
  at 100 m) and smooths the steep n^-2 spectrum: the window-convolved expectation of the
  estimate (integral of Gd(nu) |W(n - nu)|^2, computed numerically while writing this test)
  lies 13 % above Gd at 0.03, 4.3 % at 0.05, 1.6 % at 0.08 and 1.0 % at 0.1 cycles/m. So the
  check starts at 0.05 (4 bins above the band edge 0.011) and ends at 2.5, 6 bins (of 0.05)
  below the upper edge 2.83 where the spectrum drops to 0.
- filtered noise vs ISO, 0.1-2.5 cycles/m: its PSD is ISO times n^2 / (n00^2 + n^2), 1.2 % low
  at 0.1 and 4.6 % low at 0.05, so ISO is matched only well above n00 = 0.011.
- filtered noise vs its own closed form, 0.05-2.5 cycles/m (the same resolution limit).
Samples: harmonic every 0.1 m (its spectrum ends at 2.83 < Nyquist 5: no aliasing); filtered
noise every 0.02 m (its n^-2 tail folds back from above Nyquist 25 cycles/m: +0.5 % at 2.5).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.signal import welch

from ride_road import Contact, build_road
from ride_sim.core.errors import ConfigError

CLASSES = "ABCDEFGH"
N0 = 0.1
SPEED = 20.0
RECORD_M = 700.0          # below the harmonic road's repetition length 1 / dn = 709 m
REALISATIONS = {"harmonic": 64, "filtered_noise": 192}
STEP_M = {"harmonic": 0.1, "filtered_noise": 0.02}
N00 = 0.011
N_LO, N_HI = 0.011, 2.83


def gd_mean(cls: str) -> float:
    return 16e-6 * 4.0 ** CLASSES.index(cls)


def iso_psd(n, gd0):
    return gd0 * (n / N0) ** -2.0


def filtered_psd(n, gd0):
    return gd0 * N0 ** 2 / (N00 ** 2 + n ** 2)


@functools.cache
def ensemble(generator: str, cls: str):
    """Elevation of an ensemble along RECORD_M of track, shape (realisations, points)."""
    road = build_road({"type": "iso8608", "generator": generator, "class": cls, "speed_m_s": SPEED})
    dx = STEP_M[generator]
    d = np.arange(round(RECORD_M / dx)) * dx
    # a seed range of its own per class and generator: every case is an independent ensemble
    seed = 10_000 * (1 + CLASSES.index(cls)) + (0 if generator == "harmonic" else 5_000)
    z, _ = road.sample_batch(d / SPEED, [Contact("wheel")], REALISATIONS[generator], seed=seed)
    return z[:, 0, :], dx


@functools.cache
def ensemble_psd(generator: str, cls: str):
    """(n, G) merged from a 100 m Welch below 0.5 cycles/m and a 20 m Welch above."""
    z, dx = ensemble(generator, cls)
    parts = []
    # above 0.5 cycles/m 64 realisations of 20 m segments (64 x 69 averages) are plenty
    for seg_m, lo, hi, records in ((100.0, 0.0, 0.5, z), (20.0, 0.5, np.inf, z[:64])):
        n, g = welch(records, fs=1.0 / dx, window="hann", nperseg=round(seg_m / dx), axis=-1)
        g = g.mean(axis=0)
        keep = (n >= lo) & (n < hi) & (n > 0)
        parts.append((n[keep], g[keep]))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def relative_errors(generator, cls, reference, lo, hi):
    n, g = ensemble_psd(generator, cls)
    band = (n >= lo) & (n <= hi)
    return n[band], g[band] / reference(n[band], gd_mean(cls)) - 1.0


@pytest.mark.parametrize("cls", list(CLASSES))
def test_harmonic_psd_matches_iso(cls):
    n, err = relative_errors("harmonic", cls, iso_psd, 0.05, 2.5)
    assert n.size > 80
    worst = np.argmax(np.abs(err))
    assert abs(err[worst]) < 0.10, f"class {cls}: {err[worst]:+.1%} at n = {n[worst]:.3f} cycles/m"


# The filtered noise of a class is the same noise scaled by sqrt(Gd(n0)): seed for seed, class X is
# 2^(i - i_C) times class C, to rounding (test_a_filtered_noise_class_is_class_c_scaled_exactly). Its
# spectrum and variance are checked on one ensemble, class C's (192 x 700 m at 0.02 m: the costly
# part of this file), and every class is checked to be that ensemble's exact multiple.
FILTERED_CLASS = "C"
#: the tests of that ensemble run on one pytest-xdist worker, which builds it once (functools.cache)
on_the_ensembles_worker = pytest.mark.xdist_group("iso8608_filtered_noise_ensemble")


@pytest.mark.parametrize("cls", list(CLASSES))
def test_a_filtered_noise_class_is_class_c_scaled_exactly(cls):
    def sample(c):
        road = build_road({"type": "iso8608", "generator": "filtered_noise", "class": c, "speed_m_s": SPEED})
        d = np.arange(round(50.0 / STEP_M["filtered_noise"])) * STEP_M["filtered_noise"]
        return road.sample_batch(d / SPEED, [Contact("wheel")], 4, seed=77)

    (z, zd), (zc, zcd) = sample(cls), sample(FILTERED_CLASS)
    scale = math.sqrt(gd_mean(cls) / gd_mean(FILTERED_CLASS))  # a power of 2: exact in binary
    assert np.std(zc) > 1e-4  # a real road, not zeros
    np.testing.assert_allclose(z, scale * zc, rtol=1e-12, atol=0)
    np.testing.assert_allclose(zd, scale * zcd, rtol=1e-12, atol=0)


@on_the_ensembles_worker
def test_filtered_noise_psd_matches_iso_above_its_cutoff():
    cls = FILTERED_CLASS
    n, err = relative_errors("filtered_noise", cls, iso_psd, 0.1, 2.5)
    worst = np.argmax(np.abs(err))
    assert abs(err[worst]) < 0.10, f"class {cls}: {err[worst]:+.1%} at n = {n[worst]:.3f} cycles/m"


@on_the_ensembles_worker
def test_filtered_noise_psd_matches_its_first_order_closed_form():
    cls = FILTERED_CLASS
    n, err = relative_errors("filtered_noise", cls, filtered_psd, 0.05, 2.5)
    worst = np.argmax(np.abs(err))
    assert abs(err[worst]) < 0.10, f"class {cls}: {err[worst]:+.1%} at n = {n[worst]:.3f} cycles/m"


@on_the_ensembles_worker
def test_filtered_noise_level_is_not_doubled():
    """The w(t) = eps / sqrt(dt) convention doubles the PSD; the band-mean ratio must be 1."""
    _n, err = relative_errors("filtered_noise", FILTERED_CLASS, iso_psd, 0.1, 2.5)
    ratio = float(np.mean(err + 1.0))
    assert abs(ratio - 1.0) < 0.03, ratio


@pytest.mark.parametrize("cls", list(CLASSES))
def test_harmonic_variance_is_the_band_integral(cls):
    z, _ = ensemble("harmonic", cls)
    expected = gd_mean(cls) * N0 ** 2 * (1.0 / N_LO - 1.0 / N_HI)
    assert np.mean(z ** 2) == pytest.approx(expected, rel=0.02)


def test_class_c_sigma_is_the_standards_15_2_mm():
    z, _ = ensemble("harmonic", "C")
    assert math.sqrt(np.mean(z ** 2)) == pytest.approx(15.2e-3, rel=0.01)


@on_the_ensembles_worker
def test_filtered_noise_variance_is_its_closed_form():
    cls = FILTERED_CLASS
    z, _ = ensemble("filtered_noise", cls)
    expected = math.pi * N0 ** 2 * gd_mean(cls) / (2.0 * N00)
    # 192 records of 700 m, correlation length 1 / (2 pi n00) = 14.5 m: relative s.e. about 1.5 %
    assert np.mean(z ** 2) == pytest.approx(expected, rel=0.06)


def test_class_c_filtered_sigma_is_19_1_mm():
    road = build_road({"type": "iso8608", "generator": "filtered_noise", "class": "C"})
    assert math.sqrt(road.variance_m2) == pytest.approx(19.1e-3, rel=0.005)


def test_explicit_intensity_and_waviness():
    gd0, w = 1e-4, 2.5
    road = build_road({"type": "iso8608", "gd_n0_m3": gd0, "waviness": w})
    # midpoint rule over 2000 bins: a fraction of a per cent low for this steep spectrum
    n_lo, n_hi = N_LO, N_HI
    exact = gd0 * N0 ** w * (n_lo ** (1 - w) - n_hi ** (1 - w)) / (w - 1)
    assert road.variance_m2 == pytest.approx(exact, rel=0.01)
    assert "class" not in road.spec and road.spec["gd_n0_m3"] == gd0


def test_harmonic_repetition_length_is_one_over_dn():
    road = build_road({"type": "iso8608", "class": "C", "harmonics": 200, "band_cycles_m": [0.05, 2.05],
                       "speed_m_s": 10.0})
    repeat = 200 / 2.0          # 1 / dn with dn = 2.0 / 200 and n_i = n_lo + (i + 1/2) dn
    assert road.repetition_length_m == pytest.approx(repeat)
    # n_i / dn = 5.5 + i: one repetition shifts every phase by 2 pi * 5.5, i.e. flips the sign
    t = np.linspace(0.0, 3.0, 301)
    z0, _ = road.sample(t, [Contact("c")])
    z1, _ = road.sample(t + repeat / 10.0, [Contact("c")])
    np.testing.assert_allclose(z1, -z0, atol=1e-12)


def test_same_seed_same_road_other_seed_other_road():
    t = np.linspace(0, 5, 501)
    c = [Contact("c")]
    for generator in ("harmonic", "filtered_noise"):
        spec = {"type": "iso8608", "class": "D", "generator": generator, "seed": 5}
        a = build_road(spec).sample(t, c)[0]
        assert np.array_equal(a, build_road(spec).sample(t, c)[0])
        assert np.array_equal(a, build_road({**spec, "seed": 9}, seed=5).sample(t, c)[0])
        assert not np.allclose(a, build_road(spec, seed=6).sample(t, c)[0])


@pytest.mark.parametrize("generator", ["harmonic", "filtered_noise"])
def test_batch_realisation_i_is_the_road_of_seed_plus_i(generator):
    spec = {"type": "iso8608", "class": "C", "generator": generator, "lateral": "independent"}
    contacts = [Contact("fl", 1.0, 0.75), Contact("rr", -1.5, -0.75)]
    t = np.linspace(0.0, 4.0, 401)
    z, zdot = build_road(spec).sample_batch(t, contacts, 3, seed=40)
    assert z.shape == zdot.shape == (3, 2, 401)
    for i in range(3):
        zi, zdi = build_road(spec, seed=40 + i).sample(t, contacts)
        np.testing.assert_allclose(z[i], zi, rtol=0, atol=1e-13)
        np.testing.assert_allclose(zdot[i], zdi, rtol=0, atol=1e-11)


@pytest.mark.parametrize("generator", ["harmonic", "filtered_noise"])
def test_lateral_identical_and_independent(generator):
    left, right = Contact("fl", 1.0, 0.75), Contact("fr", 1.0, -0.75)
    t = np.linspace(0.0, 4.0, 401)
    same = build_road({"type": "iso8608", "class": "C", "generator": generator})
    z, _ = same.sample(t, [left, right])
    assert np.array_equal(z[0], z[1])
    indep = build_road({"type": "iso8608", "class": "C", "generator": generator, "lateral": "independent"})
    z, _ = indep.sample(t, [left, right])
    assert abs(np.corrcoef(z[0], z[1])[0, 1]) < 0.9
    # a track belongs to its lateral position, whatever other contacts are sampled with it
    alone, _ = indep.sample(t, [right])
    assert np.array_equal(alone[0], z[1])


def test_filtered_noise_grid_is_independent_of_request_order():
    spec = {"type": "iso8608", "class": "C", "generator": "filtered_noise"}
    c = [Contact("c")]
    t = np.linspace(-1.0, 30.0, 3101)   # negative distances too (behind the lead contact)
    whole, _ = build_road(spec).sample(t, c)
    road = build_road(spec)
    late, _ = road.sample(t[2000:], c)   # far ahead first, then backwards and the start
    early, _ = road.sample(t[:2000], c)
    assert np.array_equal(np.concatenate([early, late], axis=1), whole)


def test_filtered_noise_slope_is_the_interpolant_slope():
    road = build_road({"type": "iso8608", "class": "C", "generator": "filtered_noise", "speed_m_s": 10.0})
    dx = 0.01
    t = (np.arange(200) * dx + 0.3 * dx) / 10.0            # inside grid cells
    z, zdot = road.sample(t, [Contact("c")])
    nodes = np.arange(201) * dx / 10.0
    zn, _ = road.sample(nodes, [Contact("c")])
    expected_slope = np.diff(zn[0]) / dx
    np.testing.assert_allclose(zdot[0], expected_slope * 10.0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(z[0], zn[0, :-1] + 0.3 * np.diff(zn[0]), rtol=0, atol=1e-15)


def test_fade_in_starts_from_zero_and_keeps_rate_consistent():
    road = build_road({"type": "iso8608", "class": "C", "fade_in_m": 5.0})
    t = np.linspace(0.0, 1.0, 20001)
    z, zdot = road.sample(t, [Contact("c")])
    assert z[0, 0] == 0.0 and zdot[0, 0] == 0.0
    fd = np.gradient(z[0], t)
    np.testing.assert_allclose(zdot[0, 1:-1], fd[1:-1], atol=2e-3 * np.abs(zdot).max())


@pytest.mark.parametrize("spec, key, words", [
    ({"class": "J"}, "class", "'J'"),
    ({"class": "c"}, "class", "'c'"),
    ({}, "class", "gd_n0_m3"),
    ({"class": "C", "gd_n0_m3": 600e-6}, "gd_n0_m3", "outside class C"),
    ({"gd_n0_m3": -1e-6}, "gd_n0_m3", "> 0"),
    ({"class": "C", "generator": "filtered_noise", "waviness": 2.5}, "waviness", "w = 2"),
    ({"class": "C", "generator": "filtered_noise", "harmonics": 100}, "harmonics", "harmonic"),
    ({"class": "C", "generator": "kalman"}, "generator", "kalman"),
    ({"class": "C", "band_cycles_m": [2.0, 1.0]}, "band_cycles_m", "n_low < n_high"),
    ({"class": "C", "harmonics": 0}, "harmonics", ">= 1"),
    ({"class": "C", "lateral": "mirrored"}, "lateral", "mirrored"),
    ({"class": "C", "seed": -3}, "seed", ">= 0"),
    ({"class": "C", "roughness": 3}, "roughness", "unknown key"),
])
def test_bad_descriptions_name_key_and_value(spec, key, words):
    with pytest.raises(ConfigError) as info:
        build_road({"type": "iso8608", **spec}, source="roads/bad.yaml")
    assert info.value.key == key
    assert info.value.source == "roads/bad.yaml"
    assert words in str(info.value)


def test_filtered_noise_rate_on_grid_nodes_is_the_slope_ahead():
    # 1 kHz at 20 m/s puts every sample (up to rounding of V t) on a 0.01 m grid node
    road = build_road({"type": "iso8608", "class": "C", "generator": "filtered_noise"})
    t = np.arange(2000) / 1000.0
    z, zdot = road.sample(t, [Contact("c")])
    z_next, _ = road.sample(t + 0.01 / 20.0, [Contact("c")])       # the node 0.01 m ahead
    np.testing.assert_allclose(zdot[0], (z_next[0] - z[0]) / 0.01 * 20.0, rtol=1e-6, atol=1e-9)
