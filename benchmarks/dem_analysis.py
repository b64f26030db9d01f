"""Speed and memory of the DEM analysis; prints one JSON object.

- binning: particle-frames per second of dem.kernels.bin_frame on one core
  (c + velocity maps, and with second moments for T), 8,000 grains in a
  20 d x 20 d channel flow 18 d deep, bins of one diameter (target >= 5e6);
  and the whole coarse_grain() from particles.h5 (reading included);
- writing: seconds per appended frame of the H5MD ParticleWriter against the
  previous layout's writer (dem.particles.legacy, the baseline), measured in
  the same run, interleaved, best of several repeats (target: within 10 %);
- reading: frames per second through ParticleFrames on particles.h5 (H5MD)
  against the same frames in the previous layout (target: within 20 %), our
  LAMMPS dump reader, MDAnalysis's LAMMPSDUMP reader on the same frames
  written as a dump custom text file, and MDAnalysis's H5MD reader on our file;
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
from dem.particles.legacy import LegacyParticleWriter  # noqa: E402
from dem.particles.writer import ParticleWriter  # noqa: E402
from dem.particles.lammps_dump import read_lammps_dump, write_lammps_dump  # noqa: E402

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


def synthetic_frames(n_frames, n=8000, seed=0):
    pos, vel, scene = synthetic_flow(n, seed)
    rng = np.random.default_rng(seed + 1)
    frames = []
    for t in range(n_frames):
        p = pos.copy()
        p[:, 1] = (p[:, 1] + rng.uniform(0, 20 * D)) % (20 * D)
        frames.append((t * 1e-3, t * 250, p, vel + rng.normal(0, 0.005, vel.shape)))
    return frames, scene


BOX = np.array([[0.0, 20 * D], [0.0, 20 * D], [0.0, 20 * D]])


def write_h5(path, n_frames, n=8000, seed=0, legacy=False, frames=None):
    """Write synthetic frames with the H5MD writer (or the previous layout's); returns (path, s per frame)."""
    frames, scene = frames or synthetic_frames(n_frames, n, seed)
    n = len(frames[0][2])
    common = dict(ids=np.arange(1, n + 1), radius=np.full(n, D / 2), types=np.ones(n, dtype=np.int32),
                  scene_json=json.dumps(scene), lammps_version="synthetic")
    w = LegacyParticleWriter(path, **common) if legacy else ParticleWriter(path, **common, box=BOX)
    t0 = time.perf_counter()
    with w:
        for fr in frames:
            if legacy:
                w.append(*fr)
            else:
                w.append(*fr, box=BOX)  # a box per frame, as a run writes it
    return path, (time.perf_counter() - t0) / len(frames)


def bench_writing(tmp, n_frames, repeats=5):
    data = synthetic_frames(n_frames)
    best = {"h5md": np.inf, "previous_layout": np.inf}
    for _ in range(repeats):  # interleaved so both see the same machine load
        for label, legacy in (("previous_layout", True), ("h5md", False)):
            path, per_frame = write_h5(tmp / f"w_{label}.h5", n_frames, legacy=legacy, frames=data)
            best[label] = min(best[label], per_frame)
            path.unlink()
    return {"n_particles": len(data[0][0][2]), "n_frames": n_frames,
            "h5md_s_per_frame": best["h5md"], "previous_layout_s_per_frame": best["previous_layout"],
            "h5md_over_previous": best["h5md"] / best["previous_layout"], "target_ratio": 1.10,
            "meets_target": bool(best["h5md"] <= 1.10 * best["previous_layout"])}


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
        mz = np.zeros((nx, nz))  # the fluctuation pass (fields.coarse_grain's second) is not timed here
        no_ref = (np.zeros((1, 1)), np.zeros((1, 1, 3)), np.zeros(nx, dtype=np.int64))
        kernels.bin_frame(pos, vel, r, m, st, sel, 0.0, D, nx, 0.0, D, nz, 0.0, 20 * D, 20 * D, False, second,
                          False, vol, ms, mom, mom2, sts, mz, False, *no_ref)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n_frames):
            kernels.bin_frame(pos, vel, r, m, st, sel, 0.0, D, nx, 0.0, D, nz, 0.0, 20 * D, 20 * D, False, second,
                              False, vol, ms, mom, mom2, sts, mz, False, *no_ref)
        # CPU time is the one-core figure on a shared machine; wall time is shown beside it.
        out[label + "_per_cpu_s"] = n * n_frames / (time.process_time() - c0)
        out[label + "_per_wall_s"] = n * n_frames / (time.perf_counter() - t0)
    return out


def bench_reading(tmp, n_frames, repeats=9):
    data = synthetic_frames(n_frames)
    h5, _ = write_h5(tmp / "read.h5", n_frames, frames=data)
    old, _ = write_h5(tmp / "read_previous.h5", n_frames, legacy=True, frames=data)
    frames = ParticleFrames.open(h5)
    dump = write_lammps_dump(tmp / "read.dump", frames, with_time=False)

    def rate(it):
        t0 = time.perf_counter()
        k = 0
        for fr in it:
            k += 1
            _ = fr
        return k / (time.perf_counter() - t0)

    h5md_rate = previous_rate = 0.0
    for _ in range(repeats):  # interleaved, best of: a read of 30 frames takes only ~10 ms
        previous_rate = max(previous_rate, rate(ParticleFrames.open(old).iter_frames()))
        h5md_rate = max(h5md_rate, rate(ParticleFrames.open(h5).iter_frames()))
    out = {"n_particles": frames.n_particles, "n_frames": n_frames,
           "particles_h5": h5md_rate, "particles_h5_previous_layout": previous_rate,
           "h5md_over_previous": h5md_rate / previous_rate, "target_ratio_min": 0.80,
           "meets_target": bool(h5md_rate >= 0.80 * previous_rate),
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
    try:
        from dem.particles.mdanalysis_input import universe

        t0 = time.perf_counter()
        u = universe(h5)
        for ts in u.trajectory:
            _ = ts.positions, ts.velocities
        out["mdanalysis_h5md_reader"] = u.trajectory.n_frames / (time.perf_counter() - t0)
    except Exception as exc:  # optional comparison; say why it is missing
        out["mdanalysis_h5md_reader"] = None
        out["mdanalysis_h5md_error"] = f"{type(exc).__name__}: {exc}"
    out["dump_file_mb"] = os.path.getsize(dump) / 1e6
    out["h5_file_mb"] = os.path.getsize(h5) / 1e6
    return out


def bench_pipeline(tmp, n_frames):
    h5, _ = write_h5(tmp / "pipe.h5", n_frames)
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
        h5, _ = write_h5(tmp / f"mem{n_frames}.h5", n_frames, n=4000)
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
            "writing_particles_h5": bench_writing(tmp, 10 if quick else 40),
            "reading_frames_per_s": bench_reading(tmp, 10 if quick else 60),
            "peak_memory_vs_frames": bench_memory(tmp, (10, 40) if quick else (10, 40, 160)),
        }
    result["load_average_1min"] = os.getloadavg()[0]
    result["versions"] = library_versions()
    k = result["binning_particle_frames_per_s_one_core"]["c_velocity_per_cpu_s"]
    result["binning_meets_target"] = bool(k >= 5e6)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
