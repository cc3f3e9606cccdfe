"""ISO 2631-1:1997 frequency weightings: the analog definition and two discrete implementations.

The analog definition (Annex A; the same numbers are in ISO 8041) is, with s = j 2 pi f,
w_i = 2 pi f_i and Q1 = Q2 = 1/sqrt(2)::

    H  = Hh * Hl * Ht * Hs
    Hh = 1 / (1 + w1/(Q1 s) + (w1/s)^2)                              band-limiting high-pass
    Hl = 1 / (1 + s/(Q2 w2) + (s/w2)^2)                              band-limiting low-pass
    Ht = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)                     acceleration-velocity
    Hs = (w5/w6)^2 (1 + s/(Q5 w5) + (s/w5)^2) / (1 + s/(Q6 w6) + (s/w6)^2)   upward step

An infinite corner frequency removes its factor. :func:`analog_response` evaluates H (finite at
f = 0, where H = 0). ``weight(x, fs_hz, weighting, method)`` filters along the last axis of an
N-D array (a batch of signals), in m/s^2 or rad/s^2 in, the same unit out:

- ``"sos"``: a causal IIR in second-order sections, designed stage by stage
  (:func:`sos_coefficients`), from a record at rest before its start;
- ``"fft"``: the analog H applied to the spectrum of the record zero-padded by ``fft_pad_s``
  (:func:`default_fft_pad_s`), exact in magnitude and phase below Nyquist;
- ``"auto"``: ``"sos"`` when its errors at this rate are within :data:`SOS_TOLERANCE` and
  :data:`SOS_TOLERANCE_ABOVE` (:func:`auto_method`), else ``"fft"``.

Never use ``filtfilt``: it applies |H|^2 and zero phase. How the sections are designed, and the
measured accuracy of each method per sampling rate: bench/DESIGN_NOTES.md, "ride_sim.core.iso2631:
the discrete weightings and their accuracy".
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

from ride_sim.core.errors import ConfigError

Q_BAND = 1.0 / math.sqrt(2.0)
"""Q1 = Q2 of the band-limiting filters."""

SOS_TOLERANCE = 0.01
"""Worst complex relative error over the weighting's range that ``method="auto"`` accepts."""

SOS_TOLERANCE_ABOVE = 0.03
"""Worst |Hd - Ha| from the top of the range to Nyquist, as a fraction of the peak |Ha|, that
``method="auto"`` accepts (a discrete filter cannot follow the analog one up to Nyquist)."""

METHODS = ("auto", "sos", "fft")

_FIT_POINTS = 256
_FIT_STAGE_TARGET = 1e-4
_FIT_MAX_TAPS = 5
_FFT_DECAY = 1e7
_CHECK_POINTS = 400

INF = math.inf


@dataclass(frozen=True)
class Stage:
    """One factor of H as a ratio of polynomials in s (``numpy.polyval`` order, highest first)."""

    name: str
    num: tuple[float, ...]
    den: tuple[float, ...]

    def response(self, s: np.ndarray) -> np.ndarray:
        """The factor's complex response at ``s`` (any shape; rad/s on the imaginary axis)."""
        return np.polyval(self.num, s) / np.polyval(self.den, s)


