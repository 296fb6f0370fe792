"""Where the 1 ns point's node spends, and the sizing levers that cut it with the writes' NRMSE kept (issue 19's
energy target: 5 pJ per output node and sample).

The 1 ns point (the replica design of docs/results/conditions_learning, calibrated at saturation as
docs/results/label_calibration does) spends about 8.9 pJ per node and sample: the feedback's shared part 2.32 mW,
the gated input cells about 3.5 pJ, the read side 3.02 pJ at the calibrated loop's learning read. Every part of the
feedback is static bias, so at 1 ns its energy is its power. This study:

1. splits the supply power of the shared part and of a biased cell by branch (:data:`SHARED_GROUPS`): an operating
   point at y = 0, Y = 0 with one cell at x = 0, a 0 V ammeter on every supply terminal of every element of the
   block's top level (an element's power is vdd I_vdd + |vss| I_vss, so the branches sum to the supplies' power);
2. takes :data:`STEPS`, each on top of the last from the 1 ns point, every one a sizing of parameters the block
   already has. Each step is tuned as the replica design was (k_steer and the shared trims re-solved, the bias
   write's gain re-measured: conditions_learning.replica_values); where a step changes the cells' devices, each dw
   line's load per cell is measured again (the steering study's lumped match), and the line followers are scaled
   with the line's capacitance (current and widths in proportion: the same current density, so the same V_GS and
   the same settling). Then, as the earlier studies measure a point: the block's bench (alone, and with the node's
   line lumped), the power split, a switch toggle's energy, the node's feedback on the gating study's golden counts
   at the step's look-ahead, and the co-simulated i_write NRMSE at 1 ns on the realistic read (norton column, row
   gating, parasitics, the noiseless ideal virtual ground at neuron gain 16; MNIST inputs 300 and 400, iterations
   0-50, the node's line lumped);
3. the node's total per step: that feedback, the read side at the calibrated loop's learning read (V_source
   :data:`LEARNING_V_SOURCE_V`, the label-calibration study's: the front-end floor's one-transistor bound at its
   sigma_z), the co-simulated neuron and the virtual ground's output branch (estimated, as the input-NRMSE study);
4. :data:`YIELD_POINT`: the last step with one lever taken back, measured as a step. The last step's calibrated
   Monte-Carlo misses issue 19's 90 % (its cells' pairs run further along their tanh, where their mismatch bends the
   write beyond their trims); the yield point is the least taken back that keeps it. Both Monte-Carlo runs are
   committed apart (docs/results/feedback_mc/, :data:`MC_VARIANTS`) and quoted by the files;
5. the first step, the last and the yield point trained (the paper setup, 200 epochs, 27 C, TT, the "1" and the
   label levels calibrated) through that read, so the levers' effect on learning is measured, not assumed;
6. the dw line with its wire: the node's line with :data:`WIRE_F_PER_CELL` of wire per cell (an assumption: a cell
   pitch times a wire's capacitance per length; no layout here), the followers scaled to it, co-simulated and
   costed for the first and the last step.

    python -m cosim.circuit_training.node_levers --out docs/results/node_levers [--mnist DIR]

writes node_levers.json and node_levers.md. It needs MNIST, the committed input-NRMSE, gating, conditions and
label-calibration studies.
"""

from __future__ import annotations

import dataclasses
import json
import sys

