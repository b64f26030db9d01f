"""`granflow dem run --launcher`: the site's MPI launcher instead of the wheel's mpiexec.

Tested with the wheel's own mpiexec passed explicitly, as a cluster's launcher would be."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from dem.particles.frames import ParticleFrames
from dem.simulation.lammps_session import mpich_file
from dem.simulation.launch import launcher_command
from dem.simulation.run import run_scene
from dem.simulation.scene import Scene

ROOT = Path(__file__).resolve().parents[3]


def _mpiexec() -> str:
    local = Path(sys.executable).parent / "mpiexec"
    return str(local if local.exists() else mpich_file("bin/mpiexec"))


def _tiny() -> Scene:
    scene = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml").to_dict()
    scene["run"].update(flow_time=0.01, sample_time=0.01, sample_unsteady=True)
    return Scene.from_dict(scene)


def test_explicit_launcher_runs_two_ranks(tmp_path):
    launcher = _mpiexec()            # "-n 2" is appended, as for "srun" or "mpiexec -f hosts"
    record = run_scene(_tiny(), tmp_path, np=2, progress=False, launcher=launcher)
    assert record.ranks == 2 and record.n_frames >= 2
    assert ParticleFrames.open(tmp_path / "particles.h5").n_particles == record.n_particles


def test_launcher_words_and_refusal():
    exe = _mpiexec()
    assert launcher_command(f"{exe} -f hosts", 4) == [exe, "-f", "hosts", "-n", "4"]
    assert launcher_command(f"{exe} --ntasks={{np}}", 3) == [exe, "--ntasks=3"]
    with pytest.raises(ValueError, match=r"launcher = 'no-such-launcher' is not allowed: .*not an executable"):
        launcher_command("no-such-launcher", 2)
