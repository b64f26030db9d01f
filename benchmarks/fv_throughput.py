"""Throughput of the finite volume core: million cell-updates per second (Mcups).

Runs a shallow-water dam break through ``continuum.solver.solve`` (the real
path: ghost cells, CFL control, a posteriori checks) for every solver and
order at 1e4 and 1e6 cells on one thread, and, when clawpack is importable,
PyClaw's classic Fortran solver on the same problem in the same run, so the
ratio is measured on the same machine at the same moment. The granular model
(model "granular") is measured in the same run, for the same solvers, orders
and cell counts, on a flow that keeps moving through the timed steps (uniform
flow on the friction slope, every cell moving), alternately with its baseline
(the generic step, ``solve(case, fused=False)``) and with the generic
shallow-water step of the same scheme: the target is granular within a factor 2
of that shallow water on CPU time (ratio >= 0.5). Prints JSON on stdout and a
short table on stderr, and writes the same JSON and a plot of Mcups against cells (every scheme, shallow
water and granular, PyClaw when present) to --out.

    python benchmarks/fv_throughput.py [--quick] [--cells 10000 100000 1000000] [--out out-bench]
                                       [--shallow-water-only]

By default 1e4 and 1e5 cells (a few minutes on a shared machine); the issue's targets at
1e6 cells need --cells 10000 100000 1000000.

First-order shallow water runs on the fused path (continuum.core.fused_shallow_water); its
baseline, the generic step in the Python time loop (``solve(case, fused=False)``, the code
before it, with the same results to the bit), is measured alternately with it in the same run
("shallow_water_generic_path", "speedup_fused_over_generic"). The granular comparison takes
the shallow-water figures of the generic path (the scheme the granular model runs on) and, beside
them, those of the fused path.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from continuum.cases.case import Case  # noqa: E402
from continuum.core.riemann import SOLVERS  # noqa: E402
from continuum.core.solver import solve  # noqa: E402
from fv_plot import plot_throughput  # noqa: E402  (benchmarks/fv_plot.py, beside this script)
from granflow_io import write_text  # noqa: E402
from versions import library_versions  # noqa: E402  (benchmarks/versions.py, beside this script)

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


def granular_uniform(cells: int, solver: str, order: int, t_end: float, closure: dict | None = None) -> Case:
    """Uniform granular flow h = 0.05 m, U = 0.5 m/s on the bed slope the friction sets
    (dz_b/dx = -sin(phi)), the ghost states being the same flow half a cell beyond each end
    (as continuum.verify_granular.uniform_case, without the inflow perturbation): every
    cell moves, nothing arrests, the time step is the same at every step."""
    h, u, length = 0.05, 0.5, 2.0

    def make(boundary, steps_cap):
        return Case.from_dict({
            "model": "granular", "name": "benchmark uniform granular flow",
            "grid": {"x_min": 0.0, "x_max": length, "cells": cells},
            "initial": {"kind": "uniform", "h": h, "U": u, "z_b0": 0.0, "x_ref": 0.0},
            "numerics": {"solver": solver, "order": order, "cfl": 0.9},
            "boundary": boundary,
            "run": {"t_end": t_end, "snapshots": 1, "max_steps": steps_cap},
            "closure": closure or {},
        })

    c = make({"left": "transmissive", "right": "transmissive"}, 1).closure
    s = c.sin_phi
    conc = float(c.concentration(np.array([h]), np.array([u]))[0])
    dx = length / cells

    def ghost(x):
        zb = -s * x
        return {"kind": "inflow", "Q1": conc * h + c.c_star * zb, "Q2": h + zb, "Q3": float(c.alpha(conc)) * conc * h * u}

    return make({"left": ghost(-0.5 * dx), "right": ghost(length + 0.5 * dx)}, 10_000_000)


_GRANULAR_DT_DX: dict = {}


def granular_case(cells: int, solver: str, order: int, steps: int, closure: dict | None = None) -> Case:
    """The uniform flow with t_end = steps * dt. dt / dx (the same at every step in a uniform
    flow) is the first step of a short run on a small grid, once per scheme; the result reports
    the steps taken and the smallest final U, so a flow that changed or stopped shows."""
    key = (solver, order, json.dumps(closure, sort_keys=True))
    if key not in _GRANULAR_DT_DX:
        n, first = 200, []
        solve(granular_uniform(n, solver, order, 0.01, closure), progress=lambda t, *_: first.append(t))
        _GRANULAR_DT_DX[key] = first[0] / (2.0 / n)
    return granular_uniform(cells, solver, order, steps * _GRANULAR_DT_DX[key] * (2.0 / cells), closure)


def timed(make, cells: int, solver: str, order: int, steps: int, repeats: int, warm, fused: bool = True):
    """Best of `repeats` of (wall-clock Mcups, CPU-time Mcups of the whole solve, CPU-time Mcups
    of the time loop), and the last solution. On a shared machine the CPU time says what the
    code costs, the wall time what a user waits. The case is built outside the timing. The
    whole-solve CPU time includes the setup and the final snapshot (a few passes over the grid,
    noticeable at 1e6 cells and few steps); the loop CPU time is taken from the progress
    callback, from the end of the first step to the end of the last (steps - 1 steps), so it
    counts the time steps only, as the wall clock does (0 on the fused path, which reports
    progress once per many steps). ``fused``: solve's argument."""
    solve(warm, fused=fused)  # compile / load the cache outside the timing
    best_wall = best_cpu = best_loop = 0.0
    sol = None
    for _ in range(repeats):
        case = make(cells, solver, order, steps)
        marks = []
        cpu0 = time.process_time()
        sol = solve(case, progress=lambda *_: marks.append(time.process_time()), fused=fused)
        cpu = time.process_time() - cpu0
        best_wall = max(best_wall, sol.steps * cells / sol.wall_time / 1e6)
        best_cpu = max(best_cpu, sol.steps * cells / cpu / 1e6)
        if len(marks) > 1 and marks[-1] > marks[0]:
            best_loop = max(best_loop, (len(marks) - 1) * cells / (marks[-1] - marks[0]) / 1e6)
    return best_wall, best_cpu, best_loop, sol


