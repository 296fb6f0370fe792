"""``sgd_feedback`` (paper Fig. 5(a)): the SGD feedback circuit of one output node.

From the neuron's differential y and the target Y it computes

    dw_n0 = (eta lambda / 2) (Y - y) (1 - y^2),   dw_nm = dw_n0 x_m        (eqs 11-12)

and drives the write currents i_write = i_write_per_dw_a * dw (eqs 13-14) into the
external R_write (100 Ohm to ground) of the bias synapse (``wbias``) and of
``n_inputs`` input synapses (``w1..wK``). Topology (numbers in
docs/blocks/sgd_feedback.md):

- ``yp``/``yn`` -> NMOS source followers (high input impedance: the neurons' outputs
  are 50 kOhm resistor loads) -> subtractor ``s_y``: ys = ys_V * y single-ended.
- subtractor ``s_e``: e = G_e (ytgt - ys) = e_V (Y - y)      (ys_V = ytgt_scale_v)
- Gilbert ``mult``: y^2; subtractor ``s_one`` with its ref pin on ``vone`` (the "1"):
  o = v_one - G_one (V(outp) - V(outn)) = v_one (1 - y^2)
- Gilbert ``mult``: e * o; subtractor ``s_dw`` -> ``dw`` = dw_scale_v * dw_n0 (the
  eta lambda/2 factor is folded into G_dw).
- bias write: R_out from ``dw`` (i_write_per_dw_a > 0) or from an inverting
  subtractor ``s_inv`` (< 0) into ``wbias``; R_out = dw_scale_v/|i_write_per_dw_a| - r_write.
- input k: Gilbert ``mult`` dw * x_k, subtractor ``s_x`` (orientation by the sign),
  R_out into ``w{k}``.

Gilbert outputs are resistor loads (Thevenin r_mult_src): the subtractors after
them use r_fb = G (r_in + r_mult_src) so that G applies to the unloaded output.
"""

from __future__ import annotations

from circuits.netlist import DC, Tran
from circuits.params import Param
from circuits.registry import Block, Port, StageProbe, register, supply_span_constraint
from circuits.hardware import block_write_scale_A
from circuits.feedback_contract import (MAX_INPUTS, PEAK_PRODUCT, T_STEP_S, TB_INPUTS, check_n_inputs, dc_printables,
                                        feedback_ports, input_ports, trims_as_given)

NM, UM, K_OHM = 1e-9, 1e-6, 1e3

#: Largest input of a Gilbert cell port (its stated range, docs/blocks/gilbert_multiplier.md).
MULT_RANGE_V = 0.25
DC_STEPS = 40

#: Offset trims at the defaults, found by the operating-point solve of
#: cosim.characterize.sgd_feedback.solve_offset_trims (y = 0, Y = 0, x = 0: ys, dw and the
#: input stages' drive must be 0). They cancel the op-amps' systematic offsets (0.46 mV
#: each) multiplied along the chain; dw's trim moves by about 0.2 mV per extra input stage
#: loading dw (0.08 % of full scale), so one solve (one input stage) serves every n_inputs.
V_TRIM_YS_V = -1.0761e-3
V_TRIM_DW_V = -4.1031e-3
V_TRIM_X_V = -1.9166e-3

#: Default write-current scale: 0.5 ns pulses at the golden stream's w_max (eqs 13-14); `--pulse 5ns`
#: on netlist/characterize sets the 5 ns one (circuits.hardware.block_write_scale_A).
I_WRITE_PER_DW_0P5NS_A = block_write_scale_A("0.5ns")

PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (signals referenced to 0 V)"),
    Param("v_trim_ys", "V", V_TRIM_YS_V, -0.5, 0.5,
          "offset trim: output reference of s_y (cancels the ys offset; solved by the characterization)"),
    Param("v_trim_dw", "V", V_TRIM_DW_V, -0.4, 0.4,
          "offset trim: output reference of s_dw (cancels the dw offset; solved by the characterization)"),
    Param("v_trim_x", "V", V_TRIM_X_V, -0.5, 0.5,
          "offset trim: output reference of every s_x (zero write at x = 0; solved by the characterization)"),
    *(Param(f"dv_trim_x{k}", "V", 0.0, -0.5, 0.5,
            f"per-instance trim of input stage {k}: added to v_trim_x at s_x{k}'s output reference (a chip's "
            "own calibration sets it, cosim.circuit_training.calibration; 0 = the shared trim only)")
      for k in range(1, MAX_INPUTS + 1)),
    Param("auto_trim", "1", 0.0, 0.0, 1.0,
          "characterization: 1 = solve the offset trims by operating points first and use them"),
    Param("v_one", "V", 0.25, 0.1, 0.3, "reference supply vone: the \"1\" of 1 - y^2 (volts per unit of 1 - y^2)"),
    # signal scales (set by the harness / stated by this design)
    Param("y_scale_v", "V", 0.25, 0.05, 0.5, "V(yp) - V(yn) per unit y (the neuron's y_V)"),
    Param("ytgt_scale_v", "V", 0.25, 0.05, MULT_RANGE_V, "V(ytgt) per unit Y; also the internal ys scale (volts per unit y)"),
    Param("e_scale_v", "V", 0.125, 0.02, MULT_RANGE_V / 2, "volts per unit (Y - y) at s_e's output (|Y - y| <= 2)"),
    Param("x_scale_v", "V", 0.25, 0.05, MULT_RANGE_V, "V(x_k) per unit x (x in [0, 1])"),
    Param("dw_scale_v", "V", 4.0, 0.2, 4.2, "V(dw) per unit dw_n0 (|dw_n0| <= 0.0593 at eta lambda/2 = 0.05)"),
    Param("eta_lambda_half", "1", 0.05, 1e-3, 0.2, "eta lambda / 2 (paper: 0.1 x 1 / 2), folded into s_dw's gain"),
    Param("n_inputs", "1", 0, 0, MAX_INPUTS, "number of input synapses driven (ports x1..xK, w1..wK)"),
    Param("i_write_per_dw_a", "A", I_WRITE_PER_DW_0P5NS_A, -1e-3, 1e-3,
          "write current per unit dw, signed (eqs 13-14: di/dC (C_max - C_min)/(2 w_max)); sets R_out"),
    Param("r_write", "ohm", 100.0, 0.0, 10e3, "the external R_write R_out is computed for (i = V/(R_out + r_write))"),
    # calibration constants of the children (measured, see the design note)
    Param("k_mult", "1/V", 1.598, 0.3, 5.0, "K of the gilbert_multiplier child (measured at its defaults)"),
    Param("r_mult_src", "ohm", 13.3e3, 0.0, 1e6, "output (Thevenin) resistance of each Gilbert output (its r_load)"),
    Param("sf_gain", "V/V", 0.951, 0.5, 1.0, "differential gain of the source-follower pair into s_y (measured)"),
    # source followers
    Param("w_sf", "m", 4 * UM, 120 * NM, 50 * UM, "source follower m_sfp/m_sfn width"),
    Param("l_sf", "m", 100 * NM, 60 * NM, 2 * UM, "source follower length"),
    Param("w_sf_sink", "m", 4 * UM, 120 * NM, 50 * UM, "follower sinks and bias diode width (1:1 mirror)"),
    Param("l_sf_sink", "m", 400 * NM, 60 * NM, 5 * UM, "follower sinks and bias diode length"),
    Param("i_sf", "A", 50 * UM, 2 * UM, 300 * UM, "follower bias reference current (each follower carries about this)"),
    # resistors of the subtractors
    Param("r_y_in", "ohm", 50 * K_OHM, 1 * K_OHM, 10e6, "s_y input resistors (from the followers)"),
    Param("r_e_in", "ohm", 20 * K_OHM, 1 * K_OHM, 10e6, "s_e input resistors (ytgt and ys)"),
    Param("r_mult_in", "ohm", 10 * K_OHM, 100.0, 10e6, "input resistors of s_one, s_dw, s_x (after the Gilbert loads)"),
    Param("r_inv", "ohm", 20 * K_OHM, 1 * K_OHM, 10e6, "s_inv (unity inverter for negative i_write_per_dw_a) resistors"),
    Param("opamp_macro", "1", 0.0, 0.0, 1.0, "op-amps: 0 = transistor-level opamp, 1 = behavioural opamp_macro"),
    # testbench only
    Param("tb_y_cm", "V", 0.475, 0.0, 0.6, "testbench: common mode of yp/yn (current_neuron 0.475 V, diffpair_neuron 0.325 V)"),
    Param("tb_r_y_src", "ohm", 50e3, 1.0, 1e6, "testbench: source resistance of yp/yn (the neurons' r_load)"),
    Param("tb_c_load", "F", 20e-15, 0.0, 2e-12, "testbench: capacitance on dw and on each write pin"),
    Param("tb_t_hold", "s", 8e-9, 1e-9, 100e-9, "testbench: time each step level is held"),
)