@dataclass(frozen=True)
class Weighting:
    """Annex A parameters of one weighting (frequencies in Hz; ``inf`` removes a factor)."""

    name: str
    use: str
    f1_hz: float
    f2_hz: float
    f3_hz: float
    f4_hz: float
    q4: float | None
    f5_hz: float
    q5: float | None
    f6_hz: float
    q6: float | None
    range_hz: tuple[float, float]
    q1: float = Q_BAND
    q2: float = Q_BAND

    @functools.cached_property
    def stages(self) -> tuple[Stage, ...]:
        """The factors Hh, Hl, Ht, Hs that are present, each cleared of fractions in s."""
        w = lambda f_hz: 2.0 * math.pi * f_hz
        w1, w2 = w(self.f1_hz), w(self.f2_hz)
        # Hh * (s/w1)^2 / (s/w1)^2 = s^2 / (s^2 + s w1/Q1 + w1^2)
        stages = [Stage("Hh", (1.0, 0.0, 0.0), (1.0, w1 / self.q1, w1 * w1))]
        # Hl * w2^2 / w2^2 = w2^2 / (s^2 + s w2/Q2 + w2^2)
        stages.append(Stage("Hl", (w2 * w2,), (1.0, w2 / self.q2, w2 * w2)))
        if math.isfinite(self.f4_hz):
            w4 = w(self.f4_hz)
            if math.isfinite(self.f3_hz):
                w3 = w(self.f3_hz)
                num = (w4 * w4 / w3, w4 * w4)  # (1 + s/w3) w4^2 = (w4^2/w3) (s + w3)
            else:
                num = (w4 * w4,)
            stages.append(Stage("Ht", num, (1.0, w4 / self.q4, w4 * w4)))
        if math.isfinite(self.f5_hz) and math.isfinite(self.f6_hz):
            w5, w6 = w(self.f5_hz), w(self.f6_hz)
            # (w5/w6)^2 (s^2 + s w5/Q5 + w5^2)/w5^2 / ((s^2 + s w6/Q6 + w6^2)/w6^2)
            stages.append(Stage("Hs", (1.0, w5 / self.q5, w5 * w5), (1.0, w6 / self.q6, w6 * w6)))
        return tuple(stages)

    @functools.cached_property
    def slowest_decay_rate(self) -> float:
        """Smallest -Re(pole) of H, 1/s: how long the analog impulse response rings."""
        return min(float(-np.roots(st.den).real.max()) for st in self.stages)


_RANGE = (0.5, 80.0)
# a table, one weighting a row in Annex A's column order: kept as written
# fmt: off
WEIGHTINGS: Mapping[str, Weighting] = MappingProxyType(
    {
        "Wk": Weighting("Wk", "vertical (z) seat and body", 0.4, 100.0, 12.5, 12.5, 0.63,
                        2.37, 0.91, 3.35, 0.91, _RANGE),
        "Wd": Weighting("Wd", "horizontal (x, y) seat", 0.4, 100.0, 2.0, 2.0, 0.63,
                        INF, None, INF, None, _RANGE),
        "Wf": Weighting("Wf", "motion sickness (z)", 0.08, 0.63, INF, 0.25, 0.86,
                        0.0625, 0.80, 0.10, 0.80, (0.1, 0.5)),
        "Wc": Weighting("Wc", "seat back x", 0.4, 100.0, 8.0, 8.0, 0.63,
                        INF, None, INF, None, _RANGE),
        "We": Weighting("We", "rotational (pitch, roll, yaw)", 0.4, 100.0, 1.0, 1.0, 0.63,
                        INF, None, INF, None, _RANGE),
        "Wj": Weighting("Wj", "recumbent head", 0.4, 100.0, INF, INF, None,
                        3.75, 0.91, 5.32, 0.91, _RANGE),
    }
)
# fmt: on
"""ISO 2631-1 Annex A weightings by name. ``range_hz`` is the range the accuracy is checked on."""


# --------------------------------------------------------------------------- input checks


def get_weighting(weighting: str | Weighting, key: str = "weighting") -> Weighting:
    """The :class:`Weighting` for a name (``"Wk"``...) or the object itself."""
    if isinstance(weighting, Weighting):
        return weighting
    if isinstance(weighting, str) and weighting in WEIGHTINGS:
        return WEIGHTINGS[weighting]
    names = ", ".join(WEIGHTINGS)
    raise ConfigError(
        f"unknown weighting {weighting!r} (known: {names}, or None)", source="argument", key=key
    )


def check_rate(fs_hz: float, key: str = "fs_hz") -> float:
    """A positive finite sampling rate as float, else ConfigError."""
    try:
        fs = float(fs_hz)
    except (TypeError, ValueError):
        raise ConfigError(
            f"sampling rate must be a number, got {fs_hz!r}", source="argument", key=key
        ) from None
    if not math.isfinite(fs) or fs <= 0.0:
        raise ConfigError(
            f"sampling rate must be positive and finite, got {fs_hz!r}", source="argument", key=key
        )
    return fs