def mcups(cells: int, solver: str, order: int, steps: int, repeats: int,
          fused: bool = True) -> tuple[float, float, float]:
    """Shallow-water dam break: best (wall-clock, whole-solve CPU, time-loop CPU) Mcups."""
    wall, cpu, loop, _ = timed(dam_break, cells, solver, order, steps, repeats, dam_break(64, solver, order, 5),
                               fused)
    return wall, cpu, loop


def granular_mcups(cells: int, solver: str, order: int, steps: int, repeats: int, fused: bool = True):
    """Granular uniform flow: best (wall-clock, whole-solve CPU, time-loop CPU) Mcups, the
    steps taken and the smallest velocity at the end (the flow must still move). ``fused``:
    the granular step (continuum.core.granular_step), else the generic step, its baseline."""
    wall, cpu, loop, sol = timed(granular_case, cells, solver, order, steps, repeats,
                                 granular_case(64, solver, order, 5), fused)
    return wall, cpu, loop, sol.steps, float(sol.final("U").min())


PYCLAW_SOLVER = ("PyClaw ClawSolver1D, kernel_language Fortran, riemann.shallow_roe_with_efix_1D, "
                 "extrapolation boundaries, CFL 0.9; order 1 (Godunov) and order 2 (Lax-Wendroff with "
                 "the MC limiter, PyClaw's default classic scheme)")


def pyclaw_mcups(cells: int, steps: int, repeats: int, order: int = 2):
    """PyClaw's classic Fortran solver on the same dam break: best (wall-clock, CPU) Mcups of
    Controller.run() (what a PyClaw user waits for, its per-step Python work included); None
    when clawpack is not importable."""
    try:
        from clawpack import pyclaw, riemann
    except ImportError:
        return None
    best_wall = best_cpu = 0.0
    for _ in range(repeats):
        solver = pyclaw.ClawSolver1D(riemann.shallow_roe_with_efix_1D)
        solver.kernel_language = "Fortran"
        solver.order = order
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


