"""Measured signals: a plant output by name, or a linear combination of outputs.

A controller measures ``m = sum_i w_i y_i`` where the ``y_i`` are named plant outputs
(``model.output_names``, SI units). A measurement is written in a controller YAML as

* one output name: ``body.z.vel``;
* a mapping of output names to weights: ``{body_front.vel: 0.5, body_rear.vel: 0.5}``;
* a linear expression: ``0.5*(body_front.vel + body_rear.vel)``, ``body.z.acc - 2*wheel.z.acc``
  (numbers, names, ``+ - * /`` and parentheses; a product or quotient needs a number on one
  side, so the result stays linear; a constant term is refused).

Besides the plant's own outputs an expression may name an actuator end:
``actuator.<name>.upper.pos|vel|acc`` and ``actuator.<name>.lower.pos|vel|acc`` stand for the
vertical displacement, velocity or acceleration of that point, expanded into the DOF outputs
(``z + x*pitch + y*roll`` of its body). That lets one controller file say "the body velocity
above each suspension actuator" for the quarter, half and full car alike.
"""

from __future__ import annotations

import re
from typing import Any, Mapping, Sequence

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model, Point

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_.]*)|(?P<op>[-+*/()]))"
)
_QUANTITIES = ("pos", "vel", "acc")


def point_terms(model: Model, point: Point, quantity: str) -> dict[str, float]:
    """The DOF outputs whose combination is the vertical pos/vel/acc of a body point."""
    if point.body is None:
        raise ConfigError(f"a road contact has no {quantity} output")
    terms = {f"{point.body}.z.{quantity}": 1.0}
    if point.x_m:
        terms[f"{point.body}.pitch.{quantity}"] = float(point.x_m)
    if point.y_m:
        terms[f"{point.body}.roll.{quantity}"] = float(point.y_m)
    return terms


def _virtual(model: Model, name: str) -> dict[str, float] | None:
    """``actuator.<a>.upper|lower.<q>`` expanded, or None when ``name`` is not of that form."""
    parts = name.split(".")
    if (
        len(parts) != 4
        or parts[0] != "actuator"
        or parts[2] not in ("upper", "lower")
        or parts[3] not in _QUANTITIES
    ):
        return None
    actuators = {a.name: a for a in model.actuators}
    if parts[1] not in actuators:
        raise ConfigError(
            f"unknown actuator '{parts[1]}' in '{name}' (actuators: "
            f"{', '.join(actuators) or 'none'})"
        )
    act = actuators[parts[1]]
    return point_terms(model, act.upper if parts[2] == "upper" else act.lower, parts[3])


class _Expression:
    """Recursive descent over + - * / ( ) producing (terms, constant)."""

    def __init__(self, text: str, model: Model):
        self.text = text
        self.model = model
        self.tokens: list[tuple[str, str]] = []
        pos = 0
        text = text.rstrip()
        while pos < len(text):
            m = _TOKEN.match(text, pos)
            if not m or m.end() == pos:
                raise ConfigError(
                    f"cannot read '{text[pos:].strip()}' in measurement '{self.text}'"
                )
            kind = m.lastgroup
            self.tokens.append((kind, m.group(kind)))
            pos = m.end()
        self.i = 0

    def peek(self) -> tuple[str, str] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> tuple[str, str]:
        tok = self.peek()
        if tok is None:
            raise ConfigError(f"measurement '{self.text}' ends too early")
        self.i += 1
        return tok

    def parse(self) -> tuple[dict[str, float], float]:
        value = self.sum()
        if self.peek() is not None:
            raise ConfigError(f"unexpected '{self.peek()[1]}' in measurement '{self.text}'")
        return value

    def sum(self) -> tuple[dict[str, float], float]:
        terms, const = self.product()
        while self.peek() in (("op", "+"), ("op", "-")):
            sign = 1.0 if self.take()[1] == "+" else -1.0
            t2, c2 = self.product()
            terms = _add(terms, t2, sign)
            const += sign * c2
        return terms, const

    def product(self) -> tuple[dict[str, float], float]:
        terms, const = self.unary()
        while self.peek() in (("op", "*"), ("op", "/")):
            op = self.take()[1]
            t2, c2 = self.unary()
            if op == "*":
                if terms and t2:
                    raise ConfigError(
                        f"measurement '{self.text}' multiplies two signals: it must be linear"
                    )
                if t2:
                    terms, const = {k: v * const for k, v in t2.items()}, 0.0
                else:
                    terms, const = {k: v * c2 for k, v in terms.items()}, const * c2
            else:
                if t2:
                    raise ConfigError(
                        f"measurement '{self.text}' divides by a signal: it must be linear"
                    )
                if c2 == 0.0:
                    raise ConfigError(f"measurement '{self.text}' divides by zero")
                terms, const = {k: v / c2 for k, v in terms.items()}, const / c2
        return terms, const

    def unary(self) -> tuple[dict[str, float], float]:
        if self.peek() in (("op", "+"), ("op", "-")):
            sign = 1.0 if self.take()[1] == "+" else -1.0
            terms, const = self.unary()
            return {k: sign * v for k, v in terms.items()}, sign * const
        kind, text = self.take()
        if kind == "num":
            return {}, float(text)
        if kind == "name":
            return resolve_name(self.model, text), 0.0
        if text == "(":
            value = self.sum()
            if self.take() != ("op", ")"):
                raise ConfigError(f"missing ')' in measurement '{self.text}'")
            return value
        raise ConfigError(f"unexpected '{text}' in measurement '{self.text}'")