def as_signal(x, key: str = "signal") -> np.ndarray:
    """A float64 array with at least one axis and one sample on the last axis, all finite."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            "signal must be a real numeric array", source="argument", key=key
        ) from None
    if arr.ndim == 0 or arr.shape[-1] == 0:
        raise ConfigError(
            f"signal must have samples along its last axis, got shape {arr.shape}",
            source="argument",
            key=key,
        )
    if not np.all(np.isfinite(arr)):
        raise ConfigError("signal contains NaN or infinite samples", source="argument", key=key)
    return arr


# --------------------------------------------------------------------------- analog


def analog_response(weighting: str | Weighting, f_hz) -> np.ndarray:
    """Complex analog response H(j 2 pi f) = Hh Hl Ht Hs of a weighting at frequencies f_hz.

    Any real finite frequencies (H(-f) = conj H(f); H(0) = 0). Returns a complex array of the
    shape of ``f_hz``.
    """
    w = get_weighting(weighting)
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise ConfigError("frequencies must be finite", source="argument", key="f_hz")
    s = 2j * np.pi * f
    h = np.ones_like(s)
    for stage in w.stages:
        h = h * stage.response(s)
    return h


# --------------------------------------------------------------------------- discrete (IIR)


def _bilinear_stage(stage: Stage, fs: float, prewarp_hz: float | None):
    """zeros, poles, gain of one stage by the bilinear transform (optionally pre-warped)."""
    z, p, k = signal.tf2zpk(stage.num, stage.den)
    if prewarp_hz is None:
        half_k = fs  # bilinear_zpk uses s = 2 fs' (z-1)/(z+1)
    else:
        wp = 2.0 * math.pi * prewarp_hz
        half_k = wp / math.tan(wp / (2.0 * fs)) / 2.0
    return signal.bilinear_zpk(z, p, k, half_k)


def _zpk_response(z, p, k, zinv: np.ndarray) -> np.ndarray:
    """Response k prod(1 - z_i/z) / prod(1 - p_j/z) at the points ``zinv`` = 1/z.

    The causal form: at least as many zeros as poles.
    """
    assert len(z) >= len(p)
    h = k * np.prod(1.0 - np.outer(zinv, z), axis=1)
    return h / np.prod(1.0 - np.outer(zinv, p), axis=1)


def _stage_error(stage: Stage, zpk, fs: float, f: np.ndarray) -> float:
    h = _zpk_response(*zpk, np.exp(-2j * np.pi * f / fs))
    return float(np.max(np.abs(h / stage.response(2j * np.pi * f) - 1.0)))


def _fit_stage(stage: Stage, fs: float, f: np.ndarray):
    """Matched poles and a least-squares numerator (3 to 5 taps): (zeros, poles, gain) or None.

    None when factoring the fitted numerator into zeros loses accuracy (poles and zeros crowd
    towards z = 1 at sampling rates far above the stage's frequencies, where the bilinear
    transform is accurate anyway).
    """
    poles_z = np.exp(np.roots(stage.den) / fs)
    a = np.real(np.poly(poles_z))  # 1 + a1 z^-1 + a2 z^-2
    e = np.exp(-2j * np.pi * f / fs)  # z^-1 on the unit circle
    target = stage.response(2j * np.pi * f) * np.polyval(a[::-1], e)  # what B(z) must be
    wt = 1.0 / np.abs(target)  # relative error
    best = None
    for taps in range(3, _FIT_MAX_TAPS + 1):
        basis = e[:, None] ** np.arange(taps)[None, :] * wt[:, None]
        rhs = target * wt
        b, *_ = np.linalg.lstsq(
            np.vstack([basis.real, basis.imag]), np.concatenate([rhs.real, rhs.imag]), rcond=None
        )
        err = float(np.max(np.abs(np.polyval(b[::-1], e) / target - 1.0)))
        if best is None or err < best[1]:
            best = (b, err)
        if err <= _FIT_STAGE_TARGET:
            break
    b, _ = best
    zpk = (np.roots(b), poles_z, float(b[0]))  # b0 z^n + b1 z^(n-1) + ...: the zeros in z
    h_poly = np.polyval(b[::-1], e) / np.polyval(a[::-1], e)
    if not np.allclose(_zpk_response(*zpk, e), h_poly, rtol=1e-9, atol=0.0):
        return None
    return zpk


def _fit_band(w: Weighting, fs: float) -> tuple[float, float]:
    lo, hi = w.range_hz
    return lo / 2.5, min(hi * 1.25, 0.45 * fs)


def _stage_zpk(stage: Stage, fs: float, design: str, f_lo: float, f_hi: float):
    if design == "bilinear":
        return _bilinear_stage(stage, fs, None)
    if stage.name == "Hh":
        return _bilinear_stage(stage, fs, stage_hz(stage))
    plain = _bilinear_stage(stage, fs, None)
    if f_hi <= f_lo:
        return plain
    f = np.geomspace(f_lo, f_hi, _FIT_POINTS)
    plain_error = _stage_error(stage, plain, fs, f)
    if plain_error <= _FIT_STAGE_TARGET:
        return plain  # the simplest design that meets the stage target
    fitted = _fit_stage(stage, fs, f)
    if fitted is None or _stage_error(stage, fitted, fs, f) >= plain_error:
        return plain
    return fitted


@functools.lru_cache(maxsize=128)
def _design(name: str, fs: float, design: str) -> np.ndarray:
    w = WEIGHTINGS[name]
    f_lo, f_hi = _fit_band(w, fs)
    stages = [_stage_zpk(stage, fs, design, f_lo, f_hi) for stage in w.stages]
    zeros = np.concatenate([z for z, _, _ in stages])
    poles = np.concatenate([p for _, p, _ in stages])
    gain = math.prod(k for _, _, k in stages)
    # Pairing into sections does not change the filter; rounding the section coefficients does,
    # a little (1e-7 at 48 kHz), and much at extreme rates (Wf at 96 kHz): sos_error measures it.
    sos = signal.zpk2sos(zeros, poles, gain)
    sos.setflags(write=False)
    return sos


def stage_hz(stage: Stage) -> float:
    """Natural frequency of a stage's poles in Hz (sqrt of the constant term of the denominator)."""
    return math.sqrt(stage.den[-1]) / (2.0 * math.pi)


