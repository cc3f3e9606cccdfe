"""ISO 2631-1 clause 6 metrics, comfort labels, transient measures and the segment report.

Closed forms are evaluated on unweighted signals (weighting=None) so that they hold exactly:
a sine with whole periods in a window has mean sin^2 = 1/2 and mean sin^4 = 3/8 over the samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import optimize

from ride_sim.analysis import (
    COMFORT_BANDS,
    HEALTH_FACTORS,
    REPORT_KEYS,
    acceleration_psd,
    additional_methods_advised,
    analog_response,
    comfort_reaction,
    crest_factor,
    max_overshoot,
    mtvv,
    mtvv_ratio,
    peak_abs,
    rms,
    running_rms,
    segment_report,
    settling_time,
    vdv,
    vdv_ratio,
    vibration_total_value,
    weight,
    weighted_rms,
)
from ride_sim.core.errors import ConfigError

FS = 1000.0


def sine_burst(amplitude, f_hz, start_s, length_s, total_s, fs=FS):
    """A sin(2 pi f (t - start)) for start <= t < start + length, zero elsewhere."""
    n = round(total_s * fs)
    k = np.arange(n)
    k0, k1 = round(start_s * fs), round((start_s + length_s) * fs)
    x = np.zeros(n)
    x[k0:k1] = amplitude * np.sin(2 * np.pi * f_hz * (k[k0:k1] - k0) / fs)
    return x


# --------------------------------------------------------------------------- closed forms


def test_pure_sine_weighted_rms_is_amplitude_times_gain_over_root_two():
    t = np.arange(round(20 * FS)) / FS  # whole periods of every frequency
    for f in (0.5, 1.0, 4.0, 8.0, 16.0, 31.5, 63.0, 80.0):
        x = 1.7 * np.sin(2 * np.pi * f * t)
        expected = 1.7 * abs(analog_response("Wk", f)) / math.sqrt(2)
        # the FFT method with no padding is the periodic steady state: exact
        assert weighted_rms(weight(x, FS, "Wk", "fft", fft_pad_s=0.0), FS,
                            weighting=None) == pytest.approx(expected, rel=1e-9)
        # the causal IIR on the last 10 s (start transient gone): within its 0.1 % accuracy
        tail = weight(x, FS, "Wk", "sos")[len(t) // 2:]
        assert rms(tail) == pytest.approx(expected, rel=1e-3)


def test_sine_burst_in_silence():
    a, f, tb, total = 2.0, 5.0, 3.0, 12.0
    x = sine_burst(a, f, start_s=2.0, length_s=tb, total_s=total)
    assert rms(x) == pytest.approx(a / math.sqrt(2) * math.sqrt(tb / total), rel=1e-12)
    assert vdv(x, FS, weighting=None) == pytest.approx((3 / 8 * a**4 * tb) ** 0.25, rel=1e-12)
    assert mtvv(x, FS, weighting=None) == pytest.approx(a / math.sqrt(2), rel=1e-12)
    assert peak_abs(x) == pytest.approx(a, rel=1e-12)  # 200 samples per period hit the crest
    assert crest_factor(x, FS, weighting=None) == pytest.approx(
        math.sqrt(2) * math.sqrt(total / tb), rel=1e-12)
    # ratios: MTVV/a_w = sqrt(T/Tb) = 2 > 1.5; VDV/(a_w T^1/4) = (3/8)^1/4 sqrt 2 (T/Tb)^1/4
    r_mtvv = mtvv_ratio(x, FS, weighting=None)
    r_vdv = vdv_ratio(x, FS, weighting=None)
    assert r_mtvv == pytest.approx(2.0, rel=1e-12)
    assert r_vdv == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2) * 4**0.25, rel=1e-12)
    assert r_vdv < 1.75
    assert additional_methods_advised(r_mtvv, r_vdv)


def test_running_rms_ramps_in_and_out_linearly_in_energy():
    a = 2.0
    x = sine_burst(a, 5.0, start_s=2.0, length_s=3.0, total_s=12.0)
    rr = running_rms(x, FS, weighting=None)
    assert rr.shape == x.shape
    assert np.all(rr[:2000] == 0.0)  # silence before the burst
    # window ending at sample 2499 holds samples 2000..2499 of the burst: 2.5 periods
    assert rr[2499] == pytest.approx(a / math.sqrt(2) * math.sqrt(0.5), rel=1e-12)
    np.testing.assert_allclose(rr[2999:5000], a / math.sqrt(2), rtol=1e-12)
    assert rr[5499] == pytest.approx(a / math.sqrt(2) * math.sqrt(0.5), rel=1e-9)
    assert rr[6000:].max() < 1e-6  # rounding of the running sum only


def test_running_rms_against_direct_windows():
    rng = np.random.default_rng(7)
    x = rng.standard_normal(5000)
    rr = running_rms(x, FS, tau_s=0.25, weighting=None)
    for n in (0, 100, 249, 250, 1234, 4999):
        window = x[max(0, n - 249):n + 1]
        assert rr[n] == pytest.approx(math.sqrt(np.sum(window**2) / 250), rel=1e-9)


def test_short_burst_mtvv():
    a, tb = 1.5, 0.4  # shorter than the 1 s integration: the window holds the whole burst
    x = sine_burst(a, 5.0, start_s=1.0, length_s=tb, total_s=4.0)
    assert mtvv(x, FS, weighting=None) == pytest.approx(a / math.sqrt(2) * math.sqrt(tb), rel=1e-12)


def test_continuous_sine_ratios():
    x = sine_burst(1.0, 4.0, 0.0, 10.0, 10.0)
    assert mtvv_ratio(x, FS, weighting=None) == pytest.approx(1.0, rel=1e-12)
    assert vdv_ratio(x, FS, weighting=None) == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2),
                                                              rel=1e-12)
    assert not additional_methods_advised(1.0, 1.1)
    assert additional_methods_advised(1.0, 1.76)


def test_metrics_default_to_wk():
    x = sine_burst(1.0, 4.0, 0.0, 20.0, 20.0)
    aw = weight(x, FS, "Wk")
    assert weighted_rms(x, FS) == rms(aw)
    assert vdv(x, FS) == vdv(aw, FS, weighting=None)
    assert mtvv(x, FS) == mtvv(aw, FS, weighting=None)
    assert crest_factor(x, FS) == crest_factor(aw, FS, weighting=None)


def test_metrics_along_last_axis():
    rng = np.random.default_rng(11)
    x = rng.standard_normal((2, 3, 3000))
    for fn in (lambda s: rms(s), lambda s: peak_abs(s), lambda s: weighted_rms(s, FS),
               lambda s: vdv(s, FS), lambda s: mtvv(s, FS), lambda s: crest_factor(s, FS),
               lambda s: max_overshoot(s)):
        batch = fn(x)
        assert batch.shape == (2, 3)
        for i in range(2):
            for j in range(3):
                assert batch[i, j] == pytest.approx(float(fn(x[i, j])), rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.integers(1, 400),
              elements=st.floats(-50, 50, allow_nan=False, allow_infinity=False)),
       st.floats(0.1, 10))
def test_power_mean_bounds(x, scale):
    """rms T^1/4 <= VDV <= peak T^1/4, MTVV^2 >= a^2 N / (N + M - 1), all scale with |c|."""
    fs = 100.0
    n = x.shape[-1]
    duration = n / fs
    a_rms, a_vdv = rms(x), vdv(x, fs, weighting=None)
    assert a_vdv >= a_rms * duration**0.25 * (1 - 1e-9) - 1e-12
    assert a_vdv <= peak_abs(x) * duration**0.25 * (1 + 1e-9) + 1e-12
    m = 100
    assert mtvv(x, fs, weighting=None) ** 2 >= a_rms**2 * n / (n + m - 1) * (1 - 1e-9) - 1e-12
    assert vdv(scale * x, fs, weighting=None) == pytest.approx(scale * a_vdv, rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------- Parseval


def test_parseval_ensemble_white_noise():
    """a_w^2 = integral |H|^2 S df with S = 2 sigma^2 / fs for white noise (one-sided).

    8 records of 120 s: one record's a_w scatters by about 1.1 % (measured over the 8), so their
    mean-square average by about 0.4 %; the tolerance (1.5 %) is about four times that.
    """
    sigma = 0.8
    x = np.random.default_rng(2024).normal(0.0, sigma, (8, round(120 * FS)))
    a_w = np.sqrt(np.mean(weighted_rms(x, FS) ** 2))
    f = np.linspace(0.0, FS / 2, 500_001)
    integrand = np.abs(analog_response("Wk", f)) ** 2 * 2 * sigma**2 / FS
    expected = math.sqrt(np.sum((integrand[1:] + integrand[:-1]) / 2) * (f[1] - f[0]))
    assert a_w == pytest.approx(expected, rel=0.015)


def test_parseval_one_realisation_periodogram():
    """Time-domain a_w equals sqrt(sum |H(f_k)|^2 |X_k|^2) over the record's own spectrum."""
    x = np.random.default_rng(99).standard_normal(round(60 * FS))
    n = x.size
    spectrum = np.abs(np.fft.rfft(x)) ** 2 * np.abs(analog_response("Wk", np.fft.rfftfreq(n, 1 / FS))) ** 2
    one_sided = np.full(spectrum.size, 2.0)
    one_sided[0] = 1.0
    one_sided[-1] = 1.0  # n even: the Nyquist bin appears once
    expected = math.sqrt(np.sum(one_sided * spectrum) / n**2)
    # differences: the record's ends (circular vs at rest) and the 0.04 % IIR error
    assert weighted_rms(x, FS, method="fft") == pytest.approx(expected, rel=1e-3)
    assert weighted_rms(x, FS, method="sos") == pytest.approx(expected, rel=1e-3)


