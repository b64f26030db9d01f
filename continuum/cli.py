"""``granflow continuum ...``: run a case, verify the core."""
from __future__ import annotations

import json
import sys
from pathlib import Path


def register(subparsers):
    """Add ``granflow continuum ...``; returns the ``run`` parser (workflows adds --samples to it)."""
    top = subparsers.add_parser("continuum", help="1D depth-averaged finite volume solver")
    group = top.add_subparsers(dest="continuum_command", required=True, metavar="CONTINUUM_COMMAND")

    run = group.add_parser("run", help="run a case declared in TOML; writes DIR/solution.h5 and figures")
    run.add_argument("case", type=Path, help="case TOML file")
    run.add_argument("--out", type=Path, required=True, help="output folder")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    run.add_argument("--closure", type=Path, default=None,
                     help="closure.json for the granular model; values the case's [closure] table "
                          "gives inline stay pinned over the file's")
    run.set_defaults(handler=_run)

    verify = group.add_parser("verify", help="run the verification suite and write its report")
    verify.add_argument("--out", type=Path, required=True, help="output folder for report.md, CSV, PNG")
    verify.add_argument("--quick", action="store_true", help="coarser grids (about a minute)")
    verify.set_defaults(handler=_verify)

    eigen = group.add_parser("eigen", help="eigenvalues of the granular model over Fr and d/h; "
                                           "where strict hyperbolicity is lost")
    eigen.add_argument("--out", type=Path, required=True, help="output folder for eigen.md, eigen.csv, PNG")
    eigen.add_argument("--closure", type=Path, default=None, help="closure.json (default: the thesis values)")
    eigen.set_defaults(handler=_eigen)
    return run


def _run(args) -> int:
    from continuum.cases.case import Case
    from continuum.core.solver import Progress, solve

    case = Case.from_toml(args.case)            # validates everything before any work
    if getattr(args, "closure", None) is not None:
        if not case.spec.uses_closure:
            from continuum.errors import CaseError
            raise CaseError(f"--closure is only used by the granular model, not by {case.model}")
        case = case.with_closure(args.closure)
        case.initial_primitive()                 # the closure's values validate the initial state
    print(f"granflow: {case.name}: {case.model}, {case.grid.cells} cells, {case.numerics.solver} "
          f"order {case.numerics.order}, t_end = {case.t_end} s", file=sys.stderr)
    if case.spec.uses_closure:
        print(f"granflow: closure: {case.closure.source}; shape factor {case.closure.alpha_text()}", file=sys.stderr)
    solution = solve(case, progress=Progress())
    path = solution.write(args.out / "solution.h5")
    if not args.no_plots:
        from continuum.cases.plots import plot_evolution
        plot_evolution(solution, args.out, title=case.name)
    summary = {"solution": str(path), "steps": solution.steps, "rejected_steps": solution.rejected_steps,
               "wall_time_s": round(solution.wall_time, 4),
               "conservation_error": solution.conservation_error}
    if case.spec.uses_closure:
        from continuum.cases.deposit import deposit_summary

        summary["deposit"] = deposit_summary(solution, phi_deg=case.parameter_values["phi"])
        from continuum.cases.validity import validity_check

        validity = validity_check(solution, case.closure)
        if validity is not None:
            summary["validity"] = validity
            if validity.get("message"):
                print(f"granflow: {validity['message']}", file=sys.stderr)
    text = json.dumps(summary, indent=2)
    from granflow_io.atomic import write_text

    write_text(args.out / "summary.json", text + "\n")
    print(text)
    return 0


def _verify(args) -> int:
    from continuum.verification.suite import run_verification
    from continuum.verification.report import write_report

    results = run_verification(quick=args.quick, progress=lambda m: print(m, file=sys.stderr, flush=True))
    report = write_report(results, args.out)
    print(f"granflow: verification report written to {report}")
    return 0


def _eigen(args) -> int:
    from continuum.models.closures import Closure
    from continuum.models.eigen import eigen_map, summary, write_eigen_report

    closure = Closure.from_json(args.closure) if args.closure is not None else Closure()
    table = eigen_map(closure)
    report = write_eigen_report(table, args.out, closure)
    print(summary(table))
    print(f"granflow: eigenvalue report written to {report}")
    return 0
