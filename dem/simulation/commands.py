"""``granflow dem input`` and ``granflow dem run``."""
from __future__ import annotations

import sys
from pathlib import Path

from dem.simulation import preflight
from dem.simulation.inputs import render
from dem.simulation.scene import Scene
from granflow_io import write_text


def register(group) -> None:
    p = group.add_parser("input", help="print the scene's complete LAMMPS input (runs with a stock lmp)",
                         description="Print a stand-alone LAMMPS input for SCENE.toml: "
                                     "`granflow dem input s.toml > s.lmp; lmp -in s.lmp`.")
    p.add_argument("scene", type=Path, help="scene TOML file")
    p.add_argument("-o", "--output", type=Path, help="write to this file instead of stdout")
    p.set_defaults(handler=input_command)

    r = group.add_parser("run", help="run the scene in LAMMPS to a steady state and sample it",
                         description="Run SCENE.toml in-process through the LAMMPS Python module; "
                                     "writes DIR/particles.h5, DIR/run.json, DIR/log.lammps, DIR/restart/.")
    r.add_argument("scene", type=Path, help="scene TOML file")
    r.add_argument("--out", type=Path, required=True, help="output folder")
    r.add_argument("--np", type=int, default=1, help="MPI ranks (via the mpich wheel's mpiexec)")
    r.add_argument("--launcher", metavar="COMMAND",
                   help="the site's MPI launcher instead of the wheel's mpiexec, e.g. 'srun' or "
                        "'mpiexec -f hosts'; '-n NP' is appended unless COMMAND holds {np}")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--resume", action="store_true", help="continue from DIR/restart/ if present")
    r.set_defaults(handler=run_command)


def input_command(args) -> int:
    scene = Scene.from_toml(args.scene)
    preflight.check(scene)
    text = render(scene)
    if args.output:
        write_text(args.output, text)
    else:
        sys.stdout.write(text)
    return 0


def run_command(args) -> int:
    from dem.simulation.run import run_scene  # imports LAMMPS only when a run is asked for
    scene = Scene.from_toml(args.scene)
    record = run_scene(scene, args.out, np=args.np, progress=not args.quiet, resume=args.resume,
                       launcher=args.launcher)
    print(f"{scene.name} ({scene.id}): {record.verdict} after {record.simulated_time:.3f} s simulated, "
          f"{record.wall_time:.1f} s wall; {record.n_frames} frames -> {args.out}")
    # An unsteady verdict is a result, not a failure: exit 0, and say so in run.json.
    return 0
