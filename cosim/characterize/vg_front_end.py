"""Characterization of ``vg_front_end`` against its analytic model.

Model: the column is a Norton source I_sc || G_col; the front end presents G_in = gm (1 + A) at
``col``, so it takes f = G_in/(G_in + G_col) of I_sc, and the mirrors give
I(out) = mirror_ratio * mirror_gain * f * I_sc. The bench (vg_front_end_tb.cir.j2) measures:

- DC (sweep of I_sc over +-i_fs): f from the common gate's drain current (0 V probe ``v_cg``),
  the transfer I(out)/I_sc at 0 and its deviation from a line, the transfer into the neuron's
  r_load (copy ``xrl``) against the output-resistance model R_out/(R_out + r_load);
- AC (1 A into col): G_in = Re(1/V(col)) - G_col at 1 kHz, the transfer and f against frequency;
  R_out from copy ``xro``;
- operating point: the column node and the current it draws from G_col with the trim in use and
  untrimmed (copy ``xun``), the output current at I_sc = 0, supply current and power;
  the trims are solved on ``xdut`` by one Newton step of the operating-point search:
  V(col) = alpha (v_trim - v_trim*), alpha = f (to A/(A+1)), so v_trim* = v_trim - V(col)/f; the
  output trim from the output current, corrected for the column current the v_trim step moves;
  with ``auto_cal`` = 1 the search is iterated (CAL_PASSES operating points) before measuring;
- transient (I_sc step 0 -> i_step at 1 ns): f after 5 ns, the output's 1 % settling time, the
  error left at 5 ns and at the co-simulation's read instant (90 % of it), the same into r_load;
- noise (.noise, input-referred to the Norton current): density at 0.1 / 1 / 10 / 100 MHz, its
  voltage equivalent S_in/G_col (the booster's e_n), the rms over [F_NOISE_MIN, 1/(2T)] for
  T = 5 ns and 200 ns, in amperes and in units of z at V_source = 1 mV and 0.3 V, beside the
  column's own thermal noise sqrt(4 k T G_col).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.vg_front_end import (T_STEP_S, design, nominal_fraction, nominal_transfer, trim_names,
                                          trim_values)
from circuits.device import FOUR_KT_J, PULSE_WIDTHS_S
from circuits.hardware import HardwareModel
from circuits.netlist import Op
from circuits.render import render
from cosim.characterize import Characterization, Check, mark_calibrated
from cosim.characterize.measures import bode_metrics, integrated_rms, settling_time

BLOCK = "vg_front_end"
# Limits: what the design achieves (docs/blocks/vg_front_end.md), not what the paper would need.
MIN_FRACTION_DC = 0.65            # delivered share of the column current at DC
MAX_FRACTION_MODEL_ERROR = 0.005  # |f measured - G_in/(G_in + G_col)| (absolute)
MAX_OFFSET_Z = 0.01               # trimmed offsets (column current drawn from G_col; output at I_sc = 0), units of z
MAX_NONLINEARITY_PCT = 1.0        # DC transfer over +-i_fs (into 0 V, into r_load): worst deviation from a line, % of span
MAX_LOAD_MODEL_ERROR = 0.01       # |transfer into r_load / transfer into 0 V - R_out/(R_out + r_load)|
T_SAMPLE_SETTLED_S = 200e-9       # the settled co-simulation sample; 1 % settling within half of it
SETTLING_FRACTION_OF_SAMPLE = 0.5
READ_FRACTION = 0.9               # the co-simulation harness reads at 90 % of a sample (docs/cosim.md)
NOISE_FREQUENCIES_HZ = (1e5, 1e6, 1e7, 1e8)
NOISE_SAMPLE_TIMES_S = {"5ns": 5e-9, "200ns": 200e-9}
F_NOISE_MIN_HZ = 1e3              # lower end of the integrated noise (a trim or CDS refresh every ~1 ms)
V_SOURCES_V = {"1mV": 1e-3, "300mV": 0.3}  # read voltages the noise is stated at in units of z
CAL_PASSES = 4


def _interp_log(freq: np.ndarray, y: np.ndarray, f: float) -> float:
    return float(np.exp(np.interp(np.log(f), np.log(freq), np.log(np.abs(y)))))


def _solve_trims(values: Mapping[str, float], op: Mapping[str, np.ndarray], fraction: float,
                 out_per_cg: float) -> tuple[float, float]:
    """(v_trim, i_out_trim) that null V(col) and I(out) of xdut, from its operating point: one Newton
    step (V(col) = fraction (v_trim - v_trim*); I(out) falls by out_per_cg per ampere more through the
    common gate, and the v_trim step moves V(col) G_col of column current back through it)."""
    v_trim, i_out_trim = trim_values(values)
    v_col = float(op["v(col)"][0])
    i_out = float(op["i(v_load)"][0])
    return v_trim - v_col / fraction, i_out_trim + i_out + out_per_cg * v_col * values["g_col"]


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    overrides = dict(overrides or {})
    netlist = render(BLOCK, overrides, kind="testbench")
    calibrated: dict[str, float] = {}
    if netlist.values["auto_cal"] >= 0.5:
        v_name, i_name = trim_names(netlist.values)
        for _ in range(CAL_PASSES):
            v = netlist.values
            op = engine.run(netlist.circuit, [Op()], timeout_s=60).plot("op").vectors
            fraction = nominal_fraction(v["g_col"])
            v_trim, i_out_trim = _solve_trims(v, op, fraction, nominal_transfer(v["mirror_ratio"], v["g_col"]) / fraction)
            calibrated = {v_name: v_trim, i_name: i_out_trim}
            netlist = render(BLOCK, {**overrides, **calibrated}, kind="testbench")
    return mark_calibrated(_measure(engine, netlist), calibrated)


def _measure(engine, netlist) -> Characterization:
    v = netlist.values
    d = design(v)
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=300)
    g_col, ratio = v["g_col"], v["mirror_ratio"]
    hw = HardwareModel(v["w_max"])
    i_per_z = v["v_source"] * hw.scale_S  # column current per unit z at v_source

    # ---- DC sweep: fraction, transfer, linearity, into the neuron's load
    dc = result.plot("dc").vectors
    i_sc = dc["sweep"]
    k0 = int(np.argmin(np.abs(i_sc)))
    i_cg = dc["i(v.xdut.v_cg)"]
    fraction_dc = float(-np.gradient(i_cg, i_sc)[k0])
    i_out = dc["i(v_load)"]
    transfer = float(np.gradient(i_out, i_sc)[k0])
    line = np.polyfit(i_sc, i_out, 1)
    span = float(np.ptp(i_out))
    nonlinearity = float(np.max(np.abs(i_out - np.polyval(line, i_sc))) / span * 100)
    incremental = np.gradient(i_out, i_sc) / transfer
    i_load = dc["v(out_rl)"] / v["r_load"]
    transfer_load = float(np.gradient(i_load, i_sc)[k0])
    load_line = np.polyfit(i_sc, i_load, 1)
    load_nonlinearity = float(np.max(np.abs(i_load - np.polyval(load_line, i_sc))) / np.ptp(i_load) * 100)
    load_incremental = np.gradient(i_load, i_sc) / transfer_load
    mirror_gain = transfer / (ratio * fraction_dc)

    # ---- AC: input conductance, transfer and fraction against frequency, output resistance
    ac = result.plot("ac").vectors
    freq = np.real(ac["frequency"])
    y_node = 1.0 / ac["v(col)"]
    g_in = float(np.real(y_node[0])) - g_col
    fraction_model = g_in / (g_in + g_col)
    h_transfer = ac["i(v_load)"]
    h_fraction = -ac["i(v.xdut.v_cg)"]
    bode = bode_metrics(freq, h_transfer)
    r_out = float(1.0 / np.abs(ac["i(v_ro)"][0]))
    load_model = r_out / (r_out + v["r_load"])

    # ---- operating point: offsets, trims, supply
    op = result.plot("op").vectors
    v_col = float(op["v(col)"][0])
    v_col_untrimmed = float(op["v(col_un)"][0])
    i_out_0 = float(op["i(v_load)"][0])
    v_trim_used, i_out_trim_used = trim_values(v)
    v_trim_solved, i_out_trim_solved = _solve_trims(v, op, fraction_dc, ratio * mirror_gain)
    i_dd = float(-op["i(vvdd_m)"][0])
    i_ss = float(op["i(vvss_m)"][0])
    power = v["vdd"] * i_dd - v["vss"] * i_ss
    out_per_z = transfer * i_per_z  # output current per unit z at v_source

    # ---- transient: step of the Norton current
    tr = result.plot("tran").vectors
    t = tr["time"]
    y = tr["i(v_load)"]
    y0, y_end = float(np.interp(T_STEP_S, t, y)), float(y[-1])
    step_out = y_end - y0
    t_settle = settling_time(t, y, T_STEP_S, t[-1], y0, y_end)
    cg = tr["i(v.xdut.v_cg)"]
    cg0 = float(np.interp(T_STEP_S, t, cg))
    v_rl = tr["v(out_rl)"]
    rl0, rl_end = float(np.interp(T_STEP_S, t, v_rl)), float(v_rl[-1])
    t_settle_load = settling_time(t, v_rl, T_STEP_S, t[-1], rl0, rl_end)

    def settled_at(dt: float) -> float:
        return float((np.interp(T_STEP_S + dt, t, y) - y0) / step_out)

    # ---- noise, input-referred to the Norton current
    nz = result.plot("noise").vectors
    f_n, s_in = np.real(nz["frequency"]), nz["inoise_spectrum"]
    thermal = math.sqrt(FOUR_KT_J * g_col)

    metrics = {
        "g_col_S": g_col,
        "g_in_S": g_in,
        "input_resistance_ohm": 1.0 / g_in,
        "node_resistance_ohm": float(1.0 / np.real(y_node[0])),
        "fraction_dc": fraction_dc,
        "fraction_model": fraction_model,
        "fraction_nominal": nominal_fraction(g_col),
        "mirror_ratio": ratio,
        "mirror_gain": mirror_gain,
        "transfer_dc": transfer,
        "transfer_nominal": nominal_transfer(ratio, g_col),
        "transfer_per_ratio": transfer / ratio,
        "output_per_z_A": out_per_z,
        "nonlinearity_pct": nonlinearity,
        "transfer_at_minus_fs_rel": float(incremental[0]),
        "transfer_at_plus_fs_rel": float(incremental[-1]),
        "z_range_swept": float(v["i_fs"] / i_per_z),
        "f_3db_Hz": bode["f_3db_Hz"],
        "transfer_at_10MHz_rel": float(np.abs(np.interp(1e7, freq, h_transfer)) / np.abs(h_transfer[0])),
        "transfer_at_100MHz_rel": float(np.abs(np.interp(1e8, freq, h_transfer)) / np.abs(h_transfer[0])),
        "fraction_at_100MHz": float(np.abs(np.interp(1e8, freq, h_fraction))),
        "output_resistance_ohm": r_out,
        "load_resistance_ohm": v["r_load"],
        "load_fraction": transfer_load / transfer,
        "load_fraction_model": load_model,
        "load_nonlinearity_pct": load_nonlinearity,
        "load_transfer_at_minus_fs_rel": float(load_incremental[0]),
        "load_transfer_at_plus_fs_rel": float(load_incremental[-1]),
        "load_voltage_at_plus_fs_V": float(dc["v(out_rl)"][-1]),
        "v_col_trimmed_V": v_col,
        "offset_current_trimmed_A": v_col * g_col,
        "offset_trimmed_z": v_col * g_col / i_per_z,
        # the same subcircuit and trims, an earlier instance (xrl, no column current at the operating
        # point): how far ngspice solves identical instances apart at this node
        "v_col_instance_spread_V": float(op["v(col_rl)"][0]) - v_col,
        "v_col_untrimmed_V": v_col_untrimmed,
        "offset_current_untrimmed_A": v_col_untrimmed * g_col,
        "offset_untrimmed_z": v_col_untrimmed * g_col / i_per_z,
        "v_trim_used_V": v_trim_used,
        "v_trim_solved_V": v_trim_solved,
        "output_offset_A": i_out_0,
        "output_offset_z": i_out_0 / out_per_z,
        "output_offset_without_out_trim_A": i_out_0 + i_out_trim_used,
        "output_offset_untrimmed_A": float(op["i(v_load_un)"][0]),
        "i_out_trim_used_A": i_out_trim_used,
        "i_out_trim_solved_A": i_out_trim_solved,
        "output_quiescent_A": d["i_cancel"],
        "v_gate_V": float(op["v(xdut.g)"][0]),
        "v_cg_drain_V": float(op["v(xdut.d)"][0]),
        "v_nmirror_gate_V": float(op["v(xdut.e)"][0]),
        "supply_current_A": i_dd,
        "power_W": power,
        "step_A": v["i_step"],
        "step_z": v["i_step"] / i_per_z,
        "step_out_A": step_out,
        "settling_1pct_s": t_settle,
        "settling_1pct_load_s": t_settle_load,
        "settling_shortfall_5ns_s": max(0.0, t_settle - READ_FRACTION * PULSE_WIDTHS_S["5ns"]),
        "fraction_at_5ns": float(-(np.interp(T_STEP_S + PULSE_WIDTHS_S["5ns"], t, cg) - cg0) / v["i_step"]),
        "output_settled_at_5ns": settled_at(PULSE_WIDTHS_S["5ns"]),
        "step_error_at_read_5ns_pct": (1 - settled_at(READ_FRACTION * PULSE_WIDTHS_S["5ns"])) * 100,
        "load_settled_at_5ns": float((np.interp(T_STEP_S + PULSE_WIDTHS_S["5ns"], t, v_rl) - rl0) / (rl_end - rl0)),
        "column_thermal_noise_A_per_rtHz": thermal,
        "noise_equivalent_voltage_10MHz_V_per_rtHz": _interp_log(f_n, s_in, 1e7) / g_col,
    }
    for f in NOISE_FREQUENCIES_HZ:
        metrics[f"noise_{f / 1e6:g}MHz_A_per_rtHz".replace(".", "p")] = _interp_log(f_n, s_in, f)
    for key, T in NOISE_SAMPLE_TIMES_S.items():
        rms = integrated_rms(f_n, s_in, F_NOISE_MIN_HZ, 1 / (2 * T))
        metrics[f"noise_rms_{key}_A"] = rms
        metrics[f"thermal_rms_{key}_A"] = thermal * math.sqrt(1 / (2 * T) - F_NOISE_MIN_HZ)
        for vs_key, vs in V_SOURCES_V.items():
            metrics[f"noise_rms_{key}_z_{vs_key}"] = rms / (vs * hw.scale_S)

    units = {k: "1" for k in metrics}
    for k in metrics:
        for suffix, unit in (("_S", "S"), ("_ohm", "ohm"), ("_V", "V"), ("_A", "A"), ("_W", "W"), ("_s", "s"),
                             ("_Hz", "Hz"), ("_pct", "%"), ("_A_per_rtHz", "A/rtHz"), ("_V_per_rtHz", "V/rtHz")):
            if k.endswith(suffix):
                units[k] = unit
    units["transfer_dc"] = units["transfer_nominal"] = "A/A"

    settle_limit = SETTLING_FRACTION_OF_SAMPLE * T_SAMPLE_SETTLED_S
    checks = [
        Check("fraction_dc", fraction_dc, MIN_FRACTION_DC, "1", at_least=True),
        Check("fraction_model_error", abs(fraction_dc - fraction_model), MAX_FRACTION_MODEL_ERROR, "1"),
        Check("abs_offset_trimmed_z", abs(metrics["offset_trimmed_z"]), MAX_OFFSET_Z, "1"),
        Check("abs_output_offset_z", abs(metrics["output_offset_z"]), MAX_OFFSET_Z, "1"),
        Check("nonlinearity_pct", nonlinearity, MAX_NONLINEARITY_PCT, "%"),
        Check("load_model_error", abs(metrics["load_fraction"] - load_model), MAX_LOAD_MODEL_ERROR, "1"),
        Check("load_nonlinearity_pct", load_nonlinearity, MAX_NONLINEARITY_PCT, "%"),
        Check("settling_1pct_s", t_settle, settle_limit, "s"),
    ]
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(12.0, 8.0))
        (ax_dc, ax_ac), (ax_t, ax_n) = axes
        ax_dc.plot(i_sc * 1e6, i_out * 1e9, lw=2, label=f"I(out) into 0 V ({model} booster)")
        ax_dc.plot(i_sc * 1e6, i_load * 1e9, lw=1.5, label=f"into r_load {v['r_load'] / 1e3:.0f} kohm")
        ax_dc.plot(i_sc * 1e6, ratio * i_sc * 1e9, ":", label=f"mirror_ratio x I_sc (ratio {ratio:.4g})")
        ax_dc.set_xlabel("column (Norton) current I_sc (uA)")
        ax_dc.set_ylabel("output current (nA)")
        ax_dc.set_title(f"DC: f = {fraction_dc:.4f} (G_in/(G_in+G_col) = {fraction_model:.4f}), "
                        f"transfer {transfer:.4g} A/A, nonlinearity {nonlinearity:.2f} %", fontsize=9)
        ax_dc.legend(fontsize=8)
        ax_ac.semilogx(freq, np.abs(h_fraction), lw=2, label="f: common-gate current / I_sc")
        ax_ac.semilogx(freq, np.abs(h_transfer) / ratio, lw=1.5, label="I(out) / (mirror_ratio I_sc)")
        ax_ac.axhline(fraction_model, ls=":", lw=0.8)
        ax_ac.set_xlabel("frequency (Hz)")
        ax_ac.set_ylabel("fraction")
        ax_ac.set_title(f"AC: G_in {g_in:.2f} S vs G_col {g_col:.4g} S; "
                        f"transfer -3 dB at {bode['f_3db_Hz'] / 1e6:.0f} MHz", fontsize=9)
        ax_ac.legend(fontsize=8)
        tt = (t - T_STEP_S) * 1e9
        ax_t.plot(tt, (y - y0) / step_out, lw=2, label="I(out), 0 V load")
        ax_t.plot(tt, (v_rl - rl0) / (rl_end - rl0), lw=1.5, label="into r_load || c_load")
        ax_t.plot(tt, -(cg - cg0) / v["i_step"] / fraction_dc, lw=1, label="common-gate current / final")
        for key, t_pulse in PULSE_WIDTHS_S.items():
            ax_t.axvline(t_pulse * 1e9, ls=":", color="r", lw=0.8)
            ax_t.text(t_pulse * 1e9, 0.05, f" {key}", fontsize=8, color="r")
        ax_t.set_xlim(-1, min(tt[-1], 40))
        ax_t.set_xlabel("time after the I_sc step (ns)")
        ax_t.set_ylabel("fraction of the final step")
        ax_t.set_title(f"step {v['i_step'] * 1e6:.3g} uA: 1 % settling {t_settle * 1e9:.2f} ns "
                       f"(into r_load {t_settle_load * 1e9:.2f} ns)", fontsize=9)
        ax_t.legend(fontsize=8, loc="lower right")
        ax_n.loglog(f_n, s_in, lw=2, label="input-referred, front end")
        ax_n.axhline(thermal, ls="--", lw=0.8, label=f"column thermal sqrt(4kTG_col) {thermal * 1e9:.2f} nA/rtHz")
        for vs_key, vs in V_SOURCES_V.items():
            ax_n.axhline(vs * hw.scale_S, ls=":", lw=0.8, color="k")
            ax_n.text(f_n[0], vs * hw.scale_S * 1.15, f" 1 z at {vs_key} (A)", fontsize=8)
        ax_n.set_xlabel("frequency (Hz)")
        ax_n.set_ylabel("A/sqrtHz")
        ax_n.set_title(f"noise: {metrics['noise_10MHz_A_per_rtHz'] * 1e9:.1f} nA/rtHz at 10 MHz "
                       f"(= {metrics['noise_equivalent_voltage_10MHz_V_per_rtHz'] * 1e9:.2f} nV/rtHz x G_col)",
                       fontsize=9)
        ax_n.legend(fontsize=8, loc="upper right")
        return save_figure(fig, out_dir / f"{BLOCK}_transfer.png", curves_csv=True)

    return Characterization(block=BLOCK, parameters=dict(v), metrics=metrics, units=units, checks=checks,
                            engine=result.engine, plot=plot)
