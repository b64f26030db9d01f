"""``granflow demo``: the most complete pipeline that exists, on an embedded default.

Today: the continuum verification suite with its report, and the shipped
shallow-water dam break run through ``continuum run``.
"""
from __future__ import annotations

import sys
from pathlib import Path

CASES = Path(__file__).resolve().parent.parent / "cases"


def register(subparsers) -> None:
    demo = subparsers.add_parser("demo", help="run the main job on an embedded default")
    demo.add_argument("--out", type=Path, default=Path("demo-output"), help="output folder")
    demo.add_argument("--quick", action="store_true", help="a size that fits in a CI test")
    demo.set_defaults(handler=_demo)


def _demo(args) -> int:
    from continuum.cases import Case
    from continuum.plots import plot_evolution
    from continuum.solver import Progress, solve
    from continuum.verify import run_verification
    from continuum.verify_report import write_report

    log = lambda m: print(f"granflow demo: {m}", file=sys.stderr, flush=True)  # noqa: E731
    out = args.out
    case = Case.from_toml(CASES / "dam_break_dry.toml")
    log(f"continuum case {case.name} ({case.grid.cells} cells)")
    solution = solve(case, progress=Progress())
    solution.write(out / "dam_break" / "solution.h5")
    plot_evolution(solution, out / "dam_break", title=case.name)
    log("verification suite" + (" (quick)" if args.quick else ""))
    results = run_verification(quick=args.quick, progress=log)
    report = write_report(results, out / "verification")
    print(f"granflow demo: done. Report: {report}")
    return 0
