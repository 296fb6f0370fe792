"""``rload_front_end``: the paper's R_load path on a loaded crossbar column (voltage neuron, recalibrated).

A column of one output node is a Norton source (docs/read_path.md): I_sc = V_source scale z
(eq. 7) in parallel with G_col = ``HardwareModel.column_conductance_S(sum w)`` (7.0657 S, 0.14 ohm
at zero weights). On the voltage neuron's input (the gain chain's R_load, 1 ohm) the column takes
G_col R_load / (1 + G_col R_load) of I_sc, so R_load receives only 1/(1 + G_col R_load) = 0.124
of it. This block is the voltage neuron (child ``neuron``, reused as it is) with eq. 8's gain
recalibrated for that: its ``w_max`` parameter, which sets G, is given

    w_max x (1 + g_col R_load) / (v_source / 1 mV)

(G is proportional to w_max; a larger read voltage gives v_source / 1 mV times the current per
unit z), so V(outp) - V(outn) = A tanh(z/2) with z = I_sc / (v_source scale) (eq. 9 on the loaded
input). The gain chain's calibration for that gain (offset trim ``v_trim``, ratio correction
``a0_eff``, and their ``_macro`` twins for opamp_macro) are this block's parameters; their defaults
are what the characterization's operating-point solve finds at the defaults (g_col 7.0657 S,
v_source 1 mV). With g_col = 0, v_source = 1 mV and the voltage neuron's own trims the block is
exactly voltage_neuron.

The trims are nanovolt-level: 1 nV of trim error is about 8 mV at the chain output (0.1 z) at the
loaded gain, so another g_col or v_source needs them solved again (``auto_cal``; the
co-simulation solves them for each window's G_col, cosim.cosimulation.read_path).
"""

from __future__ import annotations

import math
from typing import Mapping

from circuits.blocks import voltage_neuron as vn
from circuits.blocks.gain_chain import BLOCK as CHAIN
from circuits.blocks.gain_chain import a0_for_gain, offset_factor
from circuits.device import PAPER, W_MAX_GOLDEN
from circuits.errors import ParameterError
from circuits.hardware import CROSSBAR_ROWS, HardwareModel
from circuits.netlist import DC, Noise, Op, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint

NS = 1e-9

#: Column conductance at zero weights (S): the Norton conductance the defaults are solved for.
G_COL_DEFAULT_S = float(HardwareModel(W_MAX_GOLDEN).column_conductance_S(0.0))
#: Column conductance with every weight at -w_max / +w_max (S): 5.74 / 8.39 S, the bounds the gain
#: must track (the characterization measures the gain there with the default trims).
G_COL_BOUNDS_S = tuple(float(HardwareModel(W_MAX_GOLDEN).column_conductance_S(s * W_MAX_GOLDEN * CROSSBAR_ROWS))
                       for s in (-1, 1))
#: R_load of the chain (gain_chain's default, which voltage_neuron keeps: the paper's 1 ohm): what the
#: column is in parallel with.
R_LOAD_OHM = CHAIN.schema["r_load"].default

# Calibrated defaults (docs/blocks/rload_front_end.md), found with
# `dwcosim characterize rload_front_end --set auto_cal=1` (metrics v_trim_solved_V, a0_eff_solved;
# with --set opamp_macro=1 for the _macro twins); tests/test_rload_front_end.py checks that the
# characterization at the defaults still solves them.
A0_EFF_LOADED = 950.766522
V_TRIM_LOADED = -470.2026066e-6
A0_EFF_MACRO_LOADED = 779.8795735
V_TRIM_MACRO_LOADED = -460.0058884e-6

#: Servo of the bench's offset copy: loop gain at DC (V(vread) nulled to 1e-5 of what the offset alone
#: would give), and the time constant of its low-pass (s): far below the chain's MHz poles, so the
#: loop is stable and frozen at its operating point in the transient and AC analyses.
SERVO_LOOP_GAIN = 1e5
SERVO_TAU_S = 1.0
#: The bench's step edge (rload_front_end_tb.cir.j2: pulse ... 1n 10p 10p).
T_STEP_S = 1 * NS

