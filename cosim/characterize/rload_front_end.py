"""Characterization of ``rload_front_end`` against eq. 9 on the loaded input.

Model: the column is a Norton source I_sc || G_col on the voltage neuron's R_load (1 ohm); the
block sets eq. 8's gain for G_col and V_source, so V(outp) - V(outn) = A tanh(z/2) with
z = I_sc / (v_source scale) and the chain output V(vread) = v_read_scale z / lambda_circuit. The
bench (rload_front_end_tb.cir.j2) and the runs made here measure:

- DC (sweep of I_sc over +-z_sweep units of z): V(outp) - V(outn) against A tanh(z/2), A fitted
  (deviation in % of the swing, as voltage_neuron), and a free tan-sigmoid fit; the chain output
  against v_read_scale z / lambda_circuit;
- the trim search (:func:`circuits.blocks.rload_front_end.calibration_step`, one run of its operating
  point and +-1 z): the chain output offset at I_sc = 0, the transimpedance against the design
  (gain error), and the trim and a0 that the search would step to (``*_solved`` against ``*_used``);
  ``auto_cal`` = 1 first iterates it (:func:`circuits.blocks.rload_front_end.solve_trims`) and then
  measures with the values found;
- offsets: the block's output at I_sc = 0 with the trim in use, in volts and units of z; untrimmed
  (a run with the trim at 0: the chain rails, and the servo copy gives the input offset it would
  need, in volts and units of z); the sensitivity of the chain output to the trim (a run with the
  trim 1 nV off);
- the gain at the weight bounds of G_col (5.74 / 8.39 S, the block's gain set for them) with the
  trims in use (solved at the default G_col): gain error and offset there;
- transient (I_sc step 0 -> z_step at 1 ns): 1 % settling of y, the error left at 0.5 ns, 5 ns and
  the settled co-simulation's 200 ns, and at the harness's read instants (90 % of a sample);
- noise (.noise at v(outp, outn), input-referred to the Norton current, the column noiseless):
  density at 0.1 / 1 / 10 / 100 MHz and its voltage equivalent e_n = sqrt(S_in^2 - 4kT/R_load) /
  (G_col + 1/R_load) (what cosim.cosimulation.read_path's noise model takes), the rms over
  [F_NOISE_MIN_HZ, 1/(2T)] for T = 0.5 / 5 / 200 ns, in amperes and in units of z at V_source = 1 mV
  and 0.3 V, beside the column's own thermal noise sqrt(4kT G_col).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks import rload_front_end as rf
from circuits.blocks.gain_chain import design as chain_design
from circuits.blocks.voltage_neuron import attenuation
from circuits.device import FOUR_KT_J, PAPER, PULSE_WIDTHS_S
from circuits.hardware import HardwareModel
from circuits.netlist import Op
from circuits.render import render
from cosim.characterize import Characterization, Check, mark_calibrated
from cosim.characterize.fitting import fit_tan_sigmoid
from cosim.characterize.measures import integrated_rms, settling_time
from cosim.presets import PRESETS

BLOCK = "rload_front_end"
# Limits: what the block achieves (docs/blocks/rload_front_end.md).
MAX_DEVIATION_PCT = 3.0        # V(outp)-V(outn) vs A tanh(z/2), % of the swing (issue 4, as voltage_neuron)
MAX_OFFSET_Z = 0.01            # output at I_sc = 0 with the calibrated trim, units of z
MAX_GAIN_ERROR_PCT = 0.01      # chain transimpedance vs the design at the calibrated a0_eff
MAX_GAIN_ERROR_BOUNDS_PCT = 0.5  # the same at the G_col bounds with the default's trims: the gain tracks sum w
TRIM_PROBE_V = 1e-9            # the trim offset of the sensitivity run
READ_FRACTION = 0.9            # the co-simulation harness reads at 90 % of a sample (docs/cosim.md)
#: Sample times the step and the noise are stated at: the paper's pulses and the settled co-simulation.
SAMPLE_TIMES_S = {**{key.replace(".", "p"): t for key, t in PULSE_WIDTHS_S.items()},
                  "200ns": PRESETS["fig7b_settled"].t_sample_s}
NOISE_FREQUENCIES_HZ = (1e5, 1e6, 1e7, 1e8)
F_NOISE_MIN_HZ = 1e3           # lower end of the integrated noise (a trim refresh every ~1 ms)
V_SOURCES_V = {"1mV": 1e-3, "300mV": 0.3}  # read voltages the noise is stated at in units of z
KT4 = FOUR_KT_J


def _interp_log(freq: np.ndarray, y: np.ndarray, f: float) -> float:
    return float(np.exp(np.interp(np.log(f), np.log(freq), np.log(np.abs(y)))))


def _calibration_run(engine, overrides: Mapping[str, object]) -> tuple[dict, dict]:
    """(values, calibration_step) of one run of the trim search's analyses at these overrides."""
    netlist = render(BLOCK, overrides, kind="testbench")
    result = engine.run(netlist.circuit, list(rf.calibration_analyses(netlist.values)), timeout_s=60)
    return dict(netlist.values), rf.calibration_step(netlist.values, result.plot("op").vectors,
                                                     result.plot("dc").vectors)


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    overrides = dict(overrides or {})
    values = rf.BLOCK.resolve(overrides)
    calibrated: dict = {}
    if values["auto_cal"] >= 0.5:
        solved = rf.solve_trims(lambda text, analyses: engine.run(text, analyses, timeout_s=60), overrides)
        calibrated = {k: solved[k] for k in rf.calibration_names(values)}
    return mark_calibrated(_measure(engine, {**overrides, **calibrated}), calibrated)


