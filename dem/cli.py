"""``granflow dem ...``: the DEM stage's subcommands.

Each concern registers its own subcommands into the ``dem`` group.
"""
from __future__ import annotations


def register(subparsers) -> None:
    dem = subparsers.add_parser("dem", help="DEM scenes: LAMMPS inputs, runs, particle analysis")
    group = dem.add_subparsers(dest="dem_command", required=True, metavar="DEM_COMMAND")
    # One line per concern; each module defines register(group).
    from dem import run_commands
    run_commands.register(group)
    from dem import analysis_commands; analysis_commands.register(group)
