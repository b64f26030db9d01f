"""``granflow dem analyze``: particle data -> fields.h5, coefficients.json, PNG figures."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from dem.analysis import fields as fields_mod
from dem.analysis import measures, rheology, sources


def register(group) -> None:
    p = group.add_parser(
        "analyze", help="cross-section maps, flow depth, wall ratios, shape factors, f0 and mu(I)",
        description="Analyse RUN_DIR/particles.h5 (or a particles.h5 / LAMMPS dump custom file given directly, "
                    "or any trajectory MDAnalysis reads, with --units and a radius): "
                    "writes fields.h5, coefficients.json and PNG figures to --out (default RUN_DIR).")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder (or a particle file)")
    p.add_argument("--out", type=Path, help="output folder (default: RUN_DIR)")
    p.add_argument("--bin-width", type=float, help="bin size across the width, in diameters (default 1)")
    p.add_argument("--bin-height", type=float, help="bin size normal to the bed, in diameters (default: bin width)")
    p.add_argument("--z-top", type=float, help="top of the binned region, in diameters (default: from the data)")
    p.add_argument("--exclude-y", type=float, nargs=2, metavar=("Y0", "Y1"),
                   help="leave this interval along the flow out of the sampling window, in diameters (a weir)")
    p.add_argument("--start-time", type=float, help="first sampled time used, s")
    p.add_argument("--stop-time", type=float, help="last sampled time used, s")
    p.add_argument("--stride", type=int, default=1, help="use every STRIDE-th frame")
    p.add_argument("--blocks", type=int, default=10, help="blocks for the standard errors (default 10)")
    p.add_argument("--velocity-threshold", type=float, default=1e-3,
                   help="bed where v falls to this fraction of the largest free-surface velocity (default 0.001)")
    p.add_argument("--surface-fraction", type=float, default=0.5,
                   help="free surface where c falls to this fraction of the column's largest c (default 0.5)")
    p.add_argument("--plateau-tolerance", type=float, default=0.05,
                   help="relative deviation from the centre profile for the wall-influence lengths (default 0.05)")
    p.add_argument("--c-star", type=float, default=0.64, help="C* of g0 and of the f0 fit (default 0.64)")
    p.add_argument("--fit-c-star", action="store_true", help="fit C* in f0 as well")
    p.add_argument("--stress", choices=("auto", "yes", "no"), default="auto",
                   help="bin per-atom stress (auto: when recorded)")
    p.add_argument("--types", type=int, nargs="+", help="particle types to include (default: all)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    sources.add_arguments(p)
    p.set_defaults(handler=analyze_command)


def _wall_cost(run_dir: Path):
    """Wall seconds per simulated second of the run's sampling phase, from run.json (None if unknown)."""
    rec = run_dir / "run.json" if run_dir.is_dir() else run_dir.parent / "run.json"
    if not rec.exists():
        return None
    try:
        data = json.loads(rec.read_text())
    except ValueError:
        return None
    phase = (data.get("phases") or {}).get("sample") or {}
    wt, st = phase.get("wall_time"), phase.get("time")
    if not (wt and st):
        wt, st = data.get("wall_time"), data.get("simulated_time")
    try:
        return float(wt) / float(st) if wt and st and float(st) > 0 else None
    except (TypeError, ValueError):
        return None


def analyze(target: Path, out: Path | None = None, *, bin_spec: fields_mod.BinSpec | None = None,
            measure_spec: measures.MeasureSpec | None = None, rheology_spec: rheology.RheologySpec | None = None,
            source: sources.SourceSpec | None = None, figures=True, progress=False):
    """The whole analysis as a function (the CLI, tests and notebooks call this).

    ``target`` is a run folder or a particle file; ``source`` says how to open files of
    other codes (MDAnalysis input: units and radii, see :mod:`dem.analysis.sources`)."""
    target = Path(target)
    out = Path(out) if out else (target if target.is_dir() else target.parent)
    out.mkdir(parents=True, exist_ok=True)
    frames = sources.open_source(target, source)
    t0 = time.perf_counter()
    fm = fields_mod.coarse_grain(frames, bin_spec or fields_mod.BinSpec(), progress=progress)
    fm.save(out / "fields.h5")
    co = measures.measure(fm, measure_spec or measures.MeasureSpec(),
                          wall_time_per_sampled_second=_wall_cost(target))
    rh = rheology.analyse(fm, co, rheology_spec or rheology.RheologySpec())
    co = co.with_rheology(rh)
    co.save(out / "coefficients.json")
    written = []
    if figures:
        from dem.analysis.figures import write_figures  # matplotlib only when figures are asked for
        written = write_figures(fm, co, out)
    return fm, co, written, time.perf_counter() - t0


def analyze_command(args) -> int:
    target = args.run_dir
    source = sources.spec_from_args(args)
    probe = sources.open_source(target, source)  # fail early, before any output folder is made
    d = fields_mod.Geometry.from_frames(probe).diameter
    scale = lambda v: None if v is None else v * d  # noqa: E731
    spec = fields_mod.BinSpec(
        bin_width=scale(args.bin_width), bin_height=scale(args.bin_height), z_top=scale(args.z_top),
        exclude_y=tuple(scale(v) for v in args.exclude_y) if args.exclude_y else None,
        start_time=args.start_time, stop_time=args.stop_time, stride=args.stride, n_blocks=args.blocks,
        types=tuple(args.types) if args.types else None,
        stress={"auto": None, "yes": True, "no": False}[args.stress])
    mspec = measures.MeasureSpec(velocity_threshold=args.velocity_threshold, surface_fraction=args.surface_fraction,
                                 plateau_tolerance=args.plateau_tolerance)
    rspec = rheology.RheologySpec(c_star=args.c_star, fit_c_star=args.fit_c_star)
    fm, co, written, seconds = analyze(target, args.out, bin_spec=spec, measure_spec=mspec, rheology_spec=rspec,
                                       source=source, figures=not args.no_figures,
                                       progress=not args.quiet)
    out = args.out or (target if target.is_dir() else target.parent)

    def fmt(name):
        e = co.values.get(name)
        if e is None or e["value"] is None:
            return f"{name} = {e.get('verdict', 'n/a') if e else 'n/a'}"
        se = e["stderr"]
        return f"{name} = {e['value']:.4g}" + (f" +- {se:.2g}" if se is not None and math.isfinite(se) else "")

    names = ("h_mean", "h_wall", "U", "C", "r_h", "r_U", "r_C", "alpha_cu", "beta_cu", "Fr", "L_v", "L_c")
    print(f"{fm.n_frames} frames, {fm.sampled_time:.4g} s sampled, {fm.x_edges.size - 1} x {fm.z_edges.size - 1} "
          f"bins, {seconds:.1f} s")
    print("; ".join(fmt(n) for n in names if n in co.values))
    for key in ("fit_fo_tau", "fit_fo_p", "fit_mu_I"):
        fit = (co.rheology or {}).get(key)
        if fit:
            if fit.get("converged"):
                print(f"{key}: " + ", ".join(f"{k} = {v['value']:.4g} +- {v['stderr']:.2g}"
                                             for k, v in fit["parameters"].items()))
            else:
                print(f"{key}: not fitted ({fit.get('reason')})")
    print(f"wrote {out / 'fields.h5'}, {out / 'coefficients.json'}" +
          (f" and {len(written)} figures" if written else ""))
    return 0
