"""``gain_chain`` (paper Fig. 3(a), first part): R_load carrying I_read, then op-amp gain stages.

V(out) = G I_read R_load with G = ``PAPER.gain_eq8(w_max)`` (eq. 8, from the reference
constants in :mod:`circuits.device`; times ``v_read_scale``, 1 = the paper). G is split
evenly over ``n_stages`` (default 3, as the paper) stages of gain g = G^(1/n):

- stage 1 non-inverting (the 1-ohm R_load sees only a gate): r_fb1/r_g1 = n1 - 1;
- stages 2.. inverting (input common mode at 0 V), r_fb/r_in; with an even stage
  count stage 2 is non-inverting too, so the overall sign is always +.

Finite op-amp gain (776 V/V measured, noise gain ~130 per stage: ~14 % low per stage)
is corrected analytically: each ratio is solved from the closed-loop gain with open-loop
gain ``a0_eff`` (default calibrated by the DC solve of ``cosim/characterize/gain_chain.py``).
The input-referred offset (0.46 mV systematic per op-amp, thousands of times the
~0.1 uV signal on R_load) is cancelled by ``v_trim``, a current i_trim = v_trim /
(r_fb1 || r_g1) drawn from stage 1's feedback node, which adds v_trim to the input;
its default is the operating-point solve of the characterization. Both are parameters,
printed in the netlist header and in the subcircuit comments.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

from circuits.netlist import AC, DC, Op, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint
from circuits.device import PAPER, W_MAX_GOLDEN

NS = 1e-9

# Calibrated defaults (see docs/blocks/gain_chain.md): found with
# `dwcosim characterize gain_chain` (metrics a0_eff_solved, offset_trim_solved_V).
A0_EFF_DEFAULT = 941.44
V_TRIM_DEFAULT = -470.1805878e-6
A0_EFF_MACRO_DEFAULT = 779.59


def total_gain(values: Mapping[str, float]) -> float:
    """Eq. 8 gain for these w_max and R_load (the paper's constants), times v_read_scale."""
    consts = dataclasses.replace(PAPER, R_load_ohm=values["r_load"])
    return consts.gain_eq8(values["w_max"]) * values["v_read_scale"]


def stage_kinds(n: int) -> list[str]:
    """'ni' (non-inverting) or 'inv' per stage; an even number of inverting stages."""
    kinds = ["ni"] + ["inv"] * (n - 1)
    if (n - 1) % 2:
        kinds[1] = "ni"
    return kinds


def closed_loop(kind: str, ratio: float, a0: float) -> float:
    """|closed-loop gain| of a stage with r_fb/r_in = ratio and op-amp open-loop gain a0."""
    noise_gain = 1.0 + ratio
    ideal = noise_gain if kind == "ni" else ratio
    return ideal / (1.0 + noise_gain / a0)


def ratio_for(kind: str, gain: float, a0: float) -> float:
    """r_fb/r_in that gives |closed-loop gain| = gain with open-loop gain a0 (inverse of closed_loop)."""
    if kind == "ni":
        return gain / (1.0 - gain / a0) - 1.0
    return gain * (1.0 + 1.0 / a0) / (1.0 - gain / a0)


def a0_for_gain(values: Mapping[str, float], gain_measured: float) -> float:
    """The open-loop gain A (the same for every stage) for which this design's stage ratios give the
    total gain ``gain_measured``: the inverse of the product of :func:`closed_loop` (which rises with A),
    by bisection in log A over (1.01 g_stage, 1e9). NaN when no A in that range explains it."""
    d = design(values)

    def total(a0: float) -> float:
        g = 1.0
        for s in d["stages"]:
            g *= closed_loop(s["kind"], s["ratio"], a0)
        return g

    lo, hi = math.log(d["g_stage"] * 1.01), math.log(1e9)
    if not total(math.exp(lo)) <= gain_measured <= total(math.exp(hi)):
        return float("nan")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if total(math.exp(mid)) < gain_measured:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return math.exp(0.5 * (lo + hi))


def trim_voltage(values: Mapping[str, float]) -> float:
    """The per-op-amp trim in use: v_trim (transistor opamp) or v_trim_macro (opamp_macro)."""
    return values["v_trim_macro"] if values["opamp_macro"] >= 0.5 else values["v_trim"]


def a0_used(values: Mapping[str, float]) -> float:
    """The open-loop gain of the ratio correction: a0_eff (opamp) or a0_eff_macro (opamp_macro)."""
    return values["a0_eff_macro"] if values["opamp_macro"] >= 0.5 else values["a0_eff"]


def calibration_names(values: Mapping[str, float]) -> tuple[str, str]:
    """(a0 parameter, trim parameter) in use for this op-amp model."""
    return ("a0_eff_macro", "v_trim_macro") if values["opamp_macro"] >= 0.5 else ("a0_eff", "v_trim")


def design(values: Mapping[str, float]) -> dict:
    """Stage gains, resistors and trim currents for these parameter values."""
    n = int(round(values["n_stages"]))
    g_total = total_gain(values)
    g = g_total ** (1.0 / n)
    a0 = a0_used(values)
    v_trim = trim_voltage(values)
    stages = []
    for k, kind in enumerate(stage_kinds(n), start=1):
        ratio = ratio_for(kind, g, a0)
        r_in, r_fb = values["r_in"], values["r_in"] * ratio
        stages.append({
            "k": k, "kind": kind, "gain": g, "ratio": ratio, "r_in": r_in, "r_fb": r_fb,
            # trim current drawn from the feedback node: adds v_trim to this op-amp's input
            "i_trim": v_trim * (r_in + r_fb) / (r_in * r_fb),
            "inp": "iin" if k == 1 else f"o{k - 1}", "out": "out" if k == n else f"o{k}",
        })
    return {"g_total": g_total, "g_stage": g, "n": n, "stages": stages, "r_load": values["r_load"],
            "v_trim": v_trim, "v_per_a": g_total * values["r_load"],
            # testbench: half step, and the servo gain giving a loop gain of 1e5 at any G (so an
            # untrimmed 0.5 mV offset needs only ~10 mV at the servo's output)
            "i_half": values["i_step"] / 2, "k_servo": -1e5 / g_total}


def offset_factor(values: Mapping[str, float]) -> float:
    """F in V_in,null = -F (V_os + v_trim): the input that nulls the output when every
    op-amp has the same offset e = V_os + v_trim (linear stage model with a0_eff)."""
    d = design(values)
    a0 = a0_used(values)
    total, s_prod = 0.0, 1.0
    for st in reversed(d["stages"]):
        noise = (1.0 + st["ratio"]) / (1.0 + (1.0 + st["ratio"]) / a0)
        s = closed_loop(st["kind"], st["ratio"], a0) * (1 if st["kind"] == "ni" else -1)
        total += noise * s_prod
        s_prod *= s
    return total / s_prod


PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply of the op-amps"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply of the op-amps (signals referred to 0 V)"),
    Param("w_max", "1", W_MAX_GOLDEN, 0.05, 1000.0,
          "largest |w| of software training; sets G = eq. 8 (21.5415: the golden reference run)"),
    Param("r_load", "ohm", PAPER.R_load_ohm, 0.01, 1e3, "R_load carrying I_read (paper 1 ohm); eq. 8 uses it"),
    Param("v_read_scale", "1", 1.0, 0.1, 1.0,
          "output volts per volt of the paper's V_read (1 = eq. 8 exactly; voltage_neuron may use 0.5)"),
    Param("n_stages", "1", 3.0, 2.0, 6.0, "number of op-amp stages (paper 3), each of gain G^(1/n)"),
    Param("r_in", "ohm", 10e3, 1e3, 1e6, "input resistor of each stage (stage 1: r_g to ground); r_fb = ratio r_in"),
    Param("a0_eff", "V/V", A0_EFF_DEFAULT, 50.0, 1e6,
          "op-amp open-loop gain used to correct the stage ratios (calibrated: a0_eff_solved)"),
    Param("v_trim", "V", V_TRIM_DEFAULT, -20e-3, 20e-3,
          "offset trim added at every op-amp's input (transistor opamp; calibrated: offset_trim_solved_V)"),
    Param("v_trim_macro", "V", -460.0059e-6, -20e-3, 20e-3,
          "the same trim when opamp_macro = 1 (about -v_os of opamp_macro; calibrated likewise)"),
    Param("a0_eff_macro", "V/V", A0_EFF_MACRO_DEFAULT, 50.0, 1e6,
          "the same when opamp_macro = 1 (calibrated likewise)"),
    Param("opamp_macro", "1", 0.0, 0.0, 1.0, "op-amp model: 0 = transistor-level opamp, 1 = behavioural opamp_macro"),
    Param("i_fs", "A", 0.35e-6, 1e-9, 1e-3, "testbench: DC sweep of I_read over +-i_fs"),
    Param("i_step", "A", 0.1e-6, 1e-10, 1e-3,
          "testbench: transient step of I_read, -i_step/2 -> +i_step/2 (golden stream: median 0.09 uA)"),
    Param("c_load", "F", 50e-15, 0.0, 2e-12, "testbench: load capacitance on the output"),
    Param("t_stop", "s", 400 * NS, 20 * NS, 5e-6, "testbench: transient length (1 % settling is measured inside it)"),
    Param("auto_cal", "1", 0.0, 0.0, 1.0,
          "characterization: 1 = first re-solve the trim and a0 (3 passes) and measure with the values found"),
)