_NEURON_PARAMS = {p.name: p for p in vn.PARAMS}
#: Parameters passed through to the voltage neuron unchanged (all its circuit parameters but w_max and
#: the chain's calibration, which this block sets for the loaded input).
PASSED = ("vdd", "vss", "v_read_scale", "n_stages", "r_in", "opamp_macro", "pair_w_in", "pair_l_in",
          "pair_w_tail", "pair_l_tail", "pair_i_bias", "pair_r_load", "pair_gm_id", "r_att_total")
CALIBRATION = ("a0_eff", "a0_eff_macro", "v_trim", "v_trim_macro")
#: This block's own parameters in the voltage neuron's place (w_max, its calibration) or beside them.
_OWN = {
    "w_max": (
        Param("w_max", "1", W_MAX_GOLDEN, 0.05, 1000.0,
              "largest |w| of training: the column's eq. 3 scale (I_sc per unit z = v_source scale); eq. 8 is "
              "designed for it, the neuron gets w_max (1 + g_col R_load) / (v_source / 1 mV)"),
        Param("g_col", "S", G_COL_DEFAULT_S, 0.0, 10.0,
              "column (Norton) conductance in parallel with R_load (7.0657 S at zero weights, 5.74..8.39 S at "
              "the weight bounds); 0 = the unloaded voltage neuron"),
        Param("v_source", "V", PAPER.V_source_V, 1e-4, 0.5,
              "read voltage per unit x (the paper's 1 mV): I_sc per unit z is v_source scale, eq. 8's gain / "
              "(v_source / 1 mV)")),
    "a0_eff": (Param("a0_eff", "V/V", A0_EFF_LOADED, 50.0, 1e6,
                     "chain: open-loop gain of the ratio correction at the loaded gain (opamp; calibrated: "
                     "a0_eff_solved)"),),
    "a0_eff_macro": (Param("a0_eff_macro", "V/V", A0_EFF_MACRO_LOADED, 50.0, 1e6,
                           "chain: the same for opamp_macro (calibrated)"),),
    "v_trim": (Param("v_trim", "V", V_TRIM_LOADED, -20e-3, 20e-3,
                     "chain: offset trim at every op-amp input at the loaded gain (opamp; calibrated: "
                     "v_trim_solved_V)"),),
    "v_trim_macro": (Param("v_trim_macro", "V", V_TRIM_MACRO_LOADED, -20e-3, 20e-3,
                           "chain: the same for opamp_macro (calibrated)"),),
    # the voltage neuron's bench sweeps I_read in amperes; this one the Norton current in units of z
    "i_sweep": (Param("z_sweep", "1", 6.4, 0.1, 20.0,
                      "testbench: the Norton current is swept over +-z_sweep units of z (golden stream: -6.1 .. 0)"),
                Param("z_step", "1", 1.0, 0.01, 10.0, "testbench: Norton current step 0 -> z_step units of z at 1 ns")),
}
PARAMS = (
    *(q for p in vn.PARAMS for q in _OWN.get(p.name, (p,))),
    Param("t_stop", "s", 600 * NS, 50 * NS, 5e-6, "testbench: transient length (settling is measured to its end)"),
    Param("auto_cal", "1", 0.0, 0.0, 1.0,
          "characterization: 1 = first re-solve v_trim and a0_eff (passes) and measure with the values found"),
)


def load_factor(values: Mapping[str, float]) -> float:
    """1 + G_col R_load: by how much the column divides the share of I_sc that R_load receives."""
    return 1.0 + values["g_col"] * R_LOAD_OHM


def neuron_w_max(values: Mapping[str, float]) -> float:
    """The voltage neuron's w_max: eq. 8's gain (proportional to w_max) times (1 + G_col R_load), over
    v_source / 1 mV."""
    return values["w_max"] * load_factor(values) / (values["v_source"] / PAPER.V_source_V)


def neuron_values(values: Mapping[str, float]) -> dict:
    """The child voltage_neuron's overrides."""
    return {**{k: values[k] for k in PASSED + CALIBRATION}, "w_max": neuron_w_max(values)}


def chain_values(values: Mapping[str, float]) -> dict:
    """The gain chain's resolved values inside the child neuron."""
    neuron = vn.BLOCK.resolve(neuron_values(values))
    return CHAIN.resolve(vn.chain_values(neuron))


