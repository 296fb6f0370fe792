"""A chip's power-up calibration: one trim per instance that needs one, found in SPICE.

Each output node of a simulated chip (cosim.circuit_training.chips) has five kinds of trim:

- ``neuron``: a current into the neuron's input beside I_read (``ExtractionSpec.neuron_trim_A``), nulling
  y at I_read = 0. The voltage neuron's gain chain turns its op-amps' offsets into many units of z
  (docs/hardware_loop.md), so the neuron is the instance that needs a trim most;
- ``ys``, ``dw``: the output references of the feedback's s_y and s_dw (``v_trim_ys``, ``v_trim_dw``);
- ``one``: a gain stage, the vone reference of the "1" in 1 - y^2 (``ExtractionSpec.vone_V``), set where
  s_one's output vanishes with the neuron in saturation;
- ``x1`` .. ``x4``: each input stage's own reference (``dv_trim_x1..4``; the shared ``v_trim_x`` is 0).

The routine runs on the node's own circuits (behavioural.build_netlist(calibration=True): the same
neuron and feedback, so the same mismatch draws as the extraction) with the column disconnected
(I_read = 0), the target Y = 0 and every x = 0, in the chain's order: neuron, ys, one, dw, then the
four input stages together (they do not interact). For each stage ngspice sweeps the trim source over
the DAC's range (DC sweeps, refined at the crossing; the sensed node against the trim value is then
known at every code), and

- ``ideal`` trims take the exact zero of the sensed node (linear interpolation of the sweep);
- ``dac`` trims take the code a successive-approximation register finds with an ideal comparator on the
  sensed node, one bit per comparison from the MSB, and the DAC's output at that code, with its bits'
  own Pelgrom mismatch (:class:`TrimDAC`).

The sensed nodes: y = (V(yp) - V(yn)) / y_scale_v; V(ys); V(one); V(dw); each s_x output V(wdrv_k), whose
zero is a zero write at x = 0. Idealisations, named wherever the results are reported (``IDEALISATIONS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from circuits.errors import InputError
from cosim.characterize.measures import sampled_root, zero_crossings

#: ``--trims``: nominal = the block defaults (solved once on the nominal circuit at 27 C); none = every
#: offset trim at 0 (the feedback's and the voltage neuron's chain trim); ideal = per-instance trims
#: solved exactly on the chip; dac = per-instance trim DACs set by the SAR routine.
TRIM_MODES = ("nominal", "none", "ideal", "dac")
#: Modes that run the calibration routine per node.
CALIBRATED_MODES = ("ideal", "dac")
#: Trim parameters of the blocks that ``none`` zeroes (those a block has).
FEEDBACK_TRIMS = ("v_trim_ys", "v_trim_dw", "v_trim_x")
NEURON_CHAIN_TRIMS = ("v_trim", "v_trim_macro")
#: Folder (in a train run's output) of the saved calibration decks: chip 0's node 0, every sweep.
CALIBRATION_DECKS = "calibration_decks"
#: Units of z beyond the neuron's zero that drive it into saturation for the "1" calibration (|y| > 0.99).
SATURATE_Z = 10.0
#: Points of each calibration sweep (refined around the zero crossing; linear interpolation between them).
SWEEP_POINTS = 201
#: Largest DAC resolution (bits) a design may state.
MAX_BITS = 24
#: Unit current cell of the DACs (for their Pelgrom mismatch): W x L in um^2 and gm/I_D in 1/V.
UNIT_CELL_WL_UM2 = 1.0 * 1.0
UNIT_CELL_GM_OVER_ID = 10.0
#: Output resistance of a voltage trim DAC (ohm), for its static power only (see IDEALISATIONS): a
#: fraction of the reference inputs it drives (the subtractors' r_in + r_fb, tens of kohm).
R_DAC_OHM = 10e3
#: Supply span the DACs' currents flow across (V): the feedback's vdd - vss.
DAC_SUPPLY_V = 1.2
#: Transistors per trim DAC besides its unit cells: two switch transistors per bit.
SWITCHES_PER_BIT = 2
#: Per node, shared by its trims: one comparator and the SAR register (a D flip-flop per bit, ~24
#: transistors each) plus a 2-transistor mux switch per sensed node (one per DAC).
COMPARATOR_TRANSISTORS = 12
FLIPFLOP_TRANSISTORS = 24
#: One SAR step at power-up (s): the DAC takes its next code, the node's circuits settle (sgd_feedback
#: settles in 3.5-4.9 ns, the issue-17 check), the comparator decides. An assumption, not simulated.
SAR_STEP_S = 5e-9
IDEALISATIONS = (
    "trim DAC output: an ideal source at the DAC's value (its output resistance, glitches and the reference's "
    "temperature drift are not simulated); bit weights carry their unit cells' Pelgrom mismatch",
    "comparator: ideal (no offset, no noise); the SAR logic is not simulated at transistor level",
    "calibration with the column disconnected (I_read = 0), Y = 0 and x = 0; codes then held through training",
    "one node's 784 input stages: the extraction's 4 trimmed stages stand for them (each trimmed on its own)",
)


@dataclass(frozen=True)
class TrimDAC:
    """A binary-weighted trim DAC: ``bits`` bits from ``lo`` (code 0) to ``hi`` (all ones) in ``unit``.

    Bit k is 2^k unit cells; with unit-cell relative sigma s its weight is 2^k LSB (1 + e_k),
    e_k ~ N(0, s / sqrt(2^k))."""

    name: str
    bits: int
    lo: float
    hi: float
    unit: str

    def __post_init__(self) -> None:
        if not (isinstance(self.bits, int) and 1 <= self.bits <= MAX_BITS):
            raise InputError(f"must be an integer in [1, {MAX_BITS}], got {self.bits!r}", f"{self.name}_bits")
        if not self.hi > self.lo:
            raise InputError(f"range [{self.lo}, {self.hi}] is empty", f"{self.name}_range")

    @property
    def lsb(self) -> float:
        return (self.hi - self.lo) / (2 ** self.bits - 1)

    def weights(self, unit_sigma: float, rng: np.random.Generator) -> np.ndarray:
        """Bit weights (unit of the DAC), LSB first, with their mismatch drawn from ``rng``."""
        k = np.arange(self.bits)
        units = 2.0 ** k
        return units * self.lsb * (1.0 + rng.standard_normal(self.bits) * unit_sigma / np.sqrt(units))

    def value(self, code: int, weights: np.ndarray) -> float:
        bits = (int(code) >> np.arange(self.bits)) & 1
        return float(self.lo + np.dot(bits, weights))

    @property
    def transistors(self) -> int:
        return (2 ** self.bits - 1) + SWITCHES_PER_BIT * self.bits


@dataclass(frozen=True)
class TrimDesign:
    """The trim DACs of one output node. Ranges cover the offsets measured at 1-3 x Pelgrom (wider ones
    are reported out of range); bits: an LSB small enough that a nominal chip learns as the ideal trims
    let it (ys and dw at 8 bits, dw's LSB 2.4 mV = 1 % of the bias write's full scale: 69.6 % test at
    0 x Pelgrom against 81.2 % with ideal trims; ys 10 and dw 12 bits: 79.8 %, docs/hardware_loop.md).
    The neuron's DAC is per neuron (:func:`design_for`)."""

    neuron: TrimDAC = TrimDAC("neuron", 10, -4e-6, 4e-6, "A")
    ys: TrimDAC = TrimDAC("ys", 10, -0.3, 0.3, "V")
    one: TrimDAC = TrimDAC("one", 10, 0.05, 0.55, "V")  # below vdd (0.6 V) with its bits' mismatch
    dw: TrimDAC = TrimDAC("dw", 12, -0.3, 0.3, "V")
    x: TrimDAC = TrimDAC("x", 12, -0.3, 0.3, "V")

    def stages(self) -> tuple[tuple[str, TrimDAC], ...]:
        """(name, DAC) of each kind of trim, in the routine's order."""
        return (("neuron", self.neuron), ("ys", self.ys), ("one", self.one), ("dw", self.dw), ("x", self.x))

    def as_dict(self) -> dict:
        """Each kind of trim's DAC as results files state it (bits, range, unit, LSB)."""
        return {k: {"bits": d.bits, "lo": d.lo, "hi": d.hi, "unit": d.unit, "lsb": d.lsb} for k, d in self.stages()}

    def with_x_bits(self, bits: int) -> "TrimDesign":
        """The input stages' DACs with ``bits`` bits (``--x-trim-bits``)."""
        return replace(self, x=replace(self.x, bits=bits))

    def cost(self, neuron_input_ohm: float | None = None, n_inputs: int = 784, n_nodes: int = 10,
             node_power_W: float | None = None) -> dict:
        """Transistors and static power the calibration adds to a chip of ``n_nodes`` x ``n_inputs``, and
        its one-time power-up: each node's SAR sets its DACs one bit per :data:`SAR_STEP_S`, one DAC after
        the other (one comparator per node), the nodes at once. ``node_power_W``: the node's own circuits'
        power while they calibrate (neuron and feedback copies), for the power-up energy; None: the
        DACs' share only."""
        per_node_dacs = [self.neuron, self.ys, self.one, self.dw] + [self.x] * n_inputs
        sar_bits = max(d.bits for d in per_node_dacs)
        shared = COMPARATOR_TRANSISTORS + FLIPFLOP_TRANSISTORS * sar_bits + 2 * (len(per_node_dacs))
        per_node = sum(d.transistors for d in per_node_dacs) + shared
        # a voltage DAC draws its full-scale current (hi - lo) / R_DAC through output or dump; the
        # current DAC draws its range
        span_n = self.neuron.hi - self.neuron.lo  # A; a voltage DAC of span * ohm when the input is a resistor
        i_node = sum((d.hi - d.lo) / R_DAC_OHM for d in per_node_dacs if d.unit == "V") + (
            span_n if neuron_input_ohm is None else span_n * neuron_input_ohm / R_DAC_OHM)
        steps = sum(d.bits for d in per_node_dacs)
        t_up = steps * SAR_STEP_S
        p_dac = i_node * DAC_SUPPLY_V
        up = {} if node_power_W is None else {
            "node_power_W": float(node_power_W),
            "power_up_energy_per_node_J": float((node_power_W + p_dac) * t_up),
            "power_up_energy_per_chip_J": float((node_power_W + p_dac) * t_up * n_nodes)}
        return {"transistors_per_node": int(per_node), "transistors_per_chip": int(per_node * n_nodes),
                "static_power_per_node_W": float(p_dac),
                "static_power_per_chip_W": float(p_dac * n_nodes),
                "sar_steps_per_node": int(steps), "power_up_time_s": float(t_up),
                "power_up_dac_energy_per_node_J": float(p_dac * t_up), **up,
                "dacs_per_node": len(per_node_dacs),
                "dac_bits": {"neuron": self.neuron.bits, "ys": self.ys.bits, "one": self.one.bits,
                             "dw": self.dw.bits, "x": self.x.bits},
                "assumptions": f"unit cell {UNIT_CELL_WL_UM2:g} um^2, R_dac {R_DAC_OHM:g} ohm, "
                               f"{DAC_SUPPLY_V:g} V supply; SAR flip-flop {FLIPFLOP_TRANSISTORS} transistors; "
                               f"power-up: {SAR_STEP_S * 1e9:g} ns per SAR step (assumed), one DAC after the other "
                               "per node, the nodes at once; the SAR logic's own energy not counted"}


