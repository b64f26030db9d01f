"""Run a Scene in LAMMPS, in-process, to a tested steady state, and sample it into particles.h5.

``run_scene(scene, out_dir, np=1)`` issues the commands of ``dem.simulation.inputs`` through
the LAMMPS Python module and drives the phases in chunks of one check interval:

settle   until the kinetic energy per grain is below ``run.settle_energy * m g d``
tilt     gravity turned to the slope over ``run.tilt_time`` (to ``run.start_slope`` if set)
launch   only with ``run.start_slope``: ``run.start_time`` of flow there, then the slope lowered
flow     until ``dem.simulation.steady`` says steady or arrested, or ``run.flow_time`` passes
sample   ``run.sample_time`` of frames every ``sampling.interval`` into particles.h5
         (only after a steady state; an unsteady run records why and samples nothing)

With ``np > 1`` the same module is relaunched under the mpich wheel's
``mpiexec`` (``python -m dem.simulation.run``, see dem.simulation.launch); the grid ``processors * * 1`` keeps the depth
on one rank. Outputs in ``out_dir``: particles.h5, run.json, log.lammps,
restart/ (restart files and state.json, used by ``resume=True``).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from dem.simulation import contact, contact_stress, force_balance, inputs, preflight
from dem.simulation.launch import launcher_command, relaunch, stop_on_signals
from dem.simulation.lammps_session import LammpsError, clean_message, lammps_version, open_lammps
from dem.simulation.overlaps import max_overlap
from dem.simulation.scene import GRAVITY, Scene
from dem.simulation.steady import ACCELERATING, ARRESTED, DECELERATING, STEADY, SteadyMonitor, wall_centre_ratio
from granflow_io import temporary_path, write_text

VERDICTS = ("steady", "arrested", "accelerating", "decelerating", "not_steady", "too_soft", "timestep_unsafe")


@dataclass(frozen=True)
class RunRecord:
    """What a run produced (also written as run.json)."""

    scene_id: str
    out_dir: str
    verdict: str                 # one of VERDICTS
    reason: str
    steps: int
    simulated_time: float        # s
    wall_time: float             # s
    steady_time: float | None    # s of simulated time when the steady test first held
    timestep: float              # s
    n_particles: int
    n_frames: int
    lammps_version: str
    ranks: int
    particles: str | None        # path of particles.h5, None when nothing was sampled
    phases: dict = field(default_factory=dict)      # name -> {steps, time, wall_time}
    warnings: list = field(default_factory=list)
    steady_test: dict = field(default_factory=dict)  # last judgement of the steady test, per series
    force_balance: dict = field(default_factory=dict)  # boundary forces during sampling (force_balance.py)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)


def run_scene(scene: Scene, out_dir: Path, np: int = 1, progress: bool = True,
              resume: bool = False, launcher: str | None = None) -> RunRecord:
    """Run ``scene`` into ``out_dir``; see the module docstring. Raises SceneError for scenes
    refused before LAMMPS starts and LammpsError when LAMMPS stops with an error.

    ``launcher`` replaces the wheel's ``mpiexec`` with the site's MPI launcher, e.g.
    ``"srun"`` or ``"mpiexec -f hosts"``: the ranks are appended as ``-n NP`` unless the
    text holds ``{np}`` itself (``"srun --ntasks={np}"``)."""
    out_dir = Path(out_dir)
    preflight.check(scene)
    if not isinstance(np, int) or np < 1:
        raise ValueError(f"np = {np!r} is not allowed: expected a positive integer")
    launch = launcher_command(launcher, np) if launcher is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    if np > 1 or launch is not None:
        return RunRecord(**relaunch(scene, out_dir, np, progress, resume, launch))
    return _Runner(scene, out_dir, progress, resume).run()


class _Runner:
    def __init__(self, scene: Scene, out_dir: Path, progress: bool, resume: bool):
        self.scene, self.out, self.progress, self.resume = scene, out_dir, progress, resume
        self.deck = inputs.build_deck(scene)
        self.dt = self.deck.timestep
        rc = scene.run
        self.check_every = max(1, inputs.steps_for(rc.check_interval, self.dt))
        self.sample_every = max(1, inputs.steps_for(scene.sampling.interval, self.dt))
        self.restart_every = max(1, inputs.steps_for(rc.restart_interval, self.dt))
        self.phases: dict[str, dict] = {}
        self.warnings: list[str] = preflight.warnings(scene)
        self.phase = "setup"
        self.continued_from = None     # the run this one continues (state.json, continuation.py)
        self.lmp = None
        self.rank = 0
        self.wall0 = time.perf_counter()

    # -- LAMMPS plumbing ---------------------------------------------------------
    def cmd(self, text: str) -> None:
        try:
            self.lmp.commands_string(text)
        except Exception as exc:  # the lammps module raises plain Exception
            raise self._error(exc) from None

    def _error(self, exc: BaseException) -> LammpsError:
        step = self.step if self.lmp is not None else 0
        return LammpsError(f"LAMMPS failed in phase {self.phase} at step {step}: {clean_message(exc)}")

    @property
    def step(self) -> int:
        return int(self.lmp.extract_global("ntimestep"))

    def advance(self, n: int, first: bool, start: int | None = None, stop: int | None = None) -> None:
        extra = f" start {start} stop {stop}" if start is not None else ""
        self.cmd(f"run {n}{extra} pre {'yes' if first else 'no'} post no")

    def _array(self, name: str, kind: int, width: int) -> np.ndarray:
        n = self.lmp.get_natoms()
        a = np.ctypeslib.as_array(self.lmp.gather_atoms(name, kind, width))
        return (a.reshape(n, width) if width > 1 else a).copy()

    def gather(self):
        """Arrays of all grains, ordered by atom id, on every rank (each gather is collective).

        Ids, types, radii and masses change only between phases (the bed freezes after
        settling), so they are gathered once per phase; positions and velocities every time.
        Fewer collectives matter with several ranks: each one is a synchronisation point.
        """
        if getattr(self, "_static_phase", None) != self.phase:
            self._static = {"radius": self._array("radius", 1, 1), "mass": self._array("rmass", 1, 1),
                            "type": self._array("type", 0, 1), "id": self._array("id", 0, 1)}
            self._static_phase = self.phase
        return {"x": self._array("x", 1, 3), "v": self._array("v", 1, 3), **self._static}

    # -- the run -------------------------------------------------------------------
    def run(self) -> RunRecord:
        self.lmp = open_lammps(self.out / "log.lammps")
        self.rank = int(self.lmp.extract_setting("world_rank"))
        try:
            return self._run()
        finally:
            self.lmp.close()

    def _run(self) -> RunRecord:
        s, rc = self.scene, self.scene.run
        restart_dir = self.out / "restart"
        state = self._load_state(restart_dir) if self.resume else None
        if self.rank == 0:
            # Products of an earlier run in this folder must not sit beside this run's.
            for stale in ("run.json", "particles.h5"):
                (self.out / stale).unlink(missing_ok=True)
        names = list(self.deck.names)
        if state is None:
            self.cmd(self.deck.setup())
            todo = names
        else:
            deck = inputs.build_deck(s, tilt=state["tilt"], include_geometry=False)
            self.cmd(deck.init + f"read_restart {state['file']}\n" + deck.physics)
            todo = names[names.index(state["next"]):]
            self.phases = state.get("phases", {})
            self.warnings.append(f"resumed from {state['file']} at step {self.step}")
            self.continued_from = c = state.get("continued_from")
            if c:
                self.warnings.append(f"continues scene {c['scene_id']}'s run from its restart at step {c['step']} "
                                     f"(differing only in {c['extends']}; dem.simulation.continuation)")
        self.version = lammps_version(self.lmp)
        self._last_progress = (time.perf_counter(), self.step)
        self.arrest_velocity = rc.arrest_speed * math.sqrt(GRAVITY * s.d)
        verdict, reason, steady_time, trends, frames = "not_steady", "", None, {}, 0
        self.forces = None
        for name in todo:
            self.phase = name
            ph = self.deck.phase(name)
            t0, w0, step0 = self._now(), time.perf_counter(), self.step
            if name == "settle":
                self.cmd(ph.before)
                self._settle(ph.steps)
                self.cmd(ph.after)
            elif name in ("tilt", "launch"):
                self.cmd(ph.before)
                self._tilt(ph.steps)
                self.cmd(ph.after)
            elif name == "flow":
                self.cmd(ph.before)
                verdict, reason, steady_time, trends = self._flow(ph.steps, state if todo[0] == "flow" else None)
                self.cmd(ph.after)
            elif name == "sample":
                self.cmd(ph.before)
                frames = self._sample(ph.steps)
                self.cmd(ph.after)
                verdict, reason = self._judge_balance(verdict, reason)
            self.phases[name] = {"steps": self.step - step0, "time": self._now() - t0,
                                 "wall_time": time.perf_counter() - w0}
            if name in ("settle", "tilt", "launch"):
                next_phase = names[names.index(name) + 1]
                self._write_restart(restart_dir, next_phase, inputs.tilt_after(s, name))
            # Sample only a steady flow, unless asked to sample regardless (never a broken run).
            if name == "flow" and verdict != "steady" and not (
                    rc.sample_unsteady and verdict in ("not_steady", "accelerating", "decelerating", "arrested")):
                break
        particles = str(self.out / "particles.h5") if frames else None
        record = RunRecord(
            scene_id=s.id, out_dir=str(self.out), verdict=verdict, reason=reason, steps=self.step,
            simulated_time=self._now(), wall_time=time.perf_counter() - self.wall0,
            steady_time=steady_time, timestep=self.dt, n_particles=int(self.lmp.get_natoms()),
            n_frames=frames, lammps_version=self.version, ranks=int(self.lmp.extract_setting("world_size")),
            particles=particles, phases=self.phases, warnings=self.warnings, steady_test=trends,
            force_balance=self.forces or {})
        if self.rank == 0:
            write_text(self.out / "run.json", record.to_json())
            self._say(f"[done] verdict {verdict}: {reason}")
        return record

    def _now(self) -> float:
        return float(self.lmp.extract_global("atime")) + (self.step - int(self.lmp.extract_global("atimestep"))) * self.dt

    # -- phases ------------------------------------------------------------------------
    def _settle(self, max_steps: int) -> None:
        s = self.scene
        limit = s.run.settle_energy * s.particles.mass * GRAVITY * s.d
        done, first = 0, True
        while done < max_steps:
            n = min(self.check_every, max_steps - done)
            self.advance(n, first)
            first, done = False, done + n
            ke, v, _ = self._check(done, max_steps)
            if ke / max(self._n_free, 1) < limit:
                return
        self.warnings.append(f"settling did not reach KE per grain < {limit:.3g} J within "
                             f"{s.run.settle_time:g} s (restitution {s.particles.restitution:g});"
                             " tilting anyway")

    def _tilt(self, steps: int) -> None:
        start = self.step
        done, first = 0, True
        while done < steps:
            n = min(self.check_every, steps - done)
            self.advance(n, first, start, start + steps)
            first, done = False, done + n
            self._check(done, steps)

    def _flow(self, max_steps: int, resumed: dict | None = None):
        """Flow until the steady test decides or ``max_steps`` pass. A run resumed from a flow
        restart (``resumed``: its state.json) continues the steady test's history and the step
        count it had, so flow_time stays the flow's total and no judged span is run twice."""
        s, rc = self.scene, self.scene.run
        monitor = SteadyMonitor(rc.steady_window, rc.steady_tolerance, self.arrest_velocity,
                                windows=rc.steady_windows, time_constant=rc.steady_time_constant)
        done, first, trends = 0, True, {}
        flow = (resumed or {}).get("flow")
        if flow:
            monitor.restore(flow["monitor"], self._now())
            done = min(int(flow["done_steps"]), max_steps)
            self.warnings.append(f"resumed the steady test with {len(monitor.times)} checks and "
                                 f"{done} of {max_steps} flow steps done")
        last_restart = self.step
        while done < max_steps:
            n = min(self.check_every, max_steps - done)
            self.advance(n, first)
            first, done = False, done + n
            ke, v, problem = self._check(done, max_steps)
            if problem:
                return problem[0], problem[1], None, trends
            monitor.add(self._now(), v, ke, self._wall_ratio)
            state = monitor.state()
            trends = monitor.summary() or trends
            if state == STEADY:
                return "steady", (f"{rc.steady_windows} windows of {rc.steady_window:g} s agree and no "
                                  f"relaxation up to {rc.steady_time_constant:g} s leaves more than "
                                  f"{rc.steady_tolerance:g} of the mean velocity, sqrt(KE) or wall/centre "
                                  "velocity ratio to come"), self._now(), trends
            if state == ARRESTED:
                return "arrested", (f"mean flow speed stayed below {self.arrest_velocity:.3g} m/s over "
                                    f"{rc.steady_window:g} s: the slope is too gentle to flow"), None, trends
            if self.step - last_restart >= self.restart_every:
                self._write_restart(self.out / "restart", "flow", math.radians(s.channel.slope),
                                    flow={"done_steps": done, "monitor": monitor.history()})
                last_restart = self.step
        final = monitor.state()
        if final == ACCELERATING:
            return "accelerating", (f"the mean velocity still grows after {rc.flow_time:g} s of flow: "
                                    "the slope is too steep for a steady state, or flow_time is too "
                                    "short to reach it"), None, trends
        if final == DECELERATING:
            return "decelerating", (f"the mean velocity still falls after {rc.flow_time:g} s of flow: "
                                    "the flow creeps towards arrest (a slope between the stop and start "
                                    "angles), or flow_time is too short"), None, trends
        drift = (trends.get("velocity") or {}).get("drift_per_s")
        measured = f" (velocity drift {drift:+.3g} per s)" if drift is not None else ""
        return "not_steady", (f"the steady test did not hold within flow_time = {rc.flow_time:g} s"
                              f"{measured}"), None, trends

    def _sample(self, steps: int) -> int:
        from dem.particles.writer import ParticleWriter  # h5py only where files are written
        s = self.scene
        with_stress = s.sampling.stress
        if with_stress:
            self.cmd(f"fix storestress all ave/atom 1 1 {self.sample_every} c_pairstress[*]\n")
        # Frames on multiples of sample_every (fix ave/atom produces its values there).
        end = -(-(self.step + steps) // self.sample_every) * self.sample_every
        steps = end - self.step
        g = self.gather()
        writer = None
        if self.rank == 0:
            writer = ParticleWriter(self.out / "particles.h5", ids=g["id"], radius=g["radius"],
                                    types=g["type"], scene_json=s.to_json(),
                                    lammps_version=self.version, with_stress=with_stress,
                                    box=self._box(), periodic=self.lmp.extract_box()[5])
        frames, first = 0, True
        self.forces_recorder = None
        try:
            while self.step < end:
                target = min(end, (self.step // self.sample_every + 1) * self.sample_every)
                self.advance(target - self.step, first)
                first = False
                g = self.gather()
                stress = self._stress(g) if with_stress else None
                self._record_forces(g)
                if writer is not None:  # the box top is shrink-wrapped (boundary fm): one per frame
                    writer.append(self._now(), self.step, g["x"], g["v"], stress, box=self._box())
                frames += 1
                self._progress(self.step - (end - steps), steps, g)
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
        if writer is not None:
            writer.close()
        if with_stress:
            self.cmd("unfix storestress\n")
        return frames

    def _box(self) -> np.ndarray:
        """The simulation box as (3, 2) lower/upper bounds, m."""
        lo, hi = self.lmp.extract_box()[:2]
        return np.column_stack([lo, hi])

    def _stress(self, g) -> np.ndarray:
        """Contact stress x volume per grain (see dem.simulation.contact_stress)."""
        n = len(g["id"])
        pair = np.ctypeslib.as_array(self.lmp.gather("f_storestress", 1, 6)).reshape(n, 6)
        walls = [np.ctypeslib.as_array(self.lmp.gather(f"f_{fix_id}", 1, 8)).reshape(n, 8)
                 for fix_id in inputs.wall_fix_ids(self.scene)]
        return contact_stress.total(pair, walls, g["x"], self.scene.width_m, self.scene.length_m)

    # -- checks, progress, restarts ----------------------------------------------------
    @property
    def _n_free(self) -> int:
        return self._free_count

    def _check(self, done: int, total: int):
        """Kinetic energy (J) and mean downstream velocity (m/s) of the free grains; overlap and
        speed checks. Returns (ke, v, problem) with problem = (verdict, reason) or None."""
        g = self.gather()
        free = g["type"] == 1
        self._free_count = int(free.sum())
        v = g["v"][free]
        m = g["mass"][free]
        ke = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
        vflow = float(np.sum(m * v[:, 1]) / max(np.sum(m), 1e-300))
        sc = self.scene
        self._wall_ratio = (wall_centre_ratio(g["x"][free, 0], v[:, 1], m, sc.width_m, sc.d)
                            if sc.walls.side_walls else None)
        self._progress(done, total, g, ke=ke, vflow=vflow)
        s = self.scene
        problem = None
        ov = max_overlap(g["x"], g["radius"], free, s) / s.d
        if ov > s.run.max_overlap:
            problem = ("too_soft", f"overlap reached {ov:.3f} d (limit {s.run.max_overlap:g} d): "
                       "raise youngs_modulus or lower the fill height")
        else:
            # The timestep was chosen for impacts at impact_speed; a flow whose grains
            # collide much faster needs a smaller one.
            rel = 2.0 * float(np.max(np.linalg.norm(v - v.mean(axis=0), axis=1))) if len(v) else 0.0
            safe = 0.1 * contact.hertz_contact_time(s.particles, rel)
            if rel > s.impact_speed and self.dt > safe:
                problem = ("timestep_unsafe", f"grains collide at {rel:.3g} m/s, faster than the "
                           f"{s.impact_speed:.3g} m/s the timestep {self.dt:.3g} s was chosen for; "
                           "set run.impact_speed or lower the slope")
        return ke, vflow, problem

    def _record_forces(self, g) -> None:
        """Boundary forces on the free grains in this frame (every rank joins the gathers)."""
        n = len(g["id"])
        f = np.ctypeslib.as_array(self.lmp.gather_atoms("f", 1, 3)).reshape(n, 3).copy()
        fixes = {fix_id: np.ctypeslib.as_array(self.lmp.gather(f"f_{fix_id}", 1, 8)).reshape(n, 8).copy()
                 for fix_id in inputs.wall_fix_ids(self.scene)}
        free = g["type"] == 1
        if self.forces_recorder is None:
            s = self.scene
            slope = math.radians(s.channel.slope)
            mass = float(np.sum(g["mass"][free]))
            weight = mass * GRAVITY * np.array([0.0, math.sin(slope), -math.cos(slope)])
            self.forces_recorder = force_balance.ForceRecorder(weight)
        momentum = float(np.sum(g["mass"][free] * g["v"][free, 1]))
        self.forces_recorder.add(self._now(), f, g["type"], fixes, momentum)

    def _judge_balance(self, verdict: str, reason: str) -> tuple[str, str]:
        """The force balance of the sample; a steady verdict whose residual is off by more than
        3 standard errors becomes not_steady."""
        if self.forces_recorder is None:
            return verdict, reason
        self.forces = self.forces_recorder.summary()
        res = self.forces.get("residual")
        if verdict == "steady" and res and not self.forces["balanced"]:
            return "not_steady", (f"the steady test held, but the force balance does not: weight minus "
                                  f"boundary shear is {res['value']:+.3g} +- {res['stderr']:.2g} of the "
                                  f"downslope weight (more than {force_balance.RESIDUAL_SIGMAS:g} standard "
                                  "errors): the flow still accelerates or decelerates")
        return verdict, reason

    def _progress(self, done: int, total: int, g, ke: float | None = None, vflow: float | None = None):
        if not self.progress or self.rank != 0:
            return
        now = time.perf_counter()
        last = getattr(self, "_last_progress", None)
        rate = 0.0
        if last is not None and now > last[0] and self.step > last[1]:
            rate = (self.step - last[1]) / (now - last[0])
        self._last_progress = (now, self.step)
        eta = f"{(total - done) / rate:6.0f} s" if rate > 0 else "     ? s"
        extra = ""
        if ke is not None:
            extra = f"  KE {ke:.3e} J  v_flow {vflow:+.4f} m/s"
        bound = " (at most)" if self.phase in ("settle", "flow") else ""
        self._say(f"[{self.phase:6s}] t {self._now():8.4f} s  step {self.step:9d}  {rate:8.0f} steps/s"
                  f"{extra}  ETA {eta}{bound}")

    def _say(self, text: str) -> None:
        if self.progress and self.rank == 0:
            print(text, flush=True)

    def _write_restart(self, restart_dir: Path, next_phase: str, tilt: float, flow: dict | None = None) -> None:
        """Restart file plus state.json, both written to temporary names and renamed. A restart
        within the flow phase also records ``flow``: the flow steps done and the steady test's
        history."""
        if self.rank == 0:
            restart_dir.mkdir(parents=True, exist_ok=True)
        name = restart_dir / f"{next_phase}.restart"
        tmp = temporary_path(name)
        # Every MPI rank takes part in LAMMPS's write_restart, but only rank 0 may rename,
        # so this cannot be one granflow_io.atomic_path block run on all ranks.
        self.cmd(f"write_restart {tmp}\n")
        if self.rank == 0:
            os.replace(tmp, name)
            state = {"file": str(name), "next": next_phase, "tilt": tilt, "step": self.step,
                     "scene_id": self.scene.id, "phases": self.phases}
            if flow is not None:
                state["flow"] = flow
            if self.continued_from:
                state["continued_from"] = self.continued_from     # kept by every later restart
            write_text(restart_dir / "state.json", json.dumps(state, indent=2))

    def _load_state(self, restart_dir: Path):
        path = restart_dir / "state.json"
        if not path.exists():
            return None
        state = json.loads(path.read_text())
        if state.get("scene_id") != self.scene.id:
            raise ValueError(f"{path} belongs to scene {state.get('scene_id')}, not {self.scene.id}:"
                             " use another --out folder")
        # the restart beside state.json: a run folder moved or restored elsewhere (a checkpoint
        # carried to a new machine) has it there, not at the absolute path the run recorded
        here = restart_dir / Path(state["file"]).name
        if here.exists():
            state["file"] = str(here)
        return state


def _worker_main(argv: list[str] | None = None) -> int:
    """Entry of ``python -m dem.simulation.run`` (one MPI rank)."""
    ap = argparse.ArgumentParser(prog="python -m dem.simulation.run")
    ap.add_argument("scene")
    ap.add_argument("--out", required=True)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args(argv)
    text = Path(args.scene).read_text()
    scene = Scene.from_json(text) if args.scene.endswith(".json") else Scene.from_toml(args.scene)
    stop_on_signals()    # kill -TERM of a rank: it says so, and the job resumes (not a failure)
    try:
        preflight.check(scene)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        _Runner(scene, Path(args.out), not args.quiet, args.resume).run()
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"granflow-worker: {str(exc).strip().splitlines()[0]}", file=sys.stderr, flush=True)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main())
