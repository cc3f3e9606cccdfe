"""What the commands share: the parser class, argument types and the common argument groups.

This module, and every command module at import time, loads nothing heavy (no numpy, scipy,
matplotlib, rclpy, rosbags, dask, pandas): ``ride-sim --help`` answers at once. The commands
import what they need inside their functions (test/ride_sim/cli/test_cli.py checks it).
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Callable

from ride_sim.core import console
from ride_sim.core.errors import EXIT_USAGE, ConfigError
from ride_sim.core.parameters import cli_help

# what matplotlib writes by suffix (``model info --plot``)
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")

# argparse's own messages for a value its type refused, rewritten to say the expected form
_ARGUMENT = re.compile(r"^argument (?P<option>[^:/ ]+)(?:/[^: ]+)*: ")
_INVALID = re.compile(r"invalid (?P<type>int|float) value: (?P<value>.*)$")
_EXPECTED = {"int": "expected a whole number, e.g. 3", "float": "expected a number, e.g. 2.5"}


class Parser(argparse.ArgumentParser):
    """argparse, with its usage errors as one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        console.error(f"{self.prog.removeprefix('ride-sim ')}: {usage_message(message)}")
        raise SystemExit(EXIT_USAGE)


def usage_message(message: str) -> str:
    """argparse's ``argument --rate/-r: ...`` as ``--rate: ...``, and its "invalid int value: 'x'"
    as the form expected."""
    message = _ARGUMENT.sub(lambda m: f"{m.group('option')}: ", message)
    return _INVALID.sub(lambda m: f"{_EXPECTED[m.group('type')]}; got {m.group('value')}", message)


def number(unit: str, example: str, *, positive: bool = True) -> Callable[[str], float]:
    """An argparse type: a finite number (> 0 when ``positive``), refused as
    "expected a number in Hz, e.g. 1000 or 2.5e3; got '1k'"."""
    what = f"a positive number {unit}" if positive else f"a number {unit}"

    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, e.g. {example}; got '{text}'") from None
        if not math.isfinite(value) or (positive and value <= 0):
            raise argparse.ArgumentTypeError(f"expected {what}, e.g. {example}; got '{text}'")
        return value

    convert.__name__ = "number"
    return convert


def whole_number(text: str) -> int:
    """An argparse type: a whole number, refused as "expected a whole number, e.g. 3; got 'x'"."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, e.g. 3; got '{text}'") from None


positive_float = number("", "2 or 0.5")
seconds = number("in s", "5 or 0.5")
hertz = number("in Hz", "1000 or 2.5e3")
metres_per_second = number("in m/s", "20 or 13.9")


def shipped(kind: str) -> list[str]:
    """The shipped names of ``kind`` (``models``, ``roads``, ``controllers``): the files in config/<kind>/."""
    from ride_sim.core.config import shipped_names

    return shipped_names(kind)


def names_help(kind: str) -> str:
    """"one of: a, b, c" of every shipped name of ``kind`` (generated, so it cannot fall behind)."""
    return "one of: " + ", ".join(shipped(kind))


def close_names(name: str, known: list[str]) -> str:
    """"did you mean 'x'? " for a misspelt ``name`` (difflib), else ""."""
    from difflib import get_close_matches

    close = get_close_matches(name, known, n=1)
    return f"did you mean '{close[0]}'? " if close else ""


def add_model_argument(parser: argparse.ArgumentParser, required: bool = True,
                       default: str | None = None) -> None:
    """``--model`` and ``--set`` (help from the parameter table's ``model`` and ``model_set``)."""
    parser.add_argument("--model", "-m", required=required and default is None, default=default,
                        help=f"{cli_help('model', default or '')}; {names_help('models')}")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", dest="model_set",
                        help=f"{cli_help('model_set', 'none')}; e.g. "
                             "links.seat.stiffness_n_m=20000 (repeatable)")


def add_run_arguments(p: argparse.ArgumentParser, *, default_duration: float = 5.0) -> None:
    """The options every command that runs the loop takes; each sets the run parameter its help
    names (help texts from ride_sim.core.parameters.RUN)."""
    add_model_argument(p)
    p.add_argument("--road", "-r", required=True,
                   help=f"{cli_help('road', '')}; {names_help('roads')}")
    p.add_argument("--controller", "-c", default="passive",
                   help=f"{cli_help('controller')}; {names_help('controllers')}; run also takes "
                        "external (docs/CONTROLLER_INTERFACE.md)")
    p.add_argument("--duration", type=seconds, default=default_duration,
                   help=cli_help("duration_s", f"{default_duration:g}"))
    p.add_argument("--rate", type=hertz, default=1000.0, help=cli_help("rate_hz"))
    p.add_argument("--seed", type=whole_number, default=None,
                   help=cli_help("road_seed", "the road's own"))
    p.add_argument("--speed", type=metres_per_second, default=None,
                   help=cli_help("road_speed_m_s", "the road's own"))
    p.add_argument("--actuator-delay", type=whole_number, default=1, metavar="STEPS",
                   help=f"{cli_help('actuator_delay_steps')}; `simulate` also takes 0 where the loop "
                        "has no algebraic loop")
    p.add_argument("--tyre-lift-off", action="store_true", help=cli_help("tyre_lift_off"))
    p.add_argument("--bump-stops", action="store_true", help=cli_help("bump_stops"))
    p.add_argument("--allow-large", action="store_true",
                   help="lift the budget checked before the run starts (10 million steps, 2 GB of memory for "
                        "simulate, a 10 GB bag for run, a closed loop of 1,000 states for the actuator delay); "
                        "the memory and disk the machine has are always checked")


def check_cluster_options(scheduler: str | None, workers: int | None) -> str | None:
    """``--scheduler tcp://HOST:PORT`` and ``--workers N`` (a LocalCluster): at most one, each well formed;
    returns the scheduler address (or None)."""
    if scheduler and workers:
        raise ConfigError("--workers is for the local cluster; an existing cluster has its own", key="--workers")
    if workers is not None and workers < 1:
        raise ConfigError(f"must be >= 1, got {workers}", key="--workers")
    if scheduler is not None and ("://" not in scheduler or not scheduler.split("://", 1)[1]):
        raise ConfigError(f"expected a scheduler address like tcp://127.0.0.1:8786, got '{scheduler}'",
                          key="--scheduler")
    if scheduler is not None:
        scheme, rest = scheduler.split("://", 1)
        if scheme != "tcp":  # tls:// needs certificates (a Security object) ride-sim does not take; ucx:// etc.
            raise ConfigError(f"only tcp:// scheduler addresses are supported, got '{scheduler}'", key="--scheduler")
        host, sep, port = rest.rpartition(":") if not rest.endswith("]") else (rest, "", "")
        if sep and (not host or not port.isdigit() or not 1 <= int(port) <= 65535):
            raise ConfigError(f"expected HOST:PORT with a port 1-65535, got '{scheduler}'", key="--scheduler")
    return scheduler or None
