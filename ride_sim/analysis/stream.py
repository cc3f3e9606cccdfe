"""The metrics of ``ride-sim analyse`` computed chunk by chunk, in memory that does not grow.

Each accumulator takes consecutive chunks of one signal (``add``) and gives the same numbers as
the whole-record functions of :mod:`ride_sim.analysis.metrics` on the concatenated signal (sums
in a different order: equal to rounding, far inside 1e-9 relative):

- :class:`SegmentStream`: every segment metric (peak, r.m.s., a_w, VDV, crest factor, MTVV,
  settling time, overshoot);
- :class:`Moments`: peak |x|, r.m.s., max, min, count of a signal;
- :class:`Settling`: the settling time, with the band known only at the end;
- :class:`Trace`: a signal decimated for plotting (per bucket its minimum and maximum);
- :class:`WelchStream`: the Welch PSD, segment by segment.

Where the ISO 2631 weighting needs the whole record (``method="auto"`` picks the FFT method),
the raw signal is kept and memory grows with the record. How each accumulator stays exact and
bounded: bench/DESIGN_NOTES.md, "ride_sim.analysis.stream: exact accumulators".
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal as sp_signal

from ride_sim.analysis import metrics as mt
from ride_sim.core.iso2631 import auto_method, sos_coefficients, weight

#: Points per plotted time history: buckets of samples, each drawn as its minimum and maximum.
TRACE_BUCKETS = 5000
PSD_SEGMENT_S = 10.0
PSD_MIN_SAMPLES = 16


class Moments:
    """Peak |x|, r.m.s., max, min and count of a signal given in chunks."""

    def __init__(self):
        self.n = 0
        self.sum_sq = 0.0
        self.peak = 0.0
        self.max = -math.inf
        self.min = math.inf
        self.any_nonzero = False

    def add(self, x: np.ndarray) -> None:
        """Take the next chunk of the signal (1-D)."""
        if not x.size:
            return
        self.n += x.size
        self.sum_sq += float(np.dot(x, x))
        hi, lo = float(x.max()), float(x.min())
        self.max, self.min = max(self.max, hi), min(self.min, lo)
        self.peak = max(self.peak, hi, -lo)
        self.any_nonzero = self.any_nonzero or hi != 0.0 or lo != 0.0

    @property
    def rms(self) -> float:
        """The r.m.s. of the samples so far (NaN without any)."""
        return math.sqrt(self.sum_sq / self.n) if self.n else math.nan


class Settling:
    """Settling time from chunks of (t, x), as :func:`~ride_sim.analysis.metrics.settling_time`.

    The last crossing of the band, linearly interpolated; ``inf`` if the last sample is outside it.

    Args:
        rel_band: the band as a fraction of the peak |x|.
        abs_floor: the band's floor, in the signal's unit.
    """

    def __init__(self, rel_band: float, abs_floor: float):
        self.rel_band = float(rel_band)
        self.floor = float(abs_floor)
        self.peak = 0.0
        # the staircase: |x| larger than every later sample and than the band so far, with the
        # time of that sample and the next sample's |x| and time (nan: the next one is not read yet)
        self.mag = np.zeros(0)
        self.t = np.zeros(0)
        self.next_mag = np.zeros(0)
        self.next_t = np.zeros(0)

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        """Take the next chunk: times ``t`` in s and values ``x``, both 1-D."""
        if not x.size:
            return
        mag = np.abs(x)
        if self.next_mag.size and np.isnan(self.next_mag[-1]):
            self.next_mag[-1], self.next_t[-1] = mag[0], t[0]
        self.peak = max(self.peak, float(mag.max()))
        later = np.maximum.accumulate(mag[::-1])[::-1]  # max of this sample and every later one
        beyond = np.append(later[1:], -np.inf)
        idx = np.flatnonzero(mag > beyond)  # larger than every later sample in the chunk
        keep = self.mag > later[0]  # the earlier staircase above this chunk's largest
        nxt = np.minimum(idx + 1, mag.size - 1)
        new_next_mag = np.where(idx + 1 < mag.size, mag[nxt], np.nan)
        new_next_t = np.where(idx + 1 < mag.size, t[nxt], np.nan)
        self.mag = np.concatenate([self.mag[keep], mag[idx]])
        self.t = np.concatenate([self.t[keep], t[idx]])
        self.next_mag = np.concatenate([self.next_mag[keep], new_next_mag])
        self.next_t = np.concatenate([self.next_t[keep], new_next_t])
        low = self.mag > max(self.rel_band * self.peak, self.floor)  # the band only widens
        if not low.all():
            self.mag, self.t, self.next_mag, self.next_t = (
                a[low] for a in (self.mag, self.t, self.next_mag, self.next_t)
            )

    def value(self, start_s: float) -> float:
        """The settling time in s, counted from ``start_s`` (0 when never outside the band)."""
        if self.peak <= 0.0:
            return 0.0
        level = max(self.rel_band * self.peak, self.floor)
        above = np.flatnonzero(self.mag > level)
        if not above.size:
            return 0.0
        j = above[-1]
        if np.isnan(self.next_mag[j]):
            return math.inf  # the last sample is still outside the band
        m0, m1, t0, t1 = self.mag[j], self.next_mag[j], self.t[j], self.next_t[j]
        frac = (m0 - level) / (m0 - m1) if m0 > m1 else 0.0
        t_cross = t0 + min(max(frac, 0.0), 1.0) * (t1 - t0)
        return float(max(t_cross - start_s, 0.0))

    @property
    def held(self) -> int:
        """How many staircase samples are held (bounded: never all of a long record)."""
        return int(self.mag.size)


class RunningRms:
    """Maximum running r.m.s. of ``m`` samples (:func:`~ride_sim.analysis.metrics.running_rms`)."""

    def __init__(self, m: int):
        self.m = int(m)
        self.total = 0.0  # the running sum of squares up to the last sample
        self.tail = np.zeros(0)  # the last (up to) m running sums
        self.max = -math.inf

    def add(self, sq: np.ndarray) -> None:
        """Take the next chunk of squared samples ``sq`` (1-D)."""
        if not sq.size:
            return
        # the whole record's cumsum, exactly
        csum = np.cumsum(np.concatenate(([self.total], sq)))[1:]
        window = csum.copy()
        ext = np.concatenate([self.tail, csum])
        p, n, m = self.tail.size, csum.size, self.m
        j0 = max(0, m - p)  # first sample of the chunk with a full window before it
        if j0 < n:
            window[j0:] -= ext[p + j0 - m : p + n - m]
        np.maximum(window, 0.0, out=window)
        self.max = max(self.max, float(np.max(np.sqrt(window / m))))
        self.total = float(csum[-1])
        self.tail = ext[-m:].copy()


class SegmentStream:
    """Every segment metric of ``ride-sim analyse`` for one acceleration signal."""

    def __init__(
        self,
        fs_hz: float,
        weighting: str,
        *,
        tau_s: float = 1.0,
        rel_band: float = mt.SETTLING_REL_BAND,
        abs_floor: float = mt.SETTLING_FLOOR_M_S2,
    ):
        self.fs = float(fs_hz)
        self.weighting = weighting
        self.raw = Moments()
        self.settling = Settling(rel_band, abs_floor)
        self.method = auto_method(weighting, self.fs)
        self.m = max(1, round(tau_s * self.fs))
        self._whole: list[np.ndarray] | None = None
        if self.method == "sos":
            self.sos = sos_coefficients(weighting, self.fs)
            self.zi = np.zeros((self.sos.shape[0], 2))
        else:
            self._whole = []
        self.w_n = 0
        self.w_sq = 0.0
        self.w_4 = 0.0
        self.w_peak = 0.0
        self.running = RunningRms(self.m)

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        """Take the next chunk: times ``t`` in s and acceleration ``x`` (1-D, SI units)."""
        self.raw.add(x)
        self.settling.add(t, x)
        if self._whole is not None:
            self._whole.append(np.array(x, dtype=float))
            return
        aw, self.zi = sp_signal.sosfilt(self.sos, x, zi=self.zi)
        self._weighted(aw)

    def _weighted(self, aw: np.ndarray) -> None:
        sq = aw * aw
        self.w_n += aw.size
        self.w_sq += float(np.sum(sq))
        self.w_4 += float(np.sum(sq * sq))
        self.w_peak = max(self.w_peak, float(np.max(np.abs(aw))))
        self.running.add(sq)

    def finish(self) -> None:
        """Weight what was kept for the FFT method, once, after the last chunk."""
        if self._whole is not None:
            whole, self._whole = self._whole, None
            self._weighted(weight(np.concatenate(whole), self.fs, self.weighting, self.method))

    @property
    def a_w(self) -> float:
        """The weighted r.m.s. a_w (ISO 2631-1), m/s^2 (rad/s^2 for a rotation)."""
        return math.sqrt(self.w_sq / self.w_n)

    @property
    def vdv(self) -> float:
        """The vibration dose value, m/s^1.75."""
        return (self.w_4 / self.fs) ** 0.25

    @property
    def mtvv(self) -> float:
        """The maximum transient vibration value (running r.m.s. maximum), m/s^2."""
        return self.running.max


class Trace:
    """A signal decimated for plotting: minimum and maximum of each ``bucket`` samples, in order."""

    def __init__(self, bucket: int):
        self.bucket = max(1, int(bucket))
        self._t: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._rest_t = np.zeros(0)
        self._rest_y = np.zeros(0)

    def add(self, t: np.ndarray, y: np.ndarray) -> None:
        """Take the next chunk: times ``t`` in s and values ``y``, both 1-D."""
        if self.bucket == 1:
            self._t.append(np.array(t))
            self._y.append(np.array(y))
            return
        t = np.concatenate([self._rest_t, t])
        y = np.concatenate([self._rest_y, y])
        full = (y.size // self.bucket) * self.bucket
        self._take(t[:full], y[:full])
        self._rest_t, self._rest_y = t[full:].copy(), y[full:].copy()

    def _take(self, t: np.ndarray, y: np.ndarray) -> None:
        if not y.size:
            return
        b = self.bucket if y.size % self.bucket == 0 else y.size
        tb, yb = t.reshape(-1, b), y.reshape(-1, b)
        rows = np.arange(yb.shape[0])
        lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
        first, second = np.minimum(lo, hi), np.maximum(lo, hi)
        self._t.append(np.column_stack([tb[rows, first], tb[rows, second]]).ravel())
        self._y.append(np.column_stack([yb[rows, first], yb[rows, second]]).ravel())

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, y) to plot."""
        if self._rest_y.size:
            self._take(self._rest_t, self._rest_y)
            self._rest_t, self._rest_y = np.zeros(0), np.zeros(0)
        if not self._t:
            return np.zeros(0), np.zeros(0)
        t, y = np.concatenate(self._t), np.concatenate(self._y)
        self._t, self._y = [t], [y]
        return t, y


