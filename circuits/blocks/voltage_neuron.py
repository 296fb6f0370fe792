"""``voltage_neuron`` (paper Fig. 3(a) whole): gain chain + differential-pair tan-sigmoid.

I_read (injected into ``iin``) -> child ``gain_chain`` (R_load 1 ohm, three op-amp
stages, G from eq. 8 at ``w_max``) -> child ``diffpair_neuron`` (the pair, reused
as is): V(outp) - V(outn) = A tanh(lambda_circuit G R_load I_read / 2) = A y (eq. 9).

Scaling: the op-amps swing only -0.54..+0.49 V, while V_read = z / lambda_circuit
reaches +-1 V for |z| = 6 (the golden stream goes to I_read = -0.48 uA, z = -6.1).
So by default the chain carries ``v_read_scale`` = 0.5 of V_read (gain G/2) and the
pair's attenuator is set for a slope lambda_circuit / v_read_scale = 12 /V at its input:
the product, and so eq. 9 in terms of I_read, is unchanged. ``v_read_scale`` = 1 is the
paper's literal V_read (then |z| > ~2.5 clips in the chain).

Supplies: one pair for everything, vdd = +0.6 V, vss = -0.6 V (the co-simulation
harness drives vdd/vss only); the pair is re-biased from its own +0.45/-0.75 V with
a wider tail (8 um instead of 2 um) to keep the tail in saturation: docs/blocks/voltage_neuron.md.
"""

from circuits.blocks.gain_chain import W_MAX_GOLDEN, design
from circuits.blocks.gain_chain import BLOCK as CHAIN
from circuits.netlist import DC, Op
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint
from circuits.device import PAPER

NM, UM = 1e-9, 1e-6

# The chain at v_read_scale = 0.5 (stage gain 102) loaded by the pair, calibrated with
# `dwcosim characterize gain_chain --set v_read_scale=0.5 --set auto_cal=1` (and opamp_macro=1).
A0_EFF_VN = 932.78
V_TRIM_VN = -470.1651448e-6
A0_EFF_MACRO_VN = 779.42
V_TRIM_MACRO_VN = -460.0059172e-6

PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply (op-amps and pair)"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (op-amps and pair); signals referred to 0 V"),
    Param("w_max", "1", W_MAX_GOLDEN, 0.05, 1000.0, "largest |w| of training; sets G = eq. 8"),
    Param("v_read_scale", "1", 0.5, 0.1, 1.0,
          "chain output per volt of V_read (0.5: +-1 V of V_read fits the op-amp swing); pair slope lambda/scale"),
    Param("n_stages", "1", 3.0, 2.0, 6.0, "op-amp stages of the chain (paper 3)"),
    Param("r_in", "ohm", 10e3, 1e3, 1e6, "chain: input resistor of each stage"),
    Param("a0_eff", "V/V", A0_EFF_VN, 50.0, 1e6, "chain: open-loop gain of the ratio correction (opamp; calibrated)"),
    Param("a0_eff_macro", "V/V", A0_EFF_MACRO_VN, 50.0, 1e6, "chain: the same for opamp_macro (calibrated)"),
    Param("v_trim", "V", V_TRIM_VN, -20e-3, 20e-3, "chain: offset trim at every op-amp input (opamp; calibrated)"),
    Param("v_trim_macro", "V", V_TRIM_MACRO_VN, -20e-3, 20e-3, "chain: the same for opamp_macro (calibrated)"),
    Param("opamp_macro", "1", 0.0, 0.0, 1.0, "op-amp model: 0 = transistor-level opamp, 1 = opamp_macro"),
    Param("pair_w_in", "m", 60 * NM, 60 * NM, 20 * UM, "pair: input device width (paper 60 nm)"),
    Param("pair_l_in", "m", 80 * NM, 60 * NM, 10 * UM, "pair: input device length (paper 80 nm)"),
    Param("pair_w_tail", "m", 8 * UM, 60 * NM, 50 * UM, "pair: tail and bias mirror width (8 um: headroom at vss = -0.6 V)"),
    Param("pair_l_tail", "m", 400 * NM, 60 * NM, 10 * UM, "pair: tail and bias mirror length"),
    Param("pair_i_bias", "A", 5 * UM, 0.1 * UM, 200 * UM, "pair: tail current"),
    Param("pair_r_load", "ohm", 50e3, 100.0, 10e6, "pair: load resistors; A = pair_i_bias pair_r_load"),
    Param("pair_gm_id", "1/V", 13.35, 1.0, 40.0,
          "pair: gm/I_D of an input device (measured, bare pair at +-0.6 V); sets the attenuator"),
    Param("r_att_total", "ohm", 100e3, 1e3, 10e6, "pair: attenuator series + shunt"),
    Param("i_sweep", "A", 0.5e-6, 1e-9, 1e-3, "testbench: I_read swept over +-i_sweep (golden stream: -0.48 .. 0 uA)"),
    Param("c_load", "F", 5e-15, 0.0, 1e-12, "testbench: load capacitance on each output"),
)


