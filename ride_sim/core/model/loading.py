"""Reading a model: YAML description (includes, ``${parameter}`` references, overrides) to a Model.

:func:`load_model` (a shipped name or a path) and :func:`build_model` (a mapping) check every
key and value with one-line errors naming the key (unknown keys refused, physical values within
:data:`~ride_sim.core.model.schema.PLAUSIBLE_RANGES`), then assemble the
:class:`~ride_sim.core.model.assembly.Model`.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any, Mapping

from ride_sim.core import config as cfg
from ride_sim.core.contact import Contact
from ride_sim.core.errors import ConfigError
from ride_sim.core.model.assembly import Model
from ride_sim.core.model.schema import (
    ACTUATOR_PRESETS,
    BODY_GROUPS,
    DYNAMICS_KINDS,
    LINK_KINDS,
    OPTIONAL_ACTUATOR_KEYS,
    PLAUSIBLE_RANGES,
    SEMI_ACTIVE_PRESETS,
    Actuator,
    ActuatorDynamics,
    Body,
    BumpStop,
    Link,
    Point,
    SemiActive,
)
from ride_sim.core.model_spec import expand_includes

_PARAM_RE = re.compile(r"^\$\{([A-Za-z_][A-Za-z0-9_]*)\}$")


def _plausible(s: cfg.Section, name: str) -> float:
    """A physical value of the model within :data:`PLAUSIBLE_RANGES` (else one line naming it)."""
    lo, hi, unit = PLAUSIBLE_RANGES[name]
    value = s.number(name)
    if not lo <= value <= hi:
        raise s.error(
            name,
            f"{value:g} {unit} is outside the plausible range {lo:g}-{hi:g} {unit} (a typo or a "
            "unit mistake?)",
        )
    return value


def _substitute(value: Any, parameters: Mapping[str, float], source: str, key: str) -> Any:
    if isinstance(value, str):
        match = _PARAM_RE.match(value.strip())
        if match:
            name = match.group(1)
            if name not in parameters:
                raise ConfigError(f"refers to unknown parameter '{name}'", source=source, key=key)
            return parameters[name]
        return value
    if isinstance(value, Mapping):
        return {
            k: _substitute(v, parameters, source, f"{key}.{k}" if key else str(k))
            for k, v in value.items()
        }
    if isinstance(value, list):
        return [_substitute(v, parameters, source, f"{key}[{i}]") for i, v in enumerate(value)]
    return value


def apply_overrides(
    data: dict, overrides: Mapping[str, Any] | None, source: str = "override"
) -> dict:
    """Set dotted keys (``links.seat.stiffness_n_m``) in a description; the key must exist."""
    if not overrides:
        return data
    data = copy.deepcopy(data)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(
                    f"no such key '{'.'.join(parts[: i + 1])}' to override",
                    source=source,
                    key=dotted,
                )
            node = node[part]
        optional = parts[0] == "parameters" or (
            parts[0] == "actuators" and len(parts) == 3 and parts[-1] in OPTIONAL_ACTUATOR_KEYS
        )
        if not isinstance(node, dict) or (parts[-1] not in node and not optional):
            raise ConfigError("no such key to override", source=source, key=dotted)
        old = node.get(parts[-1])
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            # a mapping replaces the whole entry: one that lacks keys would drop them silently
            missing = [str(k) for k in old if k not in value]
            if missing:
                one = next(iter(value), None)
                hint = (
                    f"--set {dotted}.{one}=..." if one is not None else f"--set {dotted}.KEY=VALUE"
                )
                raise ConfigError(
                    f"a mapping replaces the whole entry, and this one lacks {', '.join(missing)}: "
                    f"give every key, or set one key alone ({hint})",
                    source=source,
                    key=f"--set {dotted}",
                )
        node[parts[-1]] = value
    return data


class _Parser:
    def __init__(self, data: dict, source: str):
        self.source = source
        root = cfg.Section(data, source=source)
        self.name = root.string("name", Path(source).stem)
        self.description = root.string("description", "")
        params = root.section("parameters", {})
        self.parameters = {str(p): params.number(str(p)) for p in params.data}
        resolved = _substitute(
            {k: v for k, v in data.items() if k != "parameters"}, self.parameters, source, ""
        )
        root = cfg.Section(resolved, source=source)
        for key in ("name", "description", "include"):
            root.raw(key, None)
        self.bodies = self._bodies(root)
        self.contacts = self._contacts(root)
        self.links = self._links(root)
        self.actuators = self._actuators(root)
        self.point_outputs = self._outputs(root)
        root.finish()

    # -- sections ------------------------------------------------------------------------------
    def _bodies(self, root: cfg.Section) -> list[Body]:
        bodies = []
        entries = root.sections("bodies")
        if not entries:
            raise root.error("bodies", "at least one body is needed")
        for name, s in entries.items():
            mass = _plausible(s, "mass_kg")
            pitch = _plausible(s, "pitch_inertia_kg_m2") if s.has("pitch_inertia_kg_m2") else None
            roll = _plausible(s, "roll_inertia_kg_m2") if s.has("roll_inertia_kg_m2") else None
            group = s.string("group", "vehicle", choices=BODY_GROUPS)
            label = s.string("label", name.replace("_", " "))
            s.finish()
            bodies.append(Body(name, mass, pitch, roll, group, label))
        return bodies

    def _contacts(self, root: cfg.Section) -> list[Contact]:
        contacts = []
        for name, s in root.sections("contacts", {}).items():
            contacts.append(Contact(name=name, x_m=s.number("x_m", 0.0), y_m=s.number("y_m", 0.0)))
            s.finish()
        return contacts

    def _point(self, s: cfg.Section, key: str) -> Point:
        value = s.raw(key)
        body_names = {b.name: b for b in self.bodies}
        contact_names = {c.name for c in self.contacts}
        if isinstance(value, str):
            if value.startswith("road."):
                contact = value[len("road.") :]
                if contact not in contact_names:
                    raise s.error(
                        key,
                        f"unknown road contact '{contact}' "
                        f"(contacts: {', '.join(sorted(contact_names)) or 'none'})",
                    )
                return Point(None, contact)
            if value not in body_names:
                raise s.error(key, f"unknown body '{value}' (bodies: {', '.join(body_names)})")
            return Point(value, None)
        ps = s.section(key)
        body = ps.string("body")
        if body not in body_names:
            raise ps.error("body", f"unknown body '{body}' (bodies: {', '.join(body_names)})")
        x = ps.number("x_m", 0.0)
        y = ps.number("y_m", 0.0)
        ps.finish()
        b = body_names[body]
        if x and b.pitch_inertia_kg_m2 is None:
            raise ps.error(
                "x_m",
                f"body '{body}' has no pitch DOF, so a longitudinal offset has no effect; "
                f"remove it or give the body pitch_inertia_kg_m2",
            )
        if y and b.roll_inertia_kg_m2 is None:
            raise ps.error(
                "y_m",
                f"body '{body}' has no roll DOF, so a lateral offset has no effect; "
                f"remove it or give the body roll_inertia_kg_m2",
            )
        return Point(body, None, x, y)

    def _links(self, root: cfg.Section) -> list[Link]:
        links = []
        entries = root.sections("links")
        for name, s in entries.items():
            lower = self._point(s, "lower")
            upper = self._point(s, "upper")
            k = _plausible(s, "stiffness_n_m")
            c = _plausible(s, "damping_n_s_m")
            kind = s.string("kind", "other", choices=LINK_KINDS)
            stop = None
            if s.has("bump_stop"):
                bs = s.section("bump_stop")
                stop = BumpStop(
                    bs.positive("compression_clearance_m"),
                    bs.positive("rebound_clearance_m"),
                    _plausible(bs, "stiffness_n_m"),
                )
                bs.finish()
            s.finish()
            if upper.contact is not None:
                raise s.error("upper", "a road contact can only be the lower end of a link")
            if kind == "tyre" and lower.contact is None:
                raise s.error(
                    "lower", "a tyre link must have a road contact (road.<name>) as its lower end"
                )
            if lower.contact is None and lower.body == upper.body:
                raise s.error("upper", "a link must join two different bodies")
            links.append(Link(name, lower, upper, k, c, kind, stop))
        return links

    def _actuators(self, root: cfg.Section) -> list[Actuator]:
        actuators = []
        for name, s in root.sections("actuators", {}).items():
            lower = self._point(s, "lower")
            upper = self._point(s, "upper")
            limit = s.positive("force_limit_n")
            rate = s.positive("rate_limit_n_s", math.inf) if s.has("rate_limit_n_s") else math.inf
            dynamics = self._dynamics(s) if s.has("dynamics") else None
            semi = self._semi_active(s) if s.has("semi_active") else None
            if semi is not None and dynamics is not None:
                raise s.error(
                    "dynamics",
                    "a semi-active damper has its own response time (semi_active."
                    "response_time_s): remove dynamics",
                )
            s.finish()
            if lower.contact is not None or upper.contact is not None:
                raise s.error("lower", "an actuator acts between two bodies, not on the road")
            actuators.append(Actuator(name, lower, upper, limit, rate, dynamics, semi))
        return actuators

    def _semi_active(self, s: cfg.Section) -> SemiActive | None:
        value = s.raw("semi_active")
        if value is None or value is False:
            return None
        if isinstance(value, str):
            if value not in SEMI_ACTIVE_PRESETS:
                raise s.error(
                    "semi_active",
                    f"unknown preset '{value}' (presets: {', '.join(SEMI_ACTIVE_PRESETS)}; "
                    "or a mapping c_min_n_s_m, c_max_n_s_m, response_time_s)",
                )
            return SEMI_ACTIVE_PRESETS[value]
        d = s.section("semi_active")
        lo = d.non_negative("c_min_n_s_m")
        hi = d.positive("c_max_n_s_m")
        tau = d.non_negative("response_time_s")
        d.finish()
        if not lo <= hi:
            raise d.error("c_max_n_s_m", f"must be >= c_min_n_s_m ({lo:g}), got {hi:g}")
        return SemiActive(lo, hi, tau)

    def _dynamics(self, s: cfg.Section) -> ActuatorDynamics | None:
        value = s.raw("dynamics")
        if isinstance(value, str):
            if value == "ideal":
                return None
            if value not in ACTUATOR_PRESETS:
                raise s.error(
                    "dynamics",
                    f"unknown preset '{value}' (presets: ideal, {', '.join(ACTUATOR_PRESETS)}; "
                    "or a mapping with type first_order or second_order)",
                )
            return ACTUATOR_PRESETS[value]
        d = s.section("dynamics")
        kind = d.string("type", choices=DYNAMICS_KINDS)
        if kind == "ideal":
            d.finish()
            return None
        if kind == "first_order":
            out = ActuatorDynamics(kind, time_constant_s=d.positive("time_constant_s"))
        else:
            out = ActuatorDynamics(
                kind,
                bandwidth_hz=d.positive("bandwidth_hz"),
                damping_ratio=d.positive("damping_ratio"),
            )
        d.finish()
        return out

    def _outputs(self, root: cfg.Section) -> dict[str, Point]:
        outputs = {}
        for name, s in root.sections("outputs", {}).items():
            outputs[name] = self._point(s, "point")
            s.finish()
        return outputs


def build_model(
    data: dict,
    *,
    source: str = "model",
    path: Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Model:
    """Assemble a model from a description mapping (``include`` resolved relative to ``path``)."""
    data = expand_includes(dict(data), path)
    data = apply_overrides(data, overrides, source)
    parsed = _Parser(data, source)
    if not parsed.links:
        raise ConfigError("at least one link is needed", source=source, key="links")
    return Model(
        parsed.name,
        parsed.description,
        source,
        parsed.bodies,
        parsed.contacts,
        parsed.links,
        parsed.actuators,
        parsed.point_outputs,
        data,
    )


def load_model(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Model:
    """A shipped model by name (``quarter_car``) or a model file by path.

    Args:
        name_or_path: a name of ``config/models/`` or a path to a model YAML.
        overrides: {dotted key: value} applied to the description before it is built
            (``parameters.seat_x_m``, say); None: none.

    Raises:
        ConfigError: one line naming the file and key of anything wrong.
    """
    data, path = cfg.load("models", name_or_path)
    return build_model(data, source=str(path), path=path, overrides=overrides)


def shipped_models() -> list[str]:
    """The names of the shipped models (``config/models/*.yaml``), sorted."""
    return cfg.shipped_names("models")
