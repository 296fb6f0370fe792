"""Crossbar read path (paper Fig. 1(b), eqs 3-7) rendered from a weight matrix.

The weights are data, not block parameters: :func:`render_crossbar_subckt` takes a numpy
matrix W (outputs x (1 + inputs), column 0 the bias synapse, as in
:meth:`cosim.hardware.HardwareModel.read_current_from_conductances_A`) and renders the
``crossbar`` template (circuits/templates/crossbar.cir.j2) with every number formatted by
:func:`circuits.params.spice_number`. The registered ``crossbar`` block uses the same
template with a deterministic pattern (:func:`pattern`).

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
from circuits.render import _ENV, _formatted_tree
from cosim.device import PAPER, DeviceConstants, check_w_max
from cosim.errors import InputError
from cosim.hardware import HardwareModel

TEMPLATE = "crossbar.cir.j2"


def pattern(n_outputs: int, n_inputs: int, w_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic test weights W (n_outputs, 1 + n_inputs) in [-w_max, w_max] and inputs x in [0, 1]."""
    n = np.arange(n_outputs)[:, None]
    m = np.arange(n_inputs + 1)[None, :]
    W = w_max * np.cos(1.3 * n + 0.7 * m + 0.4)
    x = 0.5 + 0.5 * np.sin(0.9 * np.arange(1, n_inputs + 1))
    return W, x


def check_weights(W, w_max: float) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    check_w_max(w_max)
    if W.ndim != 2 or W.shape[1] < 2 or W.shape[0] < 1:
        raise InputError(f"W must be (outputs, 1 + inputs) with at least one input, got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InputError("W must be finite")
    if np.max(np.abs(W)) > w_max * (1 + 1e-12):
        raise InputError(f"|W| must not exceed w_max = {w_max:g} (eq. 3 maps w_max to C_max)")
    return W


def crossbar_derived(W, w_max: float, r_wire: float = 0.0, device: DeviceConstants = PAPER) -> dict:
    """Template values (numbers, unformatted): cell resistances 1/C_nm indexed [m][n]."""
    W = check_weights(W, w_max)
    if not (r_wire >= 0 and np.isfinite(r_wire)):
        raise InputError(f"r_wire must be >= 0, got {r_wire!r}")
    C = HardwareModel(w_max, device).conductance_S(W)  # eq. 3
    return {"r": (1.0 / C).T.tolist(), "rpar": 1.0 / device.C_parallel_S,
            "wire": bool(r_wire > 0), "rw": float(r_wire)}


def render_crossbar_subckt(W, w_max: float, r_wire: float = 0.0, name: str = "crossbar",
                           device: DeviceConstants = PAPER) -> str:
    """``.subckt name vb in1..inM out0..out{N-1}`` of the crossbar with weights W."""
    d = _formatted_tree(crossbar_derived(W, w_max, r_wire, device))
    return _ENV.get_template(TEMPLATE).render(d=d, name=name, p={})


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
