"""Whether the 1 ns steering point learns off 27 C, TT, and what makes it fail there (issue 19).

The input-NRMSE study's last step (docs/results/input_nrmse: both inputs within NRMSE 0.10 at 1 ns) is tuned and
trimmed at 27 C, TT. Here it is extracted at each of CONDITIONS (temperature and corner: circuits.conditions) and
trained (the paper setup, 200 epochs, its extracted DC behaviour), in two designs and with two kinds of trims:

- designs: ``vone``, the step as committed (the "1" of 1 - y^2 is the reference supply v_one); ``replica``, the same
  with ``one_replica`` = 1 (the "1" from a replica of the y followers and the squarer at y = 1), its gains and trims
  tuned at 27 C, TT as the step's were;
- trims: as tuned at 27 C, TT; the feedback's shared offset trims solved again at the condition (``train
  --offset-cal``: a chip's power-up offset calibration where it operates); or its write-stage gains measured there
  too (``--gain-cal``: the dividers and the steering DACs' full scale set from them), then the offsets.

The replica design's two calibrations are also trained through the 1 ns learning read noise of the committed
docs/results/steering_training/fast_read_noise_57mV (V_source 57.5 mV, the front end's e_n 0.7956 nV/rtHz; the
column's thermal noise at the condition), its accuracy read once through that noise.

Beside each condition, the DC facts that explain it (ngspice operating points of the feedback alone, one input at
x = 0): the squarer's gain K_sq at y = 1 against 27 C; the 1 - y^2 sum at the dw cell's pins at y = 1 over its value
at y = 0 (0 when exact; below 0 the write's sign turns near saturation, where the loop must pull y back); the bias
write at y = 0, Y = 0 with the 27 C, TT trims (% of its full scale: the offsets' drift); the bias write's gain
(k_write_bias, measured by the characterization) against 27 C. At 27 C, TT both designs are also co-simulated on the
input-NRMSE study's realistic read at 1 ns (the inputs' NRMSE and the feedback's energy per sample).

    python -m cosim.circuit_training.conditions_learning --out docs/results/conditions_learning [--mnist DIR]

writes conditions_learning.json, .md and .csv (about 30 minutes here: 75 trainings). It needs MNIST, the committed
input-NRMSE study and the committed noisy training it takes its read from.
"""

from __future__ import annotations

import dataclasses
import sys

#: (temperature C, corner): nominal first, then temperatures at TT, then the corners at 27 C.
CONDITIONS = ((27.0, "TT"), (0.0, "TT"), (10.0, "TT"), (45.0, "TT"), (60.0, "TT"), (85.0, "TT"),
              (27.0, "FF"), (27.0, "FS"), (27.0, "SS"), (27.0, "SF"))
DESIGNS = ("vone", "replica")
DESIGN_WORDS = {"vone": "the \"1\" from vone (the input-NRMSE study's last step)",
                "replica": "the \"1\" from a replica at y = 1 (one_replica = 1, tuned at 27 C, TT)"}
#: The kinds of trims: as tuned at 27 C, TT; the shared offset trims solved at the condition; its gains, then offsets.
TRIMS = ("27 C, TT", "offsets at the condition", "gains and offsets at the condition")
#: The committed noisy training whose read the replica design's calibrations are also trained through.
NOISY_RUN = ("docs", "results", "steering_training", "fast_read_noise_57mV", "train.json")
#: Gain re-measurements of the replica design's bias write stage (k_write_bias follows the circuit's slope; two passes
#: agree to < 0.05 %).
GAIN_PASSES = 2
LEAVES_OUT = (
    "the extraction is the DC behaviour (no settling, no read noise): the co-simulation at 27 C, TT gives the 1 ns "
    "settling apart",
    "nominal devices (no mismatch) at each condition; the corners are assumed shifts (circuits/conditions.py)",
    "the ideal references of both designs (v_one; the replica's y = 1 levels, the cascode biases) do not move with "
    "temperature, and the ideal tails of the steering cells' x-coded DACs neither",
    "the calibration at the condition is ideal (exact trims and gains, no sensing error); a gain beyond a "
    "divider's reach is clamped and named (gains_clamped)",
    "through the noise: the read noise's front end e_n as given for 27 C (the column's thermal noise at the "
    "condition), the noise averaged over the sample, static circuits",
    "the neuron, the crossbar's cells and the read path are at the condition only as far as their models follow it "
    "(the cells' conductances do not: docs/conditions.md)",
)


