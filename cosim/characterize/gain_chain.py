"""Characterization of ``gain_chain``: V(out) vs G R_load I_read (eq. 8), offset trim, speed.

- Offset (operating-point solve): copy ``xos`` of the chain sits in a servo loop
  (loop gain 1e5) that finds the input V_in,null at which V(out) = 0. With every
  op-amp trimmed by the same v_trim, V_in,null = -F (V_os + v_trim) (F from
  :func:`circuits.blocks.gain_chain.offset_factor`, ~0.99), so the trim that nulls
  the output is v_trim + V_in,null / F (``offset_trim_solved_V``) and the op-amp's
  input offset is its negative. The bench itself runs with the trim parameter as
  given (``offset_trim_used_V``); the output offset that leaves is reported.
- Gain: least-squares slope of the DC sweep over the central +-i_fs/7 (output
  about +-0.1 V) vs eq. 8; ``a0_eff_solved`` is the open-loop gain for which the
  analytic ratio correction would give exactly that measured gain (the calibration).
- Linear range: around I_read = 0, where the incremental gain stays within 5 % of eq. 8.
- Bandwidth: AC -3 dB of the transimpedance. Settling: the I_read step of the bench,
  1 % of the step, measured to the value at t_stop; the error left at the end of a
  0.5 ns and a 5 ns sample (and at the harness's read instant, 90 % of it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.gain_chain import (a0_for_gain, a0_used, calibration_names, design, offset_factor,
                                        trim_voltage)
from circuits.render import render
from cosim.characterize import Characterization, Check, mark_calibrated
from cosim.characterize.measures import settling_time
from circuits.device import PAPER, PULSE_WIDTHS_S

MAX_GAIN_ERROR_PCT = 1.0        # issue 4: DC gain error at most 1 %
MAX_OUTPUT_OFFSET_V = 0.01      # trimmed output offset: 1 % of the ~1 V output range
LINEAR_TOL = 0.05               # linear range: incremental gain within 5 % of eq. 8
T_STEP_S = 1e-9                 # the bench's step edge (gain_chain_tb.cir.j2: pulse ... 1n 10p)
T_EDGE_S = 10e-12
READ_FRACTION = 0.9             # the co-simulation harness reads at 90 % of a sample (docs/cosim.md)


def linear_range(x: np.ndarray, y: np.ndarray, slope: float, tol: float) -> tuple[int, int]:
    """Index range [lo, hi] around x = 0 where dy/dx stays within tol of slope."""
    g = np.gradient(y, x) / slope
    good = np.abs(g - 1.0) <= tol
    k0 = int(np.argmin(np.abs(x)))
    if not good[k0]:
        return k0, k0
    lo, hi = k0, k0
    while lo > 0 and good[lo - 1]:
        lo -= 1
    while hi < len(x) - 1 and good[hi + 1]:
        hi += 1
    return lo, hi


CAL_PASSES = 3


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    overrides = dict(overrides or {})
    netlist = render("gain_chain", overrides, kind="testbench")
    calibrated = {}
    if netlist.values["auto_cal"] >= 0.5:
        a0_name, trim_name = calibration_names(netlist.values)
        for _ in range(CAL_PASSES):
            m = _measure(engine, netlist).metrics
            if np.isfinite(m["a0_eff_solved"]) and m["a0_eff_solved"] > 3 * m["gain_stage"]:
                calibrated[a0_name] = m["a0_eff_solved"]
            calibrated[trim_name] = m["offset_trim_solved_V"]
            netlist = render("gain_chain", {**overrides, **calibrated}, kind="testbench")
    return mark_calibrated(_measure(engine, netlist), calibrated)


def _measure(engine, netlist) -> Characterization:
    v = netlist.values
    d = design(v)
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=300)
    g_eq8, v_per_a = d["g_total"], d["v_per_a"]
    z_per_a = PAPER.lambda_circuit * v_per_a / v["v_read_scale"]  # units of z per ampere (z = lambda V_read)

    op = result.plot("op").vectors
    v_null = float(op["v(in_os)"][0])
    trim_used = trim_voltage(v)
    factor = offset_factor(v)
    trim_solved = trim_used + v_null / factor
    out_offset = float(op["v(out_dc)"][0])
    i_supply = float(-op["i(vvdd)"][0]) / 3  # three chains share vvdd

    dc = result.plot("dc").vectors
    i_in, v_out = dc["sweep"], dc["v(out_dc)"]
    central = np.abs(i_in) <= v["i_fs"] / 7 + 1e-15
    slope, intercept = np.polyfit(i_in[central], v_out[central], 1)
    g_meas = slope / v["r_load"]
    lo, hi = linear_range(i_in, v_out, v_per_a, LINEAR_TOL)
    ideal = v_per_a * i_in
    lin = slice(lo, hi + 1)
    dev_lin = v_out[lin] - intercept - ideal[lin]
    span = float(v_out[hi] - v_out[lo]) if hi > lo else float("nan")

    ac = result.plot("ac").vectors
    freq = np.real(ac["frequency"])
    mag = np.abs(ac["v(out_dc)"])
    below = np.nonzero(mag < mag[0] / np.sqrt(2))[0]
    f_3db = float("nan")
    if len(below) and below[0] > 0:
        k = below[0]
        f_3db = float(np.exp(np.interp(np.log(mag[0] / np.sqrt(2)), [np.log(mag[k]), np.log(mag[k - 1])],
                                       [np.log(freq[k]), np.log(freq[k - 1])])))

    tr = result.plot("tran").vectors
    t, y = tr["time"], tr["v(out_tr)"]
    y0 = float(np.interp(T_STEP_S, t, y))
    y_end = float(y[-1])
    step = y_end - y0
    ideal_step = v_per_a * v["i_step"]
    t_settle = settling_time(t, y, T_STEP_S, t[-1], y0, y_end)
    late = t >= t[-1] - 0.02 * (t[-1] - T_STEP_S)
    still_moving = float(np.ptp(y[late])) > 0.01 * abs(step)  # the final value itself not settled yet

    def error_after(dt: float) -> float:
        return float((y_end - np.interp(T_STEP_S + dt, t, y)) / step * 100)

    metrics = {
        "gain_eq8": g_eq8,
        "gain_stage": d["g_stage"],
        "n_stages": float(d["n"]),
        "transimpedance_V_per_A": v_per_a,
        "gain_measured": float(g_meas),
        "gain_error_pct": float((g_meas / g_eq8 - 1) * 100),
        "gain_ac_1kHz": float(mag[0] / v["r_load"]),
        "a0_eff_used": a0_used(v),
        "a0_eff_solved": a0_for_gain(v, g_meas),
        "offset_opamp_input_V": -trim_solved,
        "offset_input_referred_untrimmed_V": -factor * trim_solved,
        "offset_trim_solved_V": trim_solved,
        "offset_trim_used_V": trim_used,
        "offset_trim_stage1_A": d["stages"][0]["i_trim"],
        "offset_residual_input_V": -v_null,
        "output_offset_V": out_offset,
        "linear_i_min_A": float(i_in[lo]), "linear_i_max_A": float(i_in[hi]),
        "linear_v_min_V": float(v_out[lo]), "linear_v_max_V": float(v_out[hi]),
        "linear_z_min": float(i_in[lo] * z_per_a), "linear_z_max": float(i_in[hi] * z_per_a),
        "linear_max_deviation_pct": float(np.max(np.abs(dev_lin)) / span * 100) if hi > lo else float("nan"),
        "f_3db_Hz": f_3db,
        "step_ideal_V": ideal_step,
        "step_V": step,
        "settling_1pct_s": t_settle if not still_moving else float("inf"),
        "supply_current_A": i_supply,
        "power_W": i_supply * (v["vdd"] - v["vss"]),
    }
    for k, s in enumerate(d["stages"], start=1):
        metrics[f"stage{k}_r_in_ohm"] = s["r_in"]
        metrics[f"stage{k}_r_fb_ohm"] = s["r_fb"]
    for key, t_pulse in PULSE_WIDTHS_S.items():
        tag = key.replace(".", "p")
        metrics[f"step_error_at_{tag}_pct"] = error_after(t_pulse)
        metrics[f"step_error_at_read_{tag}_pct"] = error_after(READ_FRACTION * t_pulse)
        metrics[f"settling_shortfall_{tag}_s"] = max(0.0, metrics["settling_1pct_s"] - t_pulse)

    units = {k: "" for k in metrics}
    units.update({
        "gain_eq8": "V/V", "gain_stage": "V/V", "n_stages": "1", "transimpedance_V_per_A": "V/A",
        "gain_measured": "V/V", "gain_error_pct": "%", "gain_ac_1kHz": "V/V", "a0_eff_used": "V/V",
        "a0_eff_solved": "V/V", "offset_opamp_input_V": "V", "offset_input_referred_untrimmed_V": "V",
        "offset_trim_solved_V": "V", "offset_trim_used_V": "V", "offset_trim_stage1_A": "A",
        "offset_residual_input_V": "V", "output_offset_V": "V", "linear_i_min_A": "A", "linear_i_max_A": "A",
        "linear_v_min_V": "V", "linear_v_max_V": "V", "linear_z_min": "1", "linear_z_max": "1",
        "linear_max_deviation_pct": "%", "f_3db_Hz": "Hz", "step_ideal_V": "V", "step_V": "V",
        "settling_1pct_s": "s", "supply_current_A": "A", "power_W": "W",
    })
    for k in metrics:
        if k.endswith("_ohm"):
            units[k] = "ohm"
        elif k.startswith("step_error"):
            units[k] = "%"
        elif k.startswith("settling_shortfall"):
            units[k] = "s"
    checks = [
        Check("abs_gain_error_pct", abs(metrics["gain_error_pct"]), MAX_GAIN_ERROR_PCT, "%"),
        Check("abs_output_offset_V", abs(out_offset), MAX_OUTPUT_OFFSET_V, "V"),
    ]
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(11.5, 7.5))
        (ax, ax_ac), (ax_g, ax_t) = axes
        ax.plot(i_in * 1e6, v_out, lw=2, label=f"gain_chain ({model}, ngspice)")
        ax.plot(i_in * 1e6, ideal, "--", label=f"eq. 8: G R_load I_read, G = {g_eq8:.4g}")
        ax.axvspan(i_in[lo] * 1e6, i_in[hi] * 1e6, alpha=0.1, label="linear range (gain within 5 %)")
        ax.set_ylim(v["vss"] - 0.05, v["vdd"] + 0.05)
        ax.set_ylabel("V(out) (V)")
        ax.set_title(f"DC: gain error {metrics['gain_error_pct']:+.2f} %, output offset "
                     f"{out_offset * 1e3:.2f} mV (trim {trim_used * 1e3:.4f} mV)", fontsize=9)
        ax.legend(fontsize=8)
        ax_g.plot(i_in * 1e6, np.gradient(v_out, i_in) / v_per_a, lw=2)
        ax_g.axhspan(1 - LINEAR_TOL, 1 + LINEAR_TOL, alpha=0.1)
        ax_g.set_ylim(0, 1.3)
        ax_g.set_xlabel("I_read (uA)")
        ax_g.set_ylabel("incremental gain / eq. 8")
        ax_ac.loglog(freq, mag / v["r_load"], lw=2)
        ax_ac.axhline(g_eq8, ls="--", lw=0.8)
        ax_ac.axvline(f_3db, ls=":", lw=0.8)
        ax_ac.set_xlabel("frequency (Hz)")
        ax_ac.set_ylabel("|V(out) / (R_load I_read)|")
        ax_ac.set_title(f"AC: -3 dB at {f_3db / 1e6:.2f} MHz", fontsize=9)
        ax_t.plot((t - T_STEP_S) * 1e9, (y - y0) / step, lw=2, label=f"step {ideal_step * 1e3:.0f} mV (ideal)")
        for key, t_pulse in PULSE_WIDTHS_S.items():
            ax_t.axvline(t_pulse * 1e9, ls=":", color="r", lw=0.8)
            ax_t.text(t_pulse * 1e9, 0.05, f" {key}", fontsize=8, color="r")
        ax_t.set_xscale("symlog", linthresh=1.0)
        ax_t.set_xlabel("time after the I_read step (ns)")
        ax_t.set_ylabel("fraction of the final step")
        ax_t.set_title(f"step: 1 % settling {metrics['settling_1pct_s'] * 1e9:.1f} ns", fontsize=9)
        ax_t.legend(fontsize=8)
        return save_figure(fig, out_dir / "gain_chain_transfer.png", curves_csv=True)

    return Characterization(block="gain_chain", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=result.engine, plot=plot)
