"""``opfree_feedback``: an SGD feedback without op-amps, for nanosecond samples (issue 19).

Same contract as ``sgd_feedback`` (ports yp/yn, ytgt, x1..xK in; wbias, w1..wK write currents
into the external R_write), so the co-simulation can put it behind the current neuron, but
no op-amp anywhere: the paper's feedback settles in 3.5-4.9 ns because of its op-amps, while
a pair, followers and Gilbert cells settle in about 1 ns (../shared/notes/physics-limits.md).

    dw_n0 = (eta lambda / 2) (Y - y)(1 - y^2),   dw_nm = dw_n0 x_m        (eqs 11-12)

Topology (numbers in docs/blocks/opfree_feedback.md):

- ``yp``/``yn`` -> NMOS source followers (bulk on source) -> ``sfp``/``sfn``: y, differential.
- Gilbert ``sq`` (both ports y): V(sqp) - V(sqn) = K_sq y^2.
- (Y - y) is a passive weighted sum at the ``mult`` cell's x pins: ep <- ytgt and sfn, en <- 0 and
  sfp (resistors r_sum/w_y_tgt, r_sum/(1 - w_y_tgt)); the "1 - y^2" likewise at its y pins:
  op <- vone and sqn, on <- 0 and sqp (r_sum/a_one, r_sum/(1 - a_one)). The cell's output
  ``dw`` - ``dwn`` is then proportional to (Y - y)(1 - y^2).
- bias write: a transconductor (NMOS pair, PMOS push mirror, PMOS-NMOS pull mirror) turns
  dw - dwn into a current at node ob; a divider r_sh (to ground) / r_ser (to ``wbias``) sets the
  write scale i_write_per_dw_a from the measured stage gain k_write_bias (A of transconductor
  current per unit (Y - y)(1 - y^2)); the sign is the pair's orientation. i_trim_bias at ob
  cancels the mirrors' systematic offset (their drains sit at different voltages).
- input k: Gilbert ``mult_x`` (dw x_k), a transconductor, i_trim_x + di_trim_x{k}, divider into ``w{k}``.
- or, with ``input_stage`` = 1, input k is a steering cell of a few microamperes (cosim.circuit_training.
  steering_feedback): dw is amplified once (pair, resistor loads) and buffered by followers onto the line
  dwb/dwbn; each cell is a pair on that line with a tail of i_standby + x_k full scale (an x-coded current DAC, an
  ideal x-controlled source here), cascoded into a short cascoded PMOS mirror whose output is ``w{k}``, and a
  second pair, gates crossed, with the standby alone, which cancels the standby's write. The standby keeps the
  cell's nodes biased where x = 0 (switched off instead, they take nanoseconds to come back). The write scale is
  the DAC's full scale (k_steer, measured); trims: v_trim_steer + v_trim_p{k} at its dw port, i_trim_steer +
  di_trim_steer{k} at its pin, g_trim_x{k} on its DAC.
- with ``complementary_tails`` = 1 the steering cell's two tails are i_standby + FS (1 + x_k) / 2 and i_standby +
  FS (1 - x_k) / 2: the same write, and the same current through the cell's mirror at every x
  (cosim.circuit_training.complementary_tails);
- with ``standby_gate`` = 1 the steering cells are gated by look-ahead: a cell's standby is off where its pixel is 0
  now and in the next ``standby_lookahead`` samples (its x pin's code is then below 0:
  circuits.feedback_contract.x_pin_codes, which the harness applies), and its output reaches ``w{k}`` through an
  NMOS switch only where x > 0 (a second switch grounds it otherwise); cosim.circuit_training.standby_gating.

Per-instance trims (0 at the defaults; ideal sources): series offsets at the dw cell's ports (v_trim_e,
v_trim_o), between its upper pairs (v_trim_quad_dw), at the squarer's x port (v_trim_sq), at each
transconductor's input (v_trim_wb, v_trim_w{k}), at each input cell's dw and x ports (v_trim_p{k},
v_trim_q{k}), and each write's gain (g_trim_bias, g_trim_x{k}: the divider's r_ser). A chip's calibration
sets them: cosim.characterize.opfree_calibration, run by the testbench with tb_calibrate = 1.

The passive sums and the "1" are tuned for y_scale_v = ytgt_scale_v = x_scale_v = 0.25 V (the
current neuron at its defaults); other scales are refused rather than run with an untuned sum.
"""

from __future__ import annotations

import math

from circuits.feedback_contract import (MAX_INPUTS, T_STEP_S, TB_INPUTS, X_CONNECT_CODE, X_OFF_CODE, check_n_inputs,
                                        dc_printables, feedback_ports, input_ports, trims_as_given, write_per_unit_A)
from circuits.hardware import block_write_scale_A
from circuits.netlist import DC, Tran
from circuits.params import Param
from circuits.registry import Block, Port, StageProbe, register, supply_span_constraint

NM, UM, K_OHM = 1e-9, 1e-6, 1e3

#: The signal scale (V per unit of y, Y and x) the passive sums and v_one are tuned for.
TUNED_SCALE_V = 0.25
DC_STEPS = 40

#: Transconductor short-circuit current per unit (Y - y)(1 - y^2) at the defaults (x = 1 for an input stage), A:
#: measured by ``cosim.characterize.opfree_feedback.measure_stage_gains`` (the divider's r_ser
#: follows from it and i_write_per_dw_a). Re-measure after changing any size.
K_WRITE_BIAS_A = 1.2681e-6
K_WRITE_X_A = 2.3394e-6
#: The transconductors' output resistance (ohm), from the write gain measured at the 0.5 ns and 5 ns
#: scales (the divider's r_ser is 5 kOhm and 0.5 MOhm there): part of the divider.
R_GM_OUT_OHM = 125e3
#: Offset trims at the defaults (A into the transconductor's output node), solved by
#: ``solve_offset_trims`` at y = 0, Y = 0, x = 0 (operating points, nominal circuit, 27 C).
I_TRIM_BIAS_A = 7.9223e-7
I_TRIM_X_A = 7.9252e-7
#: Ranges of the trims (their DACs' spans): output offsets reach 14 uA at the transconductor's output under
#: 1 x Pelgrom (docs/blocks/opfree_feedback.md), port offsets tens of mV, gains tens of %.
I_TRIM_RANGE_A = 50e-6
V_TRIM_RANGE_V = 0.3
G_TRIM_RANGE = 0.5

