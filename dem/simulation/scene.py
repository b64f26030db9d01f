"""Scene: everything that defines one DEM channel-flow run, validated on construction.

A scene is read from TOML (layout in ``docs/contracts.md``), frozen, and hashed:
the hash of its canonical JSON is the job id, so two runs of the same scene share
an id and a changed parameter gives a new one.

Lengths of the channel are given in particle diameters (as the thesis quotes its
channel), material properties in SI units. Times of the run control are in
seconds of simulated time.

Example
-------
>>> scene = Scene.from_dict({"name": "demo"})
>>> scene.channel.slope
24.0
>>> len(scene.id)
12
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

GRAVITY = 9.81  # m/s^2, used for every scene
BASES = ("flat", "rough", "bed")
# Loose random packing of settled, frictional spheres: sets how many grains a
# requested fill height needs. The settled depth comes out within a few percent.
SETTLED_PACKING = 0.58
# Upper limit of run.insert_density; the lattice also keeps its spacing above the largest
# diameter (INSERT_CLEARANCE), which caps the density for wide size distributions.
MAX_INSERT_DENSITY = 0.7
INSERT_CLEARANCE = 1.02


class SceneError(ValueError):
    """A scene field outside its allowed range; the message names field, value, range."""


def _check(ok: bool, name: str, value: Any, allowed: str) -> None:
    if not ok:
        raise SceneError(f"{name} = {value!r} is not allowed: expected {allowed}")


@dataclass(frozen=True)
class Particles:
    diameter: float = 0.75e-3          # m, mean diameter
    diameter_spread: float = 0.0       # relative width of a uniform size distribution
    density: float = 1035.0            # kg/m^3
    youngs_modulus: float = 5.0e6      # Pa (softened: see docs/dem-runs.md)
    poisson_ratio: float = 0.35
    restitution: float = 0.87
    friction: float = 0.35

    def __post_init__(self) -> None:
        _check(1e-6 <= self.diameter <= 1.0, "particles.diameter", self.diameter, "1e-6 to 1 m")
        _check(0.0 <= self.diameter_spread < 1.0, "particles.diameter_spread",
               self.diameter_spread, "0 <= spread < 1")
        _check(self.density > 0, "particles.density", self.density, "> 0 kg/m^3")
        _material_checks("particles", self.youngs_modulus, self.poisson_ratio,
                         self.restitution, self.friction)

    @property
    def max_diameter(self) -> float:
        return self.diameter * (1.0 + 0.5 * self.diameter_spread)

    @property
    def min_diameter(self) -> float:
        return self.diameter * (1.0 - 0.5 * self.diameter_spread)

    @property
    def mean_volume(self) -> float:
        """Mean sphere volume (m^3) of the uniform diameter distribution: E[d^3] = d^3 (1 + s^2/4)."""
        return math.pi / 6.0 * self.diameter ** 3 * (1.0 + self.diameter_spread ** 2 / 4.0)

    @property
    def mass(self) -> float:
        """Mass (kg) of a grain of the mean diameter."""
        return self.density * math.pi / 6.0 * self.diameter ** 3


@dataclass(frozen=True)
class Walls:
    side_walls: bool = True            # False: periodic across the width as well
    restitution: float = 0.92
    friction: float = 0.3
    youngs_modulus: float = 5.0e6
    poisson_ratio: float = 0.35

    def __post_init__(self) -> None:
        _check(isinstance(self.side_walls, bool), "walls.side_walls", self.side_walls, "true or false")
        _material_checks("walls", self.youngs_modulus, self.poisson_ratio,
                         self.restitution, self.friction)


def _material_checks(prefix: str, young: float, poisson: float, restitution: float,
                     friction: float) -> None:
    _check(young > 0, f"{prefix}.youngs_modulus", young, "> 0 Pa")
    _check(-1.0 < poisson < 0.5, f"{prefix}.poisson_ratio", poisson, "-1 < nu < 0.5")
    _check(0.0 < restitution <= 1.0, f"{prefix}.restitution", restitution, "0 < e <= 1")
    _check(friction >= 0.0, f"{prefix}.friction", friction, ">= 0")


@dataclass(frozen=True)
class Channel:
    width: float = 20.0                # d, across the flow (x)
    length: float = 20.0               # d, periodic along the flow (y)
    fill_height: float = 18.0          # d, settled depth of the free grains
    slope: float = 24.0                # degrees
    base: str = "rough"                # flat | rough | bed
    weir_height: float = 0.0           # d; 0 = no weir
    weir_thickness: float = 2.0        # d, along the flow
    bed_thickness: float = 3.0         # d, frozen layer for base = "bed"
    box_height: float = 0.0            # d, insertion box top; 0 = from the insertion density
    # A granular collapse (a dam break over an erodible bed): after settling, the layer is cut at
    # once to column_bed outside a column column_length long centred along the channel (the
    # gate's instant removal); the periodic length then holds one column spreading both ways,
    # by symmetry a column of half that length against a smooth end wall. 0 = no column.
    column_length: float = 0.0         # d along the flow
    column_bed: float = 0.0            # d, the settled depth left outside the column (the erodible bed)

    def __post_init__(self) -> None:
        _check(self.width >= 3.0, "channel.width", self.width, ">= 3 diameters")
        _check(self.length >= 4.0, "channel.length", self.length, ">= 4 diameters")
        _check(self.fill_height >= 1.0, "channel.fill_height", self.fill_height, ">= 1 diameter")
        _check(0.0 <= self.slope < 90.0, "channel.slope", self.slope, "0 <= slope < 90 degrees")
        _check(self.base in BASES, "channel.base", self.base, "one of " + ", ".join(BASES))
        _check(0.0 <= self.weir_height < self.fill_height, "channel.weir_height",
               self.weir_height, f"0 <= weir_height < fill_height ({self.fill_height:g})")
        _check(0.5 <= self.weir_thickness <= self.length / 2, "channel.weir_thickness",
               self.weir_thickness, f"0.5 to length/2 ({self.length / 2:g}) diameters")
        _check(1.0 <= self.bed_thickness <= 20.0, "channel.bed_thickness", self.bed_thickness,
               "1 to 20 diameters")
        _check(self.box_height >= 0.0, "channel.box_height", self.box_height, ">= 0 (0 = automatic)")
        _check(self.column_length == 0.0 or 2.0 <= self.column_length <= self.length / 2,
               "channel.column_length", self.column_length,
               f"0 (no column) or 2 to length/2 ({self.length / 2:g}) diameters, leaving room to spread")
        _check(0.0 <= self.column_bed <= self.fill_height - 2.0, "channel.column_bed", self.column_bed,
               f"0 to fill_height - 2 ({self.fill_height - 2.0:g}) diameters, below the column's top")
        _check(self.column_bed == 0.0 or self.column_length > 0.0, "channel.column_bed", self.column_bed,
               "0 without a column (channel.column_length = 0)")
        _check(self.column_length == 0.0 or self.weir_height == 0.0, "channel.column_length",
               self.column_length, "0 with a weir (a collapse and a weir in one channel are not supported)")


@dataclass(frozen=True)
class RunControl:
    seed: int = 1
    timestep_fraction: float = 0.02    # dt / Hertz contact time; 1/50 as in model-notes
    timestep: float = 0.0              # s; 0 = from timestep_fraction
    impact_speed: float = 0.0          # m/s for the contact time; 0 = free fall from the box top
    insert_density: float = 0.25       # grains per d^3 at insertion
    settle_time: float = 0.5           # s, longest settling; ends early when the pile is quiet
    settle_energy: float = 1e-4        # settled when KE per grain < this * m g d
    tilt_time: float = 0.05            # s, gravity turned linearly from normal to the slope
    flow_time: float = 3.0             # s, longest wait for the steady state
    sample_time: float = 0.5           # s, sampling after the steady state
    check_interval: float = 0.01       # s, between progress lines and steady-state checks
    steady_window: float = 0.3         # s, window of the trend test
    steady_tolerance: float = 0.05     # largest credible relative change still to come
    steady_windows: int = 3            # consecutive windows that must agree
    steady_time_constant: float = 8.0  # s, longest relaxation the steady test rules out
    arrest_speed: float = 0.01         # mean flow speed / sqrt(g d) below which the pile arrested
    max_overlap: float = 0.1           # largest overlap / d (any contact, any time) before "too soft"
    restart_interval: float = 0.25     # s between restart files
    max_steps: int = 50_000_000        # refuse scenes that would need more steps than this
    sample_unsteady: bool = False      # sample even when the steady test failed (run.json says so)
    # Start from a flowing state (docs/dem-runs.md, "Start protocol"): tilt to start_slope,
    # flow there for start_time, then lower the slope to channel.slope. 0 = start from rest.
    start_slope: float = 0.0           # deg, steeper than channel.slope; 0 = off
    start_time: float = 0.0            # s at start_slope

    def __post_init__(self) -> None:
        _check(isinstance(self.seed, int) and 1 <= self.seed < 2 ** 31, "run.seed", self.seed,
               "an integer 1 to 2^31-1")
        _check(0.0 < self.timestep_fraction <= 0.1, "run.timestep_fraction",
               self.timestep_fraction, "0 < fraction <= 0.1 of the Hertz contact time (stability)")
        _check(self.timestep >= 0.0, "run.timestep", self.timestep, ">= 0 s (0 = automatic)")
        _check(self.impact_speed >= 0.0, "run.impact_speed", self.impact_speed, ">= 0 m/s")
        _check(0.01 <= self.insert_density <= MAX_INSERT_DENSITY, "run.insert_density",
               self.insert_density, f"0.01 to {MAX_INSERT_DENSITY} grains per d^3")
        for name in ("settle_time", "tilt_time", "flow_time", "sample_time"):
            _check(getattr(self, name) >= 0.0, f"run.{name}", getattr(self, name), ">= 0 s")
        _check(self.check_interval > 0.0, "run.check_interval", self.check_interval, "> 0 s")
        _check(self.steady_window >= 5 * self.check_interval, "run.steady_window",
               self.steady_window, f">= 5 check intervals ({5 * self.check_interval:g} s)")
        _check(0.0 < self.steady_tolerance < 1.0, "run.steady_tolerance", self.steady_tolerance,
               "0 < tolerance < 1")
        _check(isinstance(self.steady_windows, int) and 2 <= self.steady_windows <= 100,
               "run.steady_windows", self.steady_windows, "an integer 2 to 100")
        _check(self.steady_time_constant >= self.steady_window, "run.steady_time_constant",
               self.steady_time_constant, f">= run.steady_window ({self.steady_window:g} s)")
        _check(self.settle_energy > 0.0, "run.settle_energy", self.settle_energy, "> 0")
        _check(self.arrest_speed > 0.0, "run.arrest_speed", self.arrest_speed, "> 0")
        _check(0.0 < self.max_overlap < 0.5, "run.max_overlap", self.max_overlap, "0 < overlap/d < 0.5")
        _check(self.restart_interval > 0.0, "run.restart_interval", self.restart_interval, "> 0 s")
        _check(isinstance(self.max_steps, int) and self.max_steps > 0, "run.max_steps",
               self.max_steps, "a positive integer")
        _check(isinstance(self.sample_unsteady, bool), "run.sample_unsteady", self.sample_unsteady,
               "true or false")
        _check(0.0 <= self.start_slope < 90.0, "run.start_slope", self.start_slope,
               "0 (start from rest) or a slope in degrees below 90")
        _check(self.start_time >= 0.0, "run.start_time", self.start_time, ">= 0 s")
        _check((self.start_slope > 0) == (self.start_time > 0), "run.start_time", self.start_time,
               "> 0 s together with run.start_slope > 0, and 0 without it")


@dataclass(frozen=True)
class Sampling:
    interval: float = 0.005            # s between stored frames
    stress: bool = False               # store per-atom contact stress (T, N, 6)

    def __post_init__(self) -> None:
        _check(self.interval > 0.0, "sampling.interval", self.interval, "> 0 s")
        _check(isinstance(self.stress, bool), "sampling.stress", self.stress, "true or false")


_OFF_BY_DEFAULT = {"run": ("start_slope", "start_time"),
                   "channel": ("column_length", "column_bed")}   # see Scene.to_dict
_SECTIONS = {"particles": Particles, "walls": Walls, "channel": Channel,
             "run": RunControl, "sampling": Sampling}
_DEFAULTS = {key: dataclasses.asdict(klass()) for key, klass in _SECTIONS.items()}


@dataclass(frozen=True)
class Scene:
    """One DEM run. Build with ``Scene.from_toml(path)`` or ``Scene.from_dict(d)``."""

    name: str = "scene"
    particles: Particles = field(default_factory=Particles)
    walls: Walls = field(default_factory=Walls)
    channel: Channel = field(default_factory=Channel)
    run: RunControl = field(default_factory=RunControl)
    sampling: Sampling = field(default_factory=Sampling)

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and self.name.strip() != "", "name", self.name,
               "a non-empty string")
        # Cross-field checks: these need more than one section.
        n_free = self.n_free
        _check(n_free >= 2, "channel.fill_height", self.channel.fill_height,
               "a depth that holds at least 2 grains")
        if self.channel.box_height > 0:
            room = _lattice_capacity(self, self.channel.box_height * self.d - self.base_top,
                                     _min_spacing(self))
            _check(room >= self.n_insert, "channel.box_height", self.channel.box_height,
                   f"a box that holds the {self.n_insert} grains (this one holds {room} without "
                   "overlaps); raise box_height or lower fill_height")
        if self.run.start_slope > 0:
            _check(self.run.start_slope > self.channel.slope, "run.start_slope", self.run.start_slope,
                   f"steeper than channel.slope ({self.channel.slope:g} deg): the flow starts "
                   "there and the slope is then lowered")
        dt = self.run.timestep
        if dt > 0:
            from dem.simulation.contact import hertz_contact_time  # local: contact imports nothing from here
            limit = 0.1 * hertz_contact_time(self.particles, self.impact_speed)
            _check(dt <= limit, "run.timestep", dt,
                   f"<= {limit:.3g} s (0.1 of the Hertz contact time, the stability limit)")

    # -- geometry in SI units -------------------------------------------------
    @property
    def d(self) -> float:
        return self.particles.diameter

    @property
    def width_m(self) -> float:
        return self.channel.width * self.d

    @property
    def length_m(self) -> float:
        return self.channel.length * self.d

    @property
    def base_top(self) -> float:
        """Height (m) above which free grains are inserted: the frozen layer's top."""
        if self.channel.base == "rough":
            return 1.2 * self.d
        return 0.0

    @property
    def n_free(self) -> int:
        """Free grains needed for the settled depth ``fill_height``."""
        volume = self.width_m * self.length_m * self.channel.fill_height * self.d
        return int(round(SETTLED_PACKING * volume / self.particles.mean_volume))

    @property
    def n_bed(self) -> int:
        """Grains of the frozen bed (base = "bed"); inserted with the rest and frozen after settling."""
        if self.channel.base != "bed":
            return 0
        volume = self.width_m * self.length_m * self.channel.bed_thickness * self.d
        return int(round(SETTLED_PACKING * volume / self.particles.mean_volume))

    @property
    def n_insert(self) -> int:
        return self.n_free + self.n_bed

    @property
    def insert_lattice(self) -> "InsertLattice":
        """Where the grains start: a jittered lattice above the base (see InsertLattice)."""
        return _insert_lattice(self)

    @property
    def insert_bottom(self) -> float:
        return self.base_top

    @property
    def insert_top(self) -> float:
        lat = self.insert_lattice
        return self.base_top + lat.nz * lat.az

    @property
    def impact_speed(self) -> float:
        """Speed (m/s) used for the contact time: the fall from the top of the box, or given."""
        if self.run.impact_speed > 0:
            return self.run.impact_speed
        return math.sqrt(2.0 * GRAVITY * max(self.insert_top, self.d))

    @property
    def weir_span(self) -> tuple[float, float] | None:
        """(y0, y1) in m of the weir block, or None. Placed one diameter short of the periodic
        boundary so the block never straddles it (regions are not wrapped)."""
        if self.channel.weir_height <= 0:
            return None
        y1 = self.length_m - self.d
        return (y1 - self.channel.weir_thickness * self.d, y1)

    @property
    def column_span(self) -> tuple[float, float, float] | None:
        """(y0, y1, z_cut) in m of a collapse's column: the grains above z_cut outside [y0, y1]
        are removed after settling (centres; z_cut = the base top + column_bed). None without one."""
        ch = self.channel
        if ch.column_length <= 0:
            return None
        mid = 0.5 * self.length_m
        half = 0.5 * ch.column_length * self.d
        return (mid - half, mid + half, self.base_top + ch.column_bed * self.d)

    # -- serialisation ----------------------------------------------------------
    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        # Options added after campaigns were run are left out while they are off, so a scene
        # that does not use them keeps its id (and its finished jobs) across versions.
        for section, names in _OFF_BY_DEFAULT.items():
            for name in names:
                if data[section][name] == _DEFAULTS[section][name]:
                    del data[section][name]
        return data

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def id(self) -> str:
        """Job id: the first 12 hex digits of the SHA-256 of the canonical JSON.

        The name is part of the hash only as a label would be: renaming a scene
        changes its id, which keeps two differently named jobs apart on disk.
        """
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:12]

    @classmethod
    def from_dict(cls, data: dict) -> "Scene":
        data = dict(data)
        unknown = set(data) - set(_SECTIONS) - {"name"}
        if unknown:
            raise SceneError(f"unknown scene section(s) {sorted(unknown)}: expected name and "
                             + ", ".join(_SECTIONS))
        kwargs: dict[str, Any] = {}
        if "name" in data:
            kwargs["name"] = data["name"]
        for key, klass in _SECTIONS.items():
            section = data.get(key, {})
            if isinstance(section, klass):
                kwargs[key] = section
                continue
            if not isinstance(section, dict):
                raise SceneError(f"[{key}] must be a table, got {section!r}")
            allowed = {f.name: f for f in fields(klass)}
            extra = set(section) - set(allowed)
            if extra:
                raise SceneError(f"unknown field(s) {sorted(extra)} in [{key}]: expected one of "
                                 + ", ".join(allowed))
            kwargs[key] = klass(**{k: _coerce(key, k, v, allowed[k]) for k, v in section.items()})
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Scene":
        path = Path(path)
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data)

    @classmethod
    def from_json(cls, text: str) -> "Scene":
        return cls.from_dict(json.loads(text))

    def to_toml(self) -> str:
        lines = [f"name = {json.dumps(self.name)}"]
        for key in _SECTIONS:
            lines.append(f"\n[{key}]")
            for name, value in dataclasses.asdict(getattr(self, key)).items():
                lines.append(f"{name} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"


def _coerce(section: str, name: str, value: Any, spec: dataclasses.Field) -> Any:
    """Accept ints for floats (TOML writes 20 for 20.0); reject everything else of the wrong type."""
    kind = type(spec.default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise SceneError(f"{section}.{name} = {value!r} is not allowed: expected a {kind.__name__}")
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


@dataclass(frozen=True)
class InsertLattice:
    """Starting positions: nx x ny x nz lattice points with spacings (ax, ay, az) in m, the
    first at half a spacing from x = 0, y = 0 and the base top; surplus points (``excess``)
    are deleted at random and the rest jittered by up to ``jitter`` m on each axis.

    Why a lattice: random insertion with an overlap test is O(N^2) in LAMMPS (minutes for
    the 100,000 grains of the full channel) and a lattice cannot overlap by construction.
    The spacings fit the width and the periodic length exactly, so no gap opens at a wall
    or at the periodic boundary, and the jitter (0.4 of the clearance) keeps every pair
    and every grain-wall distance above contact.
    """

    nx: int
    ny: int
    nz: int
    ax: float
    ay: float
    az: float
    jitter: float
    excess: int


def _min_spacing(scene: "Scene") -> float:
    return INSERT_CLEARANCE * scene.particles.max_diameter


def _fit(extent: float, spacing: float) -> tuple[int, float]:
    n = max(1, int(math.floor(extent / spacing + 1e-9)))
    return n, extent / n


def _lattice_capacity(scene: "Scene", height: float, spacing: float) -> int:
    nx, _ = _fit(scene.width_m, spacing)
    ny, _ = _fit(scene.length_m, spacing)
    nz = int(math.floor(height / spacing + 1e-9))
    if nx * spacing > scene.width_m + 1e-12 or ny * spacing > scene.length_m + 1e-12:
        return 0
    return nx * ny * max(nz, 0)


def _insert_lattice(scene: "Scene") -> InsertLattice:
    d, n = scene.d, scene.n_insert
    if scene.channel.box_height > 0:
        # The widest spacing whose lattice in the given box still holds every grain.
        height = scene.channel.box_height * d - scene.base_top
        lo = _min_spacing(scene)
        hi = max(lo, min(scene.width_m, scene.length_m, height))
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _lattice_capacity(scene, height, mid) >= n else (lo, mid)
        spacing = lo
    else:
        spacing = max(d * scene.run.insert_density ** (-1.0 / 3.0), _min_spacing(scene))
    nx, ax = _fit(scene.width_m, spacing)
    ny, ay = _fit(scene.length_m, spacing)
    az = spacing
    nz = -(-n // (nx * ny))
    clearance = min(ax, ay, az) - scene.particles.max_diameter
    return InsertLattice(nx, ny, nz, ax, ay, az, 0.4 * max(clearance, 0.0), nx * ny * nz - n)
