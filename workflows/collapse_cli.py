"""``granflow campaign collapse | collapse-fit``: a DEM collapse's measures beside its continuum
twin, and the erosion and deposition rates calibrated on several collapses."""
from __future__ import annotations

import math
import sys
from pathlib import Path


def register(group) -> None:
    """The two subcommands, on ``granflow campaign``'s subparsers."""
    col = group.add_parser(
        "collapse", help="measure a granular collapse over an erodible bed (campaigns/collapse.toml)",
        description="Per finished job of a collapse campaign (a column over an erodible bed, channel.column_length "
                    "and column_bed): the largest erosion into the bed, the runout and front speed, the flowing "
                    "layer's largest speed, the time to rest and the deposit's slope, as the continuum's "
                    "erodible dam break reports them; writes DIR/collapse.json.")
    col.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    col.add_argument("-o", "--output", type=Path, help="output file (default DIR/collapse.json)")
    col.add_argument("--twin", type=str, default=None, metavar="V_E,...",
                     help="also run each job's continuum twin (workflows.collapse.continuum_twin) at these "
                          "erosion_speed values in m/s, e.g. 0.1,1,10, and print its measures beside the DEM's")
    col.add_argument("--phi", type=float, default=16.7, metavar="DEG",
                     help="the twin's dynamic friction angle (default 16.7: asin of the deposition campaign's "
                          "mu_eff 0.288)")
    col.add_argument("--phi-start", type=float, default=25.0, metavar="DEG", help="the twin's static angle (default 25)")
    col.add_argument("--deposition-speed", type=float, default=0.0, metavar="V_D",
                     help="the twin's deposition_speed in m/s (default 0)")
    col.add_argument("--cells", type=int, default=240, help="the twin's cells (default 240)")
    col.set_defaults(handler=_collapse)

    cf = group.add_parser(
        "collapse-fit", help="calibrate v_e and v_d on DEM collapses through their continuum twins",
        description="Tabulate each collapse job's continuum twin (workflows.collapse.continuum_twin) on a grid of "
                    "erosion and deposition speeds, and fit both rates to the DEM's measures of every job at once "
                    "(workflows.collapse_calibration): the rates with Student-t intervals, their covariance, and "
                    "the twin's bias per observable; writes the fit, the table and a direct twin check at the "
                    "fitted rates as JSON.")
    cf.add_argument("collapse_files", type=Path, nargs="+", metavar="COLLAPSE_JSON",
                    help="collapse.json files of `granflow campaign collapse` (shipped or not)")
    cf.add_argument("--erosion-speeds", default="0.2:5:19", metavar="LO:HI:N",
                    help="the grid of v_e in m/s, geometric (default 0.2:5:19)")
    cf.add_argument("--deposition-speeds", default="0.3:60:10", metavar="LO:HI:N",
                    help="the grid of v_d in m/s, geometric (default 0.3:60:10)")
    cf.add_argument("--fit", default="erosion,runout,deposit", metavar="OBS,...",
                    help="the observables fitted (of erosion, runout, deposit, rest, energy; default "
                         "erosion,runout,deposit); the others are predicted and compared")
    cf.add_argument("--phi", type=float, default=16.7, metavar="DEG", help="the twin's dynamic friction angle (default 16.7)")
    cf.add_argument("--phi-start", type=float, default=25.0, metavar="DEG", help="the twin's static angle (default 25)")
    cf.add_argument("--cells", type=int, default=240, help="the twin's cells (default 240)")
    cf.add_argument("--table-from", type=Path, default=None, metavar="JSON",
                    help="reuse the twin table of an earlier output on the same files and grid (no twin runs)")
    cf.add_argument("--exclude", default="", metavar="JOB,...",
                    help="job ids left out of the fit (with --table-from: their rows of the old table)")
    cf.add_argument("-o", "--output", type=Path, required=True, help="output file (JSON)")
    cf.set_defaults(handler=_collapse_fit)