I_WRITE_PER_DW_0P5NS_A = block_write_scale_A("0.5ns")
#: Series arm of the dw cell's input networks (ohm): gilbert_multiplier's smallest; with r_sum = 49 kOhm
#: the sums reach its gates through the 50 kOhm its networks are designed for.
SUM_CELL_R_IN_OHM = 1e3
#: gilbert_multiplier's input-network arms to the supplies, scaled with r_sum (their defaults are the cell's).
GILBERT_ARMS = ("r_x_up", "r_x_dn", "r_y_up", "r_y_dn")
#: The squarers' input networks (gilbert_multiplier's), scaled by sq_net_scale.
SQUARER_NETS = ("r_x_in", "r_x_up", "r_x_dn", "r_y_in", "r_y_up", "r_y_dn")
#: The dw x_k cells' network at their x_k pins (gilbert_multiplier's y input), scaled by x_pin_net_scale.
X_PIN_NET = ("r_y_in", "r_y_up", "r_y_dn")
#: Most extra input cells the dw node may drive (n_dw_loads): a fan-out of 256 with n_inputs 4.
MAX_DW_LOADS = 252
#: An input-network arm left open (gilbert_multiplier's largest value, ohm).
OPEN_ARM_OHM = 100e6
#: input_stage values: the Gilbert cell and transconductor per input (as designed), or the steering cell.
INPUT_STAGES = {0: "gilbert_transconductor", 1: "steering"}
#: one_replica's 1 - y^2 sum (its Thevenin resistance, ohm) and the replica's weight over the squarer's: the least DC
#: error at 27 C, TT on a grid of r_sum_one 27-29 kOhm x k_one 0.88-0.92 (1.30 / 0.92 % FS with the output offsets
#: trimmed; vone's sum 0.96 / 1.17 %), at vone's write gain within 1.5 % (k_write_bias 1.287 against 1.268 uA). k_one
#: is below 1 because the y followers also drive the (Y - y) sum and the replica's do not: at y = 1 the squarer sees
#: 0.2068 V, the replica 0.2186 V (5.4 % more, so 11 % more of y^2). Measured with ngspice (the block's DC transfer).
R_SUM_ONE_OHM = 28e3
#: The parameters of each "1": set away from their defaults with the other, refused (the circuit would never see them).
VONE_PARAMS = ("v_one", "a_one")
REPLICA_PARAMS = ("r_sum_one", "k_one", "v_y_ref_cm")
K_ONE = 0.9
#: Steering cell's write current per unit (Y - y)(1 - y^2) per ampere of its tail at x = 1 (dimensionless),
#: measured by ``cosim.characterize.opfree_feedback.stage_gains`` at the defaults. Re-measure after changing a size.
K_STEER = 0.10587
#: The steering cells' systematic offset at the defaults (V at their dw port), solved at y = 0, Y = 0, x = 1.
V_TRIM_STEER_V = 4.134e-4
#: The steering cells' standby tail (A per pair) and the output trim that nulls their write at x = 0 (A).
I_STANDBY_A = 3e-6
I_TRIM_STEER_A = -2.9813e-8
#: Parameters only the one input stage uses: set away from their defaults with the other, they are refused
#: (the circuit would never see them).
GILBERT_INPUT_PARAMS = ("r_load_x", "i_bias_x", "x_pin_net_scale", "i_gm_x", "k_write_x", "i_trim_x",
                        *(f"di_trim_x{k}" for k in range(1, MAX_INPUTS + 1)),
                        *(f"v_trim_w{k}" for k in range(1, MAX_INPUTS + 1)),
                        *(f"v_trim_q{k}" for k in range(1, MAX_INPUTS + 1)))
STEERING_INPUT_PARAMS = ("k_steer", "v_trim_steer", "i_trim_steer",
                         *(f"di_trim_steer{k}" for k in range(1, MAX_INPUTS + 1)),
                         *(f"g_trim_sb{k}" for k in range(1, MAX_INPUTS + 1)),
                         "w_st", "l_st", "w_st_cas", "l_st_cas", "v_st_cas", "w_st_p", "l_st_p", "v_st_pcas",
                         "i_standby", "w_pre", "l_pre", "r_pre", "i_pre", "w_buf", "l_buf", "w_buf_sink",
                         "l_buf_sink", "i_dw_buf", "c_dw_line", "standby_gate", "standby_lookahead", "w_st_sw",
                         "l_st_sw", "r_st_sw_drive", "dw_loads_off", "buf_bias_ratio", "standby_keep",
                         "complementary_tails")
#: Parameters of the look-ahead gating alone: set away from their defaults without standby_gate, refused.
GATING_PARAMS = ("standby_lookahead", "standby_keep", "w_st_sw", "l_st_sw", "r_st_sw_drive")
#: The steering cells' parameters a Monte-Carlo's yield line names where its run sets them (trim_wording).
STEERING_SIZES_WORDED = ("w_st", "w_st_p", "i_standby", "i_dw_buf")
#: The fraction of the standby a gated cell keeps while off (standby_keep): with none, a cell dark for long drifts to
#: its operating point's off state, and two samples of look-ahead bring it back only to 0.25 uA (25 % FS) at 0.5 ns
#: (0.05 uA at 1 ns); 2 % keeps it within the x step's own transient (cosim.circuit_training.standby_gating).
STANDBY_KEEP = 0.02
#: Most samples a gated cell may be switched on ahead of its pixel (standby_lookahead).
MAX_LOOKAHEAD = 4

PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (signals referenced to 0 V)"),
    Param("v_one", "V", 0.232, 0.01, 0.5, "reference supply vone: the \"1\" of 1 - y^2 at the mult cell's y pins"),
    Param("a_one", "1", 0.2, 0.05, 0.95, "weight of vone in the \"1 - y^2\" sum (the squarer's is 1 - a_one)"),
    Param("w_y_tgt", "1", 0.455, 0.05, 0.95, "weight of ytgt in the (Y - y) sum (the follower's y is 1 - w_y_tgt)"),
    Param("one_replica", "1", 0, 0, 1,
          "the \"1\" of 1 - y^2: 0 = the reference supply vone (v_one, a_one: tuned at 27 C, TT); 1 = a replica of the "
          "followers and the squarer at y = 1 (inputs at v_y_ref_cm +- y_scale_v / 2), summed with the squarer at weights "
          "k_one : 1 (Thevenin resistance r_sum_one), so that the sum is K_sq (1 - y^2) at any temperature and corner"),
    Param("r_sum_one", "ohm", R_SUM_ONE_OHM, 1 * K_OHM, 1e6,
          "one_replica: Thevenin resistance of the 1 - y^2 sum at the dw cell's y pins (the default: vone's write gain "
          "within 1.5 %, tuned with k_one at 27 C, TT)"),
    Param("k_one", "1", K_ONE, 0.5, 2.0,
          "one_replica: the replica's weight in the 1 - y^2 sum over the squarer's (the \"1\" is k_one K_sq at y = 1; "
          "the default is tuned for the least DC error at 27 C, TT, as v_one is)"),
    Param("v_y_ref_cm", "V", 0.475, 0.0, 0.6,
          "one_replica: common mode of the replica's y = 1 references (an ideal reference; the current neuron's output "
          "common mode at its defaults)"),
    Param("r_sum", "ohm", 49 * K_OHM, 1 * K_OHM, 1e6, "resistance scale of the passive sums (r_sum / weight)"),
    # signal scales (set by the harness / stated by this design)
    Param("y_scale_v", "V", 0.25, 0.05, 0.5, "V(yp) - V(yn) per unit y (the neuron's y_V); tuned for 0.25"),
    Param("ytgt_scale_v", "V", 0.25, 0.05, 0.5, "V(ytgt) per unit Y; tuned for 0.25"),
    Param("x_scale_v", "V", 0.25, 0.05, 0.5, "V(x_k) per unit x (x in [0, 1]); tuned for 0.25"),
    Param("eta_lambda_half", "1", 0.05, 1e-3, 0.2, "eta lambda / 2 (paper: 0.1 x 1 / 2), folded into the write scale"),
    Param("n_inputs", "1", 0, 0, MAX_INPUTS, "number of input synapses driven (ports x1..xK, w1..wK)"),
    Param("input_stage", "1", 0, 0, 1,
          "each input's write stage: 0 = a Gilbert cell dw x_k and a transconductor with a divider (as designed); "
          "1 = a steering cell: an NMOS pair on the pre-amplified, buffered dw line, cascoded, into a cascoded PMOS "
          "mirror whose output is the pin; its tail is a standby plus x_k times a full scale (an x-coded current "
          "DAC, simulated as an ideal x-controlled source), and a second pair, gates crossed, cancels the "
          "standby's write"),
    Param("n_dw_loads", "1", 0, 0, MAX_DW_LOADS,
          "extra input cells on the dw node, without write stages: the load of the other inputs one dw cell would "
          "drive if it served more than n_inputs (a fan-out study; each draws its Gilbert cell's current)"),
    Param("dw_loads_off", "1", 0, 0, 1,
          "steering cells (input_stage 1) with n_dw_loads: 1 = the fan-out loads are cells switched off by the "
          "standby gating (no tail, no standby: the line load of a gated node's dark pixels); 0 = at x = 1, the "
          "load's worst case"),
    Param("i_write_per_dw_a", "A", I_WRITE_PER_DW_0P5NS_A, -1e-3, 1e-3,
          "write current per unit dw, signed (eqs 13-14); sets the dividers and the pairs' orientation"),
    Param("r_write", "ohm", 100.0, 0.0, 10e3, "the external R_write the dividers are computed for"),
    Param("k_write_bias", "A", K_WRITE_BIAS_A, 1e-8, 1e-4,
          "bias transconductor current per unit (Y - y)(1 - y^2) (measured at the defaults)"),
    Param("k_write_x", "A", K_WRITE_X_A, 1e-8, 1e-4,
          "input transconductor current per unit (Y - y)(1 - y^2) x (measured at the defaults)"),
    Param("r_sh", "ohm", 10 * K_OHM, 10.0, 100 * K_OHM, "divider shunt from each transconductor output to ground"),
    Param("r_gm_out", "ohm", R_GM_OUT_OHM, 1 * K_OHM, 100e6,
          "output resistance of each transconductor (push and pull mirrors in parallel; measured at the defaults)"),
    Param("i_trim_bias", "A", I_TRIM_BIAS_A, -I_TRIM_RANGE_A, I_TRIM_RANGE_A,
          "offset trim: current into the bias transconductor's output"),
    Param("i_trim_x", "A", I_TRIM_X_A, -I_TRIM_RANGE_A, I_TRIM_RANGE_A,
          "offset trim: current into every input transconductor's output"),
    *(Param(f"di_trim_x{k}", "A", 0.0, -I_TRIM_RANGE_A, I_TRIM_RANGE_A,
            f"per-instance trim of input stage {k}, added to i_trim_x (a chip's own calibration sets it)")
      for k in range(1, MAX_INPUTS + 1)),
    # per-instance trims a chip's calibration sets (0 on the nominal circuit; cosim.characterize.opfree_calibration)
    Param("v_trim_e", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V, "offset trim at the dw cell's (Y - y) port"),
    Param("v_trim_o", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V, "offset trim at the dw cell's (1 - y^2) port"),
    Param("v_trim_quad_dw", "V", 0.0, -0.1, 0.1,
          "offset trim between the dw cell's two upper pairs (gilbert_multiplier v_trim_quad): their mismatch "
          "makes the write lopsided in (Y - y)"),
    Param("v_trim_sq", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
          "offset trim at the squarer's x port: the linear term of its y^2"),
    Param("v_trim_wb", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
          "offset trim at the bias transconductor's input (its pair's offset and the dw cell's output offset)"),
    *(Param(f"v_trim_w{k}", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
            f"offset trim at input stage {k}'s transconductor input")
      for k in range(1, MAX_INPUTS + 1)),
    Param("g_trim_bias", "1", 0.0, -G_TRIM_RANGE, G_TRIM_RANGE,
          "gain trim of the bias write: its divider passes (1 + g) times the nominal fraction (r_ser)"),
    *(Param(f"v_trim_p{k}", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
            f"offset trim at input cell {k}'s dw port (an offset there multiplies x_{k})")
      for k in range(1, MAX_INPUTS + 1)),
    *(Param(f"v_trim_q{k}", "V", 0.0, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
            f"offset trim at input cell {k}'s x port (an offset there multiplies dw)")
      for k in range(1, MAX_INPUTS + 1)),
    *(Param(f"g_trim_x{k}", "1", 0.0, -G_TRIM_RANGE, G_TRIM_RANGE,
            f"gain trim of input stage {k}: its divider passes (1 + g) times the nominal fraction (r_ser)")
      for k in range(1, MAX_INPUTS + 1)),
    # followers
    Param("w_sf", "m", 1 * UM, 120 * NM, 20 * UM, "source follower width"),
    Param("l_sf", "m", 100 * NM, 60 * NM, 2 * UM, "source follower length"),
    Param("w_sf_sink", "m", 4 * UM, 120 * NM, 50 * UM, "follower sinks and bias diode width (1:1 mirror)"),
    Param("l_sf_sink", "m", 400 * NM, 60 * NM, 5 * UM, "follower sinks and bias diode length"),
    Param("i_sf", "A", 20 * UM, 2 * UM, 300 * UM, "follower bias reference current"),
    # the Gilbert cells (the squarer is gilbert_multiplier at its defaults, its input networks scaled by sq_net_scale)
    Param("r_load_dw", "ohm", 8 * K_OHM, 1 * K_OHM, 100 * K_OHM,
          "load resistors of the dw cell: its output common mode (vdd - r_load_dw 34 uA) is the input cells' gate level"),
    Param("r_load_x", "ohm", 26.6 * K_OHM, 1 * K_OHM, 200 * K_OHM, "load resistors of the dw x_k Gilbert cells"),
    Param("i_bias_x", "A", 34 * UM, 2 * UM, 300 * UM, "tail current of the dw x_k Gilbert cells"),
    Param("x_pin_net_scale", "1", 1.0, 0.25, 16.0,
          "resistance scale of each dw x_k cell's x_k pin network (its gilbert_multiplier r_y_in, r_y_up, r_y_dn): "
          "k times the resistance draws 1/k of the network's 57 uA from the supplies at the same gate levels, "
          "and slows the pin"),
    Param("gilbert_bias_ratio", "1", 1.0, 1.0, 32.0,
          "the squarer's, the replica's and the dw cell's tail bias diodes at 1/gilbert_bias_ratio of their tails' "
          "width and current (gilbert_multiplier bias_ratio): the same tail currents, the rest of the diodes' saved"),
    Param("sq_net_scale", "1", 1.0, 0.25, 4.0,
          "resistance scale of the two squarers' (y^2 and the replica's) input networks (gilbert_multiplier r_x_in, "
          "r_x_up, r_x_dn, r_y_in, r_y_up, r_y_dn): k times the resistance, the same gate levels, k times their RC "
          "with the gates; below 1 they draw more of the y followers' current (i_sf must carry it)"),
    # transconductors
    Param("w_gm", "m", 2 * UM, 120 * NM, 20 * UM, "transconductor input pair width"),
    Param("l_gm", "m", 60 * NM, 60 * NM, 2 * UM, "transconductor input pair length"),
    Param("w_gm_p", "m", 1 * UM, 120 * NM, 20 * UM, "transconductor PMOS mirrors' width"),
    Param("l_gm_p", "m", 120 * NM, 60 * NM, 2 * UM, "transconductor PMOS mirrors' length"),
    Param("w_gm_n", "m", 0.5 * UM, 120 * NM, 20 * UM, "transconductor NMOS pull mirror's width"),
    Param("l_gm_n", "m", 120 * NM, 60 * NM, 2 * UM, "transconductor NMOS pull mirror's length"),
    Param("w_gm_tail", "m", 2 * UM, 120 * NM, 50 * UM, "transconductor tail and bias diode width"),
    Param("l_gm_tail", "m", 400 * NM, 60 * NM, 5 * UM, "transconductor tail and bias diode length"),
    Param("i_gm_bias", "A", 40 * UM, 1 * UM, 300 * UM, "bias transconductor tail current"),
    Param("i_gm_x", "A", 40 * UM, 1 * UM, 300 * UM, "input transconductors' tail current"),
    # steering input cells (input_stage 1)
    Param("k_steer", "1", K_STEER, 1e-3, 1.0,
          "steering cell: write current per unit (Y - y)(1 - y^2) per ampere of tail at x = 1 (measured at the "
          "defaults); the tail's full scale is |i_write_per_dw_a| eta_lambda_half (1 + g_trim_x{k}) / k_steer"),
    Param("v_trim_steer", "V", V_TRIM_STEER_V, -V_TRIM_RANGE_V, V_TRIM_RANGE_V,
          "steering cells: offset trim at every cell's dw port (their systematic offset; v_trim_p{k} adds each "
          "instance's own)"),
    Param("w_st", "m", 4 * UM, 120 * NM, 20 * UM, "steering cell pair width (moderate inversion at its tail)"),
    Param("l_st", "m", 60 * NM, 60 * NM, 2 * UM, "steering cell pair length"),
    Param("w_st_cas", "m", 4 * UM, 120 * NM, 20 * UM, "steering cell NMOS cascodes' width"),
    Param("l_st_cas", "m", 200 * NM, 60 * NM, 2 * UM, "steering cell NMOS cascodes' length"),
    Param("v_st_cas", "V", 0.25, -0.6, 0.6,
          "steering cells' cascode gate (a shared bias, ideal here): their pair drains sit one V_GS below it"),
    Param("w_st_p", "m", 1 * UM, 120 * NM, 20 * UM, "steering cell PMOS mirror (and its cascodes') width"),
    Param("l_st_p", "m", 100 * NM, 60 * NM, 2 * UM,
          "steering cell PMOS mirror (and its cascodes') length: short, so that the mirror follows the pair as its "
          "tail switches with x"),
    Param("v_st_pcas", "V", -0.05, -0.6, 0.6,
          "steering cells' mirror cascode gate (a shared bias, ideal here)"),
    Param("i_trim_steer", "A", I_TRIM_STEER_A, -I_TRIM_RANGE_A, I_TRIM_RANGE_A,
          "steering cells: output offset trim, current into every cell's pin (the mirror's error on the standby)"),
    *(Param(f"di_trim_steer{k}", "A", 0.0, -I_TRIM_RANGE_A, I_TRIM_RANGE_A,
            f"per-instance output offset trim of steering cell {k}, added to i_trim_steer (a chip's calibration)")
      for k in range(1, MAX_INPUTS + 1)),
    *(Param(f"g_trim_sb{k}", "1", 0.0, -G_TRIM_RANGE, G_TRIM_RANGE,
            f"steering cell {k}: gain trim of its cancelling pair's standby ((1 + g) i_standby), for the two pairs' "
            "mismatch, which leaves a write at x = 0 (a chip's calibration sets it)")
      for k in range(1, MAX_INPUTS + 1)),
    Param("i_standby", "A", I_STANDBY_A, 0.0, 20e-6,
          "steering cells: standby tail of each cell's two pairs (the x-coded pair's DAC adds it; the second pair, "
          "gates crossed, cancels its write), so that the cell's nodes stay biased where x = 0"),
    Param("complementary_tails", "1", 0, 0, 1,
          "steering cells (input_stage 1): 1 = the two pairs' tails are complementary, i_standby + FS (1 + x_k) / 2 "
          "and i_standby + FS (1 - x_k) / 2 (FS the x-coded full scale): their difference writes x_k as before, and "
          "their sum, the current the cell's cascodes and mirror carry, is the same at every x, so a change of x is "
          "no common-mode step for the mirror; 0 = i_standby + FS x_k and i_standby"),
    Param("standby_gate", "1", 0, 0, 1,
          "steering cells (input_stage 1): 1 = each cell's standby is switched off where its x is 0 in this sample "
          "and the next standby_lookahead (its x pin's code is then X_OFF_CODE, circuits.feedback_contract), and its "
          "output reaches the pin through an NMOS switch only where x > 0 (grounded by a second switch otherwise); "
          "0 = every cell biased at every sample"),
    Param("standby_lookahead", "1", 2, 1, MAX_LOOKAHEAD,
          "standby_gate: samples a cell is switched on before its pixel, so that its nodes come back while its output "
          "is grounded (the controller reads that far ahead in the input stream)"),
    Param("standby_keep", "1", STANDBY_KEEP, 0.0, 0.5,
          "standby_gate: the fraction of the standby an off cell keeps. With none, a cell dark for long drifts to its "
          "operating point's off state, from which it takes longer to come back"),
    Param("w_st_sw", "m", 1 * UM, 120 * NM, 20 * UM,
          "standby_gate: width of each cell's two output switches (to the pin, to ground)"),
    Param("l_st_sw", "m", 60 * NM, 60 * NM, 1 * UM, "standby_gate: length of the output switches"),
    Param("r_st_sw_drive", "ohm", 20 * K_OHM, 100.0, 1e6,
          "standby_gate: output resistance of the switches' gate drivers (rail-to-rail); with a switch's gate it sets "
          "the edge (an RC of about 8 ps with the switch's 0.4 fF cgg at the defaults)"),
    Param("w_pre", "m", 4 * UM, 120 * NM, 20 * UM, "dw pre-amplifier pair width (input_stage 1)"),
    Param("l_pre", "m", 60 * NM, 60 * NM, 2 * UM, "dw pre-amplifier pair length"),
    Param("r_pre", "ohm", 10 * K_OHM, 1 * K_OHM, 100 * K_OHM,
          "dw pre-amplifier load resistors: its gain is about gm r_pre, its output common mode vdd - r_pre i_pre / 2"),
    Param("i_pre", "A", 50 * UM, 1 * UM, 1e-3, "dw pre-amplifier tail current (a mirror of the followers' bias)"),
    Param("w_buf", "m", 20 * UM, 120 * NM, 200 * UM, "dw line followers' width (input_stage 1)"),
    Param("l_buf", "m", 60 * NM, 60 * NM, 2 * UM, "dw line followers' length"),
    Param("w_buf_sink", "m", 80 * UM, 120 * NM, 200 * UM, "dw line followers' sinks and bias diode width (1:1)"),
    Param("l_buf_sink", "m", 200 * NM, 60 * NM, 5 * UM, "dw line followers' sinks and bias diode length"),
    Param("i_dw_buf", "A", 1e-3, 1 * UM, 5e-3,
          "dw line followers' bias current, each: 1 mA drives a node's 784 cells (their line load, about 6.8 pF a "
          "line: cosim.circuit_training.steering_feedback) within the block's settling check"),
    Param("buf_bias_ratio", "1", 1.0, 1.0, 32.0,
          "dw line followers (input_stage 1): their bias diode carries i_dw_buf / buf_bias_ratio at w_buf_sink / "
          "buf_bias_ratio (the same current density, so the same sink currents), and its current is saved"),
    Param("c_dw_line", "F", 0.0, 0.0, 20e-12,
          "dw line (input_stage 1): capacitance lumped on each of dwb and dwbn, for the cells not simulated and the "
          "wire (a node's 784 cells load each line like 6.8 pF: cosim.circuit_training.steering_feedback)"),
    # testbench only
    Param("tb_y_cm", "V", 0.475, 0.0, 0.6, "testbench: common mode of yp/yn (current_neuron 0.475 V)"),
    Param("tb_r_y_src", "ohm", 50e3, 1.0, 1e6, "testbench: source resistance of yp/yn (the neuron's r_load)"),
    Param("tb_c_load", "F", 20e-15, 0.0, 2e-12, "testbench: capacitance on each write pin"),
    Param("tb_t_hold", "s", 3e-9, 0.5e-9, 100e-9, "testbench: time each step level is held"),
    Param("tb_calibrate", "1", 0, 0, 1,
          "testbench: 1 = calibrate the instance's trims first (as a chip at power-up; "
          "cosim.characterize.opfree_calibration), and let the testbench's copies stand for that one instance "
          "(the same mismatch draws); 0 = the trims as given"),
    Param("tb_trim_bits", "1", 0, 0, 16,
          "testbench: with tb_calibrate, round each solved trim to a DAC of this many bits over its range "
          "(0 = ideal, continuous trims)"),
)