#: The voltage neuron reads I_read on R_load = 1 ohm behind a gain chain: its offsets are mV at that
#: node, i.e. mA of trim current, while one unit of z is 1.6 uA at w_max 1.08 (1.6 uV): its trim is a
#: 20-bit DAC over +-20 mV (LSB 38 nV, 0.024 z there). The current neuron's pair offset is a few
#: hundred nA at its r_in: 10 bits over +-4 uA.
NEURON_DACS = {"voltage": TrimDAC("neuron", 20, -20e-3, 20e-3, "A"),
               "current": TrimDAC("neuron", 10, -4e-6, 4e-6, "A")}
#: Input resistance (ohm) the neuron's trim current flows into, for the DAC's static power: the voltage
#: neuron's R_load; the current neuron's trim is a current DAC (None).
NEURON_TRIM_INPUT_OHM = {"voltage": 1.0, "current": None}


def design_for(neuron: str, x_bits: int | None = None) -> TrimDesign:
    d = TrimDesign(neuron=NEURON_DACS[neuron])
    return d if x_bits is None else d.with_x_bits(x_bits)


def unit_sigma(mismatch_model) -> float:
    """Relative current sigma of one DAC unit cell (NMOS, UNIT_CELL_WL_UM2) from the Pelgrom coefficients
    (pair-difference convention, as circuits.mismatch: each device gets 1/sqrt(2))."""
    root = math.sqrt(2.0 * UNIT_CELL_WL_UM2)
    s_beta = mismatch_model.abeta_n / 100.0 / root
    s_vt = mismatch_model.avt_n * 1e-3 / root
    return math.hypot(s_beta, UNIT_CELL_GM_OVER_ID * s_vt)


