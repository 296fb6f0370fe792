"""``opamp_macro``: behavioural op-amp with the same ports as ``opamp`` (inp inn out vdd vss).

Model: input offset v_os (in series with inp), a slew-limited first pole
dV1/dt = slew_rate tanh(2 pi f_p1 (a0 vd - V1) / slew_rate), a second pole
f_p2, output resistance r_out, and output limits v(vss)+v_head_lo .. v(vdd)-v_head_hi
applied to the first stage's target (so nothing winds up past the rails). A constant
i_supply flows from vdd to vss. Internal nodes are referred to 0 V (mid-supply).

Defaults are the characterization of ``opamp`` at its defaults (docs/blocks/opamp.md),
so a block can swap one for the other via its ``opamp_macro`` parameter.
"""

from circuits.params import Param
from circuits.registry import Block, register, supply_span_constraint
from circuits.blocks.opamp import PORTS, SUPPLY_PARAMS, TB_PARAMS, testbench_analyses

PARAMS = SUPPLY_PARAMS + (
    Param("a0", "V/V", 784.0, 1.0, 1e7, "DC open-loop gain without load (784 gives opamp's measured 776 = 57.8 dB with r_out into 10 kohm)"),
    Param("f_p1", "Hz", 1.88e6, 1.0, 1e10, "dominant pole (UGBW ~ a0 f_p1)"),
    Param("f_p2", "Hz", 4.5e9, 1e3, 1e12, "second pole (phase margin ~ 90 - atan(UGBW/f_p2) deg)"),
    Param("slew_rate", "V/s", 0.8e9, 1e3, 1e12, "largest |dV/dt| of the first stage"),
    Param("v_head_hi", "V", 0.093, 0.0, 0.6, "output limit below vdd"),
    Param("v_head_lo", "V", 0.043, 0.0, 0.6, "output limit above vss"),
    Param("v_os", "V", 0.46e-3, -0.1, 0.1, "input offset (follower V(out) - V(in))"),
    Param("r_out", "ohm", 100.0, 0.0, 1e6, "output resistance (inside the loop it only matters at high frequency)"),
    Param("i_supply", "A", 449e-6, 0.0, 0.1, "quiescent supply current vdd -> vss"),
) + TB_PARAMS

BLOCK = register(Block(
    name="opamp_macro",
    characterizer="cosim.characterize.opamp_macro",
    title="behavioural op-amp (finite gain, two poles, slew and output limits)",
    summary="B-source macro model of opamp: a0, f_p1, f_p2, slew_rate, output limits, v_os; ports inp inn out vdd vss",
    ports=PORTS,
    params=PARAMS,
    template="opamp_macro.cir.j2",
    testbench="opamp_macro_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(supply_span_constraint("vdd", "vss"),),
    signal_scaling=("all voltages in volts referred to 0 V; V(out) = a0 (V(inp) + v_os - V(inn)) "
                    "at DC within the output limits; supplies vdd = +0.6 V, vss = -0.6 V"),
))