class WelchStream:
    """The Welch PSD of :func:`~ride_sim.analysis.metrics.acceleration_psd`, segment by segment.

    ``segment_s = min(10 s, record)``.
    """

    def __init__(self, fs_hz: float, segment_s: float = PSD_SEGMENT_S):
        self.fs = float(fs_hz)
        self.nperseg = max(1, round(segment_s * self.fs))
        self.step = self.nperseg - round(0.5 * self.nperseg)
        self.buffer = np.zeros(0)  # the samples from the next segment's start on
        self.n = 0
        self.segments = 0
        self.sum: np.ndarray | None = None
        self.f: np.ndarray | None = None

    def add(self, x: np.ndarray) -> None:
        """Take the next chunk of the signal (1-D)."""
        self.n += x.size
        buf = np.concatenate([self.buffer, x])
        k = 0 if buf.size < self.nperseg else (buf.size - self.nperseg) // self.step + 1
        if k:
            segs = np.lib.stride_tricks.sliding_window_view(buf, self.nperseg)[:: self.step][:k]
            f, p = sp_signal.welch(
                segs,
                fs=self.fs,
                window="hann",
                nperseg=self.nperseg,
                noverlap=0,
                detrend="constant",
                return_onesided=True,
                scaling="density",
                axis=-1,
            )
            total = p.sum(axis=0)
            self.sum = total if self.sum is None else self.sum + total
            self.f = f
            self.segments += k
            buf = buf[k * self.step :]
        self.buffer = buf.copy()

    def psd(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(f in Hz, PSD) or None for fewer than 16 samples."""
        if self.n < PSD_MIN_SAMPLES:
            return None
        if self.segments == 0:  # a record shorter than one segment: the buffer is all of it
            return mt.acceleration_psd(self.buffer, self.fs, segment_s=self.buffer.size / self.fs)
        return self.f, self.sum / self.segments