def check_trims(mode: str) -> str:
    if mode not in TRIM_MODES:
        raise InputError(f"must be one of {', '.join(TRIM_MODES)}, got {mode!r}", "trims")
    return mode


def fixed_trims(spec, mode: str):
    """``spec`` with the trims of a mode that needs no calibration (nominal: as is; none: zeroed)."""
    check_trims(mode)
    if mode != "none":
        return spec
    from circuits.registry import get_block

    neuron = get_block(spec.cosim_config().neuron_block)
    chain = tuple((name, 0.0) for name in NEURON_CHAIN_TRIMS if name in neuron.schema)
    return replace(spec, feedback_overrides=tuple(spec.feedback_overrides) + tuple((n, 0.0) for n in FEEDBACK_TRIMS),
                   neuron_overrides=tuple(spec.neuron_overrides) + chain)


# ------------------------------------------------------------------------ the routine

def sar(f_of, dac: TrimDAC, weights: np.ndarray, polarity: float) -> int:
    """The code a SAR with an ideal comparator finds: keep bit k (MSB first) while the sensed value
    times ``polarity`` (+1 when the sensed node rises with the trim) is still below 0."""
    code = 0
    for k in reversed(range(dac.bits)):
        trial = code | (1 << k)
        if polarity * f_of(dac.value(trial, weights)) < 0:
            code = trial
    return code