def _conditions(temp_C: float, corner: str):
    from circuits.conditions import Conditions

    return Conditions(temp_C=temp_C, corner=corner)


def replica_values(engine, values: dict) -> dict:
    """``values`` with one_replica = 1, its bias write gain re-measured and its steering gain and trims tuned again
    (27 C, TT), as the input-NRMSE study tuned its steps."""
    from cosim.characterize import characterize
    from cosim.circuit_training.steering_feedback import tuned

    out = {**values, "one_replica": 1}
    for _ in range(GAIN_PASSES):
        out = tuned(engine, out)
        out["k_write_bias"] = characterize("opfree_feedback", engine, out).metrics["k_write_bias_measured_A"]
    return tuned(engine, out)


def dc_facts(engine, values: dict, temp_C: float, corner: str, nominal: dict | None = None) -> dict:
    """The DC facts of ``values`` at a condition (see the module's docstring); ``nominal``: the same at 27 C, TT, for
    the ratios."""
    from circuits.feedback_contract import write_per_unit_A
    from circuits.netlist import Op
    from circuits.registry import get_block
    from cosim.characterize import characterize
    from cosim.characterize.feedback_writes import offset_circuit
    from cosim.engines.conditions import AtConditions

    at = AtConditions(engine, _conditions(temp_C, corner))
    v = get_block("opfree_feedback").resolve({**values, "n_inputs": 1})
    nodes = ("sqp", "sqn", "op", "on")
    ops = {}
    for y in (0.0, 1.0):
        op = at.run(offset_circuit("opfree_feedback", v, (0.0,), y=y)
                    + ".save all " + " ".join(f"v(xfb.{n})" for n in nodes) + "\n", [Op()])
        ops[y] = {n: float(op[f"v(xfb.{n})"][0]) for n in nodes} | {"i_bias": float(op["i(vmb)"][0])}
    k_sq = (ops[1.0]["sqp"] - ops[1.0]["sqn"]) - (ops[0.0]["sqp"] - ops[0.0]["sqn"])
    one = {y: ops[y]["op"] - ops[y]["on"] for y in ops}
    gain = characterize("opfree_feedback", at, {**values, "n_inputs": 3}).metrics["k_write_bias_measured_A"]
    facts = {"k_sq_V": k_sq, "one_minus_y2_at_y1_over_y0": one[1.0] / one[0.0],
             "bias_write_at_y0_pct_fs": 100 * ops[0.0]["i_bias"] / write_per_unit_A(v), "k_write_bias_A": gain}
    if nominal is not None:
        facts["k_sq_vs_27C"] = k_sq / nominal["k_sq_V"]
        facts["k_write_bias_vs_27C"] = gain / nominal["k_write_bias_A"]
    return facts


def noisy_read(temp_C: float):
    """The committed noisy training's read (TrainingReadNoise) with the column's thermal noise at ``temp_C``."""
    from circuits.errors import InputError
    from cosim.circuit_training.read_noise import TrainingReadNoise
    from cosim.paths import committed_path
    import json

    path = committed_path(*NOISY_RUN)
    if path is None:
        raise InputError("needs the committed noisy training " + "/".join(NOISY_RUN), "noisy_run")
    rn = json.loads(path.read_text())["hardware"]["read_noise"]
    return TrainingReadNoise(rn["v_source_V"], rn["t_sample_s"], "current_opfree", rn["front_end"],
                             rn["row_gating"], rn["front_end_e_n_V_per_rtHz"], temp_C)


def calibrated(engine, values: dict, temp_C: float, corner: str, trims: str) -> tuple[dict, dict]:
    """``values`` with what ``trims`` (a TRIMS entry) solves at the condition, and that record (gains, the gains
    clamped, offsets), as train --gain-cal / --offset-cal do."""
    from cosim.characterize.opfree_feedback import calibrate_at_conditions
    from cosim.engines.conditions import AtConditions

    if trims == TRIMS[0]:
        return dict(values), {"gains": None, "gains_clamped": [], "offsets": None}
    return calibrate_at_conditions(AtConditions(engine, _conditions(temp_C, corner)), values, trims == TRIMS[2], True)


