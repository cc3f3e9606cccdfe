"""The run configuration: one set of parameters shared by every node and the offline engine.

It is read from ROS 2 parameters (``--ros-args --params-file config/run/default.yaml``), from
the command line, or from a bag, and builds the model, road, controller and plant of a run.
:meth:`RunConfig.document` is the full resolved configuration (model, road and controller
specifications included, software version) that the plant publishes on the run-config topic,
so that a bag alone is enough to analyse and to reproduce the run.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import field, make_dataclass
from typing import Any, Mapping

import yaml

from ride_sim import __version__
from ride_sim.core import parameters as _table
from ride_sim.core.config import parse_overrides, yaml11_number
from ride_sim.core.controller import EXTERNAL
from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import INT64_MAX, INT64_MIN, MODES, OVERRUN_POLICIES  # noqa: F401 (re-exported)

PASSIVE_NAMES = ("passive", "none", "")

#: what each run parameter means (from the parameter table, ride_sim.core.parameters.RUN)
RUN_PARAMETER_DOCS = {p.name: p.description for p in _table.RUN}


class _RunConfigMethods:
    """What a run configuration does; its fields come from the parameter table (see RunConfig)."""

    def __post_init__(self) -> None:
        for p in _table.RUN:
            object.__setattr__(self, p.name, _table.normalise_run_value(p, getattr(self, p.name)))
        self.validate()

    # -- checks --------------------------------------------------------------------------------
    def validate(self, source: str = "run") -> None:
        """Check every field against the parameter table and parse ``model_set`` once.

        Raises:
            ConfigError: One line naming the first bad key and its value.
        """
        _table.check_run_values(self.to_mapping(), source)
        self._model_overrides = parse_overrides(self.model_set)

    @property
    def model_overrides(self) -> dict[str, Any]:
        """``model_set`` parsed (once, when the configuration was made): {dotted key: value}."""
        return dict(self._model_overrides)

    def sensor_model_map(self) -> dict[str, Any]:
        """``sensor_models`` as {sensor name: preset name or mapping} (one-line errors)."""
        from ride_sim.core.config import safe_load_text

        models: dict[str, Any] = {}
        for entry in self.sensor_models:
            name, sep, spec = entry.partition("=")
            name, spec = name.strip(), spec.strip()
            if not sep or not name or not spec:
                raise ConfigError(
                    f"expected SENSOR=PRESET or SENSOR={{mapping}}, got '{entry}'",
                    source="run",
                    key="sensor_models",
                )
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
        """``controller: external``: ride_sim starts no controller; another process commands."""
        return self.controller == EXTERNAL

    @property
    def watchdog_s(self) -> float:
        """The watchdog timeout in force, s: as set, or automatic (``watchdog_timeout_s`` 0).

        Automatic: five periods in realtime; five seconds of wall time in lockstep, where no
        wall-clock rate exists and a busy machine must not be mistaken for a lost controller:
        lockstep is about determinism (bench/DESIGN_NOTES.md, "ride_sim.core.runconfig: the
        lockstep watchdog").
        """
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
        return (
            self.realtime_priority - {"plant": 0, "controller": 1, "road": 2, "recorder": 3}[node]
        )

    def clock_due(self, k: int) -> bool:
        """Whether /clock is published after step k (0-based).

        After every ``clock_period_steps`` steps, and after the last.
        """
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
        """The run parameters' names, in table order."""
        return [p.name for p in _table.RUN]

    @classmethod
    def from_mapping(
        cls, data: Mapping[str, Any], source: str = "run", *, strict: bool = True
    ) -> "RunConfig":
        """A configuration from ``{run parameter: value}`` (missing keys: their defaults).

        Args:
            data: Run values, as a parameter file, the command line or a bag's document has them.
            source: Where they come from, for the messages.
            strict: Refuse a key that is no run parameter (else it is ignored).

        Raises:
            ConfigError: One line naming the first unknown or bad key and its value.
        """
        known = set(cls.names())
        unknown = [k for k in data if k not in known]
        if strict and unknown:
            raise ConfigError(
                f"unknown key (allowed: {', '.join(sorted(known))})", source=source, key=unknown[0]
            )
        values = {
            p.name: _table.normalise_run_value(p, data[p.name] if p.name in data else _default(p))
            for p in _table.RUN
        }
        _table.check_run_values(values, source)
        return cls(**values)

    def to_mapping(self) -> dict[str, Any]:
        """``{run parameter: value}`` (lists copied)."""
        return {p.name: copy.copy(getattr(self, p.name)) for p in _table.RUN}

    def ros_parameters(self) -> dict[str, Any]:
        """As ROS parameters (empty lists become [''] so the parameter type stays string array)."""
        return {p.name: _table.ros_value(p.type, getattr(self, p.name)) for p in _table.RUN}

    def physics_values(self) -> dict[str, Any]:
        """The run values the run's numbers depend on (the table's ``physics`` entries).

        ``model_set`` is given as its parsed mapping (numbers as floats), so that two spellings of
        one override (``2e5``, ``200000``) compare equal.
        """
        values = {name: getattr(self, name) for name in _table.PHYSICS}
        values["model_set"] = {
            key: _canonical(value) for key, value in sorted(self._model_overrides.items())
        }
        return values

    def physics_hash(self) -> str:
        """The configuration hash: SHA-256 (16 hex digits) of :meth:`physics_values` as JSON.

        The JSON is canonical (sorted keys, no spaces). The road and controller nodes compare
        theirs with the plant's run configuration.
        """
        text = json.dumps(
            self.physics_values(), sort_keys=True, default=repr, separators=(",", ":")
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def physics_differences(self, other: "RunConfig") -> list[str]:
        """The keys of :meth:`physics_values` whose values differ from ``other``'s (table order)."""
        mine, theirs = self.physics_values(), other.physics_values()
        return [k for k in mine if mine[k] != theirs[k]]

    def plant_mismatch(self, document_text: str) -> str | None:
        """Compare this configuration with the plant's (its run_config document, YAML text).

        Args:
            document_text: The plant's latched run configuration (:func:`dump_document`).

        Returns:
            None when the document's run has this configuration's :meth:`physics_hash`; else one
            line naming the keys that differ with both values (or why the document is unreadable).
        """
        try:
            theirs = type(self).from_mapping(
                load_document(document_text)["run"],
                strict=False,
                source="the plant's run configuration",
            )
        except ConfigError as exc:
            return f"the plant's run configuration cannot be read: {exc}"
        if theirs.physics_hash() == self.physics_hash():
            return None
        mine, plant = self.physics_values(), theirs.physics_values()
        keys = self.physics_differences(theirs)
        shown = "; ".join(f"{k}: plant {plant[k]!r}, this node {mine[k]!r}" for k in keys)
        return (
            f"the run configuration differs from the plant's (configuration hash "
            f"{self.physics_hash()}, the plant's {theirs.physics_hash()}) in {', '.join(keys)} "
            f"({shown}): refusing the run"
        )

    # -- building ------------------------------------------------------------------------------
    def build_model(self):
        """The run's model: ``model`` with the ``model_set`` overrides (parsed once, at creation).

        Build it once per process (:class:`ride_sim.app.scenario.Scenario`, or a node's own).
        """
        from ride_sim.core.model import load_model

        return load_model(self.model, self.model_overrides or None)

    def build_plant(self, model):
        """The run's :class:`~ride_sim.core.plant.Plant` of ``model`` at ``rate_hz``."""
        from ride_sim.core.plant import Plant

        return Plant(
            model, self.rate_hz, tyre_lift_off=self.tyre_lift_off, bump_stops=self.bump_stops
        )

    def sensor_names(self, model, controller) -> list[str]:
        """What the plant publishes on the sensor topic.

        The default set, the run's ``sensors`` and the controller's. With
        ``actuator_delay_steps: 0`` and a controller the measurement is sent before the step's
        force exists (``PlantLoop.measure``), so it holds only signals that do not depend on that
        force (plant feedthrough zero): default sensors that do (a body's acceleration) are left
        out (they stay on the state and outputs topics).

        Raises:
            ConfigError: an unknown name, or a controller or ``sensors`` entry that depends on the
                force in the same step with delay 0 (the offline engine takes some of those, see
                ``engine.zero_delay_refusal``; a controller in another process cannot).
        """
        forced = self.force_dependent_sensors(model, controller)
        names = [n for n in default_sensors(model) if n not in forced]
        for name in [*self.sensors, *controller.sensor_names]:
            model.output_index(name)  # refuse unknown names here, with the list to choose from
            if name in forced:
                who = (
                    "the controller reads"
                    if name in controller.sensor_names
                    else "sensors asks for"
                )
                raise ConfigError(
                    f"0 in the co-simulation: {who} '{name}', which depends on the force of "
                    f"actuator '{forced[name]}' in the same step, and the measurement is sent "
                    f"before that force exists; use 1 or more",
                    source="run",
                    key="actuator_delay_steps",
                )
            if name not in names:
                names.append(name)
        return names

    def force_dependent_sensors(self, model, controller) -> dict[str, str]:
        """Outputs that depend on a commanded force in the same step: {output name: actuator}.

        Only with ``actuator_delay_steps`` 0 and a controller (empty otherwise): every output
        that depends on the force of an actuator the controller commands.
        """
        if self.actuator_delay_steps != 0 or not self.has_controller or not model.actuators:
            return {}
        import numpy as np

        D = model.state_space()[3]
        actuators = list(getattr(controller, "actuator_names", ()) or ())
        cols = [model.input_index(f"actuator.{a}.force") for a in actuators]
        if not cols:
            return {}
        rows = np.abs(D[:, cols]) > 0
        return {
            name: actuators[int(np.argmax(rows[i]))]
            for i, name in enumerate(model.output_names)
            if rows[i].any()
        }

    def document(self, model, road, controller) -> dict[str, Any]:
        """Everything about the run, resolved: enough to analyse and reproduce it from a bag.

        ``model``, ``road`` and ``controller`` are the run's, as built once by the caller
        (:func:`ride_road.road_for_run`, :func:`ride_controller.controller_for_run`).
        """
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
                self.build_sensor_stage(self.sensor_names(model, controller))
            ),
            "actuators": list(controller.actuator_names),
            "contacts": [c.name for c in model.contacts],
            "dof_names": model.dof_names,
            "output_names": model.output_names,
            "input_names": model.input_names,
        }