def _checks(values):
    if values["opamp_macro"] not in (0.0, 1.0):
        return f"opamp_macro must be 0 (transistor-level opamp) or 1 (opamp_macro), not {values['opamp_macro']:g}"
    if values["auto_cal"] not in (0.0, 1.0):
        return f"auto_cal must be 0 or 1, not {values['auto_cal']:g}"
    if values["n_stages"] != round(values["n_stages"]):
        return f"n_stages must be an integer, not {values['n_stages']:g}"
    d = design(values)
    if d["g_stage"] > a0_used(values) / 3:
        return (f"stage gain {d['g_stage']:.4g} (G = {d['g_total']:.4g} over {d['n']} stages) is above "
                f"a0_eff/3 = {a0_used(values) / 3:.4g}: too little loop gain; use more stages")
    if d["g_stage"] < 1.5:
        return f"stage gain {d['g_stage']:.3g} below 1.5: use fewer stages"
    return None


def children(values):
    amp = "opamp_macro" if values["opamp_macro"] >= 0.5 else "opamp"
    return {"amp": (amp, {"vdd": values["vdd"], "vss": values["vss"]})}


def testbench_analyses(values):
    fs = values["i_fs"]
    return (
        Op(),
        DC("i_dc", -fs, fs, fs / 140, printable=("v(out_dc)",)),
        AC(20, 1e3, 1e10, printable=("vdb(out_ac)",)),
        Tran(0.1 * NS, values["t_stop"], 0.0, 0.1 * NS, printable=("v(out_tr)",)),
    )


def scales(values):
    return {"v_read_V_per_A": design(values)["v_per_a"]}


BLOCK = register(Block(
    name="gain_chain",
    characterizer="cosim.characterize.gain_chain",
    title="R_load + op-amp gain chain, V_read = G I_read R_load, G from eq. 8 (paper Fig. 3(a))",
    summary="I_read into R_load (1 ohm), non-inverting stage then inverting stages of gain G^(1/n); ratios corrected for a0_eff; input offset trim v_trim",
    ports=(
        Port("iin", "input", "I_read (A), injected from ground into the top of R_load"),
        Port("out", "output", "V_read = G R_load I_read (V, vs ground)"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="gain_chain.cir.j2",
    testbench="gain_chain_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=("I_read in A into iin; V(out) = G R_load I_read = v_read_scale V_read, "
                    "G = eq. 8 = 2.127e6 at w_max = 21.5415 (2.127 V per uA, lambda_circuit V_read = z: "
                    "78.3 nA and 0.167 V per unit z); op-amps on vdd = +0.6 V, vss = -0.6 V"),
    children=children,
    scales=scales,
    derived=design,
))
