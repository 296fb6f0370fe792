"""Crossbar arrays (paper Fig. 1(b), eqs 3-7) built from a weight matrix and solved.

The weights are data, not block parameters:
:func:`circuits.blocks.crossbar.render_crossbar_subckt` takes a numpy matrix W (outputs x
(1 + inputs), column 0 the bias synapse, as in
:meth:`circuits.hardware.HardwareModel.read_current_from_conductances_A`) and renders the
``crossbar`` template with every number formatted by :func:`circuits.params.spice_number`;
here a whole circuit is built around it (:func:`render_crossbar_circuit`), solved and
compared with eq. 7 (:func:`simulate`).

Cell (n, m): synapse conductance C_nm = scale w_nm + C_parallel (eq. 3) from row m to
column n, and C_parallel (eq. 4) from the inverted row -V_m to column n. With the
columns at virtual ground, I_read_n = sum_m (C_nm - C_parallel) V_source x_m (eq. 7),
x_0 = 1. Optional wire resistance r_wire per cell: a series segment between neighbouring
taps of every row line (both polarities) and of every column line, the column's last
segment ending at its output port.
"""

from __future__ import annotations

import time

import numpy as np

from circuits.netlist import Op
from circuits.params import spice_number
from circuits.blocks.crossbar import check_weights, render_crossbar_subckt
from circuits.device import PAPER, DeviceConstants
from circuits.errors import InputError
from circuits.hardware import HardwareModel

def render_crossbar_circuit(W, x, w_max: float, r_wire: float = 0.0,
                            device: DeviceConstants = PAPER) -> tuple[str, tuple]:
    """A runnable circuit (title first, no analyses) and its analyses (one ``.op``).

    Row sources V_source (bias) and V_source x_m, 0 V ammeters ``vo<n>`` on the outputs:
    read ``i(vo<n>)`` for I_read_n.
    """
    W = check_weights(W, w_max)
    x = np.asarray(x, dtype=float)
    if x.shape != (W.shape[1] - 1,) or not np.all(np.isfinite(x)):
        raise InputError(f"x must be finite with shape ({W.shape[1] - 1},), got {x.shape}")
    n_out, n_rows = W.shape
    lines = [f"* dwcosim crossbar {n_rows - 1} inputs + bias x {n_out} outputs, "
             f"r_wire = {spice_number(float(r_wire))} ohm",
             render_crossbar_subckt(W, w_max, r_wire, "crossbar", device).rstrip("\n"),
             f"vvb vb 0 dc {spice_number(device.V_source_V)}"]
    lines += [f"vin{m} in{m} 0 dc {spice_number(device.V_source_V * float(x[m - 1]))}"
              for m in range(1, n_rows)]
    lines += [f"vo{n} out{n} 0 dc 0" for n in range(n_out)]
    ports = ["vb"] + [f"in{m}" for m in range(1, n_rows)] + [f"out{n}" for n in range(n_out)]
    lines.append("xdut " + " ".join(ports) + " crossbar")
    return "\n".join(lines) + "\n", (Op(),)


def eq7_current_A(W, x, w_max: float, device: DeviceConstants = PAPER) -> np.ndarray:
    """Eq. 7: I_read_n = V_source scale z_n, z = W [1, x]."""
    W = check_weights(W, w_max)
    z = W @ np.concatenate([[1.0], np.asarray(x, dtype=float)])
    return HardwareModel(w_max, device).read_current_A(z)


def simulate(engine, W, x, w_max: float, r_wire: float = 0.0, device: DeviceConstants = PAPER,
             timeout_s: float = 300.0) -> dict:
    """Render, run (.op) and compare with eq. 7.

    Returns I_spice_A, I_eq7_A, rel_error (per output, relative to |I_eq7|), the error
    relative to the largest |I_eq7| (``max_error_of_max``), render_s, run_s, n_elements.
    """
    t0 = time.perf_counter()
    circuit, analyses = render_crossbar_circuit(W, x, w_max, r_wire, device)
    t1 = time.perf_counter()
    result = engine.run(circuit, analyses, timeout_s=timeout_s)
    t2 = time.perf_counter()
    n_out = np.asarray(W).shape[0]
    i_spice = np.array([float(np.ravel(result[f"i(vo{n})"])[0]) for n in range(n_out)])
    i_eq7 = eq7_current_A(W, x, w_max, device)
    rel = np.abs(i_spice - i_eq7) / np.abs(i_eq7)
    return {"I_spice_A": i_spice, "I_eq7_A": i_eq7, "rel_error": rel,
            "max_error_of_max": float(np.max(np.abs(i_spice - i_eq7)) / np.max(np.abs(i_eq7))),
            "render_s": t1 - t0, "run_s": t2 - t1,
            "n_elements": sum(1 for line in circuit.splitlines() if line[:1] in "rev"),
            "circuit_chars": len(circuit)}