def _canonical(value: Any) -> Any:
    """A model override's value for comparing: a number (``1.5e3`` too) as a float, as read."""
    value = yaml11_number(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


def _default(p: _table.Parameter) -> Any:
    return list(p.default) if isinstance(p.default, list) else p.default


def _field(p: _table.Parameter):
    python_type = {
        "bool": bool,
        "integer": int,
        "double": float,
        "string": str,
        "string array": list,
    }[p.type]
    if isinstance(p.default, list):
        return (p.name, python_type, field(default_factory=lambda p=p: list(p.default)))
    return (p.name, python_type, field(default=p.default))


#: The run configuration: one field per run parameter of the table (ride_sim.core.parameters.RUN),
#: with its default; made and checked against the table (a bad value: one line naming it).
RunConfig = make_dataclass(
    "RunConfig",
    [_field(p) for p in _table.RUN],
    bases=(_RunConfigMethods,),
    namespace={
        "__module__": __name__,
        "__doc__": "The run configuration: one field per run parameter of "
        "ride_sim.core.parameters.RUN (names, types, defaults and "
        "checks from there).",
    },
)


def default_sensors(model) -> list[str]:
    """The default sensors: what a test vehicle carries.

    An accelerometer on every body, a gyro per rotation, a travel sensor on every suspension and
    seat link.
    """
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
    """A run document (:meth:`RunConfig.document`) as YAML text, keys in their order."""
    return yaml.safe_dump(dict(document), sort_keys=False, default_flow_style=None, width=120)


def load_document(text: str, source: str = "run_config") -> dict[str, Any]:
    """A run document from YAML text (a bag's run configuration, say).

    Read with the limits of every ride_sim file (size, depth, aliases).

    Args:
        text: the YAML text.
        source: where it came from, for messages.

    Raises:
        ConfigError: the text is not valid YAML, or not a run document (no ``run`` key).
    """
    from ride_sim.core.config import safe_load_text

    # a bag is input: its run configuration gets the same limits as any file (aliases, depth, size)
    data = safe_load_text(text, source)
    if not isinstance(data, dict) or "run" not in data:
        raise ConfigError("not a ride_sim run configuration", source=source)
    return data