def steps_for(cells: int, quick: bool) -> int:
    """Steps per timed run: 200 at 1e4 cells, fewer on larger grids (about 2e6 cell updates,
    at least 10 steps, so that 1e6 cells are timed over 10 steps); a quarter of that with --quick."""
    steps = max(10, min(200, int(2e6 / cells)))
    return max(4, steps // 4) if quick else steps


def pyclaw_comparison(results: dict, sizes: dict, repeats: int) -> None:
    """PyClaw at orders 1 and 2 and our six schemes, measured alternately (one run of each in
    turn, best of ``repeats``) so that a shared machine's load falls on both alike; our
    schemes' ratios to the PyClaw run of the same order, wall clock and CPU time, in ``results``."""
    if pyclaw_mcups(64, 5, 1) is None:
        results["pyclaw_classic"] = ("clawpack not importable (apt-get install gfortran, then "
                                     "pip install clawpack==5.14.0; make bench does this when gfortran exists)")
        return
    ours = [(solver, order) for solver in SOLVERS for order in (1, 2)]
    best = {}   # (label, n) -> [wall, cpu]
    rounds = {}
    for n, steps in sizes.items():
        # short runs are repeated more: under a shared machine's load the best of a few 20 ms runs
        # scatters by tens of percent
        rounds[str(n)] = repeats * (3 if n <= 10_000 else 2 if n <= 100_000 else 1) + (n > 100_000)
        for _ in range(rounds[str(n)]):
            for order in (1, 2):
                wall, cpu = pyclaw_mcups(n, steps, 1, order)
                slot = best.setdefault((f"order_{order}", str(n)), [0.0, 0.0])
                slot[:] = max(slot[0], wall), max(slot[1], cpu)
            for solver, order in ours:
                wall, cpu, _ = mcups(n, solver, order, steps, 1)
                slot = best.setdefault((f"{solver}_order{order}", str(n)), [0.0, 0.0])
                slot[:] = max(slot[0], wall), max(slot[1], cpu)
    names = [str(n) for n in sizes]
    results["pyclaw_solver"] = PYCLAW_SOLVER
    results["pyclaw_measurement"] = ("PyClaw and our schemes run alternately on the same dam break, "
                                     f"best of {rounds} rounds (by cells); ratios = ours / PyClaw of the "
                                     "same order; ours: the time loop of solve() (Solution.wall_time, the "
                                     "final snapshot included), PyClaw: Controller.run()")
    for index, clock in ((0, "wall_clock"), (1, "cpu_time")):
        suffix = "" if clock == "wall_clock" else "_cpu_time"
        results[f"pyclaw_classic{suffix}"] = {f"order_{o}": {n: round(best[(f"order_{o}", n)][index], 2) for n in names}
                                              for o in (1, 2)}
        results[f"ratio_to_pyclaw_{clock}"] = {
            f"{sv}_order{o}": {n: round(best[(f"{sv}_order{o}", n)][index] / best[(f"order_{o}", n)][index], 2)
                               for n in names} for sv, o in ours}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats (for a smoke run)")
    ap.add_argument("--cells", type=int, nargs="+", default=[10_000, 100_000],
                    help="cell counts (default 1e4 1e5; the issue's targets are at 1e4, 1e5 and 1e6)")
    ap.add_argument("--out", default="out-bench", help="folder for fv_throughput.json and fv_throughput.png")
    ap.add_argument("--shallow-water-only", action="store_true",
                    help="skip the granular model (its figures, target and plot lines)")
    args = ap.parse_args()
    if any(n < 64 for n in args.cells):
        ap.error(f"--cells {min(args.cells)} is too small; allowed: at least 64 cells")
    sizes = {n: steps_for(n, args.quick) for n in sorted(set(args.cells))}
    repeats = 2 if not args.quick else 1
    results = {"unit": "million cell-updates per second, single thread, best of repeats (wall clock)",
               "problem": "shallow-water dam break h = 1 | 0.5", "load_average_1min": os.getloadavg()[0],
               "versions": library_versions(), "steps": {str(n): s for n, s in sizes.items()},
               "shallow_water": {}, "shallow_water_cpu_time": {}}
    sw_loop = {}   # time-loop CPU Mcups of the generic path, the shallow-water side of the granular comparison
    sw_fused = {}  # whole-solve CPU Mcups of the fused path (first order), beside it
    generic = results["shallow_water_generic_path"] = {"wall_clock": {}, "cpu_time": {}}
    for solver in SOLVERS:
        for order in (1, 2):
            key = f"{solver}_order{order}"
            for n, s in sizes.items():
                if order == 2:   # one path
                    wall, cpu, loop = mcups(n, solver, order, s, repeats)
                else:            # the fused path and its baseline, alternately, best of each
                    wall = cpu = g_wall = g_cpu = loop = 0.0
                    for _ in range(repeats):
                        w, c, _ = mcups(n, solver, order, s, 1)
                        wall, cpu = max(wall, w), max(cpu, c)
                        w, c, lp = mcups(n, solver, order, s, 1, fused=False)
                        g_wall, g_cpu, loop = max(g_wall, w), max(g_cpu, c), max(loop, lp)
                    generic["wall_clock"].setdefault(key, {})[str(n)] = round(g_wall, 2)
                    generic["cpu_time"].setdefault(key, {})[str(n)] = round(g_cpu, 2)
                    sw_fused.setdefault(key, {})[str(n)] = round(cpu, 2)
                results["shallow_water"].setdefault(key, {})[str(n)] = round(wall, 2)
                results["shallow_water_cpu_time"].setdefault(key, {})[str(n)] = round(cpu, 2)
                sw_loop.setdefault(key, {})[str(n)] = round(loop, 2)
    results["speedup_fused_over_generic"] = {
        clock: {key: {n: round(results[mine][key][n] / v, 2) for n, v in series.items()}
                for key, series in generic[clock].items()}
        for clock, mine in (("wall_clock", "shallow_water"), ("cpu_time", "shallow_water_cpu_time"))}
    pyclaw_comparison(results, sizes, repeats)
    sw = results["shallow_water_cpu_time"]
    mid = str(100_000) if 100_000 in sizes else str(max(sizes))
    targets = results["targets_on_cpu_time"] = {
        f"rusanov_order1_ge_30_at_{mid}_cells": sw["rusanov_order1"][mid] >= 30,
        "hllem_ge_10": min(min(sw["hllem_order1"].values()), min(sw["hllem_order2"].values())) >= 10,
    }
    results["targets_on_wall_clock"] = {f"rusanov_order1_ge_30_at_{mid}_cells":
                                        results["shallow_water"]["rusanov_order1"][mid] >= 30}
    if "ratio_to_pyclaw_wall_clock" in results:
        r = results["ratio_to_pyclaw_wall_clock"]
        results["targets_on_wall_clock"]["rusanov_order1_ge_3x_pyclaw_order1"] = min(r["rusanov_order1"].values()) >= 3
    if not args.shallow_water_only:
        gr = granular(sizes, repeats, args.quick, sw_loop, sw_fused)
        results["granular"] = gr
        results["granular_alpha_law_cost"] = alpha_law_cost(steps=100 if args.quick else 400, repeats=repeats + 2)
        targets["granular_within_2x_shallow_water"] = all(gr["meets_target"].values())
        targets["granular_rusanov_order1_within_2x_shallow_water"] = gr["meets_target"]["rusanov_order1"]
        targets["granular_hllem_order1_ge_6"] = min(gr["cpu_time"]["hllem_order1"].values()) >= 6
        targets["granular_order2_ge_4"] = all(min(gr["cpu_time"][f"{s}_order2"].values()) >= 4 for s in SOLVERS)
    results["load_average_1min_at_end"] = os.getloadavg()[0]
    text = json.dumps(results, indent=2)
    print(text)
    if not args.shallow_water_only:
        table(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "fv_throughput.json", text + "\n")
    plot_throughput(results, out / "fv_throughput.png")
    print(f"wrote {out / 'fv_throughput.json'} and {out / 'fv_throughput.png'}", file=sys.stderr)


def granular(sizes: dict, repeats: int, quick: bool, sw_loop_cpu: dict, sw_fused_cpu: dict) -> dict:
    """The granular model on the same cell counts, set next to the shallow-water time-loop CPU
    figures of the same solver and order from this run (the generic path, the scheme the granular
    model runs on; first order: also the fused path's whole-solve CPU figures). At 1e6 cells fewer
    steps than the shallow water (a granular step costs more), never fewer cells. The granular
    step (continuum.core.granular_step) is measured alternately with its baseline, the generic
    step (``solve(case, fused=False)``, what the model ran on before), in the same run."""
    steps = {n: s if n < 1_000_000 else (4 if quick else 10) for n, s in sizes.items()}
    out = {"problem": "granular uniform flow h = 0.05 m, U = 0.5 m/s on the friction slope, "
                      "inflow ghost states (every cell moving for the whole run)",
           "unit": "million cell-updates per second, single thread, best of repeats; cpu_time and "
                   "shallow_water_cpu_time: CPU time of the time loop (progress callback, steps 2..n), "
                   "cpu_time_whole_solve: CPU time of the whole solve call (as shallow_water_cpu_time above)",
           "steps_requested": {str(n): s for n, s in steps.items()},
           "target": "granular cpu_time >= 0.5 x the generic shallow-water step's time-loop CPU Mcups of the "
                     "same solver and order, measured alternately (ratio_to_alternated_shallow_water), at every "
                     "cell count",
           "cpu_time": {}, "wall_clock": {}, "cpu_time_whole_solve": {}, "steps_taken": {}, "min_final_U": {},
           "shallow_water_cpu_time": {}, "ratio_to_shallow_water_cpu_time": {}, "meets_target": {},
           "ratio_to_fused_shallow_water_cpu_time_whole_solve": {},
           "baseline": "generic_path_cpu_time: the same flow on scheme.advance (solve(case, fused=False)), "
                       "time-loop CPU Mcups, measured alternately with cpu_time",
           "shallow_water_generic_cpu_time_alternated": {}, "ratio_to_alternated_shallow_water": {},
           "alternated": "shallow_water_generic_cpu_time_alternated: the shallow-water dam break on the generic "
                         "step (same solver and order, time-loop CPU), measured alternately with the granular "
                         "runs; ratio_to_alternated_shallow_water: granular cpu_time over it (the target's "
                         "ratio, measured at the same moments)"}
    generic = out["generic_path_cpu_time"] = {}
    out["speedup_over_generic_path"] = {}
    for solver in SOLVERS:
        for order in (1, 2):
            key = f"{solver}_order{order}"
            for n, s in steps.items():
                # the granular step, its baseline (the generic step) and the generic shallow-water
                # step of the same scheme, alternately, best of each: on a shared machine the load
                # changes between this section and the shallow-water one above
                wall = cpu = loop = g_loop = sw_alt = 0.0
                for _ in range(repeats):
                    w, c, lp, taken, u_min = granular_mcups(n, solver, order, s, 1)
                    wall, cpu, loop = max(wall, w), max(cpu, c), max(loop, lp)
                    g_loop = max(g_loop, granular_mcups(n, solver, order, s, 1, fused=False)[2])
                    sw_alt = max(sw_alt, mcups(n, solver, order, steps_for(n, quick), 1, fused=False)[2])
                n = str(n)
                out["shallow_water_generic_cpu_time_alternated"].setdefault(key, {})[n] = round(sw_alt, 2)
                out["ratio_to_alternated_shallow_water"].setdefault(key, {})[n] = \
                    round(loop / sw_alt, 3) if sw_alt > 0 else 0.0
                generic.setdefault(key, {})[n] = round(g_loop, 3)
                out["speedup_over_generic_path"].setdefault(key, {})[n] = round(loop / g_loop, 2) if g_loop > 0 else None
                out["cpu_time"].setdefault(key, {})[n] = round(loop, 3)
                out["wall_clock"].setdefault(key, {})[n] = round(wall, 3)
                out["cpu_time_whole_solve"].setdefault(key, {})[n] = round(cpu, 3)
                out["steps_taken"].setdefault(key, {})[n] = taken
                out["min_final_U"].setdefault(key, {})[n] = round(u_min, 4)
                sw = sw_loop_cpu[key][n]
                out["shallow_water_cpu_time"].setdefault(key, {})[n] = sw
                out["ratio_to_shallow_water_cpu_time"].setdefault(key, {})[n] = round(loop / sw, 3) if sw > 0 else 0.0
                if key in sw_fused_cpu:
                    out["ratio_to_fused_shallow_water_cpu_time_whole_solve"].setdefault(key, {})[n] = \
                        round(cpu / sw_fused_cpu[key][n], 3)
            out["meets_target"][key] = min(out["ratio_to_alternated_shallow_water"][key].values()) >= 0.5
    return out


def alpha_law_cost(cells: int = 10_000, steps: int = 400, repeats: int = 3) -> dict:
    """What the shape-factor law alpha(C) (an exp per flux, recovery and Jacobian) costs: the
    granular uniform flow with the default law against a closure with the constant alpha_cu =
    0.663 (the baseline), the two measured alternately in the same run; time-loop CPU Mcups."""
    constant = {"alpha_cu": 0.663}
    out = {"problem": f"granular uniform flow, {cells} cells, {steps} steps, best of {repeats} (alternating)",
           "unit": "million cell-updates per CPU-second of the time loop", "law": {}, "constant_alpha": {},
           "ratio_law_to_constant": {}}
    for solver, order in (("rusanov", 1), ("hllem", 1), ("hllem", 2)):
        key = f"{solver}_order{order}"
        best = {"law": 0.0, "constant_alpha": 0.0}
        for name, cl in (("law", None), ("constant_alpha", constant)):
            solve(granular_case(64, solver, order, 5, cl))          # compile / load outside the timing
        for _ in range(repeats):
            for name, cl in (("law", None), ("constant_alpha", constant)):
                marks = []
                solve(granular_case(cells, solver, order, steps, cl),
                      progress=lambda *_: marks.append(time.process_time()))
                if len(marks) > 1 and marks[-1] > marks[0]:
                    best[name] = max(best[name], (len(marks) - 1) * cells / (marks[-1] - marks[0]) / 1e6)
        for name, v in best.items():
            out[name][key] = round(v, 3)
        out["ratio_law_to_constant"][key] = round(best["law"] / best["constant_alpha"], 3) \
            if best["constant_alpha"] > 0 else None
    return out


def table(results: dict) -> None:
    """Granular against shallow water, CPU time (wall clock in brackets), on stderr."""
    gr = results["granular"]
    sw_wall = results["shallow_water"]
    print("Mcups, CPU time of the time loop (wall clock in brackets); generic: the granular model on the "
          "generic step; shallow water: its generic step, measured alternately", file=sys.stderr)
    print(f"{'scheme':16s} {'cells':>8s} {'granular':>20s} {'generic':>8s} {'shallow water':>22s} "
          f"{'ratio':>6s}  target >= 0.5", file=sys.stderr)
    for key, vals in gr["cpu_time"].items():
        for n, cpu in vals.items():
            sw = gr["shallow_water_generic_cpu_time_alternated"][key][n]
            ratio = gr["ratio_to_alternated_shallow_water"][key][n]
            print(f"{key:16s} {n:>8s} {cpu:9.2f} ({gr['wall_clock'][key][n]:7.2f}) "
                  f"{gr['generic_path_cpu_time'][key][n]:8.2f} "
                  f"{sw:10.2f} ({sw_wall[key][n]:8.2f}) {ratio:6.3f}  {'yes' if ratio >= 0.5 else 'NO'}",
                  file=sys.stderr)


if __name__ == "__main__":
    main()
