"""The ``granflow`` command: one entry point whose subcommands mirror the stages.

Each stage owns a small ``cli`` module with ``register(subparsers)``; this file
only assembles them and turns expected failures into a one-line message and a
non-zero exit code (no traceback for bad input).
"""
from __future__ import annotations

import argparse
import sys

from continuum import cli as continuum_cli
from dem import cli as dem_cli
from workflows import campaign_cli, demo_cli, ensemble_cli

# Expected failures: bad input (ValueError and its subclasses carry a one-line
# message naming the field, the value and what is allowed), missing files, and
# numerical or LAMMPS failures (RuntimeError subclasses that say where and when).
EXPECTED_FAILURES = (ValueError, OSError, RuntimeError)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granflow",
        description="Dry granular flows: DEM campaigns, closures and a verified continuum solver.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    dem_cli.register(sub)
    ensemble_cli.extend(continuum_cli.register(sub))   # --samples N --seed S: the closure's uncertainty
    campaign_cli.register(sub)
    demo_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("granflow: interrupted", file=sys.stderr)
        return 130
    except EXPECTED_FAILURES as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"granflow: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