def calibrated_spec(engine, values: dict, w_max: float, temp_C: float, corner: str, trims: str) -> tuple[object, dict]:
    """The extraction of ``values`` at a condition with what ``trims`` solves there (:func:`calibrated`): (the
    ExtractionSpec of the current_opfree neuron at 0.5 ns pulses, the calibration's record)."""
    from cosim.cosimulation.behavioural import ExtractionSpec

    run_values, record = calibrated(engine, values, temp_C, corner, trims)
    return ExtractionSpec(w_max=w_max, neuron="current_opfree", pulse="0.5ns", temp_C=temp_C, corner=corner,
                          feedback_overrides=tuple(sorted(run_values.items()))), record


def conditions_learning(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """Every design x condition x trims: a dict for conditions_learning.json; ``epochs``: fewer than the paper's
    200 for a quick look (the committed study has the 200)."""
    from circuits.errors import InputError, ParameterError
    from circuits.registry import get_block
    from cosim.circuit_training.complementary_tails import gated_values
    from cosim.circuit_training.energy_levers import COSIM_ITERATIONS
    from cosim.circuit_training.input_nrmse import T_SAMPLES_S, cosimulated
    from cosim.circuit_training.loop import HardwareSpec, train_hardware
    from cosim.circuit_training.node_budget import committed_study
    from cosim.circuit_training.noise_table import TARGET_POINTS
    from cosim.circuit_training.standby_gating import power_split
    from cosim.circuit_training.steering_feedback import COSIM_INPUTS, node_line_F
    from cosim.cosimulation import harness
    from cosim.cosimulation.behavioural import load_or_extract
    from cosim.devices.synapse import get_preset
    from cosim.paths import input_nrmse_path
    from cosim.training.mnist import load_dataset, locate_if_any
    from cosim.training.reference import SparseInputs, TrainConfig, train

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study trains on MNIST: give --mnist DIR (or set MNIST_DIR)", "mnist")
    step = committed_study(input_nrmse_path, "input-NRMSE study")["steps"][-1]
    base = gated_values(step["feedback"], step["feedback_tuned"])
    log("tuning the replica design at 27 C, TT ...")
    designs = {"vone": base, "replica": replica_values(engine, base)}
    schema = get_block("opfree_feedback").schema
    data, config = load_dataset(mnist), TrainConfig()
    ideal = train(data.x_train, data.y_train, data.x_test, data.y_test, config)  # the paper's: w_max and the target
    if epochs is not None:
        config = dataclasses.replace(config, epochs=int(epochs))
    ideal_test, w_max = float(ideal.test_accuracy[-1]), float(ideal.w_max)
    log(f"ideal reference: test {100 * ideal_test:.2f} %, w_max {w_max:.6g}")
    inputs = (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))
    stream, _ = harness.load_stream(harness.CosimConfig(
        neuron="current_opfree", pulse="0.5ns", t_sample=T_SAMPLES_S[0], inputs=COSIM_INPUTS,
        start=COSIM_ITERATIONS[0], stop=COSIM_ITERATIONS[1]), mnist)
    noisy_read(27.0)  # the committed read is there before any training
    nominal_cosim, facts, rows = {}, [], []
    # noiseless: every design x condition x trims (one at 27 C, TT); through the noise: the replica's calibrations
    n_runs, k = len(DESIGNS) * (1 + (len(CONDITIONS) - 1) * len(TRIMS)) + 1 + (len(CONDITIONS) - 1) * 2, 0
    for design in DESIGNS:
        values = designs[design]
        cosim_values = {**values, "c_dw_line": node_line_F(step["c_line_per_cell_F"])}
        nominal_cosim[design] = {**cosimulated(engine, step, cosim_values, stream, T_SAMPLES_S[0]),
                                 "shared_W": power_split(engine, values)["shared_W"]}
        nominal = None
        for temp_C, corner in CONDITIONS:
            fact = dc_facts(engine, values, temp_C, corner, nominal)
            nominal = nominal or fact
            facts.append({"design": design, "temp_C": temp_C, "corner": corner, **fact})
            nominal_condition = (temp_C, corner) == CONDITIONS[0]
            for trims in TRIMS[:1] if nominal_condition else TRIMS:
                noises = [None] + ([noisy_read(temp_C)] if design == "replica" and (nominal_condition or trims != TRIMS[0])
                                   else [])
                try:
                    spec, record = calibrated_spec(engine, values, w_max, temp_C, corner, trims)
                    model, _ = load_or_extract(spec, engine=engine)
                    run_values = dict(spec.feedback_overrides)
                except ParameterError as exc:  # the calibration needs a trim or gain beyond the block's range
                    for noise in noises:
                        k += 1
                        rows.append({"design": design, "temp_C": temp_C, "corner": corner, "trims": trims,
                                     "read_noise": noise is not None, "refused": str(exc), "test_accuracy": None,
                                     "test_accuracy_noisy_read": None, "points_below_ideal": None})
                        log(f"[{k}/{n_runs}] {design}, {temp_C:g} C, {corner}, trims {trims}: refused ({exc})")
                    continue
                for noise in noises:
                    res = train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config,
                                         HardwareSpec(f"{design}, {temp_C:g} C, {corner}, {trims}", model,
                                                      get_preset("paper"), "0.5ns", noise), w_max, inputs=inputs)
                    k += 1
                    test = float(res.test_accuracy[-1])
                    seen = test if noise is None else float(res.test_accuracy_noisy_read)
                    rows.append({"design": design, "temp_C": temp_C, "corner": corner, "trims": trims,
                                 "read_noise": noise is not None, **record,
                                 "offset_trims": {name: run_values.get(name, schema[name].default)
                                                  for name in ("i_trim_bias", "i_trim_steer", "v_trim_steer")},
                                 "write_gains": {name: run_values.get(name, schema[name].default)
                                                 for name in ("k_write_bias", "k_steer")},
                                 "test_accuracy": test, "train_accuracy": float(res.train_accuracy[-1]),
                                 "test_accuracy_noisy_read": None if noise is None else seen,
                                 "test_accuracy_per_epoch": [float(a) for a in res.test_accuracy],
                                 "points_below_ideal": 100 * (ideal_test - seen)})
                    log(f"[{k}/{n_runs}] {design}, {temp_C:g} C, {corner}, trims {trims}"
                        f"{', through the read noise' if noise else ''}: test {100 * seen:.2f} %")
    return {"designs": {d: {"words": DESIGN_WORDS[d], "values": designs[d], "nominal_cosim": nominal_cosim[d]}
                        for d in DESIGNS},
            "conditions": [list(c) for c in CONDITIONS], "trims": list(TRIMS), "dc_facts": facts, "rows": rows,
            "ideal_test_accuracy": ideal_test, "w_max": w_max, "target_points": TARGET_POINTS,
            "epochs": config.epochs, "n_train": data.n_train, "n_test": data.n_test,
            "read_noise": {**noisy_read(27.0).describe(w_max), "source": "/".join(NOISY_RUN)},
            "cosim": {"t_sample_s": T_SAMPLES_S[0], "inputs": list(COSIM_INPUTS), "iterations": list(COSIM_ITERATIONS)},
            "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.conditions_learning --out docs/results/conditions_learning "
                          "--mnist ../shared/data/mnist"}