def input_resistance_ohm(values: Mapping[str, float]) -> float:
    """R_load || 1/G_col: volts at iin per ampere of Norton current (the op-amp input takes none)."""
    return R_LOAD_OHM / load_factor(values)


def current_per_z_A(values: Mapping[str, float]) -> float:
    """Norton current per unit z: v_source scale (eq. 7 at v_source)."""
    return values["v_source"] * HardwareModel(values["w_max"]).scale_S


def transimpedance_V_per_A(values: Mapping[str, float]) -> float:
    """Designed chain output V(vread) per ampere of Norton current: v_read_scale / (lambda_circuit I_per_z),
    i.e. V_read = z / lambda_circuit scaled by v_read_scale."""
    return values["v_read_scale"] / (PAPER.lambda_circuit * current_per_z_A(values))


def calibration_names(values: Mapping[str, float]) -> tuple[str, str]:
    """(trim parameter, a0 parameter) in use for this op-amp model."""
    return ("v_trim_macro", "a0_eff_macro") if values["opamp_macro"] >= 0.5 else ("v_trim", "a0_eff")


def trim_from_null(values: Mapping[str, float], v_null: float) -> float:
    """The trim that nulls the chain output, from the input voltage V_null at which the output is null
    with the trim in use: V_null = -F (V_os + v_trim) (gain_chain.offset_factor), so
    v_trim* = v_trim + V_null / F."""
    trim_name, _ = calibration_names(values)
    return values[trim_name] + v_null / offset_factor(chain_values(values))


def a0_from_gain(values: Mapping[str, float], transimpedance_measured: float) -> float:
    """The ratio correction's open-loop gain that explains the measured transimpedance (V(vread) per A of
    Norton current) with the chain's design: the measured chain voltage gain is it over R_load || 1/G_col."""
    return a0_for_gain(chain_values(values), transimpedance_measured / input_resistance_ohm(values))


def design(values: Mapping[str, float]) -> dict:
    """The child's w_max and what the bench needs (its Norton column, servo, sweep and step)."""
    i_per_z = current_per_z_A(values)
    has_col = values["g_col"] > 0
    return {
        "neuron_w_max": neuron_w_max(values), "load_factor": load_factor(values),
        "r_parallel": input_resistance_ohm(values), "i_per_z": i_per_z,
        "transimpedance": transimpedance_V_per_A(values),
        "has_col": has_col, "r_col": 1.0 / values["g_col"] if has_col else 0.0,
        # the servo's current per volt of chain output, for SERVO_LOOP_GAIN at the designed transimpedance
        "k_servo": SERVO_LOOP_GAIN / transimpedance_V_per_A(values),
        "r_servo": 1e6, "c_servo": SERVO_TAU_S / 1e6,
        "i_fs": values["z_sweep"] * i_per_z, "i_step": values["z_step"] * i_per_z,
    }


def _checks(values: Mapping[str, float]) -> str | None:
    if values["auto_cal"] not in (0.0, 1.0):
        return f"auto_cal must be 0 or 1, not {values['auto_cal']:g}"
    w_neuron, allowed = neuron_w_max(values), _NEURON_PARAMS["w_max"]
    if not allowed.min <= w_neuron <= allowed.max:
        return (f"the voltage neuron inside would need w_max (1 + g_col R_load) / (v_source / 1 mV) = {w_neuron:.5g}, "
                f"beyond its {allowed.min:g}..{allowed.max:g}: lower w_max or g_col, or raise v_source")
    try:  # the child neuron and its chain refuse what they cannot do (stage gain, attenuator, ...)
        chain_values(values)
    except ParameterError as exc:  # name the loaded w_max that caused it
        return (f"the voltage neuron at w_max = {neuron_w_max(values):.5g} (w_max (1 + g_col R_load) / "
                f"(v_source / 1 mV)) is refused: {exc}")
    return None


def children(values: Mapping[str, float]) -> dict:
    return {"neuron": ("voltage_neuron", neuron_values(values))}


