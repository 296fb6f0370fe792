"""The yield of the points the condition-trims study serves, each at its condition (issue 19's Monte-Carlo target).

The condition-trims study (docs/results/condition_trims) serves a point at each condition where one meets NRMSE 0.10
and the block's checks: its pick (the cheapest trimmed candidate that meets them, whatever its energy: at 45 and 60 C
it is over 5 pJ), or the point as chosen where that meets every target as it is (10 C and FF). It trains them but
runs no Monte-Carlo; before this study the point's only calibrated Monte-Carlo was the wire study's chosen 1 fF try
at 27 C, TT (97 %). The trims change what mismatch does: the swing trim steers a larger fraction of each cell's tail
per dw (k_steer 0.225 against 0.145 at 27 C, TT), and the committed 27 C runs lose yield as that fraction grows
(docs/blocks/opfree_feedback.md, the pre-amplifier section).

This study runs, for each served point, the calibrated Monte-Carlo the committed ones run (:data:`MC_SAMPLES` draws
at 1 x Pelgrom from seed :data:`MC_SEED`, 3 inputs, every instance calibrated by the block's own per-instance
calibration, the block's checks as the yield), at the point's condition (every netlist at its temperature and
corner) and with its values as powered up there (the study's committed values: the write gains, shared offsets and
"1" solved at the condition on nominal devices; each draw then solves its own trims on top, as every committed
calibrated Monte-Carlo does).

    python -m cosim.circuit_training.trim_yield --out docs/results/trim_yield [--conditions 27:TT,0:TT] [--workers N]

writes trim_yield.json, trim_yield.md and one results.csv per condition (trim_yield_<condition>.csv: every draw's
metrics). 13-28 minutes per condition here (2 cores); the sweep cache (``--cache``) lets a killed run resume, and
a rerun from the same cache and checkout reads its draws back.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from cosim.circuit_training.studies import MC_N_INPUTS, MC_SAMPLES, MC_SEED, block_checks, pj

LEAVES_OUT = (
    "the bench has no dw line, as in every committed Monte-Carlo (its settling is the bench's alone; the study's "
    "checks on the line are at nominal devices)",
    "the draws are transistor mismatch only (Pelgrom, 1 x); resistor mismatch is not modelled",
    "each draw solves the block's per-instance trims (offsets, and gain trims within their range) on the point's "
    "values as powered up at the condition; what the power-up solves at design level (k_write_bias, k_steer, the "
    "\"1\" k_one) stays the nominal chip's",
    "the trims' own circuits (the sensor, the resistor bank's switches, the DACs) are ideal, as in the "
    "condition-trims study",
    "the NRMSE, the energy and the learning are the condition-trims study's, at nominal devices",
)


def condition_tag(temp_C: float, corner: str) -> str:
    """A condition as a file-name part: 27_C_TT."""
    return f"{temp_C:g}_C_{corner}".replace("-", "m")


def served(row: dict) -> tuple[str, dict] | None:
    """What the condition-trims study serves at a condition: ("trimmed", its pick: the cheapest candidate that meets
    the NRMSE and the checks, whatever its energy) or ("as chosen", the point as chosen where it meets every target as
    it is), or None (nothing meets the NRMSE and the checks there)."""
    from cosim.circuit_training.condition_trims import picked

    if "refused" in row:
        return None
    pick = picked(row)
    if pick is not None:
        return "trimmed", pick
    if row["as_chosen"]["meets"]["all"]:
        return "as chosen", row["as_chosen"]
    return None


def parse_conditions(text: str | None, study: dict) -> list[tuple[float, str]]:
    """``--conditions`` (``T:CORNER`` comma-separated, e.g. ``27:TT,0:TT``; None: every condition the study serves),
    each one the study serves; InputError naming the parameter otherwise."""
    from circuits.errors import InputError
    from cosim.circuit_training.studies import condition_keys

    rows = {(float(r["temp_C"]), r["corner"]): r for r in study["conditions"]}
    servable = [key for key, r in rows.items() if served(r) is not None]
    if text is None:
        return servable
    chosen = condition_keys(text, rows, servable, "the condition-trims study")
    for t, c in chosen:
        if (t, c) not in servable:
            raise InputError(f"{t:g}:{c}: the condition-trims study serves no point there; allowed: "
                             + ", ".join(f"{tt:g}:{cc}" for tt, cc in servable), "conditions")
    return chosen


def mc_spec(values: dict, temp_C: float, corner: str, samples: int = MC_SAMPLES):
    """The calibrated Monte-Carlo of ``values`` at a condition, as a sweep spec (validated when its points are
    built)."""
    from cosim.sweep.spec import spec_from_mapping

    fixed = {"n_inputs": MC_N_INPUTS, "tb_calibrate": 1, **values, "temp_C": temp_C, "corner": corner}
    return spec_from_mapping({"block": "opfree_feedback", "fixed": fixed,
                              "montecarlo": {"samples": samples, "seed": MC_SEED, "yield": block_checks()}},
                             source="trim_yield")


def draw_misses(points: list[dict], yields) -> list[dict]:
    """Each draw that fails a yield spec or its simulation: its sample, seed and what it misses (the failing specs'
    metrics, or its status), from a sweep's results document's points; ``yields``: the run's YieldSpecs (the sweep
    judges the yield by the same ``ok``)."""
    out = []
    for p in points:
        if p["status"] != "ok":
            out.append({"sample": p["sample"], "seed": p["seed"], "misses": [p["status"]]})
            continue
        misses = [y.metric for y in yields if not y.ok(p["all_metrics"].get(y.metric))]
        if misses:
            out.append({"sample": p["sample"], "seed": p["seed"], "misses": misses,
                        "values": {m: p["all_metrics"].get(m) for m in misses}})
    return out


def montecarlo_at(values: dict, temp_C: float, corner: str, out_dir: Path, cache_dir: Path | None,
                  workers: int | None, samples: int) -> tuple[dict, str]:
    """The calibrated Monte-Carlo of ``values`` (as powered up at the condition) at the condition: ({"montecarlo",
    "misses", "spec", "summary", "units"}, its results.csv text)."""
    from cosim.sweep.analysis import csv_text, results_document, rows, selected_metrics, column_units
    from cosim.sweep.runner import run_sweep

    spec = mc_spec(values, temp_C, corner, samples)
    with run_sweep(spec, out_dir, workers=workers, cache_dir=cache_dir, write=False, plots=False) as run:
        metrics = selected_metrics(run)
        doc = results_document(run, metrics)
        csv = csv_text(rows(run, metrics), column_units(run, metrics))
    return {"montecarlo": doc["montecarlo"][0], "misses": draw_misses(doc["points"], spec.montecarlo.yields),
            "spec": doc["spec"], "summary": doc["summary"], "units": doc["units"]}, csv


def run_condition(row: dict, ideal: float, points: float, out_dir: Path, cache_dir: Path | None,
                  workers: int | None, samples: int, log) -> tuple[dict, str]:
    """One served point's calibrated Monte-Carlo at its condition: (its entry, its results.csv text); ``ideal``,
    ``points``: the ideal accuracy and the points within it the condition-trims study's trainings are held to."""
    from cosim.circuit_training.condition_trims import condition_label, learns

    kind, point = served(row)
    temp_C, corner = float(row["temp_C"]), row["corner"]
    log(f"{condition_label(temp_C, corner)}: {kind}, {samples} draws ...")
    mc, csv = montecarlo_at(point["values"], temp_C, corner, out_dir, cache_dir, workers, samples)
    trainings = point.get("trainings", [])
    entry = {"temp_C": temp_C, "corner": corner, "served": kind,
             "point": {k: point[k] for k in ("factor", "code", "bias_tail") if k in point},
             "values": point["values"], "k_steer": point["k_steer"], "node_J": point["node"]["total_J"],
             "meets": point["meets"],
             "nrmse_input_300": point["cosim"]["cosim_i_write_nrmse_input_300"],
             "seeds": [t["seed"] for t in trainings],
             "seeds_within": sum(learns(t, ideal, points) for t in trainings), **mc}
    log(f"{condition_label(temp_C, corner)}: yield {100 * entry['montecarlo']['yield']['overall']:.0f} %")
    return entry, csv


