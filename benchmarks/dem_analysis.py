"""Speed and memory of the DEM analysis; prints one JSON object.

- binning: particle-frames per second of dem.kernels.bin_frame on one core
  (c + velocity maps, and with second moments for T), 8,000 grains in a
  20 d x 20 d channel flow 18 d deep, bins of one diameter (target >= 5e6);
  and the whole coarse_grain() from particles.h5 (reading included);
- reading: frames per second through ParticleFrames on particles.h5, our
  LAMMPS dump reader, and MDAnalysis's LAMMPSDUMP reader on the same frames
  written as a dump custom text file;
- memory: peak traced allocations (tracemalloc, fresh subprocess each) of
  coarse_grain() against the number of frames: flat when streaming.

Usage: python benchmarks/dem_analysis.py [--quick]
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dem.analysis import kernels  # noqa: E402
from versions import library_versions  # noqa: E402  (benchmarks/versions.py, beside this script)
from dem.analysis.fields import BinSpec, coarse_grain  # noqa: E402
from dem.particles.frames import ParticleFrames  # noqa: E402
from dem.particles.writer import ParticleWriter
from dem.particles.lammps_dump import read_lammps_dump, write_lammps_dump

D = 0.75e-3


def synthetic_flow(n=8000, seed=0):
    rng = np.random.default_rng(seed)
    W = L = 20 * D
    pos = np.column_stack([rng.uniform(D / 2, W - D / 2, n), rng.uniform(0, L, n), rng.uniform(D / 2, 18 * D, n)])
    vel = np.column_stack([rng.normal(0, 0.01, n), 0.5 * pos[:, 2] / (18 * D) + rng.normal(0, 0.01, n),
                           rng.normal(0, 0.01, n)])
    scene = {"name": "bench", "particles": {"diameter": D, "density": 1035.0, "restitution": 0.87},
             "walls": {"side_walls": True}, "channel": {"width": 20, "length": 20, "slope": 24.0, "weir_height": 0}}
    return pos, vel, scene


def write_h5(path, n_frames, n=8000, seed=0):
    pos, vel, scene = synthetic_flow(n, seed)
    rng = np.random.default_rng(seed + 1)
    with ParticleWriter(path, ids=np.arange(1, n + 1), radius=np.full(n, D / 2), types=np.ones(n, dtype=np.int32),
                        scene_json=json.dumps(scene), lammps_version="synthetic") as w:
        for t in range(n_frames):
            p = pos.copy()
            p[:, 1] = (p[:, 1] + rng.uniform(0, 20 * D)) % (20 * D)
            w.append(t * 1e-3, t * 250, p, vel + rng.normal(0, 0.005, vel.shape))
    return path


def bench_kernel(n_frames):
    pos, vel, _ = synthetic_flow()
    n = len(pos)
    r = np.full(n, D / 2)
    m = 1035.0 * 4 / 3 * np.pi * r ** 3
    sel = np.ones(n, np.uint8)
    st = np.zeros((1, 6))
    nx, nz = 20, 20
    kernels.warm_up()
    out = {}
    for label, second in (("c_velocity", False), ("c_velocity_temperature", True)):
        vol, ms = np.zeros((nx, nz)), np.zeros((nx, nz))
        mom, mom2, sts = np.zeros((nx, nz, 3)), np.zeros((nx, nz, 6)), np.zeros((nx, nz, 6))
        kernels.bin_frame(pos, vel, r, m, st, sel, 0.0, D, nx, 0.0, D, nz, 0.0, 20 * D, 20 * D, False, second,
                          False, vol, ms, mom, mom2, sts)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n_frames):
            kernels.bin_frame(pos, vel, r, m, st, sel, 0.0, D, nx, 0.0, D, nz, 0.0, 20 * D, 20 * D, False, second,
                              False, vol, ms, mom, mom2, sts)
        # CPU time is the one-core figure on a shared machine; wall time is shown beside it.
        out[label + "_per_cpu_s"] = n * n_frames / (time.process_time() - c0)
        out[label + "_per_wall_s"] = n * n_frames / (time.perf_counter() - t0)
    return out


def bench_reading(tmp, n_frames):
    h5 = write_h5(tmp / "read.h5", n_frames)
    frames = ParticleFrames.open(h5)
    dump = write_lammps_dump(tmp / "read.dump", frames, with_time=False)

    def rate(it):
        t0 = time.perf_counter()
        k = 0
        for fr in it:
            k += 1
            _ = fr
        return k / (time.perf_counter() - t0)

    out = {"n_particles": frames.n_particles, "n_frames": n_frames,
           "particles_h5": rate(frames.iter_frames()),
           "granflow_dump_reader": rate(read_lammps_dump(dump, timestep=4e-6).iter_frames())}
    try:
        import MDAnalysis as mda

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            u = mda.Universe(str(dump), format="LAMMPSDUMP", topology_format="LAMMPSDUMP",
                             additional_columns=["radius"], lammps_coordinate_convention="unscaled")
            k = 0
            for ts in u.trajectory:
                _ = ts.positions, ts.velocities
                k += 1
            out["mdanalysis_dump_reader"] = k / (time.perf_counter() - t0)
    except Exception as exc:  # the comparison is optional; say why it is missing
        out["mdanalysis_dump_reader"] = None
        out["mdanalysis_error"] = f"{type(exc).__name__}: {exc}"
    out["dump_file_mb"] = os.path.getsize(dump) / 1e6
    out["h5_file_mb"] = os.path.getsize(h5) / 1e6
    return out


def bench_pipeline(tmp, n_frames):
    h5 = write_h5(tmp / "pipe.h5", n_frames)
    frames = ParticleFrames.open(h5)
    coarse_grain(frames, BinSpec(n_blocks=2, stop_time=1e-3))  # compile / load the cache
    t0 = time.perf_counter()
    coarse_grain(frames, BinSpec(n_blocks=5))
    return frames.n_particles * n_frames / (time.perf_counter() - t0)


MEMORY_CHILD = """
import sys, tracemalloc, resource
sys.path.insert(0, {root!r})
from dem.analysis.fields import BinSpec, coarse_grain
from dem.particles.frames import ParticleFrames
frames = ParticleFrames.open({path!r})
coarse_grain(frames, BinSpec(n_blocks=5, stop_time=5e-3))  # warm caches outside the measurement
tracemalloc.start()
coarse_grain(frames, BinSpec(n_blocks=5))
peak = tracemalloc.get_traced_memory()[1]
print(peak, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def bench_memory(tmp, counts):
    rows = []
    for n_frames in counts:
        h5 = write_h5(tmp / f"mem{n_frames}.h5", n_frames, n=4000)
        res = subprocess.run([sys.executable, "-c", MEMORY_CHILD.format(root=str(ROOT), path=str(h5))],
                             capture_output=True, text=True, check=True)
        peak, rss = res.stdout.split()
        rows.append({"n_frames": n_frames, "traced_peak_mb": int(peak) / 1e6, "max_rss_mb": int(rss) / 1e3})
        h5.unlink()
    return rows


def main(argv=None):
    quick = "--quick" in (argv or sys.argv[1:])
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        result = {
            "binning_particle_frames_per_s_one_core": bench_kernel(20 if quick else 100),
            "binning_target": 5e6,
            "coarse_grain_from_h5_particle_frames_per_s": bench_pipeline(tmp, 20 if quick else 60),
            "reading_frames_per_s": bench_reading(tmp, 10 if quick else 30),
            "peak_memory_vs_frames": bench_memory(tmp, (10, 40) if quick else (10, 40, 160)),
        }
    result["load_average_1min"] = os.getloadavg()[0]
    result["versions"] = library_versions()
    k = result["binning_particle_frames_per_s_one_core"]["c_velocity_per_cpu_s"]
    result["binning_meets_target"] = bool(k >= 5e6)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