# --------------------------------------------------------------------------- labels, totals


@pytest.mark.parametrize("a_w, label", [
    (0.0, "not uncomfortable"),
    (0.3149, "not uncomfortable"),
    (0.315, "a little uncomfortable"),
    (0.4999, "a little uncomfortable"),
    (0.5, "a little uncomfortable / fairly uncomfortable"),
    (0.6299, "a little uncomfortable / fairly uncomfortable"),
    (0.63, "fairly uncomfortable"),
    (0.8, "fairly uncomfortable / uncomfortable"),
    (1.0, "uncomfortable"),
    (1.25, "uncomfortable / very uncomfortable"),
    (1.6, "very uncomfortable"),
    (2.0, "very uncomfortable / extremely uncomfortable"),
    (2.4999, "very uncomfortable / extremely uncomfortable"),
    (2.5, "extremely uncomfortable"),
    (40.0, "extremely uncomfortable"),
])
def test_comfort_labels_at_band_edges(a_w, label):
    assert comfort_reaction(a_w) == label
    assert comfort_reaction(np.float64(a_w)) == label


def test_comfort_bands_cover_everything_without_gaps():
    assert min(low for low, _, _ in COMFORT_BANDS) == 0.0
    assert max(high for _, high, _ in COMFORT_BANDS) == math.inf
    for v in np.linspace(0, 5, 5001):
        assert comfort_reaction(v)
    with pytest.raises(ConfigError):
        comfort_reaction(-0.1)
    with pytest.raises(ConfigError):
        comfort_reaction(float("nan"))