def _measure(engine, overrides: Mapping[str, object]) -> Characterization:
    netlist = render(BLOCK, overrides, kind="testbench")
    v = netlist.values
    d = rf.design(v)
    trim_name, a0_name = rf.calibration_names(v)
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=300)
    lam = PAPER.lambda_circuit
    i_per_z = d["i_per_z"]
    vread_per_z = v["v_read_scale"] / lam      # designed chain output per unit z
    g_total = 1.0 / d["r_parallel"]            # G_col + 1/R_load: input current per volt at iin

    # ---- DC: eq. 9 on the loaded input
    dc = result.plot("dc").vectors
    i_sc = dc["sweep"]
    z = i_sc / i_per_z
    v_out = dc["v(outp)"] - dc["v(outn)"]
    y_ideal = np.tanh(z / 2)
    a_eq9 = float(np.dot(v_out, y_ideal) / np.dot(y_ideal, y_ideal))
    swing = float(v_out.max() - v_out.min())
    dev = v_out - a_eq9 * y_ideal
    a_fit, lam_fit, dev_fit = fit_tan_sigmoid(z / lam, v_out)  # lambda per volt of the paper's V_read
    chain_err = dc["v(vread)"] - vread_per_z * z

    # ---- trim search at the values in use: offset, gain, solved trim and a0
    _, cal = _calibration_run(engine, v)
    op = result.plot("op").vectors
    out_offset = float(op["v(outp)"][0] - op["v(outn)"][0])
    vread_0 = float(op["v(vread)"][0])

    # ---- untrimmed, and the trim 1 nV off: operating points
    def op_at(changes):
        n = render(BLOCK, {**v, **changes}, kind="testbench")
        return engine.run(n.circuit, [Op()], timeout_s=60).plot("op").vectors

    un = op_at({trim_name: 0.0})
    probe = op_at({trim_name: v[trim_name] + TRIM_PROBE_V})
    sensitivity = (float(probe["v(vread)"][0]) - vread_0) / TRIM_PROBE_V  # V of chain output per V of trim
    v_null_untrimmed = float(un["v(in_os)"][0])

    # ---- the G_col bounds, with the trims in use
    bounds = {}
    for tag, g in zip(("min", "max"), rf.G_COL_BOUNDS_S):
        _, bounds[tag] = _calibration_run(engine, {**v, "g_col": g})

    # ---- transient: z step
    tr = result.plot("tran").vectors
    t = tr["time"]
    y = tr["v(y_tr)"] / a_eq9
    y0, y_end = float(np.interp(rf.T_STEP_S, t, y)), float(y[-1])
    step_y = y_end - y0
    t_settle = settling_time(t, y, rf.T_STEP_S, t[-1], y0, y_end)
    late = t >= t[-1] - 0.02 * (t[-1] - rf.T_STEP_S)
    if float(np.ptp(y[late])) > 0.01 * abs(step_y):  # the final value itself not settled yet
        t_settle = float("inf")

    def error_after(dt: float) -> float:
        return float((y_end - np.interp(rf.T_STEP_S + dt, t, y)) / step_y * 100)

    # ---- noise, input-referred to the Norton current
    nz = result.plot("noise").vectors
    f_n, s_in = np.real(nz["frequency"]), np.real(nz["inoise_spectrum"])
    r_load_thermal = math.sqrt(KT4 / rf.R_LOAD_OHM)
    column_thermal = math.sqrt(KT4 * v["g_col"])
    hw = HardwareModel(v["w_max"])

    metrics = {
        "g_col_S": v["g_col"],
        "v_source_V": v["v_source"],
        "load_factor": d["load_factor"],
        "share_into_r_load": 1.0 / d["load_factor"],
        "neuron_w_max": d["neuron_w_max"],
        "chain_gain": chain_design(rf.chain_values(v))["g_total"],
        "input_resistance_ohm": d["r_parallel"],
        "current_per_z_A": i_per_z,
        "transimpedance_design_V_per_A": d["transimpedance"],
        "z_min": float(z.min()), "z_max": float(z.max()),
        "A_V": a_eq9,
        "y_V_nominal": rf.BLOCK.scales(v)["y_V"],
        "A_error_pct": (a_eq9 / rf.BLOCK.scales(v)["y_V"] - 1) * 100,
        "max_deviation_eq9_pct": float(np.max(np.abs(dev)) / swing * 100),
        "rms_deviation_eq9_pct": float(np.sqrt(np.mean(dev ** 2)) / swing * 100),
        "lambda_fit": lam_fit,
        "A_fit_V": a_fit,
        "max_deviation_fit_pct": dev_fit,
        "output_swing_V": swing,
        "chain_max_error_V": float(np.max(np.abs(chain_err))),
        "pair_attenuation": attenuation(v),
        # gain and trims (the trim search's run)
        "gain_error_pct": cal["gain_error_pct"],
        "a0_eff_used": v[a0_name],
        "a0_eff_solved": cal[a0_name],
        "v_trim_used_V": v[trim_name],
        "v_trim_solved_V": cal[trim_name],
        "v_trim_servo_V": cal["servo_trim_V"],
        # offsets at I_sc = 0
        "chain_output_offset_V": vread_0,
        "output_offset_V": out_offset,
        "output_offset_z": 2 * math.atanh(max(-0.999999, min(0.999999, out_offset / a_eq9))),
        "chain_output_offset_z": vread_0 / vread_per_z,
        "chain_output_offset_untrimmed_V": float(un["v(vread)"][0]),
        "output_offset_untrimmed_V": float(un["v(outp)"][0] - un["v(outn)"][0]),
        "offset_input_untrimmed_V": -v_null_untrimmed,
        "offset_untrimmed_A": -v_null_untrimmed * g_total,
        "offset_untrimmed_z": -v_null_untrimmed * g_total / i_per_z,
        "trim_sensitivity_V_per_nV": sensitivity * 1e-9,
        "trim_sensitivity_z_per_nV": sensitivity * 1e-9 / vread_per_z,
        # the G_col bounds with the trims in use
        **{f"g_col_{tag}_S": g for tag, g in zip(("min", "max"), rf.G_COL_BOUNDS_S)},
        **{f"gain_error_at_g_col_{tag}_pct": bounds[tag]["gain_error_pct"] for tag in bounds},
        **{f"offset_at_g_col_{tag}_z": bounds[tag]["residual_offset_V"] / vread_per_z for tag in bounds},
        **{f"v_trim_solved_at_g_col_{tag}_V": bounds[tag][trim_name] for tag in bounds},
        # transient
        "z_step": v["z_step"],
        "y_step": step_y,
        "y_step_ideal": math.tanh(v["z_step"] / 2),
        "settling_1pct_s": t_settle,
        # noise
        "column_thermal_noise_A_per_rtHz": column_thermal,
        "r_load_thermal_noise_A_per_rtHz": r_load_thermal,
        "supply_current_A": float(-op["i(vvdd_m)"][0]),
    }
    for key, t_sample in SAMPLE_TIMES_S.items():
        metrics[f"step_error_at_{key}_pct"] = error_after(t_sample)
        metrics[f"step_error_at_read_{key}_pct"] = error_after(READ_FRACTION * t_sample)
        metrics[f"settling_shortfall_{key}_s"] = max(0.0, t_settle - READ_FRACTION * t_sample)
    for f in NOISE_FREQUENCIES_HZ:
        s = _interp_log(f_n, s_in, f)
        tag = f"{f / 1e6:g}MHz".replace(".", "p")
        metrics[f"noise_{tag}_A_per_rtHz"] = s
        metrics[f"noise_equivalent_voltage_{tag}_V_per_rtHz"] = math.sqrt(max(s * s - KT4 / rf.R_LOAD_OHM, 0.0)) / g_total
    for key, t_sample in SAMPLE_TIMES_S.items():
        rms = integrated_rms(f_n, s_in, F_NOISE_MIN_HZ, 1 / (2 * t_sample))
        metrics[f"noise_rms_{key}_A"] = rms
        for vs_key, vs in V_SOURCES_V.items():
            metrics[f"noise_rms_{key}_z_{vs_key}"] = rms / (vs * hw.scale_S)

    units = {k: "1" for k in metrics}
    for k in metrics:
        for suffix, unit in (("_S", "S"), ("_ohm", "ohm"), ("_V", "V"), ("_A", "A"), ("_s", "s"), ("_pct", "%"),
                             ("_A_per_rtHz", "A/rtHz"), ("_V_per_rtHz", "V/rtHz"), ("_V_per_A", "V/A")):
            if k.endswith(suffix):
                units[k] = unit
    units.update({"chain_gain": "V/V", "a0_eff_used": "V/V", "a0_eff_solved": "V/V", "lambda_fit": "1/V", "y_V_nominal": "V",
                  "trim_sensitivity_V_per_nV": "V", "trim_sensitivity_z_per_nV": "1"})

    checks = [
        Check("max_deviation_eq9_pct", metrics["max_deviation_eq9_pct"], MAX_DEVIATION_PCT, "%"),
        Check("abs_output_offset_z", abs(metrics["output_offset_z"]), MAX_OFFSET_Z, "1"),
        Check("abs_gain_error_pct", abs(metrics["gain_error_pct"]), MAX_GAIN_ERROR_PCT, "%"),
        *(Check(f"abs_gain_error_at_g_col_{tag}_pct", abs(metrics[f"gain_error_at_g_col_{tag}_pct"]),
                MAX_GAIN_ERROR_BOUNDS_PCT, "%") for tag in bounds),
    ]
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, axes = new_figure(2, 2, size=(12.0, 8.0))
        (ax_dc, ax_err), (ax_t, ax_n) = axes
        ax_dc.plot(z, v_out / a_eq9, lw=2, label=f"circuit ({model}), G_col {v['g_col']:.4g} S: V_neuron / A")
        ax_dc.plot(z, y_ideal, "--", label="eq. 9: tanh(z/2)")
        ax_dc.set_xlabel("z = I_sc / (V_source scale)")
        ax_dc.set_ylabel("y")
        ax_dc.set_title(f"DC, loaded input (R_load gets {1 / d['load_factor']:.3f} of I_sc)\nA = "
                        f"{a_eq9 * 1e3:.1f} mV per unit y, max deviation {metrics['max_deviation_eq9_pct']:.2f} %",
                        fontsize=9)
        ax_dc.legend(fontsize=8)
        ax_err.plot(z, dev / swing * 100, lw=1.5, label="deviation from A tanh(z/2), % of swing")
        ax_err.axhline(MAX_DEVIATION_PCT, color="r", lw=0.8)
        ax_err.axhline(-MAX_DEVIATION_PCT, color="r", lw=0.8)
        ax_err.set_xlabel("z")
        ax_err.set_ylabel("% of swing")
        ax_err.set_title(f"gain error {metrics['gain_error_pct']:+.4f} % (at G_col {rf.G_COL_BOUNDS_S[0]:.2f} / "
                         f"{rf.G_COL_BOUNDS_S[1]:.2f} S: {metrics['gain_error_at_g_col_min_pct']:+.3f} / "
                         f"{metrics['gain_error_at_g_col_max_pct']:+.3f} %)\noffset {metrics['output_offset_z']:+.2g} z "
                         f"trimmed, {metrics['offset_untrimmed_z']:.3g} z untrimmed", fontsize=9)
        ax_err.legend(fontsize=8)
        tt = (t - rf.T_STEP_S) * 1e9
        ax_t.plot(tt, (y - y0) / step_y, lw=2, label=f"y, step of {v['z_step']:g} z")
        for key, t_sample in SAMPLE_TIMES_S.items():
            ax_t.axvline(t_sample * 1e9, ls=":", color="r", lw=0.8)
            ax_t.text(t_sample * 1e9, 0.05, f" {key.replace('p', '.')}", fontsize=8, color="r")
        ax_t.set_xscale("symlog", linthresh=1.0)
        ax_t.set_xlabel("time after the I_sc step (ns)")
        ax_t.set_ylabel("fraction of the final step")
        ax_t.set_title(f"step: 1 % settling {t_settle * 1e9:.1f} ns", fontsize=9)
        ax_t.legend(fontsize=8)
        ax_n.loglog(f_n, s_in, lw=2, label="input-referred (A/rtHz), front end")
        ax_n.axhline(column_thermal, ls="--", lw=0.8, label=f"column thermal {column_thermal * 1e9:.2f} nA/rtHz")
        for vs_key, vs in V_SOURCES_V.items():
            ax_n.axhline(vs * hw.scale_S, ls=":", lw=0.8, color="k")
            ax_n.text(f_n[0], vs * hw.scale_S * 1.15, f" 1 z at {vs_key} (A)", fontsize=8)
        ax_n.set_xlabel("frequency (Hz)")
        ax_n.set_ylabel("A/sqrtHz")
        ax_n.set_title(f"noise: {metrics['noise_10MHz_A_per_rtHz'] * 1e9:.1f} nA/rtHz at 10 MHz = e_n "
                       f"{metrics['noise_equivalent_voltage_10MHz_V_per_rtHz'] * 1e9:.2f} nV/rtHz x "
                       f"(G_col + 1/R_load)", fontsize=9)
        ax_n.legend(fontsize=8, loc="upper right")
        return save_figure(fig, out_dir / f"{BLOCK}_transfer.png", curves_csv=True)

    return Characterization(block=BLOCK, parameters=dict(v), metrics=metrics, units=units, checks=checks,
                            engine=result.engine, plot=plot)