@dataclass
class StageResult:
    name: str
    value: float  # the trim applied (A or V)
    code: int | None  # dac mode
    residual: float  # sensed value at that trim (y units, or V)
    in_range: bool


def _dc_vectors(engine, text: str, source: str, lo: float, hi: float) -> tuple[np.ndarray, dict]:
    """One DC sweep of ``source`` over [lo, hi] in SWEEP_POINTS points: (values, ngspice's vectors)."""
    from circuits.netlist import DC

    step = (hi - lo) / (SWEEP_POINTS - 1)
    vec = engine.run(text, [DC(source, lo, hi + 0.25 * step, step)], timeout_s=600).plot("dc").vectors
    return np.asarray(vec["sweep"], float), vec


def _dc(engine, text: str, source: str, lo: float, hi: float, sense) -> tuple[np.ndarray, np.ndarray]:
    v, vec = _dc_vectors(engine, text, source, lo, hi)
    return v, np.asarray(sense(vec), float)[: v.size]


#: A crossing is interpolated from the sweep as it is when the two steps around it differ by less
#: than this fraction (a linear stage: the feedback's subtractors away from saturation).
LINEAR_TOLERANCE = 1e-3


def _linear_around(f: np.ndarray, k: int) -> bool:
    """Whether the sensed curve is straight over the steps on both sides of interval k."""
    lo, hi = max(k - 1, 0), min(k + 2, f.size - 1)
    if hi - lo < 3:
        return False
    steps = np.diff(f[lo:hi + 1])
    return bool(np.all(np.sign(steps) == np.sign(steps[0]))
                and np.max(np.abs(steps - steps.mean())) <= LINEAR_TOLERANCE * abs(steps.mean()))


def _sweep_range(dac: TrimDAC) -> tuple[float, float]:
    """The first sweep of a stage: the DAC's range and two LSB beyond each end."""
    margin = 2 * dac.lsb
    return dac.lo - margin, dac.hi + margin


