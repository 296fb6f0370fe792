"""Characterization of ``dw_synapse``: SPICE write response vs the Python model (cosim.devices.synapse).

The testbench applies six pulses of width t_pulse (amplitudes step_frac x (1, -0.5, 2, -3,
6, -1) of (di/dC)(C_max - C_min), both bounds reached at the default step) and reads the
conductance between pulses. The same currents are written into a ``paper``-preset
:class:`cosim.devices.synapse.SynapseArray`; the check is the largest relative difference of the
conductance after each pulse (limit 1 %), and the read conductance I/V vs C(state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.blocks.dw_synapse import pulse_of, tb_pulses
from circuits.render import render
from cosim.characterize import Characterization, Check
from circuits.device import DeviceConstants
from cosim.devices.synapse import SynapseArray, get_preset

MAX_ERROR_PCT = 1.0  # the brief: SPICE vs Python within 1 %


def python_response(values) -> tuple[np.ndarray, np.ndarray]:
    """Conductance after each testbench pulse from cosim.devices.synapse (S), and the currents (A)."""
    pulses = tb_pulses(values)
    currents = np.array([i for _, i in pulses])
    # the block takes C_max/C_min as parameters; the Python model takes them from a device
    # whose RA/TMR reproduce them (area fixed): C_max = area/RA, C_min = C_max/(1+TMR)
    base = DeviceConstants()
    device = DeviceConstants(RA_ohm_m2=base.area_m2 / values["c_max"],
                             TMR=values["c_max"] / values["c_min"] - 1.0)
    arr = SynapseArray((1,), get_preset("paper"), pulse_of(values["t_pulse"]), device=device)
    arr.conductance_S = values["c_min"] + values["s_init"] * (values["c_max"] - values["c_min"])
    out = []
    for i in currents:
        arr.write(np.array([i]))
        out.append(float(arr.conductance_S[0]))
    return np.array(out), currents


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    netlist = render("dw_synapse", overrides, kind="testbench")
    values = netlist.values
    result = engine.run(netlist.circuit, netlist.analyses)
    t = result["time"]
    s = result["v(state)"]
    tp = values["t_pulse"]
    pulses = tb_pulses(values)
    # sample one t_pulse after each pulse ended (the state is constant there)
    t_after = np.array([start + 2 * tp for start, _ in pulses])
    s_after = np.interp(t_after, t, s)
    span = values["c_max"] - values["c_min"]
    c_spice = values["c_min"] + span * s_after
    c_python, currents = python_response(values)
    rel_err = np.abs(c_spice - c_python) / c_python
    # read path: I/V of the read source vs C(state) at the same instants
    i_read = -np.interp(t_after, t, result["i(vrd)"])  # source current is negative when sourcing
    g_read = i_read / values["v_read"]
    read_err = np.abs(g_read - c_spice) / c_spice
    c0 = values["c_min"] + values["s_init"] * span
    dc_spice = np.diff(np.concatenate([[c0], c_spice]))
    dc_python = np.diff(np.concatenate([[c0], c_python]))
    step_err = np.abs(dc_spice - dc_python) / span
    metrics = {
        "max_conductance_error_pct": float(rel_err.max() * 100),
        "max_step_error_pct_of_range": float(step_err.max() * 100),
        "max_read_error_pct": float(read_err.max() * 100),
        "s_min": float(s.min()),
        "s_max": float(s.max()),
        "n_pulses": len(pulses),
    }
    units = {"max_conductance_error_pct": "%", "max_step_error_pct_of_range": "%",
             "max_read_error_pct": "%", "s_min": "1", "s_max": "1", "n_pulses": "1"}
    checks = [
        Check("max_conductance_error_pct", metrics["max_conductance_error_pct"], MAX_ERROR_PCT, "%"),
        Check("max_read_error_pct", metrics["max_read_error_pct"], MAX_ERROR_PCT, "%"),
        # the clamp may overshoot by i k / g_clamp (~1e-6 of the range); 1e-3 is far above that
        Check("s_max_overshoot", float(s.max() - 1.0), 1e-3, "1"),
        Check("s_min_undershoot", float(-s.min()), 1e-3, "1"),
    ]

    def plot(out_dir: Path) -> Path:
        from cosim.output.plotting import new_figure, save_figure

        fig, (ax, ax_i) = new_figure(2, 1, height_ratios=(3, 1), sharex=True)
        ax.plot(t * 1e9, (values["c_min"] + span * s) * 1e3, lw=2, label="SPICE C(state)")
        ax.plot(t_after * 1e9, c_python * 1e3, "o", label="Python model (cosim.devices.synapse), after each pulse")
        ax.axhline(values["c_max"] * 1e3, ls=":", c="k")
        ax.axhline(values["c_min"] * 1e3, ls=":", c="k")
        ax.set_ylabel("C (mS)")
        ax.set_title(f"dw_synapse, t_pulse = {tp * 1e9:g} ns: max error {metrics['max_conductance_error_pct']:.2g} %")
        ax.legend(loc="best")
        ax_i.plot(t * 1e9, result["v(hm)"] / values["r_write"] * 1e6)
        ax_i.set_ylabel("i_write (uA)")
        ax_i.set_xlabel("time (ns)")
        return save_figure(fig, out_dir / "dw_synapse_write.png", curves_csv=True)

    return Characterization(block="dw_synapse", parameters=dict(values), metrics=metrics, units=units,
                            checks=checks, engine=result.engine, plot=plot)