def ungated(v) -> dict:
    """``v`` with the gating off and its own parameters at their defaults: how a gated instance is calibrated (a chip
    holds every cell biased and connected while it calibrates; the cells are the same devices up to their output
    switches, with the same mismatch draws, which circuits.mismatch keys by device path)."""
    schema = {p.name: p.default for p in PARAMS}
    return {**v, "standby_gate": 0, **{name: schema[name] for name in GATING_PARAMS}}


def set_away(v, names) -> list[str]:
    """Those of ``names`` that ``v`` sets away from their defaults (a default as printed, "60n", may parse to a float
    a rounding away from the Python default, 60 * 1e-9: not counted)."""
    schema = {p.name: p.default for p in PARAMS}
    return [name for name in names if not math.isclose(v[name], schema[name], rel_tol=1e-9, abs_tol=1e-30)]


def stage_gain(v, stage) -> tuple[float, float]:
    """(k_write, gain trim) of write stage ``stage``: "bias" or an input's number."""
    if stage == "bias":
        return v["k_write_bias"], v["g_trim_bias"]
    return v["k_write_x"], v[f"g_trim_x{stage}"]


def divider(v, k_stage: float, gain_trim: float = 0.0) -> dict:
    """Fraction of the transconductor's short-circuit current that must reach R_write, and the r_ser
    that gives it: the current divides between the transconductor's own output resistance r_gm_out,
    r_sh, and r_ser + r_write. ``gain_trim`` g asks for (1 + g) times the nominal fraction (the stage's
    gain trim is its r_ser: a switched resistor bank)."""
    target = write_per_unit_A(v) * (1 + gain_trim)
    fraction = target / k_stage
    g_rest = 1 / v["r_gm_out"] + 1 / v["r_sh"]
    # r_ser = 1/g_write - r_write with g_write = fraction g_rest / (1 - fraction); < 0: out of reach
    r_ser = (1 - fraction) / (fraction * g_rest) - v["r_write"] if fraction < 1 else -1.0
    return {"fraction": fraction, "r_ser": r_ser, "max_fraction": 1 / (1 + g_rest * v["r_write"])}


