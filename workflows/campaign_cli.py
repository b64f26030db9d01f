"""``granflow campaign run | ship | checkpoint | restore | status | stop-law | erosion-rate | deposition-rate``, with ``collapse | collapse-fit`` in workflows/collapse_cli.py, ``granflow calibrate``, ``granflow report``."""
from __future__ import annotations

import sys
from pathlib import Path

from workflows import collapse_cli


def register(subparsers) -> None:
    top = subparsers.add_parser("campaign", help="DEM campaigns: sweeps of scenes run as resumable jobs")
    group = top.add_subparsers(dest="campaign_command", required=True, metavar="CAMPAIGN_COMMAND")
    run = group.add_parser(
        "run", help="expand CAMPAIGN.toml into scenes and run every pending job (run + analysis)",
        description="Expand CAMPAIGN.toml (a base scene and sweeps) into scenes, one job folder per scene id "
                    "in DIR/jobs/, and run the pending ones through a concurrent.futures executor. Re-running "
                    "resumes: finished jobs are skipped, killed ones restart, failed ones are kept unless "
                    "--retry-failed. Writes DIR/results.csv and DIR/results.h5.")
    run.add_argument("campaign", type=Path, help="campaign TOML file")
    run.add_argument("--out", type=Path, required=True, help="campaign folder")
    run.add_argument("--workers", type=int, default=2, help="jobs at a time (default 2)")
    run.add_argument("--executor", choices=("local", "dask"), default="local",
                     help="local process pool (default) or dask.distributed")
    run.add_argument("--scheduler", help="dask only: address of a running scheduler whose workers you started "
                                         "(default: a LocalCluster)")
    run.add_argument("--retry-failed", action="store_true", help="run failed jobs again")
    run.set_defaults(handler=_run)

    ship = group.add_parser(
        "ship", help="copy a campaign's finished products (not the particle files) into a data folder",
        description="Copy per finished job scene.toml, job.json, run.json, coefficients.json and fields.h5 "
                    "into DEST/jobs/<id>/, with DEST/results.csv and DEST/PROVENANCE.md (command, commit, "
                    "versions, machine, wall times). Re-running adds the jobs finished since.")
    ship.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    ship.add_argument("--to", type=Path, required=True, metavar="DEST", help="data folder, e.g. data/reference-width")
    ship.set_defaults(handler=_ship)

    ck = group.add_parser(
        "checkpoint", help="pack the unfinished jobs' newest restarts, to carry the campaign to another machine",
        description="Write FILE (.tar.gz) with, per unfinished job that has a restart, its scene.toml, "
                    "run/restart/state.json and the restart file it names (not the particle files). "
                    "`campaign restore` unpacks it; `campaign run` then resumes those jobs.")
    ck.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    ck.add_argument("--to", type=Path, required=True, metavar="FILE", help="checkpoint file, e.g. "
                                                                         "checkpoints/reference-width.tar.gz")
    ck.set_defaults(handler=_checkpoint)

    rs = group.add_parser(
        "restore", help="lay out a campaign folder from its shipped data and a checkpoint",
        description="Copy the shipped jobs of a `campaign ship` folder into DIR as `campaign run` writes them "
                    "(so it skips them) and unpack a `campaign checkpoint` file (so it resumes those jobs). "
                    "Jobs already in DIR are kept as they are.")
    rs.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder to lay out")
    rs.add_argument("--shipped", type=Path, metavar="DATA", help="shipped folder, e.g. data/reference-width")
    rs.add_argument("--checkpoint", type=Path, metavar="FILE", help="file of `campaign checkpoint`")
    rs.set_defaults(handler=_restore)

    status = group.add_parser("status", help="jobs by state, failures with reasons, time used and left",
                              description="Read DIR's job folders (nothing is run): jobs by state, failed jobs "
                                          "with their reasons, jobs claimed by a running driver, time used and "
                                          "an estimate of the time left.")
    status.add_argument("folder", type=Path, metavar="DIR", help="campaign folder")
    status.add_argument("--workers", type=int, default=1, help="workers assumed for the time-left estimate")
    status.set_defaults(handler=_status)

    stop = group.add_parser(
        "stop-law", help="fit the stop law of thin layers to a slope scan (campaigns/stop-law.toml)",
        description="Bracket theta_stop(h) at each depth of DIR's finished jobs (arrested below, flowing above), "
                    "fit tan(theta_stop) = mu_1 + (mu_2 - mu_1) L / (L + h) and print the continuum case "
                    "parameters phi, phi_start and stop_depth with intervals; writes DIR/stop_law.json.")
    stop.add_argument("campaign_dirs", type=Path, nargs="+", metavar="DIR",
                      help="campaign folder (of `campaign run`) or shipped data folder (its results.csv); "
                           "several are fitted together, a job in more than one counted once")
    stop.add_argument("-o", "--output", type=Path, help="output file (default the first DIR/stop_law.json)")
    stop.set_defaults(handler=_stop_law)

    ero = group.add_parser(
        "erosion-rate", help="fit the erosion law's rate to tilted deep layers (campaigns/erosion-rate.toml)",
        description="Follow the static/flowing interface in each finished job's frames (the layer settled flat, "
                    "then tilted above its start angle), fit its descent rate, and fit rate = v_e (sin(theta) - "
                    "sin(theta_s)) over the slopes: prints the continuum case parameters erosion_speed and "
                    "phi_start with intervals; writes DIR/erosion_rate.json.")
    ero.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    ero.add_argument("--threshold", type=float, default=0.01, metavar="U",
                     help="the interface's velocity in sqrt(g d) (default 0.01; 0.005 and 0.02 give the spread)")
    ero.add_argument("--phi-start", type=float, default=25.0, metavar="DEG",
                     help="the continuum's static angle for the erosion_speed bound where no front is resolved "
                          "(default 25, the shipped cases')")
    ero.add_argument("-o", "--output", type=Path, help="output file (default DIR/erosion_rate.json)")
    ero.set_defaults(handler=_erosion_rate)

    collapse_cli.register(group)

    dep = group.add_parser(
        "deposition-rate", help="fit the deposition law's rate to decelerating layers "
                                "(campaigns/deposition-rate.toml)",
        description="Follow each finished job's arrest in its frames (a layer launched on a steep slope, then "
                    "dropped below its stop angle): the rise of the interface between moving and resting "
                    "grains (where they move at a share of the surface velocity), and the layer's "
                    "deceleration and friction; fit rise = v_d (sin(theta_d) - sin(theta)) over the slopes where "
                    "the rise is resolved: prints deposition_speed and phi with intervals; writes "
                    "DIR/deposition_rate.json.")
    dep.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    dep.add_argument("--fraction", type=float, default=0.1, metavar="F",
                     help="the interface where the grains move at this share of the surface velocity (default "
                          "0.1; 0.05 and 0.2 give the spread)")
    dep.add_argument("-o", "--output", type=Path, help="output file (default DIR/deposition_rate.json)")
    dep.set_defaults(handler=_deposition_rate)

    cal = subparsers.add_parser(
        "calibrate", help="fit the closure relations to a campaign's coefficients; writes closure.json",
        description="Fit C(h/d), the flow-rate relation, E1 and C* of C = C* E1 / (E1 + alpha_cu Fr d/h), "
                    "alpha_cu, beta_cu and phi to the finished jobs of DIR, and the trends of r_h, r_U, r_C "
                    "with width/d and h/d extrapolated to a target channel.")
    cal.add_argument("campaign_dir", type=Path, metavar="DIR", help="campaign folder (of `campaign run`)")
    cal.add_argument("-o", "--output", type=Path, help="closure file (default DIR/closure.json)")
    cal.add_argument("--target-width", type=float, help="target channel width in m (default 0.1, the thesis's)")
    cal.add_argument("--target-depth", type=float,
                     help="target flow depth in diameters (default: the campaign's median h/d)")
    cal.add_argument("--include-unsteady", action="store_true",
                     help="use sampled runs whose steady test failed (flagged in closure.json)")
    cal.add_argument("--allow-partial", action="store_true",
                     help="exit 0 even when some values fail the quality gate (they are written as not fitted; "
                          "a continuum run then needs them inline in the case's [closure] table)")
    cal.add_argument("--no-figures", action="store_true", help="skip the calibration PNGs")
    cal.set_defaults(handler=_calibrate)

    rep = subparsers.add_parser("report", help="report.md and PNG figures from a campaign/demo folder's files",
                                description="Build DIR/report/report.md from the files in DIR alone.")
    rep.add_argument("folder", type=Path, metavar="DIR", help="campaign or demo folder")
    rep.add_argument("--out", type=Path, help="report folder (default DIR/report)")
    rep.set_defaults(handler=_report)