def _add(a: Mapping[str, float], b: Mapping[str, float], sign: float = 1.0) -> dict[str, float]:
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, 0.0) + sign * v
    return out


def resolve_name(model: Model, name: str) -> dict[str, float]:
    """One plant output (or actuator-end virtual output) as {output name: 1.0, ...}."""
    virtual = _virtual(model, name)
    if virtual is not None:
        missing = [n for n in virtual if n not in model.output_names]
        if missing:
            raise ConfigError(
                f"'{name}' needs output '{missing[0]}', which the model does not have"
            )
        return virtual
    if name not in model.output_names:
        close = [n for n in model.output_names if n.split(".")[0] == name.split(".")[0]]
        hint = (
            f" (outputs of '{name.split('.')[0]}': {', '.join(close)})"
            if close
            else f" (see `ride-sim model info {model.name} --outputs`)"
        )
        raise ConfigError(f"unknown plant output '{name}'{hint}")
    return {name: 1.0}


def parse_measurement(value: Any, model: Model) -> dict[str, float]:
    """A measurement spec (name, mapping or expression) as {output name: weight} (no zeros).

    Raises ConfigError without source/key; callers re-raise with theirs (see :func:`measurement`).
    """
    if isinstance(value, Mapping):
        terms: dict[str, float] = {}
        if not value:
            raise ConfigError("an empty mapping measures nothing")
        for name, weight in value.items():
            if (
                isinstance(weight, bool)
                or not isinstance(weight, (int, float))
                or not np.isfinite(weight)
            ):
                raise ConfigError(f"weight of '{name}' must be a finite number, got {weight!r}")
            terms = _add(terms, resolve_name(model, str(name)), float(weight))
    elif isinstance(value, str):
        terms, const = _Expression(value, model).parse()
        if const != 0.0:
            raise ConfigError(
                f"measurement '{value}' has a constant term ({const:g}); use the loop's reference "
                "instead"
            )
    else:
        raise ConfigError(
            f"expected an output name, a {{name: weight}} mapping or an expression, got {value!r}"
        )
    terms = {k: v for k, v in terms.items() if v != 0.0}
    if not terms:
        raise ConfigError(f"measurement {value!r} is identically zero")
    return terms


def measurement(section: Any, key: str, model: Model, default: Any = ...) -> dict[str, float]:
    """Read ``key`` of a :class:`ride_sim.core.config.Section` as a measurement.

    Errors name the file and the key.
    """
    raw = section.raw(key, default)
    try:
        return parse_measurement(raw, model)
    except ConfigError as exc:
        raise section.error(key, exc.detail) from None


def describe(terms: Mapping[str, float]) -> str:
    """A measurement as a readable expression (``0.5*body_front.vel + 0.5*body_rear.vel``)."""
    parts = []
    for i, (name, w) in enumerate(terms.items()):
        sign = "-" if w < 0 else ("+" if i else "")
        mag = abs(w)
        body = name if mag == 1.0 else f"{mag:g}*{name}"
        parts.append(f"{sign} {body}" if i else f"{sign}{body}")
    return " ".join(parts)


def sensor_matrix(
    rows: Sequence[Mapping[str, float]], extra: Sequence[str] = ()
) -> tuple[list[str], np.ndarray]:
    """The union of names (first-seen order, then ``extra``) and W with m = W @ sensors."""
    names: list[str] = []
    for terms in rows:
        for n in terms:
            if n not in names:
                names.append(n)
    for n in extra:
        if n not in names:
            names.append(n)
    W = np.zeros((len(rows), len(names)))
    for i, terms in enumerate(rows):
        for n, w in terms.items():
            W[i, names.index(n)] = w
    return names, W
