"""ISO 8608 random road profiles: class PSDs and two generators (harmonic, filtered noise).

One-sided displacement PSD in spatial frequency n (cycles/m): Gd(n) = Gd(n0) (n / n0)^(-w),
n0 = 0.1 cycles/m, w = 2 for classification. Parameters use this n form (``gd_n0_m3``, m^3; the
angular Omega form is a different number and is not accepted). Classes A-H default to the
geometric means 16e-6 * 4^i m^3; the class limits are 8e-6 * 4^i and 32e-6 * 4^i. In time at
speed V: f = n V, Gd(f) = Gd(n) / V.

- ``generator: harmonic`` (:class:`HarmonicIso8608`, the seed's method): a sum of cosines at
  the midpoints of N equal bins with random phases; it repeats every 1 / dn metres.
- ``generator: filtered_noise`` (:class:`FilteredNoiseIso8608`, w = 2 only): the exact discrete
  first-order recursion on a spatial grid, interpolated linearly, extended on demand.

Values never depend on the order of requests; a seed gives one realisation per lateral
position. Keys and defaults: ride_road/README.md, "Description schema"; the generators' equations,
repetition length and spectra: ride_road/README.md, "ISO 8608 generators in full".
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ride_sim.core.config import Section
from ride_sim.core.contact import Contact

from ride_road.common import Common
from ride_road.profile import (
    RoadProfile,
    check_contacts,
    check_realisations,
    check_times,
    cosine_ramp,
)

N0_CYCLES_M = 0.1
CLASS_NAMES = "ABCDEFGH"
DEFAULT_BAND_CYCLES_M = (0.011, 2.83)
DEFAULT_HARMONICS = 2000
DEFAULT_CUTOFF_CYCLES_M = 0.011
DEFAULT_GRID_STEP_M = 0.01
LATERAL_MODES = ("identical", "independent")

_BLOCK_ELEMENTS = 1 << 18  # work-array size of the harmonic evaluation (points x harmonics)
_GRID_BLOCK = 4096  # grid points generated per block by the filtered noise
_NODE_SNAP = 1e-6  # cells: distance to a grid node treated as on it


def class_gd_n0(name: str) -> float:
    """Geometric-mean Gd(n0) of an ISO 8608 class, m^3 (n form): 16e-6 * 4^i."""
    return 16e-6 * 4.0 ** CLASS_NAMES.index(name)


def class_limits(name: str) -> tuple[float, float]:
    """(lower, upper) Gd(n0) limits of a class in m^3; A has lower 0, H upper inf."""
    i = CLASS_NAMES.index(name)
    lower = 0.0 if i == 0 else 8e-6 * 4.0**i
    upper = math.inf if i == len(CLASS_NAMES) - 1 else 32e-6 * 4.0**i
    return lower, upper


def gd(n, gd_n0_m3: float, waviness: float = 2.0) -> np.ndarray:
    """Gd(n) = Gd(n0) (n / n0)^-w, one-sided, m^3 (n in cycles/m)."""
    return gd_n0_m3 * (np.asarray(n, dtype=float) / N0_CYCLES_M) ** (-waviness)


def band_variance(gd_n0_m3: float, waviness: float, n_lo: float, n_hi: float) -> float:
    """Integral of Gd(n) over [n_lo, n_hi], m^2."""
    if waviness == 1.0:
        return gd_n0_m3 * N0_CYCLES_M * math.log(n_hi / n_lo)
    p = 1.0 - waviness
    return gd_n0_m3 * N0_CYCLES_M**waviness * (n_hi**p - n_lo**p) / p


def _zigzag(m: int) -> int:
    return 2 * m if m >= 0 else -2 * m - 1


class RandomRoad(RoadProfile):
    """A seeded random road; realisations are keyed by (seed, lateral position)."""

    kind = "iso8608"

    def __init__(self, *, seed: int, lateral: str, fade_in_m: float, **kwargs):
        super().__init__(**kwargs)
        self.seed = seed
        self.lateral = lateral
        self.fade_in_m = fade_in_m
        self._tracks: dict = {}

    def lateral_id(self, contact: Contact) -> int:
        """Which track a contact runs on: 0 for all (identical) or one per y in mm (independent)."""
        if self.lateral == "identical":
            return 0
        mm = round(float(contact.y_m) * 1000.0)
        return 0 if mm == 0 else 1 + _zigzag(mm)

    def _track_key(self, contact):
        return self.lateral_id(contact)

    def _elevation(self, d, contact):
        key = (self.seed, self.lateral_id(contact))
        track = self._tracks.get(key)
        if track is None:
            track = self._tracks[key] = self.new_track(*key)
        return self._fade(d, *track.evaluate(d))

    def _fade(self, d, z, slope):
        if self.fade_in_m <= 0.0:
            return z, slope
        r, dr = cosine_ramp(d, 0.0, self.fade_in_m)
        return z * r, slope * r + z * dr

    def sample_batch(self, t_s, contacts: Sequence[Contact], n_realisations: int, seed: int,
                     hold_s: float | None = None):
        """Realisation i is the road this description gives with seed ``seed + i``.

        ``hold_s`` is ignored: a random road has no jumps (:class:`ride_sim.core.road.Road`).
        """
        n = check_realisations(n_realisations, seed)
        t = check_times(t_s)
        contacts = check_contacts(contacts)
        d = self.contact_distances(t, contacts)
        v = self._speed.speed(t)
        z = np.empty((n,) + d.shape)
        zdot = np.empty_like(z)
        for r in range(n):
            tracks: dict = {}
            for i, contact in enumerate(contacts):
                lid = self.lateral_id(contact)
                if lid not in tracks:
                    tracks[lid] = self.new_track(int(seed) + r, lid)
                zi, slope = self._fade(d[i], *tracks[lid].evaluate(d[i]))
                z[r, i] = zi
                zdot[r, i] = slope * v
        return z, zdot

    def new_track(self, seed: int, lateral_id: int):
        """A new track (one realisation) for ``seed`` and lateral position ``lateral_id``."""
        raise NotImplementedError


# -- harmonic superposition ----------------------------------------------------------------------


class HarmonicBasis:
    """exp(i k_i d) for the evenly spaced wavenumbers k_i, factorised to save trigonometry.

    With k_i = k_0 + i dk and i = j M + l: exp(i k_i d) = exp(i (k_0 + j M dk) d) exp(i l dk d),
    so a point costs J + M cos/sin pairs (about 2 sqrt(N)) instead of N, plus one complex
    product per harmonic. The N harmonics are padded to J M with zero weights. Every operation is
    element-wise per point, and the sums run along a fixed-length axis, so a point's value does
    not depend on the other points evaluated with it (bit-identical chunking).
    """

    def __init__(self, k0: float, dk: float, count: int):
        self.count = count
        self.m = max(1, math.isqrt(count - 1) + 1) if count > 1 else 1
        self.j = -(-count // self.m)
        self.k_base = k0 + np.arange(self.j) * (self.m * dk)
        self.k_offset = np.arange(self.m) * dk
        self.k = (self.k_base[:, None] + self.k_offset[None, :]).reshape(-1)  # padded, J * M
        self.block_points = max(1, _BLOCK_ELEMENTS // (self.j * self.m))

    def pad(self, values: np.ndarray) -> np.ndarray:
        """``values`` zero-padded to the basis's padded length (j * m)."""
        out = np.zeros(self.j * self.m, dtype=values.dtype)
        out[: self.count] = values
        return out

    @staticmethod
    def _phasor(theta: np.ndarray) -> np.ndarray:
        out = np.empty(theta.shape, dtype=complex)
        out.real = np.cos(theta)
        out.imag = np.sin(theta)
        return out

    def phasors(self, d: np.ndarray) -> np.ndarray:
        """exp(i k d) for a block of points, shape (len(d), J * M)."""
        base = self._phasor(np.multiply.outer(d, self.k_base))
        offset = self._phasor(np.multiply.outer(d, self.k_offset))
        return (base[:, :, None] * offset[:, None, :]).reshape(d.size, -1)