def test_vibration_total_value():
    assert vibration_total_value([3.0, 4.0, 0.0]) == pytest.approx(5.0)
    assert vibration_total_value([3.0, 4.0, 1.0], HEALTH_FACTORS) == pytest.approx(
        math.sqrt(4.2**2 + 5.6**2 + 1.0))
    np.testing.assert_allclose(vibration_total_value([np.array([3.0, 0.0]), 4.0, 0.0]), [5, 4])
    with pytest.raises(ConfigError, match="factors"):
        vibration_total_value([1.0, 2.0])


# --------------------------------------------------------------------------- transients


def damped_sine(t, t0, amp, sigma, wd):
    tau = t - t0
    return np.where(tau >= 0, amp * np.exp(-sigma * tau) * np.sin(wd * tau), 0.0)


def test_overshoot_and_settling_of_a_damped_sinusoid():
    t0, amp, sigma, wd = 0.5, 3.0, 1.2, 2 * np.pi * 2.0
    t = np.arange(round(8 * FS)) / FS
    x = damped_sine(t, t0, amp, sigma, wd)
    # first peak: d/dt (e^{-s t} sin wd t) = 0 at tan(wd t) = wd / sigma
    tp = math.atan(wd / sigma) / wd
    peak = amp * math.exp(-sigma * tp) * math.sin(wd * tp)
    # sampled peak: at most (wd^2 + sigma^2) (dt/2)^2 / 2 = 2e-5 (relative) below the true one
    assert peak * (1 - 3e-5) <= max_overshoot(x) <= peak
    band = 0.02 * peak
    # |x| has its extrema at tp + k pi / wd with value peak e^{-sigma k pi / wd}; the last one
    # above the band, then the downward crossing before the next zero of x.
    k_last = math.floor(math.log(peak / band) / (sigma * math.pi / wd))
    t_ext = t0 + tp + k_last * math.pi / wd
    t_zero = t0 + (math.floor((t_ext - t0) * wd / math.pi) + 1) * math.pi / wd
    t_cross = optimize.brentq(lambda s: abs(damped_sine(s, t0, amp, sigma, wd)) - band,
                              t_ext, t_zero - 1e-9, xtol=1e-12)
    assert settling_time(t, x, t_start_s=t0) == pytest.approx(t_cross - t0, abs=1e-5)
    # the envelope bounds it: within half a period before the envelope reaches the band
    t_env = math.log(amp / band) / sigma
    assert t_env - math.pi / wd < t_cross - t0 <= t_env
    # an explicit band, and a floor that dominates 2 % of the peak
    t_half = settling_time(t, x, band=0.5 * peak, t_start_s=t0)
    assert t_half == pytest.approx(settling_time(t, x, abs_floor=0.5 * peak, t_start_s=t0))
    assert t_half < t_cross - t0