def _sign(v) -> float:
    return 1.0 if v["i_write_per_dw_a"] > 0 else -1.0


def gains(v) -> dict[str, float]:
    """Nominal closed-loop gains of the subtractors and R_out (see the design note)."""
    k = v["k_mult"]
    ys = v["ytgt_scale_v"]
    return {
        "g_y": ys / (v["y_scale_v"] * v["sf_gain"]),
        "g_e": v["e_scale_v"] / ys,
        "g_one": v["v_one"] / (k * ys * ys),
        "g_dw": v["dw_scale_v"] * v["eta_lambda_half"] / (k * v["e_scale_v"] * v["v_one"]),
        "g_x": v["dw_scale_v"] / (k * v["dw_scale_v"] * v["x_scale_v"]),
        "r_out": v["dw_scale_v"] / abs(v["i_write_per_dw_a"]) - v["r_write"],
    }


def derived(v) -> dict:
    """Template values: the write stages' R_out and whether the sign needs the inverter."""
    return {"r_out": gains(v)["r_out"], "negative": v["i_write_per_dw_a"] < 0}


def scales(v) -> dict[str, float]:
    return {"y_V": v["y_scale_v"], "Y_V": v["ytgt_scale_v"], "x_V": v["x_scale_v"], "dw_V": v["dw_scale_v"],
            "e_V": v["e_scale_v"], "one_minus_y2_V": v["v_one"],
            "i_write_per_dw_a": v["i_write_per_dw_a"]}


def _checks(v):
    if problem := check_n_inputs(v):
        return problem
    if v["opamp_macro"] not in (0.0, 1.0):
        return f"opamp_macro must be 0 (transistor-level opamp) or 1 (opamp_macro), not {v['opamp_macro']:g}"
    if abs(v["i_write_per_dw_a"]) < 1e-10:
        return "|i_write_per_dw_a| must be at least 1e-10 A (R_out = dw_scale_v/|i_write_per_dw_a|)"
    dw_peak = v["dw_scale_v"] * v["eta_lambda_half"] * PEAK_PRODUCT
    if dw_peak > MULT_RANGE_V + 1e-12:
        return (f"dw_scale_v eta_lambda_half 32/27 = {dw_peak:.3g} V exceeds the Gilbert cells' "
                f"{MULT_RANGE_V} V input range (dw drives the dw x_k multipliers)")
    if gains(v)["r_out"] <= 1e3:
        return "R_out = dw_scale_v/|i_write_per_dw_a| - r_write must exceed 1 kOhm (op-amp output current)"
    return None


def _sub(v, r_in, gain, v_fs, src=0.0):
    """Overrides of a subtractor child with closed-loop gain ``gain`` seen through ``src`` ohms."""
    r_fb = gain * (r_in + src)
    # the child's v_fs is its testbench range; keep it inside its own full-scale constraint
    fs = 0.45 * min(v["vdd"], -v["vss"]) / max(r_fb / r_in, 1e-3)
    return {"vdd": v["vdd"], "vss": v["vss"], "opamp_macro": v["opamp_macro"], "r_in": r_in,
            "r_fb": r_fb, "v_fs": max(0.01, min(v_fs, fs, 0.5))}


def children(v):
    g = gains(v)
    kids = {
        "s_y": ("subtractor", _sub(v, v["r_y_in"], g["g_y"], v["y_scale_v"])),
        "s_e": ("subtractor", _sub(v, v["r_e_in"], g["g_e"], MULT_RANGE_V)),
        "s_one": ("subtractor", _sub(v, v["r_mult_in"], g["g_one"], 0.05, v["r_mult_src"])),
        "s_dw": ("subtractor", _sub(v, v["r_mult_in"], g["g_dw"], 0.03, v["r_mult_src"])),
        "mult": ("gilbert_multiplier", {"vdd": v["vdd"], "vss": v["vss"]}),
    }
    if _sign(v) < 0:
        kids["s_inv"] = ("subtractor", _sub(v, v["r_inv"], 1.0, MULT_RANGE_V))
    if v["n_inputs"] >= 1:
        kids["s_x"] = ("subtractor", _sub(v, v["r_mult_in"], g["g_x"], 0.05, v["r_mult_src"]))
    return kids


