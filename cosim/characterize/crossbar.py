"""Characterization of ``crossbar``: I_read vs eq. 7, and the error from wire resistance.

The block testbench (pattern weights, r_wire as given) is compared with eq. 7
(limit 0.1 % without wire resistance); then the same weights are rendered through
:func:`cosim.devices.crossbar_array.simulate` for r_wire in WIRE_SWEEP_OHM and the largest error
(relative to the largest |I_eq7|) is reported per value, with a PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.render import render
from cosim.characterize import Characterization, Check
from circuits.blocks.crossbar import pattern
from cosim.devices.crossbar_array import eq7_current_A, simulate

MAX_ERROR_PCT = 0.1  # the brief: eq. 7 within 0.1 % without wire resistance
WIRE_SWEEP_OHM = (1e-3, 1e-2, 0.1, 1.0, 10.0)


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("crossbar", overrides, kind="testbench")
    v = netlist.values
    n_out, n_in = int(round(v["n_outputs"])), int(round(v["n_inputs"]))
    result = engine.run(netlist.circuit, netlist.analyses)
    i_spice = np.array([float(np.ravel(result[f"i(vo{n})"])[0]) for n in range(n_out)])
    W, x = pattern(n_out, n_in, v["w_max"])
    from circuits.device import DeviceConstants

    device = DeviceConstants(V_source_V=v["v_source"])
    i_eq7 = eq7_current_A(W, x, v["w_max"], device)
    err_pct = float(np.max(np.abs(i_spice - i_eq7)) / np.max(np.abs(i_eq7)) * 100)
    sweep = {}
    for r in WIRE_SWEEP_OHM:
        out = simulate(engine, W, x, v["w_max"], r, device)
        sweep[r] = out["max_error_of_max"] * 100
    metrics = {"max_error_pct": err_pct, "n_synapses": n_out * (n_in + 1)}
    units = {"max_error_pct": "%", "n_synapses": "1"}
    for r, e in sweep.items():
        key = f"wire_error_pct_at_{r:g}_ohm".replace(".", "p")
        metrics[key], units[key] = e, "%"
    checks = []
    if v["r_wire"] == 0:
        checks.append(Check("max_error_pct", err_pct, MAX_ERROR_PCT, "%"))

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, ax = new_figure(1, 1)
        ax.loglog(list(sweep), list(sweep.values()), "o-")
        ax.set_xlabel("wire resistance per cell (ohm)")
        ax.set_ylabel("max |I - I_eq7| / max |I_eq7| (%)")
        ax.set_title(f"crossbar {n_in}+1 x {n_out}: error from wire resistance")
        return save_figure(fig, out_dir / "crossbar_wire_error.png", curves_csv=True)

    return Characterization(block="crossbar", parameters=dict(v), metrics=metrics, units=units,
                            checks=checks, engine=result.engine, plot=plot)