def sos_coefficients(weighting: str, fs_hz: float, design: str = "fit") -> np.ndarray:
    """Second-order sections of the discrete weighting (``scipy.signal.sosfilt`` format).

    ``design="fit"`` is the one :func:`weight` uses (bench/DESIGN_NOTES.md, "ride_sim.core.iso2631:
    the discrete weightings and their accuracy"); ``design="bilinear"`` is
    a plain bilinear transform of every stage, kept to measure the pitfall it has.
    """
    w = get_weighting(weighting)
    fs = check_rate(fs_hz)
    if design not in ("fit", "bilinear"):
        raise ConfigError(
            f"unknown design {design!r} (fit, bilinear)", source="argument", key="design"
        )
    return _design(w.name, fs, design).copy()


def discrete_response(
    weighting: str, fs_hz: float, f_hz, method: str = "sos", design: str = "fit"
) -> np.ndarray:
    """Complex response that ``weight(..., method)`` applies at frequencies f_hz (< fs/2).

    ``"sos"``: the SOS frequency response; ``"fft"``: the analog H below Nyquist, 0 above.
    """
    w = get_weighting(weighting)
    fs = check_rate(fs_hz)
    f = np.asarray(f_hz, dtype=float)
    if method == "sos":
        _, h = signal.sosfreqz(_design(w.name, fs, design), worN=f.ravel(), fs=fs)
        return h.reshape(f.shape)
    if method == "fft":
        return np.where(np.abs(f) < fs / 2.0, analog_response(w, f), 0.0)
    raise ConfigError(f"unknown method {method!r} (sos, fft)", source="argument", key="method")


@functools.lru_cache(maxsize=128)
def _sos_errors(name: str, fs: float) -> tuple[float, float]:
    w = WEIGHTINGS[name]
    lo, hi = w.range_hz
    if hi >= fs / 2.0:
        return math.inf, math.inf
    f = np.geomspace(lo, hi, _CHECK_POINTS)
    ha = analog_response(w, f)
    in_range = float(np.max(np.abs(discrete_response(w, fs, f, "sos") / ha - 1.0)))
    f_above = np.linspace(hi, fs / 2.0, _CHECK_POINTS)
    diff = discrete_response(w, fs, f_above, "sos") - analog_response(w, f_above)
    above = float(np.max(np.abs(diff)) / np.max(np.abs(ha)))
    return in_range, above


