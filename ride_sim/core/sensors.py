"""Sensor models: what a real sensor adds to a plant output before a controller reads it.

Per sensor (a plant output name), once per loop sample k (rate f_s), in this order:

1. white noise of one-sided PSD ``noise_density``^2 (unit/sqrt(Hz)), added before the low-pass;
2. first-order low-pass at ``lowpass_hz`` (None: none), exact for the held signal, with the
   noise filtered as continuous white noise (r.m.s. :func:`noise_rms`); without a low-pass the
   noise is white up to f_s / 2;
3. ``bias`` (the output's SI unit);
4. sample and hold at ``sample_rate_hz`` (None: every loop sample; it must divide f_s);
5. quantisation to multiples of ``quantisation`` (0: none).

Every sensor draws its noise from its own stream, seeded by (``seed``, its name), so its readings
do not depend on which other sensors a run has and the offline engine and the plant node read the
same numbers. Without a sensor model a reading is the plant output itself, bit for bit.
Presets: :data:`SENSOR_PRESETS` (provenance next to them). The equations of each stage:
docs/MODELS.md, "Sensor models: the equations".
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
    """What one sensor adds to its plant output (all off by default); see the module docstring.

    Attributes:
        noise_density: one-sided noise density, unit/sqrt(Hz).
        bias: constant offset, the output's SI unit.
        quantisation: the read-out step, the output's unit; 0: none.
        lowpass_hz: first-order cut-off in Hz; None: none.
        sample_rate_hz: the sensor's own sample rate in Hz; None: the loop rate.
        preset: the preset this model came from, if any.
    """

    noise_density: float = 0.0  # unit / sqrt(Hz), one-sided
    bias: float = 0.0  # unit
    quantisation: float = 0.0  # unit (step); 0: none
    lowpass_hz: float | None = None  # first-order cut-off; None: none
    sample_rate_hz: float | None = None  # None: the loop rate
    preset: str | None = None

    def describe(self) -> dict:
        """The model as a mapping of its set fields (None values left out), for run metadata."""
        return {k: v for k, v in asdict(self).items() if v is not None}


#: Provenance (docs/HARDWARE_PRESETS.md has the table). ``mems_accelerometer``: Analog Devices
#: ADXL357 on its +-10 g range (a vehicle body or wheel exceeds the +-2 g of the lower-noise
#: ADXL355). [L] noise spectral density 75 ug/sqrt(Hz), all axes (ADXL356/ADXL357 data sheet, Rev.
#: A, Analog Devices 2017-2020, features list) = 7.35e-4 m/s^2/sqrt(Hz); [L] 20-bit output,
#: sensitivity 51 200 LSB/g typical at +-10 g (the data sheet's table as quoted by Analog Devices
#: EngineerZone, https://ez.analog.com/cn/mems/f/q-a/104360/about-adxl357-output): a step of 19.5 ug
#: = 1.92e-4 m/s^2. [A] its digital low-pass at a quarter of a 1 kHz output data rate (250 Hz), read
#: at 1 kHz; bias 0 (the data sheet gives a zero-g offset spread and a drift of at most 0.75
#: mg/degC, not one value: set ``bias`` to study one). ``lvdt``: [L] an LVDT's resolution is limited
#: only by its signal conditioner's noise and the read-out (Macro Sensors, "The difference between
#: LVDT resolution and repeatability",
#: https://www.automation.com/article/the-difference-between-lvdt-resolution-and-repeata); [L] a
#: monolithic conditioner (AD698, Analog Devices data sheet Rev. B) is linear to 0.05 % of full
#: scale (not modelled: a static gain error). [A] the numbers: a 16-bit converter over +-100 mm
#: (3.05 um per step), noise 0.01 % of full scale = 10 um rms at the output of the conditioner's 250
#: Hz first-order low-pass (density 1e-5 / sqrt(pi 250 / 2) = 5.05e-7 m/sqrt(Hz) over its noise
#: bandwidth of 393 Hz; with the 3.05 um steps a reading's noise is 10.04 um rms).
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
    """A sensor model from a preset name or a mapping of the :class:`SensorModel` keys.

    Args:
        value: a SensorModel, a preset name, or a mapping (optionally ``preset`` plus changes).
        key: the configuration key that errors name.

    Returns:
        The sensor model.

    Raises:
        ConfigError: an unknown preset or key, or a value that is not a finite number in range.
    """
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
    """The r.m.s. of a sensor's noise at its low-pass output.

    That is noise_density * sqrt(pi f_c / 2), continuous white noise through the first-order filter.
    Without a low-pass it depends on the loop rate (noise_density * sqrt(f_s / 2)), and this returns
    inf (an unbounded band); 0 without noise.
    """
    if not model.noise_density:
        return 0.0
    if not model.lowpass_hz:
        return math.inf
    return model.noise_density * math.sqrt(math.pi * model.lowpass_hz / 2.0)


class SensorStage:
    """The sensor models of one run, applied to the sensor values in ``sensor_names`` order.

    Args:
        sensor_names: the plant outputs the controller reads, in order.
        models: sensor name -> a preset name, a mapping or a SensorModel; None: ideal sensors.
        rate_hz: the loop rate in Hz.
        seed: the run's seed; each sensor's noise stream is seeded by (seed, its name).

    Raises:
        ConfigError: a model for a sensor the run does not have, a bad model, or a sensor rate that
            does not divide the loop rate.
    """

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
                        f"{m.sample_rate_hz:g} Hz does not divide the loop rate "
                        f"{self.rate_hz:g} Hz",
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
        """Whether any sensor has a model (False: readings are the outputs unchanged)."""
        return bool(self._entries)

    def reset(self) -> None:
        """Restart every sensor's noise stream, filter and hold at step 0."""
        self._k = 0
        self._state = {}
        for entry in self._entries:
            name = entry[1]
            rng = np.random.default_rng([self.seed, zlib.crc32(name.encode())])
            self._state[name] = {"rng": rng, "filtered": None, "noise": None, "held": 0.0}

    def apply(self, values: np.ndarray) -> np.ndarray:
        """The readings for one loop sample; call once per sample, in step order.

        Args:
            values: shape (len(sensor_names),), the true plant outputs (SI units); not changed.

        Returns:
            A new array of the same shape: the readings.
        """
        out = np.array(values, dtype=float, copy=True)
        for i, name, m, a, sigma, hold, start in self._entries:
            st = self._state[name]
            x = out[i]
            if a is not None:
                if st["filtered"] is None:
                    st["filtered"] = x  # starts settled on the first value (at rest: 0)
                    # the noise starts stationary
                    st["noise"] = start * st["rng"].standard_normal() if sigma else 0.0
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