#: Where the supply power of the shared part goes: (branch, element names of opfree_feedback's top level, steering
#: cells and the replica "1"). Elements named for a cell's tag (x1, ...) are the cells'; an element in none of these is
#: reported as "other", so that nothing hides.
SHARED_GROUPS = (
    ("dw line followers and their sinks", ("m_bfp", "m_bfn", "m_bkp", "m_bkn")),
    ("the line followers' bias diode and its reference", ("m_bfb", "i_bf")),
    ("dw pre-amplifier (pair, loads, tail)", ("m_qp", "m_qn", "r_qp", "r_qn", "m_qt")),
    ("y followers, their sinks and bias", ("m_sfp", "m_sfn", "m_skp", "m_skn", "m_sfb", "i_sf")),
    ("squarer (Gilbert cell: tail, its bias diode, input networks)", ("x_m_sq",)),
    ("the replica's followers and squarer", ("m_rfp", "m_rfn", "m_rkp", "m_rkn", "x_m_sqr")),
    ("dw cell (Gilbert cell: tail, its bias diode, input networks)", ("x_m_dw",)),
    ("bias write: transconductor and its bias", ("m_gm1_b", "m_gm2_b", "m_gmt_b", "m_gmb_b", "i_gm_b", "m_pd1_b",
                                                 "m_po_b", "m_pd2_b", "m_pm_b", "m_nd_b", "m_no_b")),
)
CELL_GROUP = "a biased cell (x = 0: pairs, cascodes, mirror, tails, switches)"
OTHER_GROUP = "other"
#: The levers, each on top of the last from the 1 ns point: (name, opfree_feedback overrides). Pairs half as wide load
#: the line half as much, so the followers can run at half their current; cascodes 1 um / 100 nm (from 4 um / 200 nm)
#: put less capacitance at the pairs' drains, and their gate at 0.35 V gives the pairs' V_DS room, which the cells'
#: gain k_steer needs; dw cell loads of 16 kOhm (from 8) give the line twice the swing, so the cells steer more
#: of their tails and the tails (their power) shrink, with the pre-amplifier pair at 2 um (from 4) so that the dw
#: node, now behind a larger resistance, is not slower; the least standby and output switches of the complementary
#: study's levers; one sample of look-ahead, which 1 ns samples allow (the gating study's wake-up); the three Gilbert
#: cells' tail bias diodes (1:1 mirrors, each carrying its 68 uA tail again) at an eighth of their tails.
STEPS = (
    ("the 1 ns point", {}),
    ("+ pairs 0.5 um, followers scaled with the line", {"w_st": 0.5e-6}),
    ("+ cascodes 1 um / 100 nm at 0.35 V", {"w_st_cas": 1e-6, "l_st_cas": 100e-9, "v_st_cas": 0.35}),
    ("+ dw cell loads 16 kOhm, pre-amplifier pair 2 um", {"r_load_dw": 16e3, "w_pre": 2e-6}),
    ("+ 0.25 uA standby", {"i_standby": 0.25e-6}),
    ("+ output switches 0.25 um", {"w_st_sw": 0.25e-6}),
    ("+ look-ahead 1", {"standby_lookahead": 1}),
    ("+ Gilbert cells' bias diodes at 1/8", {"gilbert_bias_ratio": 8.0}),
)
#: The cell parameters whose change makes the line's load per cell be measured again.
CELL_DEVICE_PARAMS = ("w_st", "l_st", "w_st_cas", "l_st_cas", "v_st_cas")
#: The follower parameters scaled with the line's capacitance.
FOLLOWER_PARAMS = ("i_dw_buf", "w_buf", "w_buf_sink")
T_SAMPLE_S = 1e-9
#: The calibrated loop's learning read (V): the label-calibration study's lowest read it learns within 3 points through.
LEARNING_V_SOURCE_V = 0.040
#: The read's neuron gain (the input-NRMSE study's last step).
NEURON_GAIN = 16.0
#: Wire on each dw line per cell (F): an assumption, not a layout: a cell pitch (5 or 10 um) at 0.2 fF/um, a typical
#: intermediate metal's capacitance per length in 65 nm.
WIRE_F_PER_UM = 0.2e-15
CELL_PITCHES_UM = (5.0, 10.0)
WIRE_F_PER_CELL = tuple(p * WIRE_F_PER_UM for p in CELL_PITCHES_UM)
#: The last step with one lever taken back, for the calibrated Monte-Carlo's yield (the last step's is below 90 %):
#: (name, overrides on the last step), measured as a step.
YIELD_POINT = ("the last step with dw cell loads 12 kOhm", {"r_load_dw": 12e3})
#: The committed calibrated Monte-Carlo runs (cosim.paths.FEEDBACK_MC_VARIANTS keys): the last step's and the yield
#: point's.
MC_VARIANTS = {"last step": "steering_complementary_levered_replica_gated_calibrated",
               "yield point": "steering_complementary_levered_yield_replica_gated_calibrated"}
#: The yield a design point needs (issue 19): of the Monte-Carlo's draws, those that meet every block check.
YIELD_TARGET = 0.90
LEAVES_OUT = (
    "the wire of the dw line in every step's own figures (the wire rows put an assumed one in); the bias lines and "
    "the tails' DACs are ideal sources (their generation, mismatch and settling; their current is counted)",
    "mismatch and temperature in the steps (nominal devices, 27 C; the last step's and the yield point's calibrated "
    "Monte-Carlo runs are committed apart)",
    "the read noise in the steps' NRMSE (the trainings read through it); the virtual ground's output branch is "
    "estimated (class A at the stream's largest neuron current), not designed",
    "the trainings' extraction is DC: the line's speed enters the NRMSE, not the learning",
    "everything the input-NRMSE, gating and label-calibration studies leave out",
)


