"""Characterization of ``voltage_neuron`` against paper eq. 9 (Fig. 3(b)).

DC sweep of I_read over +-i_sweep. The analytic curve: y = tanh(z/2) with
z = lambda_circuit G R_load I_read (G = eq. 8 at w_max; lambda_circuit = 6), i.e.
2/(1+exp(-lambda_circuit V_read)) - 1. The circuit's V(outp)-V(outn) is compared
with A tanh(z/2), A fitted (the output scale, volts per unit y; the block states
the nominal pair_i_bias pair_r_load); deviation in % of the measured swing.
A free fit of A tanh(lambda_fit G R_load I_read / 2) gives the effective
lambda_circuit (per volt of the paper's V_read).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.gain_chain import design
from circuits.blocks.gain_chain import BLOCK as CHAIN
from circuits.blocks.voltage_neuron import BLOCK, attenuation, chain_values
from circuits.render import render
from cosim.characterize import Characterization, Check
from cosim.characterize.fitting import fit_tan_sigmoid, tan_sigmoid
from circuits.device import PAPER

MAX_DEVIATION_PCT = 3.0   # issue 4: V_neuron vs eq. 9 within 3 % of the swing
MAX_OFFSET_PCT = 1.0      # output at I_read = 0 within 1 % of the swing (offset trim working)


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("voltage_neuron", overrides, kind="testbench")
    v = netlist.values
    result = engine.run(netlist.circuit, netlist.analyses, timeout_s=300)
    chain = design(CHAIN.resolve(chain_values(v)))
    g_eq8 = chain["g_total"] / v["v_read_scale"]          # the paper's gain (V_read per R_load I_read)
    r_load = chain["r_load"]
    lam = PAPER.lambda_circuit

    dc = result.plot("dc").vectors
    i_in = dc["sweep"]
    v_out = dc["v(outp)"] - dc["v(outn)"]
    v_read = g_eq8 * r_load * i_in                          # the paper's V_read (analytic)
    z = lam * v_read
    y_ideal = np.tanh(z / 2)
    a_eq9 = float(np.dot(v_out, y_ideal) / np.dot(y_ideal, y_ideal))  # least-squares A, lambda fixed
    swing = float(v_out.max() - v_out.min())
    dev = v_out - a_eq9 * y_ideal
    a_fit, lam_fit, dev_fit = fit_tan_sigmoid(v_read, v_out)
    vread_node = dc["v(vread)"]
    chain_err = vread_node - v["v_read_scale"] * v_read
    op = result.plot("op").vectors
    offset = float(op["v(outp)"][0] - op["v(outn)"][0])
    y_nominal = BLOCK.scales(v)["y_V"]

    metrics = {
        "gain_eq8": g_eq8,
        "chain_gain": chain["g_total"],
        "v_read_scale": v["v_read_scale"],
        "pair_attenuation": attenuation(v),
        "i_read_per_z_A": 1.0 / (lam * g_eq8 * r_load),
        "z_min": float(z.min()), "z_max": float(z.max()),
        "A_V": a_eq9,
        "y_V_nominal": y_nominal,
        "A_error_pct": (a_eq9 / y_nominal - 1) * 100,
        "max_deviation_eq9_pct": float(np.max(np.abs(dev)) / swing * 100),
        "rms_deviation_eq9_pct": float(np.sqrt(np.mean(dev ** 2)) / swing * 100),
        "lambda_fit": lam_fit,
        "A_fit_V": a_fit,
        "max_deviation_fit_pct": dev_fit,
        "output_swing_V": swing,
        "output_offset_V": offset,
        "chain_max_error_V": float(np.max(np.abs(chain_err))),
        "supply_current_A": float(-op["i(vvdd)"][0]),
    }
    units = {"gain_eq8": "V/V", "chain_gain": "V/V", "v_read_scale": "1", "pair_attenuation": "1",
             "i_read_per_z_A": "A", "z_min": "1", "z_max": "1", "A_V": "V", "y_V_nominal": "V",
             "A_error_pct": "%", "max_deviation_eq9_pct": "%", "rms_deviation_eq9_pct": "%",
             "lambda_fit": "1/V", "A_fit_V": "V", "max_deviation_fit_pct": "%", "output_swing_V": "V",
             "output_offset_V": "V", "chain_max_error_V": "V", "supply_current_A": "A"}
    checks = [
        Check("max_deviation_eq9_pct", metrics["max_deviation_eq9_pct"], MAX_DEVIATION_PCT, "%"),
        Check("abs_output_offset_pct", abs(offset) / swing * 100, MAX_OFFSET_PCT, "%"),
    ]
    model = "opamp_macro" if v["opamp_macro"] >= 0.5 else "opamp"

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, (ax, ax_err) = new_figure(2, 1, height_ratios=(3, 1), sharex=True)
        ax.plot(i_in * 1e6, v_out / a_eq9, lw=2, label=f"circuit ({model}, PTM 65 nm): V_neuron / A")
        ax.plot(i_in * 1e6, y_ideal, "--", label=f"eq. 9: tanh(lambda G R_load I_read / 2), G = {g_eq8:.4g}")
        ax.plot(i_in * 1e6, tan_sigmoid(v_read, 1.0, lam_fit) * a_fit / a_eq9, ":",
                label=f"fit: lambda = {lam_fit:.3f} /V")
        ax.set_ylabel("y = V_neuron / A")
        ax.set_title(f"voltage_neuron (Fig. 3(b)): A = {a_eq9 * 1e3:.1f} mV per unit y, "
                     f"max deviation {metrics['max_deviation_eq9_pct']:.2f} % of swing", fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
        ax_err.plot(i_in * 1e6, dev / swing * 100)
        ax_err.axhline(MAX_DEVIATION_PCT, color="r", lw=0.8)
        ax_err.axhline(-MAX_DEVIATION_PCT, color="r", lw=0.8)
        ax_err.set_ylabel("dev. (% swing)")
        ax_err.set_xlabel("I_read (uA)")
        return save_figure(fig, out_dir / "voltage_neuron_transfer.png", curves_csv=True)

    return Characterization(block="voltage_neuron", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=result.engine, plot=plot)