def test_settling_time_edge_cases_and_batches():
    t = np.arange(1000) / FS
    assert settling_time(t, np.zeros(1000)) == 0.0
    assert settling_time(t, np.ones(1000)) == math.inf  # still above the band at the end
    assert settling_time(t, np.full(1000, 1e-4), abs_floor=1e-3) == 0.0
    x = np.vstack([damped_sine(t, 0.0, 1.0, 5.0, 30.0), np.zeros(1000),
                   damped_sine(t, 0.0, 2.0, 5.0, 30.0)])
    batch = settling_time(t, x)
    assert batch.shape == (3,)
    assert batch[0] == pytest.approx(float(settling_time(t, x[0])))
    assert batch[1] == 0.0
    assert batch[2] == pytest.approx(batch[0], abs=1e-9)  # the relative band scales
    with pytest.raises(ConfigError, match="t must"):
        settling_time(t[:-1], x[0])
    with pytest.raises(ConfigError, match="increasing"):
        settling_time(t[::-1], x[0])


# --------------------------------------------------------------------------- PSD


def test_acceleration_psd_white_noise_and_sine():
    sigma = 0.5
    x = np.random.default_rng(5).normal(0, sigma, round(200 * FS))
    f, p = acceleration_psd(x, FS)
    assert f[0] == 0.0 and f[-1] == pytest.approx(FS / 2)
    assert f[1] - f[0] == pytest.approx(0.1)  # 10 s segments
    band = (f > 1) & (f < 400)
    assert np.mean(p[band]) == pytest.approx(2 * sigma**2 / FS, rel=0.02)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.01)
    t = np.arange(round(60 * FS)) / FS
    f, p = acceleration_psd(3.0 * np.sin(2 * np.pi * 12.0 * t), FS)
    near = np.abs(f - 12.0) < 1.0
    assert np.sum(p[near]) * (f[1] - f[0]) == pytest.approx(3.0**2 / 2, rel=1e-3)
    f, p = acceleration_psd(np.zeros((4, 5000)), FS)  # batch, record shorter than a segment
    assert p.shape == (4, 2501)