def _refined(engine, text: str, source: str, dac: TrimDAC, sense, coarse=None) -> tuple[np.ndarray, np.ndarray]:
    """The sensed node against the trim, sampled finely where it crosses 0: a sweep over the DAC's range,
    then sweeps across the bracketing interval until the step is a tenth of an LSB (a saturating
    stage, the voltage neuron, turns over within a few LSB of a 20-bit range). ``coarse``: a first
    sweep already run (values, sensed)."""
    v, f = coarse if coarse is not None else _dc(engine, text, source, *_sweep_range(dac), sense)
    step = (v[-1] - v[0]) / (v.size - 1)
    while step > dac.lsb / 10:
        idx = zero_crossings(f)
        if idx.size == 0:
            break  # out of range: the ends are what the DAC can do
        k = int(idx[0])
        if _linear_around(f, k):
            break  # the sweep's own points already interpolate the crossing (a linear stage)
        fv, ff = _dc(engine, text, source, float(v[k]), float(v[k + 1]), sense)
        keep = (v < fv[0]) | (v > fv[-1])
        v, f = np.concatenate([v[keep], fv]), np.concatenate([f[keep], ff])
        order = np.argsort(v, kind="stable")
        v, f = v[order], f[order]
        if fv.size < 3:
            break
        step = (fv[-1] - fv[0]) / (fv.size - 1)  # this bracket's own step
    return v, f


def calibrate_node(spec, mode: str, engine, design: TrimDesign = TrimDesign(), cal_conditions=None,
                   dac_seed: int = 0) -> tuple[object, dict]:
    """Run node ``spec``'s calibration (mode ideal or dac) at ``cal_conditions`` (default: the spec's own).
    Returns (spec with the trims set, report: per stage value, code, residual, in range)."""
    from cosim.cosimulation.behavioural import CAL_COPY, CAL_NEURON_TRIM, INPUTS_PER_COPY, VONE_PORT, build_netlist
    from cosim.engines.conditions import AtConditions

    if mode not in CALIBRATED_MODES:
        raise InputError(f"calibrates only in modes {', '.join(CALIBRATED_MODES)}, got {mode!r}", "trims")
    cal_spec = spec if cal_conditions is None else replace(spec, temp_C=cal_conditions.temp_C,
                                                           corner=cal_conditions.corner)
    run_engine = AtConditions(engine, cal_spec.conditions)
    rng = np.random.default_rng(np.random.SeedSequence([int(dac_seed), 0xDAC]))
    sigma = unit_sigma(spec.mismatch_model) if spec.mismatch_seed is not None else 0.0
    # every instance has its own DAC, so its own bit weights
    dacs = {"neuron": design.neuron, "ys": design.ys, "one": design.one, "dw": design.dw,
            **{f"x{k}": design.x for k in range(1, INPUTS_PER_COPY + 1)}}
    weights = {name: dac.weights(sigma, rng) for name, dac in dacs.items()}
    stages: dict[str, StageResult] = {}
    fb = dict(spec.feedback_overrides)
    inst = CAL_COPY

    def pick(name, dac, v, f):
        root, ok = sampled_root(v, f)
        if mode == "ideal":
            value, code = float(np.clip(root, dac.lo, dac.hi)), None
        else:
            polarity = 1.0 if f[-1] >= f[0] else -1.0
            code = sar(lambda val: float(np.interp(val, v, f)), dac, weights[name], polarity)
            value = dac.value(code, weights[name])
        return StageResult(name, value, code, float(np.interp(value, v, f)), ok)

    vone = spec.vone_V

    def circuit(neuron_trim: float, overrides: dict) -> tuple[str, dict, float]:
        s = replace(cal_spec, neuron_trim_A=float(neuron_trim), feedback_overrides=tuple(overrides.items()),
                    vone_V=vone)
        text, _, _, fv, i_per_z = build_netlist(s, calibration=True)
        return text, fv, i_per_z

    def stage(name: str, dac: TrimDAC, text: str, source: str, sense, coarse=None) -> float:
        """Sweep ``source`` in ``text``, pick this stage's trim (ideal or SAR code), record it."""
        v, f = _refined(run_engine, text, source, dac, sense, coarse)
        stages[name] = pick(name, dac, v, f)
        return stages[name].value

    def node(name: str):
        return lambda d: np.asarray(d[name])

    # 1: the neuron, feedback trims as given
    text, fv, i_per_z = circuit(0.0, fb)
    ys_v = fv["y_scale_v"]
    i_trim = stage("neuron", design.neuron, text, CAL_NEURON_TRIM,
                   lambda d: (np.asarray(d["v(yp)"]) - np.asarray(d["v(yn)"])) / ys_v)
    # 2: ys
    fb["v_trim_ys"] = stage("ys", design.ys, circuit(i_trim, fb)[0], f"v.{inst}.v_trim_ys", node(f"v({inst}.ys)"))
    # 3: the "1" of 1 - y^2: with the neuron driven into saturation (its trim DAC SATURATE_Z units of z
    # beyond its zero), 1 - y^2 must vanish: the vone reference is set where s_one's output crosses 0.
    # This is a gain calibration of the squaring path (the Gilbert constant drifts with temperature and
    # mismatch); the "1" becomes the neuron's saturated y^2. Either sign saturates y^2 to about 1.
    vone = stage("one", design.one, circuit(i_trim + SATURATE_Z * i_per_z, fb)[0], f"v{VONE_PORT}_f",
                 node(f"v({inst}.one)"))
    # 4: dw, with the earlier trims held (neuron back at its zero)
    fb["v_trim_dw"] = stage("dw", design.dw, circuit(i_trim, fb)[0], f"v.{inst}.v_trim_dw", node("v(dw_0_0)"))
    # 5: the input stages: one sweep of the shared reference (per-stage trims at 0) serves all four, then
    # each is refined where its own s_x output crosses 0
    fb.update({f"dv_trim_x{k}": 0.0 for k in range(1, INPUTS_PER_COPY + 1)})
    text = circuit(i_trim, fb)[0]
    source = f"v.{inst}.v_trim_x"
    v0, vec = _dc_vectors(run_engine, text, source, *_sweep_range(design.x))
    for k in range(1, INPUTS_PER_COPY + 1):
        sense = node(f"v({inst}.wdrv_{k})")
        fb[f"dv_trim_x{k}"] = stage(f"x{k}", design.x, text, source, sense, coarse=(v0, sense(vec)[: v0.size]))
    fb["v_trim_x"] = 0.0
    out = replace(spec, neuron_trim_A=float(i_trim), feedback_overrides=tuple(sorted(fb.items())), vone_V=float(vone))
    report = {"mode": mode, "cal_temp_C": cal_spec.temp_C, "cal_corner": cal_spec.corner,
              "unit_sigma": sigma,
              "stages": {s.name: {"value": s.value, "code": s.code, "residual": s.residual, "in_range": s.in_range}
                         for s in stages.values()},
              "out_of_range": [s.name for s in stages.values() if not s.in_range]}
    return out, report