#: The bench's DC sweep for a trim solve and for the gain at the G_col bounds: +-CALIBRATION_Z units of z
#: (about +-83 mV at the chain output), three points.
CALIBRATION_Z = 1.0
#: Below this chain output offset (V) the trim search steps on xdut itself (Newton, the measured gain);
#: above it (an output near the rails) it takes the servo copy's null, which is right to the 0.1 nV that
#: ngspice solves two identical instances apart (metric v_trim_servo_V against v_trim_solved_V).
NEWTON_RANGE_V = 0.2


def calibration_analyses(values: Mapping[str, float]) -> tuple:
    """What a trim solve runs on the testbench: the operating point (the servo copy's V_null) and a
    three-point sweep of +-CALIBRATION_Z units of z on xdut (its offset and transimpedance)."""
    i = CALIBRATION_Z * current_per_z_A(values)
    return (Op(), DC("isc", -i, i, i, printable=("v(vread)",)))


def calibration_step(values: Mapping[str, float], op: Mapping, dc: Mapping) -> dict:
    """One step of the trim search from a run of :func:`calibration_analyses` on the testbench.

    xdut's chain output at the operating point, I_sc = 0 (the offset the trim in use leaves), and its
    transimpedance over +-CALIBRATION_Z give the step: with the chain output A_v (V_in + F (V_os +
    v_trim)), A_v the measured voltage gain, a Newton step v_trim - V(vread) / (F A_v) nulls it; from
    an output near the rails (or without a usable slope) the servo copy's null (:func:`trim_from_null`)
    is taken instead. The ratio correction's a0 follows from the measured gain (:func:`a0_from_gain`).

    Returns the new values (named as the parameters in use), and what was measured with the values
    given: the chain output offset, the gain error against the designed transimpedance (%), the
    servo's trim and how the step was made."""
    trim_name, a0_name = calibration_names(values)
    i = CALIBRATION_Z * current_per_z_A(values)
    vread = [float(x) for x in dc["v(vread)"]]
    offset = float(op["v(vread)"][0])
    slope = (vread[2] - vread[0]) / (2 * i)
    design_slope = transimpedance_V_per_A(values)
    servo = trim_from_null(values, float(op["v(in_os)"][0]))
    linear = abs(offset) <= NEWTON_RANGE_V and 0.5 < slope / design_slope < 2.0
    if linear:
        a_v = slope / input_resistance_ohm(values)
        trim = values[trim_name] - offset / (offset_factor(chain_values(values)) * a_v)
        a0 = a0_from_gain(values, slope)
    else:
        trim, a0 = servo, values[a0_name]
    return {trim_name: trim, a0_name: a0 if math.isfinite(a0) else values[a0_name],
            "residual_offset_V": offset, "gain_error_pct": 100 * (slope / design_slope - 1),
            "servo_trim_V": servo, "newton": linear}


#: The trim search stops when the chain output offset is below this (V; 6e-6 units of z: the trim's last
#: digit, 1e-16 V, is about 0.8 uV at the chain output) and the gain error below GAIN_TARGET_PCT.
OFFSET_TARGET_V = 0.5e-6
GAIN_TARGET_PCT = 1e-3
CAL_PASSES = 6


def solve_trims(run, overrides: Mapping[str, object] | None = None, passes: int = CAL_PASSES) -> dict:
    """The operating-point search for the chain's trim and ratio correction at these parameters.

    ``run(circuit_text, analyses)`` simulates (an engine's ``run``: its result's ``plot(kind).vectors``).
    Each pass runs :func:`calibration_analyses` on this block's testbench and takes
    :func:`calibration_step`; a0 moves only while the gain error is above GAIN_TARGET_PCT, and the search
    stops at OFFSET_TARGET_V and GAIN_TARGET_PCT or after ``passes`` passes. Returns the best values
    measured (named as the parameters in use) with what was measured with them:
    ``residual_offset_V`` (chain output at I_sc = 0), ``residual_offset_z``, ``gain_error_pct``, and
    ``passes`` (simulations run)."""
    from circuits.render import render  # here: rendering needs the registry, which imports this module

    values = dict(BLOCK.resolve(overrides))
    trim_name, a0_name = calibration_names(values)
    best = None
    for k in range(1, passes + 1):
        netlist = render(BLOCK.name, values, kind="testbench")
        result = run(netlist.circuit, list(calibration_analyses(netlist.values)))
        step = calibration_step(netlist.values, result.plot("op").vectors, result.plot("dc").vectors)
        if best is None or abs(step["residual_offset_V"]) < abs(best["residual_offset_V"]):
            best = {trim_name: values[trim_name], a0_name: values[a0_name], **{
                key: step[key] for key in ("residual_offset_V", "gain_error_pct")}}
        if abs(step["residual_offset_V"]) <= OFFSET_TARGET_V and abs(step["gain_error_pct"]) <= GAIN_TARGET_PCT:
            break
        values[trim_name] = step[trim_name]
        if abs(step["gain_error_pct"]) > GAIN_TARGET_PCT:
            values[a0_name] = step[a0_name]
    best["residual_offset_z"] = best["residual_offset_V"] * PAPER.lambda_circuit / values["v_read_scale"]
    best["passes"] = k
    return best