# --------------------------------------------------------------------------- report


SEGMENTS = ("wheel", "body", "seat", "pelvis", "torso", "viscera", "head")


def test_segment_report_matches_the_functions():
    rng = np.random.default_rng(8)
    t = np.arange(round(10 * FS)) / FS
    accel = {name: damped_sine(t, 1.0, 5.0 * (i + 1), 1.5, 2 * np.pi * (1 + i))
                   + 0.01 * rng.standard_normal(t.size)
             for i, name in enumerate(SEGMENTS[:3])}
    accel["pitch"] = damped_sine(t, 1.0, 0.8, 2.0, 2 * np.pi * 1.3)
    report = segment_report(accel, FS, weighting={"pitch": "We"}, excitation_start_s=1.0)
    assert set(report) == set(accel)
    for name, x in accel.items():
        r = report[name]
        assert tuple(r) == REPORT_KEYS
        w = "We" if name == "pitch" else "Wk"
        assert r["weighting"] == w
        aw = weight(x, FS, w)
        assert r["peak_m_s2"] == pytest.approx(peak_abs(x))
        assert r["rms_m_s2"] == pytest.approx(rms(x))
        assert r["weighted_rms_m_s2"] == pytest.approx(rms(aw))
        assert r["vdv_m_s1_75"] == pytest.approx(vdv(aw, FS, weighting=None))
        assert r["mtvv_m_s2"] == pytest.approx(mtvv(aw, FS, weighting=None))
        assert r["crest_factor"] == pytest.approx(crest_factor(aw, FS, weighting=None))
        assert r["mtvv_ratio"] == pytest.approx(mtvv_ratio(aw, FS, weighting=None))
        assert r["vdv_ratio"] == pytest.approx(vdv_ratio(aw, FS, weighting=None))
        assert r["comfort"] == comfort_reaction(rms(aw))
        assert r["overshoot_m_s2"] == pytest.approx(max_overshoot(x))
        assert r["settling_time_s"] == pytest.approx(
            settling_time(t, x, abs_floor=1e-3, t_start_s=1.0))
        assert isinstance(r["additional_methods_advised"], bool)
        assert all(isinstance(r[k], float) for k in REPORT_KEYS
                   if k not in ("weighting", "comfort", "additional_methods_advised"))
    with pytest.raises(ConfigError, match="unknown segments"):
        segment_report(accel, FS, weighting={"roll": "We"})
    with pytest.raises(ConfigError, match="1-D"):
        segment_report({"seat": np.zeros((2, 10))}, FS)


def test_seven_signals_of_sixty_seconds_each_get_a_full_report():
    # (how fast: bench/, not a timed test that a loaded machine would fail)
    rng = np.random.default_rng(1)
    accel = {name: rng.standard_normal(round(60 * FS)) for name in SEGMENTS}
    report = segment_report(accel, FS)
    assert set(report) == set(SEGMENTS)
    assert all(np.isfinite(r["weighted_rms_m_s2"]) and r["weighted_rms_m_s2"] > 0 for r in report.values())
