"""``vg_front_end``: the virtual-ground front end between a crossbar column and the current neuron.

A column of one output node is a Norton source (docs/blocks/vg_front_end.md): I_sc = V_source
scale z (eq. 7) in parallel with G_col = ``HardwareModel.column_conductance_S(sum w)`` (7.07 S,
0.14 ohm). The front end holds the column node ``col`` at V(``ref``) (0 V) with an input
conductance G_in (16 S at the defaults; the larger against G_col, the more of I_sc it takes) and
delivers the current it takes from the column, scaled by ``mirror_ratio``, into ``out`` (the
neuron's input node).

Topology (regulated common gate, all PTM 65 nm, +-0.6 V):
- ``m_sink`` (NMOS, mirror of an ideal reference) sinks ``i_bias`` from ``col``;
- ``m_cg`` (NMOS common gate, bulk tied to its source: a deep-n-well device) carries it from the
  mirror node ``d`` into ``col``; a column current I_sc into ``col`` lowers its current by f I_sc,
  f = G_in/(G_in + G_col), G_in = gm (1 + A);
- the booster (child ``booster``: the project ``opamp`` with a widened first stage and no Miller
  capacitor, or ``opamp_macro`` fitted to it) drives the gate from ``col`` against
  V(ref) + ``v_trim`` (the offset trim, found by an operating-point solve);
- ``m_shunt`` (PMOS) supplies ``i_bias - i_mirror`` into ``d``, so the mirror's input diode
  ``m_pm_in`` carries only ``i_mirror`` - f I_sc; ``m_pm_out`` copies it at ``mirror_ratio``
  (``output_multiplier`` devices of width ``w_mirror_out``; the diode is
  ``w_mirror_out output_multiplier / mirror_ratio`` wide) into the 1:1 NMOS mirror
  ``m_nm_in``/``m_nm_out``, whose output sinks from ``out``;
- ``m_cancel`` (PMOS, mirror of an ideal reference ``mirror_ratio * i_mirror``) sources the
  quiescent part back into ``out``, and ``i_out_trim`` (a trim DAC, solved like ``v_trim``)
  removes what the mirrors leave: I(out) = mirror_ratio * mirror_gain * f * I_sc into a 0 V load.

Every W, L, bias and trim is a parameter; derived widths and reference currents are printed in
the subcircuit. The defaults are the design point V_source = 0.3 V (I_sc = 23.5 uA per unit z);
:func:`cosim_overrides` gives the parameters for another V_source (0.082-0.6 V at the golden
w_max) so that the neuron receives the paper's current per unit z.
"""

from __future__ import annotations

from typing import Mapping

from circuits.blocks.current_neuron import R_IN_PER_W_MAX_OHM, V_IN_MAX_V
from circuits.device import PAPER, W_MAX_GOLDEN
from circuits.errors import InputError
from circuits.hardware import HardwareModel
from circuits.netlist import AC, DC, Noise, Op, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint
from circuits.validate import check_real

NM, UM, NS = 1e-9, 1e-6, 1e-9

#: The design point: read voltage per unit x the defaults are sized for (V).
V_SOURCE_DESIGN_V = 0.3
#: Column conductance at zero weights (S): the Norton conductance the defaults are solved for.
G_COL_DEFAULT_S = float(HardwareModel(W_MAX_GOLDEN).column_conductance_S(0.0))
#: Column current per unit z at the design point (A): V_source scale (eq. 7).
I_PER_Z_DESIGN_A = V_SOURCE_DESIGN_V * HardwareModel(W_MAX_GOLDEN).scale_S
#: Largest |z| the testbench sweeps and the mirror is sized for (the golden stream reaches 6.1).
Z_FULL_SCALE = 7.0

