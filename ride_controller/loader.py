"""Controller descriptions (``config/controllers/*.yaml``) -> Controller objects for one model.

A description has ``type: passive | pid | skyhook | groundhook | lqr`` (plus optional ``name``
and ``description``) and the keys of its type; every key is checked and an unknown key is
refused with file and key named. One file may serve several model families with a ``models:``
map of complete descriptions: the entry used for a model is the one named exactly like the
model, else the longest key that is a prefix of the model name followed by ``_``, else the
structural family (``quarter_car``, ``half_car``, ``full_car`` for one, two, four contacts).
Any type but passive also takes ``semi_active: true`` (:mod:`ride_controller.semi_active`).
The schema of every type, with its defaults: ride_controller/README.md, "Controller files".
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

from ride_sim.core import config as cfg
from ride_sim.core.config import Section
from ride_sim.core.controller import PASSIVE_NAMES, ExternalController, PassiveController
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model

from ride_controller.closed_loop import build_closed_loop, check_stable, describe_controller
from ride_controller.common import actuator_limits, allocation, check_actuator, suspension_actuators
from ride_controller.hooks import hook_controller
from ride_controller.lqr import WEIGHT_GROUPS, expand_weights, lqr_controller
from ride_controller.pid import (
    ANTI_WINDUP,
    DEFAULT_DERIVATIVE_FILTER_S,
    DERIVATIVE_ON,
    INTEGRAL_METHODS,
    PIDController,
    PIDGains,
    PIDLoop,
)
from ride_controller.signals import measurement

TYPES = ("passive", "pid", "skyhook", "groundhook", "lqr")
STRUCTURAL_FAMILIES = {1: "quarter_car", 2: "half_car", 4: "full_car"}


def family_key(keys: list[str], model: Model) -> str | None:
    """Which ``models:`` entry serves ``model`` (see the module docstring), or None."""
    if model.name in keys:
        return model.name
    prefixes = [k for k in keys if model.name.startswith(k + "_")]
    if prefixes:
        return max(prefixes, key=len)
    structural = STRUCTURAL_FAMILIES.get(len(model.contacts))
    return structural if structural in keys else None


def _select(root: Section, model: Model) -> Section:
    """The section describing the controller for this model (the root, or one ``models`` entry)."""
    root.raw("name", None)
    root.raw("description", None)
    if not root.has("models"):
        return root
    entries = root.sections("models")
    root.finish()
    key = family_key(list(entries), model)
    if key is None:
        raise root.error(
            "models",
            f"no entry for model '{model.name}' ({len(model.contacts)} contacts); "
            f"entries: {', '.join(entries) or 'none'}",
        )
    section = entries[key]
    section.raw("description", None)
    return section


def _limit_rate(s: Section) -> bool:
    return s.boolean("limit_rate", True)


def _gains(s: Section) -> PIDGains:
    g = s.section("gains")
    gains = PIDGains(g.number("p", 0.0), g.number("i", 0.0), g.number("d", 0.0))
    g.finish()
    if gains.p == gains.i == gains.d == 0.0:
        raise s.error("gains", "all three gains are zero (use type: passive for no control)")
    return gains


def _loop_actuators(s: Section, model: Model) -> dict[str, float]:
    raw = s.raw("actuators")
    mode = s.string("allocate", "none", choices=("none", "heave", "pitch", "roll"))
    try:
        if isinstance(raw, str):
            if mode != "none":
                raise ConfigError(f"allocate: {mode} needs a list of actuators")
            return {check_actuator(model, raw): 1.0}
        if isinstance(raw, list):
            names = [check_actuator(model, str(a)) for a in raw]
            if len(set(names)) != len(names):
                raise ConfigError("an actuator is listed twice")
            if mode == "none":
                if len(names) != 1:
                    raise ConfigError(
                        "several actuators need allocate: heave | pitch | roll, or a {name: "
                        "factor} mapping"
                    )
                return {names[0]: 1.0}
            return dict(zip(names, allocation(model, names, mode).tolist()))
        if isinstance(raw, Mapping):
            if mode != "none":
                raise ConfigError(
                    "allocate goes with a list of actuators, not a {name: factor} mapping"
                )
            out = {}
            for name, factor in raw.items():
                check_actuator(model, str(name))
                if isinstance(factor, bool) or not isinstance(factor, (int, float)):
                    raise ConfigError(f"factor of '{name}' must be a number, got {factor!r}")
                out[str(name)] = float(factor)
            if not out:
                raise ConfigError("no actuator")
            return out
    except ConfigError as exc:
        raise s.error("actuators", exc.detail) from None
    raise s.error(
        "actuators", f"expected an actuator name, a list or a {{name: factor}} mapping, got {raw!r}"
    )


def _filter_settings(s: Section, defaults: dict) -> dict:
    out = dict(defaults)
    if s.has("integral"):
        out["integral"] = s.string("integral", choices=INTEGRAL_METHODS)
    if s.has("derivative_on"):
        out["derivative_on"] = s.string("derivative_on", choices=DERIVATIVE_ON)
    if s.has("derivative_filter_s") and s.has("derivative_filter_n"):
        raise s.error(
            "derivative_filter_n", "give derivative_filter_s or derivative_filter_n, not both"
        )
    if s.has("derivative_filter_s"):
        out["derivative_filter_s"] = s.non_negative("derivative_filter_s")
        out["derivative_filter_n"] = None
    if s.has("derivative_filter_n"):
        out["derivative_filter_n"] = s.positive("derivative_filter_n")
        out["derivative_filter_s"] = None
    if s.has("tracking_time_s"):
        out["tracking_time_s"] = s.positive("tracking_time_s")
    return out


def _build_pid(s: Section, model: Model, rate_hz: float, name: str) -> PIDController:
    anti_windup = s.string("anti_windup", "conditional", choices=ANTI_WINDUP)
    limit_rate = _limit_rate(s)
    defaults = _filter_settings(
        s,
        {
            "integral": "backward_euler",
            "derivative_on": "measurement",
            "derivative_filter_s": DEFAULT_DERIVATIVE_FILTER_S,
            "derivative_filter_n": None,
            "tracking_time_s": None,
        },
    )
    loops_section = s.sections("loops")
    if not loops_section:
        raise s.error("loops", "at least one loop is needed")
    loops = []
    for loop_name, ls in loops_section.items():
        terms = measurement(ls, "measure", model)
        gains = _gains(ls)
        acts = _loop_actuators(ls, model)
        reference = ls.number("reference", 0.0)
        settings = _filter_settings(ls, defaults)
        ls.finish()
        try:
            raw_measure = ls.data.get("measure")
            loop = PIDLoop(
                loop_name,
                terms,
                gains,
                acts,
                reference,
                **settings,
                measure_text=raw_measure if isinstance(raw_measure, str) else None,
            )
            loop.filter_time_s  # noqa: B018 - validates derivative_filter_n against Kp
        except ConfigError as exc:
            raise ls.error(None, exc.detail) from None
        loops.append(loop)
    s.finish()
    acts = [a.name for a in model.actuators]
    return PIDController(
        loops,
        rate_hz=rate_hz,
        name=name,
        force_limit_n={a.name: a.force_limit_n for a in model.actuators},
        rate_limit_n_s={a.name: a.rate_limit_n_s for a in model.actuators},
        limit_rate=limit_rate,
        anti_windup=anti_windup,
        actuator_order=acts,
    )


def _default_actuators(s: Section, model: Model) -> list[str]:
    names = suspension_actuators(model)
    if not names:
        raise s.error(
            "actuators", f"model '{model.name}' has no suspension actuator; list the actuators"
        )
    return names


def _build_hook(kind: str, s: Section, model: Model, rate_hz: float, name: str):
    default_c = s.non_negative("damping_n_s_m") if s.has("damping_n_s_m") else None
    side = "upper" if kind == "skyhook" else "lower"
    raw = s.raw("actuators", None)
    terms: dict[str, tuple[float, dict[str, float]]] = {}

    def default_measure(act: str, sub: Section | None, key: str) -> dict[str, float]:
        holder = sub if sub is not None else s
        if sub is not None and sub.has("measure"):
            return measurement(sub, "measure", model)
        try:
            from ride_controller.signals import parse_measurement

            return parse_measurement(f"actuator.{act}.{side}.vel", model)
        except ConfigError as exc:
            raise holder.error(key, exc.detail) from None

    if raw is None or isinstance(raw, (list, str)):
        names = (
            _default_actuators(s, model)
            if raw is None
            else ([raw] if isinstance(raw, str) else list(raw))
        )
        if default_c is None:
            raise s.error("damping_n_s_m", "missing")
        for a in names:
            try:
                check_actuator(model, str(a))
            except ConfigError as exc:
                raise s.error("actuators", exc.detail) from None
            terms[str(a)] = (default_c, default_measure(str(a), None, "actuators"))
    else:
        for a, sub in s.sections("actuators").items():
            try:
                check_actuator(model, a)
            except ConfigError as exc:
                raise sub.error(None, exc.detail) from None
            c = (
                sub.non_negative("damping_n_s_m")
                if (sub.has("damping_n_s_m") or default_c is None)
                else default_c
            )
            terms[a] = (c, default_measure(a, sub, "measure"))
            sub.raw("measure", None)
            sub.finish()
    limit_rate = _limit_rate(s)
    s.finish()
    limits = actuator_limits(model, list(terms), 1.0 / rate_hz, limit_rate)
    return hook_controller(kind, terms, limits, name)


def _build_lqr(s: Section, model: Model, rate_hz: float, name: str, delay: int):
    raw = s.raw("actuators", None)
    if raw is None:
        acts = _default_actuators(s, model)
    else:
        if isinstance(raw, str):
            raw = [raw]
        if not isinstance(raw, list):
            raise s.error("actuators", f"expected a list of actuator names, got {raw!r}")
        try:
            acts = [check_actuator(model, str(a)) for a in raw]
        except ConfigError as exc:
            raise s.error("actuators", exc.detail) from None
    ws = s.section("weights")
    weights = {str(k): ws.non_negative(str(k)) for k in ws.data}
    if not weights:
        raise s.error("weights", "at least one weight is needed")
    for k in weights:
        if k not in WEIGHT_GROUPS and k not in model.output_names:
            raise ws.error(
                k,
                f"neither a weight group ({', '.join(WEIGHT_GROUPS)}) nor an output of model "
                f"'{model.name}'",
            )
    try:
        expand_weights(model, weights)
    except ConfigError as exc:
        raise ws.error(None, exc.detail) from None
    fw_raw = s.raw("force_weight")
    if isinstance(fw_raw, Mapping):
        fs = s.section("force_weight")
        fw = [fs.positive(a) for a in acts]
        fs.finish()
    else:
        fw = s.positive("force_weight")
    design_delay = s.integer("design_delay_steps", delay, minimum=0)
    limit_rate = _limit_rate(s)
    s.finish()
    limits = actuator_limits(model, acts, 1.0 / rate_hz, limit_rate)
    spec = {
        "type": "lqr",
        "actuators": acts,
        "weights": weights,
        "force_weight": fw,
        "design_delay_steps": design_delay,
    }
    try:
        return lqr_controller(
            model,
            rate_hz,
            acts,
            weights,
            fw,
            delay_steps=design_delay,
            limits=limits,
            name=name,
            spec=spec,
        )
    except ConfigError as exc:
        raise ws.error(None, exc.detail) from None
    except (ValueError, __import__("numpy").linalg.LinAlgError) as exc:
        raise s.error(None, f"the Riccati equation has no stabilising solution ({exc})") from None


def build_controller(
    data: Mapping[str, Any],
    model: Model,
    rate_hz: float,
    *,
    source: str = "controller",
    actuator_delay_steps: int = 1,
    check_stability: bool = True,
):
    """A controller from a description mapping (see the module docstring)."""
    if not rate_hz > 0:
        raise ConfigError(f"must be positive, got {rate_hz!r}", source="argument", key="rate_hz")
    root = Section(data, source=source)
    name = root.string("name", Path(source).stem if source.endswith((".yaml", ".yml")) else source)
    s = _select(root, model)
    kind = s.string("type", choices=TYPES)
    semi_active = s.raw("semi_active", False) if kind != "passive" else False
    if not isinstance(semi_active, bool):
        raise s.error("semi_active", f"expected true or false, got {semi_active!r}")
    if kind == "passive":
        s.finish()
        if s is not root:
            root.finish()
        return PassiveController()
    if kind == "pid":
        controller = _build_pid(s, model, rate_hz, name)
    elif kind in ("skyhook", "groundhook"):
        controller = _build_hook(kind, s, model, rate_hz, name)
    else:
        controller = _build_lqr(s, model, rate_hz, name, actuator_delay_steps)
    if s is not root:
        root.finish()
    if check_stability:
        loop = build_closed_loop(
            model, controller, rate_hz=rate_hz, actuator_delay_steps=actuator_delay_steps
        )
        check_stable(
            loop,
            f"{describe_controller(controller)}",
            source=source,
            key=(f"{s.prefix}.loops" if s.prefix else "loops")
            if kind == "pid"
            else (s.prefix or None),
        )
    if semi_active:
        from ride_controller.semi_active import SemiActiveClip

        try:
            controller = SemiActiveClip(controller, model)
        except ConfigError as exc:
            raise s.error("semi_active", exc.detail) from None
    return controller


def controller_for_run(config, model: Model):
    """The controller of a run for ``model``.

    Reads a RunConfig's ``controller``, ``rate_hz`` and ``actuator_delay_steps``: a
    :class:`PassiveController` for no control, an :class:`ExternalController` for ``controller:
    external`` (a law ride_sim does not know).
    """
    if config.external_controller:
        return ExternalController(model)
    return controller_named(config.controller, model, config.rate_hz, config.actuator_delay_steps)


def controller_named(
    name_or_path: str | os.PathLike | None,
    model: Model,
    rate_hz: float,
    actuator_delay_steps: int = 1,
):
    """:func:`load_controller`; ``None``, ``""``, ``"passive"`` and ``"none"`` mean no control."""
    if name_or_path is None or name_or_path in PASSIVE_NAMES:
        return PassiveController()
    return load_controller(name_or_path, model, rate_hz, actuator_delay_steps=actuator_delay_steps)


def load_controller(
    name_or_path: str | os.PathLike,
    model: Model,
    rate_hz: float,
    *,
    actuator_delay_steps: int = 1,
    check_stability: bool = True,
):
    """A shipped controller by name (``pid_seed``) or a controller file by path, for ``model``.

    The closed loop (plant ZOH at ``rate_hz`` + ``actuator_delay_steps`` + the controller's LTI
    form) must be stable unless ``check_stability`` is False: an unstable one is refused with a
    one-line ConfigError naming the gains and the spectral radius.
    """
    data, path = cfg.load("controllers", name_or_path)
    return build_controller(
        data,
        model,
        rate_hz,
        source=str(path),
        actuator_delay_steps=actuator_delay_steps,
        check_stability=check_stability,
    )


def shipped_controllers() -> list[str]:
    """The names of the controllers shipped in config/controllers/."""
    return cfg.shipped_names("controllers")
