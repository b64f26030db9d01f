"""Synthetic campaigns of known closure: the runs table `calibrate_runs` reads, drawn from chosen
E1, C*, alpha_cu, beta_cu and friction (mu_b, mu_w) with Gaussian noise of known size."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

G = 9.81
TRUTH = {"e1": 0.025, "c_star": 0.6, "alpha_cu": 0.663, "beta_cu": 1.0, "mu_b": math.tan(math.radians(21.0)),
         "mu_w": 0.3}


def synthetic_runs(seed: int, n: int = 6, *, truth=TRUTH, sigma_c=0.01, sigma_alpha=0.02, sigma_beta=0.03,
                   sigma_tan=0.01, x_range=(0.004, 0.12), slopes=None, widths=(10.0, 20.0), d=1e-3, h_d=None,
                   concentration=None):
    """n runs; X = alpha Fr d/h spread over ``x_range`` (log-spaced), h/d over 5-15 in random order (or
    ``h_d``), widths alternating; C from the closure (or ``concentration(X)``) plus noise; the slope
    follows tan(slope) = mu_b + mu_w h/W + noise unless ``slopes`` fixes it."""
    rng = np.random.default_rng(seed)
    X = np.geomspace(*x_range, n)
    h_d = np.linspace(5.0, 15.0, n)[rng.permutation(n)] if h_d is None else np.asarray(h_d, float)
    w_d = np.resize(np.asarray(widths, float), n)
    alpha = truth["alpha_cu"] + sigma_alpha * rng.standard_normal(n)
    beta = truth["beta_cu"] + sigma_beta * rng.standard_normal(n)
    C = truth["c_star"] * truth["e1"] / (truth["e1"] + X) if concentration is None else concentration(X)
    C = C + sigma_c * rng.standard_normal(n)
    h = h_d * d
    Fr = X * h / (alpha * d)
    U = Fr * np.sqrt(G * h)
    if slopes is None:
        tan = truth["mu_b"] + truth["mu_w"] * h_d / w_d + sigma_tan * rng.standard_normal(n)
        slope = np.degrees(np.arctan(tan))
    else:
        slope = np.resize(np.asarray(slopes, float), n)
    ratio = lambda m: m + 0.02 * rng.standard_normal(n)  # noqa: E731
    return pd.DataFrame({
        "job": [f"job{i:02d}" for i in range(n)], "status": "done", "reason": "", "verdict": "steady",
        "C": C, "C_stderr": np.full(n, sigma_c), "U": U, "h_mean": h, "Fr": Fr, "alpha_cu": alpha, "beta_cu": beta,
        "scene.channel.width": w_d, "scene.channel.slope": slope, "scene.particles.diameter": d,
        "scene.particles.density": 2500.0, "r_h": ratio(1.3), "r_U": ratio(1.4), "r_C": ratio(1.1)})
