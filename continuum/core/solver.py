"""The time loop: CFL-adaptive steps, rejection and retry, snapshots, failure reports.

    solution = solve(Case.from_toml("case.toml"))

A step whose realised Courant number (from the signal speeds the Riemann
solvers actually used, including the half-step states of the second-order
scheme) exceeds ``cfl_max`` is rejected and retried with a smaller dt; so is a
step that leaves the admissible set. If retrying cannot save it, the run stops
with a NumericalFailure naming the time, the step, the cell and its state.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from continuum.errors import NumericalFailure
from continuum.core.reconstruction import LIMITERS
from continuum.core.riemann import HLLEM, SOLVERS
from continuum.core.scheme import (EVOLVING_FIELD, FIELD_FLOOR, INFLOW, INFLOW_LINEAR, N_GHOST, PERIODIC, PRECISIONS,
                                   WALL, advance, fill_ghosts, max_speed)
from continuum.core.fused_shallow_water import STEPPED, run_steps
from continuum.core.granular_step import advance_granular
from continuum.models.granular_cells import ROW_COLUMNS, ROW_JAC
from continuum.models.model_table import GRANULAR, SHALLOW_WATER

if TYPE_CHECKING:  # the core takes a Case and returns a Solution, but needs neither module to run
    from continuum.cases.case import Case
    from continuum.cases.solution import Solution

MAX_RETRIES = 8
KERNEL_PARAMS = 24   # length of the parameter tuple the kernels receive (the last two: the cell's geometry)
# the compiled loop (first-order shallow water) returns to Python at least every this many cell
# updates, for the progress report (about 0.1 to 1 s)
CELL_UPDATES_PER_CALL = 2e7


@dataclass
class Progress:
    """Prints simulated time, steps per second and the time left, every ``every`` seconds."""

    every: float = 2.0
    stream: object = sys.stderr
    _last: float = 0.0

    def __call__(self, t: float, t_end: float, steps: int, started: float) -> None:
        now = time.perf_counter()
        if self._last == 0.0:
            self._last = started
        if now - self._last < self.every:
            return
        self._last = now
        elapsed = now - started
        rate = steps / elapsed if elapsed > 0 else 0.0
        left = elapsed * (t_end - t) / t if t > 0 else float("nan")
        print(f"  t = {t:.4g} / {t_end:.4g} s, {steps} steps, {rate:.0f} steps/s, about {left:.0f} s left",
              file=self.stream, flush=True)


class State:
    """Mutable working arrays of one run (kept out of the frozen Case)."""

    def __init__(self, case: Case):
        spec = case.spec
        self.spec = spec
        self.case = case
        self.p = spec.param_vector(case.parameter_values)
        # The kernels get the parameters as a tuple of floats, not an array: numba >= 0.63
        # keeps an atomic reference count on every array passed to a kernel that is not
        # inlined (52 NRT_incref/decref calls in the shallow-water step with 0.68.1, none with
        # 0.62.1), which made the Rusanov step 3 to 5 times slower (docs/continuum-core.md).
        # One length for every model (padded), so that the dispatch's branches of all models
        # type-check against the same tuple type.
        if self.p.size > KERNEL_PARAMS:
            raise ValueError(f"model {spec.name}: {self.p.size} parameters, the kernels take at most {KERNEL_PARAMS}")
        self.kernel_p = tuple(float(v) for v in self.p) + (0.0,) * (KERNEL_PARAMS - self.p.size)
        dtype = PRECISIONS[case.numerics.precision]
        n, nv, ng = case.grid.cells, spec.n_vars, N_GHOST
        # each cell's geometry (width, model field), fixed in time unless the model evolves its
        # field (_evolve_geometry); the kernels write it into the parameter tuple's geometry slots
        self.geometry = np.ascontiguousarray(case.cell_geometry(ng), dtype=np.float64)
        self.width = self.geometry[ng:ng + n, 0].copy()
        self.q = np.zeros((n + 2 * ng, nv), dtype=dtype)
        self.q[ng:ng + n] = spec.to_conserved(case.initial_primitive(), self.p)
        self.evolving = False
        if spec.evolving_geometry is not None:
            field = spec.evolving_geometry(self.q[ng:ng + n], self.p, self.geometry[ng:ng + n])
            if field is not None:
                self._evolve_geometry(field)
        self.q_new = self.q.copy()
        self.boundary_flux = np.zeros((2, nv), dtype=np.float64)
        self.value = {side: np.zeros(nv) for side in ("left", "right")}
        self.mask = {side: np.zeros(nv, dtype=np.bool_) for side in ("left", "right")}
        for side, bc in (("left", case.left), ("right", case.right)):
            for name in bc.prescribed:
                self.mask[side][spec.conserved.index(name)] = True

    def _evolve_geometry(self, field: np.ndarray) -> None:
        """Carry the model field as an evolving one (the erosion law's static bed): the geometry
        array's column 1 is then the field the step reads, column 2 its fixed floor (the table's
        value), column 3 the value the step writes (scheme.FIELD_FLOOR, EVOLVING_FIELD)."""
        ng, n = N_GHOST, self.case.grid.cells
        g = self.geometry
        self.geometry = np.ascontiguousarray(np.column_stack([g[:, 0], g[:, 1], g[:, 1], g[:, 1]]))
        self.geometry[ng:ng + n, 1] = field
        self.evolving = True
        self.accept_geometry(first=True)

    def accept_geometry(self, first: bool = False) -> None:
        """After an accepted step: the evolving field's new values become the current ones, and
        the ghosts continue it as fill_ghosts continues the state (wall: mirrored, periodic: the
        partner, transmissive: the end cell); an inflow ghost keeps its floor (its state's own bed)."""
        ng, n = N_GHOST, self.case.grid.cells
        g = self.geometry
        if not first:
            g[ng:ng + n, 1] = g[ng:ng + n, EVOLVING_FIELD]
        for k in range(ng):
            for side, ghost, kind in (("left", ng - 1 - k, self.case.left.code), ("right", ng + n + k, self.case.right.code)):
                left = side == "left"
                if kind == PERIODIC:
                    src = ng + n - 1 - k if left else ng + k
                elif kind == WALL:
                    src = ng + k if left else ng + n - 1 - k
                elif kind in (INFLOW, INFLOW_LINEAR):
                    g[ghost, 1] = g[ghost, FIELD_FLOOR]
                    continue
                else:
                    src = ng if left else ng + n - 1
                g[ghost, 1] = g[src, 1]
        g[:, EVOLVING_FIELD] = g[:, 1]

    @property
    def interior(self) -> np.ndarray:
        ng = N_GHOST
        return self.q[ng:ng + self.case.grid.cells]

    def fill(self, t: float) -> None:
        c = self.case
        for side, bc in (("left", c.left), ("right", c.right)):
            for name, fn in bc.prescribed.items():
                self.value[side][self.spec.conserved.index(name)] = fn(t)
            if bc.outgoing is not None:   # characteristic boundary: outgoing waves from the interior
                v = self.value[side]
                inner = self.q[N_GHOST if side == "left" else N_GHOST + c.grid.cells - 1]
                dev = (inner - np.asarray(bc.reference_inner)) - (v - np.asarray(bc.reference_ghost))
                v += np.asarray(bc.outgoing).reshape(3, 3) @ dev
        fill_ghosts(self.q, N_GHOST, c.left.code, c.right.code, self.value["left"], self.mask["left"],
                    self.value["right"], self.mask["right"], self.spec.momentum_index)


def _snapshot(state: State) -> dict:
    ng = N_GHOST
    return state.spec.to_primitive(state.interior, state.p, state.geometry[ng:ng + state.case.grid.cells])


def _fail(case: Case, state: State, t: float, steps: int, dt: float, courant: float, bad: int) -> None:
    """Raise the NumericalFailure of a step that failed every retry (its new state in state.q_new)."""
    if bad >= 0:
        x = case.grid.centres[bad]
        cell_state = dict(zip(case.spec.conserved, state.q_new[N_GHOST + bad].tolist()))
        raise NumericalFailure(
            f"non-admissible state at t = {t:.6g} s (step {steps}, dt = {dt:.3g} s) in cell {bad} "
            f"(x = {x:.6g} m): {cell_state}"
        )
    raise NumericalFailure(
        f"Courant number {courant:.3g} > cfl_max {case.numerics.cfl_max} at t = {t:.6g} s (step {steps}) "
        f"even after {MAX_RETRIES} retries"
    )


def solve(case: Case, progress: Callable | None = None, fused: bool = True, cubic_bounds: bool = False) -> Solution:
    """Run the case to its end. ``fused=False`` takes the generic step (``scheme.advance``) and the
    Python time loop for every model: the baseline of the fused first-order shallow-water path
    and of the granular step (``granular_step``), benchmarks/fv_throughput.py. First-order shallow
    water gives the same results to the bit either way; so does the granular model with
    ``cubic_bounds`` (eigenvalue bounds from the cubic, not Newton steps; closure depths by the
    power, not Halley's iteration; the second-order friction's half-step state recovered, not
    taken from the faces' rows: tests/continuum/core)."""
    from continuum.cases.solution import Solution

    num = case.numerics
    spec = case.spec
    state = State(case)
    model_id = spec.model_id
    solver_id = SOLVERS[num.solver].solver_id
    limiter_id = LIMITERS[num.limiter]
    dx = case.grid.dx
    ng = N_GHOST
    out_times = np.linspace(0.0, case.t_end, case.snapshots + 1)
    frames = [_snapshot(state)]
    # budgets per unit length of channel: sum of B q dx (the state is per unit width)
    budget0 = (state.width[:, None] * state.interior).sum(axis=0, dtype=np.float64) * dx
    boundary_in = np.zeros(spec.n_vars)     # time-integrated net inflow through both ends
    removed_total = 0.0
    t = 0.0
    steps = rejected = 0
    next_out = 1
    # first-order shallow water: the fused step in a compiled loop (continuum.core.fused_shallow_water),
    # many steps per call where the ghosts need no Python (no boundary values given as functions of time)
    # the granular model: the step that recovers each state once (continuum.core.granular_step),
    # with its table of cell rows for q and for the new state (swapped with them)
    cached = fused and model_id == GRANULAR
    rows = np.full((state.q.shape[0] if cached else 0, ROW_COLUMNS if solver_id == HLLEM else ROW_JAC), np.nan)
    rows_new = rows.copy()
    fresh = True
    fused = fused and model_id == SHALLOW_WATER and num.order == 1
    ghosts_compiled = all(not bc.prescribed and bc.outgoing is None for bc in (case.left, case.right))
    steps_per_call = max(1, int(CELL_UPDATES_PER_CALL // case.grid.cells)) if ghosts_compiled else 1
    started = time.perf_counter()
    dt_prev = None
    s = None
    while next_out <= case.snapshots:
        if steps >= case.max_steps:
            raise NumericalFailure(f"run.max_steps = {case.max_steps} reached at t = {t:.6g} s before t_end")
        state.fill(t)
        if s is None:
            s = max_speed(model_id, state.q, state.kernel_p, state.geometry, ng)
        target = out_times[next_out]
        if fused:
            status, t, dt_prev, s, taken, retried, swapped, dt, courant, bad = run_steps(
                solver_id, state.q, state.q_new, state.kernel_p, state.geometry, dx, ng, num.cfl, num.cfl_max,
                MAX_RETRIES, t, target, -1.0 if dt_prev is None else dt_prev, s,
                min(steps_per_call, case.max_steps - steps), case.left.code, case.right.code,
                state.value["left"], state.mask["left"], state.value["right"], state.mask["right"],
                spec.momentum_index, state.boundary_flux, boundary_in)
            if swapped:
                state.q, state.q_new = state.q_new, state.q
            rejected += retried
            if status != STEPPED:
                _fail(case, state, t, steps + taken, dt, courant, bad)
            steps += taken
            if t >= target:
                frames.append(_snapshot(state))
                next_out += 1
            if progress is not None:
                progress(t, case.t_end, steps, started)
            continue
        dt = num.cfl * dx / s if s > 0 else target - t
        if dt_prev is not None:
            dt = min(dt, 2.0 * dt_prev)   # limit growth so a quiet state cannot hide a fast front
        dt = min(dt, target - t)
        for attempt in range(MAX_RETRIES + 1):
            if cached:
                used, s_new, bad, removed = advance_granular(
                    solver_id, num.order, limiter_id, state.q, state.q_new, state.kernel_p, state.geometry, dt,
                    dx, ng, state.boundary_flux, rows, rows_new, fresh, not cubic_bounds)
                fresh = False
            else:
                used, s_new, bad, removed = advance(model_id, solver_id, num.order, limiter_id, state.q,
                                                    state.q_new, state.kernel_p, state.geometry, dt, dx, ng,
                                                    state.boundary_flux)
            # A posteriori CFL: the speeds of the new state count too, so a step that
            # created fast waves (near-vacuum, strong rarefactions) is not accepted.
            courant = dt * max(used, s_new) / dx if bad < 0 else np.inf
            if courant <= num.cfl_max * (1.0 + 1e-12) and bad < 0:
                break
            rejected += 1
            if attempt == MAX_RETRIES:
                _fail(case, state, t, steps, dt, courant, bad)
            dt = dt * (0.9 * num.cfl / courant if bad < 0 else 0.5)
        boundary_in += dt * (state.boundary_flux[0] - state.boundary_flux[1])
        removed_total += removed * dx   # the kernels report B times per-cell depths: volume
        state.q, state.q_new = state.q_new, state.q
        rows, rows_new = rows_new, rows
        if state.evolving:
            state.accept_geometry()
        t = t + dt if t + dt < target * (1 - 1e-14) else target
        dt_prev = dt
        s = s_new
        steps += 1
        if t >= target:
            frames.append(_snapshot(state))
            next_out += 1
        if progress is not None:
            progress(t, case.t_end, steps, started)
    wall = time.perf_counter() - started
    budget = (state.width[:, None] * state.interior).sum(axis=0, dtype=np.float64) * dx
    errors = {}
    for k in spec.budget_components:
        scale = max(abs(budget0[k]), abs(budget[k]), 1e-300)
        errors[spec.conserved[k]] = float(abs(budget[k] - budget0[k] - boundary_in[k]) / scale)
    fields = {name: np.stack([f[name] for f in frames]) for name in frames[0]}
    scheme = f"{num.solver}, order {num.order}" + (f", {num.limiter}" if num.order == 2 else "")
    return Solution(
        x=case.grid.centres, t=out_times, fields=fields, case_json=case.to_json(), scheme=scheme,
        cells=case.grid.cells, steps=steps, rejected_steps=rejected, wall_time=wall,
        conservation_error=errors, removed_volume=removed_total,
    )