def derived(v) -> dict:
    """Template values: the passive sums' resistors and the write stages (orientation, trim, divider)."""
    neg = v["i_write_per_dw_a"] < 0
    # the pair's orientation gives the sign: i_write flows out of the push mirror when in_p > in_n
    stages = [{"tag": "b", "in_p": "dwn" if neg else "dw", "in_n": "dw" if neg else "dwn",
               "i_tail": v["i_gm_bias"], "v_trim": v["v_trim_wb"],
               "i_trim": v["i_trim_bias"], "r_ser": divider(v, *stage_gain(v, "bias"))["r_ser"], "pin": "wbias"}]
    steering = bool(v["input_stage"])
    for k in range(1, 0 if steering else int(v["n_inputs"]) + 1):
        p, n = f"gxp{k}", f"gxn{k}"
        stages.append({"tag": f"x{k}", "in_p": n if neg else p, "in_n": p if neg else n,
                       "i_tail": v["i_gm_x"], "v_trim": v[f"v_trim_w{k}"],
                       "i_trim": v["i_trim_x"] + v[f"di_trim_x{k}"], "r_ser": divider(v, *stage_gain(v, k))["r_ser"],
                       "pin": f"w{k}"})
    return {"stages": stages, "steer": steering_cells(v) if steering else [],
            "w_pre_tail": v["w_buf_sink"] * v["i_pre"] / v["i_dw_buf"],
            # the followers' bias diode at 1/buf_bias_ratio of their current and width: the same current density
            "w_buf_diode": v["w_buf_sink"] / v["buf_bias_ratio"], "i_buf_ref": v["i_dw_buf"] / v["buf_bias_ratio"],
            "r_e_tgt": v["r_sum"] / v["w_y_tgt"], "r_e_y": v["r_sum"] / (1 - v["w_y_tgt"]),
            **one_sum(v)}


