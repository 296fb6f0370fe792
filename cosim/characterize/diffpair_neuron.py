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
from cosim.characterize.fitting import fit_tan_sigmoid, tan_sigmoid

LAMBDA_PAPER = 6.0  # paper eq. 9, lambda_circuit
MAX_DEVIATION_PCT = 3.0
LAMBDA_TOLERANCE_PCT = 10.0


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
        return save_figure(fig, out_dir / "diffpair_neuron_transfer.png", curves_csv=True)

    return Characterization(block="diffpair_neuron", parameters=dict(netlist.values), metrics=metrics,
                            units=units, checks=checks, engine=result.engine, plot=plot)