def trim_yield(conditions: str | None = None, cache_dir: Path | None = None, workers: int | None = None,
               samples: int = MC_SAMPLES, log=None) -> dict:
    """The table: each served point's calibrated Monte-Carlo at its condition (``conditions``: a subset, as
    :func:`parse_conditions`), with the committed 27 C, TT Monte-Carlo of the wire study's try beside them. Each
    run's results.csv text is in the table's "csv" (written apart by :func:`files`)."""
    import tempfile

    from circuits.errors import InputError
    from circuits.validate import check_int
    from cosim.circuit_training.node_levers import YIELD_TARGET
    from cosim.circuit_training.wire_neuron import MC_VARIANT
    from cosim.paths import condition_trims_path, feedback_mc_path

    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    if workers is not None:
        check_int("workers", workers, 1)
    check_int("samples", samples, 1)
    path = condition_trims_path()
    if path is None:
        raise InputError("needs the committed condition-trims study (python -m cosim.circuit_training."
                         "condition_trims)", "condition_trims")
    study = json.loads(path.read_text())
    keys = parse_conditions(conditions, study)
    rows = {(float(r["temp_C"]), r["corner"]): r for r in study["conditions"]}
    entries, csvs = [], {}
    with tempfile.TemporaryDirectory(prefix="trim_yield_") as tmp:
        base = Path(tmp)
        for temp_C, corner in keys:
            tag = condition_tag(temp_C, corner)
            entry, csv = run_condition(rows[(temp_C, corner)], study["ideal_test_accuracy"],
                                       study["target_points"], base / tag, cache_dir or base / "cache", workers,
                                       samples, log)
            entries.append(entry)
            csvs[tag] = csv
    not_run = [{"temp_C": t, "corner": c, "served": served(rows[(t, c)])[0]}
               for t, c in parse_conditions(None, study) if (t, c) not in keys]
    unserved = [{"temp_C": float(r["temp_C"]), "corner": r["corner"]} for r in study["conditions"]
                if served(r) is None]
    ref_path = feedback_mc_path("opfree_feedback", MC_VARIANT)
    reference = None if ref_path is None else json.loads(ref_path.read_text())
    return {"conditions": entries, "not_run": not_run, "unserved": unserved, "samples": samples,
            "mc_seed": MC_SEED, "n_inputs": MC_N_INPUTS, "yield_limits": block_checks(),
            "nrmse_target": study["nrmse_target"], "target_J": study["target_J"], "yield_target": YIELD_TARGET,
            "target_points": study["target_points"], "ideal_test_accuracy": study["ideal_test_accuracy"],
            "reference": None if reference is None else {"variant": MC_VARIANT,
                                                         "k_steer": reference["spec"]["fixed"]["k_steer"],
                                                         "montecarlo": reference["montecarlo"][0]},
            "leaves_out": list(LEAVES_OUT), "csv": csvs,
            "regenerate": "python -m cosim.circuit_training.trim_yield --out docs/results/trim_yield"
                          + ("" if conditions is None else f" --conditions {conditions}")}