def calibration_summary(reports: list[dict]) -> dict:
    """Per chip: stages out of their DAC's range, and the largest residual of each kind of stage (the
    sensed value left at the trim found: y units for the neuron, volts for ys, dw and the s_x outputs)."""
    def worst(prefix):
        vals = [abs(st["residual"]) for r in reports for name, st in r["stages"].items() if name.startswith(prefix)]
        return float(max(vals)) if vals else None

    return {"trims_out_of_range": int(sum(len(r["out_of_range"]) for r in reports)),
            "neuron_residual_y_max": worst("neuron"), "ys_residual_V_max": worst("ys"), "one_residual_V_max": worst("one"),
            "dw_residual_V_max": worst("dw"), "x_residual_V_max": worst("x")}


#: Points of the label-level sweep over each level's LABEL_LEVEL_RANGE (a linear stage: interpolated between them).
LABEL_SWEEP_POINTS = 101


def solve_label_levels(spec, engine, saturate_z: float = SATURATE_Z) -> dict:
    """The label driver's levels that null the write of a saturated neuron, on ``spec``'s own circuits where
    ``engine`` runs them (at the spec's conditions).

    The neuron's output does not saturate at exactly y = -+1 (the current neuron's at about -0.98 / +1.00, and where
    it does depends on the temperature and corner), so with the labels at -+1 the feedback keeps writing a correctly
    saturated output further out: (Y - y)(1 - y^2) does not vanish there. A chip nulls it at power-up: the neuron is
    driven ``saturate_z`` units of z beyond 0 (its input trim source), and the label level of that sign is set where
    the bias synapse's write crosses 0. Returns {"levels": (Y = -1 level, Y = +1 level) in units of Y, "y_saturated":
    the neuron's y there, "saturate_z"}; refused (InputError naming label_levels) when a level's range
    (behavioural.LABEL_LEVEL_RANGE) holds no null: at saturation 1 - y^2 is small, so the write's sensitivity to the
    label is, and the labels cancel only what is left of the write's offset after its own trims."""
    from dataclasses import replace

    from circuits.hardware import HardwareModel
    from circuits.netlist import DC
    from cosim.cosimulation.behavioural import LABEL_LEVEL_RANGE, build_netlist
    from cosim.engines.conditions import AtConditions

    run_engine = AtConditions(engine, spec.conditions)
    i_per_z = float(HardwareModel(float(spec.w_max)).read_current_A(1.0))
    levels, y_sat = [], []
    for t, (sign, (lo, hi)) in enumerate(zip((-1.0, 1.0), LABEL_LEVEL_RANGE)):
        at = replace(spec, neuron_trim_A=spec.neuron_trim_A + sign * saturate_z * i_per_z, label_levels=None)
        text, _, _, fv, _ = build_netlist(at)
        scale = float(fv["ytgt_scale_v"])
        step = (hi - lo) * scale / (LABEL_SWEEP_POINTS - 1)
        vec = run_engine.run(text, [DC(f"vytgt_{t}", lo * scale, hi * scale + 0.25 * step, step)],
                             timeout_s=600).plot("dc").vectors
        v = np.asarray(vec["sweep"], float)
        write = np.asarray(vec[f"i(vm_wb_{t}_0)"], float)[: v.size]
        level, found = sampled_root(v / scale, write)
        if not found:
            raise InputError(f"the bias write of a saturated neuron (z = {sign * saturate_z:+g}) does not cross 0 for "
                             f"a label level in [{lo:g}, {hi:g}] (units of Y) at {spec.conditions.label()}: at "
                             "saturation 1 - y^2 is small, so the labels cancel only a small write offset (trim the "
                             "offsets at the conditions first: train --offset-cal)", "label_levels")
        levels.append(level)
        y_sat.append(float(np.mean(np.asarray(vec["v(yp)"]) - np.asarray(vec["v(yn)"])) / fv["y_scale_v"]))
    return {"levels": tuple(levels), "y_saturated": tuple(y_sat), "saturate_z": float(saturate_z)}