# Calibrated model of the defaults (docs/blocks/vg_front_end.md), measured by
# `dwcosim characterize vg_front_end` (metrics g_in_S, mirror_gain, output_resistance_ohm and the
# solved trims); tests/test_vg_front_end.py checks they still are what it measures:
#: Input conductance G_in = gm (1 + A) of the front end at DC (S).
G_IN_S = 16.124
#: Output current per unit of common-gate current change, per unit mirror_ratio (PMOS mirror with
#: unequal drain voltages, then the 1:1 NMOS mirror).
MIRROR_GAIN = 1.0617
#: Supply power of the defaults (W, metric power_W: the common-gate path, the booster and the references, +-0.6 V),
#: for analyses that count the front end without simulating it (cosim.circuit_training.front_end_floor).
SUPPLY_POWER_W = 2.7586e-3
#: Offset trims solved at the defaults (metrics v_trim_solved_V, i_out_trim_solved_A).
V_TRIM_DEFAULT_V = -184.8030156e-6
I_OUT_TRIM_DEFAULT_A = -363.844834e-9
V_TRIM_MACRO_DEFAULT_V = -105.7084113e-6
I_OUT_TRIM_MACRO_DEFAULT_A = -363.8125235e-9

#: Booster: the opamp with its first stage (pair, mirror load, tail) widened by booster_scale from
#: the opamp's 6 um; opamp_macro stands in with this fit of the default booster's open-loop
#: response in the loop (the CG gate as its load; two poles, least squares over 10-500 MHz,
#: where the loop gain crosses 1: within 5 % of |A| there, +1.3 % at DC), its follower offset
#: and its supply current.
OPAMP_FIRST_STAGE_W_M = 6 * UM
BOOSTER_SCALE_DEFAULT = 8.0
BOOSTER_C_C_DEFAULT_F = 1e-15
BOOSTER_MACRO = {"a0": 940.0, "f_p1": 27.46e6, "f_p2": 365.3e6, "v_os": 0.4616e-3, "i_supply": 1.113e-3,
                 "slew_rate": 1e10}

#: Quiescent current of the mirror input at the design point (A): above the column's full-scale
#: current f i_fs, |z| = 7 at V_source up to 0.6 V.
I_MIRROR_DEFAULT_A = 330e-6

#: Testbench step edge, written as a literal in vg_front_end_tb.cir.j2 (pulse ... 1n 10p 10p).
T_STEP_S = 1 * NS


def nominal_fraction(g_col: float) -> float:
    """Delivered fraction of the column current, G_in/(G_in + G_col), with the calibrated G_in."""
    return G_IN_S / (G_IN_S + g_col)


def nominal_transfer(mirror_ratio: float, g_col: float) -> float:
    """I(out) per unit column current (into a 0 V load) of the calibrated model."""
    return mirror_ratio * MIRROR_GAIN * nominal_fraction(g_col)


def mirror_ratio_for(v_source: float, g_col: float = G_COL_DEFAULT_S) -> float:
    """mirror_ratio that makes I(out) into a 0 V load = PAPER.V_source scale z (the paper's current
    per unit z, what current_neuron's r_in is sized for) from a column read at ``v_source``."""
    return (PAPER.V_source_V / v_source) / (MIRROR_GAIN * nominal_fraction(g_col))


#: Output resistance of the defaults at out = 0 V (ohm, metric output_resistance_ohm). The output-side
#: devices keep their current density when cosim_overrides scales them, so R_out goes as 1/mirror_ratio.
R_OUT_OHM = 8.8508e+06
#: Load of the design point: current_neuron's r_in for the golden w_max (ohm).
R_LOAD_DEFAULT_OHM = R_IN_PER_W_MAX_OHM * W_MAX_GOLDEN
#: The design point's ratio: the paper's current per unit z into the neuron's r_in, R_out/(R_out + r_in)
#: of the output current (what cosim_overrides(V_SOURCE_DESIGN_V) gives).
RATIO_DEFAULT = mirror_ratio_for(V_SOURCE_DESIGN_V) * (1.0 + R_LOAD_DEFAULT_OHM / R_OUT_OHM)


#: Range of V_source cosim_overrides serves: up to 0.6 V the mirror's 330 uA input current exceeds the
#: column's full scale (|z| = 7); below, the output quiescent current mirror_ratio i_mirror grows as
#: 1/V_source and R_out falls, so less of the current reaches the neuron (LOAD_FRACTION_MIN).
V_SOURCE_MAX_V = 0.6
LOAD_FRACTION_MIN = 0.75
#: The current gains into the neuron cosim_overrides serves (times the paper's current per unit z).
NEURON_GAIN_RANGE = (1.0, 16.0)


