"""Render a Scene into LAMMPS input text from the fragments in ``lammps_inputs/``.

Pure text work: no LAMMPS import, no files written. A scene includes only the
fragments it needs (no weir commands without a weir, no side-wall fix when the
width is periodic, no stress compute unless sampling asks for it).

The input is a ``Deck``: setup text (``init``, ``geometry``, ``physics``) and
the phases settle, tilt, flow, sample. ``Deck.text()`` joins them with fixed
``run`` lengths into an input for a stock ``lmp`` (the steady-state test is then
replaced by the longest flow time, and sampling by a text dump);
``dem.simulation.run`` issues the same setup and phase commands and decides the run
lengths itself.

Fragments are ``string.Template`` texts with ``@{name}`` placeholders (``$`` is
LAMMPS's own variable syntax). A line ``#--- run ---`` splits a phase fragment
into the commands before and after its run.
"""
from __future__ import annotations

import math
import string
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from dem.simulation import contact
from dem.simulation.scene import GRAVITY, Scene

FRAGMENT_DIR = Path(__file__).resolve().parents[2] / "lammps_inputs"
RUN_MARK = "#--- run ---"
PHASES = ("settle", "tilt", "launch", "flow", "sample")   # launch only with run.start_slope


class _Fragment(string.Template):
    delimiter = "@"


@lru_cache(maxsize=None)
def _template(name: str) -> _Fragment:
    return _Fragment((FRAGMENT_DIR / f"{name}.lmp").read_text())


def fragment(fragment_name: str, /, **values) -> str:
    """One fragment with its placeholders filled; a missing value is a KeyError (a bug here)."""
    return _template(fragment_name).substitute({k: _fmt(v) for k, v in values.items()})


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def _split(text: str) -> tuple[str, str]:
    before, _, after = text.partition(RUN_MARK + "\n")
    if RUN_MARK not in text:
        return text, ""
    return before, after


@dataclass(frozen=True)
class Phase:
    """One stage of a run: commands before and after its runs, and its longest length."""

    name: str
    steps: int
    before: str
    after: str
    stock_before: str = ""   # only in the stand-alone input (halt test, text dump)
    stock_after: str = ""


@dataclass(frozen=True)
class Deck:
    init: str
    geometry: str
    physics: str
    phases: tuple[Phase, ...]
    timestep: float

    def setup(self) -> str:
        return self.init + self.geometry + self.physics

    def phase(self, name: str) -> Phase:
        return next(p for p in self.phases if p.name == name)

    @property
    def names(self) -> tuple[str, ...]:
        """The phases this scene runs, in order."""
        return tuple(p.name for p in self.phases)

    def text(self) -> str:
        """The complete stand-alone input."""
        head, _, rest = self.setup().partition("\n")   # the note goes right under the title line
        return "".join([head + "\n", self.run_length_note(), rest, *self._phase_texts(self.phases)])

    def resumed_text(self, restart_file: str, next_phase: str) -> str:
        """A stand-alone input that continues a granflow restart: ``read_restart`` in place of
        the box and grains, then the phases from ``next_phase`` on (build the deck with the
        restart's tilt and ``include_geometry=False``)."""
        names = self.names
        if next_phase not in names:
            raise ValueError(f"next phase {next_phase!r} is not one of this scene's phases {names}")
        head, _, rest = self.init.partition("\n")
        todo = self.phases[names.index(next_phase):]
        return "".join([head + "\n", self.run_length_note(todo), rest, f"read_restart    {restart_file}\n",
                        self.physics, *self._phase_texts(todo)])

    @staticmethod
    def _phase_texts(phases) -> list[str]:
        parts = []
        for p in phases:
            parts.append(f"\n# ---- phase: {p.name} ----\n")
            parts.append(p.before + p.stock_before)
            if p.steps > 0:
                parts.append(f"run             {p.steps}\n")
            parts.append(p.stock_after + p.after)
        return parts


    def run_length_note(self, phases=None) -> str:
        """Comment block: the stand-alone input has no steady-state test, so it runs every phase
        (of ``phases``, default all) to its full length; says how long that is."""
        phases = self.phases if phases is None else phases
        lines = "".join(f"#   {p.name:<8} {p.steps:>12,d} steps  {p.steps * self.timestep:9.4g} s\n"
                        for p in phases if p.steps > 0)
        total = sum(p.steps for p in phases)
        return ("# No steady-state test here: unlike `granflow dem run`, which ends the flow phase when\n"
                "# the steady test holds and samples only after it, this input runs every phase to its\n"
                "# full length (settling may also end early on its energy criterion):\n" + lines
                + f"#   total    {total:>12,d} steps  {total * self.timestep:9.4g} s simulated at dt = "
                  f"{self.timestep:.4g} s\n")


