"""What the 1 ns steering point loses off 27 C, TT, why, and the calibrations at saturation that give it back
(issue 19).

The conditions study (docs/results/conditions_learning) left the replica design 2.3-3.4 points short at 60 C, SS and
SF without noise, and through the 1 ns learning read noise short or collapsing at 60 C, FF and FS, and named no
cause. This study finds two and removes them:

- **Ablation** (SS and SF, gains and offsets calibrated): the extracted write tables of the condition with one part
  replaced by the 27 C, TT design's (the Y = -1 or Y = +1 tables; the bias or the input writes; the saturated
  z < -4 / z > 4 or the rest), each trained noiselessly. The part whose replacement gives the accuracy back is the
  cause; the pulses clipped at the weights' bounds in the last epoch show how.
- **Cause 1, a correctly saturated output keeps being written**: the neuron's output saturates at about
  y = -0.98 / +1.00, not -+1, so with the labels at -+1 (Y - y)(1 - y^2) does not vanish where a correctly
  classified output is saturated, and the feedback keeps writing it further out (9 of the 10 outputs of every sample
  are Y = -1): the weights pile up at their bounds. The label calibration (``train --label-cal``,
  cosim.circuit_training.calibration.solve_label_levels) sets each label level where the bias write of a saturated
  neuron crosses 0.
- **Cause 2, a wrongly saturated output is pushed further out**: cold and at the fast-NMOS corners the replica's
  "1" minus the squarer's y^2 turns negative before y saturates (the Y = -1 write crosses 0 at z = +5.2 at 0 C, +5.8
  at FF / FS), so the write there has the sign that pushes a wrong output further in; through read noise, outputs
  get there and the loop degrades late. The "1" calibration (``train --one-cal``, solve_one) sets the replica's weight
  k_one where that write vanishes at z = +10, and the gains and offsets are solved again with it.
- The saturated writes per condition (% of full scale, the sign of dw): at z = -8 with Y = -1 (correct side) and
  at z = +8 with Y = -1 (wrong side), as calibrated by the conditions study, with the labels, and with the "1" and
  the labels; and every condition trained with each (after the conditions study's offsets, or gains and offsets),
  noiselessly and through the 1 ns learning read noise, beside the conditions study's rows without them.

    python -m cosim.circuit_training.label_calibration --out docs/results/label_calibration [--mnist DIR]

writes label_calibration.json, .md and .csv (about 16 minutes here: 81 trainings and an ablation of 22). It needs
MNIST, the committed conditions study and the noisy training whose read that study takes.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from cosim.circuit_training.conditions_learning import condition_label, row_within

#: The conditions of the ablation and the trims their models carry (the conditions study's).
ABLATION_CONDITIONS = ((27.0, "SS"), (27.0, "SF"))
ABLATION_TRIMS = "gains and offsets at the condition"
#: Where the neuron counts as saturated in the ablation's masks (units of z).
SATURATED_Z = 4.0
#: (name, which Y rows (0: Y = -1, 1: Y = +1), which tables, which z): a part of the condition's tables replaced by
#: the 27 C, TT design's.
ABLATIONS = (
    ("the condition's tables as extracted", (), (), "all"),
    ("all tables from 27 C, TT", (0, 1), ("bias", "input"), "all"),
    ("Y = -1 tables from 27 C", (0,), ("bias", "input"), "all"),
    ("Y = +1 tables from 27 C", (1,), ("bias", "input"), "all"),
    ("the bias write from 27 C", (0, 1), ("bias",), "all"),
    ("the input writes from 27 C", (0, 1), ("input",), "all"),
    ("Y = -1, z < -4 from 27 C", (0,), ("bias", "input"), "below"),
    ("Y = -1, z < -4, input writes from 27 C", (0,), ("input",), "below"),
    ("Y = -1, z < -4, bias write from 27 C", (0,), ("bias",), "below"),
    ("Y = -1, z > 4 from 27 C", (0,), ("bias", "input"), "above"),
    ("-4 <= z <= 4 from 27 C", (0, 1), ("bias", "input"), "core"),
)
#: |z| (units) where the saturated writes are reported: Y = -1 at -DRIFT_Z (correct side) and +DRIFT_Z (wrong side).
DRIFT_Z = 8.0
#: The calibrations at saturation this study adds, after the conditions study's (key: (the "1", the labels)).
CALIBRATIONS = {"labels": (False, True), "one and labels": (True, True)}
CALIBRATION_WORDS = {"none": "as the conditions study calibrated it", "labels": "label levels",
                     "one and labels": "the \"1\" and label levels"}
#: Lower read voltages at 27 C, TT (V): how much read noise each calibration learns through, and the read side's
#: least energy there (the committed 57.5 mV read is the rows' own).
V_SWEEP_V = (0.045, 0.040, 0.035)
LEAVES_OUT = (
    "everything the conditions study leaves out (docs/results/conditions_learning): DC behaviour, nominal devices, "
    "ideal references, ideal calibrations, the front end's e_n as given for 27 C",
    "the label levels and the replica's weight are ideal (the interpolated null of a sweep or the refined root): a "
    "label DAC's or a resistor trim's resolution, and drift after the calibration, are not modelled",
    "the ablation's hybrids are tables, not circuits: they say which part of the behaviour costs the accuracy",
)


def _mask(z: np.ndarray, where: str) -> np.ndarray:
    return {"all": np.ones(z.size, bool), "below": z < -SATURATED_Z, "above": z > SATURATED_Z,
            "core": np.abs(z) <= SATURATED_Z}[where]


def hybrid(model, donor, rows: tuple, tables: tuple, where: str):
    """``model`` with ``donor``'s write tables in ``rows`` (Y index), ``tables`` ("bias", "input") and z range."""
    bias, coef = model.i_bias_A.copy(), model.coef_A.copy()
    zm = _mask(model.z, where)
    for j in rows:
        if "bias" in tables:
            bias[j, zm] = donor.i_bias_A[j, zm]
        if "input" in tables:
            coef[j, zm] = donor.coef_A[j, zm]
    return dataclasses.replace(model, i_bias_A=bias, coef_A=coef)