def one_sum(v) -> dict:
    """The 1 - y^2 sum's resistors (ohm), and with one_replica its y = 1 references (V)."""
    if not v["one_replica"]:
        return {"r_one_ref": v["r_sum"] / v["a_one"], "r_one_sq": v["r_sum"] / (1 - v["a_one"])}
    half, k = v["y_scale_v"] / 2, v["k_one"]
    # weights k / (1 + k) and 1 / (1 + k) with the Thevenin resistance r_sum_one
    return {"r_one_ref": v["r_sum_one"] * (1 + k) / k, "r_one_sq": v["r_sum_one"] * (1 + k),
            "v_ref_p": v["v_y_ref_cm"] + half, "v_ref_n": v["v_y_ref_cm"] - half}


def steering_tail_A(v, gain_trim: float = 0.0) -> float:
    """A steering cell's x-coded tail at x = 1 (A), beyond its standby: the write scale over the cell's gain k_steer,
    times (1 + its gain trim) (the x-coded DAC's full scale)."""
    return write_per_unit_A(v) * (1 + gain_trim) / v["k_steer"]


def complementary_tails(v, full_scale_A: float, standby_trim: float) -> dict:
    """With ``complementary_tails``: each tail's constant part (A, at x = 0) and its slope per volt of the x pin:
    the x-coded pair i_standby + FS/2 + FS x/2, the cancelling pair (1 + g_trim_sb)(i_standby + FS/2) - FS x/2 (the
    gain trim balances the two at x = 0). Their difference writes FS x as without; their sum does not move with x."""
    if not v["complementary_tails"]:
        return {"complementary": False}
    half = full_scale_A / 2
    return {"complementary": True, "i_base": v["i_standby"] + half, "i_half_per_v": half / v["x_scale_v"],
            "i_base_cancel": (v["i_standby"] + half) * (1 + standby_trim)}


