"""What the two SGD feedback characterizers (sgd_feedback, opfree_feedback) measure alike: the write
currents on the DC (y, Y, x) grid against the analytic update, and their settling after a step.

Both testbenches have DC copies ``0`` (Y = -1) and ``1`` (Y = +1) with meters ``vm_b_<copy>`` (bias
write) and ``vm_w<k>_<copy>`` (input k at x = ``xs[k - 1]``), and transient copies ``ty`` (y step)
and ``tt`` (Y step).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from cosim.characterize.measures import settling_time


def analytic_dw(eta_lambda_half: float, y: np.ndarray, Y: float) -> np.ndarray:
    """dw_n0 = (eta lambda/2)(Y - y)(1 - y^2) (eqs 11-12)."""
    return eta_lambda_half * (Y - y) * (1 - y ** 2)


def write_curves(v: Mapping[str, float], dc: Mapping, y: np.ndarray, n: int, xs: Sequence[float]) -> dict:
    """name -> (analytic i_write, circuit i_write) on the DC grid, A."""
    k_i = v["i_write_per_dw_a"]
    curves = {}
    for tag, Y in (("0", -1.0), ("1", 1.0)):
        dwa = analytic_dw(v["eta_lambda_half"], y, Y)
        curves[f"bias Y={Y:+g}"] = (k_i * dwa, np.asarray(dc[f"i(vm_b_{tag})"]))
        for k in range(1, n + 1):
            x = xs[(k - 1) % len(xs)]
            curves[f"w{k} x={x:g} Y={Y:+g}"] = (k_i * dwa * x, np.asarray(dc[f"i(vm_w{k}_{tag})"]))
    return curves


def curve_errors(curves: Mapping, fs: float) -> tuple[dict, float, float]:
    """Largest |circuit - analytic| of each curve in % of ``fs``, and the worst bias and input ones."""
    err = {name: float(np.max(np.abs(c - a))) / fs * 100 for name, (a, c) in curves.items()}
    bias = max(e for name, e in err.items() if name.startswith("bias"))
    inputs = max((e for name, e in err.items() if name.startswith("w")), default=0.0)
    return err, bias, inputs


def write_settling(tr: Mapping, n: int, t_rise: float, t_fall: float, fs: float, band: float) -> dict:
    """Settling time (s) of the bias write (and of input n's) after each edge of both step copies."""
    t = np.asarray(tr["time"])
    settle = {}
    for label, tag in (("y_step", "ty"), ("Y_step", "tt")):
        waves = {"bias": np.asarray(tr[f"i(vm_b_{tag})"])}
        if n:
            waves[f"w{n}"] = np.asarray(tr[f"i(vm_w{n}_{tag})"])
        for wname, w in waves.items():
            settle[f"settling_{label}_{wname}_rise_s"] = settling_time(t, w, t_rise, t_fall, 0.0, fs, band)
            settle[f"settling_{label}_{wname}_fall_s"] = settling_time(t, w, t_fall, t[-1], 0.0, fs, band)
    return settle


def offset_trimmed_errors(curves: Mapping, fs: float) -> tuple[float, float]:
    """The worst bias and input errors (% of ``fs``) once each curve's constant offset is removed:
    what a per-instance offset trim of each write stage (ideal, continuous) would leave, gain error
    and nonlinearity. Each testbench copy is its own instance, so each curve gets its own offset."""
    left = {name: float(np.max(np.abs((c - a) - np.mean(c - a)))) / fs * 100 for name, (a, c) in curves.items()}
    bias = max(e for name, e in left.items() if name.startswith("bias"))
    inputs = max((e for name, e in left.items() if name.startswith("w")), default=0.0)
    return bias, inputs