class HarmonicTrack:
    """One realisation: z(d) = sum A_i cos(k_i d + phi_i) = Re sum w_i exp(i k_i d)."""

    def __init__(self, basis: HarmonicBasis, amplitude: np.ndarray, phase: np.ndarray):
        self.basis = basis
        self.weight = basis.pad(amplitude * np.exp(1j * phase))  # w_i = A_i exp(i phi_i)
        self.k = basis.k

    def evaluate(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z(d) and dz/dd of this realisation at distances ``d`` (m), in blocks."""
        z = np.empty(d.shape)
        slope = np.empty(d.shape)
        block = self.basis.block_points
        for start in range(0, d.size, block):
            u = self.basis.phasors(d[start : start + block])
            u *= self.weight
            z[start : start + block] = u.real.sum(axis=1)
            # d/dd Re(w exp(i k d)) = -k Im(w exp(i k d))
            slope[start : start + block] = -(u.imag * self.k).sum(axis=1)
        return z, slope


class HarmonicIso8608(RandomRoad):
    """ISO 8608 road by harmonic superposition (the seed's method)."""

    def __init__(
        self,
        *,
        gd_n0_m3: float,
        waviness: float,
        band_cycles_m: tuple[float, float],
        harmonics: int,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.gd_n0_m3, self.waviness = gd_n0_m3, waviness
        self.band_cycles_m, self.harmonics = band_cycles_m, harmonics
        n_lo, n_hi = band_cycles_m
        self.dn = (n_hi - n_lo) / harmonics
        self.n = n_lo + (np.arange(harmonics) + 0.5) * self.dn
        self.amplitude = np.sqrt(2.0 * gd(self.n, gd_n0_m3, waviness) * self.dn)
        self.basis = HarmonicBasis(2.0 * np.pi * self.n[0], 2.0 * np.pi * self.dn, harmonics)

    @property
    def repetition_length_m(self) -> float:
        """1 / dn: the distance after which the pattern repeats."""
        return 1.0 / self.dn

    @property
    def variance_m2(self) -> float:
        """Ensemble variance of the elevation, sum A_i^2 / 2."""
        return float(np.sum(0.5 * self.amplitude**2))

    def phases(self, seed: int, lateral_id: int) -> np.ndarray:
        """The harmonics' random phases, uniform on [0, 2 pi), for ``seed`` and ``lateral_id``."""
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(lateral_id,)))
        return rng.uniform(0.0, 2.0 * np.pi, self.harmonics)

    def new_track(self, seed, lateral_id):
        """The realisation of ``seed`` at lateral position ``lateral_id``."""
        return HarmonicTrack(self.basis, self.amplitude, self.phases(seed, lateral_id))

    def sample_batch(self, t_s, contacts, n_realisations, seed, hold_s=None):
        """Vectorised over realisations; equal to ``sample`` of seed + i to rounding (not bitwise).

        At constant speed on uniformly spaced times the contacts' distances are uniform grids
        d_k = d_0 + k D, and on the uniform wavenumber grid k_j = k_0 + j dk the sum is
        exp(i k_0 k D) sum_j c_j exp(i (dk D) j k), c_j = w_j exp(i k_j d_0): a chirp z-transform,
        evaluated in O((N + H) log(N + H)) by Bluestein's FFT convolution (:func:`chirp_sum`)
        instead of O(N H) (2,000 harmonics x 10,000 samples). Otherwise (a speed profile,
        uneven times) the direct sum, :meth:`sample_batch_direct`.
        """
        n = check_realisations(n_realisations, seed)
        t = check_times(t_s)
        contacts = check_contacts(contacts)
        step = _uniform_step(t)
        if step is None or not self._speed.is_constant:
            return self.sample_batch_direct(t, contacts, n, seed)
        d = self.contact_distances(t, contacts)
        v = self._speed.speed(t)
        spacing = self._speed.nominal_m_s * step  # D, m between samples
        k = 2.0 * np.pi * self.n  # k_j, rad/m (unpadded)
        theta = 2.0 * np.pi * self.dn * spacing  # dk D
        steps = np.arange(t.size, dtype=np.int64)
        # the output chirp of chirp_sum times the carrier exp(i k_0 k D), applied once per sample
        phase = np.exp(
            1j * (0.5 * theta * (steps * steps).astype(float) + (k[0] * spacing) * steps)
        )
        z = np.empty((n,) + d.shape)
        zdot = np.empty_like(z)
        weights = {}
        for i, contact in enumerate(contacts):
            lid = self.lateral_id(contact)
            if lid not in weights:
                # (n, H): w_j
                weights[lid] = np.stack(
                    [
                        self.amplitude * np.exp(1j * self.phases(int(seed) + r, lid))
                        for r in range(n)
                    ]
                )
            c = weights[lid] * np.exp(1j * k * d[i, 0])  # (n, H): c_j
            conv = _chirp_convolution(np.concatenate([c, c * k]), theta, t.size)
            # z = Re sum w exp(i k d); dz/dd = Re sum i k w exp(i k d) = -Im sum k w exp(i k d);
            # only those parts of conv * phase are formed
            z_sum = conv[:n].real * phase.real - conv[:n].imag * phase.imag
            slope_sum = -(conv[n:].real * phase.imag + conv[n:].imag * phase.real)
            zi, slope = self._fade(d[i], z_sum, slope_sum)
            z[:, i] = zi
            zdot[:, i] = slope * v
        return z, zdot

    def sample_batch_direct(self, t_s, contacts, n_realisations, seed, hold_s=None):
        """:meth:`sample_batch` as the direct sum (any times, any speed profile).

        The phasors exp(i k d) of every sample, then a matrix product by the realisations' weights.
        """
        n = check_realisations(n_realisations, seed)
        t = check_times(t_s)
        contacts = check_contacts(contacts)
        d = self.contact_distances(t, contacts)
        v = self._speed.speed(t)
        k = self.basis.k
        weights = {}
        for contact in contacts:
            lid = self.lateral_id(contact)
            if lid not in weights:
                # (J M, n)
                w = np.stack(
                    [
                        self.basis.pad(
                            self.amplitude * np.exp(1j * self.phases(int(seed) + r, lid))
                        )
                        for r in range(n)
                    ],
                    axis=1,
                )
                a, b = w.real, w.imag
                # [Re e, Im e] @ [[a, k b], [-b, k a]] = [z, -slope]
                weights[lid] = np.block([[a, k[:, None] * b], [-b, k[:, None] * a]])
        z = np.empty((n,) + d.shape)
        zdot = np.empty_like(z)
        block = 4 * self.basis.block_points
        for i, contact in enumerate(contacts):
            wmat = weights[self.lateral_id(contact)]
            for start in range(0, t.size, block):
                sl = slice(start, start + block)
                e = self.basis.phasors(d[i, sl])
                out = np.concatenate([e.real, e.imag], axis=1) @ wmat  # (P, 2 n)
                zi, slope = self._fade(d[i, sl], out[:, :n].T, -out[:, n:].T)
                z[:, i, sl] = zi
                zdot[:, i, sl] = slope * v[sl]
        return z, zdot


def _uniform_step(t: np.ndarray) -> float | None:
    """The step of evenly spaced times (within 1e-9 of a step), else None."""
    if t.size < 2:
        return None
    step = (float(t[-1]) - float(t[0])) / (t.size - 1)
    if not step > 0:
        return None
    grid = float(t[0]) + step * np.arange(t.size)
    return step if float(np.max(np.abs(t - grid))) <= 1e-9 * step else None


def chirp_sum(x: np.ndarray, theta: float, m: int) -> np.ndarray:
    """y[..., k] = sum_j x[..., j] exp(i theta j k) for k = 0 .. m - 1 (Bluestein's algorithm).

    With j k = (j^2 + k^2 - (k - j)^2) / 2 the sum is exp(i theta k^2 / 2) times the convolution
    of x_j exp(i theta j^2 / 2) with exp(-i theta l^2 / 2), l = k - j, done by FFTs of a length
    >= len(x) + m - 1. The chirps are computed from the exact integers j^2 (no powers of a
    rounded exp(i theta), which drift off the unit circle), so the error stays at rounding:
    about 1e-16 times theta m^2 in phase.
    """
    kk = np.arange(m, dtype=np.int64)
    return np.exp(0.5j * theta * (kk * kk).astype(float)) * _chirp_convolution(x, theta, m)


def _chirp_convolution(x: np.ndarray, theta: float, m: int) -> np.ndarray:
    """The convolution of :func:`chirp_sum`: its result before the chirp exp(i theta k^2 / 2)."""
    import scipy.fft

    h = x.shape[-1]
    length = scipy.fft.next_fast_len(h + m - 1)
    j = np.arange(h, dtype=np.int64)
    a = x * np.exp(0.5j * theta * (j * j).astype(float))
    lags = np.arange(-(h - 1), m, dtype=np.int64)
    b = np.exp(-0.5j * theta * (lags * lags).astype(float))
    kernel = np.zeros(length, dtype=complex)
    kernel[:m] = b[h - 1 :]  # lags 0 .. m - 1
    if h > 1:
        kernel[length - (h - 1) :] = b[: h - 1]  # lags -(h - 1) .. -1, wrapped
    spectrum = scipy.fft.fft(a, length, axis=-1)
    spectrum *= scipy.fft.fft(kernel)
    return scipy.fft.ifft(spectrum, axis=-1, overwrite_x=True)[..., :m]


# -- filtered white noise ------------------------------------------------------------------------


class FilteredNoiseTrack:
    """One realisation of the AR(1) grid, extended on demand in fixed, separately seeded blocks."""

    FORWARD, BACKWARD = 1, 2

    def __init__(self, seed: int, lateral_id: int, *, sigma: float, phi: float, dx: float):
        self.seed, self.lateral_id = int(seed), lateral_id
        self.sigma, self.phi, self.dx = sigma, phi, dx
        self.gain = sigma * math.sqrt(-math.expm1(2.0 * math.log(phi)))  # sigma sqrt(1 - phi^2)
        z0 = sigma * self._rng(0, 0).standard_normal()
        self._fw = np.array([z0])  # z_0, z_1, z_2, ...
        self._bw = np.empty(0)  # z_-1, z_-2, ...
        self._z0 = z0

    def _rng(self, direction: int, block: int) -> np.random.Generator:
        ss = np.random.SeedSequence(self.seed, spawn_key=(self.lateral_id, direction, block))
        return np.random.default_rng(ss)

    def _extend(self, direction: int, needed: int) -> None:
        """Grow one direction's grid to at least ``needed`` values, whole blocks at a time."""
        values = self._fw if direction == self.FORWARD else self._bw
        if values.size >= needed:
            return
        parts = [values]
        have = values.size
        last = values[-1] if values.size else self._z0
        while have < needed:
            block = (have - 1 if direction == self.FORWARD else have) // _GRID_BLOCK
            eps = self._rng(direction, block).standard_normal(_GRID_BLOCK)
            # z_{k+1} = phi z_k + gain eps_k, continued from the last value; scipy.signal is
            # imported here, not at node start (its cost: bench/DESIGN_NOTES.md, "ride_road:
            # measured figures")
            from scipy.signal import lfilter

            new, _ = lfilter([self.gain], [1.0, -self.phi], eps, zi=[self.phi * last])
            parts.append(new)
            have += _GRID_BLOCK
            last = new[-1]
        if direction == self.FORWARD:
            self._fw = np.concatenate(parts)
        else:
            self._bw = np.concatenate(parts)

    def grid(self, index: np.ndarray) -> np.ndarray:
        """Z at integer grid indices (any sign), extending the grid as needed."""
        if index.size == 0:
            return np.empty(0)
        self._extend(self.FORWARD, int(index.max()) + 1)
        self._extend(self.BACKWARD, int(-index.min()))
        forward = index >= 0
        out = np.empty(index.shape)
        out[forward] = self._fw[index[forward]]
        out[~forward] = self._bw[-index[~forward] - 1]
        return out

    def evaluate(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Elevation and dz/dd at distances ``d`` (m), linear between grid points.

        On a node, the slope of the segment ahead.
        """
        u = d / self.dx
        # A point within 1e-6 of a cell (rounding of V t) counts as on the node, so a node always
        # gets the slope of the segment ahead, never a rounding-dependent pick of either side.
        g = np.floor(u + _NODE_SNAP)
        frac = np.maximum(u - g, 0.0)
        g = g.astype(np.int64)
        z_lo = self.grid(g)
        z_hi = self.grid(g + 1)
        step = z_hi - z_lo
        return z_lo + frac * step, step / self.dx


class FilteredNoiseIso8608(RandomRoad):
    """ISO 8608 road (w = 2) by the exact AR(1) recursion of first-order filtered white noise."""

    def __init__(self, *, gd_n0_m3: float, cutoff_cycles_m: float, grid_step_m: float, **kwargs):
        super().__init__(**kwargs)
        self.gd_n0_m3, self.waviness = gd_n0_m3, 2.0
        self.cutoff_cycles_m, self.grid_step_m = cutoff_cycles_m, grid_step_m
        self.sigma = math.sqrt(math.pi * N0_CYCLES_M**2 * gd_n0_m3 / (2.0 * cutoff_cycles_m))
        self.phi = math.exp(-2.0 * math.pi * cutoff_cycles_m * grid_step_m)

    @property
    def variance_m2(self) -> float:
        """sigma^2 = pi n0^2 Gd(n0) / (2 n00), the process variance."""
        return self.sigma**2

    def new_track(self, seed, lateral_id):
        """The realisation of ``seed`` at lateral position ``lateral_id``."""
        return FilteredNoiseTrack(
            seed, lateral_id, sigma=self.sigma, phi=self.phi, dx=self.grid_step_m
        )


# -- builder -------------------------------------------------------------------------------------


def _band(sec: Section) -> tuple[float, float]:
    raw = sec.raw("band_cycles_m", list(DEFAULT_BAND_CYCLES_M))
    if (
        not isinstance(raw, (list, tuple))
        or len(raw) != 2
        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in raw)
    ):
        raise sec.error("band_cycles_m", f"expected [n_low, n_high] in cycles/m, got {raw!r}")
    lo, hi = float(raw[0]), float(raw[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise sec.error("band_cycles_m", f"need 0 < n_low < n_high (finite), got {raw!r}")
    return lo, hi


def _intensity(sec: Section) -> tuple[str | None, float]:
    cls = None
    if not sec.has("class") and not sec.has("gd_n0_m3"):
        raise sec.error("class", f"missing: give class ({', '.join(CLASS_NAMES)}) or gd_n0_m3")
    if sec.has("class"):
        cls = sec.raw("class")
        if not isinstance(cls, str) or cls not in CLASS_NAMES:
            raise sec.error(
                "class",
                f"unknown ISO 8608 class {cls!r} (choose from {', '.join(CLASS_NAMES)}, "
                "or give gd_n0_m3)",
            )
    if sec.has("gd_n0_m3"):
        value = sec.positive("gd_n0_m3")
        if cls is not None:
            lower, upper = class_limits(cls)
            if not lower <= value <= upper:
                raise sec.error(
                    "gd_n0_m3",
                    f"{value:g} m^3 is outside class {cls} "
                    f"({lower:g} to {upper:g} m^3, n form at n0 = 0.1 cycles/m)",
                )
        return cls, value
    return cls, class_gd_n0(cls)


def build_iso8608(sec: Section, common: Common) -> RoadProfile:
    """The random road of a ``type: iso8608`` description section.

    Args:
        sec: the description's keys.
        common: the keys every road shares (speed, description, seed override).

    Returns:
        The road profile.

    Raises:
        ConfigError: a class or ``gd_n0_m3`` missing or out of the class limits, a value out of
            range.
    """
    generator = sec.string("generator", "harmonic", choices=("harmonic", "filtered_noise"))
    cls, gd_n0_m3 = _intensity(sec)
    waviness = sec.positive("waviness", 2.0)
    seed = sec.integer("seed", 0, minimum=0)
    if common.seed_override is not None:
        seed = common.seed_override
    lateral = sec.string("lateral", "identical", choices=LATERAL_MODES)
    fade = sec.non_negative("fade_in_m", 0.0)
    params: dict = {"generator": generator}
    if cls is not None:
        params["class"] = cls
    params.update(gd_n0_m3=gd_n0_m3, waviness=waviness)
    name = f"ISO 8608 class {cls}" if cls is not None else "ISO 8608 road"
    shared = {"seed": seed, "lateral": lateral, "fade_in_m": fade, "speed": common.speed}
    v = common.speed.nominal_m_s
    if generator == "harmonic":
        band = _band(sec)
        harmonics = sec.integer("harmonics", DEFAULT_HARMONICS, minimum=1)
        params.update(band_cycles_m=list(band), harmonics=harmonics)
        params.update(seed=seed, lateral=lateral, fade_in_m=fade)
        repeat = harmonics / (band[1] - band[0])
        auto = (
            f"{name} (Gd(n0) = {gd_n0_m3:g} m^3, w = {waviness:g}), {harmonics} harmonics over "
            f"{band[0]:g}-{band[1]:g} cycles/m (repeats every {repeat:.0f} m = {repeat / v:.1f} "
            "s), "
            f"seed {seed}, {lateral} left/right, {v:g} m/s"
        )
        return HarmonicIso8608(
            gd_n0_m3=gd_n0_m3,
            waviness=waviness,
            band_cycles_m=band,
            harmonics=harmonics,
            spec=common.spec(params),
            description=common.describe(auto),
            **shared,
        )
    if waviness != 2.0:
        raise sec.error(
            "waviness",
            f"the filtered_noise generator only produces w = 2 (got {waviness:g}); "
            "use generator: harmonic for other waviness",
        )
    for key in ("band_cycles_m", "harmonics"):
        if sec.has(key):
            raise sec.error(key, "only applies to generator: harmonic")
    cutoff = sec.positive("cutoff_cycles_m", DEFAULT_CUTOFF_CYCLES_M)
    dx = sec.positive("grid_step_m", DEFAULT_GRID_STEP_M)
    if dx * cutoff > 0.05:
        raise sec.error(
            "grid_step_m",
            f"{dx:g} m is too coarse for cutoff_cycles_m {cutoff:g} "
            "(need grid_step_m * cutoff_cycles_m <= 0.05)",
        )
    params.update(
        cutoff_cycles_m=cutoff, grid_step_m=dx, seed=seed, lateral=lateral, fade_in_m=fade
    )
    auto = (
        f"{name} (Gd(n0) = {gd_n0_m3:g} m^3, w = 2), filtered noise n00 = {cutoff:g} cycles/m on a "
        f"{dx:g} m grid, seed {seed}, {lateral} left/right, {v:g} m/s"
    )
    return FilteredNoiseIso8608(
        gd_n0_m3=gd_n0_m3,
        cutoff_cycles_m=cutoff,
        grid_step_m=dx,
        spec=common.spec(params),
        description=common.describe(auto),
        **shared,
    )


BUILDERS = {"iso8608": build_iso8608}