def _collapse(args) -> int:
    import json

    from granflow_io import write_text
    from workflows.collapse import collapse_from_campaign

    out = collapse_from_campaign(args.campaign_dir, progress=lambda m: print(m, file=sys.stderr))
    path = args.output or args.campaign_dir / "collapse.json"
    write_text(path, json.dumps(out, indent=2))
    for job in out["jobs"]:
        e, r, dep = job["erosion"], job["runout"], job["deposit"]
        rest = job["kinetic_rest_after_s"]
        print(f"job {job['job']}: column {job['column']['height_above_bed_d']:.1f} d above a {job['bed_depth_d']:.1f} d "
              f"bed; eroded {1e3 * e['largest_m']:.3g} mm ({e['largest_d']:.2f} d) deep at most, "
              f"{e['mobilised_bed_grains']} of {e['bed_grains']} bed grains mobilised; runout {r['final_d']:.1f} d "
              f"(sides {r['sides_d'][0]:.1f} / {r['sides_d'][1]:.1f} d), front at {r['front_speed_m_s'] or float('nan'):.3g} m/s; "
              f"flowing layer up to {job['largest_body_speed_m_s']:.3g} m/s; "
              + (f"at rest {rest:.3g} s after the cut" if rest is not None else "still moving at the last frame")
              + (f"; deposit {dep['slope_deg']:.1f} +- {dep['stderr_deg']:.1f} deg" if dep else ""))
    for job, reason in out["left_out"].items():
        print(f"left out {job}: {reason}")
    if args.twin:
        out["twins"] = _collapse_twins(out["jobs"], args)
        write_text(path, json.dumps(out, indent=2))
    print(f"wrote {path}")
    return 0


def _collapse_twins(jobs, args) -> list:
    """Each job's continuum twin at each erosion speed of --twin, printed beside the DEM's numbers."""
    from continuum.core.solver import solve
    from workflows.collapse import continuum_twin, twin_measures

    try:
        speeds = [float(v) for v in args.twin.split(",")]
    except ValueError:
        raise SystemExit(f"granflow: campaign collapse: --twin = {args.twin!r} is not a comma-separated list "
                         "of erosion speeds in m/s") from None
    rows = []
    for job in jobs:
        d = job["diameter"]
        e, r = job["erosion"], job["runout"]
        dep = job["deposit"]["slope_deg"] if job["deposit"] else float("nan")
        print(f"job {job['job']} DEM: erosion {1e3 * e['largest_m']:.3g} mm, runout {1e3 * r['final_m']:.3g} mm, "
              f"flowing layer up to {job['largest_body_speed_m_s']:.3g} m/s, peak kinetic energy along the flow "
              f"{1e6 * job['peak_kinetic_energy_along_J_per_m']:.3g} uJ/m per side, at rest "
              f"{job['kinetic_rest_after_s'] if job['kinetic_rest_after_s'] is not None else float('nan'):.3g} s, "
              f"deposit {dep:.1f} deg")
        for v in speeds:
            params = {"phi_start": args.phi_start, "erosion_speed": v, "deposition_speed": args.deposition_speed,
                      "rest_layer": 0.3}
            case = continuum_twin(job, params, {"phi": args.phi}, cells=args.cells,
                                  t_end=max(0.5, 2.0 * (job["kinetic_rest_after_s"] or 0.5)))
            m = twin_measures(solve(case), d, args.phi, case.closure.rho_s)
            rows.append({"job": job["job"], "erosion_speed": v, "phi": args.phi, "phi_start": args.phi_start,
                         "deposition_speed": args.deposition_speed, "cells": args.cells, **m})
            rest = m["kinetic_rest_after_s"]
            print(f"  twin v_e {v:g} m/s: erosion {1e3 * m['largest_erosion_m']:.3g} mm, runout "
                  f"{1e3 * m['runout_m']:.3g} mm, flowing layer up to {m['largest_body_speed_m_s']:.3g} m/s "
                  f"(anywhere {m['largest_speed_m_s']:.3g}), peak kinetic energy {1e6 * m['peak_kinetic_energy_J_per_m']:.3g} "
                  "uJ/m, at rest "
                  + (f"{rest:.3g} s" if rest is not None else "not by the end")
                  + (f", deposit {m['deposit_slope_deg']:.1f} deg" if m["deposit_slope_deg"] is not None else ""))
    return rows