def saturated_writes(model, z: float = DRIFT_Z) -> dict:
    """The Y = -1 writes in % of full scale with the sign of dw (the kernel's weight units): at -z (a correctly
    saturated output: bias, input at x = 1) and at +z (a wrongly saturated one: bias; above 0 the sign that pushes it
    further out); and the neuron's y at the grid's ends."""
    T = model.kernel_tables()[2]
    fs = float(np.max(np.abs(T[:, :, 0])))

    def at(zz, column):
        return 100 * float(np.interp(zz, model.z, column)) / fs

    return {"bias_pct_fs": at(-z, T[:, 0, 0]), "input_x1_pct_fs": at(-z, T[:, 0, 1] + T[:, 0, 2] + T[:, 0, 3]),
            "wrong_side_bias_pct_fs": at(z, T[:, 0, 0]), "y_min": float(model.y[0]), "y_max": float(model.y[-1])}


def train_many(data, config, inputs, w_max, models: dict, noise=None) -> dict:
    """{name: (test accuracy, accuracy read through the noise or None, pulses clipped in the last epoch, ...)}."""
    from cosim.circuit_training.loop import HardwareSpec, train_hardware, train_hardware_batch
    from cosim.devices.synapse import get_preset

    specs = [HardwareSpec(name, m, get_preset("paper"), "0.5ns", noise) for name, m in models.items()]
    if noise is None:
        results = train_hardware_batch(data.x_train, data.y_train, data.x_test, data.y_test, config, specs, w_max,
                                       inputs=inputs)
    else:
        results = [train_hardware(data.x_train, data.y_train, data.x_test, data.y_test, config, s, w_max,
                                  inputs=inputs) for s in specs]
    return {s.label: {"test_accuracy": float(r.test_accuracy[-1]),
                      "test_accuracy_noisy_read": None if noise is None else float(r.test_accuracy_noisy_read),
                      "clipped_last_epoch": int(r.clipped_per_epoch[-1]),
                      "sigma_z_last_epoch": None if noise is None else float(r.sigma_z_per_epoch[-1]),
                      "test_accuracy_per_epoch": [float(a) for a in r.test_accuracy]}
            for s, r in zip(specs, results)}


