"""The run configuration: one set of parameters shared by every node and the offline engine.

It is read from ROS 2 parameters (``--ros-args --params-file config/run/default.yaml``), from
the command line, or from a bag, and builds the model, road, controller and plant of a run.
:meth:`RunConfig.document` is the full resolved configuration (model, road and controller
specifications included, software version) that the plant publishes on the run-config topic,
so that a bag alone is enough to analyse and to reproduce the run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping

import yaml

from ride_sim import __version__
from ride_sim.core.controller import EXTERNAL
from ride_sim.core.errors import ConfigError

MODES = ("lockstep", "realtime")
OVERRUN_POLICIES = ("skip", "catch_up")
PASSIVE_NAMES = ("passive", "none", "")
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1  # a ROS 2 integer parameter

# What each run parameter means (the descriptors' descriptions, --help, the README and the comments of
# config/run/default.yaml all come from here; test/ride_sim/core/test_runconfig.py checks that they agree).
RUN_PARAMETER_DOCS = {
    "model": "shipped model name (config/models) or path to a model YAML",
    "model_set": "KEY=VALUE model overrides by dotted key, e.g. 'parameters.seat_x_m=-0.4' ([''] for none)",
    "road": "shipped road name (config/roads) or path to a road YAML",
    "road_seed": "random-road seed; -1: the road file's own seed",
    "road_speed_m_s": "vehicle speed over the road (m/s); 0: the road file's own speed",
    "controller": "passive, pid_seed, pid_tuned, skyhook, groundhook, lqr, a controller YAML path, or external "
                  "(no ride_sim controller: one of your own publishes the commands)",
    "rate_hz": "loop rate (Hz): one plant step, one measurement and one command per period",
    "duration_s": "simulated time of the run (s)",
    "mode": "lockstep (deterministic, as fast as the loop answers) or realtime (wall-clock rate)",
    "actuator_delay_steps": "the command answering measurement k acts in step k + this (>= 0; 0 only if the "
                            "controller's sensors do not depend on the force at once)",
    "tyre_lift_off": "tyres may leave the road (unilateral contact); false: linear tyre",
    "bump_stops": "suspension bump stops (stiff end stops beyond the free travel)",
    "sensors": "plant outputs published on /ride_sim/sensors besides the default set (ride-sim model info M "
               "--sensors) and what the controller reads, e.g. ['body.z.vel'] ([''] for none)",
    "sensor_models": "sensor models, 'SENSOR=PRESET' (mems_accelerometer, lvdt) or 'SENSOR={noise_density: "
                     "2e-4, bias: 0.01, quantisation: 0, lowpass_hz: 250, sample_rate_hz: 1000}' (SI units); [''] : "
                     "ideal sensors",
    "sensor_seed": "seed of the sensor models' noise (each sensor draws from its own stream)",
    "watchdog_timeout_s": "fail-safe passive (zero actuator force) after this long without a command (s); 0: "
                          "5 periods in realtime, 5 s of wall time in lockstep",
    "road_ahead_samples": "how many samples the road node publishes ahead of the plant",
    "road_block_samples": "road samples per /ride_sim/road message (<= road_ahead_samples)",
    "state_block_samples": "steps per /ride_sim/state and /ride_sim/outputs message (blocks; fewer messages "
                           "per step; the last block may be shorter)",
    "clock_period_steps": "/clock after every this many steps, and after the last (clock_period_steps + "
                          "road_block_samples - 1 <= road_ahead_samples)",
    "overrun_policy": "realtime: what the plant does with ticks whose deadline passed while it was late: skip "
                      "(take one step now, drop the missed ticks' deadlines and count them; sim time falls "
                      "behind wall time, and the summary says by how much) or catch_up (take every missed "
                      "step at once, sim time stays on wall time)",
    "realtime_priority": "realtime mode: SCHED_FIFO priority of the plant's threads; controller -1, recorder "
                         "-2, road -3 (0: normal scheduling; needs root or CAP_SYS_NICE)",
    "executor": "rclpy executor of the nodes: events (EventsExecutor) or single (SingleThreadedExecutor)",
    "run_id": "a name for the run, recorded in the bag ('' : none)",
}


@dataclass
class RunConfig:
    model: str = "quarter_car"
    model_set: list[str] = field(default_factory=list)  # KEY=VALUE overrides of the model
    road: str = "seed_sine_bump"
    road_seed: int = -1  # -1: the road's own seed
    road_speed_m_s: float = 0.0  # 0: the road's own speed
    controller: str = "passive"
    rate_hz: float = 1000.0
    duration_s: float = 5.0
    mode: str = "lockstep"
    actuator_delay_steps: int = 1
    tyre_lift_off: bool = False
    bump_stops: bool = False
    sensors: list[str] = field(default_factory=list)  # published besides default_sensors(model) and the controller's
    sensor_models: list[str] = field(default_factory=list)  # "SENSOR=PRESET" or "SENSOR={yaml mapping}" (ride_sim.core.sensors)
    sensor_seed: int = 0  # seed of the sensor models' noise
    watchdog_timeout_s: float = 0.0  # fail-safe passive after this long without a command (0: auto)
    road_ahead_samples: int = 200  # how far the road node publishes ahead of the plant
    road_block_samples: int = 50  # road samples per road message (bench section 3: blocks of 50 cost less CPU a step than 10)
    state_block_samples: int = 50  # steps per state and outputs message (likewise)
    clock_period_steps: int = 10  # publish /clock after every this many steps (and after the last)
    overrun_policy: str = "catch_up"  # realtime: skip or catch_up (see RUN_PARAMETER_DOCS)
    realtime_priority: int = 50  # realtime mode: SCHED_FIFO of the plant; controller -1, recorder -2, road -3 (0: off)
    executor: str = "events"
    run_id: str = ""

    def __post_init__(self) -> None:
        self.validate()

    # -- checks --------------------------------------------------------------------------------
    def validate(self, source: str = "run") -> None:
        def bad(key: str, message: str) -> ConfigError:
            return ConfigError(message, source=source, key=key)

        if not isinstance(self.watchdog_timeout_s, (int, float)) or not self.watchdog_timeout_s >= 0:
            raise bad("watchdog_timeout_s", f"must be >= 0 (0: automatic), got {self.watchdog_timeout_s!r}")
        for name in ("rate_hz", "duration_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise bad(name, f"must be a positive number, got {value!r}")
        if not isinstance(self.road_speed_m_s, (int, float)) or not math.isfinite(self.road_speed_m_s) or self.road_speed_m_s < 0:
            raise bad("road_speed_m_s", f"must be >= 0 (0: the road's own), got {self.road_speed_m_s!r}")
        if self.mode not in MODES:
            raise bad("mode", f"unknown mode '{self.mode}' (choose from {', '.join(MODES)})")
        if isinstance(self.actuator_delay_steps, bool) or not isinstance(self.actuator_delay_steps, int) \
                or self.actuator_delay_steps < 0:
            raise bad("actuator_delay_steps", f"must be a whole number >= 0, got {self.actuator_delay_steps!r}")
        if isinstance(self.road_ahead_samples, bool) or not isinstance(self.road_ahead_samples, int) \
                or self.road_ahead_samples < 1:
            raise bad("road_ahead_samples", f"must be a whole number >= 1, got {self.road_ahead_samples!r}")
        if isinstance(self.road_block_samples, bool) or not isinstance(self.road_block_samples, int) \
                or not 1 <= self.road_block_samples <= self.road_ahead_samples:
            raise bad("road_block_samples", f"must be a whole number 1-{self.road_ahead_samples} (road_ahead_samples), "
                                            f"got {self.road_block_samples!r}")
        if self.overrun_policy not in OVERRUN_POLICIES:
            raise bad("overrun_policy", f"unknown overrun policy '{self.overrun_policy}' (choose from "
                                        f"{', '.join(OVERRUN_POLICIES)})")
        if isinstance(self.state_block_samples, bool) or not isinstance(self.state_block_samples, int) \
                or self.state_block_samples < 1:
            raise bad("state_block_samples", f"must be a whole number >= 1, got {self.state_block_samples!r}")
        if isinstance(self.clock_period_steps, bool) or not isinstance(self.clock_period_steps, int) \
                or self.clock_period_steps < 1:
            raise bad("clock_period_steps", f"must be a whole number >= 1, got {self.clock_period_steps!r}")
        if self.clock_period_steps + self.road_block_samples - 1 > self.road_ahead_samples:
            # the road follows /clock and sends whole blocks only: between two clock messages the
            # plant takes clock_period_steps steps, all of whose road samples must already be out
            raise bad("clock_period_steps", f"{self.clock_period_steps} with road_block_samples "
                                            f"{self.road_block_samples} is more than road_ahead_samples "
                                            f"({self.road_ahead_samples}) allows (clock_period_steps + "
                                            "road_block_samples - 1 <= road_ahead_samples): the plant would wait "
                                            "for the road")
        if isinstance(self.realtime_priority, bool) or not isinstance(self.realtime_priority, int) \
                or not (self.realtime_priority == 0 or 4 <= self.realtime_priority <= 99):
            raise bad("realtime_priority", f"must be 0 (normal scheduling) or 4-99, got {self.realtime_priority!r}")
        if isinstance(self.sensor_seed, bool) or not isinstance(self.sensor_seed, int) or self.sensor_seed < 0:
            raise bad("sensor_seed", f"must be a whole number >= 0, got {self.sensor_seed!r}")
        if isinstance(self.road_seed, bool) or not isinstance(self.road_seed, int) or self.road_seed < -1:
            raise bad("road_seed", f"must be a whole number >= 0 (-1: the road's own seed), got {self.road_seed!r}")
        for f in fields(self):  # every node reads them as ROS 2 integer parameters: 64-bit
            value = getattr(self, f.name)
            if isinstance(value, int) and not isinstance(value, bool) and not INT64_MIN <= value <= INT64_MAX:
                raise bad(f.name, f"{value} does not fit a 64-bit integer (at most {INT64_MAX:,} = 2^63 - 1, "
                                  "what a ROS 2 integer parameter holds)")
        if self.executor not in ("events", "single"):
            raise bad("executor", f"unknown executor '{self.executor}' (choose from events, single)")
        if round(self.duration_s * self.rate_hz) < 1:
            raise bad("duration_s", f"{self.duration_s} s at {self.rate_hz} Hz is not one step")

    def sensor_model_map(self) -> dict[str, Any]:
        """``sensor_models`` as {sensor name: preset name or mapping} (one-line errors)."""
        from ride_sim.core.config import safe_load_text

        models: dict[str, Any] = {}
        for entry in self.sensor_models:
            name, sep, spec = entry.partition("=")
            name, spec = name.strip(), spec.strip()
            if not sep or not name or not spec:
                raise ConfigError(f"expected SENSOR=PRESET or SENSOR={{mapping}}, got '{entry}'", source="run",
                                  key="sensor_models")
            value = safe_load_text(spec, f"sensor_models {name}") if spec.startswith("{") else spec
            models[name] = value
        return models

    def build_sensor_stage(self, sensor_names):
        """The run's sensor models over ``sensor_names`` (None when every sensor is ideal)."""
        from ride_sim.core.sensors import SensorStage

        models = self.sensor_model_map()
        return SensorStage(sensor_names, models, self.rate_hz, self.sensor_seed) if models else None

    @property
    def has_controller(self) -> bool:
        """Whether commands are expected: a shipped or file controller, or an external one."""
        return self.controller not in PASSIVE_NAMES

    @property
    def external_controller(self) -> bool:
        """``controller: external``: ride_sim starts no controller; another process sends the commands."""
        return self.controller == EXTERNAL

    @property
    def watchdog_s(self) -> float:
        """The watchdog timeout in force: as set, or automatic (0): five periods in realtime;
        five seconds of wall time in lockstep, where no wall-clock rate exists and a busy machine
        (stalls over 1 s were seen on a loaded 2-core one) must not be mistaken for a lost
        controller: lockstep is about determinism."""
        if self.watchdog_timeout_s > 0:
            return float(self.watchdog_timeout_s)
        return 5.0 / self.rate_hz if self.mode == "realtime" else 5.0

    def priority_of(self, node: str) -> int:
        """SCHED_FIFO priority of a node's threads in realtime mode (0: normal scheduling).

        Every thread of the node, the middleware's included. The plant (the loop) highest, then
        the controller that answers it, the road, which works ``road_ahead_samples`` ahead and
        can wait a little, and the recorder lowest: in realtime no writer waits for it (keep-last
        writers, per-step topics read best effort, ride_sim.ros.qos.recorder_qos), and a recorder
        that catches up on seconds of messages after a stall must not starve the road
        (bench/DESIGN_NOTES.md, "A stopped recorder and the realtime loop"). Lockstep: 0
        (SCHED_FIFO made lockstep slower; bench/DESIGN_NOTES.md). While such a run lasts, the
        machine's other processes get what the loop leaves.
        """
        if self.mode != "realtime" or self.realtime_priority <= 0:
            return 0
        return self.realtime_priority - {"plant": 0, "controller": 1, "road": 2, "recorder": 3}[node]

    def clock_due(self, k: int) -> bool:
        """Whether /clock is published after step k (0-based): every ``clock_period_steps`` steps and after the last."""
        return (k + 1) % self.clock_period_steps == 0 or k + 1 >= self.n_steps

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s * self.rate_hz))

    @property
    def seed(self) -> int | None:
        return None if self.road_seed < 0 else int(self.road_seed)

    @property
    def speed(self) -> float | None:
        return None if self.road_speed_m_s <= 0 else float(self.road_speed_m_s)

    # -- conversions ---------------------------------------------------------------------------
    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "run", *, strict: bool = True) -> "RunConfig":
        known = set(cls.names())
        unknown = [k for k in data if k not in known]
        if strict and unknown:
            raise ConfigError(f"unknown key (allowed: {', '.join(sorted(known))})", source=source, key=unknown[0])
        values = {k: v for k, v in data.items() if k in known}
        defaults = cls.__dataclass_fields__
        for key, value in list(values.items()):
            default = defaults[key].default
            if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
                values[key] = float(value)
            if key in ("model_set", "sensors", "sensor_models"):
                if value in (None, ""):
                    values[key] = []
                elif not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                    raise ConfigError(f"expected a list of strings, got {value!r}", source=source, key=key)
                else:
                    values[key] = [v for v in value if v]
        try:
            config = cls(**values)
        except TypeError as exc:
            raise ConfigError(str(exc), source=source) from None
        config.validate(source)
        return config

    def to_mapping(self) -> dict[str, Any]:
        return asdict(self)

    def ros_parameters(self) -> dict[str, Any]:
        """As ROS parameters (empty lists become [''] so the parameter type stays string array)."""
        params = self.to_mapping()
        for key in ("model_set", "sensors", "sensor_models"):
            params[key] = list(params[key]) or [""]
        return params

    # -- building ------------------------------------------------------------------------------
    def build_model(self):
        from ride_sim.core.config import parse_overrides
        from ride_sim.core.model import load_model

        return load_model(self.model, parse_overrides(self.model_set))

    def build_plant(self, model):
        from ride_sim.core.plant import Plant

        return Plant(model, self.rate_hz, tyre_lift_off=self.tyre_lift_off, bump_stops=self.bump_stops)

    def sensor_names(self, model, controller) -> list[str]:
        """What the plant publishes on the sensor topic: the default set, the run's ``sensors`` and
        the controller's.

        ``actuator_delay_steps: 0`` with a controller: the measurement is sent before the step's
        force exists (``PlantLoop.measure``), so it holds only signals that do not depend on that
        force (plant feedthrough zero): default sensors that do (a body's acceleration) are left
        out (they stay on the state and outputs topics); a controller or ``sensors`` entry that
        does is refused with one line (the offline engine takes some of those, see
        ``engine.zero_delay_refusal``; a controller in another process cannot).
        """
        forced = self.force_dependent_sensors(model, controller)
        names = [n for n in default_sensors(model) if n not in forced]
        for name in [*self.sensors, *controller.sensor_names]:
            model.output_index(name)  # refuse unknown names here, with the list to choose from
            if name in forced:
                who = "the controller reads" if name in controller.sensor_names else "sensors asks for"
                raise ConfigError(f"0 in the co-simulation: {who} '{name}', which depends on the force of actuator "
                                  f"'{forced[name]}' in the same step, and the measurement is sent before that "
                                  f"force exists; use 1 or more", source="run", key="actuator_delay_steps")
            if name not in names:
                names.append(name)
        return names

    def force_dependent_sensors(self, model, controller) -> dict[str, str]:
        """With delay 0 and a controller: {output name: actuator} for every output that depends on
        the force of an actuator the controller commands in the same step (empty otherwise)."""
        if self.actuator_delay_steps != 0 or not self.has_controller or not model.actuators:
            return {}
        import numpy as np

        D = model.state_space()[3]
        actuators = list(getattr(controller, "actuator_names", ()) or ())
        cols = [model.input_index(f"actuator.{a}.force") for a in actuators]
        if not cols:
            return {}
        rows = np.abs(D[:, cols]) > 0
        return {name: actuators[int(np.argmax(rows[i]))] for i, name in enumerate(model.output_names) if rows[i].any()}

    def document(self, model, road, controller) -> dict[str, Any]:
        """Everything about the run, resolved: enough to analyse and reproduce it from a bag.

        ``model``, ``road`` and ``controller`` are the run's, as built once by the caller
        (:func:`ride_road.road_for_run`, :func:`ride_controller.controller_for_run`)."""
        spec = getattr(controller, "spec", None)
        return {
            "ride_sim_version": __version__,
            "run": self.to_mapping(),
            "model_spec": model.spec,
            "model_name": model.name,
            "road_spec": getattr(road, "spec", None),
            "road_description": getattr(road, "description", ""),
            "controller_spec": spec() if callable(spec) else spec,
            "controller_name": getattr(controller, "name", self.controller),
            "sensors": self.sensor_names(model, controller),
            "sensor_models": (lambda st: st.config() if st is not None else None)(
                self.build_sensor_stage(self.sensor_names(model, controller))),
            "actuators": list(controller.actuator_names),
            "contacts": [c.name for c in model.contacts],
            "dof_names": model.dof_names,
            "output_names": model.output_names,
            "input_names": model.input_names,
        }



def default_sensors(model) -> list[str]:
    """What a test vehicle carries: an accelerometer on every body, a gyro per rotation, a
    travel sensor on every suspension and seat link."""
    names = []
    for body in model.bodies:
        names.append(f"{body.name}.z.acc")
        for coord in body.coordinates[1:]:
            names.append(f"{body.name}.{coord}.vel")
    for link in model.links:
        if link.kind in ("suspension", "seat"):
            names.append(f"{link.name}.deflection")
    return names


def dump_document(document: Mapping[str, Any]) -> str:
    return yaml.safe_dump(dict(document), sort_keys=False, default_flow_style=None, width=120)


def load_document(text: str, source: str = "run_config") -> dict[str, Any]:
    from ride_sim.core.config import safe_load_text

    # a bag is input: its run configuration gets the same limits as any file (aliases, depth, size)
    data = safe_load_text(text, source)
    if not isinstance(data, dict) or "run" not in data:
        raise ConfigError("not a ride_sim run configuration", source=source)
    return data