def attenuation(values) -> float:
    """k = r_att_shunt / r_att_total with k pair_gm_id v_read_scale = lambda_circuit."""
    return PAPER.lambda_circuit / (values["v_read_scale"] * values["pair_gm_id"])


def _checks(values):
    k = attenuation(values)
    if not 0.01 <= k <= 0.999:
        return (f"attenuator ratio lambda_circuit / (v_read_scale pair_gm_id) = {k:.3g} must be in "
                f"[0.01, 0.999]: raise v_read_scale or pair_gm_id")
    return None


def chain_values(values) -> dict:
    keys = ("vdd", "vss", "w_max", "v_read_scale", "n_stages", "r_in", "a0_eff", "a0_eff_macro", "v_trim",
            "v_trim_macro", "opamp_macro")
    return {k: values[k] for k in keys}


def children(values):
    k = attenuation(values)
    pair = {"vdd": values["vdd"], "vss": values["vss"], "w_in": values["pair_w_in"], "l_in": values["pair_l_in"],
            "w_tail": values["pair_w_tail"], "l_tail": values["pair_l_tail"], "i_bias": values["pair_i_bias"],
            "r_load": values["pair_r_load"], "r_att_series": (1 - k) * values["r_att_total"],
            "r_att_shunt": k * values["r_att_total"]}
    return {"chain": ("gain_chain", chain_values(values)), "pair": ("diffpair_neuron", pair)}


def scales(values):
    return {"y_V": values["pair_i_bias"] * values["pair_r_load"],
            "v_read_V_per_A": design(CHAIN.resolve(chain_values(values)))["v_per_a"]}


def testbench_analyses(values):
    fs = values["i_sweep"]
    return (Op(), DC("i_dc", -fs, fs, fs / 100, printable=("v(outp)", "v(outn)", "v(vread)")))


BLOCK = register(Block(
    name="voltage_neuron",
    characterizer="cosim.characterize.voltage_neuron",
    title="voltage-mode neuron: R_load + op-amp gain chain + differential-pair tan-sigmoid (paper Fig. 3(a))",
    summary="V(outp)-V(outn) = A tanh(lambda_circuit G R_load I_read / 2), G = eq. 8; children gain_chain and diffpair_neuron",
    ports=(
        Port("iin", "input", "I_read (A), injected from ground into R_load"),
        Port("outp", "output", "positive output"),
        Port("outn", "output", "negative output; V(outp)-V(outn) = A y"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="voltage_neuron.cir.j2",
    testbench="voltage_neuron_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _checks),
    signal_scaling=("I_read in A into iin (78.3 nA per unit z at w_max = 21.5415); internal V(vread) = "
                    "v_read_scale G R_load I_read (1.064 V/uA at defaults); V(outp)-V(outn) = A y, "
                    "A = pair_i_bias pair_r_load = 0.25 V per unit y; vdd = +0.6 V, vss = -0.6 V"),
    children=children,
    scales=scales,
))
