"""Every numba kernel states its error model (docstring of continuum.models.granular says why).

numba gives a kernel that does not state ``error_model`` the model of the kernel that first
calls it, and its disk cache keeps that compile for every later caller. The solver's shared
kernels (scheme, riemann, model_table, the erosion law) are called from the granular step
(error_model="numpy") and from the shallow-water model: left unstated, a division by zero in
one of them raised ZeroDivisionError or returned inf depending on which model had run first on
the machine (a fresh clone's CI cache and a fresh compile of the same source disagreed on
the hysteresis scan's stop_depth 0 row).
"""
from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

ROOT = Path(__file__).resolve().parents[1]
# the solver's kernels call one another, so they take one model; the DEM analysis kernels are
# called only by each other and from Python, and keep numba's raising default, stated
MODEL = {"continuum": "numpy", "dem": "python"}


def _kernels(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        if "numba" not in path.read_text():
            continue
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name:
                yield f"{name}.{attr}", value


@pytest.mark.parametrize("package", sorted(MODEL))
def test_every_kernel_states_its_error_model(package):
    kernels = dict(_kernels(package))
    assert len(kernels) > 10, "the walk found no kernels"
    unstated = [k for k, d in kernels.items() if "error_model" not in d.targetoptions]
    assert not unstated, f"kernels without an explicit error_model: {unstated}"
    other = [(k, d.targetoptions["error_model"]) for k, d in kernels.items()
             if d.targetoptions["error_model"] != MODEL[package]]
    assert not other, f"{package} kernels take error_model={MODEL[package]!r}: {other}"


_INHERIT = """
import numba as nb, sys
@nb.njit
def shared(x):
    return 1.0 / x
@nb.njit(error_model="numpy")
def caller(x):
    return shared(x)
if sys.argv[1] == "caller-first":
    caller(1.0)
try:
    print(shared(0.0))
except ZeroDivisionError:
    print("raised")
"""


def test_sanity_numba_still_lets_the_first_caller_decide_an_unstated_error_model():
    """The premise of the rule above, checked on numba itself (if a numba release stops
    inheriting, this says so): the same unstated kernel raises or returns inf by call order."""
    out = [subprocess.run([sys.executable, "-c", _INHERIT, order], capture_output=True, text=True,
                          check=True).stdout.strip() for order in ("caller-first", "direct")]
    assert out == ["inf", "raised"]