def testbench_analyses(v):
    """DC sweep of y (copies 0: Y = -1, 1: Y = +1) and the y / Y step transient."""
    y_fs = v["y_scale_v"]
    n = int(v["n_inputs"])
    dc_print = dc_printables(("v(dw_0)", "v(dw_1)"), n)
    tr_print = ("v(dw_ty)", "i(vm_b_ty)", "v(dw_tt)", "i(vm_b_tt)") + tuple(
        f"i(vm_w{n}_{j})" for j in ("ty", "tt") if n)
    t_hold = v["tb_t_hold"]
    return (
        DC("vyd", -y_fs, y_fs, 2 * y_fs / DC_STEPS, printable=dc_print),
        Tran(5e-12, T_STEP_S + 2 * t_hold, 0.0, 10e-12, printable=tr_print),
    )


def stage_probes(v) -> list[StageProbe]:
    """The signal path's stages in order (paper Fig. 5(a)): the y followers, the op-amp subtractors' outputs and the
    Gilbert cells' around them, dw, the bias write's drive (the unity inverter when i_write_per_dw_a < 0), then each
    input's cell and subtractor."""
    neg = v["i_write_per_dw_a"] < 0
    probes = [StageProbe("followers", "sfp", "sfn", "the y followers' outputs: y, buffered", ("neuron",)),
              StageProbe("y_subtractor", "ys", None, "s_y: y single-ended", ("followers",)),
              StageProbe("error_subtractor", "e", None, "s_e: Y - y", ("target", "y_subtractor")),
              StageProbe("squarer", "sqp", "sqn", "the squarer's output: y^2", ("y_subtractor",)),
              StageProbe("one_minus_y2", "one", None, "s_one: 1 - y^2", ("squarer",)),
              StageProbe("dw_cell", "dwp", "dwn", "the dw cell's output: (Y - y)(1 - y^2)",
                         ("error_subtractor", "one_minus_y2")),
              StageProbe("dw", "dw", None, "s_dw: dw, scaled", ("dw_cell",), () if neg else ("bias",))]
    if neg:
        probes.append(StageProbe("bias_inverter", "wdrv_b", None, "s_inv: -dw, the bias write's drive", ("dw",),
                                 ("bias",)))
    for k in range(1, int(v["n_inputs"]) + 1):
        # a cell's x is not a recorded signal: the cells get no own-lag figure (their subtractors do)
        probes += [StageProbe(f"input_{k}_cell", f"mxp{k}", f"mxn{k}", f"input {k}'s Gilbert cell output: dw x_{k}"),
                   StageProbe(f"input_{k}_subtractor", f"wdrv_{k}", None, f"s_x: input {k}'s write drive",
                              (f"input_{k}_cell",), (f"input_{k}",))]
    return probes


BLOCK = register(Block(
    name="sgd_feedback",
    characterizer="cosim.characterize.sgd_feedback",
    title="SGD feedback circuit: dw = (eta lambda/2)(Y - y)(1 - y^2), write currents (paper Fig. 5(a))",
    summary="source followers, op-amp subtractors and Gilbert multipliers compute dw_n0 and dw_n0 x_k; "
            "resistor V-to-I stages drive i_write = i_write_per_dw_a dw into the external R_write",
    ports=feedback_ports((Port("dw", "output", "dw_n0 as a voltage, dw_scale_v per unit"),), "0.2-0.6 V"),
    params=PARAMS,
    template="sgd_feedback.cir.j2",
    testbench="sgd_feedback_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=("y: V(yp)-V(yn) = y_scale_v y (0.25 V/unit); Y: V(ytgt) = ytgt_scale_v Y (0.25 V/unit); "
                    "x: V(x_k) = x_scale_v x (0.25 V/unit); dw: V(dw) = dw_scale_v dw_n0 (4 V/unit, |V| <= 0.24 V); "
                    "internal: ys 0.25 V/unit y, e 0.125 V/unit (Y - y), 1 - y^2 at v_one = 0.25 V/unit; "
                    "write currents i = i_write_per_dw_a dw into 100 Ohm; vdd +0.6 V, vss -0.6 V, vone +0.25 V"),
    children=children,
    extra_ports=input_ports,
    scales=scales,
    derived=derived,
    testbench_overrides={"n_inputs": TB_INPUTS},
    trim_wording=lambda fixed: trims_as_given(fixed, PARAMS),
    stage_probes=stage_probes,
))