def condition_label(temp_C: float, corner: str) -> str:
    """A condition in words: "60 C, TT"."""
    return f"{temp_C:g} C, {corner}"


def row_of(table: dict, design: str, temp_C: float, corner: str, trims: str, noisy: bool = False) -> dict:
    """The training row of a design at a condition with those trims, noiseless or through the read noise (at 27 C,
    TT the one run serves every kind of trims)."""
    if (temp_C, corner) == tuple(table["conditions"][0]):
        trims = table["trims"][0]
    return next(r for r in table["rows"] if (r["design"], r["temp_C"], r["corner"], r["trims"], r["read_noise"])
                == (design, temp_C, corner, trims, noisy))


def row_within(table: dict, row: dict) -> bool:
    """Whether a row is within the table's target points of the ideal (a refused row, with none, is not)."""
    return row["points_below_ideal"] is not None and row["points_below_ideal"] <= table["target_points"]


def _accuracy(table: dict, row: dict) -> str:
    if row.get("refused"):
        return "refused: " + row["refused"].split(": ", 1)[0] + " out of range"
    seen = row["test_accuracy"] if not row["read_noise"] else row["test_accuracy_noisy_read"]
    text = f"{100 * seen:.2f} %" + (" (clamped)" if row.get("gains_clamped") else "")
    return f"**{text}**" if row_within(table, row) else text