def sos_error(weighting: str, fs_hz: float) -> float:
    """Worst complex relative error |Hd/Ha - 1| of the SOS design over the weighting's range."""
    w = get_weighting(weighting)
    return _sos_errors(w.name, check_rate(fs_hz))[0]


def sos_error_above_range(weighting: str, fs_hz: float) -> float:
    """Worst |Hd - Ha| of the SOS design from the top of the range to Nyquist, / peak |Ha|."""
    w = get_weighting(weighting)
    return _sos_errors(w.name, check_rate(fs_hz))[1]


def auto_method(weighting: str, fs_hz: float) -> str:
    """``"sos"`` if its errors are within SOS_TOLERANCE and SOS_TOLERANCE_ABOVE, else ``"fft"``."""
    w = get_weighting(weighting)
    in_range, above = _sos_errors(w.name, check_rate(fs_hz))
    return "sos" if in_range <= SOS_TOLERANCE and above <= SOS_TOLERANCE_ABOVE else "fft"


# --------------------------------------------------------------------------- weighting


def default_fft_pad_s(weighting: str) -> float:
    """Zero padding that lets the analog impulse response decay by 1e7 before it wraps."""
    w = get_weighting(weighting)
    return math.log(_FFT_DECAY) / w.slowest_decay_rate


def _weight_fft(x: np.ndarray, fs: float, w: Weighting, pad_s: float | None) -> np.ndarray:
    n = x.shape[-1]
    pad = default_fft_pad_s(w) if pad_s is None else float(pad_s)
    if not math.isfinite(pad) or pad < 0.0:
        raise ConfigError(
            f"fft_pad_s must be >= 0, got {pad_s!r}", source="argument", key="fft_pad_s"
        )
    length = n + math.ceil(pad * fs)
    if length > n:
        length = sp_fft.next_fast_len(length, real=True)
    spectrum = sp_fft.rfft(x, n=length, axis=-1)
    spectrum *= analog_response(w, sp_fft.rfftfreq(length, d=1.0 / fs))
    return sp_fft.irfft(spectrum, n=length, axis=-1)[..., :n]


def weight(
    signal_in,
    fs_hz: float,
    weighting: str | None = "Wk",
    method: str = "auto",
    *,
    fft_pad_s: float | None = None,
) -> np.ndarray:
    """Frequency-weighted copy of a signal sampled at ``fs_hz``, along the last axis.

    Args:
        signal_in: the signal, any shape (..., n_samples), in its SI unit (m/s^2, rad/s^2).
        fs_hz: the sampling rate in Hz.
        weighting: a name in :data:`WEIGHTINGS`, or None (no weighting: a float copy).
        method: ``"sos"`` (causal IIR, initial rest), ``"fft"`` (analog H applied to the zero-padded
            spectrum) or ``"auto"``: ``"sos"`` when :func:`auto_method` accepts it at this rate
            (Wk, Wd, Wc, We at 500 Hz and above; Wf at every rate; Wj at 2 kHz and above), else
            ``"fft"``.
        fft_pad_s: zero padding of the ``"fft"`` method in s (None: :func:`default_fft_pad_s`;
            0: purely circular, the periodic steady state).

    Returns:
        The weighted signal, the shape of ``signal_in``.

    Raises:
        ConfigError: an unknown weighting or method, a bad rate, signal or padding.
    """
    x = as_signal(signal_in)
    fs = check_rate(fs_hz)
    if method not in METHODS:
        raise ConfigError(
            f"unknown method {method!r} ({', '.join(METHODS)})", source="argument", key="method"
        )
    if weighting is None:
        return x.copy()
    w = get_weighting(weighting)
    if method == "auto":
        method = auto_method(w.name, fs)
    if method == "sos":
        return signal.sosfilt(_design(w.name, fs, "fit").copy(), x, axis=-1)
    return _weight_fft(x, fs, w, fft_pad_s)
