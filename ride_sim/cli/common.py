"""What the commands share: the parser class, argument types and the common argument groups."""

from __future__ import annotations

import argparse

import numpy as np

from .. import console
from ..errors import EXIT_USAGE, ConfigError

# what matplotlib writes by suffix (``model info --plot``)
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


class Parser(argparse.ArgumentParser):
    """argparse, with its usage errors as one line and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        console.error(f"{self.prog}: {message}")
        raise SystemExit(EXIT_USAGE)


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got '{text}'")
    return value


def add_model_argument(parser: argparse.ArgumentParser, required: bool = True, default: str | None = None) -> None:
    parser.add_argument("--model", "-m", required=required and default is None, default=default,
                        help="shipped model name (see `ride-sim model list`) or path to a model YAML")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE", dest="model_set",
                        help="override a model value by dotted key, e.g. parameters.seat_x_m=-0.4 "
                             "or links.seat.stiffness_n_m=20000 (repeatable)")


def add_run_arguments(p: argparse.ArgumentParser, *, default_duration: float = 5.0) -> None:
    add_model_argument(p)
    p.add_argument("--road", "-r", required=True, help="shipped road name (e.g. seed_sine_bump, iso8608_C) or path")
    p.add_argument("--controller", "-c", default="passive", help="shipped controller name (passive, pid_seed, "
                                                                    "pid_tuned, skyhook, lqr) or path (default passive); "
                                                                    "run also takes external: no ride_sim controller, "
                                                                    "yours attaches (docs/CONTROLLER_INTERFACE.md)")
    p.add_argument("--duration", type=positive_float, default=default_duration, help="simulated time, s")
    p.add_argument("--rate", type=positive_float, default=1000.0, help="loop rate, Hz (default 1000)")
    p.add_argument("--seed", type=int, default=None, help="random road realisation (overrides the road's seed)")
    p.add_argument("--speed", type=positive_float, default=None, help="vehicle speed, m/s (overrides the road's)")
    p.add_argument("--actuator-delay", type=int, default=1, metavar="STEPS",
                   help="samples between a measurement and the step its command acts in (default 1; `run` needs >= 1, "
                        "`simulate` also takes 0 where the loop has no algebraic loop)")
    p.add_argument("--tyre-lift-off", action="store_true", help="tyres cannot pull on the road (nonlinear)")
    p.add_argument("--bump-stops", action="store_true", help="engage the links' bump stops (nonlinear)")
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
