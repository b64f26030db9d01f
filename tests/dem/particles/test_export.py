"""``granflow dem export``: the XDMF sidecar points at the right H5MD data (a sanity check of its
references; VTK's vtkXdmfReader, ParaView's reader, was checked by hand to give the stored arrays
bit for bit), and the dump for OVITO reads back to the same frames."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import h5py
import numpy as np

from dem.particles.frames import ParticleFrames
from dem.particles.lammps_dump import read_lammps_dump
from dem.particles.writer import ParticleWriter
from workflows.cli import main


def _write(path, n=12, t=4):
    rng = np.random.default_rng(5)
    with ParticleWriter(path, ids=np.arange(1, n + 1), radius=rng.uniform(4e-4, 5e-4, n),
                        types=rng.integers(1, 3, n), scene_json="{}", lammps_version="v",
                        box=[[0, 0.01], [0, 0.02], [0, 0.01]]) as w:
        for k in range(t):
            w.append(1e-3 * k, 10 * k, rng.uniform(0, 0.01, (n, 3)), rng.normal(0, 0.1, (n, 3)))


def _resolve(h5, item):
    """The array an XDMF DataItem (HDF or HyperSlab of HDF) denotes, read with h5py."""
    if item.get("ItemType") == "HyperSlab":
        sel, src = item.findall("DataItem")
        start, stride, count = np.array(sel.text.split(), dtype=int).reshape(3, 3)
        data = _resolve(h5, src)
        idx = tuple(slice(s, s + c * st, st) for s, st, c in zip(start, stride, count))
        return data[idx].reshape([int(v) for v in item.get("Dimensions").split()])
    name, dataset = item.text.strip().split(":", 1)
    arr = h5[dataset][...]
    assert list(arr.shape) == [int(v) for v in item.get("Dimensions").split()]
    return arr


def test_xdmf_sanity_references_resolve_to_each_frame(tmp_path):
    _write(tmp_path / "particles.h5")
    assert main(["dem", "export", str(tmp_path)]) == 0
    root = ET.parse(tmp_path / "particles.xdmf").getroot()
    grids = root.find("Domain/Grid").findall("Grid")
    frames = list(ParticleFrames.open(tmp_path / "particles.h5").iter_frames())
    assert len(grids) == len(frames)
    with h5py.File(tmp_path / "particles.h5") as h5:
        for grid, fr in zip(grids, frames):
            assert float(grid.find("Time").get("Value")) == fr.time
            np.testing.assert_array_equal(_resolve(h5, grid.find("Geometry/DataItem")), fr.position)
            attrs = {a.get("Name"): _resolve(h5, a.find("DataItem")) for a in grid.findall("Attribute")}
            np.testing.assert_array_equal(attrs["velocity"], fr.velocity)
            assert set(attrs) == {"velocity", "radius", "species"}


def test_dump_export_reads_back(tmp_path):
    _write(tmp_path / "particles.h5")
    assert main(["dem", "export", str(tmp_path / "particles.h5"), "--to", "dump", "--stride", "2"]) == 0
    dump = read_lammps_dump(tmp_path / "particles.dump")
    ours = ParticleFrames.open(tmp_path / "particles.h5")
    assert dump.n_frames == 2
    np.testing.assert_array_equal(dump.radius, ours.radius)
    for a, b in zip(dump.iter_frames(), ours.iter_frames(stride=2)):
        np.testing.assert_array_equal(a.position, b.position)