def cosim_overrides(v_source: float, w_max: float = W_MAX_GOLDEN, sum_w: float = 0.0,
                    g_col_S: float | None = None, neuron_gain: float = 1.0) -> dict:
    """Parameters for a column read at ``v_source`` (V per unit x) whose weights sum to ``sum_w``,
    driving current_neuron sized for ``w_max / neuron_gain`` (r_in = 30 kohm w_max / neuron_gain): the neuron
    receives neuron_gain x PAPER.V_source scale z, ``neuron_gain`` times the current per unit z of eq. 7 at the
    paper's 1 mV (so its input node swings as before and its r_in c_in pole is neuron_gain times faster).
    ``g_col_S``: the column's conductance when it is not that of all rows (row gating: the driven rows'; S).

    The column side (bias, common gate, booster, shunt, mirror diode) stays at the defaults, so
    G_in, v_trim and the node voltages are those the defaults were solved for; mirror_ratio follows
    from the calibrated model (G_IN_S, MIRROR_GAIN, and R_OUT_OHM against r_in), and the output side
    scales with it as devices in parallel (``output_multiplier``, the same devices at the same
    current density), so R_out goes as 1/mirror_ratio and the output trim scales with it. Refused
    (with the reason) where the neuron would receive less than LOAD_FRACTION_MIN of the output
    current or the mirror could not carry |z| = 7.
    """
    check_real("v_source", v_source, 0.0, V_SOURCE_MAX_V, lo_open=True, unit="V")
    check_real("neuron_gain", neuron_gain, *NEURON_GAIN_RANGE)
    hw = HardwareModel(w_max)
    g_col = float(hw.column_conductance_S(sum_w)) if g_col_S is None else check_real("g_col_S", g_col_S, 0.0,
                                                                                       lo_open=True, unit="S")
    r_load = R_IN_PER_W_MAX_OHM * w_max / neuron_gain
    ratio_0v = mirror_ratio_for(v_source, g_col) * neuron_gain  # into a 0 V load
    # into r_load: R_out = R_OUT_OHM RATIO_DEFAULT / ratio; the share r_load receives is 1 - x
    load_fraction = 1.0 - ratio_0v * r_load / (R_OUT_OHM * RATIO_DEFAULT)
    if load_fraction < LOAD_FRACTION_MIN:
        raise InputError(
            f"v_source = {v_source:g} V: the front end would need mirror_ratio {ratio_0v:.3g}, an output "
            f"quiescent current of {ratio_0v * I_MIRROR_DEFAULT_A * 1e6:.3g} uA and R_out "
            f"{R_OUT_OHM * RATIO_DEFAULT / ratio_0v / 1e6:.3g} Mohm against r_in {r_load / 1e3:.0f} kohm: the "
            f"neuron would receive {max(load_fraction, 0.0):.2f} of it (at least {LOAD_FRACTION_MIN} asked); "
            "read the column at a larger V_source", "v_source")
    ratio = ratio_0v / load_fraction
    out_scale = ratio / RATIO_DEFAULT  # output-side currents vs the defaults: devices in parallel
    i_per_z = v_source * hw.scale_S
    return {
        "v_source": v_source, "w_max": w_max, "g_col": g_col, "mirror_ratio": ratio, "output_multiplier": out_scale,
        "i_out_trim": I_OUT_TRIM_DEFAULT_A * out_scale, "i_out_trim_macro": I_OUT_TRIM_MACRO_DEFAULT_A * out_scale,
        "r_load": r_load, "i_step": i_per_z, "i_fs": Z_FULL_SCALE * i_per_z,
    }


PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (col, ref and out at 0 V)"),
    Param("i_bias", "A", 1e-3, 10 * UM, 5e-3, "bias sink on col: the common gate's quiescent current (sets its gm)"),
    Param("w_cg", "m", 200 * UM, 1 * UM, 2000 * UM, "common-gate NMOS m_cg width (bulk tied to its source)"),
    Param("l_cg", "m", 80 * NM, 60e-9, 1 * UM, "common-gate NMOS length"),
    Param("w_sink", "m", 200 * UM, 1 * UM, 2000 * UM, "bias sink m_sink width"),
    Param("l_sink", "m", 500 * NM, 60e-9, 5 * UM, "bias sink length (and its reference diode's)"),
    Param("w_shunt", "m", 200 * UM, 1 * UM, 2000 * UM, "PMOS shunt m_shunt width: i_bias - i_mirror past the mirror"),
    Param("l_shunt", "m", 200 * NM, 60e-9, 5 * UM, "PMOS shunt length (and its reference diode's)"),
    Param("bias_ref_ratio", "1", 10.0, 1.0, 100.0,
          "sink and shunt mirror ratio: their ideal references carry 1/ratio of the current "
          "into diodes of width W/ratio"),
    Param("i_mirror", "A", I_MIRROR_DEFAULT_A, 0.1 * UM, 5e-3,
          "quiescent current of the mirror input diode (must exceed the column's full-scale current)"),
    Param("mirror_ratio", "1", RATIO_DEFAULT, 1e-4, 10.0,
          "PMOS mirror ratio (output / diode width): I(out) = mirror_ratio mirror_gain f I_sc"),
    Param("w_mirror_out", "m", 0.85 * UM, 120e-9, 100 * UM,
          "PMOS mirror output m_pm_out width; the diode m_pm_in is w_mirror_out output_multiplier / mirror_ratio"),
    Param("l_mirror", "m", 100 * NM, 60e-9, 1 * UM,
          "PMOS mirror length (short: its diode sets the CG's drain voltage)"),
    Param("w_nmirror", "m", 0.5 * UM, 120e-9, 100 * UM, "1:1 NMOS output mirror m_nm_in/m_nm_out width"),
    Param("l_nmirror", "m", 1 * UM, 60e-9, 5 * UM, "NMOS output mirror length (output resistance)"),
    Param("w_cancel", "m", 2 * UM, 120e-9, 100 * UM, "PMOS cancellation source m_cancel (and its diode) width"),
    Param("l_cancel", "m", 1 * UM, 60e-9, 5 * UM, "PMOS cancellation source length (output resistance)"),
    Param("output_multiplier", "1", 1.0, 0.05, 50.0,
          "devices in parallel (SPICE m) of the output side: m_pm_out, the NMOS mirror, m_cancel and its diode"),
    Param("booster_scale", "1", BOOSTER_SCALE_DEFAULT, 1.0, 30.0,
          "booster = opamp with w_in = w_load = w_tail = 6 um x booster_scale (tail current x booster_scale)"),
    Param("booster_fingers", "1", 1, 1, 64,
          "gate fingers (BSIM4 nf) of the booster's pair and load: one wide finger's gate resistance dominates its "
          "noise when widened (docs/blocks/vg_front_end.md)"),
    Param("booster_c_c", "F", BOOSTER_C_C_DEFAULT_F, 1e-15, 10e-12,
          "booster Miller capacitor (1 fF: none; the loop is attenuated by gm/G_col, "
          "the opamp's own 80 fF is not needed)"),
    Param("opamp_macro", "1", 0.0, 0.0, 1.0,
          "booster model: 0 = transistor-level opamp, 1 = opamp_macro fitted to the default booster"),
    Param("v_trim", "V", V_TRIM_DEFAULT_V, -20e-3, 20e-3,
          "offset trim: col is held at V(ref) + v_trim + the booster's offset (solved: v_trim_solved_V)"),
    Param("v_trim_macro", "V", V_TRIM_MACRO_DEFAULT_V, -20e-3, 20e-3, "the same trim when opamp_macro = 1"),
    Param("i_out_trim", "A", I_OUT_TRIM_DEFAULT_A, -100 * UM, 100 * UM,
          "output trim DAC, drawn from out to vss: nulls I(out) at I_sc = 0 (solved: i_out_trim_solved_A)"),
    Param("i_out_trim_macro", "A", I_OUT_TRIM_MACRO_DEFAULT_A, -100 * UM, 100 * UM, "the same when opamp_macro = 1"),
    Param("v_source", "V", V_SOURCE_DESIGN_V, 1e-4, 1.0,
          "characterization: read voltage V_source; offsets and the step are stated in units of z at it"),
    Param("w_max", "1", W_MAX_GOLDEN, 0.05, 1000.0,
          "characterization: w_max of the eq. 3 scale (z per ampere); 21.5415: the golden reference run"),
    Param("g_col", "S", G_COL_DEFAULT_S, 0.01, 100.0,
          "testbench: column (Norton) conductance from col to ground, 7.0657 S at zero weights"),
    Param("c_col", "F", 2e-12, 0.0, 20e-12, "testbench: column capacitance (1570 cells x 1.25 fF, estimate)"),
    Param("i_step", "A", I_PER_Z_DESIGN_A, 1e-10, 1e-3,
          "testbench: Norton current step 0 -> i_step at 1 ns (default one unit of z at v_source = 0.3 V)"),
    Param("i_fs", "A", Z_FULL_SCALE * I_PER_Z_DESIGN_A, 1e-10, 5e-3,
          "testbench: DC sweep of the Norton current over +-i_fs (default |z| = 7 at 0.3 V)"),
    Param("r_load", "ohm", R_LOAD_DEFAULT_OHM, 1e3, 10e6,
          "testbench: load of the xrl copy, current_neuron's r_in for w_max (30 kohm x w_max)"),
    Param("c_load", "F", 2e-15, 0.0, 1e-12, "testbench: capacitance on the xrl load (current_neuron's c_in)"),
    Param("t_stop", "s", 60 * NS, 10 * NS, 2e-6, "testbench: transient length (settling is measured to its end)"),
    Param("auto_cal", "1", 0.0, 0.0, 1.0,
          "characterization: 1 = first re-solve v_trim and i_out_trim (passes) and measure with the values found"),
)


