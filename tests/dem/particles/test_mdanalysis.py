"""MDAnalysis (pinned 2.10.0) reads our H5MD particles.h5, and LAMMPS's own DCD output of a real run
agrees with the same run's particles.h5 when both are read through independent readers.

MDAnalysis holds coordinates in float32 and converts to Angstrom and ps by default
(1 m = 1e10 Angstrom, 1 m/s = 0.01 Angstrom/ps, 1 s = 1e12 ps)."""
from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem.particles import mdanalysis_input
from dem.particles.errors import ParticleDataError
from dem.particles.frames import ParticleFrames
from dem.particles.writer import ParticleWriter

ROOT = Path(__file__).resolve().parents[3]


def _write(path, n=40, t=5, seed=0):
    rng = np.random.default_rng(seed)
    box = np.array([[0.0, 0.012], [0.0, 0.02], [0.0, 0.016]])
    pos = rng.uniform(0, 0.012, (t, n, 3))
    vel = rng.normal(0, 0.2, (t, n, 3))
    tops = 0.016 + 1e-3 * np.arange(t)  # a shrink-wrapped top: one box per frame
    with ParticleWriter(path, ids=np.arange(1, n + 1), radius=rng.uniform(4e-4, 5e-4, n),
                        types=rng.integers(1, 3, n), scene_json=json.dumps({"name": "md"}),
                        lammps_version="v", box=box, periodic=(False, True, False)) as w:
        for k in range(t):
            b = box.copy()
            b[2, 1] = tops[k]
            w.append(2.5e-3 * k, 500 * k, pos[k], vel[k], box=b)
    return pos, vel, tops


def test_mdanalysis_h5md_reader_gives_our_positions_velocities_box(tmp_path):
    path = tmp_path / "particles.h5"
    pos, vel, tops = _write(path)
    # Without unit conversion MDAnalysis returns the stored SI numbers, rounded to its float32.
    raw = mdanalysis_input.universe(path, convert_units=False)
    assert raw.trajectory.n_frames == 5 and raw.atoms.n_atoms == 40
    for k, ts in enumerate(raw.trajectory):
        np.testing.assert_array_equal(ts.positions, pos[k].astype(np.float32))
        np.testing.assert_array_equal(ts.velocities, vel[k].astype(np.float32))
        np.testing.assert_allclose(ts.dimensions, [0.012, 0.02, tops[k], 90, 90, 90], rtol=1e-7)
        assert ts.time == pytest.approx(2.5e-3 * k)
    # With MDAnalysis's default conversion: Angstrom, Angstrom/ps, ps.
    u = mdanalysis_input.universe(path)
    assert u.trajectory.units["length"] == "m" and u.trajectory.units["velocity"] == "m/s"
    ts = u.trajectory[3]
    np.testing.assert_allclose(ts.positions, pos[3] * 1e10, rtol=2e-7)
    np.testing.assert_allclose(ts.velocities, vel[3] * 1e-2, rtol=2e-7)
    assert ts.time == pytest.approx(7.5e-3 * 1e12)
    np.testing.assert_allclose(ts.dimensions[:3], np.array([0.012, 0.02, tops[3]]) * 1e10, rtol=2e-7)
    np.testing.assert_allclose(u.atoms.radii, ParticleFrames.open(path).radius * 1e10, rtol=1e-12)
    # Periodicity per H5MD: the box group's boundary attribute, read with h5py alone.
    with h5py.File(path) as f:
        boundary = [b.decode() if isinstance(b, bytes) else b for b in f["particles/all/box"].attrs["boundary"]]
        assert boundary == ["none", "periodic", "none"] and f["particles/all/box"].attrs["dimension"] == 3
    fr = ParticleFrames.open(path)
    assert fr.periodic == (False, True, False)
    np.testing.assert_array_equal(fr.box, [[0, 0.012], [0, 0.02], [0, 0.016]])