def steering_cells(v) -> list[dict]:
    """Template rows of the steering cells: the n_inputs driven ones (tail: the standby plus x_k times its full
    scale), then the n_dw_loads fan-out loads (tail at x = 1, output to ground)."""
    neg = v["i_write_per_dw_a"] < 0
    # the pair's a side feeds the PMOS diode, so the pin gets I_a - I_b: a on dwb gives + for dw > dwn
    in_p, in_n = ("dwbn", "dwb") if neg else ("dwb", "dwbn")
    gated = bool(v["standby_gate"])
    # gated: the x pin's code below 0 turns the standby off (fully at X_OFF_CODE), above X_CONNECT_CODE the output on
    gate = {"gate": gated, "v_off": -X_OFF_CODE * v["x_scale_v"], "v_connect": X_CONNECT_CODE * v["x_scale_v"],
            "keep_rest": 1.0 - v["standby_keep"]}
    cells = [{"tag": f"x{k}", "trim_source": f"v_tp{k}", "pin": f"w{k}", "out": f"co{k}" if gated else f"w{k}",
              "in_p": in_p, "in_n": in_n, **gate,
              "v_trim": v["v_trim_steer"] + v[f"v_trim_p{k}"], "x_node": f"x{k}", "load": 0,
              "i_per_v": steering_tail_A(v, v[f"g_trim_x{k}"]) / v["x_scale_v"],
              "i_tail": steering_tail_A(v, v[f"g_trim_x{k}"]),
              "i_trim": v["i_trim_steer"] + v[f"di_trim_steer{k}"],
              "i_standby_cancel": v["i_standby"] * (1 + v[f"g_trim_sb{k}"]),
              **complementary_tails(v, steering_tail_A(v, v[f"g_trim_x{k}"]), v[f"g_trim_sb{k}"])}
             for k in range(1, int(v["n_inputs"]) + 1)]
    # a load's tails are held at x = 1, where complementary tails are the same as the designed ones
    cells += [{"tag": f"l{j}", "trim_source": f"v_tpl{j}", "pin": f"wl{j}", "out": f"wl{j}", "gate": False,
               "complementary": False,
               "in_p": in_p, "in_n": in_n,
               "v_trim": v["v_trim_steer"], "load": 1,
               # dw_loads_off: the loads stand for gated cells switched off (no tail, no standby)
               "i_tail_with_standby": 0.0 if v["dw_loads_off"] else steering_tail_A(v) + v["i_standby"],
               "i_standby_cancel": 0.0 if v["dw_loads_off"] else v["i_standby"]}
              for j in range(1, int(v["n_dw_loads"]) + 1)]
    return cells


def stage_probes(v) -> list[StageProbe]:
    """The signal path's stages in order, each where its output is a voltage: the y followers, the squarer, the dw
    cell's two passive sums, dw, the bias write's transconductor output; then the input stage (steering: the dw line's
    pre-amplifier and its followers' line; Gilbert: each input cell's output)."""
    probes = [StageProbe("followers", "sfp", "sfn", "the y followers' outputs: y, buffered", ("neuron",)),
              StageProbe("squarer", "sqp", "sqn", "the squarer's output: y^2", ("followers",)),
              StageProbe("target_sum", "ep", "en", "the dw cell's x pins: the passive sum Y - y",
                         ("followers", "target")),
              StageProbe("one_minus_y2_sum", "op", "on", "the dw cell's y pins: the passive sum 1 - y^2", ("squarer",)),
              StageProbe("dw", "dw", "dwn", "the dw cell's output: (Y - y)(1 - y^2)", ("target_sum", "one_minus_y2_sum")),
              StageProbe("bias_stage", "ob", None, "the bias write's transconductor output, before its divider", ("dw",),
                         ("bias",))]
    n = int(v["n_inputs"])
    if v["input_stage"] and n + int(v["n_dw_loads"]) > 0:
        probes += [StageProbe("preamp", "prep", "pren", "the dw line's pre-amplifier output (gain gm r_pre)", ("dw",)),
                   StageProbe("dw_line", "dwb", "dwbn", "the dw line every steering cell's pair hangs on", ("preamp",),
                              ("inputs",))]
    elif not v["input_stage"]:
        # a cell's x is not a recorded signal: the cells get no own-lag figure (their writes do, from their outputs)
        probes += [StageProbe(f"input_{k}_cell", f"gxp{k}", f"gxn{k}", f"input {k}'s Gilbert cell output: dw x_{k}",
                               (), (f"input_{k}",))
                   for k in range(1, n + 1)]
    return probes


def scales(v) -> dict[str, float]:
    return {"y_V": v["y_scale_v"], "Y_V": v["ytgt_scale_v"], "x_V": v["x_scale_v"],
            "i_write_per_dw_a": v["i_write_per_dw_a"]}


def _checks(v):
    if problem := check_n_inputs(v):
        return problem
    for name in ("tb_calibrate", "tb_trim_bits", "n_dw_loads", "dw_loads_off"):
        if v[name] != int(v[name]):
            return f"{name} must be an integer, got {v[name]:g}"
    if v["tb_calibrate"] and v["n_inputs"] < 1:
        return "tb_calibrate = 1 needs n_inputs >= 1: the calibration solves the input stages' trims too"
    if v["tb_trim_bits"] and not v["tb_calibrate"]:
        return "tb_trim_bits rounds the calibration's trims: it needs tb_calibrate = 1"
    for name in ("y_scale_v", "ytgt_scale_v", "x_scale_v"):
        if abs(v[name] / TUNED_SCALE_V - 1) > 0.01:
            return (f"{name} = {v[name]:g} V: opfree_feedback's passive sums and v_one are tuned for "
                    f"{TUNED_SCALE_V:g} V per unit (the current neuron at its defaults); other scales are refused")
    if abs(v["i_write_per_dw_a"]) < 1e-10:
        return "|i_write_per_dw_a| must be at least 1e-10 A"
    if v["input_stage"] != int(v["input_stage"]):
        stages = ", ".join(f"{k} = {name}" for k, name in INPUT_STAGES.items())
        return f"input_stage must be 0 or 1 ({stages}), got {v['input_stage']:g}"
    if v["dw_loads_off"] and (v["dw_loads_off"] != 1 or v["n_dw_loads"] < 1):
        return f"dw_loads_off must be 0 or 1 and needs n_dw_loads >= 1 (the loads it switches off), got {v['dw_loads_off']:g}"
    if v["complementary_tails"] not in (0, 1):
        return f"complementary_tails must be 0 or 1, got {v['complementary_tails']:g}"
    if v["one_replica"] not in (0, 1):
        return f"one_replica must be 0 or 1, got {v['one_replica']:g}"
    if given := set_away(v, VONE_PARAMS if v["one_replica"] else REPLICA_PARAMS):
        return (f"{', '.join(given)}: set away from the default, but one_replica = {int(v['one_replica'])} takes the "
                f"\"1\" of 1 - y^2 from {'the replica' if v['one_replica'] else 'vone'}; refused rather than ignored")
    if v["standby_gate"] not in (0, 1) or v["standby_lookahead"] != int(v["standby_lookahead"]):
        return (f"standby_gate must be 0 or 1 and standby_lookahead an integer, got {v['standby_gate']:g} and "
                f"{v['standby_lookahead']:g}")
    if not v["standby_gate"] and (given := set_away(v, GATING_PARAMS)):
        return (f"{', '.join(given)}: set away from the default, but standby_gate = 0 has no gating; refused rather "
                "than ignored")
    if given := set_away(v, STEERING_INPUT_PARAMS if not v["input_stage"] else GILBERT_INPUT_PARAMS):
        return (f"{', '.join(given)}: set away from the default, but input_stage = {int(v['input_stage'])} "
                f"({INPUT_STAGES[int(v['input_stage'])]}) has no such part; refused rather than ignored")
    for stage in ("bias", *range(1, 0 if v["input_stage"] else int(v["n_inputs"]) + 1)):
        k, g = stage_gain(v, stage)
        d = divider(v, k, g)
        if d["r_ser"] < 0:
            trim, gain = ("g_trim_bias", "k_write_bias") if stage == "bias" else (f"g_trim_x{stage}", "k_write_x")
            return (f"|i_write_per_dw_a| eta_lambda_half (1 + {trim}) = "
                    f"{abs(v['i_write_per_dw_a']) * v['eta_lambda_half'] * (1 + g):.4g} A per unit needs "
                    f"{d['fraction']:.3g} of write stage {stage}'s {gain} = {k:.4g} A, more than the divider passes "
                    f"({d['max_fraction']:.3g} with r_ser = 0); lower |i_write_per_dw_a| or {trim}, or raise r_sh "
                    f"or {gain} (its transconductor's tail current sets it)")
    return None


