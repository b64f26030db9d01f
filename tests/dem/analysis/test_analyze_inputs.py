"""``granflow dem analyze`` on every input it takes: H5MD particles.h5, a file of the previous layout
(written by the previous writer), and a trajectory of another format read through MDAnalysis
(a GROMACS TRR written by MDAnalysis's own writer: float32, nm and ps)."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dem.analysis.commands import analyze
from dem.analysis.fields import BinSpec
from dem.analysis.sources import SourceSpec
from dem.particles.frames import ParticleFrames
from dem.particles.legacy import LegacyParticleWriter
from workflows.cli import main

D = 1.0e-3
NAMES = ("h_mean", "h_wall", "U", "U_wall", "C", "r_U", "alpha_cu", "beta_cu")


@pytest.fixture
def flow(tmp_path, synth):
    nx = 8
    xw = np.minimum(np.arange(nx) + 0.5, nx - np.arange(nx) - 0.5)
    V = 1 - 0.5 * np.exp(-xw / 1.5)
    system = synth.make(n_x=nx, n_y=5, heights=[7] * nx,
                        velocity=lambda x, z: (0.0, V[int(x / D)] * (0.1 + z / (7 * D)), 0.0))
    h5 = synth.write(tmp_path / "particles.h5", system, n_frames=8, noise=0.01)
    return system, h5


def _values(co):
    return {k: co.values[k]["value"] for k in NAMES}


def test_previous_layout_gives_the_same_analysis(tmp_path, flow):
    system, h5 = flow
    ours = ParticleFrames.open(h5)
    old = tmp_path / "old" / "particles.h5"
    with LegacyParticleWriter(old, ids=ours.ids, radius=ours.radius, types=ours.types,
                              scene_json=json.dumps(ours.scene), lammps_version="synthetic") as w:
        for fr in ours.iter_frames():
            w.append(fr.time, fr.step, fr.position, fr.velocity)
    legacy = ParticleFrames.open(old)
    assert legacy.source == "hdf5" and ours.source == "h5md" and legacy.scene == ours.scene
    for a, b in zip(legacy.iter_frames(), ours.iter_frames()):
        np.testing.assert_array_equal(a.position, b.position)
    spec = BinSpec(n_blocks=4)
    _, co_new, _, _ = analyze(h5, tmp_path / "a", bin_spec=spec, figures=False)
    _, co_old, _, _ = analyze(old.parent, tmp_path / "b", bin_spec=spec, figures=False)
    assert _values(co_old) == _values(co_new)
    assert co_new.values["h_mean"]["value"] == pytest.approx(7 * D)  # the lattice's known depth


def test_trr_through_mdanalysis_gives_the_same_analysis(tmp_path, flow, capsys):
    import MDAnalysis as mda

    system, h5 = flow
    ours = ParticleFrames.open(h5)
    W, L = system.scene["channel"]["width"] * D, system.scene["channel"]["length"] * D
    trr = tmp_path / "flow.trr"
    u = mda.Universe.empty(ours.n_particles, trajectory=True, velocities=True)
    with warnings.catch_warnings(), mda.Writer(str(trr), ours.n_particles) as w:
        warnings.simplefilter("ignore")
        for fr in ours.iter_frames():
            ts = u.trajectory.ts
            ts.positions = fr.position * 1e10  # MDAnalysis base units: Angstrom ...
            ts.velocities = fr.velocity * 1e-2  # ... Angstrom/ps
            ts.time = fr.time * 1e12  # ... ps
            ts.dimensions = [W * 1e10, L * 1e10, 20 * D * 1e10, 90, 90, 90]
            w.write(u.atoms)
    spec = SourceSpec(units="mdanalysis", radius=D / 2, scene=system.scene)
    bins = BinSpec(n_blocks=4)
    _, co_md, _, _ = analyze(trr, tmp_path / "md", bin_spec=bins, source=spec, figures=False)
    _, co_h5, _, _ = analyze(h5, tmp_path / "h5", bin_spec=bins, figures=False)
    md, ref = _values(co_md), _values(co_h5)
    for k in NAMES:  # TRR keeps float32 nm: about 1e-7 relative in each coordinate
        assert md[k] == pytest.approx(ref[k], rel=2e-5), k
    # The same from the command line; without --units it is refused in one line.
    assert main(["dem", "analyze", str(trr), "--out", str(tmp_path / "cli"), "--quiet", "--no-figures",
                 "--blocks", "4", "--radius", str(D / 2)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--units" in err and "\n" not in err
    # Without a scene the channel comes from the file's box; the radius from a per-type table.
    assert main(["dem", "analyze", str(trr), "--units", "mdanalysis", "--radius-table", "1=5e-4",
                 "--out", str(tmp_path / "cli"), "--quiet", "--no-figures", "--blocks", "4"]) == 0
    data = json.loads((tmp_path / "cli" / "coefficients.json").read_text())["coefficients"]
    assert data["h_mean"]["value"] == pytest.approx(7 * D)
    assert data["U"]["value"] == pytest.approx(ref["U"], rel=2e-5)
