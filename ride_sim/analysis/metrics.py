"""Ride-comfort metrics of ISO 2631-1 clause 6 and the transient measures the seed reports.

Every metric works along the last axis of an N-D array (a batch of signals) and returns an array
of the leading shape (a numpy scalar for a 1-D signal). Accelerations are in m/s^2 (rotational:
rad/s^2), times in s, sampling rates in Hz.

Metrics that ISO 2631-1 defines on the *frequency-weighted* acceleration take ``weighting``
(default ``"Wk"``, the vertical seat weighting) and weight the signal first; pass
``weighting=None`` for a signal that is already weighted (or to evaluate a closed form on a raw
signal). :func:`rms` and :func:`peak_abs` never weight.

Discrete forms (T = N / fs is the record duration, dt = 1 / fs):

- r.m.s.: sqrt(mean(x^2)); VDV = (sum(x^4) dt)^(1/4) in m/s^1.75;
- running r.m.s. (ISO 2631-1 eq. 2, the *linear integration* form, not the exponential one of
  ISO 8041): a(t0) = sqrt((1/tau) * integral_{t0-tau}^{t0} a_w(t)^2 dt), evaluated at every sample
  as the sum of the last M = round(tau fs) squares divided by M (tau rounded to whole samples).
  The signal is taken as zero before its first sample, so the first second ramps up as a record
  starting at rest would; MTVV is the maximum over the record;
- crest factor: max|a_w| / a_w (the basic method suffices up to 9);
- MTVV / a_w and VDV / (a_w T^(1/4)): additional methods are advised above 1.5 and 1.75.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import signal as sp_signal

from ride_sim.core.errors import ConfigError

from ride_sim.core.iso2631 import as_signal, check_rate, weight

CREST_FACTOR_LIMIT = 9.0
"""Crest factor up to which the basic (r.m.s.) method suffices."""
MTVV_RATIO_LIMIT = 1.5
"""MTVV / a_w above which additional methods are advised."""
VDV_RATIO_LIMIT = 1.75
"""VDV / (a_w T^(1/4)) above which additional methods are advised."""
COMFORT_FACTORS = (1.0, 1.0, 1.0)
"""k_x, k_y, k_z for comfort on the seat surface."""
HEALTH_FACTORS = (1.4, 1.4, 1.0)
"""k_x, k_y, k_z for health (not for comfort)."""
SETTLING_REL_BAND = 0.02
"""Settling band as a fraction of the peak |x|."""
SETTLING_FLOOR_M_S2 = 1e-3
"""[A] Absolute settling band floor for accelerations in :func:`segment_report`, m/s^2: far
below anything felt, so only numerically-zero responses fall under it."""

COMFORT_BANDS: tuple[tuple[float, float, str], ...] = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)
"""ISO 2631-1 Annex C comfort reactions as half-open bands [low, high) of a_w in m/s^2."""


def _reduce(values: np.ndarray):
    return values[()] if values.ndim == 0 else values


def _weighted(x, fs_hz, weighting, method) -> np.ndarray:
    if weighting is None:
        return as_signal(x)
    return weight(x, fs_hz, weighting, method)


def _positive(value: float, key: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {value!r}", source="argument", key=key) from None
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(f"must be positive and finite, got {value!r}", source="argument", key=key)
    return v


# --------------------------------------------------------------------------- basic metrics


def rms(x):
    """Root mean square along the last axis (no weighting)."""
    a = as_signal(x)
    return _reduce(np.sqrt(np.mean(a * a, axis=-1)))


def peak_abs(x):
    """Largest |x| along the last axis (no weighting)."""
    return _reduce(np.max(np.abs(as_signal(x)), axis=-1))


def weighted_rms(x, fs_hz: float, *, weighting: str | None = "Wk", method: str = "auto"):
    """Frequency-weighted r.m.s. a_w (ISO 2631-1 eq. 1), m/s^2."""
    return rms(_weighted(x, fs_hz, weighting, method))


def running_rms(
    x, fs_hz: float, *, tau_s: float = 1.0, weighting: str | None = "Wk", method: str = "auto"
) -> np.ndarray:
    """ISO 2631-1 running r.m.s., linear integration over the last tau_s (module docstring).

    Returns an array of the shape of x: the value of the window that ends at each sample.
    """
    fs = check_rate(fs_hz)
    tau = _positive(tau_s, "tau_s")
    aw = _weighted(x, fs, weighting, method)
    m = max(1, round(tau * fs))
    csum = np.cumsum(aw * aw, axis=-1)
    window = csum.copy()
    window[..., m:] -= csum[..., :-m]
    np.maximum(window, 0.0, out=window)  # the running difference can round below zero
    return np.sqrt(window / m)


def mtvv(
    x, fs_hz: float, *, tau_s: float = 1.0, weighting: str | None = "Wk", method: str = "auto"
):
    """Maximum transient vibration value: the maximum of :func:`running_rms`, m/s^2."""
    return _reduce(
        np.max(running_rms(x, fs_hz, tau_s=tau_s, weighting=weighting, method=method), axis=-1)
    )


def vdv(x, fs_hz: float, *, weighting: str | None = "Wk", method: str = "auto"):
    """Fourth-power vibration dose value (sum(a_w^4) / fs)^(1/4), m/s^1.75."""
    fs = check_rate(fs_hz)
    aw = _weighted(x, fs, weighting, method)
    sq = aw * aw
    return _reduce((np.sum(sq * sq, axis=-1) / fs) ** 0.25)


def crest_factor(x, fs_hz: float, *, weighting: str | None = "Wk", method: str = "auto"):
    """max|a_w| / a_w (0/0 gives nan for an all-zero signal)."""
    aw = _weighted(x, fs_hz, weighting, method)
    with np.errstate(invalid="ignore", divide="ignore"):
        return _reduce(np.asarray(peak_abs(aw) / rms(aw)))


def mtvv_ratio(
    x, fs_hz: float, *, tau_s: float = 1.0, weighting: str | None = "Wk", method: str = "auto"
):
    """MTVV / a_w; additional methods are advised above :data:`MTVV_RATIO_LIMIT` (1.5)."""
    aw = _weighted(x, fs_hz, weighting, method)
    with np.errstate(invalid="ignore", divide="ignore"):
        return _reduce(np.asarray(mtvv(aw, fs_hz, tau_s=tau_s, weighting=None) / rms(aw)))


def vdv_ratio(x, fs_hz: float, *, weighting: str | None = "Wk", method: str = "auto"):
    """VDV / (a_w T^(1/4)), T = N / fs; additional methods advised above 1.75."""
    fs = check_rate(fs_hz)
    aw = _weighted(x, fs, weighting, method)
    duration = aw.shape[-1] / fs
    with np.errstate(invalid="ignore", divide="ignore"):
        return _reduce(np.asarray(vdv(aw, fs, weighting=None) / (rms(aw) * duration**0.25)))


def additional_methods_advised(mtvv_to_aw, vdv_to_aw):
    """True where MTVV/a_w > 1.5 or VDV/(a_w T^(1/4)) > 1.75 (the ratios as computed above)."""
    return _reduce(
        np.asarray(
            (np.asarray(mtvv_to_aw) > MTVV_RATIO_LIMIT) | (np.asarray(vdv_to_aw) > VDV_RATIO_LIMIT)
        )
    )


def vibration_total_value(components: Sequence, k: Sequence[float] = COMFORT_FACTORS):
    """sqrt(sum_i (k_i a_wi)^2) of per-axis weighted r.m.s. values (arrays broadcast).

    ``k`` must have one factor per component: (1, 1, 1) for comfort on the seat surface,
    :data:`HEALTH_FACTORS` (1.4, 1.4, 1) for health.
    """
    comps = [np.asarray(c, dtype=float) for c in components]
    factors = [float(f) for f in k]
    if len(comps) != len(factors) or not comps:
        raise ConfigError(
            f"{len(comps)} components but {len(factors)} factors k", source="argument", key="k"
        )
    total = sum((f * c) ** 2 for f, c in zip(factors, comps))
    return _reduce(np.sqrt(np.asarray(total)))


def comfort_reaction(a_w: float) -> str:
    """ISO 2631-1 Annex C reaction for an overall weighted r.m.s. a_w in m/s^2.

    The Annex C bands overlap on purpose. Each band is taken half-open [low, high) and the labels
    of every band containing a_w are joined with " / " from mild to severe, so the result is
    deterministic and there are no gaps: 0.5 <= a_w < 0.63 gives "a little uncomfortable / fairly
    uncomfortable", 0.63 gives "fairly uncomfortable", 0.8 <= a_w < 1 "fairly uncomfortable /
    uncomfortable", 1.25 <= a_w < 1.6 "uncomfortable / very uncomfortable", 2 <= a_w < 2.5 "very
    uncomfortable / extremely uncomfortable", a_w >= 2.5 "extremely uncomfortable".
    """
    try:
        value = float(a_w)
    except (TypeError, ValueError):
        raise ConfigError(
            f"a_w must be a number, got {a_w!r}", source="argument", key="a_w"
        ) from None
    if math.isnan(value) or value < 0.0:
        raise ConfigError(f"a_w must be >= 0, got {a_w!r}", source="argument", key="a_w")
    return " / ".join(label for low, high, label in COMFORT_BANDS if low <= value < high)


# --------------------------------------------------------------------------- transients


def max_overshoot(x, *, final_value: float = 0.0):
    """Largest excursion max |x - final_value| along the last axis.

    For the seed's responses, which start at rest and return to rest after the excitation
    (final value 0), this is the peak |x| that the seed calls "maximum overshoot".
    """
    return _reduce(np.max(np.abs(as_signal(x) - float(final_value)), axis=-1))


def settling_time(
    t,
    x,
    *,
    band: float | None = None,
    rel_band: float = SETTLING_REL_BAND,
    abs_floor: float = 0.0,
    t_start_s: float | None = None,
):
    """Time from the start of the excitation until |x| stays within the settling band for good.

    For a response that starts at rest and returns to zero after a transient. The band is
    ``band`` if given, else max(rel_band * peak |x|, abs_floor) (default 2 % of the peak).
    The settling instant is the last time |x| exceeds the band, located by linear interpolation
    of |x| between the last sample above the band and the next one; the result is that instant
    minus ``t_start_s`` (default t[0]), never negative. Returns 0 when |x| never exceeds the band
    and ``inf`` when the last sample still exceeds it (not settled within the record). ``t`` is
    1-D, shared by every signal of the batch ``x``.
    """
    tt = np.asarray(t, dtype=float)
    xx = as_signal(x, key="x")
    if tt.ndim != 1 or tt.shape[0] != xx.shape[-1]:
        raise ConfigError(
            f"t must be 1-D with {xx.shape[-1]} samples, got shape {tt.shape}",
            source="argument",
            key="t",
        )
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0.0):
        raise ConfigError("t must be finite and strictly increasing", source="argument", key="t")
    mag = np.abs(xx)
    if band is None:
        level = np.maximum(float(rel_band) * mag.max(axis=-1), float(abs_floor))
    else:
        level = np.broadcast_to(np.asarray(float(band)), mag.shape[:-1])
    level = np.asarray(level)
    above = mag > level[..., None]
    n = mag.shape[-1]
    any_above = above.any(axis=-1)
    last = n - 1 - np.argmax(above[..., ::-1], axis=-1)  # last index above the band
    nxt = np.minimum(last + 1, n - 1)
    m0 = np.take_along_axis(mag, last[..., None], axis=-1)[..., 0]
    m1 = np.take_along_axis(mag, nxt[..., None], axis=-1)[..., 0]
    t0, t1 = tt[last], tt[nxt]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(m0 > m1, (m0 - level) / (m0 - m1), 0.0)
    t_cross = t0 + np.clip(frac, 0.0, 1.0) * (t1 - t0)
    start = tt[0] if t_start_s is None else float(t_start_s)
    result = np.where(any_above, np.maximum(t_cross - start, 0.0), 0.0)
    result = np.where(any_above & (last == n - 1), np.inf, result)
    return _reduce(np.asarray(result, dtype=float))


# --------------------------------------------------------------------------- spectra


def acceleration_psd(
    x,
    fs_hz: float,
    *,
    segment_s: float = 10.0,
    overlap: float = 0.5,
    window: str = "hann",
    detrend: str | bool = "constant",
):
    """One-sided Welch PSD along the last axis: (f in Hz, PSD in (m/s^2)^2/Hz).

    Segments of segment_s (at most the record), ``overlap`` fraction of a segment, density
    scaling, so sum(PSD) * df approximates the variance of the (detrended) signal.
    """
    a = as_signal(x)
    fs = check_rate(fs_hz)
    seg = _positive(segment_s, "segment_s")
    if not 0.0 <= float(overlap) < 1.0:
        raise ConfigError(
            f"overlap must be in [0, 1), got {overlap!r}", source="argument", key="overlap"
        )
    nperseg = max(1, min(a.shape[-1], round(seg * fs)))
    noverlap = round(float(overlap) * nperseg)
    return sp_signal.welch(
        a,
        fs=fs,
        window=window,
        nperseg=nperseg,
        noverlap=noverlap,
        detrend=detrend,
        return_onesided=True,
        scaling="density",
        axis=-1,
    )


# --------------------------------------------------------------------------- report


REPORT_KEYS = (
    "weighting",
    "peak_m_s2",
    "rms_m_s2",
    "weighted_rms_m_s2",
    "vdv_m_s1_75",
    "mtvv_m_s2",
    "crest_factor",
    "mtvv_ratio",
    "vdv_ratio",
    "additional_methods_advised",
    "comfort",
    "settling_time_s",
    "overshoot_m_s2",
)


def segment_report(
    accel: Mapping[str, object],
    fs_hz: float,
    *,
    weighting: str | None | Mapping[str, str | None] = "Wk",
    method: str = "auto",
    excitation_start_s: float = 0.0,
    tau_s: float = 1.0,
    settle_rel_band: float = SETTLING_REL_BAND,
    settle_floor: float = SETTLING_FLOOR_M_S2,
) -> dict[str, dict]:
    """The ride metrics of each body segment.

    Per segment: ``peak_m_s2`` and ``rms_m_s2`` of the raw acceleration; ``weighted_rms_m_s2``
    (a_w), ``vdv_m_s1_75``, ``mtvv_m_s2``, ``crest_factor``, ``mtvv_ratio``, ``vdv_ratio``,
    ``additional_methods_advised`` and the Annex C ``comfort`` label (of a_w) on the weighted
    acceleration; ``settling_time_s`` (from ``excitation_start_s``, band max(2 % of peak,
    ``settle_floor``)) and ``overshoot_m_s2`` (peak |x|, the seed's "maximum overshoot") of the raw
    acceleration; and the ``weighting`` used. Values are plain floats / str / bool. Rotational
    signals are in rad/s^2 even where a key says m_s2.

    Args:
        accel: segment name -> 1-D acceleration sampled at ``fs_hz`` from t = 0 (m/s^2, rad/s^2).
        fs_hz: the sampling rate in Hz.
        weighting: one name for every segment (default Wk, vertical), None for no weighting, or a
            mapping name -> weighting for some segments (others get Wk), e.g. ``{"pitch": "We"}``.
        method: the ISO 2631 filter method (:func:`ride_sim.core.iso2631.weight`).
        excitation_start_s: when the excitation starts, s (settling is measured from there).
        tau_s: the MTVV running-r.m.s. integration time, s.
        settle_rel_band: the settling band as a fraction of the peak.
        settle_floor: the settling band's floor, m/s^2.

    Returns:
        Segment name -> its metrics.
    """
    fs = check_rate(fs_hz)
    if isinstance(weighting, Mapping):
        unknown = sorted(set(weighting) - set(accel))
        if unknown:
            raise ConfigError(
                f"weighting given for unknown segments {unknown}",
                source="argument",
                key="weighting",
            )
        per_name = {name: weighting.get(name, "Wk") for name in accel}
    else:
        per_name = {name: weighting for name in accel}
    report: dict[str, dict] = {}
    for name, values in accel.items():
        x = as_signal(values, key=f"accel.{name}")
        if x.ndim != 1:
            raise ConfigError(
                f"must be 1-D, got shape {x.shape}", source="argument", key=f"accel.{name}"
            )
        w = per_name[name]
        aw = weight(x, fs, w, method)
        a_w = float(rms(aw))
        max_tv = float(mtvv(aw, fs, tau_s=tau_s, weighting=None))
        dose = float(vdv(aw, fs, weighting=None))
        duration = x.shape[-1] / fs
        with np.errstate(invalid="ignore", divide="ignore"):
            r_mtvv = float(np.divide(max_tv, a_w))
            r_vdv = float(np.divide(dose, a_w * duration**0.25))
            crest = float(np.divide(float(peak_abs(aw)), a_w))
        t = np.arange(x.shape[-1]) / fs
        report[name] = {
            "weighting": w,
            "peak_m_s2": float(peak_abs(x)),
            "rms_m_s2": float(rms(x)),
            "weighted_rms_m_s2": a_w,
            "vdv_m_s1_75": dose,
            "mtvv_m_s2": max_tv,
            "crest_factor": crest,
            "mtvv_ratio": r_mtvv,
            "vdv_ratio": r_vdv,
            "additional_methods_advised": bool(additional_methods_advised(r_mtvv, r_vdv)),
            "comfort": comfort_reaction(a_w),
            "settling_time_s": float(
                settling_time(
                    t,
                    x,
                    rel_band=settle_rel_band,
                    abs_floor=settle_floor,
                    t_start_s=excitation_start_s,
                )
            ),
            "overshoot_m_s2": float(max_overshoot(x)),
        }
    return report


# --------------------------------------------------------------------------- tyre tension


class TyreTension:
    """How long a linear tyre pulled the wheel to the road: total tyre force < 0.

    The total force is static load * (1 + load ratio) (``<tyre>.load_ratio`` is the dynamic /
    static load, as ``ride-sim analyse`` reads it). A real tyre cannot pull: where the linear one
    does the run is outside its validity (``--tyre-lift-off`` lets the wheel leave the road
    instead). Fed chunk by chunk (:meth:`add`), so a bag streams through it.

    Args:
        tyre: the tyre link's name.
        static_n: its static load, N.
        rate_hz: the sample rate of the load ratio, Hz.
    """

    def __init__(self, tyre: str, static_n: float, rate_hz: float):
        self.tyre = tyre
        self.static_n = float(static_n)
        self.rate_hz = float(rate_hz)
        self.samples = 0
        self.in_tension = 0
        self.min_total_n = math.inf

    def add(self, load_ratio) -> None:
        """Take the next chunk of ``<tyre>.load_ratio`` samples (dynamic / static load)."""
        total = self.static_n * (1.0 + np.asarray(load_ratio, dtype=float))
        if total.size:
            self.samples += total.size
            self.in_tension += int(np.count_nonzero(total < 0.0))
            self.min_total_n = min(self.min_total_n, float(total.min()))

    @property
    def seconds(self) -> float:
        """Time the tyre was in tension so far, s."""
        return self.in_tension / self.rate_hz

    @property
    def percent(self) -> float:
        """Share of the samples so far in which the tyre was in tension, %."""
        return 100.0 * self.in_tension / self.samples if self.samples else 0.0

    def warning(self) -> str | None:
        """One line when the tyre was in tension, else None."""
        if not self.in_tension:
            return None
        return (
            f"linear tyre '{self.tyre}' in tension (total force < 0: it pulls the wheel to the "
            "road) "
            f"for {self.seconds:.3g} s ({self.percent:.3g} % of the run), down to "
            f"{self.min_total_n / 1e3:.3g} kN; "
            "a real tyre would have left the road there (--tyre-lift-off models that)"
        )


def tyre_tensions(model, load_ratios: Mapping[str, object], rate_hz: float) -> list[TyreTension]:
    """A :class:`TyreTension` per tyre link of ``model`` whose load ratio (name -> array) is in."""
    out = []
    for link in model.links:
        if link.kind == "tyre" and link.name in load_ratios:
            t = TyreTension(link.name, model.static_tyre_load_n(link.name), rate_hz)
            t.add(load_ratios[link.name])
            out.append(t)
    return out