def testbench_analyses(values: Mapping[str, float]):
    d = design(values)
    return (
        Op(),
        DC("isc", -d["i_fs"], d["i_fs"], d["i_fs"] / 100, printable=("v(outp)", "v(outn)", "v(vread)")),
        # plain `ngspice -b` keeps a printed vector only for the first analysis that prints it
        Tran(0.1 * NS, values["t_stop"], 0.0, 0.1 * NS, printable=("v(y_tr)",)),
        Noise("outp", "isc", 10, 1e3, 1e10, reference="outn"),
    )


def scales(values: Mapping[str, float]) -> dict:
    return {"y_V": values["pair_i_bias"] * values["pair_r_load"],
            "v_read_V_per_A": transimpedance_V_per_A(values)}


def cosim_overrides(v_source: float, w_max: float = W_MAX_GOLDEN, sum_w: float = 0.0,
                    g_col_S: float | None = None) -> dict:
    """Parameters for a window whose column is read at ``v_source`` (V per unit x) with weights summing
    to ``sum_w`` (G_col from :meth:`HardwareModel.column_conductance_S`, or ``g_col_S`` where it is not that
    of all rows: row gating) and the eq. 3 scale of ``w_max``: eq. 8's gain set for that G_col and V_source.
    The trims stay the calibrated defaults (solved at G_col 7.0657 S, 1 mV); at another G_col or V_source
    they must be solved again (the co-simulation does, per window: :func:`solve_trims`)."""
    g_col = float(HardwareModel(w_max).column_conductance_S(sum_w)) if g_col_S is None else float(g_col_S)
    return {"v_source": v_source, "w_max": w_max, "g_col": g_col}


BLOCK = register(Block(
    name="rload_front_end",
    characterizer="cosim.characterize.rload_front_end",
    title="R_load front end on a loaded column: the voltage neuron with eq. 8's gain set for G_col and V_source",
    summary="Norton column I_sc || G_col on the voltage neuron's 1 ohm R_load; child voltage_neuron at "
            "w_max (1 + G_col R_load) / (V_source / 1 mV), chain trims solved for that gain",
    ports=(
        Port("iin", "input", "the column node: Norton current I_sc in, G_col to ground outside the block"),
        Port("outp", "output", "positive output"),
        Port("outn", "output", "negative output; V(outp)-V(outn) = A y, y = tanh(z/2), z = I_sc / (v_source scale)"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="rload_front_end.cir.j2",
    testbench="rload_front_end_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=(f"Norton current I_sc in A into iin with G_col across it: "
                    f"{PAPER.V_source_V * HardwareModel(W_MAX_GOLDEN).scale_S * 1e9:.1f} nA per unit z at "
                    f"v_source 1 mV (w_max {W_MAX_GOLDEN:.6g}); R_load receives 1/(1 + G_col R_load) = "
                    f"{1 / (1 + G_COL_DEFAULT_S * R_LOAD_OHM):.4f} of it at G_col {G_COL_DEFAULT_S:.5g} S; "
                    "internal V(vread) = v_read_scale z / lambda_circuit; V(outp)-V(outn) = A y, "
                    "A = pair_i_bias pair_r_load = 0.25 V per unit y; vdd = +0.6 V, vss = -0.6 V"),
    children=children,
    scales=scales,
    derived=design,
))