#: Grid of the "1" weight's search (opfree_feedback's k_one range) before the root is refined.
ONE_WEIGHT_GRID = 7


def solve_one(spec, engine, saturate_z: float = SATURATE_Z) -> dict:
    """opfree_feedback's replica "1" of 1 - y^2 (its weight ``k_one``) set where the write of a wrongly saturated neuron
    vanishes, on ``spec``'s own circuits where ``engine`` runs them (at the spec's conditions).

    With the neuron at y near +1 and the label at Y = -1 the analytic write is about 0, with the sign that pulls y
    back. Where 1 - y^2 (the "1" minus the squarer's y^2) turns negative before y saturates (cold, and at the fast
    NMOS corners: docs/results/label_calibration), the circuit writes the other sign there and pushes a wrong output
    further into saturation. A chip sets its "1" at power-up with the neuron driven ``saturate_z`` units of z above 0:
    where the bias synapse's write of the Y = -1 copy crosses 0 (``k_one``'s range searched on a grid, then the root
    refined). Returns {"name": "k_one", "value", "default", "dw_at_default_pct_fs": that write with the "1" as given,
    % of full scale with the sign of the dw it writes (above 0: the wrong sign), "saturate_z"}; refused (InputError
    naming one_cal) without the replica "1" (``one_replica`` 1), and where the range holds no null."""
    from dataclasses import replace

    from scipy.optimize import brentq

    from circuits.feedback_contract import write_full_scale_A
    from circuits.hardware import HardwareModel
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.cosimulation.behavioural import build_netlist
    from cosim.engines.conditions import AtConditions

    fv = spec.block_values()[1]
    if spec.cosim_config().feedback_block != "opfree_feedback" or int(fv["one_replica"]) != 1:
        raise InputError("sets the weight k_one of opfree_feedback's replica \"1\": give --neuron current_opfree "
                         "--set-feedback one_replica=1", "one_cal")
    run_engine = AtConditions(engine, spec.conditions)
    i_per_z = float(HardwareModel(float(spec.w_max)).read_current_A(1.0))
    at = replace(spec, neuron_trim_A=spec.neuron_trim_A + saturate_z * i_per_z)
    param = get_block("opfree_feedback").schema["k_one"]
    default = float(fv["k_one"])

    def write(k: float) -> float:
        fb = {**dict(at.feedback_overrides), "k_one": float(k)}
        text = build_netlist(replace(at, feedback_overrides=tuple(sorted(fb.items()))))[0]
        return float(run_engine.run(text, [Op()])["i(vm_wb_0_0)"][0])

    grid = np.linspace(float(param.min), float(param.max), ONE_WEIGHT_GRID)
    f = np.array([write(k) for k in grid])
    idx = zero_crossings(f)
    if idx.size == 0:
        raise InputError(f"the write of a wrongly saturated neuron (z = +{saturate_z:g}, Y = -1) does not cross 0 "
                         f"for k_one in [{param.min:g}, {param.max:g}] at {spec.conditions.label()} (trim the offsets "
                         "at the conditions first: train --offset-cal)", "one_cal")
    i = int(idx[np.argmin(np.abs(grid[idx] - default))])  # the null nearest the "1" as designed
    value = float(brentq(write, grid[i], grid[i + 1], xtol=1e-7))
    dw_sign = float(np.sign(fv["i_write_per_dw_a"]))  # the write current per unit dw is negative here
    return {"name": "k_one", "value": value, "default": default,
            "dw_at_default_pct_fs": 100 * dw_sign * write(default) / write_full_scale_A(fv),
            "saturate_z": float(saturate_z)}