def _served_words(entry: dict) -> str:
    p = entry["point"]
    if entry["served"] != "trimmed":
        return "as chosen"
    return (f"trimmed: followers x{p['factor']:g}, swing code {p['code'][0]:g} / {p['code'][1]:g}"
            + (f", bias tail x{p['bias_tail']:g}" if p.get("bias_tail", 1.0) != 1.0 else ""))


def misses_words(entry: dict) -> str:
    """Which checks the failing draws miss, counted: "3: inputs_max_error_pct_fs"."""
    counts: dict[str, int] = {}
    for d in entry["misses"]:
        for m in d["misses"]:
            counts[m] = counts.get(m, 0) + 1
    return ", ".join(f"{n}: {m}" for m, n in sorted(counts.items())) or "none"


def mc_cells(mc: dict) -> str:
    m = mc["metrics"]
    return (f"**{100 * mc['yield']['overall']:.0f} %** | {m['inputs_max_error_pct_fs']['p50']:.2f} / "
            f"{m['inputs_max_error_pct_fs']['max']:.2f} | {m['bias_max_error_pct_fs']['p50']:.2f} / "
            f"{m['bias_max_error_pct_fs']['max']:.2f} | {m['settling_1pct_fs_s']['max'] * 1e9:.2f} ns | "
            f"{m['calibration_trims_at_limit']['max']:g}")


def missed_targets(entry: dict, table: dict) -> list[str]:
    """Which of issue 19's targets the served point misses at its condition: "nrmse", "checks", "energy" (the
    condition-trims study's), "learning" (a trained seed not within the points, or none trained) and "yield"."""
    missed = [k for k in ("nrmse", "checks", "energy") if not entry["meets"][k]]
    if not entry["seeds"] or entry["seeds_within"] < len(entry["seeds"]):
        missed.append("learning")
    if entry["montecarlo"]["yield"]["overall"] < table["yield_target"]:
        missed.append("yield")
    return missed


def every_target(entry: dict, table: dict) -> bool:
    """The served point meets every target of issue 19 at its condition (:func:`missed_targets` none)."""
    return not missed_targets(entry, table)


