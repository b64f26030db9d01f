"""``granflow report DIR``: one report.md with PNG figures, built from the files in DIR alone.

DIR is a campaign folder (``campaign.json``, ``jobs/``, ``results.csv``) or a demo
folder holding one under ``campaign/``, with optional ``closure.json`` (calibration),
``continuum/<case>/solution.h5`` (continuum runs) and ``verification/report.md``.
Nothing is recomputed: every number and figure comes from those files.
"""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from workflows import reference
from workflows.calibration_figures import fmt, plot_calibration, pyplot, save_and_close
from granflow_io import write_text


# --------------------------------------------------------------------------- continuum figures

def plot_solution(solution_h5: Path, out_png: Path) -> dict:
    """Snapshots of every field of a solution.h5 and its attributes (read with h5py only)."""
    import h5py

    plt = pyplot()
    with h5py.File(solution_h5, "r") as f:
        x, t = f["x"][()], f["t"][()]
        names = [k for k in ("eta", "h", "z_b", "U", "C", "u", "b") if k in f]
        fields = {k: f[k][()] for k in names}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.0 * len(names)), sharex=True, squeeze=False)
    picks = np.unique(np.linspace(0, len(t) - 1, min(6, len(t))).astype(int))
    for ax, k in zip(axes[:, 0], names):
        for i in picks:
            ax.plot(x, fields[k][i], label=f"t = {t[i]:.3g} s")
        ax.set_ylabel(k)
    axes[0, 0].legend(fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("x (m)")
    fig.tight_layout()
    save_and_close(fig, Path(out_png))
    info = {"snapshots": int(len(t)), "t_end (s)": round(float(t[-1]), 4) if len(t) else None, "cells": int(len(x))}
    for k in ("scheme", "steps", "rejected_steps", "wall_time_s", "conservation_error", "removed_volume"):
        if k in attrs:
            val = attrs[k]
            val = val.item() if hasattr(val, "item") else val
            info[k] = f"{float(val):.4g}" if k in ("wall_time_s", "removed_volume") else val
    try:
        closure = json.loads(attrs.get("case", "{}")).get("closure") or {}
    except (TypeError, ValueError):
        closure = {}
    if closure:
        vals = closure.get("values", {})
        info["closure"] = f"{closure.get('source', '?')} (E1 {vals.get('e1', float('nan')):.3g}, " \
                          f"C* {vals.get('c_star', float('nan')):.3g}, phi {vals.get('phi', float('nan')):.3g} deg)"
    return info


# --------------------------------------------------------------------------- the report

def _find_campaign(folder: Path) -> Path | None:
    for cand in (folder, folder / "campaign"):
        if (cand / "campaign.json").exists():
            return cand
    return None


def write_report(folder, out=None) -> Path:
    """Write ``out/report.md`` (default ``folder/report``) from the files in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder")
    out = Path(out) if out else folder / "report"
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    md = [f"# granflow report: {folder.resolve().name}", "",
          "Built by `granflow report` from the files in this folder alone; every number below is read from "
          "them (results.csv / coefficients.json, closure.json, solution.h5, verification/).", ""]
    camp = _find_campaign(folder)
    if camp is None and not any((folder / p).exists() for p in ("closure.json", "continuum", "verification")):
        raise FileNotFoundError(f"{folder}: nothing to report (no campaign.json, closure.json, continuum/ or "
                                "verification/)")
    if camp is not None:
        md += _campaign_section(camp, fig_dir, out)
    closure_path = next((p for p in (folder / "closure.json", (camp or folder) / "closure.json") if p.exists()), None)
    if closure_path is not None:
        md += _closure_section(closure_path, fig_dir, out)
    # The shipped reference campaign (data/reference-width), labelled as shipped data.
    widths = (json.loads(closure_path.read_text()).get("fit_quality", {}).get("data", {}).get("width_over_d")
              if closure_path is not None else None)
    md += reference.section(fig_dir, out, campaign_widths=widths)
    cont = folder / "continuum"
    if cont.is_dir():
        md += _continuum_section(cont, fig_dir, out)
    ver = folder / "verification"
    if (ver / "report.md").exists():
        md += _verification_section(ver, fig_dir, out)
    timing = folder / "timing.json"
    if timing.exists():
        t = json.loads(timing.read_text())
        md += ["## Run times", "", "| stage | wall time (s) |", "|---|---|"]
        md += [f"| {k} | {val:.1f} |" for k, val in t.items() if isinstance(val, (int, float))]
        md += [""]
    return write_text(out / "report.md", "\n".join(md) + "\n")


def _rel(p: Path, out: Path) -> str:
    return os.path.relpath(p, out)


def _campaign_section(camp: Path, fig_dir: Path, out: Path) -> list[str]:
    import pandas as pd

    meta = json.loads((camp / "campaign.json").read_text())
    md = [f"## DEM campaign `{meta['name']}`", "",
          f"{len(meta['jobs'])} jobs ({meta['mode']} over " + ", ".join(f"`{k}` = {v}" for k, v in meta["sweep"].items())
          + f"), {meta['ranks']} MPI rank(s) per job.", ""]
    if not (camp / "results.csv").exists():
        return md + ["(no results.csv yet: run `granflow campaign run`)", ""]
    df = pd.read_csv(camp / "results.csv")
    swept = [f"scene.{k}" for k in meta["sweep"]]
    cols = ["job", "status", "verdict"] + [c for c in swept if c in df] + \
           [c for c in ("h_mean", "U", "C", "Fr", "r_h", "r_U", "r_C", "alpha_cu", "beta_cu", "wall_time") if c in df]
    md += ["| " + " | ".join(c.replace("scene.", "") for c in cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            val = row[c]
            if isinstance(val, float) and c in ("h_mean", "U", "C", "Fr", "r_h", "r_U", "r_C", "alpha_cu", "beta_cu"):
                se = row.get(f"{c}_stderr")
                cells.append("" if not np.isfinite(val) else f"{val:.4g}" + (f" ± {se:.2g}" if isinstance(se, float)
                                                                             and np.isfinite(se) else ""))
            elif isinstance(val, float):
                cells.append("" if not np.isfinite(val) else f"{val:.4g}")
            else:
                cells.append("" if pd.isna(val) else str(val))
        md.append("| " + " | ".join(cells) + " |")
    md.append("")
    failed = df[df["status"] == "failed"]
    if len(failed):
        md += ["Failed jobs:", ""] + [f"- `{r['job']}`: {r['reason']}" for _, r in failed.iterrows()] + [""]
    for _, row in df[df["status"] == "done"].iterrows():
        an = camp / "jobs" / row["job"] / "analysis"
        pngs = [p for p in ("maps.png", "profiles.png", "flow_depth.png") if (an / p).exists()]
        if not pngs:
            continue
        label = ", ".join(f"{c.replace('scene.', '')} = {row[c]}" for c in swept if c in row)
        md += [f"### job `{row['job']}` ({label}, {row['verdict']})", ""]
        for p in pngs:
            dst = fig_dir / f"{row['job']}_{p}"
            shutil.copyfile(an / p, dst)
            md.append(f"![{p}]({_rel(dst, out)})")
        md += _grains_figure(camp / "jobs" / row["job"], fig_dir / f"{row['job']}_grains.png", out)
        md.append("")
    return md


def _grains_figure(job: Path, png: Path, out: Path) -> list[str]:
    """The job's last frame drawn by ``granflow dem render`` (grains at true size), or why not."""
    from dem.analysis.render import render

    try:
        render(job / "run", png, analysis_dir=job / "analysis")
    except ValueError as exc:  # e.g. particles.h5 removed to save space: say so, keep the report
        return [f"(no picture of the grains: {str(exc).splitlines()[0]})"]
    return [f"![grains]({_rel(png, out)})"]


def _closure_section(path: Path, fig_dir: Path, out: Path) -> list[str]:
    from workflows.calibration_summary import THESIS_VALUES, summary_lines

    closure = json.loads(path.read_text())
    pngs = plot_calibration(closure, fig_dir)
    v, s = closure["values"], closure["stderr"]
    md = ["## Calibrated closure", "", f"From `{path.name}` ({closure['relation']}), "
          f"{len(closure['runs'])} runs. Intervals: 95 %, Student t with each fit's degrees of freedom; "
          "thesis: the values it reports (model-notes).", "",
          "| value | calibrated | stderr | 95 % interval | dof | thesis | unit |", "|---|---|---|---|---|---|---|"]
    nf, ci, dof = closure.get("not_fitted", {}), closure.get("interval95", {}), closure.get("dof", {})
    for k, unit in closure["units"].items():
        se = s.get(k)
        th = THESIS_VALUES.get(k)
        thesis = "" if th is None else th[0] + (f" ± {th[1]:g}" if th[1] else "")
        if v[k] is None:
            md.append(f"| {k} | **not fitted**: {nf.get(k, '')} | | | | {thesis} | {unit} |")
            continue
        iv = f"[{ci[k][0]:.4g}, {ci[k][1]:.4g}]" if k in ci else ""
        md.append(f"| {k} | {v[k]:.5g} | {'' if not se else f'{se:.2g}'} | {iv} | {dof.get(k, '')} | {thesis} "
                  f"| {unit} |")
    if nf:
        md += ["", f"**Partial closure:** {', '.join(nf)} did not pass the quality gate (docs/workflows.md); a "
               "continuum run with this closure needs them inline in the case's [closure] table."]
    md += ["", "```"] + summary_lines(closure) + ["```", ""]
    q = closure["fit_quality"]
    if q.get("unsteady_runs"):
        md += [f"**Note:** {len(q['unsteady_runs'])} of the runs did not pass the steady test "
               "(calibrated with --include-unsteady): these numbers show the pipeline, not the material.", ""]
    for name, fit in q["fits"].items():
        if isinstance(fit, dict) and "model" in fit:
            txt = f"- **{name}**: `{fit['model']}`; "
            if fit.get("converged") and fit.get("fitted") is False:
                txt += f"**refused by the quality gate**: {fit.get('reason')}; "
            if fit.get("converged"):
                txt += ", ".join(f"{k} = {p['value']:.4g} ± {(p['stderr'] or 0):.2g}" for k, p in fit["parameters"].items())
                txt += f"; R² = {fmt(fit.get('r2'))}, rms residual {fit['rms_residual']:.2g}, n = {fit['n']}"
            else:
                txt += f"not fitted: {fit.get('reason')}"
            md.append(txt)
    md.append("")
    md += [f"![{p.name}]({_rel(p, out)})" for p in pngs] + [""]
    rt = q["ratios"]
    md += ["### Wall ratios at the target channel", "",
           f"Target: width {rt['target']['width_m'] * 100:.3g} cm = {rt['target']['width_over_d']:.0f} d, "
           f"h/d = {rt['target']['h_over_d']:.3g}; campaign sampled width/d {rt['sampled']['width_over_d']} and "
           f"h/d {[round(x, 2) for x in rt['sampled']['h_over_d']]} (terms fitted: {rt['terms'] or 'none'}).", "",
           "Law: " + rt.get("law", "") + ".", "",
           "| ratio | campaign mean (min-max) | at target | 95 % confidence | 95 % prediction | W -> infinity | note |",
           "|---|---|---|---|---|---|---|"]
    for r in ("r_h", "r_U", "r_C"):
        m, ex = rt[r]["mean"], rt[r]["extrapolation"]
        val = "" if ex["value"] is None else f"{ex['value']:.3g} +- {ex['stderr']:.2g}"
        ci = _interval(ex.get("confidence_interval"))
        pi = _interval(ex.get("prediction_interval"))
        ri = rt[r].get("r_inf")
        inf = "" if not ri else f"{ri['value']:.3g} {_interval(ri['confidence_interval'])}"
        md.append(f"| {r} | {m['mean']:.3g} ({m['min']:.3g}-{m['max']:.3g}) | {val} | {ci} | {pi} | {inf} | "
                  f"{ex['note']} |")
    md += ["", "The thesis's 10 cm channel gave about 1.35, 1.45 and 1.15: scaled runs are only useful with the "
           "distance of their ratios from the full-size ones, which the table states.", ""]
    return md


def _interval(iv) -> str:
    return "" if not iv else f"[{iv[0]:.3g}, {iv[1]:.3g}]"


DEPOSIT_ROWS = (("at_rest_from_s", "at rest from (s)", "{}"), ("deposit_slope_deg", "deposit surface slope (deg)", "{:.3g}"),
                ("deposit_slope_stderr_deg", "its standard error (deg)", "{:.2g}"),
                ("friction_angle_deg", "friction angle (deg)", "{:.3g}"),
                ("deposit_slope_over_friction", "slope / friction angle", "{:.2f}"),
                ("moved_from_m", "material moved from x (m)", "{:.3g}"), ("moved_to_m", "to x (m)", "{:.3g}"),
                ("largest_erosion_m", "largest erosion (m)", "{:.3g}"),
                ("largest_speed_m_s", "largest speed (m/s)", "{:.3g}"),
                ("largest_final_speed_m_s", "largest final speed (m/s)", "{:.2g}"),
                ("mixture_volume_removed_m3", "mixture volume removed (m^3 over the width B; B = 1 m unless given)", "{:.2g}"))


def _deposit_table(summary_json: Path) -> list[str]:
    """The deposit a granular run left (continuum.cases.deposit, written by ``granflow continuum run``)."""
    if not summary_json.exists():
        return []
    dep = json.loads(summary_json.read_text()).get("deposit")
    if not dep:
        return []
    rows = ["| deposit | value |", "|---|---|"]
    for key, label, form in DEPOSIT_ROWS:
        if key in dep:
            v = dep[key]
            rows.append(f"| {label} | {'still moving at t_end' if v is None else form.format(v)} |")
    return rows + [""]


def _continuum_section(cont: Path, fig_dir: Path, out: Path) -> list[str]:
    md = ["## Continuum runs", ""]
    for sol in sorted(cont.glob("*/solution.h5")):
        case = sol.parent.name
        png = fig_dir / f"continuum_{case}.png"
        info = plot_solution(sol, png)
        md += [f"### {case}", "", "| " + " | ".join(info) + " |", "|" + "---|" * len(info),
               "| " + " | ".join(str(v) for v in info.values()) + " |", ""]
        md += _deposit_table(sol.parent / "summary.json")
        md += _ensemble_table(sol.parent / "ensemble.json")
        if (sol.parent / "ensemble.h5").exists():
            band = _ensemble_figure(sol.parent / "ensemble.h5", sol, fig_dir / f"continuum_{case}_band.png")
            md += [f"![{case} band]({_rel(band, out)})", ""]
        md += [f"![{case}]({_rel(png, out)})", ""]
    note = cont / "NOTE.md"
    if note.exists():
        md += [note.read_text(), ""]
    return md


def _ensemble_table(path: Path) -> list[str]:
    """The deposit's spread over closures drawn from the calibration (``continuum run --samples``)."""
    if not path.exists():
        return []
    e = json.loads(path.read_text())
    md = [f"Closure uncertainty: {e['finished']} runs with closures drawn from closure.json's covariance "
          f"(seed {e['seed']}; drawn: {', '.join(e['drawn']) or 'nothing'}; pinned by the case: "
          f"{', '.join(e['pinned']) or 'none'}; draws clipped to the physical ranges: "
          f"{sum(e['clipped'].values())}).", "", "| deposit | nominal | mean | 5 % | 95 % | unit |",
          "|---|---|---|---|---|---|"]
    for name, d in e["deposit"].items():
        if "mean" in d:
            md.append(f"| {name} | {fmt(d['nominal'])} | {d['mean']:.4g} | {d['p05']:.4g} | {d['p95']:.4g} | "
                      f"{e['units'][name]} |")
    if len(e["drawn"]) < 3:
        md.append("")
        md.append("(Values not fitted by the calibration, or pinned by the case, are not drawn: the band shows only "
                  "the uncertainty of the drawn ones.)")
    return md + [""]


def _ensemble_figure(ens: Path, sol: Path, png: Path) -> Path:
    """The free surface of the last snapshot: nominal run, sample mean and 5-95 % band."""
    import h5py

    plt = pyplot()
    with h5py.File(ens, "r") as f, h5py.File(sol, "r") as g:
        x, t = f["x"][...], f["t"][...]
        lo, hi, mean, nominal = f["eta_p05"][-1], f["eta_p95"][-1], f["eta_mean"][-1], g["eta"][-1]
        n = int(f.attrs["samples"])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.fill_between(x, lo, hi, color="C0", alpha=0.3, lw=0, label=f"5-95 % over {n} closures")
    ax.plot(x, mean, "C0--", lw=1, label="sample mean")
    ax.plot(x, nominal, "k-", lw=1, label="calibrated values")
    ax.set(xlabel="x (m)", ylabel="free surface eta (m)", title=f"deposit at t = {t[-1]:.3g} s")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_and_close(fig, png)


def _verification_section(ver: Path, fig_dir: Path, out: Path) -> list[str]:
    md = ["## Verification of the finite volume core", "",
          f"Full report: [{_rel(ver / 'report.md', out)}]({_rel(ver / 'report.md', out)}).", ""]
    for png in sorted(ver.glob("*.png")):
        dst = fig_dir / f"verification_{png.name}"
        shutil.copyfile(png, dst)
        md.append(f"![{png.stem}]({_rel(dst, out)})")
    text = (ver / "report.md").read_text().splitlines()
    tables = [ln for ln in text if ln.startswith("|")][:40]
    if tables:
        md += ["", "Summary tables (from the verification report):", ""] + tables
    return md + [""]