def read_side(noise, w_max: float) -> dict:
    """A training read's sigma_z at zero weights and the read side's least energy per node and sample at that noise
    (the committed front-end floor's one-transistor bound on the golden stream, current summation, no gating: the
    node budget's learning-noise term)."""
    from cosim.circuit_training.front_end_floor import bound_at
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import front_end_floor_path, read_floor_path

    sigma = float(noise.describe(w_max)["sigma_z_at_zero_weights"])
    bound, _ = bound_at(committed_study(read_floor_path, "read floor"),
                        committed_study(front_end_floor_path, "front-end floor")["measured"], "golden", "current_sum",
                        1.0, sigma, noise.t_sample_s)
    return {"v_source_V": noise.v_source_V, "sigma_z_at_zero_weights": sigma, "read_side_J": bound["e_min_J"],
            "read_J": bound["e_read_J"], "front_end_J": bound["e_front_end_J"]}


def read_at(noise, v_source_V: float, w_max: float) -> tuple[object, dict]:
    """``noise`` (a TrainingReadNoise) at ``v_source_V``, and its :func:`read_side`."""
    read = dataclasses.replace(noise, v_source_V=float(v_source_V))
    return read, read_side(read, w_max)


def training_inputs(mnist, epochs: int | None = None) -> tuple:
    """MNIST, the paper's TrainConfig (``epochs`` fewer than its 200 for a quick look) and the sparse train and test
    inputs: what the studies' trainings take (learning_read.trained_seeds)."""
    from cosim.training.mnist import load_dataset
    from cosim.training.reference import SparseInputs, TrainConfig

    data, config = load_dataset(mnist), TrainConfig()
    if epochs is not None:
        config = dataclasses.replace(config, epochs=int(epochs))
    return data, config, (SparseInputs.from_dense(data.x_train), SparseInputs.from_dense(data.x_test))