def trim_values(values: Mapping[str, float]) -> tuple[float, float]:
    """(v_trim, i_out_trim) in use for this booster model."""
    if values["opamp_macro"] >= 0.5:
        return values["v_trim_macro"], values["i_out_trim_macro"]
    return values["v_trim"], values["i_out_trim"]


def trim_names(values: Mapping[str, float]) -> tuple[str, str]:
    """Names of the (v_trim, i_out_trim) parameters in use for this booster model."""
    return ("v_trim_macro", "i_out_trim_macro") if values["opamp_macro"] >= 0.5 else ("v_trim", "i_out_trim")


def design(values: Mapping[str, float]) -> dict:
    """Derived widths, reference currents and trims of the subcircuit, and testbench values."""
    k = values["bias_ref_ratio"]
    v_trim, i_out_trim = trim_values(values)
    i_shunt = values["i_bias"] - values["i_mirror"]
    return {
        "i_ref_sink": values["i_bias"] / k, "w_sink_ref": values["w_sink"] / k,
        "i_shunt": i_shunt, "i_ref_shunt": i_shunt / k, "w_shunt_ref": values["w_shunt"] / k,
        "w_mirror_in": values["w_mirror_out"] * values["output_multiplier"] / values["mirror_ratio"],
        "i_cancel": values["mirror_ratio"] * values["i_mirror"],
        "v_trim": v_trim, "i_out_trim": i_out_trim,
        # testbench
        "r_col": 1.0 / values["g_col"], "v_untrim": -v_trim,
    }


