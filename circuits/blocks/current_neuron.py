"""``current_neuron``: the current-input tan-sigmoid neuron (paper Fig. 4(a)).

Topology: the crossbar's read current I_read enters ``inp`` and returns through
``r_in`` to ``ref`` (0 V); that node drives one gate of a resistor-loaded NMOS
differential pair whose other gate sits on ``ref``. No gain chain: the pair
itself supplies the tan-sigmoid, V(outp) - V(outn) = A tanh(lambda_I I_read / 2),
lambda_I = r_in * (gm/I_D of one pair device).

Why these defaults (ngspice 39, PTM 65 nm; docs/blocks/current_neuron.md):
- W_in = 1 um, L = 80 nm at I_D = 2.5 uA puts the pair near weak inversion,
  gm/I_D = 19.8 /V: the large-signal curve is close to an exact tanh (0.8 % of
  the swing) and r_in for a given lambda_I is as small (fast) as it gets.
- r_in = 120 kohm: lambda_I = 2.37e6 /A = 1/(0.422 uA), the paper's eq. 7
  current per unit z for w_max = 4 (V_source (C_max - C_min)/(2 w_max)).
- +-0.6 V supplies (1.2 V span) centre the input on 0 V and allow |V(inp)| up
  to 0.6 V, i.e. |I_read| up to 0.6 V / r_in = 5 uA (about 12 units of z).
- i_bias = 5 uA, r_load = 50 kohm: A = I_tail R_load = 0.25 V per unit of y.
"""

from circuits.netlist import AC, DC, Tran
from circuits.params import Param
from circuits.registry import MAX_DEVICE_VOLTAGE_V, Block, Port, register, supply_span_constraint

NM, UM, FF, NS = 1e-9, 1e-6, 1e-15, 1e-9

#: r_in per unit of w_max (ohm): the default 120 kohm matches w_max = 4, and lambda_I = r_in gm/I_D
#: is proportional to r_in (measured: r_in = 646 kohm fits w_max = 21.57 for 21.54).
R_IN_PER_W_MAX_OHM = 30e3