def _collapse_fit(args) -> int:
    import json

    import numpy as np

    from granflow_io import write_text
    from workflows.collapse_calibration import OBSERVABLES, calibrate, speed_grid

    fitted = [o.strip() for o in args.fit.split(",") if o.strip()]
    bad = [o for o in fitted if o not in OBSERVABLES]
    if bad or len(fitted) < 1:
        raise SystemExit(f"granflow: campaign collapse-fit: --fit = {args.fit!r}: {', '.join(bad) or 'empty'} "
                         f"not among {', '.join(OBSERVABLES)}")
    try:
        ve = speed_grid(args.erosion_speeds, "--erosion-speeds")
        vd = speed_grid(args.deposition_speeds, "--deposition-speeds")
    except ValueError as exc:
        raise SystemExit(f"granflow: campaign collapse-fit: {exc}") from None
    for f in args.collapse_files:
        if not f.is_file():
            raise SystemExit(f"granflow: campaign collapse-fit: COLLAPSE_JSON = {str(f)!r} is not a file "
                             "(run `granflow campaign collapse DIR` first)")
    table = None
    if args.table_from:
        old = json.loads(args.table_from.read_text())
        table = np.array(old["table"], dtype=float)
    try:
        out = calibrate(args.collapse_files, ve, vd, {"phi_start": args.phi_start, "rest_layer": 0.3},
                        {"phi": args.phi}, cells=args.cells, fitted=fitted, table=table,
                        exclude=[j.strip() for j in args.exclude.split(",") if j.strip()],
                        progress=lambda m: print(m, file=sys.stderr))
    except ValueError as exc:
        raise SystemExit(f"granflow: campaign collapse-fit: {exc}") from None
    write_text(args.output, json.dumps(out, indent=2))
    fit = out["fit"]
    if not fit.get("converged"):
        print(f"no fit: {fit.get('reason')}; wrote {args.output}")
        return 1
    for key, label in (("erosion_speed", "v_e"), ("deposition_speed", "v_d")):
        r = fit["rates"][key]
        lo, hi = r["interval_m_s"]
        print(f"{label} = {r['value_m_s']:.3g} m/s, {100 * fit['confidence']:.0f} % interval [{lo:.3g}, {hi:.3g}] "
              f"(grid {r['grid_m_s'][0]:g}-{r['grid_m_s'][1]:g})")
    print(f"{fit['n']} measures of {len(out['jobs'])} jobs, {fit['dof']} degrees of freedom, residual "
          f"{100 * fit['residual_std_log']:.1f} % (log), correlation of ln v_e and ln v_d {fit['correlation']:.2f}"
          + (f"; ON THE GRID'S EDGE: {', '.join(fit['on_grid_edge'])}" if fit["on_grid_edge"] else ""))
    for o, p in fit["per_observable"].items():
        print(f"  {o:8s} {'fitted   ' if p['fitted'] else 'predicted'} twin / DEM {p['twin_over_dem_mean']:.3g} "
              f"(rms {100 * p['rms_log_ratio']:.0f} %, {p['n']} jobs)")
    for row in out["leave_one_out"]:
        if "rates_m_s" in row:
            job = out["jobs"][row["job"]]
            print(f"  without job {job['job']} (a {job['aspect_ratio'] or float('nan'):.2f}, bed {job['bed_depth_d']:.1f} d): "
                  f"v_e {row['rates_m_s'][0]:.3g}, v_d {row['rates_m_s'][1]:.3g} m/s; its twin / DEM "
                  + ", ".join(f"{o} {v:.3g}" for o, v in row["twin_over_dem"].items()))
    worst = max((abs(math.log(c["spline_over_direct"])) for c in out.get("check_at_fit", [])), default=0.0)
    print(f"spline against direct twin runs at the fitted rates: largest difference {100 * worst:.1f} %; "
          f"wrote {args.output}")
    return 0
