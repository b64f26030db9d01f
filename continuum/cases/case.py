"""Case: a continuum problem declared as data (TOML or a dict), validated on construction.

    case = Case.from_toml("dam_break.toml")
    solution = solve(case)                  # continuum.core.solver

Every error names the key, the value and what is allowed, in one line, before
any computation starts.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from continuum.errors import CaseError
from continuum.cases.geometry import Profile, cell_geometry
from continuum.cases.initial import INITIAL_KINDS
from continuum.models.geometry import GEOMETRY_SLOTS
from continuum.models.registry import ModelSpec, get_model
from continuum.core.reconstruction import LIMITERS
from continuum.core.riemann import SOLVERS
from continuum.core.scheme import INFLOW, INFLOW_LINEAR, PERIODIC, PRECISIONS, TRANSMISSIVE, WALL

BOUNDARY_KINDS = {"transmissive": TRANSMISSIVE, "wall": WALL, "periodic": PERIODIC, "inflow": INFLOW}

_TOP_KEYS = {"model", "name", "grid", "initial", "numerics", "boundary", "run", "parameters", "closure",
             "geometry"}
_SECTION_KEYS = {
    "grid": {"x_min", "x_max", "cells"},
    "numerics": {"solver", "order", "cfl", "cfl_max", "limiter", "precision"},
    "boundary": {"left", "right"},
    "run": {"t_end", "snapshots", "max_steps"},
}


def _unknown(path: str, key: str, allowed) -> CaseError:
    close = difflib.get_close_matches(key, sorted(allowed), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return CaseError(f"{path}{key} is not a known key{hint}; allowed: {', '.join(sorted(allowed))}")


def _check_keys(table: Mapping, allowed, path: str) -> None:
    for key in table:
        if key not in allowed:
            raise _unknown(path, key, allowed)


def _num(table: Mapping, key: str, path: str, default=None, *, integer=False) -> float:
    if key not in table:
        if default is None:
            raise CaseError(f"{path}{key} is missing")
        return default
    v = table[key]
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or (not integer and not math.isfinite(v)):
        kind = "an integer" if integer else "a finite number"
        raise CaseError(f"{path}{key} = {v!r} must be {kind}")
    return v


@dataclass(frozen=True)
class Grid:
    x_min: float
    x_max: float
    cells: int

    def __post_init__(self):
        if not self.x_max > self.x_min:
            raise CaseError(f"grid.x_max = {self.x_max} must be greater than grid.x_min = {self.x_min}")
        if self.cells < 4:
            raise CaseError(f"grid.cells = {self.cells} is too small; allowed: cells >= 4")

    @property
    def dx(self) -> float:
        return (self.x_max - self.x_min) / self.cells

    @property
    def centres(self) -> np.ndarray:
        return self.x_min + (np.arange(self.cells) + 0.5) * self.dx


@dataclass(frozen=True)
class Numerics:
    solver: str = "hllem"
    order: int = 2
    cfl: float = 0.9
    cfl_max: float = 1.0
    limiter: str = "minmod"
    precision: str = "float64"

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise CaseError(
                f"numerics.solver = {self.solver!r} is not a valid option; choose one of {', '.join(SOLVERS)}"
            )
        if self.order not in (1, 2):
            raise CaseError(f"numerics.order = {self.order!r} is not allowed; choose 1 or 2")
        if not 0.0 < self.cfl <= 1.0:
            raise CaseError(f"numerics.cfl = {self.cfl!r} is outside the allowed range (0, 1]")
        if not self.cfl <= self.cfl_max <= 1.0:
            raise CaseError(f"numerics.cfl_max = {self.cfl_max!r} must lie in [cfl, 1] = [{self.cfl}, 1]")
        if self.limiter not in LIMITERS:
            raise CaseError(
                f"numerics.limiter = {self.limiter!r} is not a valid option; choose one of {', '.join(LIMITERS)}"
            )
        if self.precision not in PRECISIONS:
            raise CaseError(
                f"numerics.precision = {self.precision!r} is not a valid option; choose one of {', '.join(PRECISIONS)}"
            )


@dataclass(frozen=True)
class Sinusoid:
    """mean + amplitude sin(2 pi t / period): a prescribed boundary value of time."""

    mean: float
    amplitude: float = 0.0
    period: float = 1.0

    def __call__(self, t: float) -> float:
        return self.mean + self.amplitude * math.sin(2.0 * math.pi * t / self.period)


@dataclass(frozen=True)
class Boundary:
    kind: str = "transmissive"
    prescribed: Mapping[str, Sinusoid] = field(default_factory=dict)  # for inflow
    # inflow: the outer ghost layers continue the line from the first interior cell through the
    # prescribed value ("linear": exact for a uniform flow on a slope at second order) or repeat
    # the prescribed value ("constant")
    ghosts: str = "constant"
    # kind = "uniform" (granular): the ghosts continue the case's initial state beyond the end
    # (Q1, Q2: the bed and the surface go on along their line), with the solids discharge
    # Q3 = alpha C h U given by `discharge` (or the initial state's); resolved by the Case
    # from its initial state and closure, so a closure file changes them too
    uniform: bool = False
    discharge: Sinusoid | None = None
    # characteristic treatment of a uniform boundary (set by the Case): the ghost state is the
    # prescribed one plus, along the waves that leave the domain through this end, the interior
    # cell's departure from the reference flow: ghost = target(t) + P_out [(q_int - inner) -
    # (target(t) - ghost_ref)], with P_out the projector on the outgoing eigenvectors (row major)
    outgoing: tuple | None = None
    reference_inner: tuple | None = None
    reference_ghost: tuple | None = None

    @property
    def code(self) -> int:
        if self.kind == "inflow" and self.ghosts == "linear":
            return INFLOW_LINEAR
        return BOUNDARY_KINDS[self.kind]


@dataclass(frozen=True)
class Case:
    model: str
    grid: Grid
    initial: Mapping[str, Any]
    numerics: Numerics = Numerics()
    left: Boundary = Boundary()
    right: Boundary = Boundary()
    t_end: float = 1.0
    snapshots: int = 10
    max_steps: int = 50_000_000
    parameters: Mapping[str, float] = field(default_factory=dict)
    name: str = "case"
    source: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    # granular model: the inline [closure] table, or {"file": "closure.json"}; empty = defaults
    closure_table: Mapping[str, Any] = field(default_factory=dict)
    # [geometry]: fields of the model's spec.geometry as numbers or (x, value) tables
    geometry_table: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        spec = self.spec
        if not self.t_end > 0:
            raise CaseError(f"run.t_end = {self.t_end!r} must be positive")
        if self.snapshots < 1:
            raise CaseError(f"run.snapshots = {self.snapshots!r} must be at least 1")
        if (self.left.kind == "periodic") != (self.right.kind == "periodic"):
            raise CaseError("boundary: periodic must be set on both sides (left and right)")
        for side, bc in (("left", self.left), ("right", self.right)):
            for name in bc.prescribed:
                if name not in spec.conserved:
                    raise CaseError(
                        f"boundary.{side}.{name} is not a conserved variable of {spec.name}; "
                        f"allowed: {', '.join(spec.conserved)}"
                    )
        for key, value in self.parameters.items():
            if key not in spec.defaults:
                raise _unknown("parameters.", key, spec.defaults)
        if self.closure_table and not spec.uses_closure:
            raise CaseError(f"[closure] is only used by models with a closure, not by {spec.name}")
        if spec.check_params is not None:
            spec.check_params(self.parameter_values)
        self._check_geometry()
        kinds = INITIAL_KINDS.get(self.model, {})
        if self.initial.get("kind") not in kinds:
            raise CaseError(
                f"initial.kind = {self.initial.get('kind')!r} is not a valid option for {self.model}; "
                f"choose one of {', '.join(kinds)}"
            )
        # Build the initial state once here so bad states fail before the run.
        spec.check_primitive(self.initial_primitive())
        for side in ("left", "right"):
            bc = getattr(self, side)
            if bc.uniform:
                object.__setattr__(self, side, self._uniform_boundary(side, bc))

    def _uniform_boundary(self, side: str, bc: Boundary) -> Boundary:
        """The inflow whose ghosts continue the initial state half a cell beyond ``side``."""
        if not self.spec.uses_closure:
            raise CaseError(f"boundary.{side}.kind = 'uniform' is only for the granular model")
        dx = self.grid.dx
        ghost_x = self.grid.x_min - 0.5 * dx if side == "left" else self.grid.x_max + 0.5 * dx
        inner_x = self.grid.x_min + 0.5 * dx if side == "left" else self.grid.x_max - 0.5 * dx
        values = self.parameter_values
        p = self.spec.param_vector(values)
        xs = np.array([ghost_x, inner_x])
        for slot, key in zip(GEOMETRY_SLOTS, self.spec.geometry or {}):
            if key in self._profiles:   # the ghost's own geometry for its characteristic projector
                p[slot] = float(self._profiles[key].at(np.array([ghost_x]))[0])
        prim = INITIAL_KINDS[self.model][self.initial["kind"]](xs, self.initial, self._values_at(xs))
        q, q_inner = self.spec.to_conserved(prim, p)
        q3 = bc.discharge if bc.discharge is not None else Sinusoid(float(q[2]))
        if math.isnan(q3.mean):
            q3 = dataclasses.replace(q3, mean=float(q[2]))
        return dataclasses.replace(bc, kind="inflow", ghosts="linear",
                                   prescribed={"Q1": Sinusoid(float(q[0])), "Q2": Sinusoid(float(q[1])), "Q3": q3},
                                   outgoing=_outgoing_projector(self.spec.model_id, q, p, side),
                                   reference_inner=tuple(float(v) for v in q_inner),
                                   reference_ghost=(float(q[0]), float(q[1]), float(q[2])))

    def _check_geometry(self) -> None:
        allowed = self.spec.geometry or {}
        for key in self.geometry_table:
            if key not in allowed:
                raise _unknown("geometry.", key, allowed)
        for key in self.geometry_table:
            if key in self.parameters:
                raise CaseError(f"geometry.{key} and parameters.{key} are both given; give the table in "
                                f"[geometry] only (parameters.{key} = <number> is the constant shorthand)")
        object.__setattr__(self, "_profiles", {
            key: Profile.parse(spec, f"geometry.{key}", self.grid.x_min, self.grid.x_max, positive=key == "width")
            for key, spec in self.geometry_table.items()})

    # -- derived values ----------------------------------------------------
    @property
    def spec(self) -> ModelSpec:
        return get_model(self.model)

    def cell_geometry(self, ng: int) -> np.ndarray:
        """(cells + 2 ng, 2) geometry rows (the model's fields in spec.geometry order: cell means
        of the case's tables, the constant parameter or the field's default), ghosts included."""
        names = list(self.spec.geometry or {})
        values = self.parameter_values
        defaults = [values.get(k, (self.spec.geometry or {})[k]) for k in names]
        return cell_geometry([self._profiles.get(k) for k in names], defaults, self.grid.x_min, self.grid.dx,
                             self.grid.cells, ng, self.left.kind, self.right.kind)

    def _values_at(self, x: np.ndarray) -> dict:
        """The parameter values with each geometry table as its point values at x (the initial
        states' checks: material above the rigid base)."""
        values = self.parameter_values
        for key, prof in self._profiles.items():
            values[key] = prof.at(x)
        return values

    @property
    def closure(self):
        """The continuum.closures.Closure of a granular case (None for models without one)."""
        if not self.spec.uses_closure:
            return None
        from continuum.models.closures import Closure

        table = dict(self.closure_table)
        if "file" in table:
            # the file, with the case's own inline values pinned over it: a scene may fix what its
            # physics dictates whatever the calibration says (the compact dam break: alpha_cu = 1)
            path = table.pop("file")
            pinned = Closure.from_mapping(table)           # validates the pinned keys and values
            values = {k: getattr(pinned, k) for k in table if k not in ("relation", "alpha_law")}
            base = Closure.from_json(path, pinned=values)  # pinned values stand in for not-fitted ones
            if not table:
                return base
            raw = json.loads(Path(path).read_text()).get("values", {})
            note = [f"{k} = {v:g} (file: " + ("not fitted" if raw.get(k) is None else f"{raw[k]:g}") + ")"
                    for k, v in values.items()]
            if "alpha_law" in table or "alpha_cu" in table:
                # a pinned alpha_cu without a law pins the constant; a pinned law replaces the file's
                values["alpha_law"] = pinned.alpha_law
                if "alpha_law" in table:
                    note.append(f"alpha_law {_law_text(pinned.alpha_law)} (file: {_law_text(base.alpha_law)})")
                elif base.alpha_law is not None:
                    note.append(f"constant alpha (file: alpha_law {_law_text(base.alpha_law)})")
            return dataclasses.replace(base, **values, source=f"{base.source}, with the case's {', '.join(note)}")
        return Closure.from_mapping(table, source="inline [closure] table" if table else
                                    "defaults (thesis values, see continuum/models/closures.py)")

    def with_closure(self, path) -> "Case":
        """The same case with its closure read from a closure.json file (``--closure``); values
        the case's [closure] table gives inline stay pinned over the file's."""
        table = {k: v for k, v in self.closure_table.items() if k != "file"}
        return dataclasses.replace(self, closure_table={**table, "file": str(path)})

    @property
    def parameter_values(self) -> dict:
        values = dict(self.spec.defaults)
        values.update(self.parameters)
        if self.spec.uses_closure:
            values.update(self.closure.model_values())
        return values

    def initial_primitive(self) -> dict:
        fn = INITIAL_KINDS[self.model][self.initial["kind"]]
        return fn(self.grid.centres, self.initial, self._values_at(self.grid.centres))

    def to_dict(self) -> dict:
        out = dict(self.source) if self.source else {"model": self.model, "name": self.name}
        if self.spec.uses_closure:
            cl = self.closure
            out["closure"] = {**cl.to_json_dict(), "source": cl.source}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, default=str)

    # -- construction ------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> "Case":
        path = Path(path)
        if not path.is_file():
            raise CaseError(f"case file {str(path)!r} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise CaseError(f"case file {str(path)!r} is not valid TOML: {exc}") from None
        data.setdefault("name", path.stem)
        cl = data.get("closure")
        if isinstance(cl, dict) and isinstance(cl.get("file"), str) and not Path(cl["file"]).is_absolute():
            cl["file"] = str(path.parent / cl["file"])   # relative to the case file
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Case":
        _check_keys(data, _TOP_KEYS, "")
        if "model" not in data:
            raise CaseError("model is missing; choose one of the registered models")
        get_model(data["model"])
        for section in ("grid", "initial"):
            if section not in data or not isinstance(data[section], Mapping):
                raise CaseError(f"[{section}] is missing")
        for section, allowed in _SECTION_KEYS.items():
            if section in data:
                _check_keys(data[section], allowed, f"{section}.")
        g = data["grid"]
        grid = Grid(
            float(_num(g, "x_min", "grid.")), float(_num(g, "x_max", "grid.")),
            int(_num(g, "cells", "grid.", integer=True)),
        )
        n = data.get("numerics", {})
        numerics = Numerics(
            solver=str(n.get("solver", "hllem")),
            order=n.get("order", 2),
            cfl=float(_num(n, "cfl", "numerics.", 0.9)),
            cfl_max=float(_num(n, "cfl_max", "numerics.", 1.0)),
            limiter=str(n.get("limiter", "minmod")),
            precision=str(n.get("precision", "float64")),
        )
        b = data.get("boundary", {})
        left = _boundary(b.get("left", "transmissive"), "left")
        right = _boundary(b.get("right", "transmissive"), "right")
        r = data.get("run", {})
        return cls(
            model=data["model"],
            grid=grid,
            initial=dict(data["initial"]),
            numerics=numerics,
            left=left,
            right=right,
            t_end=float(_num(r, "t_end", "run.", 1.0)),
            snapshots=int(_num(r, "snapshots", "run.", 10, integer=True)),
            max_steps=int(_num(r, "max_steps", "run.", 50_000_000, integer=True)),
            parameters={k: float(_num(data.get("parameters", {}), k, "parameters."))
                        for k in data.get("parameters", {})},
            name=str(data.get("name", "case")),
            source=json.loads(json.dumps(data, default=str)),
            closure_table=_closure_table(data.get("closure", {})),
            geometry_table=_geometry_table(data.get("geometry", {})),
        )


def _geometry_table(value: Any) -> dict:
    if not isinstance(value, Mapping):
        raise CaseError(f"geometry = {value!r} must be a table of fields (numbers or [[x, value], ...] lists)")
    return dict(value)


def _closure_table(value: Any) -> dict:
    if not isinstance(value, Mapping):
        raise CaseError(f"closure = {value!r} must be a table (inline values or file = 'closure.json')")
    return dict(value)


def _outgoing_projector(model_id: int, q: np.ndarray, p: np.ndarray, side: str) -> tuple | None:
    """R_out L_out of the quasi-linear matrix at q: the waves leaving through ``side`` (negative
    speeds on the left, positive on the right); None where the eigenvectors are not real."""
    from continuum.models import model_table as mt

    a = np.zeros((3, 3))
    mt.jacobian(model_id, np.asarray(q, dtype=np.float64), p, a)
    lam, r = np.linalg.eig(a)
    if np.abs(lam.imag).max() > 1e-12 * np.abs(lam).max() or np.linalg.cond(r.real) > 1e8:
        return None
    lam, r = lam.real, r.real
    out = lam < 0 if side == "left" else lam > 0
    proj = r[:, out] @ np.linalg.inv(r)[out, :]
    return tuple(float(v) for v in proj.ravel())


def _sinusoid(spec: Any, path: str) -> Sinusoid:
    """A number, or a table {mean, amplitude, period}: a boundary value of time."""
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return Sinusoid(float(spec))
    if isinstance(spec, Mapping):
        _check_keys(spec, {"mean", "amplitude", "period"}, f"{path}.")
        period = float(_num(spec, "period", f"{path}.", 1.0))
        if period <= 0:
            raise CaseError(f"{path}.period = {period} must be positive")
        return Sinusoid(float(_num(spec, "mean", f"{path}.")), float(_num(spec, "amplitude", f"{path}.", 0.0)),
                        period)
    raise CaseError(f"{path} = {spec!r} must be a number or a table {{mean, amplitude, period}}")


def _boundary(value: Any, side: str) -> Boundary:
    path = f"boundary.{side}"
    if isinstance(value, str):
        if value not in BOUNDARY_KINDS or value == "inflow":
            allowed = [k for k in BOUNDARY_KINDS if k != "inflow"] + ["{ kind = 'inflow', ... }"]
            raise CaseError(f"{path} = {value!r} is not a valid option; choose one of {', '.join(allowed)}")
        return Boundary(kind=value)
    if isinstance(value, Mapping):
        kind = value.get("kind", "inflow")
        if kind == "uniform":
            _check_keys(value, {"kind", "discharge"}, f"{path}.")
            discharge = None
            if "discharge" in value:
                spec = value["discharge"]
                own_mean = isinstance(spec, Mapping) and "mean" not in spec
                discharge = _sinusoid({**spec, "mean": 0.0} if own_mean else spec, f"{path}.discharge")
                if own_mean:   # the initial state's discharge, filled in by the Case
                    discharge = dataclasses.replace(discharge, mean=math.nan)
            return Boundary(kind="inflow", uniform=True, discharge=discharge, ghosts="linear")
        if kind != "inflow":
            raise CaseError(f"{path}.kind = {kind!r}: a table is only used for kind = 'inflow' or 'uniform'")
        prescribed = {}
        ghosts = value.get("ghosts", "constant")
        if ghosts not in ("constant", "linear"):
            raise CaseError(f"{path}.ghosts = {ghosts!r} is not a valid option; choose one of constant, linear")
        for name, spec in value.items():
            if name in ("kind", "ghosts"):
                continue
            prescribed[name] = _sinusoid(spec, f"{path}.{name}")
        if not prescribed:
            raise CaseError(f"{path}: an inflow must prescribe at least one conserved variable")
        return Boundary(kind="inflow", prescribed=prescribed, ghosts=ghosts)
    raise CaseError(f"{path} = {value!r} must be a boundary name or an inflow table")


def _law_text(law) -> str:
    return "none (constant alpha_cu)" if law is None else f"alpha_flow = {law.alpha_flow:g}, dilation_scale = {law.dilation_scale:g}"
