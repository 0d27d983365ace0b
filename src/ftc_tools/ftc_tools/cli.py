"""``scripts/ftc``: the project's command line (run scenarios through the node graph, ...)."""
from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scripts/ftc",
        description="Fault-tolerant path following for 4WS4WD electric vehicles on ROS 2 Jazzy.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    run = sub.add_parser("run", help="run a closed-loop scenario through the node graph, record a bag, print metrics")
    run.add_argument("scenario", help="a shipped scenario name (scripts/ftc scenarios) or a YAML path")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if args.command == "run":
        print("scripts/ftc run: no scenario runs yet (the simulator lands with issue 3); "
              "the workspace is set up and built.", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