def _terminals(tokens: list[str]) -> range:
    """Indices of an element card's node tokens (MOSFETs four, subcircuit instances all but the last, two else)."""
    kind = tokens[0][0].lower()
    if kind == "m":
        return range(1, 5)
    if kind == "x":
        return range(1, len(tokens) - 1)
    return range(1, 3)


def metered_circuit(text: str, subckt: str) -> tuple[str, list[str]]:
    """``text`` with a 0 V source in series with every vdd and vss terminal of each element of ``subckt``'s top
    level (so that each element's supply currents can be read), and the elements metered."""
    out, elements, inside = [], [], False
    for line in text.splitlines():
        tokens = line.split()
        if tokens[:2] == [".subckt", subckt]:
            inside = True
        elif inside and tokens and tokens[0].lower() == ".ends":
            inside = False
        elif inside and tokens and tokens[0][0].isalpha() and not tokens[0].startswith("."):
            hit = [i for i in _terminals(tokens) if tokens[i] in ("vdd", "vss")]
            if hit:
                name, rails = tokens[0], sorted({tokens[i] for i in hit})
                for i in hit:
                    tokens[i] = f"{tokens[i]}_{name}"
                out.append(" ".join(tokens))
                for rail in rails:
                    # the source reads the current from the rail into the element (vdd) or from it into the rail
                    out.append(f"v_am_{rail}_{name} vdd vdd_{name} 0" if rail == "vdd"
                               else f"v_am_{rail}_{name} vss_{name} vss 0")
                elements.append(name)
                continue
        out.append(line)
    return "\n".join(out) + "\n", elements


def branch_power(engine, values: dict) -> dict:
    """The supply power (W) of the shared part by branch (SHARED_GROUPS), of one biased cell at x = 0, of anything
    else, and the total, at y = 0, Y = 0; and the total measured at the supplies, which the branches sum to."""
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize.feedback_writes import offset_circuit

    block = get_block("opfree_feedback")
    v = block.resolve({**values, "n_inputs": 1})
    text, elements = metered_circuit(offset_circuit("opfree_feedback", v, (0.0,)), "fb")
    op = engine.run(text, [Op()])
    supplies = {p.name: v[p.bias_param] for p in block.port_list(v) if p.kind == "supply"}

    def element_W(name: str) -> float:
        total = 0.0
        for rail, level in supplies.items():
            key = f"i(v.xfb.v_am_{rail}_{name})"
            if key in op.vectors:
                # into the element from vdd (> 0 drawn); out of it into vss (the source's current, vss_x -> vss)
                total += abs(level) * float(op[key][0])
        return total

    owner = {name: group for group, names in SHARED_GROUPS for name in names}
    out = {group: 0.0 for group, _ in SHARED_GROUPS} | {CELL_GROUP: 0.0, OTHER_GROUP: 0.0}
    for name in elements:
        group = owner.get(name) or (CELL_GROUP if name.endswith("x1") else OTHER_GROUP)
        out[group] += element_W(name)
    measured = float(-sum(level * float(op[f"i(v{rail})"][0]) for rail, level in supplies.items()))
    return {"branches_W": out, "sum_W": float(sum(out.values())), "supplies_W": measured}


def scaled_followers(point: dict, line_F: float, point_line_F: float) -> dict:
    """The line followers of ``point`` (its i_dw_buf, w_buf, w_buf_sink) scaled by ``line_F / point_line_F``: the same
    current density, so the same V_GS (the line's level) and, on a line that much heavier or lighter, the same
    settling."""
    ratio = line_F / point_line_F
    return {name: point[name] * ratio for name in FOLLOWER_PARAMS}


def line_c_per_cell_F(engine, values: dict, log) -> float:
    """Each dw line's load per cell (F) at the cells of ``values``: the steering study's lumped match on the tuned,
    ungated cell."""
    from circuits.blocks.opfree_feedback import GATING_PARAMS
    from cosim.circuit_training.steering_feedback import equivalent_line_c_per_cell_F, tuned

    cell = tuned(engine, {k: v for k, v in values.items()
                          if k not in (*GATING_PARAMS, "standby_gate", "buf_bias_ratio", "one_replica",
                                       "k_write_bias", *FOLLOWER_PARAMS)})
    return equivalent_line_c_per_cell_F(engine, cell, log)["c_per_cell_F"]


