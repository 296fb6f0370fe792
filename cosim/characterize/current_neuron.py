"""Characterization of ``current_neuron``: DC transfer, bandwidth and step settling.

Fit V_out = A tanh(lambda_I I_read / 2) (the paper's y = 2/(1+exp(-z)) - 1 with
z = lambda_I I_read) over the whole DC sweep, using the voltage neuron's fit
(:func:`cosim.characterize.fitting.fit_tan_sigmoid`, on I in uA). Report
A, lambda_I, the largest deviation in % of the swing, the input current per unit
z it implies and the w_max that current matches (paper eq. 7), the supply
current at I_read = 0, the -3 dB bandwidth of the transimpedance, and the 1 %
settling time of a -i_step -> +i_step -> -i_step transient.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.current_neuron import T_DELAY_S
from circuits.render import render
from cosim.characterize import Characterization, Check
from cosim.characterize.fitting import fit_tan_sigmoid, tan_sigmoid
from circuits.device import PAPER

MAX_DEVIATION_PCT = 3.0  # same limit as the voltage neuron (issue 4)
LAMBDA_TOLERANCE_PCT = 10.0  # lambda_I vs the eq. 7 scaling at the parameter w_max
SETTLING_BAND = 0.01  # settling: within 1 % of the step's size for good
MAX_SETTLING_FRACTION = 0.5  # settle within half a co-simulation sample (5 ns -> 2.5 ns)
UA = 1e-6


def paper_lambda_per_A(w_max: float) -> float:
    """lambda_I that makes V_out = A y(z) for I_read = V_source (C_max - C_min)/(2 w_max) z (eq. 7)."""
    return 1.0 / (PAPER.V_source_V * PAPER.conductance_scale_S(w_max))


def settling_time(t: np.ndarray, v: np.ndarray, t_edge: float, t_end: float,
                  band: float = SETTLING_BAND) -> float:
    """Time after ``t_edge`` from which ``v`` stays within ``band`` of the step, up to ``t_end``.

    The final value is ``v`` at ``t_end``; the step size is that minus the last ``v`` before the edge. A curve
    still moving at ``t_end`` reports a time close to ``t_end - t_edge`` (the check then fails).
    """
    m = (t >= t_edge) & (t <= t_end)
    tt, vv = t[m], v[m]
    v_final = vv[-1]
    before = v[t < t_edge]
    size = abs(v_final - (before[-1] if len(before) else v[0]))
    outside = np.nonzero(np.abs(vv - v_final) > band * size)[0]
    if len(outside) == 0:
        return 0.0
    return float(tt[outside[-1] + 1] - t_edge)


def _bandwidth(freq: np.ndarray, gain: np.ndarray) -> float:
    """-3 dB frequency of ``gain`` (log-interpolated between sweep points); inf if not reached."""
    target = gain[0] / np.sqrt(2.0)
    below = np.nonzero(gain < target)[0]
    if len(below) == 0 or below[0] == 0:
        return float("inf")
    k = below[0]
    return float(np.exp(np.interp(target, [gain[k], gain[k - 1]], [np.log(freq[k]), np.log(freq[k - 1])])))


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("current_neuron", overrides, kind="testbench")
    values = netlist.values
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=120.0)
    dc, ac, tran = result.plot("dc").vectors, result.plot("ac").vectors, result.plot("tran").vectors

    i_in = np.asarray(dc["sweep"])
    v_out = dc["v(outp)"] - dc["v(outn)"]
    a, lam_per_uA, deviation = fit_tan_sigmoid(i_in / UA, v_out)
    lam = lam_per_uA / UA
    i_supply = float(-np.interp(0.0, i_in, dc["i(vvdd)"]))
    r_input = float(np.gradient(dc["v(inp)"], i_in)[len(i_in) // 2])
    w_max = values["w_max"]
    lam_target = paper_lambda_per_A(w_max)
    scale_A_per_S = PAPER.V_source_V * (PAPER.C_max_S - PAPER.C_min_S) / 2.0  # I per unit z = this / w_max

    freq = np.real(ac["frequency"])
    gain = np.abs(ac["v(vout)"])
    f_3db = _bandwidth(freq, gain)

    t = np.asarray(tran["time"])
    v_t = tran["v(outp)"] - tran["v(outn)"]
    t_sample = values["t_sample"]
    t_rise = settling_time(t, v_t, T_DELAY_S, T_DELAY_S + t_sample)
    t_fall = settling_time(t, v_t, T_DELAY_S + t_sample, T_DELAY_S + 2 * t_sample)
    t_settle = max(t_rise, t_fall)

    metrics = {
        "A_V": a,
        "lambda_per_A": lam,
        "max_deviation_pct": deviation,
        "i_per_z_A": 1.0 / lam,
        "w_max_matched": lam * scale_A_per_S,
        "lambda_target_per_A": lam_target,
        "z_range_swept": values["i_sweep"] * lam,
        "transimpedance_ohm": a * lam / 2.0,
        "input_resistance_ohm": r_input,
        "supply_current_A": i_supply,
        "output_swing_V": float(v_out.max() - v_out.min()),
        "output_offset_V": float(np.interp(0.0, i_in, v_out)),
        "input_voltage_max_V": float(np.max(np.abs(dc["v(inp)"]))),
        "bandwidth_hz": f_3db,
        "settling_time_rise_s": t_rise,
        "settling_time_fall_s": t_fall,
        "settling_time_s": t_settle,
    }
    units = {"A_V": "V", "lambda_per_A": "1/A", "max_deviation_pct": "%", "i_per_z_A": "A",
             "w_max_matched": "1", "lambda_target_per_A": "1/A", "z_range_swept": "1",
             "transimpedance_ohm": "ohm", "input_resistance_ohm": "ohm", "supply_current_A": "A",
             "output_swing_V": "V", "output_offset_V": "V", "input_voltage_max_V": "V",
             "bandwidth_hz": "Hz", "settling_time_rise_s": "s", "settling_time_fall_s": "s",
             "settling_time_s": "s"}
    checks = [
        Check("max_deviation_pct", deviation, MAX_DEVIATION_PCT, "%"),
        Check("lambda_per_A_error_pct", abs(lam - lam_target) / lam_target * 100, LAMBDA_TOLERANCE_PCT, "%"),
        Check("settling_time_s", t_settle, MAX_SETTLING_FRACTION * t_sample, "s"),
    ]

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(3, 1, height_ratios=(3, 1, 2), size=(7.0, 8.0))
        ax, ax_err, ax_t = axes
        i_uA = i_in / UA
        ax.plot(i_uA, v_out, label="circuit (PTM 65 nm)", lw=2)
        ax.plot(i_uA, tan_sigmoid(i_uA, a, lam_per_uA), ":",
                label=f"fit A tanh(lambda_I I/2): A = {a:.3f} V, lambda_I = {lam:.3g} /A")
        ax.plot(i_uA, tan_sigmoid(i_uA, a, lam_target * UA), "--",
                label=f"paper y = tanh(z/2), I = {1e6 / lam_target:.3f} uA per z (w_max = {w_max:g})")
        ax.set_ylabel("V(outp) - V(outn) (V)")
        ax.set_xlabel("I_read (uA)")
        ax.set_title(f"current_neuron transfer (deviation {deviation:.2f} % of swing)")
        ax.legend(loc="upper left", fontsize=8)
        ax_err.plot(i_uA, (v_out - tan_sigmoid(i_uA, a, lam_per_uA)) / (v_out.max() - v_out.min()) * 100)
        ax_err.set_ylabel("dev. (% swing)")
        ax_err.set_xlabel("I_read (uA)")
        ax_t.plot(t * 1e9, v_t, label=f"step +-{values['i_step'] / UA:.2g} uA")
        ax_t.set_xlabel("time (ns)")
        ax_t.set_ylabel("V_out (V)")
        ax_t.set_title(f"1 % settling: rise {t_rise * 1e9:.2f} ns, fall {t_fall * 1e9:.2f} ns")
        ax_t.legend(loc="lower right", fontsize=8)
        return save_figure(fig, out_dir / "current_neuron_transfer.png", curves_csv=True)

    return Characterization(block="current_neuron", parameters=dict(values), metrics=metrics,
                            units=units, checks=checks, engine=result.engine, plot=plot)