def label_calibration(engine, mnist=None, log=None, epochs: int | None = None,
                      conditions: tuple | None = None) -> dict:
    """The ablation, the saturated writes and the trainings with this study's calibrations: a dict for
    label_calibration.json. ``epochs`` / ``conditions``: fewer, for a quick look (the committed study has the paper's
    200 epochs and every condition of the conditions study)."""
    import json

    from circuits.errors import InputError
    from cosim.circuit_training.calibration import calibrate_at_saturation
    from cosim.circuit_training.conditions_learning import CONDITIONS, TRIMS, calibrated_spec, noisy_read
    from cosim.circuit_training.noise_table import TARGET_POINTS
    from cosim.cosimulation.behavioural import load_or_extract
    from cosim.paths import conditions_learning_path
    from cosim.training.mnist import locate_if_any

    log = log or (lambda msg: None)
    if locate_if_any(mnist) is None:
        raise InputError("the study trains on MNIST: give --mnist DIR (or set MNIST_DIR)", "mnist")
    path = conditions_learning_path()
    if path is None:
        raise InputError("needs the committed conditions study docs/results/conditions_learning", "conditions")
    base = json.loads(path.read_text())
    design, w_max, ideal = base["designs"]["replica"]["values"], float(base["w_max"]), base["ideal_test_accuracy"]
    data, config, inputs = training_inputs(mnist, epochs)
    noisy_read(27.0)  # the committed read is there before any work

    def model_of(spec):
        return load_or_extract(spec, engine=engine)[0]

    def at_saturation(spec, record, calibration: str):
        """``spec`` (the conditions study's calibration, ``record``) calibrated at saturation as well."""
        return calibrate_at_saturation(spec, engine, *CALIBRATIONS[calibration], record)

    nominal_spec, nominal_record = calibrated_spec(engine, design, w_max, 27.0, "TT", TRIMS[0])
    nominal = model_of(nominal_spec)
    ablation = []
    for temp_C, corner in ABLATION_CONDITIONS:
        model = model_of(calibrated_spec(engine, design, w_max, temp_C, corner, ABLATION_TRIMS)[0])
        hybrids = {name: hybrid(model, nominal, rows, tables, where) for name, rows, tables, where in ABLATIONS}
        log(f"ablation at {temp_C:g} C, {corner}: {len(hybrids)} noiseless trainings side by side ...")
        for name, res in train_many(data, config, inputs, w_max, hybrids).items():
            ablation.append({"temp_C": temp_C, "corner": corner, "trims": ABLATION_TRIMS, "hybrid": name,
                             **{k: v for k, v in res.items() if k != "test_accuracy_per_epoch"}})
    runs, drift = [], []
    for temp_C, corner in conditions or CONDITIONS:
        for trims in TRIMS[:1] if (temp_C, corner) == CONDITIONS[0] else TRIMS[1:]:
            key = {"temp_C": temp_C, "corner": corner, "trims": trims}
            try:
                base_spec, base_record = calibrated_spec(engine, design, w_max, temp_C, corner, trims)
                specs = {c: at_saturation(base_spec, base_record, c) for c in CALIBRATIONS}
            except InputError as exc:  # a trim beyond its range (as in the conditions study), or no null
                runs += [{**key, "calibration": c, "refused": str(exc)} for c in CALIBRATIONS]
                log(f"{temp_C:g} C, {corner}, {trims}: refused ({exc})")
                continue
            facts = {**key, "as_calibrated": saturated_writes(model_of(base_spec))}
            for c in CALIBRATIONS:
                spec, record = specs[c]
                model = model_of(spec)
                facts[c] = saturated_writes(model)
                runs.append({**key, "calibration": c, "levels": list(record["label_levels"]["levels"]),
                             "y_saturated": list(record["label_levels"]["y_saturated"]),
                             "k_one": None if record["one"] is None else record["one"]["value"],
                             "k_one_dw_at_default_pct_fs": None if record["one"] is None
                             else record["one"]["dw_at_default_pct_fs"],
                             "write_gains": {k: float(dict(spec.feedback_overrides)[k])
                                             for k in ("k_write_bias", "k_steer")
                                             if k in dict(spec.feedback_overrides)},
                             "model": model})
            drift.append(facts)
    trained = [r for r in runs if "model" in r]
    log(f"{len(trained)} noiseless trainings side by side ...")
    quiet = train_many(data, config, inputs, w_max, {str(i): r["model"] for i, r in enumerate(trained)})
    rows = []
    for i, r in enumerate(trained):
        rows.append({**{k: v for k, v in r.items() if k != "model"}, "read_noise": False, **quiet[str(i)]})
        log(f"{r['temp_C']:g} C, {r['corner']}, {r['trims']}, {r['calibration']}: test "
            f"{100 * quiet[str(i)]['test_accuracy']:.2f} %")
    for k, r in enumerate(trained):
        res = train_many(data, config, inputs, w_max, {"run": r["model"]}, noisy_read(r["temp_C"]))["run"]
        rows.append({**{k2: v for k2, v in r.items() if k2 != "model"}, "read_noise": True, **res})
        log(f"[{k + 1}/{len(trained)}] {r['temp_C']:g} C, {r['corner']}, {r['trims']}, {r['calibration']}, through "
            f"the read noise: {100 * res['test_accuracy_noisy_read']:.2f} %")
    rows += [{**r, "read_noise": noisy} for r in runs if "refused" in r for noisy in (False, True)]
    for row in rows:
        seen = row.get("test_accuracy_noisy_read") if row["read_noise"] else row.get("test_accuracy")
        row["points_below_ideal"] = None if seen is None else 100 * (ideal - seen)
    sweep = []
    nominal_models = {"none": nominal, **{c: model_of(at_saturation(nominal_spec, nominal_record, c)[0])
                                          for c in CALIBRATIONS}}
    for v_source in V_SWEEP_V:
        noise = dataclasses.replace(noisy_read(27.0), v_source_V=v_source)
        for c, model in nominal_models.items():
            res = train_many(data, config, inputs, w_max, {"run": model}, noise)["run"]
            sweep.append({"v_source_V": v_source, "calibration": c, **res,
                          "points_below_ideal": 100 * (ideal - res["test_accuracy_noisy_read"])})
            log(f"27 C, TT, {c}, V_source {1e3 * v_source:g} mV: {100 * res['test_accuracy_noisy_read']:.2f} % "
                "through the read noise")
    reads = [read_side(dataclasses.replace(noisy_read(27.0), v_source_V=v), w_max)
             for v in (noisy_read(27.0).v_source_V, *V_SWEEP_V)]
    return {"ablation": ablation, "drift": drift, "rows": rows, "v_sweep": sweep, "reads": reads, "drift_z": DRIFT_Z,
            "saturated_z": SATURATED_Z,
            "conditions": [list(c) for c in (conditions or CONDITIONS)], "trims": list(TRIMS),
            "calibrations": list(CALIBRATIONS), "ideal_test_accuracy": ideal, "w_max": w_max,
            "target_points": TARGET_POINTS, "epochs": config.epochs, "n_train": data.n_train, "n_test": data.n_test,
            "design": design, "read_noise": base["read_noise"], "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.label_calibration --out docs/results/label_calibration "
                          "--mnist ../shared/data/mnist"}


