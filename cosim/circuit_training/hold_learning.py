"""The swing holds' learning over ten seeds, and which of the circuit's writes lowers it at the fast-NMOS corners
(issue 19).

The swing-hold study (docs/results/swing_hold) trains each hold at three seeds (they draw the read noise). At FF and
FS one seed in three learns under issue 19's line (3 points under the ideal), and the fast-NMOS corners learned lower
as chosen too. Three seeds cannot tell a corner that learns lower from one unlucky draw. This study trains each
committed hold again, with the circuit model the swing hold trained (the hold's code calibrated at its condition,
the label levels solved on it, extracted: condition_trims.labelled_model), at :data:`SEEDS` seeds (0-2 are the swing
hold's own), through the same 20 mV learning read at the temperature, classified through the 40 and 60 mV reads.

Where a hold's seeds do not all learn within the line, the study finds which of the model's tables does it: the
hold's model with one part of its tables taken from the reference hold's (:data:`REFERENCE`, 27 C, TT, whose seeds
all learn), trained at the same seeds. The parts (:data:`SWAPS`): the bias write; the input writes at Y = -1 and at
Y = +1; and the input writes at Y = -1 on ranges of z: the wrong side's tail (z > 3: an output that is on while its
label says off), its near and far parts (3 < z <= 9, z > 9: the power-up's one-cal nulls the replica "1"'s write
at z = +10), the active range (abs(z) <= 3) and the right side's tail (z < -3). The neuron's own y(z)
table is not a part: the training's writes are the tables' functions of z, and y(z) enters nothing it runs. The
tables are also compared directly (:func:`write_differences`).

    python -m cosim.circuit_training.hold_learning --out docs/results/hold_learning [--conditions 27:FF,...]
        [--seeds N] [--workers N] [--mnist DIR]

writes hold_learning.json and hold_learning.md. About 13 s a training here (two at a time with 2 workers), 20-40 s a
hold's calibration and extraction; about 37 minutes for the committed run (70 trainings of the holds, 160 of the
swaps at FF and FS). It needs
MNIST and the committed swing-hold study. ``--conditions`` runs those holds and keeps the other entries already in
``--out`` (each entry says when it was run and at which commit).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from cosim.circuit_training.condition_trims import condition_label
from cosim.circuit_training.studies import pct

#: Training seeds per hold (TrainConfig.seed: the read noise's draws); 0-2 are the swing hold's PICK_SEEDS.
SEEDS = 10
#: The hold whose tables the swaps take: every one of its seeds learns within the line.
REFERENCE = (27.0, "TT")
#: z beyond which an output is saturated (tanh(3 / 2) = 0.905): the ranges of the region swaps.
Z_TAIL = 3.0
#: z beyond which the replica "1" (nulled at z = +10 by the power-up's one-cal) leaves the wrong side's write of the
#: wrong sign at some conditions: the far part of the wrong side's tail.
Z_FAR = 9.0
#: The parts of the model a swap takes from the reference: {key: (table, Y index or None for both, z range, words)}.
#: The z range is "all", "high" (z > Z_TAIL: at Y = -1, an output on while labelled off), "near" (Z_TAIL < z <=
#: Z_FAR), "far" (z > Z_FAR), "active" (abs(z) <= Z_TAIL) or "low" (z < -Z_TAIL: at Y = -1, off and labelled off).
SWAPS = {
    "bias": ("bias", None, "all", "the bias write"),
    "inputs_y_minus": ("inputs", 0, "all", "the input writes at Y = -1"),
    "inputs_y_plus": ("inputs", 1, "all", "the input writes at Y = +1"),
    "inputs_y_minus_high": ("inputs", 0, "high", "the input writes at Y = -1, z > 3 (on while labelled off)"),
    "inputs_y_minus_near": ("inputs", 0, "near", "the input writes at Y = -1, 3 < z <= 9"),
    "inputs_y_minus_far": ("inputs", 0, "far", "the input writes at Y = -1, z > 9"),
    "inputs_y_minus_active": ("inputs", 0, "active", "the input writes at Y = -1, abs(z) <= 3"),
    "inputs_y_minus_low": ("inputs", 0, "low", "the input writes at Y = -1, z < -3 (off and labelled off)"),
}
#: Where the tables are compared directly: {name: (Y index, z range)}, over the extraction's whole z grid.
COMPARED = {"Y = -1, 3 < z <= 9": (0, "near"), "Y = -1, z > 9": (0, "far"), "Y = -1, abs(z) <= 3": (0, "active"),
            "Y = -1, z < -3": (0, "low"), "Y = +1, z > 3": (1, "high"), "Y = +1, abs(z) <= 3": (1, "active"),
            "Y = +1, z < -3": (1, "low")}
#: A training's keys kept in the JSON (its per-epoch accuracies are the swing hold's to keep, not this study's).
TRAINING_KEYS = ("seed", "test_accuracy", "best_test_accuracy", "test_accuracy_noisy_read", "sigma_z_last_epoch",
                 "inference")
LEAVES_OUT = (
    "the trainings are the swing hold's (the DC extraction at the condition, nominal devices, the 20 mV learning "
    "read at the temperature, the label levels solved on the hold): everything that study leaves out",
    "a swap is a diagnosis, not a circuit: it puts the reference hold's table where the hold's was, over a range of z, "
    "with a step at the range's edge",
    "seeds draw the read noise only (the network starts from zeros and the samples come in file order)",
)


def _range_mask(z: np.ndarray, span: str) -> np.ndarray:
    return {"all": np.ones(z.shape, bool), "high": z > Z_TAIL, "near": (z > Z_TAIL) & (z <= Z_FAR), "far": z > Z_FAR,
            "active": np.abs(z) <= Z_TAIL, "low": z < -Z_TAIL}[span]


def swapped(model, reference, key: str):
    """``model`` (a CircuitModel) with the part ``key`` of :data:`SWAPS` taken from ``reference`` (on the same z
    grid); ValueError where the grids differ."""
    import dataclasses

    if model.z.shape != reference.z.shape or not np.allclose(model.z, reference.z):
        raise ValueError("the models' z grids differ")
    table, y_index, span = SWAPS[key][:3]
    mask = _range_mask(model.z, span)
    rows = (0, 1) if y_index is None else (y_index,)
    if table == "bias":
        bias = model.i_bias_A.copy()
        for j in rows:
            bias[j, mask] = reference.i_bias_A[j, mask]
        return dataclasses.replace(model, i_bias_A=bias)
    coef, raw = model.coef_A.copy(), model.i_input_A.copy()
    for j in rows:
        coef[j, mask], raw[j, mask] = reference.coef_A[j, mask], reference.i_input_A[j, mask]
    return dataclasses.replace(model, coef_A=coef, i_input_A=raw)


def write_differences(model, reference) -> dict:
    """The hold's writes against the reference's over each z range of :data:`COMPARED`: the bias write's and the
    x = 1 input write's largest difference (% of the reference's full scale), the ratio of their summed magnitudes
    (the hold's / the reference's: above 1, the hold writes more there), and the x = 1 input write's mean in the sign
    of the dw the analytic write has there (% FS; below 0, the write pushes the output the wrong way), the hold's and
    the reference's."""
    fs, z = reference.full_scale_A, reference.z
    out = {}
    for name, (j, span) in COMPARED.items():
        mask = _range_mask(z, span)
        sign = np.sign(np.sum(reference.i_write_per_dw_A * reference.analytic_dw(z[mask], 2 * j - 1)))
        ours_x1, theirs_x1 = model.coef_A[j].sum(axis=1), reference.coef_A[j].sum(axis=1)  # c0 + c1 + c2
        row = {}
        for part, ours, theirs in (("bias", model.i_bias_A[j], reference.i_bias_A[j]),
                                   ("input_x1", ours_x1, theirs_x1)):
            row[f"{part}_max_diff_pct_fs"] = float(100 * np.max(np.abs(ours[mask] - theirs[mask])) / fs)
            row[f"{part}_ratio"] = float(np.sum(np.abs(ours[mask])) / np.sum(np.abs(theirs[mask])))
        row["input_x1_mean_pct_fs"] = float(100 * sign * np.mean(ours_x1[mask]) / fs)
        row["reference_input_x1_mean_pct_fs"] = float(100 * sign * np.mean(theirs_x1[mask]) / fs)
        out[name] = row
    return out