def _run(args) -> int:
    from workflows.campaign import Campaign, job_state, run_campaign

    campaign = Campaign.from_toml(args.campaign)
    campaign.scenes()                                  # bad sweep values fail before any folder is made
    run = run_campaign(campaign, args.out, workers=args.workers, executor=args.executor,
                       address=args.scheduler, retry_failed=args.retry_failed)
    states = [job_state(run.out / "jobs" / j)["status"] for j in run.jobs]
    print(f"{len(states)} jobs: {states.count('done')} done, {states.count('failed')} failed, "
          f"{states.count('pending')} pending" + (f" ({len(run.elsewhere)} running under another driver)"
                                                  if run.elsewhere else "") + f"; results: {run.results}")
    if run.failed:
        print(f"granflow: campaign: {len(run.failed)} job(s) failed: "
              + "; ".join(f"{j}: {r}" for j, r in list(run.failed.items())[:3]), file=sys.stderr)
        return 1
    return 0


def _status(args) -> int:
    from workflows.campaign_status import campaign_status, status_lines

    for line in status_lines(campaign_status(args.folder, workers=args.workers)):
        print(line)
    return 0


def _ship(args) -> int:
    from workflows.ship import ship

    summary = ship(args.campaign_dir, args.to, command="granflow " + " ".join(sys.argv[1:]))
    print(f"shipped {len(summary['shipped'])} jobs ({summary['bytes'] / 1e6:.2f} MB) to {args.to}; "
          f"{len(summary['pending'])} not finished yet")
    if summary["over_size_limit"]:
        print("warning: the data folder is over 30 MB", file=sys.stderr)
    return 0


