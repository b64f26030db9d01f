"""particles.h5 writer/reader and the LAMMPS dump reader, on synthetic data."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from dem.particles.frames import ParticleDataError, ParticleFrames
from dem.particles.writer import ParticleWriter
from dem.particles.lammps_dump import read_lammps_dump, write_lammps_dump


def _random_frames(seed, n=50, t=7, stress=False):
    rng = np.random.default_rng(seed)
    ids = rng.permutation(np.arange(1, n + 1)) * 3
    radius = rng.uniform(0.3e-3, 0.4e-3, n)
    types = rng.integers(1, 3, n)
    pos = rng.uniform(0, 0.01, (t, n, 3))
    vel = rng.normal(0, 0.1, (t, n, 3))
    st = rng.normal(0, 1e-6, (t, n, 6)) if stress else None
    return ids, radius, types, pos, vel, st


def _write(path, seed=0, stress=False, t=7):
    ids, radius, types, pos, vel, st = _random_frames(seed, t=t, stress=stress)
    with ParticleWriter(path, ids=ids, radius=radius, types=types, scene_json=json.dumps({"name": "x"}),
                        lammps_version="22 Jul 2025", with_stress=stress) as w:
        for k in range(t):
            w.append(1e-3 * k, 100 * k, pos[k], vel[k], st[k] if stress else None)
    return ids, radius, types, pos, vel, st


@pytest.mark.parametrize("stress", [False, True])
def test_roundtrip_h5(tmp_path, stress):
    path = tmp_path / "particles.h5"
    ids, radius, types, pos, vel, st = _write(path, stress=stress)
    assert path.exists() and not (tmp_path / "particles.h5.tmp").exists()
    fr = ParticleFrames.open(path)
    assert fr.n_frames == 7 and fr.n_particles == 50 and fr.has_stress == stress
    assert fr.scene == {"name": "x"} and fr.lammps_version == "22 Jul 2025"
    np.testing.assert_array_equal(fr.ids, ids)
    np.testing.assert_array_equal(fr.radius, radius)
    np.testing.assert_array_equal(fr.steps, 100 * np.arange(7))
    frames = list(fr.iter_frames())
    assert len(frames) == 7
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(f.position, pos[k])
        np.testing.assert_array_equal(f.velocity, vel[k])
        if stress:
            np.testing.assert_array_equal(f.stress, st[k])
        else:
            assert f.stress is None
    sub = list(fr.iter_frames(start=1, stop=6, stride=2))
    assert [f.step for f in sub] == [100, 300, 500]
    np.testing.assert_array_equal(sub[1].velocity, vel[3])
    with h5py.File(path) as f:  # the H5MD 1.1 layout, read with h5py alone
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        g = f["particles/all"]
        assert g["position/value"].dtype == np.float64 and g["position/value"].maxshape == (None, 50, 3)
        assert g["position/value"].attrs["unit"] == "m" and g["velocity/value"].attrs["unit"] == "m s-1"
        assert g["position/time"].attrs["unit"] == "s"
        np.testing.assert_array_equal(g["velocity/step"][...], 100 * np.arange(7))  # hard link, same data
        np.testing.assert_array_equal(g["species"][...], types)
        assert f["parameters"].attrs["units"] == "si" and bool(f["parameters"].attrs["complete"])
        if stress:
            assert g["stress/value"].attrs["unit"] == "Pa m3"


def test_writer_removes_tmp_on_exception(tmp_path):
    path = tmp_path / "p.h5"
    ids, radius, types, pos, vel, _ = _random_frames(1)
    with pytest.raises(RuntimeError):
        with ParticleWriter(path, ids=ids, radius=radius, types=types, scene_json="{}", lammps_version="v") as w:
            w.append(0.0, 0, pos[0], vel[0])
            raise RuntimeError("LAMMPS blew up")
    assert not path.exists() and not (tmp_path / "p.h5.tmp").exists()


def test_writer_bad_shapes(tmp_path):
    ids, radius, types, pos, vel, _ = _random_frames(2)
    with ParticleWriter(tmp_path / "p.h5", ids=ids, radius=radius, types=types, scene_json="{}",
                        lammps_version="v") as w:
        with pytest.raises(ParticleDataError, match="velocity must have shape"):
            w.append(0.0, 0, pos[0], vel[0][:10])
        with pytest.raises(ParticleDataError, match="stress given"):
            w.append(0.0, 0, pos[0], vel[0], np.zeros((50, 6)))
        w.append(0.0, 0, pos[0], vel[0])
    with pytest.raises(ParticleDataError, match="radius must be"):
        ParticleWriter(tmp_path / "q.h5", ids=ids, radius=-radius, types=types, scene_json="{}", lammps_version="v")


def test_missing_truncated_and_no_velocity(tmp_path):
    with pytest.raises(ParticleDataError, match="no such particle file"):
        ParticleFrames.open(tmp_path / "nope.h5")
    path = tmp_path / "p.h5"
    _write(path)
    data = path.read_bytes()
    trunc = tmp_path / "trunc.h5"
    trunc.write_bytes(data[: len(data) // 3])
    with pytest.raises(ParticleDataError) as err:
        fr = ParticleFrames.open(trunc)
        list(fr.iter_frames())
    assert "\n" not in str(err.value)
    novel = tmp_path / "novel.h5"
    novel.write_bytes(data)
    with h5py.File(novel, "a") as f:
        del f["particles/all/velocity"]
    with pytest.raises(ParticleDataError, match="no velocities"):
        ParticleFrames.open(novel)


def test_lammps_dump_roundtrip_and_unsorted_ids(tmp_path):
    path = tmp_path / "p.h5"
    ids, radius, types, pos, vel, _ = _write(path)
    fr = ParticleFrames.open(path)
    dump = write_lammps_dump(tmp_path / "d.dump", fr)
    # Shuffle the atom lines of the first frame: LAMMPS does not sort dumps by default.
    lines = dump.read_text().splitlines(keepends=True)
    head = 10 + 1  # TIMESTEP(2) TIME(2) NATOMS(2) BOX(4) ATOMS header(1)
    body = lines[head:head + 50]
    np.random.default_rng(3).shuffle(body)
    dump.write_text("".join(lines[:head] + body + lines[head + 50:]))
    d = read_lammps_dump(dump)
    assert d.n_frames == 7 and d.n_particles == 50
    np.testing.assert_array_equal(d.ids, np.sort(ids))
    order = np.argsort(ids)
    np.testing.assert_allclose(d.times, fr.times)
    for k, f in enumerate(d.iter_frames()):
        np.testing.assert_array_equal(f.position, pos[k][order])  # %.17g keeps float64 exactly
        np.testing.assert_array_equal(f.velocity, vel[k][order])
    np.testing.assert_array_equal(d.radius, radius[order])


def test_lammps_dump_errors(tmp_path):
    bad = tmp_path / "novel.dump"
    bad.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff pp ff\n0 1\n0 1\n0 1\n"
                   "ITEM: ATOMS id x y z radius\n1 0.5 0.5 0.5 0.1\n")
    with pytest.raises(ParticleDataError, match="no velocities"):
        read_lammps_dump(bad)
    trunc = tmp_path / "trunc.dump"
    trunc.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS ff pp ff\n0 1\n0 1\n0 1\n"
                     "ITEM: ATOMS id x y z vx vy vz radius\n1 0.5 0.5 0.5 0 0 0 0.1\n")
    with pytest.raises(ParticleDataError, match="truncated"):
        read_lammps_dump(trunc)
    with pytest.raises(ParticleDataError, match="no such"):
        read_lammps_dump(tmp_path / "none.dump")


def test_lammps_dump_scaled_coordinates_and_stress_columns(tmp_path):
    text = ("ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff pp ff\n0 2\n0 4\n0 1\n"
            "ITEM: ATOMS id type xs ys zs vx vy vz diameter c_s[1] c_s[2] c_s[3] c_s[4] c_s[5] c_s[6]\n"
            "2 1 0.5 0.5 0.5 1 2 3 0.2 1 2 3 4 5 6\n1 2 0.25 0.25 0.25 0 0 0 0.2 -1 -2 -3 -4 -5 -6\n")
    path = tmp_path / "s.dump"
    path.write_text(text)
    d = read_lammps_dump(path, timestep=1e-3)
    assert d.has_stress and list(d.ids) == [1, 2] and list(d.types) == [2, 1]
    assert d.periodic == (False, True, False)  # from "BOX BOUNDS ff pp ff"
    np.testing.assert_allclose(d.radius, 0.1)
    assert d.times[0] == pytest.approx(5e-3)
    (f,) = list(d.iter_frames())
    np.testing.assert_allclose(f.position, [[0.5, 1.0, 0.25], [1.0, 2.0, 0.5]])
    np.testing.assert_allclose(f.stress[1], [1, 2, 3, 4, 5, 6])


def test_dump_with_time_item_before_timestep_is_read(tmp_path):
    """LAMMPS writes ``ITEM: TIME`` before ``ITEM: TIMESTEP`` under ``dump_modify time yes``."""
    from dem.particles.lammps_dump import read_lammps_dump

    header = "ITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y z vx vy vz radius\n"
    rows = "2 1 0.4 0.5 0.6 0 0 0 0.01\n1 1 0.1 0.2 0.3 1 0 0 0.01\n"
    text = "".join(f"ITEM: TIME\n{t}\nITEM: TIMESTEP\n{s}\nITEM: NUMBER OF ATOMS\n2\n{header}{rows}"
                   for t, s in ((0.001, 100), (0.002, 200)))
    path = tmp_path / "timed.dump"
    path.write_text(text)
    frames = read_lammps_dump(path)
    assert list(frames.times) == [0.001, 0.002]
    assert list(frames.steps) == [100, 200]
    first = next(iter(frames.iter_frames()))
    assert list(frames.ids) == [1, 2]
    assert first.velocity[0, 0] == 1.0