def _lean(training: dict) -> dict:
    return {k: training[k] for k in TRAINING_KEYS}


_WORKER: dict = {}


def _worker_start(mnist) -> None:
    from cosim.circuit_training.label_calibration import training_inputs

    _WORKER["training"] = training_inputs(mnist, None)


def _train_one(task: tuple) -> dict:
    """One training in a worker (:func:`_worker_start` loaded MNIST): (model, seed, learning read, inference
    reads, w_max)."""
    import dataclasses

    from cosim.circuit_training.learning_read import trained

    model, seed, noise, inference, w_max = task
    data, config, inputs = _WORKER["training"]
    return _lean(trained(model, data, inputs, dataclasses.replace(config, seed=seed), noise, w_max, inference))


class Trainer:
    """The study's trainings, ``workers`` at a time (each worker loads MNIST once; one at a time in this process
    where ``workers`` is 1)."""

    def __init__(self, mnist, workers: int):
        self.mnist, self.workers, self.pool = mnist, workers, None

    def __enter__(self):
        if self.workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_worker_start, initargs=(self.mnist,))
        else:
            _worker_start(self.mnist)
        return self

    def __exit__(self, *exc):
        if self.pool is not None:
            self.pool.shutdown()
        return False

    def seeds(self, model, reads: tuple, w_max: float, seeds: tuple[int, ...]) -> list[dict]:
        """``model`` trained at ``seeds`` through ``reads`` (condition_trims.reads_at's first item)."""
        tasks = [(model, seed, reads[0], reads[1], w_max) for seed in seeds]
        return list(self.pool.map(_train_one, tasks)) if self.pool is not None else [_train_one(t) for t in tasks]


