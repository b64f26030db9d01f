"""One job's work in a process of its own: ``python -m workflows.job_worker JOB_DIR ...``.

Started by ``workflows.jobs.run_job`` (the supervisor in an executor's worker), so that a job
that dies (a LAMMPS segfault, the out-of-memory killer, SIGKILL) takes only this process with
it: the supervisor sees the signal, records it in job.json, and the executor's worker lives on.
Runs the scene (or reuses a finished run), the analysis, and writes job.json last.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from pathlib import Path

# Only the standard library above: the child must tie its life to its supervisor's (below)
# before the slow imports (numpy, LAMMPS), or a supervisor killed meanwhile leaves it orphaned.


def _die_with_parent(parent: int) -> None:
    """Linux: SIGKILL this process when its supervisor dies (a killed campaign leaves no orphan
    running the job twice); exit at once if the supervisor is already gone."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass
    if parent and os.getppid() != parent:
        os._exit(70)


def work(job: Path, ranks: int, analysis: dict, analysis_key: str, verdicts_done: tuple[str, ...] = ()) -> dict:
    from granflow_io import write_text

    t0 = time.time()
    try:
        state = _run_and_analyse(job, ranks, analysis, verdicts_done)
    except Exception as exc:  # noqa: BLE001 -- any failure of one job is recorded, the campaign goes on
        from dem.simulation.lammps_session import RunStopped

        if isinstance(exc, RunStopped):
            # the ranks were stopped by an operator's signal: not a failure. End this process by
            # the same signal, writing nothing, so that its supervisor keeps the job pending and
            # the next run resumes it
            import signal

            signal.signal(exc.signum, signal.SIG_DFL)
            os.kill(os.getpid(), exc.signum)
            time.sleep(5.0)
            os._exit(128 + exc.signum)
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        state = {"status": "failed", "reason": f"{type(exc).__name__}: {message}",
                 "traceback": traceback.format_exc(limit=5)}
    state.update(job=job.name, wall_time=time.time() - t0, finished=time.time(), analysis_key=analysis_key,
                 analysis_options=analysis)
    write_text(job / "job.json", json.dumps(state, indent=1, sort_keys=True))
    return state


def _run_and_analyse(job: Path, ranks: int, analysis: dict, verdicts_done: tuple[str, ...] = ()) -> dict:
    from dem.simulation.continuation import continue_run
    from dem.simulation.run import RunRecord, run_scene  # LAMMPS only inside the job's process
    from dem.simulation.scene import Scene
    from workflows.jobs import code_version, continued_job

    code = code_version()    # before the run: the checkout may move while a long job runs
    scene = Scene.from_toml(job / "scene.toml")
    run_dir = job / "run"
    record_path = run_dir / "run.json"
    finished = RunRecord(**json.loads(record_path.read_text())) if record_path.exists() else None
    if finished is not None and ((run_dir / "particles.h5").exists() or finished.verdict in verdicts_done):
        # killed during the analysis, or only the analysis options (or the verdicts taken as
        # results) changed: reuse the run
        record = finished
        reused = True
    else:
        resume = (run_dir / "restart" / "state.json").exists()
        donor = None if resume else continued_job(job, scene)
        if donor is not None:
            # the same scene with a longer flow time: go on from that job's newest restart
            continue_run(donor[0] / "run", donor[1], scene, run_dir)
            resume = True
        record = run_scene(scene, run_dir, np=ranks, progress=False, resume=resume)
        reused = False
    state = {"status": "done", "verdict": record.verdict, "run_reason": record.reason,
             "run_wall_time": record.wall_time, "simulated_time": record.simulated_time,
             "steps": record.steps, "n_particles": record.n_particles, "n_frames": record.n_frames,
             "run_reused": reused, "code": code}
    continued = _continued_from(run_dir)
    if continued:
        state["continued_from"] = continued
    if not record.particles:
        if record.verdict in verdicts_done:
            # the verdict is the measurement (the campaign says so): done, with nothing to analyse
            state.update(sampled=False)
            return state
        state.update(status="failed", reason=f"run verdict {record.verdict!r}: {record.reason}")
        return state
    from dem.analysis.measures import NoFlowError

    try:
        _analyse(scene, run_dir, job / "analysis", analysis)
    except NoFlowError as exc:
        if not scene.run.sample_unsteady:
            raise
        # frames of a pile at rest (a collapse's deposit, an arrest): the steady-flow analysis
        # has no flow to measure, the frames are the product (dem.analysis.collapse reads them)
        state.update(analysed=False, analysis_reason=f"{type(exc).__name__}: {exc}")
    return state


def _continued_from(run_dir: Path) -> dict | None:
    """The record of the job this job's run continues (its state.json keeps it), or None."""
    path = run_dir / "restart" / "state.json"
    try:
        return json.loads(path.read_text()).get("continued_from") if path.exists() else None
    except ValueError:
        return None


def _analyse(scene, run_dir: Path, out: Path, options: dict) -> None:
    import shutil

    from dem.analysis import fields as fields_mod
    from dem.analysis import measures, rheology
    from dem.analysis.commands import analyze
    from granflow_io import temporary_path

    d = scene.d
    bin_spec = fields_mod.BinSpec(n_blocks=options.get("blocks", 10),
                                  bin_width=options["bin_width"] * d if "bin_width" in options else None)
    mspec = measures.MeasureSpec(**{k: options[k] for k in ("velocity_threshold", "surface_fraction",
                                                             "plateau_tolerance") if k in options})
    rspec = rheology.RheologySpec(**({"c_star": options["c_star"]} if "c_star" in options else {}))
    # A whole folder, not one file: the old folder has to be removed before the rename and a
    # failed analysis leaves its temporary folder for the next attempt to clear, so this stays
    # outside granflow_io.atomic_path (which renames and unlinks single files).
    tmp = temporary_path(out)
    shutil.rmtree(tmp, ignore_errors=True)
    analyze(run_dir, tmp, bin_spec=bin_spec, measure_spec=mspec, rheology_spec=rspec, figures=True)
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)       # the analysis folder appears whole or not at all


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m workflows.job_worker")
    p.add_argument("job", type=Path)
    p.add_argument("--ranks", type=int, default=1)
    p.add_argument("--analysis", default="{}", help="analysis options as JSON")
    p.add_argument("--analysis-key", default="")
    p.add_argument("--parent", type=int, default=0, help="the supervisor's pid")
    p.add_argument("--verdicts-done", default="", help="comma-separated run verdicts that finish the job as done")
    args = p.parse_args(argv)
    _die_with_parent(args.parent)
    work(args.job.resolve(), args.ranks, json.loads(args.analysis), args.analysis_key,
         tuple(v for v in args.verdicts_done.split(",") if v))
    return 0


if __name__ == "__main__":
    sys.exit(main())