def measure(engine, values: dict, line_F: float, counts: dict, stream: dict, point: dict,
            t_sample_s: float = T_SAMPLE_S) -> dict:
    """One step's bench (alone and with the node's line), power, toggle, node feedback (golden counts at its
    look-ahead) and co-simulation at ``t_sample_s`` (default T_SAMPLE_S)."""
    from circuits.registry import get_block
    from cosim.circuit_training import standby_gating as sg
    from cosim.circuit_training.input_nrmse import cosimulated

    lookahead = int(get_block("opfree_feedback").resolve(values)["standby_lookahead"])
    power = sg.power_split(engine, values)
    e_toggle = sg.toggle_energy_J(sg.switch_gate_capacitance_F(engine, values), values)
    loaded = {**values, "c_dw_line": line_F}
    return {"lookahead": lookahead, "bench": sg._bench(engine, values), "bench_node_line": sg._bench(engine, loaded),
            "power": power, "e_toggle_J": e_toggle,
            "node_feedback_J": sg.node_energy_J(power, counts[f"{lookahead}"], t_sample_s, e_toggle),
            "cosim": cosimulated(engine, point, loaded, stream, t_sample_s)}


def node_total(row: dict, read_side_J: float, neuron_current_A: float, t_sample_s: float = T_SAMPLE_S) -> dict:
    """A step's node total per sample (J) and its terms: its feedback, the read side, the co-simulated neuron and the
    virtual ground's output branch, estimated as the input-NRMSE study does (class A at the stream's largest neuron
    current ``neuron_current_A`` across the neuron's supplies, for ``t_sample_s``)."""
    c = row["cosim"]
    terms = {"feedback_J": row["node_feedback_J"], "read_side_J": read_side_J,
             "neuron_J": c["cosim_neuron_energy_per_sample_J"],
             "vg_output_branch_J": neuron_current_A * c["neuron_supply_span_V"] * t_sample_s}
    return {"terms": terms, "total_J": float(sum(terms.values()))}


def learning_read(w_max: float):
    """The calibrated loop's learning read (TrainingReadNoise at LEARNING_V_SOURCE_V, 27 C) and its read side."""
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.label_calibration import read_at

    return read_at(noisy_read(27.0), LEARNING_V_SOURCE_V, w_max)


def powered_up(engine, values: dict, w_max: float, temp_C: float = 27.0, corner: str = "TT",
               trims: str | None = None, labels: bool = True) -> tuple[object, dict]:
    """The chip's power-up calibration of ``values`` at a condition, in its order: ``trims`` (default the trims as
    tuned at 27 C, TT) solved there, then the "1" at saturation (which solves those gains and offsets again with it)
    and, with ``labels``, the label levels. Returns (its ExtractionSpec, the calibration's record:
    calibrate_at_saturation's, whose "at_conditions" has the gains clamped)."""
    from cosim.circuit_training.calibration import calibrate_at_saturation
    from cosim.circuit_training.conditions_learning import TRIMS, calibrated_spec

    spec, record = calibrated_spec(engine, values, w_max, temp_C, corner, TRIMS[0] if trims is None else trims)
    return calibrate_at_saturation(spec, engine, True, labels, record)


def calibrated_model(engine, values: dict, w_max: float, temp_C: float = 27.0, corner: str = "TT",
                     trims: str | None = None) -> tuple[object, object, dict]:
    """``values`` powered up at a condition (:func:`powered_up`, the label levels too) and extracted: (the circuit
    model, its ExtractionSpec, the calibration's record)."""
    from cosim.cosimulation.behavioural import load_or_extract

    spec, record = powered_up(engine, values, w_max, temp_C, corner, trims)
    return load_or_extract(spec, engine=engine)[0], spec, record


def trained(engine, values: dict, w_max: float, data, config, inputs, noise) -> dict:
    """``values`` calibrated at 27 C, TT as the label-calibration study's nominal point (its trims as tuned, then the
    "1" and the label levels), extracted and trained through ``noise``."""
    from cosim.circuit_training.label_calibration import train_many

    model, _, record = calibrated_model(engine, values, w_max)
    res = train_many(data, config, inputs, w_max, {"run": model}, noise)["run"]
    return {**res, "levels": list(record["label_levels"]["levels"]), "k_one": record["one"]["value"]}