def row_at(table: dict, temp_C: float, corner: str, trims: str, calibration: str, noisy: bool) -> dict:
    """This study's run at a condition (at 27 C, TT the one run serves every kind of trims)."""
    if (temp_C, corner) == tuple(table["conditions"][0]):
        trims = table["trims"][0]
    return next(r for r in table["rows"] if (r["temp_C"], r["corner"], r["trims"], r["calibration"], r["read_noise"])
                == (temp_C, corner, trims, calibration, noisy))


def _without_row(without: dict, temp_C: float, corner: str, trims: str, noisy: bool) -> dict:
    from cosim.circuit_training.conditions_learning import row_of

    return row_of(without, "replica", temp_C, corner, trims, noisy)


def _cell(table: dict, row: dict) -> str:
    if row.get("refused"):
        return "refused: " + row["refused"].split(": ", 1)[0] + " out of range"
    seen = row["test_accuracy_noisy_read"] if row["read_noise"] else row["test_accuracy"]
    text = f"{100 * seen:.2f} %"
    return f"**{text}**" if row_within(table, row) else text


def counts(table: dict, without: dict | None) -> dict:
    """Conditions within the target per (trims, noisy): {"without": the conditions study's (None without it), and
    one count per calibration}."""
    out = {}
    conds = [tuple(c) for c in table["conditions"]]
    for trims in table["trims"][1:]:
        for noisy in (False, True):
            out[(trims, noisy)] = {c: sum(row_within(table, row_at(table, t, k, trims, c, noisy)) for t, k in conds)
                                   for c in table["calibrations"]}
            out[(trims, noisy)]["without"] = None if without is None else sum(
                row_within(without, _without_row(without, t, k, trims, noisy)) for t, k in conds)
    return out


def _missed(table: dict, trims: str, calibration: str, noisy: bool) -> str:
    rows = [row_at(table, t, c, trims, calibration, noisy) for t, c in table["conditions"]]
    return ", ".join(f"{condition_label(r['temp_C'], r['corner'])} (" + ("refused" if r.get("refused") else
                                                                f"{r['points_below_ideal']:.2f} below") + ")"
                     for r in rows if not row_within(table, r)) or "none"


