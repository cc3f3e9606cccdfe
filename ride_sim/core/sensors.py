"""Sensor models: what a real sensor adds to a plant output before a controller reads it.

Per sensor (a plant output name), in this order, once per loop sample k (rate f_s, dt = 1/f_s):

1. white noise of one-sided power spectral density ``noise_density``^2 (``noise_density`` in
   unit/sqrt(Hz)), added to the true signal *before* the low-pass, as in a real sensor whose
   conditioner filters its own noise;
2. low-pass (``lowpass_hz`` f_c, first order; None: none): the true signal held over the sample
   (the plant's ZOH) filtered exactly, l_k+1 = a l_k + (1 - a) x_k, a = exp(-2 pi f_c dt), and the
   noise as continuous white noise through the same filter, sampled exactly: n_k+1 = a n_k + w_k,
   w_k Gaussian of variance s^2 (1 - a^2), so n is stationary (it starts so) with
   s = noise_density * sqrt(pi f_c / 2), the r.m.s. over the filter's noise bandwidth pi f_c / 2,
   whatever the loop rate. Without a low-pass the noise is a Gaussian sample of standard deviation
   noise_density * sqrt(f_s / 2) per loop sample (white up to f_s / 2);
3. bias (``bias``, in the output's SI unit);
4. sample and hold at ``sample_rate_hz`` (None: every loop sample; it must divide the loop rate):
   the reading changes only every f_s / sample_rate_hz loop samples;
5. quantisation (``quantisation``: the step, unit; 0: none): round to the nearest multiple.

Every sensor draws its noise from a stream of its own, seeded by (``seed``, its name), one draw
per loop sample (a filtered noise: one more for its start) whatever the other sensors are: a sensor's readings do not depend on which other
sensors a run has, so the offline engine and the plant node, calling :meth:`SensorStage.apply`
with the same values in the same order, read the same numbers. Defaults are off: without a
sensor model a reading is the plant output itself, bit for bit.

Presets: ``mems_accelerometer`` and ``lvdt`` (:data:`SENSOR_PRESETS`, provenance next to them).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import asdict, dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError

G_M_S2 = 9.80665


@dataclass(frozen=True)
class SensorModel:
    noise_density: float = 0.0  # unit / sqrt(Hz), one-sided
    bias: float = 0.0  # unit
    quantisation: float = 0.0  # unit (step); 0: none
    lowpass_hz: float | None = None  # first-order cut-off; None: none
    sample_rate_hz: float | None = None  # None: the loop rate
    preset: str | None = None

    def describe(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


#: Provenance (docs/HARDWARE_PRESETS.md has the table). ``mems_accelerometer``: Analog Devices
#: ADXL357 on its +-10 g range (a vehicle body or wheel exceeds the +-2 g of the lower-noise ADXL355).
#: [L] noise spectral density 75 ug/sqrt(Hz), all axes (ADXL356/ADXL357 data sheet, Rev. A,
#: Analog Devices 2017-2020, features list) = 7.35e-4 m/s^2/sqrt(Hz); [L] 20-bit output,
#: sensitivity 51 200 LSB/g typical at +-10 g (the data sheet's table as quoted by Analog Devices
#: EngineerZone, https://ez.analog.com/cn/mems/f/q-a/104360/about-adxl357-output): a step of
#: 19.5 ug = 1.92e-4 m/s^2. [A] its digital low-pass at a quarter of a 1 kHz output data rate
#: (250 Hz), read at 1 kHz; bias 0 (the data sheet gives a zero-g offset spread and a drift of at
#: most 0.75 mg/degC, not one value: set ``bias`` to study one).
#: ``lvdt``: [L] an LVDT's resolution is limited only by its signal conditioner's noise and the
#: read-out (Macro Sensors, "The difference between LVDT resolution and repeatability",
#: https://www.automation.com/article/the-difference-between-lvdt-resolution-and-repeata);
#: [L] a monolithic conditioner (AD698, Analog Devices data sheet Rev. B) is linear to 0.05 % of
#: full scale (not modelled: a static gain error). [A] the numbers: a 16-bit converter over
#: +-100 mm (3.05 um per step), noise 0.01 % of full scale = 10 um rms at the output of the
#: conditioner's 250 Hz first-order low-pass (density 1e-5 / sqrt(pi 250 / 2) = 5.05e-7 m/sqrt(Hz)
#: over its noise bandwidth of 393 Hz; with the 3.05 um steps a reading's noise is 10.04 um rms).
LVDT_NOISE_RMS_M = 1e-5  # [A] 0.01 % of 100 mm, r.m.s. after the 250 Hz low-pass
SENSOR_PRESETS = {
    "mems_accelerometer": SensorModel(
        noise_density=75e-6 * G_M_S2,
        quantisation=G_M_S2 / 51_200,
        lowpass_hz=250.0,
        sample_rate_hz=1000.0,
        preset="mems_accelerometer",
    ),
    "lvdt": SensorModel(
        noise_density=LVDT_NOISE_RMS_M / math.sqrt(math.pi * 250.0 / 2.0),
        quantisation=0.2 / 2**16,
        lowpass_hz=250.0,
        preset="lvdt",
    ),
}
_KEYS = ("noise_density", "bias", "quantisation", "lowpass_hz", "sample_rate_hz")


def parse_sensor_model(value: Any, key: str = "sensors") -> SensorModel:
    """A preset name, or a mapping of the SensorModel keys (optionally ``preset`` plus changes)."""
    if isinstance(value, SensorModel):
        return value
    if isinstance(value, str):
        if value not in SENSOR_PRESETS:
            raise ConfigError(
                f"unknown sensor preset '{value}' (presets: {', '.join(SENSOR_PRESETS)})", key=key
            )
        return SENSOR_PRESETS[value]
    if not isinstance(value, Mapping):
        raise ConfigError(f"expected a preset name or a mapping, got {value!r}", key=key)
    unknown = set(value) - set(_KEYS) - {"preset"}
    if unknown:
        raise ConfigError(
            f"unknown key '{sorted(unknown)[0]}' (keys: preset, {', '.join(_KEYS)})", key=key
        )
    base = parse_sensor_model(value["preset"], key) if "preset" in value else SensorModel()
    changes = {}
    for k in _KEYS:
        if k in value:
            v = value[k]
            if v is None and k in ("lowpass_hz", "sample_rate_hz"):
                changes[k] = None
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"must be a finite number, got {v!r}", key=f"{key}.{k}")
            if k != "bias" and v < 0 or k in ("lowpass_hz", "sample_rate_hz") and not v > 0:
                raise ConfigError(
                    f"must be {'positive' if k in ('lowpass_hz', 'sample_rate_hz') else '>= 0'}, "
                    f"got {v!r}",
                    key=f"{key}.{k}",
                )
            changes[k] = float(v)
    return replace(base, **changes)


def noise_rms(model: SensorModel) -> float:
    """The r.m.s. of a sensor's noise at its low-pass output, noise_density * sqrt(pi f_c / 2)
    (continuous white noise through the first-order filter); without a low-pass it depends on
    the loop rate (noise_density * sqrt(f_s / 2)) and this is inf (unbounded band)."""
    if not model.noise_density:
        return 0.0
    if not model.lowpass_hz:
        return math.inf
    return model.noise_density * math.sqrt(math.pi * model.lowpass_hz / 2.0)


class SensorStage:
    """The sensor models of one run, applied to the sensor values in ``sensor_names`` order."""

    def __init__(
        self,
        sensor_names: Sequence[str],
        models: Mapping[str, Any] | None,
        rate_hz: float,
        seed: int = 0,
    ):
        self.sensor_names = tuple(sensor_names)
        self.rate_hz = float(rate_hz)
        self.seed = int(seed)
        models = dict(models or {})
        unknown = [n for n in models if n not in self.sensor_names]
        if unknown:
            raise ConfigError(
                f"no sensor '{unknown[0]}' in this run (sensors: {', '.join(self.sensor_names)})",
                key="sensor_models",
            )
        self.models = {n: parse_sensor_model(m, f"sensor_models.{n}") for n, m in models.items()}
        dt = 1.0 / self.rate_hz
        self._entries = []
        for i, name in enumerate(self.sensor_names):
            m = self.models.get(name)
            if m is None:
                continue
            hold = 1
            if m.sample_rate_hz is not None:
                ratio = self.rate_hz / m.sample_rate_hz
                hold = int(round(ratio))
                if hold < 1 or abs(ratio - hold) > 1e-9 * ratio:
                    raise ConfigError(
                        f"{m.sample_rate_hz:g} Hz does not divide the loop rate {self.rate_hz:g} Hz",
                        key=f"sensor_models.{name}.sample_rate_hz",
                    )
            a = math.exp(-2.0 * math.pi * m.lowpass_hz * dt) if m.lowpass_hz else None
            if a is None:
                sigma = start = m.noise_density * math.sqrt(self.rate_hz / 2.0)  # white to f_s / 2
            else:  # filtered noise (module docstring): stationary s, innovation s sqrt(1 - a^2)
                start = noise_rms(m)
                sigma = start * math.sqrt(1.0 - a * a)
            self._entries.append([i, name, m, a, sigma, hold, start])
        self.reset()

    @property
    def active(self) -> bool:
        return bool(self._entries)

    def reset(self) -> None:
        self._k = 0
        self._state = {}
        for entry in self._entries:
            name = entry[1]
            rng = np.random.default_rng([self.seed, zlib.crc32(name.encode())])
            self._state[name] = {"rng": rng, "filtered": None, "noise": None, "held": 0.0}

    def apply(self, values: np.ndarray) -> np.ndarray:
        """The readings for one loop sample (a new array; ``values`` is not changed)."""
        out = np.array(values, dtype=float, copy=True)
        for i, name, m, a, sigma, hold, start in self._entries:
            st = self._state[name]
            x = out[i]
            if a is not None:
                if st["filtered"] is None:
                    st["filtered"] = x  # starts settled on the first value (at rest: 0)
                    st["noise"] = (
                        start * st["rng"].standard_normal() if sigma else 0.0
                    )  # stationary
                reading = st["filtered"] + st["noise"]
                st["filtered"] = a * st["filtered"] + (1.0 - a) * x
                if sigma:
                    st["noise"] = a * st["noise"] + sigma * st["rng"].standard_normal()
            else:
                reading = x + (sigma * st["rng"].standard_normal() if sigma else 0.0)
            reading = reading + m.bias
            if self._k % hold == 0:
                st["held"] = reading
            reading = st["held"]
            if m.quantisation:
                reading = m.quantisation * np.round(reading / m.quantisation)
            out[i] = reading
        self._k += 1
        return out

    def config(self) -> dict:
        """What goes into the run configuration: seed and every sensor's model."""
        return {"seed": self.seed, "models": {n: m.describe() for n, m in self.models.items()}}
