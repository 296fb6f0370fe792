"""Curve fits shared by the characterizers (one module: no characterizer imports another's).

- :func:`tan_sigmoid` / :func:`fit_tan_sigmoid`: the eq. 9 tan-sigmoid A tanh(lambda v / 2) and
  its least-squares fit (diffpair_neuron, voltage_neuron and current_neuron use it).
"""

from __future__ import annotations

import numpy as np


def tan_sigmoid(v, a, lam):
    """A * (2/(1+exp(-lam v)) - 1), written as A tanh(lam v / 2)."""
    return a * np.tanh(lam * v / 2.0)


def _tanh_projection(v_in: np.ndarray, v_out: np.ndarray, lam: float) -> tuple[float, float]:
    """(best A, residual sum of squares) for one lambda: A enters linearly, so it is solved exactly."""
    t = np.tanh(lam * v_in / 2.0)
    tt = float(t @ t)
    a = float(t @ v_out) / tt if tt > 0.0 else 0.0
    r = v_out - a * t
    return a, float(r @ r)


def fit_tan_sigmoid(v_in: np.ndarray, v_out: np.ndarray) -> tuple[float, float, float]:
    """(A, lambda, max deviation in % of swing) of the least-squares fit of :func:`tan_sigmoid`.

    Start: the best lambda on a log grid spanning 1e-2..1e2 of the slope estimate,
    with A solved exactly for each (it enters linearly). Then Levenberg-Marquardt on
    (A, lambda) with the analytic Jacobian until the step is below 1e-12 relative.
    numpy only: the sweep client imports every target before forking its workers, and
    importing scipy.optimize there made a cold 64-point sweep take 0.98-1.11 s instead
    of 0.58-0.64 s (docs/sweeps.md); the result equals scipy's curve_fit to 1e-7
    (tests/test_fitting.py).
    """
    v_in = np.asarray(v_in, dtype=float)
    v_out = np.asarray(v_out, dtype=float)
    swing = float(v_out.max() - v_out.min())
    if swing <= 0.0:
        return 0.0, float("nan"), float("nan")
    k = len(v_in) // 2
    slope = float(np.gradient(v_out, v_in)[k])
    lam0 = max(abs(4 * slope / swing), 0.1)
    grid = lam0 * np.geomspace(1e-2, 1e2, 25)
    starts = [_tanh_projection(v_in, v_out, float(g)) for g in grid]
    best = int(np.argmin([ssr for _, ssr in starts]))
    a, lam = starts[best][0], float(grid[best])
    half_v = v_in / 2.0
    t = np.tanh(lam * half_v)
    r = v_out - a * t
    ssr = float(r @ r)
    mu = 1e-3
    for _ in range(200):
        jac = np.column_stack([t, a * half_v * (1.0 - t * t)])
        jtj = jac.T @ jac
        grad = jac.T @ r
        step = np.linalg.solve(jtj + mu * np.diag(np.diag(jtj)), grad)
        a_new, lam_new = a + step[0], lam + step[1]
        t_new = np.tanh(lam_new * half_v)
        r_new = v_out - a_new * t_new
        ssr_new = float(r_new @ r_new)
        if ssr_new <= ssr:
            a, lam, t, r, ssr = a_new, lam_new, t_new, r_new, ssr_new
            mu = max(mu / 10.0, 1e-12)
            if abs(step[1]) <= 1e-12 * abs(lam) and abs(step[0]) <= 1e-12 * abs(a):
                break
        else:
            mu *= 10.0
            if mu > 1e12:
                break
    if lam < 0:  # A tanh(lam v / 2) is odd in (A, lam) together: report lambda > 0
        a, lam = -a, -lam
    deviation = np.max(np.abs(v_out - tan_sigmoid(v_in, a, lam))) / swing * 100
    return float(a), float(lam), float(deviation)