def within_target(table: dict, design: str, trims: str, noisy: bool = False) -> list[str]:
    """The conditions where a design with those trims learns within the target points of the ideal."""
    return [condition_label(t, c) for t, c in table["conditions"]
            if row_within(table, row_of(table, design, t, c, trims, noisy))]


def _missed(table: dict, design: str, trims: str, noisy: bool = False) -> str:
    rows = [row_of(table, design, t, c, trims, noisy) for t, c in table["conditions"]]
    key = "test_accuracy_noisy_read" if noisy else "test_accuracy"
    return ", ".join(f"{condition_label(r['temp_C'], r['corner'])} ("
                     + ("refused: a trim out of range" if r.get("refused") else f"{100 * r[key]:.2f} %") + ")"
                     for r in rows if not row_within(table, r)) or "none"


def summary_line(table: dict | None) -> str:
    """One sentence for the report."""
    if table is None:
        return "no committed conditions study (python -m cosim.circuit_training.conditions_learning)"
    n, target = len(table["conditions"]), table["target_points"]
    offsets, both = table["trims"][1], table["trims"][2]
    counts = {key: len(within_target(table, *key)) for key in
              (("vone", offsets), ("replica", offsets), ("replica", both), ("replica", offsets, True),
               ("replica", both, True))}
    return (f"Off 27 C, TT (docs/results/conditions_learning; 0-85 C and four corners, the circuits extracted at "
            f"each): the 1 ns point with vone's \"1\" of 1 - y^2 learns within {target:g} points at "
            f"{counts[('vone', offsets)]} of {n} conditions with its offsets calibrated there (it collapses cold and "
            f"at FF / FS); with the replica \"1\" at {counts[('replica', offsets)]} of {n} (missed: "
            f"{_missed(table, 'replica', offsets)}), and at {counts[('replica', both)]} of {n} with its gains "
            f"calibrated too; through the 1 ns learning read noise at {counts[('replica', offsets, True)]} of {n} with "
            f"the offsets calibrated and {counts[('replica', both, True)]} of {n} with gains and offsets (missed: "
            f"{_missed(table, 'replica', both, True)}).")