@dataclasses.dataclass
class StepBench:
    """What measuring a step needs (the committed studies' counts, the co-simulation's stream and neuron point, the
    learning read and its read side, and the first step's followers, the line they were sized for), built by
    :func:`step_bench`."""

    engine: object
    counts: dict
    stream: dict
    point: dict
    noise: object
    read: dict
    neuron_A: float
    first: dict
    c_first: float
    first_followers: dict
    line_first: float
    log: object

    def tuned_step(self, values: dict, c_cell: float, overrides: dict, name: str, tag: str) -> tuple[dict, float]:
        """``overrides`` on ``values``: the line's load per cell re-measured where the cells' devices change, the
        followers scaled with the line, tuned (k_steer, trims, the bias write's gain): (values, load per cell F)."""
        from cosim.circuit_training.conditions_learning import replica_values
        from cosim.circuit_training.steering_feedback import node_line_F

        values = {**values, **overrides}
        if any(k in CELL_DEVICE_PARAMS for k in overrides):
            self.log(f"{tag} {name}: the line's load per cell ...")
            c_cell = line_c_per_cell_F(self.engine, values, self.log)
        values = {**values, **scaled_followers(self.first_followers, node_line_F(c_cell), self.line_first)}
        self.log(f"{tag} {name}: tuning (k_steer, trims, the bias write's gain) ...")
        return replica_values(self.engine, values), c_cell

    def measured(self, values: dict, line_F: float) -> dict:
        """``values`` measured on a line of ``line_F`` (measure) with its node total (node_total)."""
        row = measure(self.engine, values, line_F, self.counts, self.stream, self.point)
        row["node"] = node_total(row, self.read["read_side_J"], self.neuron_A)
        return row

    def take(self, values: dict, c_cell: float, name: str, overrides: dict, tag: str) -> dict:
        """One step: ``overrides`` on ``values`` (tuned_step, where there are any), then measured on the node's
        line."""
        from cosim.circuit_training.steering_feedback import node_line_F

        if overrides:
            values, c_cell = self.tuned_step(values, c_cell, overrides, name, tag)
        self.log(f"{tag} {name}: bench, power, node energy, co-simulation at 1 ns ...")
        line = node_line_F(c_cell)
        row = {"name": name, "overrides": overrides, "values": values, "c_line_per_cell_F": c_cell,
               "c_dw_line_F": line, **self.measured(values, line)}
        self.log(f"  inputs {row['cosim']['cosim_i_write_nrmse_input_300']:.3f} / "
                 f"{row['cosim']['cosim_i_write_nrmse_input_400']:.3f}, node {row['node']['total_J'] * 1e12:.2f} pJ")
        return row


def step_bench(engine, mnist, log, w_max: float) -> StepBench:
    """The StepBench of the node-levers study: the committed studies' counts and first step, the golden stream at
    T_SAMPLE_S, the input-NRMSE study's last neuron point, the learning read's read side."""
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import cumulative_steps, largest_neuron_current_A
    from cosim.circuit_training.node_budget import committed_study
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, node_line_F
    from cosim.cosimulation import harness
    from cosim.paths import conditions_learning_path, input_nrmse_path, standby_gating_path

    last_nrmse_step = committed_study(input_nrmse_path, "input-NRMSE study")["steps"][-1]
    counts = committed_study(standby_gating_path, "standby-gating study")["counts"]["golden"]
    noise, read = learning_read(w_max)
    point = cumulative_steps()[-1]  # the read's neuron (gain 16, the fast neuron) of the input-NRMSE study
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=T_SAMPLE_S, inputs=COSIM_INPUTS, start=COSIM_ITERATIONS[0],
        stop=COSIM_ITERATIONS[1]), mnist)
    first = dict(committed_study(conditions_learning_path, "conditions study")["designs"]["replica"]["values"])
    c_first = float(last_nrmse_step["c_line_per_cell_F"])
    schema_defaults = _follower_defaults()
    return StepBench(engine, counts, stream, point, noise, read, largest_neuron_current_A(stream, NEURON_GAIN), first,
                     c_first, {name: first.get(name, schema_defaults[name]) for name in FOLLOWER_PARAMS},
                     node_line_F(c_first), log)


def committed_start(engine, mnist, log) -> tuple[dict, dict, StepBench]:
    """What the studies built on the yield point start from: the committed node-levers and learning-read studies and
    the StepBench (refused without MNIST, which they co-simulate and train on)."""
    from circuits.errors import InputError
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import learning_read_path, node_levers_path
    from cosim.training.mnist import locate_if_any

    if locate_if_any(mnist) is None:
        raise InputError("the study co-simulates and trains on MNIST: give --mnist DIR (or set MNIST_DIR)", "mnist")
    levers = committed_study(node_levers_path, "node-levers study")
    learning = committed_study(learning_read_path, "learning-read study")
    return levers, learning, step_bench(engine, mnist, log, float(levers["w_max"]))


