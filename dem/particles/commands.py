"""``granflow dem export``: particles.h5 for viewers that do not read H5MD (ParaView, OVITO)."""
from __future__ import annotations

from pathlib import Path


def register(group) -> None:
    p = group.add_parser("export", help="particles.h5 for ParaView (XDMF sidecar) or OVITO (LAMMPS dump)",
                         description="Write an XDMF sidecar that points into particles.h5 (ParaView, VisIt; no "
                                     "copy of the data) or a LAMMPS dump custom text file with radius (OVITO).")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder or particles.h5")
    p.add_argument("--to", choices=("xdmf", "dump"), default="xdmf", help="xdmf (default) or dump")
    p.add_argument("--out", type=Path, help="output file (default: beside particles.h5, .xdmf or .dump)")
    p.add_argument("--stride", type=int, default=1, help="dump only: every STRIDE-th frame")
    p.set_defaults(handler=export_command)


def export_command(args) -> int:
    from dem.particles.frames import ParticleFrames

    h5 = args.run_dir / "particles.h5" if args.run_dir.is_dir() else args.run_dir
    if args.to == "xdmf":
        from dem.particles.xdmf import write_xdmf

        out = write_xdmf(h5, args.out)
    else:
        from dem.particles.lammps_dump import write_lammps_dump

        out = write_lammps_dump(args.out or h5.with_suffix(".dump"), ParticleFrames.open(h5), stride=args.stride)
    print(f"wrote {out}")
    return 0