@pytest.mark.parametrize("units", ["si", "mdanalysis"])
def test_read_mdanalysis_of_our_file_gives_the_si_frames(tmp_path, units):
    path = tmp_path / "particles.h5"
    pos, vel, _ = _write(path)
    fr = mdanalysis_input.read_mdanalysis(path, units=units, radius_column="radii")
    ours = ParticleFrames.open(path)
    np.testing.assert_allclose(fr.radius, ours.radius, rtol=1e-12)
    np.testing.assert_allclose(fr.times, ours.times, rtol=1e-12)
    for a, b in zip(fr.iter_frames(), ours.iter_frames()):
        np.testing.assert_allclose(a.position, b.position, rtol=1.2e-7)
        np.testing.assert_allclose(a.velocity, b.velocity, rtol=1.2e-7, atol=1e-9)


def test_read_mdanalysis_radius_choices_are_checked(tmp_path):
    path = tmp_path / "particles.h5"
    _write(path)
    with pytest.raises(ParticleDataError, match="exactly one"):
        mdanalysis_input.read_mdanalysis(path, units="si")
    with pytest.raises(ParticleDataError, match=r"no radius for type\(s\) \[2\]"):
        mdanalysis_input.read_mdanalysis(path, units="si", radius_by_type={1: 5e-4})
    with pytest.raises(ParticleDataError, match="units: 'nm' is not one of"):
        mdanalysis_input.read_mdanalysis(path, units="nm", radius=5e-4)
    fr = mdanalysis_input.read_mdanalysis(path, units="si", radius_by_type={1: 5e-4, 2: 4e-4})
    np.testing.assert_array_equal(fr.radius, np.where(fr.types == 1, 5e-4, 4e-4))


def test_lammps_dcd_through_mdanalysis_matches_the_runs_particles_h5(tmp_path, monkeypatch):
    """A real tiny run writes LAMMPS's DCD (float32) beside particles.h5; MDAnalysis's DCD reader
    gives the same positions and box at the same steps, to float32 round-off."""
    from MDAnalysis import Universe

    from dem.simulation import inputs
    from dem.simulation import run as dem_run
    from dem.simulation.scene import Scene

    data = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml").to_dict()
    data["run"].update(flow_time=0.01, sample_time=0.01, sample_unsteady=True)
    scene = Scene.from_dict(data)
    real = inputs.build_deck
    every = max(1, inputs.steps_for(scene.sampling.interval, real(scene).timestep))
    dcd = tmp_path / "traj.dcd"

    def with_dcd(sc, **kw):
        deck = real(sc, **kw)
        extra = f"dump traj all dcd {every} {dcd}\ndump_modify traj unwrap no\n"
        phases = tuple(dataclasses.replace(p, before=p.before + extra) if p.name == "sample" else p
                       for p in deck.phases)
        return dataclasses.replace(deck, phases=phases)

    monkeypatch.setattr(dem_run.inputs, "build_deck", with_dcd)
    dem_run.run_scene(scene, tmp_path, progress=False)
    ours = ParticleFrames.open(tmp_path / "particles.h5")
    assert ours.n_frames >= 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u = Universe.empty(ours.n_particles, trajectory=False)
        u.load_new(str(dcd), format="DCD", convert_units=False)  # LAMMPS units si: the numbers are SI
    header = u.trajectory._file.header
    dcd_steps = header["istart"] + header["nsavc"] * np.arange(u.trajectory.n_frames)
    with h5py.File(tmp_path / "particles.h5") as f:
        edges = f["particles/all/box/edges/value"][...]
    matched = 0
    for i, fr in enumerate(ours.iter_frames()):
        k = np.flatnonzero(dcd_steps == fr.step)
        if not k.size:
            continue
        ts = u.trajectory[int(k[0])]
        np.testing.assert_allclose(ts.positions, fr.position, rtol=0, atol=6e-8 * np.abs(fr.position).max())
        np.testing.assert_allclose(ts.dimensions[:3], edges[i], rtol=1e-6)
        matched += 1
    assert matched >= ours.n_frames - 1
    with pytest.raises(ParticleDataError, match="no velocities"):
        mdanalysis_input.read_mdanalysis(dcd, units="si", radius=ours.radius[0])
