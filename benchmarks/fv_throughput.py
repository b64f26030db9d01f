"""Throughput of the finite volume core: million cell-updates per second (Mcups).

Runs a shallow-water dam break through ``continuum.solver.solve`` (the real
path: ghost cells, CFL control, a posteriori checks) for every solver and
order at 1e4 and 1e6 cells on one thread, and, when clawpack is importable,
PyClaw's classic Fortran solver on the same problem in the same run, so the
ratio is measured on the same machine at the same moment. Prints JSON.

    python benchmarks/fv_throughput.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from continuum.cases import Case  # noqa: E402
from continuum.riemann import SOLVERS  # noqa: E402
from continuum.solver import solve  # noqa: E402

G = 9.81


def dam_break(cells: int, solver: str, order: int, steps: int) -> Case:
    # t_end chosen so the run takes about `steps` steps at CFL 0.9 (speed about 4.4 m/s).
    dx = 10.0 / cells
    t_end = steps * 0.9 * dx / 4.4
    return Case.from_dict({
        "model": "shallow_water", "name": "benchmark dam break",
        "grid": {"x_min": -5.0, "x_max": 5.0, "cells": cells},
        "initial": {"kind": "riemann", "left": {"h": 1.0}, "right": {"h": 0.5}},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "run": {"t_end": t_end, "snapshots": 1}, "parameters": {"g": G},
    })


def mcups(cells: int, solver: str, order: int, steps: int, repeats: int) -> tuple[float, float]:
    """(best wall-clock Mcups, best CPU-time Mcups): on a shared machine the CPU
    time says what the code costs, the wall time what a user waits."""
    solve(dam_break(64, solver, order, 5))  # compile / load the cache outside the timing
    best_wall = best_cpu = 0.0
    for _ in range(repeats):
        cpu0 = time.process_time()
        sol = solve(dam_break(cells, solver, order, steps))
        cpu = time.process_time() - cpu0
        best_wall = max(best_wall, sol.steps * cells / sol.wall_time / 1e6)
        best_cpu = max(best_cpu, sol.steps * cells / cpu / 1e6)
    return best_wall, best_cpu


def pyclaw_mcups(cells: int, steps: int, repeats: int):
    try:
        from clawpack import pyclaw, riemann
    except ImportError:
        return None
    best_wall = best_cpu = 0.0
    for _ in range(repeats):
        solver = pyclaw.ClawSolver1D(riemann.shallow_roe_with_efix_1D)
        solver.kernel_language = "Fortran"
        solver.limiters = pyclaw.limiters.tvd.MC
        solver.bc_lower[0] = pyclaw.BC.extrap
        solver.bc_upper[0] = pyclaw.BC.extrap
        solver.cfl_desired = 0.9
        solver.cfl_max = 1.0
        x = pyclaw.Dimension(-5.0, 5.0, cells, name="x")
        state = pyclaw.State(pyclaw.Domain(x), 2)
        state.problem_data["grav"] = G
        xc = state.grid.x.centers
        state.q[0, :] = np.where(xc < 0, 1.0, 0.5)
        state.q[1, :] = 0.0
        claw = pyclaw.Controller()
        claw.solution = pyclaw.Solution(state, pyclaw.Domain(x))
        claw.solver = solver
        claw.tfinal = steps * 0.9 * (10.0 / cells) / 4.4
        claw.num_output_times = 1
        claw.output_format = None
        claw.keep_copy = False
        claw.verbosity = 0
        start, cpu0 = time.perf_counter(), time.process_time()
        claw.run()
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
        n_steps = solver.status["numsteps"]
        best_wall = max(best_wall, n_steps * cells / wall / 1e6)
        best_cpu = max(best_cpu, n_steps * cells / cpu / 1e6)
    return best_wall, best_cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (for a smoke run)")
    args = ap.parse_args()
    sizes = {10_000: 400 if not args.quick else 100, 1_000_000: 20 if not args.quick else 4}
    repeats = 3 if not args.quick else 1
    results = {"unit": "million cell-updates per second, single thread, best of repeats (wall clock)",
               "problem": "shallow-water dam break h = 1 | 0.5", "load_average_1min": os.getloadavg()[0],
               "shallow_water": {}, "shallow_water_cpu_time": {}}
    for solver in SOLVERS:
        for order in (1, 2):
            key = f"{solver}_order{order}"
            for n, s in sizes.items():
                wall, cpu = mcups(n, solver, order, s, repeats)
                results["shallow_water"].setdefault(key, {})[str(n)] = round(wall, 2)
                results["shallow_water_cpu_time"].setdefault(key, {})[str(n)] = round(cpu, 2)
    claw = {str(n): pyclaw_mcups(n, s, repeats) for n, s in sizes.items()}
    if all(v is None for v in claw.values()):
        results["pyclaw_classic"] = "clawpack not importable (pip install clawpack after apt-get install gfortran)"
    else:
        results["pyclaw_classic"] = {k: round(v[0], 2) for k, v in claw.items()}
        results["pyclaw_classic_cpu_time"] = {k: round(v[1], 2) for k, v in claw.items()}
        results["ratio_to_pyclaw_cpu_time"] = {
            key: {n: round(v / claw[n][1], 2) for n, v in vals.items()}
            for key, vals in results["shallow_water_cpu_time"].items()
        }
    sw = results["shallow_water_cpu_time"]
    results["targets_on_cpu_time"] = {
        "rusanov_order1_ge_30": min(sw["rusanov_order1"].values()) >= 30,
        "hllem_ge_10": min(min(sw["hllem_order1"].values()), min(sw["hllem_order2"].values())) >= 10,
    }
    if "ratio_to_pyclaw_cpu_time" in results:
        r = results["ratio_to_pyclaw_cpu_time"]
        results["targets_on_cpu_time"]["first_order_ge_3x_pyclaw"] = all(
            min(r[f"{s}_order1"].values()) >= 3 for s in SOLVERS)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