def _accuracies(trainings: list[dict], key: str) -> list[float]:
    return [t["inference"][key]["accuracy"] for t in trainings]


def spread(trainings: list[dict], key: str, ideal: float, points: float) -> dict:
    """Seeds' accuracies through the read ``key``: within the line (count), min, mean, max, and the worst seed."""
    from cosim.circuit_training.learning_read import within

    accs = _accuracies(trainings, key)
    worst = int(np.argmin(accs))
    return {"within": sum(within(a, ideal, points) for a in accs), "seeds": len(accs), "min": min(accs),
            "mean": float(np.mean(accs)), "max": max(accs), "worst_seed": trainings[worst]["seed"]}


def hold_model(engine, start, entry: dict, log):
    """A committed swing-hold entry's hold as the swing hold trained it: (the hold's code, the values its calibration
    gives again, its labelled, extracted CircuitModel)."""
    from cosim.circuit_training.condition_trims import labelled_model
    from cosim.circuit_training.swing_hold import hold_spec

    h = entry["tried"][entry["hold"]]
    temp_C, corner = float(entry["temp_C"]), entry["corner"]
    log(f"  followers x{h['factor']:g}, r_load_dw x{h['r_load_code']:g}: calibrated at "
        f"{condition_label(temp_C, corner)}, label levels solved, extracted ...")
    values, spec = hold_spec(engine, start, h, temp_C, corner)
    return h, values, labelled_model(engine, spec)


def held_entries(swing: dict) -> dict:
    """{(temp_C, corner): entry} of the swing-hold table's conditions that hold."""
    return {(float(e["temp_C"]), e["corner"]): e for e in swing["conditions"] if e.get("hold") is not None}


def parse_conditions(text: str | None, held: dict) -> list[tuple[float, str]]:
    """``--conditions`` (``T:CORNER`` comma-separated; None: every held condition); InputError naming the parameter
    and the held conditions otherwise."""
    from cosim.circuit_training.studies import condition_keys

    known = list(held)
    return known if text is None else condition_keys(text, known, known, "the swing-hold study's holds")