def children(v):
    supplies = {"vdd": v["vdd"], "vss": v["vss"]}
    # the dw cell's pins are the passive sums' outputs: its own series arms at their minimum, so that
    # r_sum (the sums' Thevenin resistance) takes their place in its input networks
    # r_sum sets the speed of the sums: the cell's networks are scaled with it (same ratios, same gate levels)
    from circuits.registry import get_block

    cell = get_block("gilbert_multiplier").schema
    scale = (v["r_sum"] + SUM_CELL_R_IN_OHM) / cell["r_x_in"].default
    arms = {name: cell[name].default * scale for name in GILBERT_ARMS}
    lean = {"bias_ratio": v["gilbert_bias_ratio"]}
    # sq_net_scale != 1: the squarers' input networks scaled (at 1, gilbert_multiplier's own: the same netlist)
    nets = {} if v["sq_net_scale"] == 1.0 else {name: cell[name].default * v["sq_net_scale"] for name in SQUARER_NETS}
    kids = {"sq": ("gilbert_multiplier", {**supplies, **lean, **nets}),
            "mult": ("gilbert_multiplier", {**supplies, **arms, **lean, "r_x_in": SUM_CELL_R_IN_OHM,
                                            "r_y_in": SUM_CELL_R_IN_OHM, "r_load": v["r_load_dw"],
                                            "v_trim_quad": v["v_trim_quad_dw"]})}
    if not v["input_stage"] and (v["n_inputs"] >= 1 or v["n_dw_loads"] >= 1):
        # dw reaches the input cells' upper quads directly (its common mode is their gate level): no
        # resistor network loads dw, so the bias write does not depend on how many inputs there are
        kids["mult_x"] = ("gilbert_multiplier", {**supplies, "r_load": v["r_load_x"], "i_bias": v["i_bias_x"],
                                                 "r_x_in": SUM_CELL_R_IN_OHM, "r_x_up": OPEN_ARM_OHM,
                                                 "r_x_dn": OPEN_ARM_OHM,
                                                 **{arm: cell[arm].default * v["x_pin_net_scale"]
                                                    for arm in X_PIN_NET}})
    return kids


def trim_wording(fixed) -> str:
    """The trims a run with these fixed values has, in words: nominal, or each instance calibrated first (with
    steering input cells, said so, gated or not, with their mirror width and standby where set; with the replica "1",
    said so)."""
    from circuits.params import spice_number

    sized = ", ".join(f"{name} {spice_number(fixed[name])}" for name in STEERING_SIZES_WORDED if name in fixed)
    cells = ((("gated " if fixed.get("standby_gate") else "") + "steering input cells"
              + (" with complementary tails" if fixed.get("complementary_tails") else "")
              + (f" ({sized})" if sized else "") + ", ") if fixed.get("input_stage") else "")
    cells = ("the \"1\" of 1 - y^2 from a replica, " if fixed.get("one_replica") else "") + cells
    if not fixed.get("tb_calibrate"):
        return cells + trims_as_given(fixed, PARAMS)
    bits = int(fixed.get("tb_trim_bits", 0))
    return f"{cells}each instance calibrated ({f'{bits}-bit trim DACs' if bits else 'ideal trims'})"


def testbench_analyses(v):
    """DC sweep of y (copies 0: Y = -1, 1: Y = +1) and the y / Y step transient."""
    y_fs = v["y_scale_v"]
    n = int(v["n_inputs"])
    dc_print = dc_printables(("v(dw_0,dwn_0)", "v(dw_1,dwn_1)"), n)
    tr_print = ("i(vm_b_ty)", "i(vm_b_tt)") + tuple(f"i(vm_w{n}_{j})" for j in ("ty", "tt") if n)
    return (
        DC("vyd", -y_fs, y_fs, 2 * y_fs / DC_STEPS, printable=dc_print),
        Tran(2e-12, T_STEP_S + 2 * v["tb_t_hold"], 0.0, 5e-12, printable=tr_print),
    )


BLOCK = register(Block(
    name="opfree_feedback",
    characterizer="cosim.characterize.opfree_feedback",
    title="SGD feedback without op-amps: followers, Gilbert cells, passive sums, transconductor writes (issue 19)",
    summary="followers and two Gilbert cells compute (Y - y)(1 - y^2) with passive weighted sums at their pins; "
            "per input a Gilbert cell dw x_k; transconductors and resistor dividers drive the write currents",
    ports=feedback_ports((Port("dw", "output", "dw, positive side: V(dw) - V(dwn) is proportional to (Y - y)(1 - y^2)"),
                          Port("dwn", "output", "dw, negative side")), "about 0.475 V"),
    params=PARAMS,
    template="opfree_feedback.cir.j2",
    testbench="opfree_feedback_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=("y: V(yp)-V(yn) = 0.25 V/unit; Y: V(ytgt) = 0.25 V/unit; x: V(x_k) = 0.25 V/unit; "
                    "write currents i = i_write_per_dw_a dw into 100 Ohm; vdd +0.6 V, vss -0.6 V, vone +0.232 V"),
    children=children,
    extra_ports=input_ports,
    scales=scales,
    derived=derived,
    testbench_overrides={"n_inputs": TB_INPUTS},
    trim_wording=trim_wording,
    stage_probes=stage_probes,
))