def _checks(values: Mapping[str, float]) -> str | None:
    for flag in ("opamp_macro", "auto_cal"):
        if values[flag] not in (0.0, 1.0):
            return f"{flag} must be 0 or 1, not {values[flag]:g}"
    if values["opamp_macro"] >= 0.5 and (values["booster_scale"] != BOOSTER_SCALE_DEFAULT
                                         or values["booster_c_c"] != BOOSTER_C_C_DEFAULT_F
                                         or values["booster_fingers"] != 1):
        return ("opamp_macro = 1 stands in for the default booster only (booster_scale "
                f"{BOOSTER_SCALE_DEFAULT:g}, booster_c_c {BOOSTER_C_C_DEFAULT_F:g} F, booster_fingers 1); refit "
                "BOOSTER_MACRO first")
    d = design(values)
    if values["i_mirror"] > 0.95 * values["i_bias"]:
        return (f"i_mirror {values['i_mirror']:.3g} A must stay below 0.95 i_bias ({0.95 * values['i_bias']:.3g} A): "
                "the shunt carries the difference")
    for name in ("w_mirror_in", "w_sink_ref", "w_shunt_ref"):
        if not 120e-9 <= d[name] <= 2000 * UM:
            return f"derived width {name} = {d[name]:.3g} m is outside [120n, 2000u] m; change the ratio or the widths"
    for name in ("i_fs", "i_step"):
        if values[name] > values["i_mirror"]:
            return (f"{name} = {values[name]:.3g} A exceeds i_mirror = {values['i_mirror']:.3g} A: the mirror's "
                    "input diode would turn off; raise i_mirror")
    v_load = nominal_transfer(values["mirror_ratio"], values["g_col"]) * values["i_fs"] * values["r_load"]
    if v_load > V_IN_MAX_V:
        return (f"the full-scale output into r_load, about {v_load:.3g} V, exceeds the neuron's input limit "
                f"{V_IN_MAX_V:g} V; lower i_fs, mirror_ratio or r_load")
    return None


def children(values: Mapping[str, float]) -> dict:
    supplies = {"vdd": values["vdd"], "vss": values["vss"]}
    if values["opamp_macro"] >= 0.5:
        return {"booster": ("opamp_macro", {**supplies, **BOOSTER_MACRO})}
    w = OPAMP_FIRST_STAGE_W_M * values["booster_scale"]
    return {"booster": ("opamp", {**supplies, "w_in": w, "w_load": w, "w_tail": w, "c_c": values["booster_c_c"],
                                  "nf_first": values["booster_fingers"]})}


def testbench_analyses(values: Mapping[str, float]):
    fs = values["i_fs"]
    return (
        Op(),
        DC("isc", -fs, fs, fs / 50, printable=("i(v_load)",)),
        # plain `ngspice -b` keeps a printed vector only for the first analysis that prints it
        AC(10, 1e3, 1e10, printable=("vm(col)",)),
        Tran(10e-12, values["t_stop"], 0.0, 10e-12, printable=("v(out_rl)",)),
        Noise("n_noise", "isc", 10, 1e3, 1e10),
    )


def scales(values: Mapping[str, float]) -> dict:
    return {"out_per_col": nominal_transfer(values["mirror_ratio"], values["g_col"])}


BLOCK = register(Block(
    name="vg_front_end",
    characterizer="cosim.characterize.vg_front_end",
    title="virtual-ground front end for a crossbar column (regulated common gate, current mirror)",
    summary="bias sink + NMOS common gate on col, op-amp booster (offset trim v_trim), shunt, PMOS ratio "
            "mirror, 1:1 NMOS mirror, bias cancellation and output trim into out",
    ports=(
        Port("col", "input", "the column node (Norton: I_sc in, G_col to ground); held at V(ref)"),
        Port("out", "output",
             "I(out) = mirror_ratio mirror_gain f I_sc into a load held near 0 V (the neuron's input)"),
        Port("ref", "reference", "the column's 0 V reference (the row drivers' ground); the booster holds col there"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="vg_front_end.cir.j2",
    testbench="vg_front_end_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=(f"I(out) = mirror_ratio x mirror_gain x f x I_col amperes per ampere of column current "
                    f"(positive into col -> positive into out), f = G_in/(G_in + G_col), G_in {G_IN_S:g} S, "
                    f"mirror_gain {MIRROR_GAIN:g}: {nominal_transfer(RATIO_DEFAULT, G_COL_DEFAULT_S):.4g} A/A at the "
                    f"defaults (G_col {G_COL_DEFAULT_S:.5g} S), i.e. "
                    f"{PAPER.V_source_V * HardwareModel(W_MAX_GOLDEN).scale_S * 1e9:.1f} nA "
                    f"out per unit z from a column read at V_source = {V_SOURCE_DESIGN_V:g} V "
                    f"({I_PER_Z_DESIGN_A * 1e6:.1f} uA per z); vdd +0.6 V, vss -0.6 V"),
    children=children,
    derived=design,
    scales=scales,
))
