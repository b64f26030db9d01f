"""Campaigns on a cluster: a real dask scheduler and a worker started by the user (separate
processes, as `dask scheduler` / `dask worker` on a cluster) receive the jobs through
`--scheduler ADDRESS`; the SLURM recipe builds its batch script (not submitted)."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from workflows.campaign import Campaign, job_state
from workflows.cli import main


def _start(args, log):
    return subprocess.Popen([sys.executable, "-m", *args], stdout=log, stderr=subprocess.STDOUT)


def test_campaign_on_a_user_started_dask_scheduler_and_worker(campaign_file, tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    sched_file = tmp_path / "scheduler.json"
    log = (tmp_path / "dask.log").open("w")
    scheduler = _start(["distributed.cli.dask_scheduler", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(sched_file)], log)
    worker = None
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        worker = _start(["distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                         "--no-dashboard"], log)
        path = campaign_file('"channel.slope" = [28.0]')
        out = tmp_path / "out"
        capsys.readouterr()
        assert main(["campaign", "run", str(path), "--out", str(out), "--executor", "dask",
                     "--scheduler", address, "--workers", "1"]) == 0
        job = out / "jobs" / Campaign.from_toml(path).scenes()[0].id
        assert job_state(job)["status"] == "done"
        attempt = json.loads((job / "attempts.jsonl").read_text().splitlines()[0])
        assert attempt["pid"] == worker.pid                # supervised by the user's worker process
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        log.close()


def test_slurm_recipe_builds_its_job_script_without_submitting():
    pytest.importorskip("dask_jobqueue")
    from workflows.slurm_cluster import slurm_cluster

    cluster = slurm_cluster(queue="normal", account="proj42", ranks=4, memory="8GB", walltime="03:30:00",
                            job_extra_directives=["--exclusive"], scheduler_options={"dashboard_address": None})
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    lines = script.splitlines()
    assert lines[0].startswith("#!") and "#SBATCH -p normal" in lines and "#SBATCH -A proj42" in lines
    assert "#SBATCH --cpus-per-task=4" in lines and "#SBATCH -t 03:30:00" in lines and "#SBATCH --exclusive" in lines
    worker = [ln for ln in lines if "distributed.cli.dask_worker" in ln]
    assert len(worker) == 1 and worker[0].count("--nthreads") == 1 and "--nthreads 1 " in worker[0]
    assert cluster.scheduler_address.startswith("tcp://")