def tilt_after(scene: Scene, phase: str) -> float:
    """Gravity's tilt (radians) at the end of ``phase``: what a restart written then resumes with."""
    if phase == "settle":
        return 0.0
    if phase == "tilt" and scene.run.start_slope > 0:
        return math.radians(scene.run.start_slope)
    return math.radians(scene.channel.slope)


def steps_for(seconds: float, dt: float) -> int:
    return int(math.ceil(seconds / dt - 1e-9)) if seconds > 0 else 0


def wall_contacts_needed(scene: Scene) -> bool:
    """Always: the wall fixes' contact forces feed the force balance of every run
    (dem/simulation/force_balance.py) and, with stress sampling, the wall stress."""
    return True


def wall_fix_ids(scene: Scene) -> list[str]:
    """The wall fixes a scene defines, in order (their contact arrays feed the wall stress)."""
    ids = ["basewall"]
    if scene.walls.side_walls:
        ids.append("sidewalls")
    if scene.weir_span is not None:
        ids.append("weir")
    return ids


def build_deck(scene: Scene, *, tilt: float = 0.0, include_geometry: bool = True) -> Deck:
    """The scene's input as a Deck. ``tilt`` (radians) starts gravity tilted (for restarts);
    ``include_geometry=False`` leaves out box and grain creation (a restart brings them)."""
    p, ch, rc = scene.particles, scene.channel, scene.run
    d = p.diameter
    dt = contact.timestep(scene)
    width, length = scene.width_m, scene.length_m

    init = fragment("init", name=scene.name, scene_id=scene.id,
                    xboundary="f" if scene.walls.side_walls else "p")

    geometry = ""
    if include_geometry:
        geometry += fragment("box", width=width, length=length, ztop=scene.insert_top + p.max_diameter)
        if ch.base == "rough":
            nx, ny = max(1, round(ch.width)), max(1, round(ch.length))
            geometry += fragment("base_rough", d=d, ax=ch.width / nx, ay=ch.length / ny,
                                 width=width, length=length, density=p.density,
                                 jitter_xy=0.15 * d, jitter_z=0.2 * d, seed_base=rc.seed + 101)
        lat = scene.insert_lattice
        z0 = scene.insert_bottom
        geometry += fragment("insert", insert_density=rc.insert_density, nx=lat.nx, ny=lat.ny,
                             nz=lat.nz, ax=lat.ax, ay=lat.ay, az=lat.az, excess=lat.excess,
                             origin_z=(z0 / lat.az) % 1.0, width=width, length=length, z0=z0,
                             z1=z0 + lat.nz * lat.az)
        if lat.excess > 0:
            geometry += fragment("insert_excess", excess=lat.excess, seed_delete=rc.seed + 404)
        if lat.jitter > 0:
            geometry += fragment("insert_jitter", jitter=lat.jitter, seed_insert=rc.seed + 202)
        if p.diameter_spread > 0:
            geometry += fragment("sizes_spread", d=d, spread=p.diameter_spread,
                                 half_spread=0.5 * p.diameter_spread, seed_size=rc.seed + 303,
                                 density=p.density)
        else:
            geometry += fragment("sizes_mono", d=d, density=p.density)
        if scene.weir_span is not None:
            y0, y1 = scene.weir_span
            geometry += fragment("weir_cut", y0_cut=y0 - 0.6 * d, y1_cut=y1 + 0.6 * d,
                                 h_cut=(ch.weir_height + 0.6) * d)

    pair = contact.particle_coefficients(p)
    wall = contact.wall_equivalent(p, scene.walls)
    contacts = " contacts" if wall_contacts_needed(scene) else ""
    t_contact = min(contact.hertz_contact_time(p, scene.impact_speed),
                    contact.hertz_contact_time(p, scene.impact_speed, wall=scene.walls))
    physics = fragment("neighbor", skin=0.3 * p.max_diameter)
    physics += fragment("contact", E_pair=p.youngs_modulus, e_pair=p.restitution,
                       nu_pair=p.poisson_ratio, mu_pair=p.friction, pair_args=pair.lammps_args(),
                       dt_fraction=dt / t_contact, t_contact=t_contact,
                       impact_speed=scene.impact_speed, dt=dt)
    physics += fragment("base_wall", wall_args=wall.lammps_args(), contacts=contacts)
    if scene.walls.side_walls:
        physics += fragment("side_walls", wall_args=wall.lammps_args(), width=width,
                            contacts=contacts)
    if scene.weir_span is not None:
        y0, y1 = scene.weir_span
        # The block reaches a diameter past both sides of the box: its end faces then never
        # touch a grain (a grain touching more than three faces of a block is a LAMMPS error),
        # and with a periodic width the unwrapped region still covers every grain.
        x0, x1 = -d, width + d
        physics += fragment("weir_wall", x0=x0, x1=x1, y0=y0, y1=y1, h=ch.weir_height * d,
                            wall_args=wall.lammps_args(), contacts=contacts)
    physics += fragment("gravity", tilt=tilt, g=GRAVITY)
    check_every = max(1, steps_for(rc.check_interval, dt))
    physics += fragment("monitor", thermo_every=check_every)
    if scene.sampling.stress:
        physics += fragment("stress")

    slope = math.radians(ch.slope)
    ke_limit = rc.settle_energy * p.mass * GRAVITY * d
    settle_halt = _split(fragment("settle_halt", check_every=check_every, ke_limit=ke_limit))
    settle_after = fragment("bed_freeze", z_bed=ch.bed_thickness * d) if ch.base == "bed" else ""
    if scene.column_span is not None:
        y0, y1, z_cut = scene.column_span
        settle_after += fragment("column_cut", y0=y0, y1=y1, z_cut=z_cut)
    phases = [Phase("settle", steps_for(rc.settle_time, dt), fragment("settle"), settle_after,
                    stock_before=settle_halt[0],
                    stock_after=settle_halt[1] + _split(fragment("restart", restart_file="settle.restart"))[1])]
    # Tilt to the slope, or first to the start slope, from which the launch phase lowers it.
    first_deg = rc.start_slope if rc.start_slope > 0 else ch.slope
    tilt_before, tilt_after = _split(fragment("tilt", slope=math.radians(first_deg),
                                              slope_deg=first_deg, tilt_time=rc.tilt_time))
    phases.append(Phase("tilt", steps_for(rc.tilt_time, dt), tilt_before, tilt_after))
    if rc.start_slope > 0:
        phases.append(Phase("launch", steps_for(rc.start_time, dt), "",
                            fragment("launch", start_deg=rc.start_slope, start_time=rc.start_time,
                                     slope=slope, slope_deg=ch.slope)))
    phases.append(Phase("flow", steps_for(rc.flow_time, dt), fragment("flow", flow_time=rc.flow_time), "",
                        stock_after=_split(fragment("restart", restart_file="flow.restart"))[1]))
    sample_every = max(1, steps_for(scene.sampling.interval, dt))
    dump_before, dump_after = _split(fragment("sample_dump", sample_every=sample_every,
                                              stress_columns=_stress_columns(scene)))
    phases.append(Phase("sample", steps_for(rc.sample_time, dt), "", "", stock_before=dump_before,
                        stock_after=dump_after + _split(fragment("restart", restart_file="final.restart"))[1]))
    return Deck(init, geometry, physics, tuple(phases), dt)


def _stress_columns(scene: Scene) -> str:
    if not scene.sampling.stress:
        return ""
    cols = " c_pairstress[*]"
    for fix_id in wall_fix_ids(scene):
        cols += f" f_{fix_id}[*]"
    return cols


def render(scene: Scene) -> str:
    """The complete LAMMPS input for a stock ``lmp``: ``lmp -in scene.lmp``."""
    return build_deck(scene).text()


def render_resumed(scene: Scene, state: dict) -> str:
    """The stock ``lmp`` input that continues the restart a granflow run's ``restart/state.json``
    (``state``, as read) names: its restart file, tilt and next phase."""
    if state.get("scene_id") != scene.id:
        raise ValueError(f"state.json belongs to scene {state.get('scene_id')}, not {scene.id}")
    deck = build_deck(scene, tilt=state["tilt"], include_geometry=False)
    return deck.resumed_text(state["file"], state["next"])
