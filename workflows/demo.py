"""The end-to-end demo: DEM campaign -> analysis -> calibration -> continuum runs -> verification -> report.

``run_demo(out, quick=False)`` is what ``granflow demo`` and ``make demo`` call::

    OUT/campaign/        the DEM campaign (campaigns/demo.toml, or demo-quick.toml with quick=True)
    OUT/closure.json     the calibrated closure (+ calibration_*.png)
    OUT/continuum/<case>/solution.h5   the granular dam break and perturbed uniform flow with that closure
    OUT/verification/    the finite volume core's verification report
    OUT/timing.json      wall time of every stage
    OUT/report/report.md the combined report (``granflow report OUT`` rebuilds it from the files)

Every stage resumes from its products: a second call skips finished DEM jobs and continuum
runs whose solution.h5 exists. Continuum cases run in a child process with a wall-clock budget
(see docs/workflows.md, "Continuum hand-off in the demo").
The quick demo runs a three-slope campaign of the tiny test chute (a few hundred
grains, seconds of LAMMPS per job) that is too short for a tested steady state:
it samples the runs regardless and calibrates with ``include_unsteady``, so its
numbers show the pipeline working, not the material.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from granflow_io import write_text

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "campaigns"
CASES = ROOT / "cases"
# The thesis's two continuum tests (7.4.1, 7.4.2), as the granular model's cases will name them.
GRANULAR_CASES = ("granular_dam_break", "granular_uniform")
CASE_BUDGET = 300.0          # s of wall time per continuum case (full demo)
QUICK_CASE_BUDGET = 60.0     # s (quick demo; an overrun is reported, not fatal, as in the full demo)
QUICK_T_END = 0.1            # s of simulated time (one forcing period), the quick demo's cap
# The dam break also runs as an ensemble of closures drawn from the calibration's covariance
# (`continuum run --samples`): its run-out and deposit slope get a 5-95 % band in the report.
ENSEMBLE_CASE, ENSEMBLE_SAMPLES, QUICK_ENSEMBLE_SAMPLES, ENSEMBLE_SEED = "granular_dam_break", 30, 4, 1


def _log_default(message: str) -> None:
    print(f"granflow demo: {message}", file=sys.stderr, flush=True)


def granular_cases() -> list[Path]:
    found = []
    for stem in GRANULAR_CASES:
        found += sorted(CASES.glob(f"{stem}*.toml"))
    return found or sorted(CASES.glob("granular_*.toml"))


def fixed_start_angle(case_toml: Path) -> float | None:
    """The static angle a case fixes (``[parameters] phi_start``, deg), if any. Such a case (the
    hysteresis dam break: phi_start 25 deg against its own phi 20 deg) is a test of the model's
    friction law with its own angles: with a calibrated closure's phi (27 deg for the demo's
    campaign) its start angle would lie below the dynamic one, which the model refuses. The demo
    leaves it to `granflow continuum verify`, which runs it with its own angles."""
    import tomllib

    value = tomllib.loads(Path(case_toml).read_text()).get("parameters", {}).get("phi_start")
    return float(value) if value else None


def case_diameter(case_toml: Path) -> tuple[float, str] | None:
    """The grain diameter a continuum case declares (inline ``[closure] d`` or ``[parameters] d``), if any."""
    import tomllib

    data = tomllib.loads(Path(case_toml).read_text())
    for table in ("closure", "parameters"):
        value = (data.get(table) or {}).get("d")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value), f"{table}.d"
    return None


def check_closure_matches_case(closure_json: Path, case_toml: Path, rtol: float = 1e-6) -> None:
    """Refuse a closure calibrated for other grains than the case declares (one-line ValueError)."""
    values = json.loads(Path(closure_json).read_text()).get("values", {})
    declared = case_diameter(case_toml)
    if declared is None or "d" not in values:
        return
    d_case, where = declared
    d_closure = float(values["d"])
    if abs(d_closure - d_case) > rtol * max(abs(d_case), abs(d_closure)):
        raise ValueError(f"{Path(closure_json).name} was calibrated for grains of d = {d_closure:g} m but the case "
                         f"{Path(case_toml).name} declares {where} = {d_case:g} m: calibrate with runs of the "
                         "case's grains, or remove d from the case")


def _prepare_case(case: Path, dest: Path, t_end: float | None, stand_ins: dict | None = None) -> Path:
    """A copy of ``case`` in ``dest``: end time capped, and ``stand_ins`` (values the calibration
    did not fit) given inline in its [closure] table unless the case pins them already.
    (Uniform-flow boundaries need no rewrite: the solver computes their ghost states from the
    closure the run uses.)"""
    import re
    import tomllib

    text = case.read_text()
    pinned = tomllib.loads(text).get("closure", {})
    extra = {k: v for k, v in (stand_ins or {}).items() if k not in pinned}
    if extra:
        lines = "".join(f"{k} = {v!r}   # stand-in: not fitted by the demo's calibration\n" for k, v in extra.items())
        m = re.search(r"^\[closure\][ \t]*$", text, flags=re.M)
        text = (text[:m.end()] + "\n" + lines + text[m.end() + 1:]) if m else text.rstrip("\n") + "\n[closure]\n" + lines
    if t_end is not None:
        m = re.search(r"^t_end\s*=\s*([0-9.eE+-]+)", text, flags=re.M)
        if m and float(m.group(1)) > t_end:
            text = text[:m.start(1)] + repr(t_end) + text[m.end(1):]
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / "case.toml"
    out.write_text(text)
    return out


def run_continuum(closure: Path, out: Path, quick: bool, log: Callable[[str], None],
                  stand_ins: dict | None = None) -> tuple[dict, list]:
    """The thesis's granular tests with the calibrated closure; the shallow-water dam break until they exist.

    Each case runs as ``granflow continuum run CASE --closure closure.json`` in a child process with a
    wall-clock budget, so a model that stalls on a closure cannot hang the demo: a run that overruns
    is recorded (continuum/NOTE.md, the report) as not finished; a run that fails is recorded and
    the demo fails at the end.
    """
    out.mkdir(parents=True, exist_ok=True)
    times, failures = {}, []
    cases = granular_cases()
    note = out / "NOTE.md"
    note.unlink(missing_ok=True)
    if stand_ins:
        note.write_text("**Partial closure:** the demo's calibration left " + ", ".join(stand_ins) + " not fitted "
                        "(reasons in closure.json, `not_fitted`); the continuum runs give them inline in each "
                        "case's [closure] table with the thesis's values ("
                        + ", ".join(f"{k} = {v:g}" for k, v in stand_ins.items()) + "), as `--allow-partial` "
                        "requires. These runs show the pipeline, not a calibrated material.\n")
    if not cases:
        reason = "no cases/granular_*.toml found"
        log(f"granular continuum model not available ({reason}): running the shallow-water dam break instead")
        note.write_text("The granular mobile-bed model is not in this build yet "
                        f"({reason}); the calibrated closure was written but not used. Shown instead: the "
                        "shallow-water dam break of the verified finite volume core (`cases/dam_break_dry.toml`).\n")
        cases = [CASES / "dam_break_dry.toml"]
        with_closure = False
    else:
        with_closure = True
    budget = QUICK_CASE_BUDGET if quick else CASE_BUDGET
    for case in cases:
        dest = out / case.stem
        if (dest / "solution.h5").exists():
            log(f"continuum {case.stem}: solution exists, skipped")
            continue
        if with_closure and fixed_start_angle(case) is not None:
            why = (f"{case.stem}: not run with the calibrated closure: it fixes phi_start = "
                   f"{fixed_start_angle(case):g} deg against its own phi (a test of the friction law, which "
                   "`granflow continuum verify` runs with its own angles)")
            log(f"continuum {why}")
            with note.open("a") as fh:
                fh.write(f"\n**Skipped:** {why}\n")
            continue
        if with_closure:
            check_closure_matches_case(closure, case)
        run_case = _prepare_case(case, dest, QUICK_T_END if quick else None, stand_ins if with_closure else None)
        log(f"continuum {case.stem}" + (f" with {closure.name}" if with_closure else "")
            + (f" (quick: t_end <= {QUICK_T_END} s)" if quick else "") + f", budget {budget:.0f} s")
        argv = [sys.executable, "-m", "workflows.cli", "continuum", "run", str(Path(run_case).resolve()),
                "--out", str(dest.resolve()), "--no-plots"] + \
            (["--closure", str(Path(closure).resolve())] if with_closure else [])
        if with_closure and case.stem == ENSEMBLE_CASE:
            argv += ["--samples", str(QUICK_ENSEMBLE_SAMPLES if quick else ENSEMBLE_SAMPLES),
                     "--seed", str(ENSEMBLE_SEED), "--workers", "2"]
        t0 = time.perf_counter()
        dest.mkdir(parents=True, exist_ok=True)
        with (dest / "run.log").open("w") as fh:
            try:
                proc = subprocess.run(argv, stdout=fh, stderr=subprocess.STDOUT, timeout=budget, cwd=ROOT)
                problem = None if proc.returncode == 0 else f"exit {proc.returncode}"
            except subprocess.TimeoutExpired:
                problem = f"did not finish within {budget:.0f} s of wall time"
                # An overrun is reported, not fatal: the granular scenes' known open problems
                # (issue 6: the perturbed uniform flow grows instead of decaying, so its time
                # step collapses) must not hide the rest of the pipeline. A crash stays fatal.
                log(f"  WARNING: {case.stem} {problem}; recorded in the report")
                with note.open("a") as fh:
                    fh.write(f"\n**Not finished:** {case.stem} {problem} (the demo's budget per case); "
                             f"log in `{case.stem}/run.log`\n")
                continue
        elapsed = time.perf_counter() - t0
        if problem:
            last = [ln for ln in (dest / "run.log").read_text().splitlines() if ln.strip()][-1:] or [""]
            failures.append(f"continuum run of {case.name} failed: {problem} ({last[0].strip()[:200]})")
            log("  " + failures[-1])
            with note.open("a") as fh:
                fh.write(f"\n**FAILED:** {failures[-1]}; log in `{case.stem}/run.log`\n")
            continue
        summary = json.loads((dest / "summary.json").read_text()) if (dest / "summary.json").exists() else \
            _json_tail((dest / "run.log").read_text())
        log(f"  {case.stem}: {summary.get('steps')} steps, {summary.get('wall_time_s')} s solver wall time, "
            f"conservation error {summary.get('conservation_error')}")
        times[f"continuum {case.stem}"] = elapsed
    return times, failures


def _json_tail(text: str) -> dict:
    start = text.rfind("\n{")
    try:
        return json.loads(text[start + 1:] if start >= 0 else text)
    except ValueError:
        return {}


def run_demo(out: Path, quick: bool = False, workers: int = 2,
             log: Callable[[str], None] | None = None) -> Path:
    from continuum.verification.suite import run_verification
    from continuum.verification.report import write_report as write_verification
    from continuum.models.closures import DEFAULTS
    from workflows.calibrate import calibrate
    from workflows.calibration_summary import summary_lines
    from workflows.calibration_figures import plot_calibration
    from workflows.campaign import Campaign, run_campaign
    from workflows.report import write_report

    log = log or _log_default
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    timing: dict[str, float] = {}
    t_all = time.perf_counter()

    campaign_file = CAMPAIGNS / ("demo-quick.toml" if quick else "demo.toml")
    campaign = Campaign.from_toml(campaign_file)
    log(f"DEM campaign {campaign_file.name}: {len(campaign.scenes())} scenes on {workers} workers")
    t0 = time.perf_counter()
    run = run_campaign(campaign, out / "campaign", workers=workers, log=log)
    timing["DEM campaign (runs + analysis)"] = time.perf_counter() - t0

    log("calibration" + (" (including runs without a tested steady state)" if quick else ""))
    t0 = time.perf_counter()
    closure_path = out / "closure.json"
    closure = calibrate(out / "campaign", closure_path, include_unsteady=quick)
    plot_calibration(closure, closure_path.parent)
    timing["calibration"] = time.perf_counter() - t0
    for line in summary_lines(closure):
        log("  " + line)

    t0 = time.perf_counter()
    # A small campaign may leave values not fitted (the quick demo's three runs leave one degree of
    # freedom to E1, C* and phi): the demo then runs as `calibrate --allow-partial` would, with the
    # thesis's values inline in the cases, and says so in continuum/NOTE.md and the report.
    stand_ins = {k: DEFAULTS[k] for k in closure["not_fitted"]}
    if stand_ins:
        log("  partial closure: " + ", ".join(closure["not_fitted"]) + " not fitted; the continuum runs use the "
            "thesis values inline (" + ", ".join(f"{k} = {v:g}" for k, v in stand_ins.items()) + ")")
    times, failures = run_continuum(closure_path, out / "continuum", quick, log, stand_ins)
    timing.update(times)
    timing["continuum runs"] = time.perf_counter() - t0

    log("verification suite" + (" (quick)" if quick else ""))
    t0 = time.perf_counter()
    results = run_verification(quick=quick, progress=log)
    write_verification(results, out / "verification")
    timing["verification"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    timing["total before the report"] = time.perf_counter() - t_all
    write_text(out / "timing.json", json.dumps({**timing, "jobs_done": len(run.done) + len(run.skipped),
                                                "jobs_failed": len(run.failed)}, indent=1))
    report = write_report(out)
    log(f"report written in {time.perf_counter() - t0:.1f} s; total {time.perf_counter() - t_all:.0f} s")
    if failures:
        raise RuntimeError("; ".join(failures) + f" (report: {report})")
    return report
