"""``granflow dem ...``: the DEM stage's subcommands.

Each concern registers its own subcommands into the ``dem`` group.
"""
from __future__ import annotations


def register(subparsers) -> None:
    dem = subparsers.add_parser("dem", help="DEM scenes: LAMMPS inputs, runs, particle analysis")
    group = dem.add_subparsers(dest="dem_command", required=True, metavar="DEM_COMMAND")
    # One line per stage; each stage's commands module defines register(group).
    from dem.analysis import commands as analysis_commands
    from dem.analysis import render as render_commands
    from dem.particles import commands as particle_commands
    from dem.simulation import commands as run_commands

    run_commands.register(group)
    analysis_commands.register(group)
    render_commands.register(group)
    particle_commands.register(group)
