"""Files of the previous layout (before H5MD) stay readable: a file written by the previous code
(tests/dem/particles/data, see its README) is read back to the closed-form values it was made from."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dem.particles.frames import ParticleFrames

LEGACY = Path(__file__).parent / "data" / "legacy-particles.h5"


def test_previous_layout_file_reads_to_its_known_values():
    fr = ParticleFrames.open(LEGACY)
    assert fr.source == "hdf5" and fr.n_frames == 3 and fr.n_particles == 6 and fr.has_stress
    assert fr.scene["name"] == "legacy" and fr.lammps_version == "22 Jul 2025"
    assert fr.box is None and fr.periodic is None
    k = np.arange(6)  # the writer's order (ids 4 1 6 2 5 3), kept as stored
    np.testing.assert_array_equal(fr.ids, [4, 1, 6, 2, 5, 3])
    np.testing.assert_array_equal(fr.radius, 1e-4 * (3 + k))
    np.testing.assert_array_equal(fr.types, 1 + k % 2)
    np.testing.assert_array_equal(fr.steps, [0, 400, 800])
    np.testing.assert_allclose(fr.times, [0.0, 0.002, 0.004], rtol=0, atol=0)
    for f, frame in enumerate(fr.iter_frames()):
        np.testing.assert_array_equal(frame.position, np.column_stack([1e-3 * k, 2e-3 * k + 1e-4 * f,
                                                                       3e-3 + 0 * k]))
        np.testing.assert_array_equal(frame.velocity, np.column_stack([0 * k, 0.1 * f + 0.01 * k, -0.001 * k]))
        np.testing.assert_array_equal(frame.stress, -1e-9 * (1 + f) * np.outer(1 + k, np.arange(1, 7)))
    (last,) = list(fr.iter_frames(start=2, stride=2))
    assert last.step == 800 and last.time == pytest.approx(0.004)


def test_analyze_refuses_neither_layout_in_one_line(tmp_path, capsys):
    import h5py

    from workflows.cli import main

    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["something"] = np.zeros(3)
    assert main(["dem", "analyze", str(other), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "neither an H5MD particle file" in err and "\n" not in err
