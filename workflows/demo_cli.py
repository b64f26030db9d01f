"""``granflow demo``: the whole pipeline on an embedded default (see workflows/demo.py).

DEM campaign -> analysis -> calibration -> continuum runs with the calibrated
closure -> the continuum core's verification report -> one combined report.
"""
from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    demo = subparsers.add_parser(
        "demo", help="run the main job on an embedded default: campaign, calibration, continuum, report",
        description="A small scaled DEM campaign (three slopes and two channel shapes), its analysis, the "
                    "closure calibration, the continuum runs with that closure, the verification of the finite "
                    "volume core, and report.md. At most about 20 minutes on 2 cores; --quick is a few minutes. "
                    "Re-running resumes from the finished products.")
    demo.add_argument("--out", type=Path, default=Path("demo-output"), help="output folder (default demo-output)")
    demo.add_argument("--quick", action="store_true", help="a size that fits in a CI test")
    demo.add_argument("--workers", type=int, default=2, help="DEM jobs at a time (default 2)")
    demo.set_defaults(handler=_demo)


def _demo(args) -> int:
    from workflows.demo import run_demo

    report = run_demo(args.out, quick=args.quick, workers=args.workers)
    print(f"granflow demo: done. Report: {report}")
    return 0
