"""``dw_synapse``: behavioural SPICE model of the domain-wall MTJ synapse (paper section II, eq. 1).

State: node ``state`` = normalised wall position s in [0, 1], C(s) = C_min + s (C_max - C_min)
(s = 1/2 is C_parallel, weight 0). It is the voltage of a 1 pF capacitor charged by a
B-source proportional to the heavy-metal current i = V(hm_a, hm_b) / R_write ("wall velocity
proportional to current"):

    ds/dt = k i,   k = 1 / ((di/dC) (C_max - C_min) t_pulse)

so a rectangular pulse of amplitude i and width t_pulse moves s by i t_pulse k =
i / ((di/dC)(C_max - C_min)), i.e. C by dC = i / (di/dC): eq. 1. (The paper gives di/dC
per pulse width, so k depends on t_pulse: the integral of i over the pulse, not its shape,
sets the move, calibrated at the stated width.)

Hard bounds: a stiff piecewise-linear clamp conductance (1 kS on 1 pF, tau = 1 fs) holds s
in [0, 1]; it acts only outside the range, so a reverse current moves the wall back at
once (no wind-up). Non-volatile: a 1e15 ohm retention resistor to s_init gives the DC
operating point (s = s_init) and a retention time constant of 1000 s.

Read path: B-source i(rd_a -> rd_b) = C(s) V(rd_a, rd_b).
"""

from __future__ import annotations

from circuits.netlist import Tran
from circuits.params import Param
from circuits.registry import Block, Port, register
from circuits.device import PAPER, PULSE_WIDTHS_S

C_STATE_F = 1e-12
G_CLAMP_S = 1e3
R_RETENTION_OHM = 1e15
#: Testbench pulse sequence: multiples of the unit amplitude (hits both bounds at defaults).
TB_SEQUENCE = (1.0, -0.5, 2.0, -3.0, 6.0, -1.0)
#: Rise/fall time of a testbench pulse, as a fraction of t_pulse (the charge is kept i*t_pulse).
TB_EDGE_FRAC = 0.01


def pulse_of(t_pulse: float) -> str:
    """The pulse-width key ("0.5ns"/"5ns") of a t_pulse value in seconds."""
    for key, width in PULSE_WIDTHS_S.items():
        if abs(t_pulse - width) <= 1e-6 * width:
            return key
    raise ValueError(f"t_pulse must be one of {list(PULSE_WIDTHS_S.values())} s")


def _pulse_constraint(values):
    try:
        pulse_of(values["t_pulse"])
    except ValueError as exc:
        return str(exc) + " (the paper gives di/dC only for 0.5 ns and 5 ns)"
    if not values["c_min"] < values["c_max"]:
        return "c_min must be below c_max"
    return None


def gain_per_A_s(values) -> float:
    """k = 1 / ((di/dC)(C_max - C_min) t_pulse): ds/dt per ampere (1/(A s))."""
    didc = PAPER.di_dC_A_per_S(pulse_of(values["t_pulse"]))
    return 1.0 / (didc * (values["c_max"] - values["c_min"]) * values["t_pulse"])


def tb_pulses(values) -> list[tuple[float, float]]:
    """Testbench pulses as (start time s, current A): slot of 3 t_pulse each, pulse in the middle."""
    didc = PAPER.di_dC_A_per_S(pulse_of(values["t_pulse"]))
    unit = values["step_frac"] * didc * (values["c_max"] - values["c_min"])
    tp = values["t_pulse"]
    return [((3 * k + 1) * tp, m * unit) for k, m in enumerate(TB_SEQUENCE)]


def _derived(values):
    tp = values["t_pulse"]
    tr = TB_EDGE_FRAC * tp
    pwl = [0.0, 0.0]
    for start, i in tb_pulses(values):
        v = i * values["r_write"]
        # plateau t_pulse - tr plus two ramps of tr: the charge is exactly i * t_pulse
        pwl += [start, 0.0, start + tr, v, start + tp, v, start + tp + tr, 0.0]
    return {
        "c_state": C_STATE_F,
        "g_clamp": G_CLAMP_S,
        "r_ret": R_RETENTION_OHM,
        "i_gain": gain_per_A_s(values) * C_STATE_F,  # A of capacitor current per A of write current
        "c_span": values["c_max"] - values["c_min"],
        "tb_pwl": pwl,
    }


PARAMS = (
    Param("t_pulse", "s", PULSE_WIDTHS_S["0.5ns"], PULSE_WIDTHS_S["0.5ns"], PULSE_WIDTHS_S["5ns"],
          "write pulse width: 0.5 ns or 5 ns (selects the paper's di/dC)"),
    Param("s_init", "1", 0.5, 0.0, 1.0, "initial wall position (0: C_min, 1: C_max, 0.5: C_parallel)"),
    Param("c_max", "S", PAPER.C_max_S, 1e-6, 1.0, "parallel-state conductance (default circuits.device.PAPER)"),
    Param("c_min", "S", PAPER.C_min_S, 1e-7, 1.0, "antiparallel-state conductance (default PAPER)"),
    Param("r_write", "ohm", PAPER.R_write_ohm, 1.0, 1e6, "heavy-metal write-path resistance"),
    Param("v_write", "V", 0.0, -1.0, 1.0, "harness: DC write voltage on hm_a (0: no write)"),
    Param("v_read", "V", PAPER.V_source_V, -0.2, 0.2, "harness/testbench: read voltage on rd_a"),
    Param("step_frac", "1", 0.14, 0.001, 1.0,
          "testbench: unit pulse moves s by this much (amplitude = step_frac (di/dC)(C_max - C_min))"),
)


def testbench_analyses(values):
    tp = values["t_pulse"]
    stop = (3 * len(TB_SEQUENCE) + 1) * tp
    return (Tran(tp / 10, stop, max_step_s=tp / 10, printable=("v(state)", "i(vrd)", "v(hm)")),)


BLOCK = register(Block(
    name="dw_synapse",
    characterizer="cosim.characterize.dw_synapse",
    title="domain-wall MTJ synapse (behavioural)",
    summary="state s integrates the heavy-metal current (eq. 1: dC = i/(di/dC) per pulse), clamped to [0,1]; read conductance C_min + s (C_max - C_min)",
    ports=(
        Port("hm_a", "input", "heavy-metal write terminal (current in = write current)", "v_write"),
        Port("hm_b", "reference", "heavy-metal return"),
        Port("rd_a", "supply", "MTJ read terminal (read voltage source)", "v_read"),
        Port("rd_b", "reference", "MTJ read return"),
        Port("state", "output", "wall position s in [0, 1] as a voltage (V = s)"),
    ),
    params=PARAMS,
    template="dw_synapse.cir.j2",
    testbench="dw_synapse_tb.cir.j2",
    testbench_analyses=testbench_analyses,
    constraints=(_pulse_constraint,),
    derived=_derived,
    signal_scaling="V(state) = s (1 V = C_max, 0 V = C_min); I(rd_a->rd_b) = (C_min + s (C_max - C_min)) V(rd_a, rd_b); write current = V(hm_a, hm_b)/r_write",
))
