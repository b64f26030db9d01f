"""The collapse analysis on a particle file whose erosion, runout and arrest are set by hand."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dem.analysis.collapse import collapse
from dem.particles.frames import ParticleFrames
from dem.particles.writer import ParticleWriter
from dem.simulation.scene import SETTLED_PACKING, Scene

D = 0.75e-3


def _lattice(ys, zs, width):
    """Grain centres (m) on a cubic lattice of spacing D: the columns ys x the layers zs."""
    x = (np.arange(width) + 0.5) * D
    return np.array([(a, b, c) for c in zs for b in ys for a in x])


def test_a_collapse_of_known_erosion_runout_and_arrest_is_measured_as_built(tmp_path):
    # a 4 d wide, 40 d long channel; a bed of 4 layers (z_cut = base top + 4 d) and a column over
    # y = 16-24 d of 6 more. In the frames after the first: the column's top 3 layers lie in two
    # blocks, y = 8-12 d and 28-32 d (a deposit 3 x 0.5236 / 0.58 = 2.7 d above the bed: the front
    # 7.5 d from the column's edges, the slices' centres at 8.5 and 31.5 d); the bed's top two
    # layers at y = 12-16 d are moved 1 d across (mobilised: eroded 2 d deep, 32 grains); everything
    # moves at 0.05 m/s along the flow in frames 1-5 and rests from frame 6 on.
    scene = Scene.from_dict({"name": "synthetic", "walls": {"side_walls": False},
                             "channel": {"width": 4, "length": 40, "fill_height": 12, "slope": 0.0,
                                         "base": "rough", "column_length": 8, "column_bed": 4}})
    base_top = scene.base_top
    bed_z = base_top + (np.arange(4) + 0.5) * D
    col_z = base_top + (np.arange(4, 10) + 0.5) * D
    ys = (np.arange(40) + 0.5) * D
    bed = _lattice(ys, bed_z, 4)
    column = _lattice(ys[16:24], col_z, 4)
    base = _lattice(ys, [0.5 * D], 4)
    pos0 = np.vstack([base, bed, column])
    types = np.r_[np.full(len(base), 2), np.ones(len(bed) + len(column), int)]
    n_base, n_bed = len(base), len(bed)
    moved_col = np.flatnonzero(np.r_[np.zeros(n_base + n_bed, bool), column[:, 2] > col_z[2]])
    eroded = np.flatnonzero(np.r_[np.zeros(n_base, bool), (bed[:, 1] > 12 * D) & (bed[:, 1] < 16 * D)
                                  & (bed[:, 2] > bed_z[1]), np.zeros(len(column), bool)])
    frames_path = tmp_path / "particles.h5"
    dt, speed = 0.01, 0.05
    with ParticleWriter(frames_path, ids=np.arange(1, len(pos0) + 1), radius=np.full(len(pos0), 0.5 * D),
                        types=types, scene_json=json.dumps(scene.to_dict()), lammps_version="synthetic",
                        box=np.array([[0, 4 * D], [0, 40 * D], [0, 20 * D]]), periodic=(True, True, False)) as w:
        for i in range(10):
            pos = pos0.copy()
            vel = np.zeros_like(pos)
            if i > 0:
                left = moved_col[pos0[moved_col, 1] < 20 * D]
                right = moved_col[pos0[moved_col, 1] > 20 * D]
                pos[left, 1] -= 8 * D          # 16-20 d -> 8-12 d
                pos[right, 1] += 8 * D         # 20-24 d -> 28-32 d
                pos[left, 2] -= 3 * D          # onto the bed
                pos[right, 2] -= 3 * D
                pos[eroded, 0] += D
                if i <= 5:
                    vel[types == 1, 1] = speed
            w.append(0.3 + i * dt, i, pos, vel)
    out = collapse(ParticleFrames.open(frames_path))
    assert out["erosion"]["largest_d"] == pytest.approx(2.0)
    assert out["erosion"]["mobilised_bed_grains"] == 32
    assert np.count_nonzero(out["erosion"]["profile_d"]) == 4
    assert out["bed_depth_d"] == pytest.approx(4 * (math.pi / 6) / SETTLED_PACKING)
    assert out["runout"]["sides_d"] == pytest.approx([7.5, 7.5])
    assert out["kinetic_rest_after_s"] == pytest.approx(6 * dt)
    assert out["largest_body_speed_m_s"] == pytest.approx(speed)
    # every free grain at 0.05 m/s along the flow: 1/2 m v^2 summed, per unit width and side
    mass = 1035.0 * math.pi / 6 * D ** 3 * (len(bed) + len(column))
    assert out["peak_kinetic_energy_along_J_per_m"] == pytest.approx(0.5 * mass * speed ** 2 / (2 * 4 * D))
    # the campaign command reads the same file from a job folder and writes the same numbers
    import shutil

    from workflows.cli import main

    job = tmp_path / "campaign" / "jobs" / "j0"
    (job / "run").mkdir(parents=True)
    (job / "scene.toml").write_text(scene.to_toml())
    (job / "job.json").write_text(json.dumps({"status": "done"}))
    shutil.copy(frames_path, job / "run" / "particles.h5")
    assert main(["campaign", "collapse", str(tmp_path / "campaign")]) == 0
    saved = json.loads((tmp_path / "campaign" / "collapse.json").read_text())
    assert saved["jobs"][0]["erosion"]["largest_d"] == pytest.approx(2.0)
    assert saved["jobs"][0]["column_length"] == 8.0


def test_sanity_the_continuum_twin_is_the_half_collapse_at_the_model_s_packing():
    # a sanity check of the twin's arithmetic (the DEM depths at the settled packing turned into
    # the model's C*), and that the model runs it to rest without losing solids
    from continuum.core.solver import solve
    from continuum.models.closures import DEFAULTS
    from workflows.collapse import continuum_twin, twin_measures

    job = {"job": "j", "diameter": D, "bed_depth_d": 10.0,
           "column": {"y0": 30 * D, "y1": 50 * D, "length": 80 * D, "height_above_bed_d": 14.0}}
    case = continuum_twin(job, {"phi_start": 25.0, "erosion_speed": 0.1, "rest_layer": 0.3}, {"phi": 16.7},
                          cells=80, t_end=0.3)
    scale = SETTLED_PACKING / DEFAULTS["c_star"] * D
    src = case.source
    assert (src["grid"]["x_min"], src["grid"]["x_max"]) == pytest.approx((-10 * D, 30 * D))
    assert src["initial"]["eta_left"] == pytest.approx(24 * scale)
    assert src["initial"]["eta_right"] == pytest.approx(10 * scale)
    sol = solve(case)
    out = twin_measures(sol, D, 16.7, 1035.0)
    assert abs(sol.conservation_error["Q1"]) < 1e-12
    assert 0.0 <= out["largest_erosion_m"] <= 10 * scale + 1e-12
    assert out["runout_m"] > 0.0 and out["largest_speed_m_s"] > 0.0