PARAMS = (
    Param("vdd", "V", 0.6, 0.2, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (input and reference at 0 V)"),
    Param("w_in", "m", 1 * UM, 60 * NM, 20 * UM, "input pair width"),
    Param("l_in", "m", 80 * NM, 60 * NM, 10 * UM, "input pair length"),
    Param("w_tail", "m", 2 * UM, 60 * NM, 50 * UM, "tail and bias mirror width"),
    Param("l_tail", "m", 400 * NM, 60 * NM, 10 * UM, "tail and bias mirror length"),
    Param("i_bias", "A", 5 * UM, 0.1 * UM, 200 * UM, "tail reference current"),
    Param("r_load", "ohm", 50e3, 100.0, 10e6, "load resistor of each branch"),
    Param("r_in", "ohm", R_IN_PER_W_MAX_OHM * 4.0, 1e3, 10e6,
          "input transresistance to ref; sets lambda_I = r_in gm/I_D (120k: w_max = 4)"),
    Param("clamp", "1", 0.0, 0.0, 1.0,
          "input clamp: 1 = a diode-connected NMOS each way between inp and ref, so that beyond the pair's "
          "tanh range the input node stops rising (0 = none, the paper's circuit)"),
    Param("w_clamp", "m", 0.3 * UM, 120 * NM, 20 * UM, "input clamp devices' width"),
    Param("l_clamp", "m", 60 * NM, 60 * NM, 2 * UM, "input clamp devices' length"),
    Param("w_max", "1", 4.0, 0.5, 100.0,
          "characterization: w_max r_in is sized for (lambda_I checked against eq. 7 at it)"),
    Param("i_sweep", "A", 4.5 * UM, 0.1 * UM, 100 * UM, "testbench: I_read swept over +-i_sweep"),
    Param("i_sweep_step", "A", 25e-9, 1e-10, 1 * UM, "testbench: DC sweep step"),
    Param("i_step", "A", 2 * UM, 0.01 * UM, 100 * UM, "testbench: transient step from -i_step to +i_step"),
    Param("t_sample", "s", 5 * NS, 0.1 * NS, 100 * NS, "testbench: time per sample (step width)"),
    Param("c_in", "F", 2 * FF, 0.0, 1e-12, "testbench: capacitance on the input node"),
    Param("c_load", "F", 5 * FF, 0.0, 1e-12, "testbench: load capacitance on each output"),
)

# Testbench step timing, written as literals in current_neuron_tb.cir.j2 (pulse 1n 10p 10p).
T_DELAY_S = 1 * NS  # the first edge
T_EDGE_S = 10e-12  # rise and fall time


#: Largest input-node voltage the co-simulation allows (V): below the 0.6 V limit of the constraint.
V_IN_MAX_V = 0.55


def cosim_overrides(w_max: float) -> dict:
    """Parameters that give the eq. 7 input scale for ``w_max`` (used by cosim.cosimulation.harness):
    r_in from w_max, and testbench ranges that stay within the input-node limit."""
    r_in = R_IN_PER_W_MAX_OHM * w_max
    i_max = V_IN_MAX_V / r_in
    return {"w_max": w_max, "r_in": r_in, "i_sweep": i_max, "i_step": i_max / 2, "i_sweep_step": i_max / 100}


def input_range_constraint(values):
    """The input node (at I_read r_in) must stay where no device sees more than 1.2 V."""
    v_top = MAX_DEVICE_VOLTAGE_V + values["vss"]  # gate to vss
    v_bottom = values["vdd"] - MAX_DEVICE_VOLTAGE_V  # vdd to gate
    limit = min(v_top, -v_bottom)
    for name in ("i_sweep", "i_step"):
        v_in = values[name] * values["r_in"]
        if v_in > limit + 1e-9:
            return (f"{name} * r_in = {v_in:.3g} V at the input node exceeds {limit:.3g} V "
                    f"(the pair's gate would see more than {MAX_DEVICE_VOLTAGE_V} V); "
                    f"lower {name} or r_in")
    return None


def testbench_analyses(values):
    t_sample = values["t_sample"]
    return (
        DC("iin", -values["i_sweep"], values["i_sweep"], values["i_sweep_step"],
           printable=("v(outp)", "v(outn)", "v(inp)", "i(vvdd)")),
        # Plain `ngspice -b` keeps each printed node for the first analysis that names it
        # (later ones then save nothing), so every analysis prints different vectors.
        AC(20, 1e6, 1e12, printable=("v(vout)",)),
        Tran(5e-12, T_DELAY_S + 2 * t_sample, 0.0, 5e-12, printable=("v(outp)", "v(outn)", "i(vvss)")),
    )


BLOCK = register(Block(
    name="current_neuron",
    characterizer="cosim.characterize.current_neuron",
    title="current-input tan-sigmoid neuron (paper Fig. 4(a))",
    summary="V(outp)-V(outn) = A tanh(lambda_I I_read/2); I_read into r_in to ref drives an NMOS pair, resistor loads, mirror tail",
    ports=(
        Port("inp", "input", "I_read current input (A, positive into the node); quiescent at 0 V"),
        Port("ref", "reference", "input-current return and pair reference, normally ground"),
        Port("outp", "output", "positive output"),
        Port("outn", "output", "negative output"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="current_neuron.cir.j2",
    testbench="current_neuron_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    scales=lambda v: {"y_V": v["i_bias"] * v["r_load"]},  # A = I_tail R_load (1:1 mirror)
    derived=lambda v: {"clamp": v["clamp"] >= 0.5},
    constraints=(supply_span_constraint("vdd", "vss"), input_range_constraint),
    signal_scaling=("I_in = I_read in amps (z = I_read / i_per_z, i_per_z = 1/lambda_I = 0.42 uA per unit z "
                    "at defaults, w_max = 4); V_out = V(outp)-V(outn) = A * y, A = I_tail R_load "
                    "(0.25 V per unit y at defaults)"),
))