def hold_learning(engine, mnist=None, conditions: str | None = None, seeds: int | None = None,
                  kept: dict | None = None, workers: int | None = None, log=None) -> dict:
    """The table: each held condition of ``conditions`` trained at ``seeds`` seeds (``workers`` trainings at a time;
    default the cores), swapped where a seed misses, with ``kept`` (an earlier table's) entries of the other
    conditions."""
    import datetime
    import os

    from circuits.validate import check_int
    from cosim.circuit_training.condition_trims import LEARNING_V_SOURCE_V, point_start, reads_at
    from cosim.circuit_training.learning_read import v_key
    from cosim.circuit_training.node_budget import committed_study
    from cosim.paths import git_commit, swing_hold_path

    log = log or (lambda m: None)
    n_seeds = SEEDS if seeds is None else check_int("seeds", seeds, 3, 100)
    workers = (os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1)
    swing = committed_study(swing_hold_path, "swing-hold study")
    held = held_entries(swing)
    keys = parse_conditions(conditions, held)
    if REFERENCE not in held:
        from circuits.errors import InputError

        raise InputError(f"the swing-hold study has no hold at {condition_label(*REFERENCE)}", "swing_hold")
    ideal, points = float(swing["ideal_test_accuracy"]), float(swing["target_points"])
    learn_key, first_key = v_key(LEARNING_V_SOURCE_V), v_key(swing["inference_v_sources_V"][0])
    start = point_start(engine, mnist, log)
    seed_list = tuple(range(n_seeds))
    stamp = {"run_on": datetime.date.today().isoformat(), "commit": git_commit()}
    if kept is not None and kept.get("seeds") != n_seeds:
        log(f"  the entries in --out were trained at {kept.get('seeds')} seeds, not {n_seeds}: not kept")
        kept = None
    entries = {(e["temp_C"], e["corner"]): e for e in (kept or {}).get("conditions", [])}
    reference = None
    with Trainer(mnist, workers) as trainer:
        for i, key in enumerate(keys, 1):
            log(f"[{i}/{len(keys)}] {condition_label(*key)}")
            h, values, model = hold_model(engine, start, held[key], log)
            if key == REFERENCE:
                reference = model
            reads = reads_at(key[0], start.w_max)[0]
            log(f"  trained through {learn_key} at seeds 0-{n_seeds - 1} ...")
            entry = {"temp_C": key[0], "corner": key[1], **stamp, "factor": h["factor"],
                     "r_load_code": h["r_load_code"], "k_steer_committed": float(h["k_steer"]),
                     "k_steer": float(values["k_steer"]), "trainings": trainer.seeds(model, reads, start.w_max,
                                                                                     seed_list)}
            learned = spread(entry["trainings"], first_key, ideal, points)
            log(f"  {learned['within']} of {learned['seeds']} seeds within through {first_key}")
            if learned["within"] < learned["seeds"] and key != REFERENCE:
                if reference is None:
                    log(f"  the reference hold ({condition_label(*REFERENCE)}), for the swaps:")
                    reference = hold_model(engine, start, held[REFERENCE], log)[2]
                entry["write_differences"] = write_differences(model, reference)
                entry["swaps"] = {}
                for part, (_, _, _, words) in SWAPS.items():
                    log(f"  {words} from {condition_label(*REFERENCE)}: trained at the same seeds ...")
                    entry["swaps"][part] = trainer.seeds(swapped(model, reference, part), reads, start.w_max,
                                                         seed_list)
            entries[key] = entry
    order = list(held)
    return {"conditions": [entries[k] for k in order if k in entries],
            "not_run": [{"temp_C": t, "corner": c} for t, c in order if (t, c) not in entries],
            "seeds": n_seeds, "reference": {"temp_C": REFERENCE[0], "corner": REFERENCE[1]}, "z_tail": Z_TAIL,
            "z_far": Z_FAR,
            "swaps": {k: v[3] for k, v in SWAPS.items()}, "ideal_test_accuracy": ideal, "target_points": points,
            "inference_v_sources_V": swing["inference_v_sources_V"], "learning_v_source_V": LEARNING_V_SOURCE_V,
            "epochs": swing["epochs"], "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.hold_learning --out docs/results/hold_learning --mnist "
                          "../shared/data/mnist [--conditions T:CORNER,...]"}