def _at_27C(table: dict, without: dict | None, v_source: float, calibration: str) -> dict | None:
    """The 27 C, TT run through the read at ``v_source`` with ``calibration`` ("none": the conditions study's own row
    at the committed read), or None where there is none."""
    if v_source != table["read_noise"]["v_source_V"]:
        return next(x for x in table["v_sweep"] if x["v_source_V"] == v_source and x["calibration"] == calibration)
    if calibration != "none":
        return row_at(table, 27.0, "TT", table["trims"][0], calibration, True)
    return None if without is None else _without_row(without, 27.0, "TT", table["trims"][0], True)


def noisiest_learned(table: dict, without: dict | None, calibration: str) -> dict | None:
    """Of the reads at 27 C, TT (table["reads"]), the noisiest through which ``calibration`` learns within the target
    points, or None."""
    hits = [r for r in table["reads"] if (run := _at_27C(table, without, r["v_source_V"], calibration)) is not None
            and 100 * (table["ideal_test_accuracy"] - run["test_accuracy_noisy_read"]) <= table["target_points"]]
    return max(hits, key=lambda r: r["sigma_z_at_zero_weights"]) if hits else None


def summary_line(table: dict | None, without: dict | None = None) -> str:
    """One sentence for the report."""
    if table is None:
        return "no committed label-calibration study (python -m cosim.circuit_training.label_calibration)"
    n, c = len(table["conditions"]), counts(table, without)
    offsets, both = table["trims"][1], table["trims"][2]

    def was(key):
        return "" if c[key]["without"] is None else f", without them {c[key]['without']}"

    return (f"Calibrated at saturation as well (docs/results/label_calibration: the label levels where a correctly "
            f"saturated output's write vanishes, train --label-cal; the replica \"1\" where a wrongly saturated "
            f"one's does, --one-cal), the 1 ns point learns within {table['target_points']:g} points through the "
            f"1 ns learning read noise at {c[(both, True)]['one and labels']} of {n} conditions with gains and "
            f"offsets calibrated there ({c[(both, True)]['labels']} with the labels alone{was((both, True))}; "
            f"missed: {_missed(table, both, 'one and labels', True)}), and without noise at "
            f"{c[(offsets, False)]['one and labels']} of {n} with the offsets ({c[(offsets, False)]['labels']} with "
            f"the labels alone{was((offsets, False))}).{_noise_words(table, without)}")


def _noise_words(table: dict, without: dict | None) -> str:
    """The noisiest read each learns through at 27 C, TT and the read side's bound there, as a sentence (or none)."""
    both, none = noisiest_learned(table, without, "one and labels"), noisiest_learned(table, without, "none")
    if both is None:
        return ""
    was = ("" if none is None else f" (without them sigma_z {none['sigma_z_at_zero_weights']:.3g}, "
           f"{1e12 * none['read_side_J']:.3g} pJ)")
    return (f" At 27 C, TT the loop calibrated so learns within {table['target_points']:g} points through read noise "
            f"up to sigma_z {both['sigma_z_at_zero_weights']:.3g} (V_source {1e3 * both['v_source_V']:g} mV), where "
            f"the read side's one-transistor bound is {1e12 * both['read_side_J']:.3g} pJ per node and sample{was}.")