def _checkpoint(args) -> int:
    from workflows.carry import checkpoint

    out = checkpoint(args.campaign_dir, args.to)
    for jid, st in out["jobs"].items():
        sim = st["simulated_s"]
        print(f"  {jid}: resumes at {st['next_phase']}" + (f", {sim:.2f} s simulated" if sim is not None else ""))
    print(f"checkpoint of {len(out['jobs'])} unfinished jobs ({out['bytes'] / 1e6:.2f} MB) in {args.to}")
    return 0


def _restore(args) -> int:
    from workflows.carry import restore

    out = restore(args.campaign_dir, shipped=args.shipped, checkpoint_file=args.checkpoint)
    print(f"{args.campaign_dir}: {len(out['shipped'])} shipped jobs laid out, {len(out['resumable'])} jobs "
          f"to resume from their restart, {len(out['kept'])} already there and kept")
    return 0


def _stop_law(args) -> int:
    import json

    from granflow_io import write_text
    from workflows.stop_law import stop_law_from_folders

    fit = stop_law_from_folders(args.campaign_dirs)
    out = args.output or args.campaign_dirs[0] / "stop_law.json"
    write_text(out, json.dumps(fit, indent=2))
    m = fit["model_parameters"]
    level = round(100 * fit["level"])
    for key, unit in (("phi_deg", "deg"), ("phi_start_deg", "deg"), ("stop_depth_d", "d")):
        v = m[key]
        if v.get("value") is None:
            print(f"{key}: not fitted ({v['reason']})")
            continue
        a, b = v["interval"]
        print(f"{key}: {v['value']:.3f} {unit} ({level} % interval [{a:.3f}, {b:.3f}], "
              f"{fit['dof']} degrees of freedom)")
    print(f"{len(fit['depth_d'])} bracketed depths, {fit['undecided_runs']} undecided run(s), "
          f"reduced chi^2 {fit['reduced_chi2']:.2f}; wrote {out}")
    return 0


