"""``ride-sim bag ...``: commands on bag folders (``repair``)."""

from __future__ import annotations

import argparse
from typing import Any


def _cmd_bag_repair(args: argparse.Namespace) -> int:
    from ride_sim.bagio import repair

    code = 0
    for bag in args.bag:
        result = repair(bag, dry_run=args.dry_run)
        if args.dry_run:
            todo = "; ".join(result.actions) if result.actions else "nothing"
            state = "opens as it is" if result.was_readable else f"would {todo}"
            print(f"{result.path}: {state}" + (f"; {'; '.join(result.problems)}" if result.problems else ""))
            if not result.was_readable:
                code = max(code, 1)
            continue
        print(result.line())
        if not result.readable:
            code = max(code, 1)
    return code


def add_bag_commands(sub: Any) -> None:
    p = sub.add_parser("bag", help="bag folders: repair one whose recorder was stopped",
                       description="Commands on rosbag2 bag folders.")
    bsub = p.add_subparsers(dest="bag_command", required=True, metavar="COMMAND", parser_class=type(p))
    r = bsub.add_parser(
        "repair", help="make a bag whose writer was killed, or that is damaged, fully readable again",
        description="Make a bag that was started, or damaged, fully readable again, like `ros2 bag reindex`: a "
                    "recorder killed with SIGKILL or stopped by a full disk leaves no metadata.yaml and an MCAP "
                    "file without its index. MCAP: damage anywhere is skipped up to the next sound record, so "
                    "everything readable on both sides is kept and the damaged byte ranges are reported (the "
                    "original bytes are kept next to the file); the file gets a complete index, written under a "
                    "temporary name and renamed into place. SQLite3: the unfinished transaction is rolled back. "
                    "Then metadata.yaml is written from what the storage holds. A bag that rosbags reads in full "
                    "is left alone. Exit code 0 when every bag reads in full afterwards, 1 when one does not.")
    r.add_argument("bag", nargs="+", help="bag folder(s)")
    r.add_argument("--dry-run", action="store_true", help="only say what would be done (exit 1 if a bag needs it)")
    r.set_defaults(func=_cmd_bag_repair)
