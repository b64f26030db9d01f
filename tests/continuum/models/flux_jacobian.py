"""The granular model's quasi-linear matrix A(q) = dF/dq + B(q) by central differences of the
flux plus the non-conservative product: the independent answer the analytic Jacobian is
tested against (test_granular.py, test_shape_factor.py)."""
import numpy as np

from continuum.models import granular as gr


def finite_difference_jacobian(q, p) -> np.ndarray:
    fd = np.zeros((3, 3))
    for j in range(3):
        eps = 1e-7 * max(abs(q[j]), 1e-3)
        e = np.zeros(3)
        e[j] = eps
        fd[:, j] = (np.array(gr.flux(tuple(q + e), p)) - np.array(gr.flux(tuple(q - e), p))) / (2 * eps)
        fd[:, j] += np.array(gr.ncp(tuple(q), tuple(e / eps), p))
    return fd
