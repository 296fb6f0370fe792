"""``opamp``: two-stage Miller-compensated CMOS op-amp on PTM 65 nm (transistor level).

Topology: NMOS input pair (m_in1 on inn, m_in2 on inp) with a PMOS mirror load,
NMOS tail; PMOS common-source second stage with an NMOS current-sink load;
Miller capacitor c_c in series with a nulling resistor r_z; one NMOS bias
reference (diode m_bias fed by i_bias) mirrored into the tail and the sink.

Split supplies +0.6 V / -0.6 V (1.2 V across any two nodes); signals and the
input common mode are referenced to 0 V. Defaults and the reasoning: see
docs/blocks/opamp.md. Port order ``inp inn out vdd vss`` is shared with
``opamp_macro`` so either can be a child of another block.
"""

from circuits.netlist import AC, DC, Op, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint

NM, UM, FF = 1e-9, 1e-6, 1e-15

SUPPLY_PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (signals referenced to 0 V)"),
)

# Testbench-only parameters, shared with opamp_macro (same bench, same metrics).
TB_PARAMS = (
    Param("c_load", "F", 75 * FF, 0.0, 2e-12, "testbench: load capacitance on every output"),
    Param("r_load", "ohm", 10e3, 100.0, 1e9, "testbench: load resistance to 0 V on every output"),
    Param("v_step", "V", 0.1, 1e-3, 0.4, "testbench: follower small step (settling), 0 to v_step"),
    Param("v_slew_lo", "V", -0.2, -0.6, 0.6, "testbench: follower large step (slew), low level"),
    Param("v_slew_hi", "V", 0.3, -0.6, 0.6, "testbench: follower large step (slew), high level"),
    Param("r_sw_in", "ohm", 10e3, 100.0, 1e7, "testbench: input resistor of the output-swing bench"),
    Param("r_sw_fb", "ohm", 40e3, 100.0, 1e8, "testbench: feedback resistor of the output-swing bench (gain -r_sw_fb/r_sw_in)"),
    Param("t_edge", "s", 2e-9, 0.2e-9, 100e-9, "testbench: time between the step edges"),
)

PARAMS = SUPPLY_PARAMS + (
    Param("i_bias", "A", 50 * UM, 1 * UM, 500 * UM, "bias reference current into m_bias"),
    Param("w_bias", "m", 3 * UM, 120 * NM, 100 * UM, "bias diode m_bias width"),
    Param("l_bias", "m", 200 * NM, 60 * NM, 2 * UM, "bias diode m_bias length (tail/sink mirror: keep l_tail = l_sink = l_bias)"),
    Param("w_tail", "m", 6 * UM, 120 * NM, 200 * UM, "tail m_tail width (I_tail = i_bias w_tail/w_bias)"),
    Param("l_tail", "m", 200 * NM, 60 * NM, 2 * UM, "tail m_tail length"),
    Param("w_in", "m", 6 * UM, 120 * NM, 200 * UM, "input pair m_in1/m_in2 width"),
    Param("l_in", "m", 150 * NM, 60 * NM, 2 * UM, "input pair length"),
    Param("w_load", "m", 6 * UM, 120 * NM, 200 * UM, "PMOS mirror load m_ld1/m_ld2 width"),
    Param("l_load", "m", 150 * NM, 60 * NM, 2 * UM, "PMOS mirror load length"),
    Param("nf_first", "1", 1, 1, 64,
          "gate fingers (BSIM4 nf) of the pair and the mirror load: the card's gate resistance (rgatemod 1) of one "
          "wide finger adds noise that grows with its width (docs/blocks/vg_front_end.md)"),
    Param("w_cs", "m", 24 * UM, 120 * NM, 400 * UM, "second-stage PMOS m_cs width"),
    Param("l_cs", "m", 100 * NM, 60 * NM, 2 * UM, "second-stage PMOS length"),
    Param("w_sink", "m", 18 * UM, 120 * NM, 400 * UM, "second-stage NMOS sink m_sink width (I_2 = i_bias w_sink/w_bias)"),
    Param("l_sink", "m", 200 * NM, 60 * NM, 2 * UM, "second-stage NMOS sink length"),
    Param("c_c", "F", 80 * FF, 1 * FF, 10e-12, "Miller compensation capacitor"),
    Param("r_z", "ohm", 1.5e3, 0.0, 1e6, "nulling resistor in series with c_c"),
) + TB_PARAMS


def testbench_analyses(values):
    """Op (offset, supply current), DC sweep (swing), AC (gain, UGBW, PM), Tran (settling, slew)."""
    v_in_max = 1.2 * (values["vdd"] - values["vss"]) / 2 * values["r_sw_in"] / values["r_sw_fb"]
    t_edge = values["t_edge"]
    return (
        Op(),
        DC("vin_sw", -v_in_max, v_in_max, v_in_max / 120, printable=("v(out_sw)",)),
        AC(20, 1e3, 1e11, printable=("vdb(out_ol)", "vp(out_ol)")),
        Tran(1e-12, 0.1e-9 + 2 * t_edge, max_step_s=min(5e-12, t_edge / 100),
             printable=("v(out_fs)", "v(out_fl)")),
    )


PORTS = (
    Port("inp", "input", "non-inverting input"),
    Port("inn", "input", "inverting input"),
    Port("out", "output", "output"),
    Port("vdd", "supply", "positive supply", "vdd"),
    Port("vss", "supply", "negative supply", "vss"),
)

SIGNAL_SCALING = ("all voltages in volts referred to 0 V (mid-supply); V(out) = A (V(inp) - V(inn)) "
                  "open loop; supplies vdd = +0.6 V, vss = -0.6 V")

def integer_fingers_constraint(values):
    """nf must be a whole number of fingers."""
    if values["nf_first"] != round(values["nf_first"]):
        return f"nf_first must be an integer, got {values['nf_first']:g}"
    return None


BLOCK = register(Block(
    name="opamp",
    characterizer="cosim.characterize.opamp",
    title="two-stage Miller-compensated op-amp (PTM 65 nm, transistor level)",
    summary="NMOS pair + PMOS mirror, PMOS common-source 2nd stage, c_c + r_z Miller compensation; ports inp inn out vdd vss",
    ports=PORTS,
    params=PARAMS,
    template="opamp.cir.j2",
    testbench="opamp_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"), integer_fingers_constraint),
    signal_scaling=SIGNAL_SCALING,
))
