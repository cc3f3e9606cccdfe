"""A tuned controller as YAML: one model family's PID block in a controller file the tuner wrote.

The block is added to (or replaces the family's in) the file, with the comment lines that say
how it was tuned.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

from ride_sim.core.errors import ConfigError
from ride_sim.core.files import write_text_atomic

from ride_controller.optimise import LIMIT_LABELS, OptimisationResult, effective_limit
from ride_controller.pid import PIDController

BLOCK_RE = re.compile(r"^  # === (?P<family>[A-Za-z0-9_]+):")


def pid_yaml_block(family: str, controller: PIDController, comments: Sequence[str]) -> str:
    """One ``models:`` entry of a controller file (indented two spaces), with comment lines."""
    lines = [f"  # === {family}: written by `ride-sim tune optimise` ==="]
    lines += [f"  # {c}" if c else "  #" for c in comments]
    lines.append(f"  {family}:")
    lines.append("    type: pid")
    lines.append(f"    anti_windup: {controller.anti_windup}")
    lines.append(f"    limit_rate: {'true' if controller.limits.limit_rate else 'false'}")
    lines.append("    loops:")
    for lp in controller.loops:
        lines.append(f"      {lp.name}:")
        lines.append(f"        measure: \"{lp.measurement_text()}\"")
        g = lp.gains
        lines.append(f"        gains: {{p: {_num(g.p)}, i: {_num(g.i)}, d: {_num(g.d)}}}")
        acts = ", ".join(f"{a}: {_num(c)}" for a, c in lp.actuators.items())
        lines.append(f"        actuators: {{{acts}}}")
        lines.append(f"        integral: {lp.integral}")
        if lp.derivative_filter_n is not None:
            lines.append(f"        derivative_filter_n: {_num(lp.derivative_filter_n)}")
        else:
            lines.append(f"        derivative_filter_s: {_num(lp.filter_time_s)}")
        lines.append(f"        derivative_on: {lp.derivative_on}")
        if lp.reference:
            lines.append(f"        reference: {_num(lp.reference)}")
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    """A float that YAML 1.1 reads back as the same float.

    The shortest round-trip repr, with the dot and signed exponent PyYAML needs.
    """
    text = repr(float(x))
    if "e" in text:
        mant, exp = text.split("e")
        if "." not in mant:
            mant += ".0"
        sign = "-" if exp.startswith("-") else "+"
        text = f"{mant}e{sign}{exp.lstrip('+-').lstrip('0') or '0'}"
    elif "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return text


def write_controller_block(
    path: str | Path, family: str, block: str, *, name: str, description: str
) -> Path:
    """Put ``block`` into the ``models:`` map of ``path`` (created if missing).

    An earlier block for the same family is replaced; the others are kept.

    Returns:
        The path written.
    """
    path = Path(path)
    header = (
        "# Controller gains written by `ride-sim tune optimise` (ride_controller.tuning); each "
        "model\n"
        f"# family's block records how its gains were found and what they achieve.\n"
        f"name: {name}\ndescription: {description}\nmodels:\n"
    )
    blocks: dict[str, str] = {}
    if path.exists():
        text = path.read_text()
        if "\nmodels:\n" not in text and not text.startswith("models:\n"):
            raise ConfigError(
                "not a file written by the tuner (no 'models:' map); choose another path",
                source=str(path),
            )
        head, body = text.split("models:\n", 1)
        header = head + "models:\n"
        current: str | None = None
        for line in body.splitlines(keepends=True):
            m = BLOCK_RE.match(line)
            if m:
                current = m.group("family")
                blocks[current] = ""
            if current is None:
                if line.strip():
                    raise ConfigError(
                        "cannot merge: the models: map has entries the tuner did not write; "
                        "choose another path",
                        source=str(path),
                    )
                continue
            blocks[current] += line
    blocks[family] = block
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, header + "".join(blocks.values()))
    return path


def result_comments(res: OptimisationResult, base_label: str) -> list[str]:
    """The comment lines of a tuned block: scenario, objective, achieved figures, limits."""
    sc = res.scenario
    acts = list(getattr(res.controller, "actuator_names", ()) or ())
    b, p = res.best, res.passive
    out = [
        f"model {sc.model.name}; road {sc.describe()}",
        f"objective: Wk a_w of {sc.target}; structure (measurements, actuators) from {base_label}",
        f"achieved (batched LTI loop): a_w {sc.target} {b.target_aw:.4f} m/s^2 vs passive "
        f"{p.target_aw:.4f} "
        f"({100 * (b.target_aw / p.target_aw - 1):+.1f} %)",
    ]
    if b.seat_aw is not None:
        out.append(
            f"  seat a_w {b.seat_aw:.4f} (passive {p.seat_aw:.4f}); body a_w {b.body_aw:.4f} "
            f"(passive {p.body_aw:.4f}) m/s^2"
        )
    for key, (label, unit) in LIMIT_LABELS.items():
        lim = effective_limit(sc.limits, key, sc.model, acts)
        val = getattr(b, key)
        pv = getattr(p, key)
        u = f" {unit}" if unit else ""
        out.append(
            f"  {label}: {val:.4g}{u} (passive {pv:.4g}; limit "
            f"{'none' if lim is None else f'{lim:.4g}'})"
        )
    out.append(f"  closed-loop spectral radius {b.spectral_radius:.6f}")
    if res.engine is not None:
        out.append(
            f"engine.simulate check: a_w {res.engine.target_aw:.4f} m/s^2, limited samples "
            f"{getattr(res.engine, 'limited_samples', 0)}"
        )
    if res.held_out is not None:
        out += res.held_out.lines()
    return out
