"""``ride-sim``: one command line with subcommands for every part of ride_sim.

Every command lives in this package, one module per group (``model``, ``simulate``, ``run`` and
``play``, ``analyse`` and ``report``, ``road``, ``controller``, ``tune``, ``bag``, ``sweep``); the
libraries below know nothing of argparse. The modules import nothing heavy until a command runs
(:mod:`ride_sim.cli.common`), so ``--help`` and the listings answer at once.

Errors a user can make (a bad file, key, value or argument) print one line
``ride-sim: error: ...`` and exit with code 2; nothing prints a traceback for them. Output paths
are checked before any work (:mod:`ride_sim.cli.paths`), and so are the steps, memory and disk a run
needs (:mod:`ride_sim.app.limits`; ``--allow-large`` lifts the budget, never what the machine has).
"""

from __future__ import annotations

import argparse
import errno
import sys
from typing import Callable, Sequence

from ride_sim import __version__
from ride_sim.core import console
from ride_sim.core.errors import EXIT_USAGE, ConfigError, one_line
from ride_sim.cli import analyse, bag, controller, model, road, run, simulate, sweep, tune
from ride_sim.cli.common import Parser


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="ride-sim", description="Vehicle ride-comfort co-simulation: quarter, half and full car "
                                                 "with seated humans, roads, controllers, ROS 2 runs, bags, ISO 2631-1.")
    parser.add_argument("--version", action="version", version=f"ride-sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    model.add_model_commands(sub)
    simulate.add_simulate_commands(sub)
    road.add_road_commands(sub)
    controller.add_controller_commands(sub)
    tune.add_tune_commands(sub)
    run.add_run_commands(sub)
    analyse.add_analysis_commands(sub)
    bag.add_bag_commands(sub)
    sweep.add_sweep_commands(sub)
    return parser


# OSErrors about a path the user gave (exit 2 like any bad argument); others (a full disk, an
# I/O error) exit 1. Both are one line naming the path.
_PATH_ERRNOS = {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.EACCES, errno.EPERM, errno.EROFS,
                errno.ENAMETOOLONG, errno.ELOOP}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return int(func(args) or 0)
    except ConfigError as exc:
        console.error(one_line(exc))
        return EXIT_USAGE
    except KeyboardInterrupt:
        console.fresh_line()
        sys.stderr.write("ride-sim: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # not checked up front (a race, a full disk): still one line naming the path
        where = f"{exc.filename}: " if exc.filename else ""
        console.error(f"{where}{exc.strerror or exc}")
        return EXIT_USAGE if exc.errno in _PATH_ERRNOS else 1
    except MemoryError:
        console.error("out of memory (see --allow-large in --help: the limits checked before a run)")
        return 1
