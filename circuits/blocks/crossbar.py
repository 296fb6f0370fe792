"""``crossbar``: the crossbar read path of paper Fig. 1(b) (eqs 3-7), m inputs + bias x n outputs.

The registered block renders a deterministic weight pattern (:func:`pattern`) so that it has a
netlist and a characterization; trained weights are data and go through
:func:`render_crossbar_subckt` (same template, every number via spice_number);
:mod:`cosim.devices.crossbar_array` builds and solves whole arrays from them.
Defaults are small (4 inputs x 2 outputs); the full 784 + 1 x 10 is exercised through the
renderer in tests/test_crossbar.py.
"""

from __future__ import annotations

import numpy as np

from circuits.device import PAPER, DeviceConstants, check_w_max
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from circuits.netlist import DC
from circuits.params import Param
from circuits.registry import Block, Port, register
from circuits.render import render_data_subckt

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
    return render_data_subckt(TEMPLATE, crossbar_derived(W, w_max, r_wire, device), name)




def _n(values, key):
    return int(round(values[key]))


def _derived(values):
    W, x = pattern(_n(values, "n_outputs"), _n(values, "n_inputs"), values["w_max"])
    d = crossbar_derived(W, values["w_max"], values["r_wire"])
    d["vin"] = [values["v_source"] * float(v) for v in x]
    return d


def _integer_constraint(values):
    for key in ("n_inputs", "n_outputs"):
        if values[key] != round(values[key]):
            return f"{key} must be an integer, got {values[key]}"
    return None


def _extra_ports(values):
    return tuple(Port(f"in{m}", "input", f"row {m}: V_source x_{m}", "v_in")
                 for m in range(1, _n(values, "n_inputs") + 1)) + \
        tuple(Port(f"out{n}", "output", f"column {n}: I_read into the neuron (virtual ground)")
              for n in range(_n(values, "n_outputs")))


def testbench_analyses(values):
    v = values["v_source"]
    return (DC("vvb", v, v, 1.0,
               printable=tuple(f"i(vo{n})" for n in range(_n(values, "n_outputs")))),)


BLOCK = register(Block(
    name="crossbar",
    characterizer="cosim.characterize.crossbar",
    title="crossbar read path (Fig. 1(b))",
    summary="I_read_n = sum_m (C_nm - C_parallel) V_source x_m (eq. 7): synapse conductances (eq. 3) plus C_parallel driven by -V_m; optional wire resistance per cell",
    ports=(Port("vb", "supply", "bias row (x_0 = 1): V_source", "v_source"),),
    params=(
        Param("n_inputs", "1", 4, 1, 784, "number of input rows (plus the bias row)"),
        Param("n_outputs", "1", 2, 1, 10, "number of output columns"),
        Param("w_max", "1", 1.0, 1e-6, 1e6, "weight of C_max (eq. 3)"),
        Param("r_wire", "ohm", 0.0, 0.0, 1e3, "wire resistance per cell along rows and columns"),
        Param("v_source", "V", PAPER.V_source_V, 1e-6, 0.2, "read voltage per unit input (eq. 5)"),
        Param("v_in", "V", 0.5 * PAPER.V_source_V, 0.0, 0.2, "harness: DC level of every input row"),
    ),
    template="crossbar.cir.j2",
    testbench="crossbar_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(_integer_constraint,),
    extra_ports=_extra_ports,
    derived=_derived,
    signal_scaling="inputs in volts (V_source x_m); outputs are currents into 0 V (A), I_read_n = V_source (C_max - C_min)/(2 w_max) z_n",
))
