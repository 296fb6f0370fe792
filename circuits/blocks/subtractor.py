"""``subtractor`` (paper Fig. 5(c)): op-amp difference amplifier, V_out = G (V_1 - V_2).

Four resistors: r_in from v2 to the inverting input, r_fb from there to out;
r_in from v1 to the non-inverting input, r_fb from there to ref (0 V).
G = r_fb / r_in (1 at the defaults). The op-amp is the child ``amp``: the
transistor-level ``opamp`` when ``opamp_macro`` = 0, the behavioural
``opamp_macro`` when it is 1 (the convention for every block using an op-amp).
"""

from circuits.netlist import DC, Op, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint

PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (signals referenced to 0 V)"),
    Param("r_in", "ohm", 10e3, 100.0, 10e6, "input resistors (v2 -> inn and v1 -> inp)"),
    Param("r_fb", "ohm", 10e3, 100.0, 10e6, "feedback resistor inn -> out and divider inp -> ref; G = r_fb/r_in"),
    Param("opamp_macro", "1", 0.0, 0.0, 1.0, "op-amp model: 0 = transistor-level opamp, 1 = behavioural opamp_macro"),
    Param("v_fs", "V", 0.2, 0.01, 0.5, "testbench: each input swept over +-v_fs (full scale of V_out: 2 G v_fs)"),
    Param("c_load", "F", 50e-15, 0.0, 2e-12, "testbench: load capacitance on every output"),
    Param("t_edge", "s", 2e-9, 0.2e-9, 100e-9, "testbench: time between the step edges"),
)


def _macro_flag(values):
    if values["opamp_macro"] not in (0.0, 1.0):
        return f"opamp_macro must be 0 (transistor-level opamp) or 1 (opamp_macro), not {values['opamp_macro']:g}"
    return None


def _full_scale_constraint(values):
    fs = 2 * values["r_fb"] / values["r_in"] * values["v_fs"]
    head = min(values["vdd"], -values["vss"])
    if fs > head:
        return (f"full-scale output 2 (r_fb/r_in) v_fs = {fs:.3g} V is beyond the op-amp's "
                f"output range (|V_out| < {head:.3g} V)")
    return None


def children(values):
    amp = "opamp_macro" if values["opamp_macro"] >= 0.5 else "opamp"
    return {"amp": (amp, {"vdd": values["vdd"], "vss": values["vss"]})}


def testbench_analyses(values):
    fs, t_edge = values["v_fs"], values["t_edge"]
    return (
        Op(),
        DC("vin1", -fs, fs, fs / 40, printable=("v(out_a)", "v(out_b)", "v(out_c)", "v(out_cm)")),
        Tran(1e-12, 0.1e-9 + 2 * t_edge, max_step_s=min(5e-12, t_edge / 100), printable=("v(out_s)",)),
    )


BLOCK = register(Block(
    name="subtractor",
    characterizer="cosim.characterize.subtractor",
    title="op-amp subtractor V_out = G (V_1 - V_2) (paper Fig. 5(c))",
    summary="difference amplifier with four resistors, G = r_fb/r_in; op-amp child opamp or opamp_macro",
    ports=(
        Port("v1", "input", "V_1 (added)"),
        Port("v2", "input", "V_2 (subtracted)"),
        Port("ref", "reference", "output reference, 0 V"),
        Port("out", "output", "V_out = G (V_1 - V_2)"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="subtractor.cir.j2",
    testbench="subtractor_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), _macro_flag, _full_scale_constraint),
    signal_scaling=("volts referred to 0 V: V_out = (r_fb/r_in) (V_1 - V_2), G = 1 at defaults; "
                    "inputs in +-v_fs = +-0.2 V, full scale |V_out| <= 2 G v_fs = 0.4 V; vdd +0.6 V, vss -0.6 V"),
    children=children,
))
