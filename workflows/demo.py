"""The end-to-end demo: DEM campaign -> analysis -> calibration -> continuum runs -> verification -> report.

``run_demo(out, quick=False)`` is what ``granflow demo`` and ``make demo`` call::

    OUT/campaign/        the DEM campaign (campaigns/demo.toml, or demo-quick.toml with quick=True)
    OUT/closure.json     the calibrated closure (+ calibration_*.png)
    OUT/continuum/<case>/solution.h5   the granular dam break and perturbed uniform flow with that closure
    OUT/verification/    the finite volume core's verification report
    OUT/timing.json      wall time of every stage
    OUT/report/report.md the combined report (``granflow report OUT`` rebuilds it from the files)

Every stage resumes from its products: a second call skips finished DEM jobs.
The quick demo runs a three-slope campaign of the tiny test chute (a few hundred
grains, seconds of LAMMPS per job) that is too short for a tested steady state:
it samples the runs regardless and calibrates with ``include_unsteady``, so its
numbers show the pipeline working, not the material.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "campaigns"
CASES = ROOT / "cases"
# The thesis's two continuum tests (7.4.1, 7.4.2), as the granular model's cases will name them.
GRANULAR_CASES = ("granular_dam_break", "granular_perturbed_uniform")


def _log_default(message: str) -> None:
    print(f"granflow demo: {message}", file=sys.stderr, flush=True)


def granular_model_available() -> tuple[bool, str]:
    """Whether the granular continuum model and its ``--closure`` hand-off exist yet."""
    try:
        import importlib
        importlib.import_module("continuum.granular")
    except ImportError as exc:
        return False, f"continuum.granular is not importable ({exc})"
    from workflows.cli import build_parser
    parser = build_parser()
    run = _subparser(_subparser(parser, "continuum"), "run")
    if run is None or not any("--closure" in a.option_strings for a in run._actions):
        return False, "`granflow continuum run` has no --closure option yet"
    return True, ""


def _subparser(parser, name):
    if parser is None:
        return None
    for action in parser._actions:
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict) and name in choices:
            return choices[name]
    return None


def granular_cases() -> list[Path]:
    found = []
    for stem in GRANULAR_CASES:
        found += sorted(CASES.glob(f"{stem}*.toml"))
    return found or sorted(CASES.glob("granular_*.toml"))


def run_continuum(closure: Path, out: Path, quick: bool, log: Callable[[str], None]) -> dict:
    """The thesis's granular tests with the calibrated closure; the shallow-water dam break until they exist."""
    from workflows.cli import main as granflow

    out.mkdir(parents=True, exist_ok=True)
    times = {}
    ok, why = granular_model_available()
    cases = granular_cases() if ok else []
    note = out / "NOTE.md"
    if not cases:
        reason = why or "no cases/granular_*.toml yet"
        log(f"granular continuum model not available ({reason}): running the shallow-water dam break instead")
        note.write_text("The granular mobile-bed model is not in this build yet "
                        f"({reason}); the calibrated closure was written but not used. Shown instead: the "
                        "shallow-water dam break of the verified finite volume core (`cases/dam_break_dry.toml`).\n")
        cases = [CASES / "dam_break_dry.toml"]
        with_closure = False
    else:
        note.unlink(missing_ok=True)
        with_closure = True
    for case in cases:
        dest = out / case.stem
        if (dest / "solution.h5").exists():
            log(f"continuum {case.stem}: solution exists, skipped")
            continue
        log(f"continuum {case.stem}" + (f" with {closure.name}" if with_closure else ""))
        t0 = time.perf_counter()
        argv = ["continuum", "run", str(case), "--out", str(dest), "--no-plots"]
        if with_closure:
            argv += ["--closure", str(closure)]
        code = granflow(argv)
        if code != 0:
            raise RuntimeError(f"continuum run of {case.name} failed (exit {code})")
        times[f"continuum {case.stem}"] = time.perf_counter() - t0
    return times


def run_demo(out: Path, quick: bool = False, workers: int = 2,
             log: Callable[[str], None] | None = None) -> Path:
    from continuum.verify import run_verification
    from continuum.verify_report import write_report as write_verification
    from workflows.calibrate import calibrate, summary_lines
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
    timing["calibration"] = time.perf_counter() - t0
    for line in summary_lines(closure):
        log("  " + line)

    t0 = time.perf_counter()
    timing.update(run_continuum(closure_path, out / "continuum", quick, log))
    timing["continuum runs"] = time.perf_counter() - t0

    log("verification suite" + (" (quick)" if quick else ""))
    t0 = time.perf_counter()
    results = run_verification(quick=quick, progress=log)
    write_verification(results, out / "verification")
    timing["verification"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    timing["total before the report"] = time.perf_counter() - t_all
    tmp = out / "timing.json.tmp"
    tmp.write_text(json.dumps({**timing, "jobs_done": len(run.done) + len(run.skipped),
                               "jobs_failed": len(run.failed)}, indent=1))
    os.replace(tmp, out / "timing.json")
    report = write_report(out)
    log(f"report written in {time.perf_counter() - t0:.1f} s; total {time.perf_counter() - t_all:.0f} s")
    return report