def calibrate_at_saturation(spec, engine, one: bool, labels: bool, at_conditions: dict | None = None,
                            log=None) -> tuple[object, dict]:
    """The power-up calibrations with the neuron in saturation, in their order, on ``spec``'s circuits at its
    conditions: the replica "1" (``one``: :func:`solve_one`), then, where ``at_conditions`` (the record of train
    --gain-cal / --offset-cal, cosim.characterize.opfree_feedback.calibrate_at_conditions) solved gains or offsets,
    those again with the new "1" (the "1" moves the write gain: 2 % at FS), then the label levels (``labels``:
    :func:`solve_label_levels`). Returns (the spec with them set, {"one", "at_conditions", "label_levels"}: what each
    solved, None where not asked)."""
    from dataclasses import replace

    log = log or (lambda msg: None)
    record: dict = {"one": None, "at_conditions": at_conditions, "label_levels": None}
    if one:
        record["one"] = solve_one(spec, engine)
        fb = {**dict(spec.feedback_overrides), "k_one": repr(record["one"]["value"])}
        log(f"the \"1\" at {spec.conditions.label()}: k_one {record['one']['value']:.6g} (as given "
            f"{record['one']['default']:.6g}, whose write of a wrongly saturated output is "
            f"{record['one']['dw_at_default_pct_fs']:+.2f} % FS of dw)")
        if at_conditions is not None and (at_conditions["gains"] or at_conditions["offsets"]):
            from cosim.characterize.opfree_feedback import calibrate_at_conditions
            from cosim.engines.conditions import AtConditions

            solved = {**(at_conditions["gains"] or {}), **(at_conditions["offsets"] or {})}
            values, again = calibrate_at_conditions(
                AtConditions(engine, spec.conditions), {k: v for k, v in fb.items() if k not in solved},
                at_conditions["gains"] is not None, at_conditions["offsets"] is not None)
            record["at_conditions"] = {**at_conditions, **again}
            fb.update({k: repr(v) for k, v in {**(again["gains"] or {}), **(again["offsets"] or {})}.items()})
            log("gains and offsets again with it: " + ", ".join(
                f"{k} {float(fb[k]):.6g}" for k in sorted(set(solved))))
        spec = replace(spec, feedback_overrides=tuple(sorted(fb.items())))
    if labels:
        record["label_levels"] = {**solve_label_levels(spec, engine), "conditions": spec.conditions.describe()}
        low, high = record["label_levels"]["levels"]
        y_low, y_high = record["label_levels"]["y_saturated"]
        log(f"label levels at {spec.conditions.label()}: Y = -1 at {low:.4f}, Y = +1 at {high:.4f} (the neuron "
            f"saturates at y = {y_low:.4f} / {y_high:.4f})")
        spec = replace(spec, label_levels=record["label_levels"]["levels"])
    return spec, record