def _first_key(table: dict) -> str:
    from cosim.circuit_training.learning_read import v_key

    return v_key(table["inference_v_sources_V"][0])


def _spread_cells(table: dict, trainings: list[dict], key: str) -> str:
    s = spread(trainings, key, table["ideal_test_accuracy"], table["target_points"])
    cell = f"{s['within']} of {s['seeds']}"
    return (f"{'**' + cell + '**' if s['within'] == s['seeds'] else cell} | {pct(s['min'])} (seed {s['worst_seed']}) "
            f"/ {pct(s['mean'])} / {pct(s['max'])}")


def _in_order(found: dict, order: dict) -> list[tuple]:
    """``found``'s items in ``order``'s key order (the JSON keeps its keys sorted)."""
    return [(k, found[k]) for k in order if k in found]


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed hold-learning study (python -m cosim.circuit_training.hold_learning)"
    key = _first_key(table)
    parts = []
    for e in table["conditions"]:
        s = spread(e["trainings"], key, table["ideal_test_accuracy"], table["target_points"])
        parts.append(f"{condition_label(e['temp_C'], e['corner'])} {s['within']} of {s['seeds']} (mean "
                     f"{pct(s['mean'])}, min {pct(s['min'])})")
    words = (f"The swing holds over {table['seeds']} seeds (docs/results/hold_learning; within "
             f"{table['target_points']:g} points of the ideal {pct(table['ideal_test_accuracy'])} through {key}): "
             + "; ".join(parts))
    fixes = {}  # {hold: the swaps that give every seed back}
    for e in table["conditions"]:
        for part, runs in _in_order(e.get("swaps", {}), SWAPS):
            s = spread(runs, key, table["ideal_test_accuracy"], table["target_points"])
            if s["within"] == s["seeds"]:
                fixes.setdefault(condition_label(e["temp_C"], e["corner"]), []).append(table["swaps"][part])
    if any(e.get("swaps") for e in table["conditions"]):
        ref = condition_label(table["reference"]["temp_C"], table["reference"]["corner"])
        words += (f". With one table from the {ref} hold, every seed learns within at "
                  + ("; ".join(f"{label} for {', '.join(p)}" for label, p in fixes.items()) or "none of them"))
    return words