def node_levers(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """The branches, every step of STEPS, the yield point, the wire rows and the three trainings: a dict for
    node_levers.json; ``epochs``: fewer than the paper's 200 for a quick look (the committed study has the 200)."""
    from circuits.errors import InputError
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET
    from cosim.circuit_training.node_budget import TARGET_J, committed_study
    from cosim.circuit_training.steering_feedback import NODE_CELLS
    from cosim.circuit_training.label_calibration import training_inputs
    from cosim.paths import conditions_learning_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study co-simulates and trains on MNIST: give --mnist DIR (or set MNIST_DIR)", "mnist")
    conditions = committed_study(conditions_learning_path, "conditions study")
    w_max, ideal = float(conditions["w_max"]), float(conditions["ideal_test_accuracy"])
    bench = step_bench(engine, mnist, log, w_max)
    steps = []
    for i, (name, overrides) in enumerate(STEPS, 1):
        before = steps[-1] if steps else {"values": dict(bench.first), "c_line_per_cell_F": bench.c_first}
        steps.append(bench.take(before["values"], before["c_line_per_cell_F"], name, overrides, f"[{i}/{len(STEPS)}]"))
    last = steps[-1]
    yield_point = bench.take(last["values"], last["c_line_per_cell_F"], *YIELD_POINT, "[the yield point]")
    log("the shared part's branches (the first and the last step, the yield point) ...")
    branches = {key: branch_power(engine, row["values"])
                for key, row in (("first", steps[0]), ("last", last), ("yield point", yield_point))}
    wires = []
    for row in (steps[0], steps[-1]):
        for pitch, c_wire in zip(CELL_PITCHES_UM, WIRE_F_PER_CELL):
            log(f"{row['name']} with {c_wire * 1e15:g} fF of wire per cell ({pitch:g} um pitch) ...")
            line = row["c_dw_line_F"] + NODE_CELLS * c_wire
            wired = {**row["values"], **scaled_followers(bench.first_followers, line, bench.line_first)}
            w = {"step": row["name"], "pitch_um": pitch, "wire_F_per_cell": c_wire, "c_dw_line_F": line,
                 "followers": {k: wired[k] for k in FOLLOWER_PARAMS}, **bench.measured(wired, line)}
            wires.append(w)
    data, config, inputs = training_inputs(mnist, epochs)
    trainings = []
    for row in (steps[0], last, yield_point):
        log(f"{row['name']}: calibrated at saturation, extracted and trained through the {1e3 * LEARNING_V_SOURCE_V:g} "
            "mV read ...")
        res = trained(engine, row["values"], w_max, data, config, inputs, bench.noise)
        res["points_below_ideal"] = 100 * (ideal - res["test_accuracy_noisy_read"])
        trainings.append({"step": row["name"], **res})
        log(f"  {100 * res['test_accuracy_noisy_read']:.2f} % through the read noise")
    return {"steps": steps, "yield_point": yield_point, "branches": branches, "wires": wires, "trainings": trainings,
            "read_side": bench.read, "largest_neuron_current_A": bench.neuron_A, "t_sample_s": T_SAMPLE_S,
            "target_J": TARGET_J, "nrmse_target": NRMSE_TARGET, "ideal_test_accuracy": ideal, "w_max": w_max,
            "epochs": config.epochs, "learning_v_source_V": LEARNING_V_SOURCE_V, "wire_F_per_um": WIRE_F_PER_UM,
            "counts": {k: bench.counts[k] for k in ("1", "2")}, "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.node_levers --out docs/results/node_levers "
                          "--mnist ../shared/data/mnist"}


def _follower_defaults() -> dict:
    from circuits.registry import get_block

    schema = get_block("opfree_feedback").schema
    return {name: schema[name].default for name in FOLLOWER_PARAMS}


def meets(row: dict, target: float | None = None) -> bool:
    """Both inputs' co-simulated writes within the NRMSE target (default the input-NRMSE study's, issue 19's)."""
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET

    target = NRMSE_TARGET if target is None else target
    return all(row["cosim"][f"cosim_i_write_nrmse_input_{k}"] <= target for k in (300, 400))


def mc_run(variant: str) -> dict | None:
    """A committed calibrated Monte-Carlo run of MC_VARIANTS (its mc_summary.json's first "montecarlo" entry), or
    None."""
    from cosim.paths import feedback_mc_path

    path = feedback_mc_path("opfree_feedback", MC_VARIANTS[variant])
    return None if path is None else json.loads(path.read_text())["montecarlo"][0]


def _yield_words(variant: str) -> str:
    run = mc_run(variant)
    return "no committed Monte-Carlo" if run is None else f"calibrated yield {100 * run['yield']['overall']:.0f} %"


def training_of(table: dict, row: dict) -> dict:
    """The study's training of a step (or of the yield point)."""
    return next(t for t in table["trainings"] if t["step"] == row["name"])


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README: the node before and after the levers, the yield point, and what
    learning gives."""
    if table is None:
        return "no committed node-levers study (python -m cosim.circuit_training.node_levers)"
    first, last, point = table["steps"][0], table["steps"][-1], table["yield_point"]
    pj = 1e12

    def learned(row):
        return f"{100 * training_of(table, row)['test_accuracy_noisy_read']:.2f} %"

    return (f"At 1 ns per sample the sizing levers of docs/results/node_levers take the node from "
            f"{first['node']['total_J'] * pj:.2f} to {last['node']['total_J'] * pj:.2f} pJ per sample (target "
            f"{table['target_J'] * pj:g} pJ; the read side {table['read_side']['read_side_J'] * pj:.2f} pJ of it, at "
            f"V_source {1e3 * table['learning_v_source_V']:g} mV) with the inputs' NRMSE {_nrmse(last)} (noiseless "
            f"realistic read) and learning {learned(last)} through that read ({learned(first)} before; ideal "
            f"{100 * table['ideal_test_accuracy']:.2f} %), but at a {_yield_words('last step')}; {point['name']} "
            f"meets issue 19's {100 * YIELD_TARGET:.0f} % ({_yield_words('yield point')}) at "
            f"{point['node']['total_J'] * pj:.2f} pJ, NRMSE {_nrmse(point)}, learning {learned(point)}; the dw line's "
            "wire is not in these figures (its rows put an assumed one in)")


def _nrmse(row: dict) -> str:
    c = row["cosim"]
    return f"{c['cosim_i_write_nrmse_input_300']:.3f} / {c['cosim_i_write_nrmse_input_400']:.3f}"


def table_markdown(table: dict) -> str:
    pj, target = 1e12, table["target_J"] * 1e12
    read = table["read_side"]
    lines = ["# Where the 1 ns point's node spends, and the sizing levers (issue 19's 5 pJ target)", "",
             summary_line(table) + ".", "",
             f"Each step on top of the last, at {table['t_sample_s'] * 1e9:g} ns per sample; nominal devices, 27 C. "
             f"NRMSE: co-simulated on the realistic read (norton column, row gating, parasitics, the noiseless ideal "
             f"virtual ground at neuron gain {NEURON_GAIN:g}; MNIST inputs 300 and 400, iterations 0-50, the node's "
             f"line lumped). Bold: both inputs within {table['nrmse_target']:g}. Node: the feedback (the gating "
             f"study's golden counts at the step's look-ahead: biased cells, off cells, toggles), the read side "
             f"{read['read_side_J'] * pj:.2f} pJ (V_source {1e3 * read['v_source_V']:g} mV, sigma_z "
             f"{read['sigma_z_at_zero_weights']:.1f}: the front-end floor's one-transistor bound, current summation, no "
             "gating), the co-simulated neuron and the virtual ground's output branch (estimated). No wire on the dw "
             "line (below).", "",
             "| step | k_steer | line per cell | followers | DC error bias / inputs (% FS) | 1 % settling, alone / "
             "node's line (ns) | checks | shared part | a biased cell | biased cells (mean) | bias NRMSE | inputs' "
             "NRMSE 300 / 400 | feedback pJ | node pJ | x target |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in [*table["steps"], table["yield_point"]]:
        b, bl, p, c = r["bench"], r["bench_node_line"], r["power"], r["cosim"]
        nrmse = _nrmse(r)
        name = r["name"] if r is not table["yield_point"] else f"*the yield point:* {r['name']}"
        lines.append(
            f"| {name} | {r['values']['k_steer']:.4f} | {r['c_line_per_cell_F'] * 1e15:.2f} fF | "
            f"{r['values'].get('i_dw_buf', 1e-3) * 1e3:.3g} mA | {b['bias_max_error_pct_fs']:.2f} / "
            f"{b['inputs_max_error_pct_fs']:.2f} | {b['settling_1pct_fs_s'] * 1e9:.2f} / "
            f"{bl['settling_1pct_fs_s'] * 1e9:.2f} | {'pass' if b['checks_pass'] and bl['checks_pass'] else 'FAIL'} | "
            f"{p['shared_W'] * 1e3:.3f} mW | {p['cell_biased_W'] * 1e6:.2f} uW | "
            f"{table['counts'][str(r['lookahead'])]['biased']['mean']:.0f} | {c['cosim_i_write_nrmse_bias']:.3f} | "
            f"{'**' + nrmse + '**' if meets(r, table['nrmse_target']) else nrmse} | {r['node_feedback_J'] * pj:.2f} | "
            f"{r['node']['total_J'] * pj:.2f} | {r['node']['total_J'] * pj / target:.2f} |")
    lines += ["", "## Where the supply power goes", "",
              "An operating point at y = 0, Y = 0 with one cell at x = 0; a 0 V ammeter on every supply terminal of "
              "every element of the block's top level (an element's power is vdd I_vdd + |vss| I_vss, so the "
              "branches sum to the supplies'):", "",
              "| branch | the 1 ns point | the last step | the yield point |", "|---|---|---|---|"]
    cols = [table["branches"][key] for key in ("first", "last", "yield point")]
    for name in cols[0]["branches_W"]:
        lines.append(f"| {name} | " + " | ".join(f"{c['branches_W'][name] * 1e3:.4f} mW" for c in cols) + " |")
    lines.append("| sum (supplies) | " + " | ".join(f"{c['sum_W'] * 1e3:.4f} ({c['supplies_W'] * 1e3:.4f}) mW"
                                                   for c in cols) + " |")
    lines += ["", "## The node's terms", "", "| step | feedback pJ | read side pJ | neuron pJ | virtual ground's output "
              "branch pJ (estimated) | total pJ |", "|---|---|---|---|---|---|"]
    for r in (table["steps"][0], table["steps"][-1], table["yield_point"]):
        t = r["node"]["terms"]
        lines.append(f"| {r['name']} | {t['feedback_J'] * pj:.3f} | {t['read_side_J'] * pj:.3f} | "
                     f"{t['neuron_J'] * pj:.4f} | {t['vg_output_branch_J'] * pj:.3f} | {r['node']['total_J'] * pj:.2f} |")
    lines += ["", "## Learning at the calibrated loop's read", "",
              f"The paper setup, {table['epochs']} epochs, 27 C, TT: each step's circuits calibrated at saturation (the "
              "\"1\" and the label levels: train --one-cal --label-cal), extracted (DC) and trained through the read "
              f"noise at V_source {1e3 * table['learning_v_source_V']:g} mV; ideal {100 * table['ideal_test_accuracy']:.2f} %.",
              "", "| step | k_one | label levels | test accuracy | read through the noise | below the ideal |",
              "|---|---|---|---|---|---|"]
    for t in table["trainings"]:
        lines.append(f"| {t['step']} | {t['k_one']:.4f} | {t['levels'][0]:+.3f} / {t['levels'][1]:+.3f} | "
                     f"{100 * t['test_accuracy']:.2f} % | {100 * t['test_accuracy_noisy_read']:.2f} % | "
                     f"{t['points_below_ideal']:.2f} points |")
    lines += ["", "## The dw line's wire (an assumption)", "",
              f"Each dw line with a wire of {table['wire_F_per_um'] * 1e15:g} fF/um (an intermediate metal in 65 nm) "
              "along the node's cells at a pitch (no layout here: the pitch is assumed), the followers scaled to the "
              "heavier line as the steps scale them:", "",
              "| step | pitch | wire per cell | line | followers | 1 % settling, node's line (ns) | inputs' NRMSE | "
              "feedback pJ | node pJ |", "|---|---|---|---|---|---|---|---|---|"]
    for w in table["wires"]:
        lines.append(f"| {w['step']} | {w['pitch_um']:g} um | {w['wire_F_per_cell'] * 1e15:g} fF | "
                     f"{w['c_dw_line_F'] * 1e12:.2f} pF | {w['followers']['i_dw_buf'] * 1e3:.3g} mA | "
                     f"{w['bench_node_line']['settling_1pct_fs_s'] * 1e9:.2f} | {_nrmse(w)} | "
                     f"{w['node_feedback_J'] * pj:.2f} | {w['node']['total_J'] * pj:.2f} |")
    from cosim.circuit_training.studies import mc_yield_words

    lines += ["", "## Calibrated Monte-Carlo", "",
              "100 draws at 1 x Pelgrom (`--mc-seed 1`), n_inputs 3, ideal trims, each instance calibrated first, the "
              f"block's checks; issue 19 asks for {100 * YIELD_TARGET:.0f} % (docs/results/feedback_mc/, each run's "
              "command in its mc_summary.json):", ""]
    for variant, row in (("last step", table["steps"][-1]), ("yield point", table["yield_point"])):
        run = mc_run(variant)
        lines.append(f"- {row['name']}: " + ("not committed" if run is None else mc_yield_words(run)) + ".")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"node_levers.json": to_json(table) + "\n", "node_levers.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "node_levers.json and .md", node_levers, files)


if __name__ == "__main__":
    sys.exit(main())
