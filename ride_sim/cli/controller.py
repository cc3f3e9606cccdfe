"""``ride-sim controller list``: the shipped controllers, one line each."""

from __future__ import annotations

import argparse
from typing import Any

from ride_sim.cli.common import shipped


def controller_line(name: str) -> str:
    """What a shipped controller is, from its file: its description, the model families a per-model
    file has gains for, and whether it needs a semi-active damper."""
    from ride_sim.core.config import load

    data, _ = load("controllers", name)
    text = str(data.get("description") or data.get("type") or "")
    families = data.get("models")
    if isinstance(families, dict) and families:
        text += f" (gains for: {', '.join(str(f) for f in families)})"
    if data.get("semi_active") is True:
        text += " (needs a semi-active damper, e.g. --set actuators.suspension.semi_active=cdc)"
    return text


def _cmd_controller_list(args: argparse.Namespace) -> int:
    names = shipped("controllers")
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:{width}s}  {controller_line(name)}")
    return 0


def add_controller_commands(sub: Any) -> None:
    p = sub.add_parser("controller", help="list the shipped controllers",
                       description="The shipped controllers (config/controllers/).")
    csub = p.add_subparsers(dest="controller_command", required=True, metavar="COMMAND", parser_class=type(p))
    pl = csub.add_parser("list", help="the shipped controllers, one line each",
                         description="List the shipped controllers with what each is (run also takes external: "
                                     "your own controller attaches, docs/CONTROLLER_INTERFACE.md).")
    pl.set_defaults(func=_cmd_controller_list)
