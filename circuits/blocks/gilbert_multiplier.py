"""``gilbert_multiplier``: four-quadrant MOSFET Gilbert cell (paper Fig. 5(b)).

V(outp) - V(outn) = K * V_x * V_y + V_off, with V_x = V(xp) - V(xn) and
V_y = V(yp) - V(yn) in volts, K in 1/V (measured by ``dwcosim characterize``).

Topology (see docs/blocks/gilbert_multiplier.md for the numbers):
- NMOS upper quad (m1-m4, x port) on an NMOS lower pair (m5/m6, y port) on an
  NMOS-mirror tail; resistor loads to vdd convert the differential current to a
  differential output voltage.
- Each of the four inputs reaches its gate through a three-resistor network
  (series from the pin, one arm to vdd, one to vss): a linear attenuator that
  also shifts the level. So the inputs are referenced to 0 V (split supplies,
  usable single-ended with xn = yn = 0 V) while the stacked devices get the gate
  levels they need: upper-quad gates about +0.33 V, lower-pair gates about +0.03 V.
- Linearity comes from the choice of attenuation against overdrive and from
  the short-channel lower pair (L = 105 nm, whose velocity-saturated, nearly
  linear I-V cancels the MOS quad's compression in y), tuned in ngspice.
"""

from circuits.netlist import AC, DC, Tran
from circuits.params import Param
from circuits.registry import Block, Port, register, supply_span_constraint

NM, UM, K_OHM = 1e-9, 1e-6, 1e3

PARAMS = (
    Param("vdd", "V", 0.6, 0.3, 1.2, "positive supply"),
    Param("vss", "V", -0.6, -1.2, 0.0, "negative supply (inputs are referenced to 0 V)"),
    Param("w_x", "m", 1.07 * UM, 120 * NM, 20 * UM, "upper quad (x port) width, m1-m4"),
    Param("l_x", "m", 260 * NM, 60 * NM, 2 * UM, "upper quad (x port) length, m1-m4"),
    Param("w_y", "m", 840 * NM, 120 * NM, 20 * UM, "lower pair (y port) width, m5/m6"),
    Param("l_y", "m", 105 * NM, 60 * NM, 2 * UM, "lower pair (y port) length, m5/m6"),
    Param("w_tail", "m", 4 * UM, 120 * NM, 50 * UM, "tail and bias mirror width"),
    Param("l_tail", "m", 400 * NM, 60 * NM, 5 * UM, "tail and bias mirror length"),
    Param("i_bias", "A", 68 * UM, 1 * UM, 300 * UM, "tail current (a mirror of its bias diode's reference)"),
    Param("bias_ratio", "1", 1.0, 1.0, 32.0,
          "the tail's bias diode carries i_bias / bias_ratio at w_tail / bias_ratio (the same current density, so "
          "the same tail current; 1 = the paper's 1:1 mirror), and the rest of its current is saved"),
    Param("r_load", "ohm", 13.3 * K_OHM, 100.0, 1e6, "load resistor of each output, to vdd"),
    Param("r_x_in", "ohm", 50 * K_OHM, 1 * K_OHM, 10e6, "x input network: series arm from the pin"),
    Param("r_x_up", "ohm", 33.1 * K_OHM, 1 * K_OHM, 100e6, "x input network: arm to vdd"),
    Param("r_x_dn", "ohm", 816 * K_OHM, 1 * K_OHM, 100e6, "x input network: arm to vss"),
    Param("r_y_in", "ohm", 50 * K_OHM, 1 * K_OHM, 10e6, "y input network: series arm from the pin"),
    Param("r_y_up", "ohm", 19.8 * K_OHM, 1 * K_OHM, 100e6, "y input network: arm to vdd"),
    Param("r_y_dn", "ohm", 22.5 * K_OHM, 1 * K_OHM, 100e6, "y input network: arm to vss"),
    Param("v_trim_quad", "V", 0.0, -0.1, 0.1,
          "offset trim between the upper quad's two pairs (m3's gate against m1's): centres them against each "
          "other under mismatch (a calibration sets it; 0 in the paper's design)"),
    Param("tb_v_fs", "V", 0.25, 0.02, 0.5,
          "testbench: input full scale (V per unit); both inputs swept/stepped over +-tb_v_fs"),
    Param("tb_c_load", "F", 10e-15, 0.0, 10e-12, "testbench: capacitance from each output to ground"),
)

# DC grid: x swept in DC_STEPS steps over [-v_fs, v_fs]; y at Y_LEVELS fixed values (copies of the DUT).
DC_STEPS = 40
Y_LEVELS = 9
T_STEP_S = 100e-12  # testbench pulse: x steps -v_fs -> +v_fs at 100 ps (10 ps edges)


def testbench_analyses(values):
    v_fs = values["tb_v_fs"]
    outs = tuple(f"v(outp{i}) v(outn{i})" for i in range(Y_LEVELS))
    return (
        DC("vx", -v_fs, v_fs, 2 * v_fs / DC_STEPS,
           printable=tuple(s for o in outs for s in o.split()) + ("i(vvdd4)",)),
        AC(20, 1e6, 1e11, printable=("vm(outpxa,outnxa)", "vm(outpya,outnya)")),
        Tran(2e-12, T_STEP_S + 6e-9, 0.0, 5e-12, printable=("v(outpst)", "v(outnst)")),
    )


def derived(v) -> dict:
    """The tail's bias diode and its reference at 1/bias_ratio of the tail's width and current."""
    return {"w_bias": v["w_tail"] / v["bias_ratio"], "i_bias_ref": v["i_bias"] / v["bias_ratio"]}


BLOCK = register(Block(
    name="gilbert_multiplier",
    characterizer="cosim.characterize.gilbert_multiplier",
    title="four-quadrant MOSFET Gilbert-cell multiplier",
    summary="V(outp)-V(outn) = K (V(xp)-V(xn)) (V(yp)-V(yn)); NMOS quad on NMOS pair, "
            "resistive level-shifting input networks, resistor loads, split supplies",
    ports=(
        Port("xp", "input", "x input, positive (V; 0 V reference)"),
        Port("xn", "input", "x input, negative (tie to 0 V for single-ended use)"),
        Port("yp", "input", "y input, positive (V; 0 V reference)"),
        Port("yn", "input", "y input, negative (tie to 0 V for single-ended use)"),
        Port("outp", "output", "positive output"),
        Port("outn", "output", "negative output"),
        Port("vdd", "supply", "positive supply", "vdd"),
        Port("vss", "supply", "negative supply", "vss"),
    ),
    params=PARAMS,
    template="gilbert_multiplier.cir.j2",
    testbench="gilbert_multiplier_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"),),
    derived=derived,
    signal_scaling="inputs V_x = V(xp)-V(xn), V_y = V(yp)-V(yn) in volts, full scale +-tb_v_fs "
                   "(0.25 V per unit by default, i.e. x, y in [-1, 1]); output V(outp)-V(outn) = K V_x V_y "
                   "(K about 1.60 /V at defaults: 0.100 V per unit x times unit y)",
))
