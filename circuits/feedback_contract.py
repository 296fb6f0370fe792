"""The contract every SGD feedback block keeps (sgd_feedback, opfree_feedback), so the co-simulation can
put either behind a neuron: its ports, its extra input ports and what its testbench measures alike."""

from __future__ import annotations

import numpy as np

from circuits.registry import Port

#: (1 - y)(1 - y^2) peaks at y = -1/3: 32/27, the largest |(Y - y)(1 - y^2)| for Y = +-1.
PEAK_PRODUCT = 32.0 / 27.0
#: x levels of the testbenches' input synapses (x1, x2, x3, x4).
TB_X = (0.0, 0.5, 1.0, 0.25)
#: Input synapses one feedback instance can drive (ports x1..x4, w1..w4).
MAX_INPUTS = 4
#: Input synapses the testbenches (and so the characterizations) drive unless n_inputs is set.
TB_INPUTS = 3
#: The testbenches' transient steps start at 0.2 ns, with 10 ps edges (their templates: pulse ... 200p 10p).
T_STEP_S = 0.2e-9
T_EDGE_S = 10e-12


def analytic_dw(eta_lambda_half: float, y, Y):
    """dw_n0 = (eta lambda/2)(Y - y)(1 - y^2) (eqs 11-12): what every feedback computes, y and Y in units."""
    return eta_lambda_half * (Y - y) * (1 - np.asarray(y) ** 2)


def write_per_unit_A(v) -> float:
    """|i_write| per unit (Y - y)(1 - y^2) (A): |i_write_per_dw_a| eta_lambda_half (eqs 11-14)."""
    return abs(v["i_write_per_dw_a"]) * v["eta_lambda_half"]


def write_full_scale_A(v) -> float:
    """The largest |i_write| of the bias write (A): write_per_unit_A PEAK_PRODUCT; the feedbacks' errors are in %
    of it."""
    return write_per_unit_A(v) * PEAK_PRODUCT


def feedback_ports(dw_ports: tuple[Port, ...], y_common_mode: str) -> tuple[Port, ...]:
    """yp, yn, ytgt, then the block's own dw output(s), then wbias and the supplies vdd, vss, vone."""
    return (
        Port("yp", "input", f"y, positive (V(yp) - V(yn) = y_scale_v y; common mode {y_common_mode})"),
        Port("yn", "input", "y, negative"),
        Port("ytgt", "input", "target Y, ytgt_scale_v per unit, 0 V reference"),
        *dw_ports,
        Port("wbias", "output", "bias synapse write current into an external R_write (100 Ohm) to ground"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
        Port("vone", "supply", "reference voltage for the \"1\" of 1 - y^2 (v_one)", "v_one"),
    )


def input_ports(v) -> tuple[Port, ...]:
    """x1..xK in, w1..wK out (K = n_inputs)."""
    k = int(v["n_inputs"])
    return (tuple(Port(f"x{i}", "input", f"input x_{i} (x_scale_v per unit, 0 V reference)") for i in range(1, k + 1))
            + tuple(Port(f"w{i}", "output", f"write current of input synapse {i} into an external R_write to ground")
                    for i in range(1, k + 1)))


def check_n_inputs(v) -> str | None:
    """n_inputs must be a whole number (a constraint of every feedback block)."""
    if v["n_inputs"] != int(v["n_inputs"]):
        return f"n_inputs must be an integer, not {v['n_inputs']:g}"
    return None


def dc_printables(dw_vectors: tuple[str, str], n: int) -> tuple[str, ...]:
    """What the testbenches' DC sweep prints: dw of both copies, every write current, copy 1's supplies."""
    return dw_vectors + ("i(vm_b_0)", "i(vm_b_1)") + tuple(
        f"i(vm_w{k}_{j})" for j in ("0", "1") for k in range(1, n + 1)) + ("i(vvdd1)", "i(vvss1)")


def trims_as_given(fixed, block_params) -> str:
    """The words for trims left as a run's fixed values set them: "nominal trims", or which were set. ``block_params``:
    the block's Params; its trims are those named ``*trim*``."""
    given = [f"{p.name} = {fixed[p.name]:g}" + ("" if p.unit == "1" else f" {p.unit}") for p in block_params
             if "trim" in p.name and not p.name.startswith("tb_") and p.name in fixed]
    return "nominal trims" if not given else "trims as set: " + ", ".join(given)


#: Steering cells gated by look-ahead (opfree_feedback standby_gate = 1) are told apart by their x pin's code: at
#: X_OFF_CODE (units of x, below 0) the cell's standby is off too; from 0 to X_CONNECT_CODE it is biased but its
#: output goes to ground; above that (x >= 1/255, the smallest pixel) its output is the write pin. One pin carries
#: the DAC code and the two controls, so the harness's x stream is the only drive.
X_OFF_CODE = -0.25
X_CONNECT_CODE = 0.5 / 255


def x_pin_codes(v, x) -> np.ndarray:
    """The codes (units of x) a feedback's input pins get for the samples' x (each in [0, 1]): x itself, or with
    ``standby_gate`` X_OFF_CODE wherever x is 0 in this sample and in the next ``standby_lookahead`` (the cell is
    switched on that many samples before its pixel is, so that its nodes come back while its output is grounded;
    the stream's last samples look ahead as far as the stream goes; a chunked co-simulation's windows run that many
    samples past their end for it: cosim.cosimulation.harness.run_chunked)."""
    x = np.asarray(x, dtype=float)
    if not v.get("standby_gate"):
        return x
    needed = x > 0
    for shift in range(1, int(v["standby_lookahead"]) + 1):
        needed[:-shift] |= x[shift:] > 0
    return np.where(needed, x, X_OFF_CODE)
