"""ISO 2631-1 weightings: analog definition, discrete SOS and FFT implementations.

Reference values are computed here independently of the module: from the normalised factors as
printed in standards.md, from the full rational polynomials in s (numpy.polyval), and from real
magnitude formulas; the only number taken from outside is Wd(10 Hz) = 0.2017 (standards.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_sim.core import iso2631
from ride_sim.core.iso2631 import (
    WEIGHTINGS,
    analog_response,
    auto_method,
    discrete_response,
    sos_coefficients,
    weight,
)
from ride_sim.core.errors import ConfigError

INF = math.inf
Q = 1.0 / math.sqrt(2.0)

# Annex A as printed in standards.md: f1 f2 f3 f4 Q4 f5 Q5 f6 Q6 (None for "-").
TABLE = {
    "Wk": (0.4, 100, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wd": (0.4, 100, 2, 2, 0.63, INF, None, INF, None),
    "Wf": (0.08, 0.63, INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80),
    "Wc": (0.4, 100, 8, 8, 0.63, INF, None, INF, None),
    "We": (0.4, 100, 1, 1, 0.63, INF, None, INF, None),
    "Wj": (0.4, 100, INF, INF, None, 3.75, 0.91, 5.32, 0.91),
}
FREQS = np.array([0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 16.0, 31.5, 63.0, 80.0, 250.0])


def literal(name: str, f: np.ndarray) -> np.ndarray:
    """H = Hh Hl Ht Hs written exactly as the normalised factors (f > 0 only)."""
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = TABLE[name]
    s = 2j * np.pi * f
    w = lambda fi: 2 * np.pi * fi
    hh = 1 / (1 + w(f1) / (Q * s) + (w(f1) / s) ** 2)
    hl = 1 / (1 + s / (Q * w(f2)) + (s / w(f2)) ** 2)
    if math.isinf(f4):
        ht = 1.0
    else:
        num = 1.0 if math.isinf(f3) else 1 + s / w(f3)
        ht = num / (1 + s / (q4 * w(f4)) + (s / w(f4)) ** 2)
    if math.isinf(f5):
        hs = 1.0
    else:
        hs = (w(f5) / w(f6)) ** 2 * (1 + s / (q5 * w(f5)) + (s / w(f5)) ** 2) / (
            1 + s / (q6 * w(f6)) + (s / w(f6)) ** 2)
    return hh * hl * ht * hs


def full_polynomial(name: str, f: np.ndarray) -> np.ndarray:
    """The whole weighting as one rational function N(s)/D(s), evaluated with numpy.polyval."""
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = TABLE[name]
    w = lambda fi: 2 * np.pi * fi
    # Hh = (s/w1)^2 / ((s/w1)^2 + s/(Q w1) + 1), Hl = 1 / ((s/w2)^2 + s/(Q w2) + 1)
    num = np.polymul([1 / w(f1) ** 2, 0, 0], [1.0])
    den = np.polymul([1 / w(f1) ** 2, 1 / (Q * w(f1)), 1], [1 / w(f2) ** 2, 1 / (Q * w(f2)), 1])
    if not math.isinf(f4):
        num = np.polymul(num, [1.0] if math.isinf(f3) else [1 / w(f3), 1])
        den = np.polymul(den, [1 / w(f4) ** 2, 1 / (q4 * w(f4)), 1])
    if not math.isinf(f5):
        num = np.polymul(num, np.multiply((w(f5) / w(f6)) ** 2, [1 / w(f5) ** 2, 1 / (q5 * w(f5)), 1]))
        den = np.polymul(den, [1 / w(f6) ** 2, 1 / (q6 * w(f6)), 1])
    s = 2j * np.pi * f
    return np.polyval(num, s) / np.polyval(den, s)


def magnitude(name: str, f: float) -> float:
    """|H| from real arithmetic: |1 - r^2 + j r/Q| products, r = f/f_i."""
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = TABLE[name]

    def quad(r, q):  # |1 + j r/q - r^2|
        return math.hypot(1 - r * r, r / q)

    mag = 1 / quad(f1 / f, Q)  # |Hh| = 1/|1 + w1/(Q s) + (w1/s)^2|, with r = f1/f
    mag /= quad(f / f2, Q)
    if not math.isinf(f4):
        mag *= (1.0 if math.isinf(f3) else math.hypot(1, f / f3)) / quad(f / f4, q4)
    if not math.isinf(f5):
        mag *= (f5 / f6) ** 2 * quad(f / f5, q5) / quad(f / f6, q6)
    return mag


# --------------------------------------------------------------------------- analog


def test_table_matches_standards_md():
    for name, row in TABLE.items():
        w = WEIGHTINGS[name]
        got = (w.f1_hz, w.f2_hz, w.f3_hz, w.f4_hz, w.q4, w.f5_hz, w.q5, w.f6_hz, w.q6)
        assert got == row, name
        assert w.q1 == w.q2 == pytest.approx(Q)


@pytest.mark.parametrize("name", sorted(TABLE))
def test_analog_matches_literal_and_polynomial_forms(name):
    h = analog_response(name, FREQS)
    np.testing.assert_allclose(h, literal(name, FREQS), rtol=1e-12, atol=0)
    np.testing.assert_allclose(h, full_polynomial(name, FREQS), rtol=1e-9, atol=0)
    for f, hf in zip(FREQS, h):
        assert abs(hf) == pytest.approx(magnitude(name, f), rel=1e-12)


def test_anchor_values():
    # standards.md: the analog definition and ISO 8041-1 give Wd(10 Hz) = 0.2017 (not 0.212).
    assert abs(analog_response("Wd", 10.0)) == pytest.approx(0.2017, abs=5e-5)
    # Independent real-arithmetic values, written out: Wk at 1 Hz.
    r1, r2, r4, r5, r6 = 0.4 / 1, 1 / 100, 1 / 12.5, 1 / 2.37, 1 / 3.35
    hh = 1 / math.sqrt((1 - r1**2) ** 2 + 2 * r1**2)
    hl = 1 / math.sqrt((1 - r2**2) ** 2 + 2 * r2**2)
    ht = math.sqrt(1 + r4**2) / math.sqrt((1 - r4**2) ** 2 + (r4 / 0.63) ** 2)
    hs = (2.37 / 3.35) ** 2 * math.sqrt((1 - r5**2) ** 2 + (r5 / 0.91) ** 2) / math.sqrt(
        (1 - r6**2) ** 2 + (r6 / 0.91) ** 2)
    assert abs(analog_response("Wk", 1.0)) == pytest.approx(hh * hl * ht * hs, rel=1e-12)


def test_analog_limits_and_symmetry():
    for name in TABLE:
        assert analog_response(name, 0.0) == 0  # the band-limiting high-pass has a double zero
        f = np.array([0.3, 3.0, 30.0])
        np.testing.assert_allclose(analog_response(name, -f), np.conj(analog_response(name, f)))
    # Wk far above 12.5 Hz and below 100 Hz falls like 1/f (the Ht integrator, Hs at 1)
    ratio = abs(analog_response("Wk", 40.0)) / abs(analog_response("Wk", 20.0))
    assert 0.45 < ratio < 0.55
    assert analog_response("Wk", np.ones((2, 3))).shape == (2, 3)


def test_analog_rejects_bad_input():
    with pytest.raises(ConfigError, match="unknown weighting"):
        analog_response("Wz", 1.0)
    with pytest.raises(ConfigError, match="finite"):
        analog_response("Wk", [1.0, np.inf])


# --------------------------------------------------------------------------- discrete


def steady_state_gain(y: np.ndarray, f: np.ndarray, fs: float, t_from: float) -> np.ndarray:
    """Complex gain of each row of y (response to sin(2 pi f t)) by least squares after t_from."""
    t = np.arange(y.shape[-1]) / fs
    keep = t >= t_from
    gains = []
    for row, fi in zip(y, f):
        basis = np.stack([np.sin(2 * np.pi * fi * t[keep]), np.cos(2 * np.pi * fi * t[keep])], 1)
        (a, b), *_ = np.linalg.lstsq(basis, row[keep], rcond=None)
        gains.append(a + 1j * b)  # a sin + b cos = Im((a + j b) e^{j w t})
    return np.array(gains)


SINE_FREQS = np.array([0.5, 0.8, 1.0, 2.0, 4.0, 6.3, 8.0, 12.5, 16.0, 25.0, 31.5, 50.0, 63.0,
                       80.0])
# Stated accuracy of the SOS design (complex relative error over 0.5-80 Hz) per sampling rate.
SOS_TOL = {500: 1e-2, 1000: 1e-3, 2000: 3e-4, 5000: 1e-4}


@pytest.mark.parametrize("fs", sorted(SOS_TOL))
@pytest.mark.parametrize("name", ["Wk", "Wd", "Wc", "We", "Wj"])
def test_sos_sine_response_matches_analog(name, fs):
    t = np.arange(int(12.0 * fs)) / fs
    x = np.sin(2 * np.pi * SINE_FREQS[:, None] * t)
    y = weight(x, fs, name, method="sos")
    gain = steady_state_gain(y, SINE_FREQS, fs, t_from=8.0)  # Hh transient ~ exp(-1.78 t)
    error = np.abs(gain / analog_response(name, SINE_FREQS) - 1)
    assert error.max() < SOS_TOL[fs], (name, fs, error.max())


@pytest.mark.parametrize("fs", [500, 5000])
def test_sos_motion_sickness_weighting(fs):
    f = np.array([0.1, 0.16, 0.25, 0.4, 0.5])
    t = np.arange(int(80.0 * fs)) / fs
    y = weight(np.sin(2 * np.pi * f[:, None] * t), fs, "Wf", method="sos")
    gain = steady_state_gain(y, f, fs, t_from=50.0)  # slowest pole decays as exp(-0.355 t)
    np.testing.assert_allclose(gain, analog_response("Wf", f), rtol=1e-4)


@pytest.mark.parametrize("fs", [200, 1000])
def test_fft_circular_is_exact_for_whole_periods(fs):
    t = np.arange(int(10 * fs)) / fs  # 10 s holds whole periods of every frequency below
    f = np.array([0.5, 1.0, 4.0, 31.5, 63.0, 80.0])
    x = 0.7 * np.sin(2 * np.pi * f[:, None] * t + 0.3)
    y = weight(x, fs, "Wk", method="fft", fft_pad_s=0.0)
    h = analog_response("Wk", f)[:, None]
    expected = 0.7 * np.abs(h) * np.sin(2 * np.pi * f[:, None] * t + 0.3 + np.angle(h))
    np.testing.assert_allclose(y, expected, atol=1e-9)


def half_sine_bump(fs: float, duration_s: float, start_s: float, length_s: float) -> np.ndarray:
    t = np.arange(int(duration_s * fs)) / fs
    inside = (t >= start_s) & (t < start_s + length_s)
    return np.where(inside, np.sin(np.pi * (t - start_s) / length_s) ** 2, 0.0)


def test_fft_padding_prevents_wrap_and_matches_sos():
    fs = 5000.0
    x = half_sine_bump(fs, 12.0, start_s=10.0, length_s=0.2)  # the bump near the end
    padded = weight(x, fs, "Wk", method="fft")
    circular = weight(x, fs, "Wk", method="fft", fft_pad_s=0.0)
    causal = weight(x, fs, "Wk", method="sos")
    before = slice(0, int(9.9 * fs))
    peak = np.abs(causal).max()
    assert np.abs(padded[before]).max() < 1e-6 * peak  # nothing arrives before the bump
    assert np.abs(circular[before]).max() > 1e-3 * peak  # the ringing tail wrapped round
    assert np.sqrt(np.mean((padded - causal) ** 2)) < 2e-4 * np.sqrt(np.mean(causal**2))


@pytest.mark.parametrize("method", ["sos", "fft"])
def test_weighting_along_last_axis(method):
    rng = np.random.default_rng(3)
    x = rng.standard_normal((2, 3, 4000))
    y = weight(x, 1000.0, "Wk", method=method)
    assert y.shape == x.shape
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(y[i, j], weight(x[i, j], 1000.0, "Wk", method=method),
                                       rtol=1e-12, atol=1e-14)


def test_weighting_is_linear_and_none_is_a_copy():
    rng = np.random.default_rng(4)
    x1, x2 = rng.standard_normal((2, 3000))
    for method in ("sos", "fft"):
        np.testing.assert_allclose(weight(2 * x1 - 3 * x2, 1000, "Wd", method),
                                   2 * weight(x1, 1000, "Wd", method)
                                   - 3 * weight(x2, 1000, "Wd", method), atol=1e-12)
    y = weight(x1, 1000, None)
    np.testing.assert_array_equal(y, x1)
    assert y is not x1


def test_auto_choice():
    assert auto_method("Wk", 1000) == "sos"
    assert auto_method("Wk", 500) == "sos"
    assert auto_method("Wk", 200) == "fft"  # sos error at 80 Hz would be ~50 %
    assert auto_method("Wj", 500) == "fft"  # cannot follow the flat Wj up to Nyquist
    assert auto_method("Wk", 100) == "fft"  # 80 Hz is above Nyquist
    for fs in (500, 1000, 2000, 5000):
        assert iso2631.sos_error("Wk", fs) <= iso2631.SOS_TOLERANCE
    x = np.random.default_rng(5).standard_normal(2000)
    np.testing.assert_array_equal(weight(x, 200, "Wk"), weight(x, 200, "Wk", method="fft"))
    np.testing.assert_array_equal(weight(x, 1000, "Wk"), weight(x, 1000, "Wk", method="sos"))


def test_plain_bilinear_pitfall_as_measured_in_standards_md():
    """The comparison design reproduces the errors standards.md reports for a bilinear IIR."""
    def rel_mag(fs, f):
        h = discrete_response("Wk", fs, np.array([f]), method="sos", design="bilinear")[0]
        return abs(h) / abs(analog_response("Wk", f)) - 1

    assert rel_mag(200, 31.5) == pytest.approx(-0.087, abs=0.0005)
    assert rel_mag(200, 63.0) == pytest.approx(-0.49, abs=0.005)
    assert rel_mag(1000, 31.5) == pytest.approx(-0.0034, abs=0.00005)
    assert rel_mag(1000, 63.0) == pytest.approx(-0.017, abs=0.0005)


def test_sos_is_stable_and_second_order():
    for name in TABLE:
        for fs in (500, 1000, 2000, 5000):
            sos = sos_coefficients(name, fs)
            assert sos.ndim == 2 and sos.shape[1] == 6
            np.testing.assert_allclose(sos[:, 3], 1.0)
            poles = np.concatenate([np.roots(sec[3:]) for sec in sos])
            assert np.abs(poles).max() < 1.0
            # the double zero at DC survives: a constant input is removed
            y = weight(np.full(int(30 * fs), 9.81), fs, name, method="sos")
            tail = y[-int(fs):]
            assert np.abs(tail).max() < 1e-3 * 9.81, name


def test_weight_rejects_bad_input():
    with pytest.raises(ConfigError, match="method"):
        weight(np.zeros(10), 1000, "Wk", method="filtfilt")
    with pytest.raises(ConfigError, match="sampling rate"):
        weight(np.zeros(10), 0.0)
    with pytest.raises(ConfigError, match="NaN"):
        weight(np.array([0.0, np.nan]), 1000)
    with pytest.raises(ConfigError, match="samples"):
        weight(np.zeros(0), 1000)
    with pytest.raises(ConfigError, match="unknown weighting"):
        weight(np.zeros(10), 1000, "wk")
    with pytest.raises(ConfigError, match="fft_pad_s"):
        weight(np.zeros(10), 1000, "Wk", method="fft", fft_pad_s=-1)


@pytest.mark.parametrize("fs", [50.0, 300.0, 10_000.0, 48_000.0])
def test_design_is_robust_outside_the_usual_rates(fs):
    """Poles crowd towards z = 1 at high rates; low rates put 80 Hz near or above Nyquist."""
    for name in TABLE:
        sos = sos_coefficients(name, fs)
        poles = np.concatenate([np.roots(sec[3:]) for sec in sos])
        assert np.abs(poles).max() < 1.0
        method = auto_method(name, fs)
        if fs >= 10_000:
            assert method == "sos"
            assert iso2631.sos_error(name, fs) < 1e-4
        if fs <= 300 and name != "Wf":
            assert method == "fft"
        y = weight(np.random.default_rng(0).standard_normal(round(fs)), fs, name)
        assert np.all(np.isfinite(y))
