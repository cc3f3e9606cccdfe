"""A sweep file read and checked before any work: every axis value applied to the base scenario,
its systems built and its closed loop checked (:mod:`ride_sim.sweep.evaluate` builds them)."""

from __future__ import annotations

import os
from typing import Any

from ride_sim.core import config as cfg
from ride_sim.core.errors import ConfigError
from ride_sim.core.stability import check_closed_loop
from ride_sim.sweep import evaluate
from ride_sim.sweep.spec import Axis, SweepSpec, parse_sweep


def _probe_values(axis: Axis) -> tuple:
    """The values of an axis checked before any work: every listed value, a range's two ends (on a grid
    too: a range of ``count: 100000`` is two checks, not 100,000)."""
    return (axis.low, axis.high) if axis.is_range else axis.grid_values()


def validate(spec: SweepSpec) -> None:
    """Build the base scenario and each axis value on it; ConfigError (one line) on the first problem.

    Every listed value (a range: its two ends) and every condition's road and speed is applied alone
    to the base scenario, and each condition's start-up window must leave part of the run: the model
    must accept the key, the road and controller must exist, a controller key must exist in every
    controller of the sweep, and the closed loop must be stable. A combination of values that is
    unstable is not an error: that case is recorded with status ``unstable``.
    """
    def check(values: dict[str, Any], where: str) -> None:
        scn = spec.scenario_for(values, 0)
        try:
            system = evaluate.build_system(scn)
            evaluate.build_road(scn)
            if not values:  # the base: refused as `simulate` refuses it (and a too-low rate warned about)
                check_closed_loop(system.model, system.controller, scn.rate_hz, scn.actuator_delay_steps)
        except ConfigError as exc:
            raise ConfigError(exc.args[0], source=spec.source, key=where) from None
        if system.spectral_radius is not None and not system.spectral_radius < 1.0:
            detail = ", ".join(f"{k}={v}" for k, v in values.items()) or "the base scenario"
            raise ConfigError(f"{detail} makes the closed loop of {system.model.name} with "
                              f"'{scn.controller}' unstable (largest eigenvalue magnitude "
                              f"{system.spectral_radius:.6f} >= 1)", source=spec.source, key=where)

    check({}, "base")
    prefix = "axes" if spec.legacy_conditions else "conditions"
    for key in spec.condition_keys:  # every road and speed of the conditions, alone on the base
        for value in spec.axis_values(key):
            if value is not None:
                check({key: value}, f"{prefix}.{key}")
    for c, cond in enumerate(spec.conditions):  # and each condition's start-up window
        scn = spec.scenario_for(spec.condition_values(c), 0)
        settle = evaluate.settle_of(scn)
        if not settle < scn.duration_s:
            given = "settle_s" if scn.settle_s is not None else \
                f"the default settle_s for an ISO 8608 road that starts at its random height ({cond.road})"
            raise ConfigError(f"{given} of {settle:g} s leaves nothing of duration_s {scn.duration_s:g} s to measure: "
                              "give a longer duration_s or a shorter settle_s", source=spec.source,
                              key="base.settle_s" if scn.settle_s is not None else "base.duration_s")
    if spec.limits:  # a per-element limit must name a column of this sweep's result (its models' links, ...)
        from ride_sim.sweep.results import schema_for

        names = set(schema_for(spec).names)
        for key in spec.limits:
            if key not in names:
                raise ConfigError(f"no column '{key}' in this sweep's result (its models have no such element)",
                                  source=spec.source, key=f"limits.{key}")
    controllers = spec.axis_values("controller")
    for axis in spec.axes:
        for value in _probe_values(axis):
            if axis.kind == "gain":
                for c in controllers:  # the key must exist in every controller it is applied to
                    check({axis.key: value, "controller": c}, f"axes.{axis.key}")
            else:
                check({axis.key: value}, f"axes.{axis.key}")


def load_sweep(path: str | os.PathLike, *, check: bool = True) -> SweepSpec:
    """Read, parse and (``check``) validate a sweep file."""
    text = cfg.read_text_file(path, what="sweep file")
    data = cfg.load_yaml(path)
    spec = parse_sweep(data, source=str(path), text=text)
    if check:
        validate(spec)
    return spec
