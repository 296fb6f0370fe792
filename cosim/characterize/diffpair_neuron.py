"""Characterization of ``diffpair_neuron``: DC transfer vs paper eq. 9.

Fit V_out = A tanh(lambda_circuit V_in / 2) (eq. 9, 2/(1+exp(-l v)) - 1 = tanh(l v / 2),
with an output scale A in volts per unit of y) over the whole sweep; report A,
lambda_circuit, the largest deviation from the fit in % of the output swing,
and the positive-supply current at V_in = 0.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.render import render
from cosim.characterize import Characterization, Check

LAMBDA_PAPER = 6.0  # paper eq. 9, lambda_circuit
MAX_DEVIATION_PCT = 3.0
LAMBDA_TOLERANCE_PCT = 10.0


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
    numpy only: importing scipy.optimize would cost every sweep worker 0.4 s of
    start-up (docs/sweeps.md); the result equals scipy's curve_fit to 1e-7
    (tests/test_diffpair_neuron.py).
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


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("diffpair_neuron", overrides, kind="testbench")
    result = engine.run(netlist.circuit, netlist.analyses)
    v_in = result["sweep"]
    v_out = result["v(outp)"] - result["v(outn)"]
    a, lam, deviation = fit_tan_sigmoid(v_in, v_out)
    i_supply = float(-np.interp(0.0, v_in, result["i(vvdd)"]))
    metrics = {
        "A_V": a,
        "lambda_circuit": lam,
        "max_deviation_pct": deviation,
        "supply_current_A": i_supply,
        "output_swing_V": float(v_out.max() - v_out.min()),
        "output_offset_V": float(np.interp(0.0, v_in, v_out)),
    }
    units = {"A_V": "V", "lambda_circuit": "1/V", "max_deviation_pct": "%", "supply_current_A": "A",
             "output_swing_V": "V", "output_offset_V": "V"}
    checks = [
        Check("max_deviation_pct", deviation, MAX_DEVIATION_PCT, "%"),
        Check("lambda_circuit_error_pct", abs(lam - LAMBDA_PAPER) / LAMBDA_PAPER * 100,
              LAMBDA_TOLERANCE_PCT, "%"),
    ]

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, (ax, ax_err) = new_figure(2, 1, height_ratios=(3, 1), sharex=True)
        ax.plot(v_in, v_out / a, label="circuit (PTM 65 nm), V_out / A", lw=2)
        ax.plot(v_in, tan_sigmoid(v_in, 1.0, LAMBDA_PAPER), "--", label=f"paper eq. 9, lambda = {LAMBDA_PAPER:g}")
        ax.plot(v_in, tan_sigmoid(v_in, 1.0, lam), ":", label=f"fit, lambda = {lam:.3f} /V")
        ax.set_ylabel("y = V_neuron / A")
        ax.set_title(f"diffpair_neuron transfer (A = {a * 1e3:.1f} mV per unit y)")
        ax.legend(loc="upper left")
        ax_err.plot(v_in, (v_out - tan_sigmoid(v_in, a, lam)) / (v_out.max() - v_out.min()) * 100)
        ax_err.set_ylabel("dev. (% swing)")
        ax_err.set_xlabel("V_read (V)")
        return save_figure(fig, out_dir / "diffpair_neuron_transfer.png")

    return Characterization(block="diffpair_neuron", parameters=dict(netlist.values), metrics=metrics,
                            units=units, checks=checks, engine=result.engine, plot=plot)
