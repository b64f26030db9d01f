"""The fused first-order shallow-water path (continuum.core.fused_shallow_water) against the
generic step and Python time loop (``solve(case, fused=False)``, an independent implementation
of the same scheme): the same solution to the bit, the same steps and retries, on the cases
where the fused path does something of its own (dry cells and films, bed and width steps,
Manning friction with side walls, walls, periodic and time-dependent inflow boundaries, float32,
the flat-channel step's blocks and its cell-by-cell update of blocks with films), and the same
failure report."""
import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.core.fused_shallow_water import BLOCK
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.errors import NumericalFailure
from continuum.verification import wet_dry, width


def _channel(solver, precision):
    """A dam break onto a dry bed down a stepped, widening channel with Manning friction and side
    walls; an inflow whose depth oscillates in time on the left, a wall on the right."""
    x = np.linspace(0.0, 10.0, 41)
    return Case.from_dict({
        "model": "shallow_water", "name": "fused path check",
        "grid": {"x_min": 0.0, "x_max": 10.0, "cells": 150},
        "initial": {"kind": "profile", "h": [[0.0, 1.0], [4.0, 1.0], [4.01, 0.0], [10.0, 0.0]],
                    "b": [[float(a), float(0.1 * np.floor(a / 2.5))] for a in x]},
        "geometry": {"width": [[0.0, 1.0], [5.0, 1.0], [5.01, 1.5], [10.0, 1.5]]},
        "numerics": {"solver": solver, "order": 1, "cfl": 0.9, "precision": precision},
        "boundary": {"left": {"kind": "inflow", "h": {"mean": 1.0, "amplitude": 0.1, "period": 0.5}},
                     "right": "wall"},
        "run": {"t_end": 1.5, "snapshots": 3},
        "parameters": {"manning": 0.03, "side_walls": 1},
    })


def _dry_dam_break(solver, precision):
    """Flat and of one width (the vectorised Rusanov step): a dam break onto a dry bed with films
    thinner than h_dry ahead of it, Manning friction with side walls, walls at both ends."""
    return Case.from_dict({
        "model": "shallow_water", "name": "dam break onto a dry bed",
        "grid": {"x_min": -5.0, "x_max": 5.0, "cells": 200},
        "initial": {"kind": "profile", "h": [[-5.0, 1.0], [0.0, 1.0], [0.01, 1e-12], [5.0, 1e-12]],
                    "b": 0.2},
        "numerics": {"solver": solver, "order": 1, "cfl": 0.9, "precision": precision},
        "boundary": {"left": "wall", "right": "wall"}, "run": {"t_end": 3.0, "snapshots": 3},
        "parameters": {"manning": 0.02, "side_walls": 1},
    })


def _dry_dam_break_blocks(solver, precision):
    """Flat, one width, no friction, over two and a bit of the flat-channel step's blocks: wet
    blocks (the vector loops) beside blocks with films thinner than h_dry (updated again cell
    by cell), walls at both ends; the first step is retried (its new states are faster)."""
    return Case.from_dict({
        "model": "shallow_water", "name": "dam break onto a dry bed, several blocks",
        "grid": {"x_min": -5.0, "x_max": 5.0, "cells": 2 * BLOCK + 123},
        "initial": {"kind": "profile", "h": [[-5.0, 1.0], [1.0, 1.0], [1.001, 1e-12], [5.0, 1e-12]]},
        "numerics": {"solver": solver, "order": 1, "cfl": 0.9, "precision": precision},
        "boundary": {"left": "wall", "right": "wall"}, "run": {"t_end": 0.05, "snapshots": 2},
    })


def _periodic(solver, precision):
    return Case.from_dict({
        "model": "shallow_water", "name": "periodic dam break",
        "grid": {"x_min": -5.0, "x_max": 5.0, "cells": 200},
        "initial": {"kind": "riemann", "left": {"h": 1.0, "u": 0.3}, "right": {"h": 0.5}},
        "numerics": {"solver": solver, "order": 1, "cfl": 0.9, "precision": precision},
        "boundary": {"left": "periodic", "right": "periodic"}, "run": {"t_end": 2.0, "snapshots": 4},
    })


CASES = {
    "channel": _channel,
    "periodic": _periodic,
    "dry_dam_break": _dry_dam_break,
    "dry_dam_break_blocks": _dry_dam_break_blocks,
    "dry_step_lake": lambda s, p: wet_dry.step_lake_case(100, s, 1, p, t_end=0.5),
    "thacker": lambda s, p: wet_dry.thacker_case(100, s, 1, t_end=1.0),
    "dry_bed_step": lambda s, p: wet_dry.dry_bed_step_case(100, s, 1),
    "contracting_lake": lambda s, p: width.lake_case(100, s, 1, p, t_end=0.5),
}


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("solver", list(SOLVERS))
@pytest.mark.parametrize("name", list(CASES))
def test_fused_first_order_shallow_water_is_the_generic_scheme_to_the_bit(name, solver, precision):
    case = CASES[name](solver, precision)
    fused, generic = solve(case), solve(case, fused=False)
    assert (fused.steps, fused.rejected_steps) == (generic.steps, generic.rejected_steps)
    assert fused.conservation_error == generic.conservation_error
    for field in generic.fields:
        np.testing.assert_array_equal(fused.fields[field], generic.fields[field], err_msg=field)



def test_fused_failure_report_names_the_generic_paths_time_step_and_cell():
    # The momentum flux g h^2 / 2 of h = 1e200 overflows: the first step is not admissible
    # after any number of retries; the first bad cell is the last of the shallow side, cell
    # 1.5 BLOCK - 1 (in the second of three blocks).
    case = Case.from_dict({
        "model": "shallow_water", "name": "overflow",
        "grid": {"x_min": 0.0, "x_max": 3.0, "cells": 3 * BLOCK},
        "initial": {"kind": "riemann", "x0": 1.5, "left": {"h": 1.0}, "right": {"h": 1e200}},
        "numerics": {"solver": "rusanov", "order": 1}, "run": {"t_end": 1.0, "snapshots": 1},
    })
    messages = []
    for fused in (True, False):
        with pytest.raises(NumericalFailure) as info:
            solve(case, fused=fused)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    assert messages[0].startswith("non-admissible state at t = 0 s (step 0") and f"in cell {3 * BLOCK // 2 - 1} " in messages[0]
