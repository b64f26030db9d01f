# Provenance: see README.md beside this file. Not part of the test suite (run with the old code).
# Writes tests/dem/particles/data/legacy-particles.h5 with the particles.h5 writer of commit 5640d50.
import json, sys
import numpy as np
from dem.particles.writer import ParticleWriter
n, t = 6, 3
ids = np.array([4, 1, 6, 2, 5, 3])
k = np.arange(n)
with ParticleWriter(sys.argv[1], ids=ids, radius=1e-4 * (3 + k), types=1 + (k % 2),
                    scene_json=json.dumps({"name": "legacy", "particles": {"diameter": 7.5e-4}}),
                    lammps_version="22 Jul 2025", with_stress=True) as w:
    for f in range(t):
        pos = np.column_stack([1e-3 * k, 2e-3 * k + 1e-4 * f, 3e-3 + 0 * k])
        vel = np.column_stack([0 * k, 0.1 * f + 0.01 * k, -0.001 * k])
        st = -1e-9 * (1 + f) * np.outer(1 + k, np.arange(1, 7))
        w.append(0.002 * f, 400 * f, pos, vel, st)