def table_markdown(table: dict) -> str:
    from cosim.circuit_training.learning_read import v_key

    key, key2 = _first_key(table), v_key(table["inference_v_sources_V"][-1])
    ref = condition_label(table["reference"]["temp_C"], table["reference"]["corner"])
    lines = [f"# The swing holds' learning over {table['seeds']} seeds, and the writes that lower it", "",
             summary_line(table) + ".", "",
             f"Each committed swing hold (docs/results/swing_hold) is calibrated at its condition again, its label "
             f"levels solved and extracted, as the swing hold trained it, and trained ({table['epochs']} epochs through "
             f"the {1e3 * table['learning_v_source_V']:g} mV learning read at the temperature) at seeds 0-"
             f"{table['seeds'] - 1} (the read noise's draws; 0-2 are the swing hold's). Within: at or above "
             f"{pct(table['ideal_test_accuracy'] - table['target_points'] / 100)} ({table['target_points']:g} points "
             f"under the ideal {pct(table['ideal_test_accuracy'])}).", "",
             "## Every hold", "",
             f"| condition | hold: followers, r_load_dw | k_steer (swing hold's) | seeds within through {key} | "
             f"min (worst seed) / mean / max | seeds within through {key2} | min / mean / max |",
             "|---|---|---|---|---|---|---|"]
    for e in table["conditions"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | x{e['factor']:g}, x{e['r_load_code']:g} | "
                     f"{e['k_steer']:.4f} ({e['k_steer_committed']:.4f}) | "
                     f"{_spread_cells(table, e['trainings'], key)} | {_spread_cells(table, e['trainings'], key2)} |")
    for e in table["not_run"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | not run |" + " |" * 5)
    swapped_entries = [e for e in table["conditions"] if e.get("swaps")]
    if swapped_entries:
        lines += ["", f"## Which table: the hold's model with one part from the {ref} hold's", "",
                  f"Where a hold's seeds do not all learn within, the same seeds are trained with one part of its "
                  f"model's tables taken from the {ref} hold's. Bold: every seed within.", "",
                  f"| condition | part from {ref} | seeds within through {key} | min (worst seed) / mean / max | "
                  "mean against the hold's own |", "|---|---|---|---|---|"]
        for e in swapped_entries:
            label = condition_label(e["temp_C"], e["corner"])
            own = float(np.mean(_accuracies(e["trainings"], key)))
            lines.append(f"| {label} | none (the hold as it is) | {_spread_cells(table, e['trainings'], key)} | |")
            for part, runs in _in_order(e["swaps"], SWAPS):
                delta = 100 * (float(np.mean(_accuracies(runs, key))) - own)
                lines.append(f"| {label} | {table['swaps'][part]} | {_spread_cells(table, runs, key)} | "
                             f"{delta:+.2f} points |")
        lines += ["", f"## The tables against the {ref} hold's", "",
                  "The bias write and the input write at x = 1 over each range of z (the extraction's grid, to z = "
                  f"+-30): the largest difference (% of the {ref} hold's full scale), the ratio of the summed "
                  f"magnitudes (the hold's / {ref}'s), and the input write's mean in the sign the analytic write has "
                  "there (% FS: below 0, it pushes the output the wrong way).", "",
                  "| condition | range | bias: largest difference, ratio | input at x = 1: largest difference, "
                  f"ratio | input at x = 1: mean, the hold's ({ref}'s) |", "|---|---|---|---|---|"]
        for e in swapped_entries:
            for name, d in _in_order(e["write_differences"], COMPARED):
                lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | {name} | "
                             f"{d['bias_max_diff_pct_fs']:.2f} % FS, {d['bias_ratio']:.3f} | "
                             f"{d['input_x1_max_diff_pct_fs']:.2f} % FS, {d['input_x1_ratio']:.3f} | "
                             f"{d['input_x1_mean_pct_fs']:+.3f} % FS ({d['reference_input_x1_mean_pct_fs']:+.3f}) |")
    lines += ["", "Run: " + "; ".join(f"{condition_label(e['temp_C'], e['corner'])} on {e['run_on']} at "
                                      f"{e['commit'] or 'no git checkout'}" for e in table["conditions"]) + ".", "",
              "Leaves out:"] + [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    return {"hold_learning.json": json.dumps(table, indent=1, sort_keys=True) + "\n",
            "hold_learning.md": table_markdown(table)}


def kept_table(out_dir: Path) -> dict | None:
    """An earlier run's table in ``out_dir``, whose other conditions a run keeps; None if none."""
    path = Path(out_dir) / "hold_learning.json"
    return json.loads(path.read_text()) if path.is_file() else None


def main(argv=None) -> int:
    from cosim.circuit_training.studies import MNIST_HELP
    from cosim.engines import SharedEngine
    from cosim.output.files import study_main

    def arguments(parser):
        parser.add_argument("--conditions", help="T:CORNER,... of the swing hold's holds (e.g. 27:FF,27:FS); default "
                                                 "every hold; the other entries already in --out are kept")
        parser.add_argument("--seeds", type=int, help=f"training seeds per hold, 3..100 (default {SEEDS})")
        parser.add_argument("--workers", type=int, help="trainings at a time, in worker processes (default: the "
                                                        "number of cores)")

    def compute(mnist, log, args):
        with SharedEngine() as engine:  # hold_learning refuses bad --conditions / --seeds / --workers before it simulates
            return hold_learning(engine, mnist, args.conditions, args.seeds, kept_table(Path(args.out)),
                                 workers=args.workers, log=log)

    return study_main(argv, "python -m cosim.circuit_training.hold_learning", __doc__.split("\n\n")[0],
                      "hold_learning.json and .md", MNIST_HELP, compute, files, arguments)


if __name__ == "__main__":
    sys.exit(main())