def _deposition_rate(args) -> int:
    import json

    from granflow_io import write_text
    from workflows.deposition_rate import deposition_rate_from_campaign

    if not 0.0 < args.fraction < 1.0:
        print(f"granflow: campaign deposition-rate: --fraction = {args.fraction:g} is outside (0, 1) "
              "(a share of the surface velocity)", file=sys.stderr)
        return 2
    out = deposition_rate_from_campaign(args.campaign_dir, args.fraction,
                                        progress=lambda m: print(m, file=sys.stderr))
    path = args.output or args.campaign_dir / "deposition_rate.json"
    write_text(path, json.dumps(out, indent=2))
    for job in sorted(out["jobs"], key=lambda j: j["slope_deg"]):
        dec = job["deceleration"]
        parts = [f"{job['slope_deg']:5.1f} deg  job {job['job']}: U {dec['u_first']:.3g} m/s at the drop"]
        if "friction" in job:
            mu = job["friction"]
            parts.append(f"decelerates at {dec['value']:.3g} +- {dec['stderr']:.2g} m/s^2 (mu_eff {mu['value']:.4f} "
                         f"+- {mu['stderr']:.2g}; a Coulomb layer stops {dec.get('coulomb_arrest_after', float('nan')):.3g} s "
                         "after the drop)")
        rel = job["relative_interface"]
        if "rise" in job:
            parts.append(f"u = {rel['fraction']:g} u_surface rises at {job['rise']:.3g} +- {job['error']:.2g} m/s "
                         f"({rel['from_height_d']:.1f} -> {rel['to_height_d']:.1f} d above the base)")
        else:
            parts.append(f"u = {rel['fraction']:g} u_surface: {rel['reason']}")
        rest = [job[f"{key}_at_rest_after"] for key in ("layer", "base_band", "surface")]
        parts.append("at rest (below 1 % of sqrt(g d)): layer " + ", base band ".join(
            f"{v:.3g} s" if v is not None else "not" for v in rest[:2]) + ", surface "
            + (f"{rest[2]:.3g} s after the drop" if rest[2] is not None else "not in the frames"))
        print("; ".join(parts))
    listed = {job["job"] for job in out["jobs"]}
    for job, reason in out["left_out"].items():
        if job not in listed:
            print(f"left out {job}: {reason}")
    mu = out["friction"]
    if mu:
        iv, phi = mu["interval"], mu["phi_deg"]
        print(f"friction of the decelerating layers: mu_eff {mu['value']:.4f} (95 % interval [{iv[0]:.4f}, "
              f"{iv[1]:.4f}], {mu['dof']} dof, reduced chi^2 {mu['reduced_chi2']:.2f}), i.e. the model's phi "
              f"{phi['value']:.2f} deg (surface angle at rest {mu['surface_angle_deg']:.2f} deg)")
    fit = out["fit"]
    if fit is None:
        print(f"deposition law not fitted: {out['reason']}; wrote {path}")
        return 0
    _print_threshold_law(fit, "deposition_speed", (("theta_d_deg", "theta_d (where deposition stops)"),
                                                   ("phi_deg", "phi")))
    print(f"wrote {path}")
    return 0


def _print_threshold_law(fit: dict, speed: str, angles) -> None:
    """The rate and angles of a fitted threshold law (``erosion_rate.fit_threshold_law``) with
    their intervals; an interval's end beyond sin(phi) = 1 is printed as such."""
    level = round(100 * fit["level"])
    v = fit[speed]
    print(f"{speed}: {v['value']:.4g} m/s ({level} % interval [{v['interval'][0]:.4g}, {v['interval'][1]:.4g}], "
          f"{fit['dof']} degrees of freedom, reduced chi^2 {fit['reduced_chi2']:.2f})")
    for key, label in angles:
        e = fit[key]
        iv = e.get("interval")
        if e["value"] is None or not iv:
            print(f"{label}: not determined ({e.get('reason', 'outside the physical range')})")
        else:
            ends = [f"{x:.2f}" if x is not None else "beyond the model's range" for x in iv]
            print(f"{label}: {e['value']:.2f} deg ({level} % interval [{ends[0]}, {ends[1]}])")