def _by_steered_fraction(table: dict) -> str:
    """The runs' yields in the order of their steered fraction (k_steer), with the committed 27 C, TT run."""
    from cosim.circuit_training.condition_trims import condition_label

    runs = [(e["k_steer"], 100 * e["montecarlo"]["yield"]["overall"], condition_label(e["temp_C"], e["corner"]))
            for e in table["conditions"]]
    ref = table["reference"]
    if ref is not None:
        runs.append((ref["k_steer"], 100 * ref["montecarlo"]["yield"]["overall"], "27 C, TT, the wire study's try"))
    return ", ".join(f"{k:.3f}: {y:.0f} % ({label})" for k, y, label in sorted(runs))


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    from cosim.circuit_training.condition_trims import condition_label

    if table is None:
        return "no committed trim-yield study (python -m cosim.circuit_training.trim_yield)"
    parts = [f"{condition_label(e['temp_C'], e['corner'])} ({e['served']}) "
             f"{100 * e['montecarlo']['yield']['overall']:.0f} %" for e in table["conditions"]]
    met = [condition_label(e["temp_C"], e["corner"]) for e in table["conditions"] if every_target(e, table)]
    words = (f"Calibrated Monte-Carlo ({table['samples']} draws, 1 x Pelgrom) of the points the condition trims "
             f"serve, each at its condition (docs/results/trim_yield): {'; '.join(parts)}. Every target of issue 19 "
             f"(NRMSE, checks, {table['target_J'] * 1e12:g} pJ, each seed within {table['target_points']:g} points, "
             f"yield >= {100 * table['yield_target']:.0f} %) holds at {' / '.join(met) or 'none of them'}")
    if table["not_run"]:
        words += (" (not run: " + "; ".join(condition_label(e["temp_C"], e["corner"]) for e in table["not_run"])
                  + ")")
    return words


def table_markdown(table: dict) -> str:
    from cosim.circuit_training.condition_trims import condition_label

    lim = table["yield_limits"]
    lines = ["# The yield of the condition-trimmed points, each at its condition", "", summary_line(table) + ".", "",
             f"Each point the condition-trims study serves (its pick, or the point as chosen where that meets every "
             f"target as it is), at its condition: {table['samples']} draws of transistor mismatch (1 x Pelgrom, "
             f"seeds {table['mc_seed']}-{table['mc_seed'] + table['samples'] - 1}), {table['n_inputs']} inputs, "
             "every instance calibrated by the block's own per-instance calibration on the point's values as powered "
             f"up at the condition. Yield: every check met (bias and inputs' largest DC write error <= "
             f"{lim['bias_max_error_pct_fs']['max']:g} % FS, 1 % settling <= "
             f"{lim['settling_1pct_fs_s']['max'] * 1e9:g} ns); issue 19's target is "
             f"{100 * table['yield_target']:.0f} %. Node and learning: the condition-trims study's (nominal devices; "
             f"seeds within {table['target_points']:g} points of the ideal "
             f"{100 * table['ideal_test_accuracy']:.2f} % through the 40 mV read).", "",
             "| condition | served | k_steer | node (nominal) | seeds within | yield | inputs' largest error median / max "
             "(% FS) | bias write's (% FS) | 1 % settling, worst | trims at a limit, most | failing draws miss | issue "
             "19's targets |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in table["conditions"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | {_served_words(e)} | {e['k_steer']:.4f} | "
                     f"{pj(e['node_J'])} pJ | {e['seeds_within']} of {len(e['seeds'])} | "
                     f"{mc_cells(e['montecarlo'])} | {misses_words(e)} | "
                     f"{'**all**' if every_target(e, table) else 'misses ' + ', '.join(missed_targets(e, table))} |")
    ref = table["reference"]
    if ref is not None:
        lines.append(f"| 27 C, TT (committed: the wire study's chosen 1 fF try, the \"1\" as given) | as tuned | "
                     f"{ref['k_steer']:.4f} | - | - | {mc_cells(ref['montecarlo'])} | - | - |")
    for e in table["not_run"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | {e['served']} | not run | | | | | | | | | |")
    for e in table["unserved"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | nothing meets there | | | | | | | | | | |")
    lines += ["", f"By steered fraction (k_steer: yield): {_by_steered_fraction(table)}.", "",
              "Each condition's draws: trim_yield_<condition>.csv (one row per draw, every metric).", "",
              "Leaves out:"] + [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    from cosim.circuit_training.studies import files_with_draws

    return files_with_draws("trim_yield", table, table_markdown(table))


def main(argv=None) -> int:
    from cosim.circuit_training.studies import add_montecarlo_options, cache_option
    from cosim.output.files import study_main

    def arguments(parser):
        add_montecarlo_options(parser, "T:CORNER,... (e.g. 27:TT,0:TT); default every condition served")

    def compute(_mnist, log, args):
        return trim_yield(args.conditions, cache_dir=cache_option(args), workers=args.workers, log=log)

    return study_main(argv, "python -m cosim.circuit_training.trim_yield", __doc__.split("\n\n")[0],
                      "trim_yield.json, .md and the per-condition CSVs", None, compute, files, arguments)


if __name__ == "__main__":
    sys.exit(main())