def table_markdown(table: dict) -> str:
    ideal = 100 * table["ideal_test_accuracy"]
    rn = table["read_noise"]
    lines = ["# How the 1 ns steering point learns off 27 C, TT (issue 19)", "",
             f"The input-NRMSE study's last step, extracted at each condition and trained ({table['n_train']:,} / "
             f"{table['n_test']:,} images, {table['epochs']} epochs, 0.5 ns pulses, w_max {table['w_max']:.4g}; ideal "
             f"reference {ideal:.2f} % test). Two designs: {DESIGN_WORDS['vone']}; {DESIGN_WORDS['replica']}. "
             "Three kinds of trims: as tuned at 27 C, TT; the shared offset trims (i_trim_bias, i_trim_steer, "
             "v_trim_steer) solved at the condition (`train --offset-cal`); the write-stage gains (k_write_bias, "
             "k_steer) measured there too, then the offsets (`--gain-cal --offset-cal`). Through the noise: the same "
             f"trained through the 1 ns learning read of {rn['source']} (V_source {1e3 * rn['v_source_V']:g} mV, e_n "
             f"{1e9 * rn['front_end_e_n_V_per_rtHz']:.4g} nV/rtHz, {1e9 * rn['t_sample_s']:g} ns; sigma_z "
             f"{rn['sigma_z_at_zero_weights']:.3g} at zero weights, 27 C), read once through it. Bold: within "
             f"{table['target_points']:g} points of the ideal; clamped: a gain beyond its divider's reach, set to the "
             "least it makes up.", "",
             summary_line(table), "",
             "| condition | vone, 27 C trims | vone, offsets | vone, gains and offsets | replica, 27 C trims | "
             "replica, offsets | replica, gains and offsets | replica through the noise, offsets | replica through "
             "the noise, gains and offsets |", "|---|---|---|---|---|---|---|---|---|"]
    for t, c in table["conditions"]:
        cells = [_accuracy(table, row_of(table, d, t, c, trims)) for d in DESIGNS for trims in table["trims"]]
        cells += [_accuracy(table, row_of(table, "replica", t, c, trims, True)) for trims in table["trims"][1:]]
        lines.append(f"| {condition_label(t, c)} | " + " | ".join(cells) + " |")
    lines += ["", "What moves (ngspice operating points of the feedback alone, one input at x = 0; K_sq the squarer's "
              "output at y = 1 over y = 0; '1 - y^2 at y = 1' the sum at the dw cell's y pins at y = 1 over its value "
              "at y = 0, 0 when exact, below 0 a write of the wrong sign near saturation; the bias write at y = 0, "
              "Y = 0 with the 27 C, TT trims in % of its full scale; the bias write's gain k_write_bias against "
              "27 C, TT):", "",
              "| condition | design | K_sq (mV, vs 27 C) | 1 - y^2 at y = 1 | bias write at y = 0 (% FS) | "
              "write gain vs 27 C |", "|---|---|---|---|---|---|"]
    for f in table["dc_facts"]:
        lines.append(f"| {condition_label(f['temp_C'], f['corner'])} | {f['design']} | {1e3 * f['k_sq_V']:.1f} "
                     f"({f.get('k_sq_vs_27C', 1.0):.2f}) | {f['one_minus_y2_at_y1_over_y0']:+.3f} | "
                     f"{f['bias_write_at_y0_pct_fs']:+.1f} | {f.get('k_write_bias_vs_27C', 1.0):.2f} |")
    co = table["cosim"]
    lines += ["", f"At 27 C, TT, co-simulated on the input-NRMSE study's realistic read ({co['t_sample_s'] * 1e9:g} ns "
              f"per sample, inputs {' / '.join(map(str, co['inputs']))}, iterations {co['iterations'][0]}-"
              f"{co['iterations'][1]}, noiseless; each design's feedback alone, the node's line lumped):", "",
              "| design | bias NRMSE | inputs' NRMSE | feedback pJ per sample (2 cells) | shared part mW |",
              "|---|---|---|---|---|"]
    for d in DESIGNS:
        m = table["designs"][d]["nominal_cosim"]
        ins = " / ".join(f"{m[f'cosim_i_write_nrmse_input_{i}']:.3f}" for i in co["inputs"])
        lines.append(f"| {d} | {m['cosim_i_write_nrmse_bias']:.3f} | {ins} | "
                     f"{1e12 * m['cosim_feedback_energy_per_sample_J']:.2f} | {1e3 * m['shared_W']:.3f} |")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def table_csv(table: dict) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    trims, gains = ("i_trim_bias", "i_trim_steer", "v_trim_steer"), ("k_write_bias", "k_steer")
    writer.writerow(["design", "temp_C", "corner", "trims", "read_noise", "test_accuracy", "test_accuracy_noisy_read",
                     "points_below_ideal", "gains_clamped", *trims, *gains, "refused"])
    for r in table["rows"]:
        def number(key: str, fmt: str) -> str:
            return "" if r.get(key) is None else format(r[key], fmt)

        writer.writerow([r["design"], r["temp_C"], r["corner"], r["trims"], int(r["read_noise"]),
                         number("test_accuracy", ".4f"), number("test_accuracy_noisy_read", ".4f"),
                         number("points_below_ideal", ".2f"), " ".join(r.get("gains_clamped", [])),
                         *(repr(r["offset_trims"][n]) if "offset_trims" in r else "" for n in trims),
                         *(repr(r["write_gains"][n]) if "write_gains" in r else "" for n in gains),
                         r.get("refused", "")])
    return buf.getvalue()


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    return {"conditions_learning.json": to_json(table) + "\n", "conditions_learning.md": table_markdown(table),
            "conditions_learning.csv": table_csv(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "conditions_learning.json, .md and .csv", conditions_learning,
                             files)


if __name__ == "__main__":
    sys.exit(main())
