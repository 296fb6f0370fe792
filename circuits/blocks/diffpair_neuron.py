"""``diffpair_neuron``: the MOSFET differential pair giving the tan-sigmoid (paper Fig. 3(a)).

Topology: NMOS pair (paper sizes W = 60 nm, L = 80 nm) with resistor loads and an
NMOS-mirror tail; a resistive attenuator in front of the driven gate.

Why these defaults (measured with ngspice 39 on PTM 65 nm, see docs/blocks.md):
- For a resistor-loaded pair, V_out = I_tail R_load * F(V_gs,diff) with slope
  lambda = gm/I_D of one input device. The 60n/80n devices at I_D = 2.5 uA have
  gm/I_D = 13.3 /V, so the pair alone gives lambda = 13.3; the attenuator
  k = 45.5k/(54.5k+45.5k) = 0.455 scales it to the paper's lambda_circuit = 6.
  Reaching 6 in the pair itself needs gm/I_D = 6, i.e. about 0.3 V more overdrive,
  which the 1.2 V supply cannot give the input device and the tail together.
- Split supplies +0.45 V / -0.75 V (1.2 V span across any device) put the input
  reference at 0 V with 0.26 V across the tail device (Vdsat about 0.1 V).
- I_tail = 5 uA, R_load = 50 kohm: A = I_tail R_load = 0.25 V per unit of y.
"""

from circuits.netlist import DC
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint

NM, UM = 1e-9, 1e-6

PARAMS = (
    Param("vdd", "V", 0.45, 0.2, 1.2, "positive supply"),
    Param("vss", "V", -0.75, -1.2, 0.0, "negative supply (input reference is 0 V)"),
    Param("w_in", "m", 60 * NM, 60 * NM, 20 * UM, "input pair width (paper 60 nm)"),
    Param("l_in", "m", 80 * NM, 60 * NM, 10 * UM, "input pair length (paper 80 nm)"),
    Param("w_tail", "m", 2 * UM, 60 * NM, 50 * UM, "tail and bias mirror width"),
    Param("l_tail", "m", 400 * NM, 60 * NM, 10 * UM, "tail and bias mirror length"),
    Param("i_bias", "A", 5 * UM, 0.1 * UM, 200 * UM, "tail reference current"),
    Param("r_load", "ohm", 50e3, 100.0, 10e6, "load resistor of each branch"),
    Param("r_att_series", "ohm", 54.5e3, 0.0 + 1.0, 100e6, "input attenuator, series arm"),
    Param("r_att_shunt", "ohm", 45.5e3, 1.0, 100e6, "input attenuator, shunt arm to ref"),
    Param("v_sweep", "V", 1.2, 0.05, 1.2, "testbench: input swept over +-v_sweep"),
    Param("v_step", "V", 5e-3, 1e-5, 0.1, "testbench: sweep step"),
)


def testbench_analyses(values):
    return (DC("vin", -values["v_sweep"], values["v_sweep"], values["v_step"],
               printable=("v(outp)", "v(outn)", "i(vvdd)")),)


BLOCK = register(Block(
    name="diffpair_neuron",
    characterizer="cosim.characterize.diffpair_neuron",
    title="differential-pair tan-sigmoid neuron stage",
    summary="V(outp)-V(outn) = A tanh(lambda_circuit (V(inp)-V(ref))/2); NMOS pair, resistor loads, mirror tail",
    ports=(
        Port("inp", "input", "V_read input (V)"),
        Port("ref", "reference", "input reference, normally ground"),
        Port("outp", "output", "positive output"),
        Port("outn", "output", "negative output"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="diffpair_neuron.cir.j2",
    testbench="diffpair_neuron_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"),),
    signal_scaling="V_in in volts of V_read; V_out = V(outp)-V(outn) = A * y with A = I_tail R_load (0.25 V per unit y at defaults)",
))