def table_markdown(table: dict, without: dict | None = None) -> str:
    ideal = 100 * table["ideal_test_accuracy"]
    rn = table["read_noise"]
    z = table["drift_z"]
    cals = table["calibrations"]
    lines = ["# What the 1 ns point loses off 27 C, why, and the calibrations at saturation (issue 19)", "",
             f"The conditions study's replica design (docs/results/conditions_learning), {table['n_train']:,} / "
             f"{table['n_test']:,} images, {table['epochs']} epochs, 0.5 ns pulses, w_max {table['w_max']:.4g}; ideal "
             f"reference {ideal:.2f} % test. Bold: within {table['target_points']:g} points of it.", "",
             summary_line(table, without), "",
             "## Ablation: which part of the extracted behaviour costs the accuracy", "",
             "The condition's write tables (gains and offsets calibrated there, no calibration at saturation) with one "
             "part replaced by the 27 C, TT design's, trained without noise; clipped: the pulses the last epoch "
             "clipped at the weights' bounds.", "", "| condition | tables | test accuracy | clipped pulses, last "
             "epoch |", "|---|---|---|---|"]
    for a in table["ablation"]:
        lines.append(f"| {condition_label(a['temp_C'], a['corner'])} | {a['hybrid']} | {100 * a['test_accuracy']:.2f} % | "
                     f"{a['clipped_last_epoch']:,} |")
    lines += ["", "## The causes: saturated outputs keep being written", "",
              f"The writes with Y = -1 in % of full scale with the sign of dw: at z = -{z:g} (a correctly classified "
              f"output, saturated: the analytic write is about 0; below 0 it is pushed further out) and at z = "
              f"+{z:g} (a wrongly classified one: above 0 it is pushed further out); as the conditions study "
              "calibrated them, with the label levels, and with the \"1\" and the label levels. The neuron's y at the "
              "extraction's ends (z = -+30):", "",
              "| condition | trims | y at z = -30 / +30 | bias, correct side: as calibrated / labels / \"1\" and "
              "labels | x = 1 input, correct side | bias, wrong side |", "|---|---|---|---|---|---|"]
    for d in table["drift"]:
        a = d["as_calibrated"]

        def three(name):
            return " / ".join(f"{v[name]:+.3f}" for v in (a, *(d[c] for c in cals)))

        lines.append(f"| {condition_label(d['temp_C'], d['corner'])} | {d['trims']} | {a['y_min']:.4f} / {a['y_max']:.4f} | "
                     f"{three('bias_pct_fs')} | {three('input_x1_pct_fs')} | {three('wrong_side_bias_pct_fs')} |")
    lines += ["", "What each calibration solved (the label levels in units of Y; the replica's weight k_one, "
              "designed 0.9, and the wrong side's write with it as designed, % FS of dw):", "",
              "| condition | trims | label levels | k_one | wrong side's write at k_one 0.9 |", "|---|---|---|---|---|"]
    for r in table["rows"]:
        if r["calibration"] == cals[-1] and not r["read_noise"] and not r.get("refused"):
            lines.append(f"| {condition_label(r['temp_C'], r['corner'])} | {r['trims']} | {r['levels'][0]:.4f} / "
                         f"{r['levels'][1]:.4f} | {r['k_one']:.4f} | {r['k_one_dw_at_default_pct_fs']:+.2f} |")
    for noisy in (False, True):
        title = ("## Learning through the 1 ns learning read noise" if noisy else "## Learning without read noise")
        lines += ["", title, ""]
        if noisy:
            lines += [f"The read of {rn['source']} (V_source {1e3 * rn['v_source_V']:g} mV, e_n "
                      f"{1e9 * rn['front_end_e_n_V_per_rtHz']:.4g} nV/rtHz; the column's thermal noise at the "
                      "condition), the test images read once through it.", ""]
        head = ["condition"]
        for trims in table["trims"][1:]:
            head += [f"{trims.split(' at ')[0]}, without"] + [f"{trims.split(' at ')[0]}, {CALIBRATION_WORDS[c]}"
                                                              for c in cals]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for t, c in table["conditions"]:
            cells = []
            for trims in table["trims"][1:]:
                if without is None:
                    cells.append("-")
                else:
                    r = _without_row(without, t, c, trims, noisy)
                    cells.append("refused" if r.get("refused") else
                                 f"{100 * (r['test_accuracy_noisy_read'] if noisy else r['test_accuracy']):.2f} %")
                cells += [_cell(table, row_at(table, t, c, trims, cal, noisy)) for cal in cals]
            lines.append(f"| {condition_label(t, c)} | " + " | ".join(cells) + " |")
    reads = {r["v_source_V"]: r for r in table["reads"]}
    lines += ["", "## How much read noise each calibration learns through (27 C, TT)", "",
              "The same read at lower V_source (the test images read once through it), its sigma_z at zero weights, "
              "and the read side's least energy per node and sample at that noise (the front-end floor's "
              "one-transistor bound, current summation, no gating: the node budget's learning-noise term; "
              "docs/results/front_end_floor):", "",
              "| V_source | sigma_z at zero weights | read side pJ | " + " | ".join(
                  CALIBRATION_WORDS[c] for c in ("none", *cals)) + " |", "|---|---|---|" + "---|" * (1 + len(cals))]
    for v, r in sorted(reads.items(), reverse=True):
        cells = []
        for c in ("none", *cals):
            if v == table["read_noise"]["v_source_V"]:
                if c == "none":
                    w = None if without is None else _without_row(without, 27.0, "TT", table["trims"][0], True)
                    cells.append("-" if w is None else f"{100 * w['test_accuracy_noisy_read']:.2f} %")
                else:
                    cells.append(_cell(table, row_at(table, 27.0, "TT", table["trims"][0], c, True)))
            else:
                hit = next(x for x in table["v_sweep"] if x["v_source_V"] == v and x["calibration"] == c)
                cells.append(_cell(table, {**hit, "read_noise": True}))
        lines.append(f"| {1e3 * v:g} mV | {r['sigma_z_at_zero_weights']:.3g} | {1e12 * r['read_side_J']:.3g} | "
                     + " | ".join(cells) + " |")
    lines += ["", "What is left through the noise: each noisy run's weights read once through the noise, the same "
              "weights read without it (its best epoch's in brackets), and the noise the last epoch trained through "
              "(mean sigma_z over the samples and outputs, units of z):", "",
              "| condition | trims | calibration | read through the noise | read without it (best, epoch) | "
              "sigma_z, last epoch |", "|---|---|---|---|---|---|"]
    for r in table["rows"]:
        if r["read_noise"] and not r.get("refused"):
            per = r["test_accuracy_per_epoch"]
            best = int(np.argmax(per))
            lines.append(f"| {condition_label(r['temp_C'], r['corner'])} | {r['trims']} | {CALIBRATION_WORDS[r['calibration']]}"
                         f" | {_cell(table, r)} | {100 * r['test_accuracy']:.2f} % ({100 * per[best]:.2f} %, "
                         f"{best + 1}) | {r['sigma_z_last_epoch']:.3g} |")
    lines += ["", "Leaves out: " + "; ".join(table["leaves_out"]) + ".", "", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def table_csv(table: dict) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["temp_C", "corner", "trims", "calibration", "read_noise", "label_level_low", "label_level_high",
                     "k_one", "test_accuracy", "test_accuracy_noisy_read", "points_below_ideal", "clipped_last_epoch",
                     "refused"])
    for r in table["rows"]:
        def number(key: str, fmt: str) -> str:
            return "" if r.get(key) is None else format(r[key], fmt)

        levels = r.get("levels") or ["", ""]
        writer.writerow([r["temp_C"], r["corner"], r["trims"], r["calibration"], int(r["read_noise"]), *levels,
                         number("k_one", ".6f"), number("test_accuracy", ".4f"),
                         number("test_accuracy_noisy_read", ".4f"),
                         number("points_below_ideal", ".2f"), r.get("clipped_last_epoch", ""), r.get("refused", "")])
    return buf.getvalue()


def committed_without() -> dict | None:
    """The committed conditions study (the rows without this study's calibrations), or None."""
    import json

    from cosim.paths import conditions_learning_path

    path = conditions_learning_path()
    return None if path is None else json.loads(path.read_text())


def files(table: dict) -> dict:
    """The study's files: {name: text}."""
    from cosim.output.files import to_json

    without = committed_without()
    return {"label_calibration.json": to_json(table) + "\n", "label_calibration.md": table_markdown(table, without),
            "label_calibration.csv": table_csv(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "label_calibration.json, .md and .csv", label_calibration,
                             files)


if __name__ == "__main__":
    sys.exit(main())
