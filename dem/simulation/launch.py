"""Running a scene on several MPI ranks: the launcher command and the relaunch.

``run_scene(..., np > 1)`` (or with ``launcher=``) starts ``python -m dem.simulation.run``
under an MPI launcher: by default the mpich wheel's ``mpiexec``, or the site's (``srun``,
``mpiexec -f hosts``). Every rank runs LAMMPS; rank 0 writes the files; the record comes
back as the rank-0 ``run.json``.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import signal
import shutil
import subprocess
import sys
from pathlib import Path

from dem.simulation.lammps_session import STOP_SIGNALS, LammpsError, RunStopped, mpich_file
from dem.simulation.scene import Scene
from granflow_io import write_text


def launcher_command(launcher: str, np: int) -> list[str]:
    """The launcher's words with the rank count; refused in one line if its program is not found."""
    words = shlex.split(launcher.replace("{np}", str(np)))
    if not words:
        raise ValueError("launcher = '' is not allowed: expected an MPI launcher command such as 'srun'")
    if shutil.which(words[0]) is None:
        raise ValueError(f"launcher = {launcher!r} is not allowed: {words[0]!r} is not an executable on PATH")
    return words if "{np}" in launcher else words + ["-n", str(np)]


def relaunch(scene: Scene, out_dir: Path, np: int, progress: bool, resume: bool,
              launch: list[str] | None = None) -> dict:
    """Run ``python -m dem.simulation.run`` (its rank entry) under an MPI launcher (default: the wheel's mpiexec); every rank runs
    LAMMPS, rank 0 writes files."""
    scene_file = out_dir / "scene.json"
    write_text(scene_file, scene.to_json())
    if launch is None:
        mpiexec = Path(sys.executable).parent / "mpiexec"
        if not mpiexec.exists():
            mpiexec = mpich_file("bin/mpiexec")
        launch = [str(mpiexec), "-n", str(np)]
    cmd = launch + [sys.executable, "-m", "dem.simulation.run", str(scene_file), "--out", str(out_dir)]
    cmd += [] if progress else ["--quiet"]
    cmd += ["--resume"] if resume else []
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[2])]
                                                      + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    proc = subprocess.run(cmd, env=env, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        stopped = stop_signal(proc.returncode, proc.stderr)
        if stopped is not None:
            raise RunStopped(stopped)
        lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
        reason = next((ln for ln in lines if ln.startswith("granflow-worker:")), lines[-1] if lines else "")
        raise LammpsError(reason.replace("granflow-worker: ", "") or f"mpiexec exited {proc.returncode}")
    return json.loads((out_dir / "run.json").read_text())


def stop_on_signals() -> None:
    """In a rank: turn STOP_SIGNALS into RunStopped, so that the rank says why it ends
    (mpich's hydra reports a rank killed by a signal only by the signal's number as its exit
    code and a notice on stdout)."""
    def stop(signum, frame):
        raise RunStopped(signum)

    for s in STOP_SIGNALS:
        signal.signal(s, stop)


def stop_signal(returncode: int, stderr: str) -> int | None:
    """The stop signal (STOP_SIGNALS) that ended a launcher's ranks, or None for a failure: the
    ranks said so (stop_on_signals), or the launcher itself was killed by one (-N)."""
    stops = {int(s) for s in STOP_SIGNALS}
    said = re.search(r"stopped by signal (SIG[A-Z]+)", stderr)
    if said and hasattr(signal.Signals, said.group(1)) and int(signal.Signals[said.group(1)]) in stops:
        return int(signal.Signals[said.group(1)])
    return -returncode if -returncode in stops else None