def _erosion_rate(args) -> int:
    import json

    from granflow_io import write_text
    from workflows.erosion_rate import erosion_rate_from_campaign, erosion_speed_bound

    if not 0.0 < args.threshold < 1.0:
        print(f"granflow: campaign erosion-rate: --threshold = {args.threshold:g} is outside (0, 1) "
              "(the interface's velocity in sqrt(g d))", file=sys.stderr)
        return 2
    out = erosion_rate_from_campaign(args.campaign_dir, args.threshold, progress=lambda m: print(m, file=sys.stderr))
    path = args.output or args.campaign_dir / "erosion_rate.json"
    write_text(path, json.dumps(out, indent=2))
    for job in out["jobs"]:
        if "rate" in job:
            print(f"{job['slope_deg']:5.1f} deg  job {job['job']}: front descends at {job['rate']:.4g} "
                  f"+- {job['error']:.2g} m/s (threshold spread {job['threshold_spread'] or 0:.2g} m/s)")
    for job in sorted(out["jobs"], key=lambda j: j["slope_deg"]):
        r = job["by_threshold"][f"{args.threshold:g}"]
        base = job["near_base_speed_sqrt_gd"]
        head = (f"{job['slope_deg']:5.1f} deg  job {job['job']}: grains 1-3 d above the base at {base['first']:.3g} "
                f"-> {base['last']:.3g} sqrt(g d) from {base['times'][0]:.4g} to {base['times'][1]:.4g} s")
        if "arrest_rate" in job:
            print(f"{head}; {out['left_out'][job['job']]}")
        elif "base_failed" in job:
            f = job["base_failed"]
            v_e = erosion_speed_bound(f["front_speed_lower_bound"], job["slope_deg"], args.phi_start)
            print(f"{head}; failed down to its base {1e3 * f['after_tilt_start']:.3g} ms after the tilt began "
                  f"(parting from the {f['control_slope_deg']:g} deg control): a front faster than "
                  f"{f['front_speed_lower_bound']:.3g} m/s"
                  + (f", i.e. erosion_speed > {v_e:.3g} m/s with phi_start = {args.phi_start:g} deg" if v_e else ""))
        elif "rate" not in job:
            print(f"{head}; {r['reason']}")
    listed = {job["job"] for job in out["jobs"]}
    for job, reason in out["left_out"].items():
        if job not in listed:
            print(f"left out {job}: {reason}")
    ve = [erosion_speed_bound(j["base_failed"]["front_speed_lower_bound"], j["slope_deg"], args.phi_start)
          for j in out["jobs"] if "base_failed" in j]
    ve = [v for v in ve if v]
    if ve:
        # each slope's bound holds for the one v_e of the law: the largest of them binds
        print(f"erosion_speed > {max(ve):.3g} m/s with phi_start = {args.phi_start:g} deg (the largest of the "
              f"{len(ve)} slopes' bounds; the protocol's tilt and frames set them, not the grains)")
    fit = out["fit"]
    if fit is None:
        bound = out["front_speed_lower_bound"]
        print(f"erosion law not fitted: {out['reason']}"
              + (f"; the layers that failed down to their base bound the front speed from "
                 f"below at {bound:.3g} m/s" if bound else "") + f"; wrote {path}")
        return 0
    _print_threshold_law(fit, "erosion_speed", (("theta_s_deg", "theta_s (surface angle at rest)"),
                                                ("phi_start_deg", "phi_start")))
    print(f"wrote {path}")
    return 0


def _calibrate(args) -> int:
    from workflows.calibrate import calibrate
    from workflows.calibration_summary import summary_lines

    out = args.output or args.campaign_dir / "closure.json"
    closure = calibrate(args.campaign_dir, out, target_width=args.target_width, target_depth=args.target_depth,
                        include_unsteady=args.include_unsteady)
    if not args.no_figures:
        from workflows.calibration_figures import plot_calibration

        plot_calibration(closure, Path(out).parent)
    for line in summary_lines(closure):
        print(line)
    print(f"wrote {out}", file=sys.stderr)
    if closure["not_fitted"]:
        print(f"granflow: calibrate: {len(closure['not_fitted'])} value(s) not fitted ("
              + ", ".join(closure["not_fitted"]) + ")" + ("; --allow-partial: a continuum run needs them inline"
                                                          if args.allow_partial else
                                                          "; closure.json marks them; use --allow-partial to accept"),
              file=sys.stderr)
        return 0 if args.allow_partial else 3
    return 0


def _report(args) -> int:
    from workflows.report import write_report

    path = write_report(args.folder, args.out)
    print(f"report: {path}")
    return 0
