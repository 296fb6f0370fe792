"""The swing hold: the dw cell's loads trimmed at each condition to hold the steered fraction the yield needs
(issue 19).

The condition-trims study (docs/results/condition_trims) picks each condition's trims for energy; the trim-yield
study (docs/results/trim_yield) then finds that none of its served points reaches 90 % calibrated yield, and that the
yield follows k_steer, the fraction of a steering cell's tail a full-scale dw steers: cold raises it (the Gilbert
cells' gain rises with the mobility), the energy-minimising swing trim raised it further. The committed calibrated
Monte-Carlo runs put the 90 % crossing between 0.154 (90 % at 0 C) and 0.173 (84 % at FF): every run at or below
0.154 gave 90 % or more, every run at or above 0.173 less. This study trims the other way: at each condition the
swing trim's bank of the dw cell's load resistors (:data:`R_LOAD_CODES`, scales on r_load_dw; the pre-amplifier's
tail as it is) is set to the largest code whose calibrated k_steer is at most :data:`K_STEER_BOUND`, so the gain
calibration steers no more of each tail than the yield-tested fraction, and what that costs in energy is measured.

At each condition, for the dw line followers of :data:`SEARCH_FACTORS` (condition_trims'; cheapest first):

1. the start code is predicted from k_steer at code 1 (the condition-trims study's committed candidate, or the point
   as chosen; k_steer goes nearly as r_load_dw: 0.315 at x1, 0.154 at x0.5 at 0 C): the code above the largest
   whose prediction is within the bound, so that the largest within it is found by stepping down;
2. each code from there down is calibrated at the condition (condition_trims.calibrated_at: as the chip powers up);
   a code whose k_steer is over the bound is passed; one whose gain calibration clamps a write stage ends the
   followers factor;
3. the first code within the bound is measured there (condition_trims.measured_at: bench alone and on the line,
   power, the co-simulated NRMSE at 1 ns; the node at the 20 mV learning read). If it misses only the NRMSE or the
   checks, the next code down is measured (smaller loads: a faster dw node), at most :data:`MAX_MEASURED` per
   factor; if it misses the energy, lower codes and more followers would cost more, so the search ends;
4. the first that meets every target of the condition-trims study (NRMSE 0.10, the block's checks on the line,
   5 pJ) is the hold. It is trained there (the label levels solved on it, 200 epochs through the 20 mV read at the
   temperature, seeds :data:`PICK_SEEDS`) and run through the calibrated Monte-Carlo (trim_yield's recipe: 100
   draws at 1 x Pelgrom, 3 inputs, each instance calibrated, the block's checks as the yield) at its condition.

Code 1 at the chosen followers is the point as chosen: its measurement is the condition-trims study's (not
re-simulated).

    python -m cosim.circuit_training.swing_hold --out docs/results/swing_hold [--conditions 0:TT,...] [--mnist DIR]
        [--workers N] [--cache DIR]

writes swing_hold.json, swing_hold.md and one CSV of the Monte-Carlo's draws per condition held. 13-16 minutes per
condition held here (2 cores), most of it the Monte-Carlo; a few where nothing holds. ``--conditions`` runs those; the entries of the
other conditions already in ``--out``'s swing_hold.json are kept (each entry says when it was run and at which
commit), so the study can be completed a few conditions at a time.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from cosim.circuit_training.condition_trims import PICK_SEEDS, SEARCH_FACTORS, condition_label
from cosim.circuit_training.studies import pct, pj

#: The steered fraction the hold keeps to: the largest k_steer of a committed calibrated Monte-Carlo that gave 90 %
#: (0.154 at 0 C; 0.145 gave 97 % at 27 C, 0.151 gave 95 % at 10 C, 0.173 gave 84 % at FF), rounded up.
K_STEER_BOUND = 0.155
#: The swing trim's bank: r_load_dw as scales on the try's (the pre-amplifier's tail as it is), largest first;
#: 0.05 steps from 1.4 (condition_trims' largest) down to 0.4.
R_LOAD_CODES = tuple(round(1.4 - 0.05 * i, 2) for i in range(21))
#: Codes measured (co-simulated) per followers factor at most, stepping down while the NRMSE or the checks miss.
MAX_MEASURED = 4
LEAVES_OUT = (
    "the bound is read off the committed Monte-Carlo runs (yield against k_steer), not searched by Monte-Carlo: each "
    "hold's own Monte-Carlo is the check",
    "the NRMSE is against the golden stream's analytic writes; off 27 C, TT the neuron's own transfer (not trimmed "
    "there) is in it, as the loop would see it (as in the condition-trims study)",
    "the Monte-Carlo bench has no dw line (its settling is the bench's alone; the checks on the line are at nominal "
    "devices); the draws are transistor mismatch only (Pelgrom, 1 x), resistor mismatch not modelled",
    "the trims' own circuits (the sensor, the resistor bank's switches) are ideal: their codes are exact scales",
    "everything the condition-trims and wire-and-neuron studies leave out (the dw line's wire an assumption, the "
    "ideal virtual ground at gain 32, the read side the front-end floor's one-transistor bound, the trainings' DC "
    "extraction)",
)


def held(values: dict, r_scale: float) -> dict:
    """``values`` with the swing trim's code ``r_scale`` on the dw cell's loads (condition_trims.swung with the
    pre-amplifier's tail x1)."""
    from cosim.circuit_training.condition_trims import swung

    return swung(values, (r_scale, 1.0))


def k_at_code_one(row: dict, factor: float, chosen_factor: float) -> float | None:
    """k_steer at code 1 with followers ``factor`` at a condition, from the condition-trims study's committed row:
    the point as chosen, or the search's candidate (code 1 / 1, bias tail x1); None where it has none."""
    if factor == chosen_factor:
        return float(row["as_chosen"]["k_steer"])
    for c in row.get("candidates", []):
        if c["factor"] == factor and list(c["code"]) == [1.0, 1.0] and c["bias_tail"] == 1.0:
            return float(c["k_steer"])
    return None


def start_code(k_one: float, bound: float = K_STEER_BOUND) -> float:
    """The first code to calibrate: the one above the largest code whose prediction (k_steer ~ k_one x code) is
    within ``bound`` (the largest code itself where that is the bank's largest)."""
    within = [i for i, c in enumerate(R_LOAD_CODES) if k_one * c <= bound]
    if not within:
        return R_LOAD_CODES[-1]
    return R_LOAD_CODES[max(within[0] - 1, 0)]


def parse_conditions(text: str | None) -> list[tuple[float, str]]:
    """``--conditions`` (``T:CORNER`` comma-separated; None: every condition of conditions_learning.CONDITIONS);
    InputError naming the parameter otherwise."""
    from cosim.circuit_training.conditions_learning import CONDITIONS
    from cosim.circuit_training.studies import condition_keys

    known = [(float(t), c) for t, c in CONDITIONS]
    return known if text is None else condition_keys(text, known, known, "the study")


def search(engine, start, row: dict, side_J: float, log) -> tuple[list[dict], int | None, object]:
    """The hold's search at one condition (the module's steps 1-4): (every code tried, in order; the index of the
    hold or None; the hold's ExtractionSpec, or None where it is the as-chosen row's)."""
    from circuits.errors import InputError, ParameterError
    from cosim.circuit_training.condition_trims import calibrated_at, measured_at, meets_all
    from cosim.circuit_training.node_budget import TARGET_J

    temp_C, corner = float(row["temp_C"]), row["corner"]
    chosen_factor = float(start.pick["factor"])
    tried: list[dict] = []
    for factor in SEARCH_FACTORS:
        k_one, code_one = k_at_code_one(row, factor, chosen_factor), None
        if k_one is None:
            log(f"  followers x{factor:g}: code 1 calibrated for the prediction ...")
            code_one = calibrated_at(engine, held(start.tries[factor], 1.0), start.w_max, temp_C, corner)
            k_one = float(code_one[0]["k_steer"])
        first = start_code(k_one)
        measured, ended = 0, None
        for code in R_LOAD_CODES[R_LOAD_CODES.index(first):]:
            entry = {"factor": factor, "r_load_code": code, "k_one": k_one}
            spec = None
            if factor == chosen_factor and code == 1.0:
                a = row["as_chosen"]
                entry.update({"as_chosen": True, "values": a["values"], "gains_clamped": a["gains_clamped"],
                              "k_steer": float(a["k_steer"])})
            else:
                log(f"  followers x{factor:g}, r_load_dw x{code:g}: calibrated at {condition_label(temp_C, corner)}"
                    " ...")
                try:
                    # code 1 is calibrated once: the prediction's calibration where it was made
                    values, clamped, spec = (code_one if code == 1.0 and code_one is not None else
                                             calibrated_at(engine, held(start.tries[factor], code), start.w_max,
                                                           temp_C, corner))
                except (InputError, ParameterError) as exc:
                    entry.update({"refused": str(exc)})
                    tried.append(entry)
                    ended = "refused"
                    break
                entry.update({"values": values, "gains_clamped": clamped, "k_steer": float(values["k_steer"])})
            tried.append(entry)
            if entry["gains_clamped"]:
                ended = "clamped"
                break
            if entry["k_steer"] > K_STEER_BOUND:
                continue
            if entry.get("as_chosen"):
                m = row["as_chosen"]
            else:
                log(f"  k_steer {entry['k_steer']:.4f}: measured (co-simulated) ...")
                m = measured_at(engine, start.bench, entry["values"], start.line_F, temp_C, corner, side_J,
                                start.neuron_A)
            entry.update({"measured": True, "meets": meets_all(m, TARGET_J),
                          **{k: m[k] for k in ("bench", "bench_node_line", "power", "cosim", "node", "node_feedback_J")}})
            c = m["cosim"]
            log(f"  NRMSE {c['cosim_i_write_nrmse_input_300']:.4f} / {c['cosim_i_write_nrmse_input_400']:.4f}, node "
                f"{pj(m['node']['total_J'])} pJ, meets {entry['meets']}")
            if entry["meets"]["all"]:
                return tried, len(tried) - 1, spec
            measured += 1
            if not entry["meets"]["energy"]:
                ended = "energy"
                break
            if measured >= MAX_MEASURED:
                ended = "measured"
                break
        if ended == "energy":
            break
    return tried, None, None


def hold_spec(engine, start, code: dict, temp_C: float, corner: str):
    """(The values, the ExtractionSpec) a code tried (an entry of "tried") is trained with: the code calibrated at the
    condition as the search calibrates it; the as-chosen row's values calibrated there (the search has no spec of its
    own for it)."""
    from cosim.circuit_training.condition_trims import calibrated_at

    values = code["values"] if code.get("as_chosen") else held(start.tries[code["factor"]], code["r_load_code"])
    values, _, spec = calibrated_at(engine, values, start.w_max, temp_C, corner)
    return values, spec


def hold_at(engine, start, row: dict, training, out_dir: Path, cache_dir: Path | None, workers: int | None,
            samples: int, log) -> tuple[dict, str | None]:
    """One condition's entry: the search, and the hold's trainings and Monte-Carlo (its results.csv text, or None
    where nothing holds)."""
    from cosim.circuit_training.condition_trims import reads_at, trained_there
    from cosim.circuit_training.trim_yield import montecarlo_at

    temp_C, corner = float(row["temp_C"]), row["corner"]
    out = {"temp_C": temp_C, "corner": corner, "k_chosen": float(row["as_chosen"]["k_steer"]),
           "node_chosen_J": float(row["as_chosen"]["node"]["total_J"])}
    reads, side = reads_at(temp_C, start.w_max)
    out["read_side"] = side
    tried, hold, spec = search(engine, start, row, side["read_side_J"], log)
    out.update({"tried": tried, "hold": hold})
    if hold is None:
        log(f"  {condition_label(temp_C, corner)}: no code holds")
        return out, None
    h = tried[hold]
    if spec is None:  # the as-chosen row: its ExtractionSpec for the training
        spec = hold_spec(engine, start, h, temp_C, corner)[1]
    log(f"  hold: followers x{h['factor']:g}, r_load_dw x{h['r_load_code']:g}; trained there ...")
    h["trainings"] = trained_there(engine, spec, training, reads, start.w_max, log, PICK_SEEDS)
    log(f"  the calibrated Monte-Carlo ({samples} draws) ...")
    mc, csv = montecarlo_at(h["values"], temp_C, corner, out_dir, cache_dir, workers, samples)
    out.update(mc)
    log(f"  {condition_label(temp_C, corner)}: yield {100 * mc['montecarlo']['yield']['overall']:.0f} %")
    return out, csv


def swing_hold(engine, mnist=None, conditions: str | None = None, kept: dict | None = None,
               cache_dir: Path | None = None, workers: int | None = None, samples: int | None = None,
               log=None) -> dict:
    """The table: the hold at each of ``conditions`` (:func:`parse_conditions`), with ``kept`` (an earlier table's)
    entries of the other conditions. Each held condition's results.csv text is in the table's "csv"."""
    import datetime
    import tempfile

    from circuits.validate import check_int
    from cosim.circuit_training.condition_trims import point_start
    from cosim.circuit_training.label_calibration import training_inputs
    from cosim.circuit_training.node_budget import committed_study
    from cosim.circuit_training.studies import MC_SAMPLES
    from cosim.circuit_training.trim_yield import condition_tag
    from cosim.paths import condition_trims_path, git_commit

    log = log or (lambda m: None)
    if workers is not None:
        check_int("workers", workers, 1)
    samples = MC_SAMPLES if samples is None else check_int("samples", samples, 1)
    keys = parse_conditions(conditions)
    trims = committed_study(condition_trims_path, "condition-trims study")
    rows = {(float(r["temp_C"]), r["corner"]): r for r in trims["conditions"]}
    start = point_start(engine, mnist, log)
    training = training_inputs(mnist, None)
    stamp = {"run_on": datetime.date.today().isoformat(), "commit": git_commit()}
    entries = {(e["temp_C"], e["corner"]): e for e in (kept or {}).get("conditions", [])}
    csvs = dict((kept or {}).get("csv", {}))
    with tempfile.TemporaryDirectory(prefix="swing_hold_") as tmp:
        for i, key in enumerate(keys, 1):
            row = rows[key]
            log(f"[{i}/{len(keys)}] {condition_label(*key)} (k_steer as chosen {row['as_chosen']['k_steer']:.4f})")
            if "refused" in row or row["as_chosen"]["gains_clamped"]:
                entries[key] = {"temp_C": key[0], "corner": key[1], **stamp,
                                "k_chosen": float(row["as_chosen"]["k_steer"]),
                                "node_chosen_J": float(row["as_chosen"]["node"]["total_J"]),
                                "not_held": "the point as chosen clamps a write's gain there (condition_trims)"}
                csvs.pop(condition_tag(*key), None)
                continue
            entry, csv = hold_at(engine, start, row, training, Path(tmp) / condition_tag(*key),
                                 cache_dir or Path(tmp) / "cache", workers, samples, log)
            entries[key] = {**entry, **stamp}
            if csv is None:
                csvs.pop(condition_tag(*key), None)
            else:
                csvs[condition_tag(*key)] = csv
    return assembled(list(rows), entries, csvs, trims, samples)


def assembled(order: list[tuple[float, str]], entries: dict, csvs: dict, trims: dict, samples: int) -> dict:
    """The table from each condition's entry (``entries``: {(temp_C, corner): entry}, this run's and those kept) and
    the held ones' results.csv texts (``csvs``: {tag: text}), in the condition-trims study's ``order``."""
    from cosim.circuit_training.node_budget import TARGET_J
    from cosim.circuit_training.node_levers import YIELD_TARGET

    return {"conditions": [entries[k] for k in order if k in entries],
            "not_run": [{"temp_C": t, "corner": c} for t, c in order if (t, c) not in entries],
            "k_steer_bound": K_STEER_BOUND, "r_load_codes": list(R_LOAD_CODES), "search_factors": list(SEARCH_FACTORS),
            "max_measured": MAX_MEASURED, "pick_seeds": list(PICK_SEEDS), "samples": samples,
            "target_J": TARGET_J, "nrmse_target": trims["nrmse_target"], "yield_target": YIELD_TARGET,
            "target_points": trims["target_points"], "ideal_test_accuracy": trims["ideal_test_accuracy"],
            "inference_v_sources_V": trims["inference_v_sources_V"], "epochs": trims["epochs"],
            "leaves_out": list(LEAVES_OUT), "csv": {k: csvs[k] for k in sorted(csvs)},
            "regenerate": "python -m cosim.circuit_training.swing_hold --out docs/results/swing_hold --mnist "
                          "../shared/data/mnist [--conditions T:CORNER,...]"}


def _hold(entry: dict) -> dict | None:
    return None if entry.get("hold") is None else entry["tried"][entry["hold"]]


def missed_targets(entry: dict, table: dict) -> list[str]:
    """Which of issue 19's targets a condition's hold misses: "hold" (no code holds), else of "learning" (a seed not
    within the points) and "yield" (the Monte-Carlo under the target)."""
    from cosim.circuit_training.condition_trims import learns

    h = _hold(entry)
    if h is None:
        return ["hold"]
    missed = [] if all(learns(t, table["ideal_test_accuracy"], table["target_points"]) for t in h["trainings"]) \
        else ["learning"]
    if entry["montecarlo"]["yield"]["overall"] < table["yield_target"]:
        missed.append("yield")
    return missed


def _why_none(entry: dict) -> str:
    """Why no code holds at a condition, in words."""
    if "not_held" in entry:
        return entry["not_held"]
    measured = [t for t in entry["tried"] if t.get("measured")]
    if not measured:
        return "no code within the bound calibrates without clamping a write's gain"
    best = min(measured, key=lambda t: t["cosim"]["cosim_i_write_nrmse_input_300"])
    missed = ", ".join(k for k in ("nrmse", "checks", "energy") if not best["meets"][k])
    return (f"best measured: followers x{best['factor']:g}, r_load_dw x{best['r_load_code']:g} (k_steer "
            f"{best['k_steer']:.3f}), NRMSE {best['cosim']['cosim_i_write_nrmse_input_300']:.3f} at "
            f"{pj(best['node']['total_J'])} pJ, misses {missed}")


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed swing-hold study (python -m cosim.circuit_training.swing_hold)"
    parts = []
    for e in table["conditions"]:
        h, label = _hold(e), condition_label(e["temp_C"], e["corner"])
        if h is None:
            parts.append(f"{label}: no hold ({_why_none(e)})")
            continue
        parts.append(f"{label}: r_load_dw x{h['r_load_code']:g}"
                     + (f" (followers x{h['factor']:g})" if h["factor"] != SEARCH_FACTORS[0] else "")
                     + f", k_steer {h['k_steer']:.3f}, {pj(h['node']['total_J'])} pJ, yield "
                     f"{100 * e['montecarlo']['yield']['overall']:.0f} %")
    met = [condition_label(e["temp_C"], e["corner"]) for e in table["conditions"] if not missed_targets(e, table)]
    words = (f"The swing hold (docs/results/swing_hold: the dw cell's loads trimmed at each condition so k_steer "
             f"<= {table['k_steer_bound']:g}): {'; '.join(parts) or 'none run'}. Every target of issue 19 (NRMSE "
             f"{table['nrmse_target']:g}, the checks, {table['target_J'] * 1e12:g} pJ, each seed within "
             f"{table['target_points']:g} points, yield >= {100 * table['yield_target']:.0f} %) holds at "
             f"{' / '.join(met) or 'none of them'}")
    if table["not_run"]:
        words += " (not run: " + "; ".join(condition_label(e["temp_C"], e["corner"]) for e in table["not_run"]) + ")"
    return words


def table_markdown(table: dict) -> str:
    from cosim.circuit_training.condition_trims import learned_markdown
    from cosim.circuit_training.learning_read import v_key
    from cosim.circuit_training.trim_yield import mc_cells, misses_words

    keys = " / ".join(f"through {v_key(v)}" for v in table["inference_v_sources_V"])
    lines = ["# The swing hold: the dw cell's loads trimmed at each condition to hold k_steer", "",
             summary_line(table) + ".", "",
             "At each condition the swing trim's bank of the dw cell's load resistors (r_load_dw x "
             f"{table['r_load_codes'][0]:g} to {table['r_load_codes'][-1]:g} in 0.05 steps, the pre-amplifier's "
             "tail as it is) is set to the largest code whose k_steer, as the chip powers up there, is at most "
             f"{table['k_steer_bound']:g} (the largest steered fraction a committed calibrated Monte-Carlo passed "
             "90 % at), for the followers of the wire study's tries, cheapest first; measured there (NRMSE at 1 ns, "
             "the block's checks on the line, the node per learning sample at the 20 mV read) and stepped down "
             f"while the NRMSE or the checks miss (at most {table['max_measured']} measured per followers factor). "
             f"The hold is trained there ({table['epochs']} epochs, seeds "
             f"{', '.join(str(s) for s in table['pick_seeds'])}; classified {keys}; bold: within "
             f"{table['target_points']:g} points of the ideal {pct(table['ideal_test_accuracy'])}) and run through "
             f"the calibrated Monte-Carlo at its condition ({table['samples']} draws, 1 x Pelgrom, the block's "
             "checks as the yield).", "",
             "## The holds", "",
             "| condition | k_steer as chosen | hold: followers, r_load_dw | k_steer | NRMSE bias / in 300 / in 400 | "
             "1 % settling on the line | node per learning sample (as chosen) | learned | yield | inputs' largest "
             "error median / max (% FS) | bias write's (% FS) | 1 % settling, worst | trims at a limit, most | "
             "failing draws miss | issue 19's targets |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in table["conditions"]:
        label, h = condition_label(e["temp_C"], e["corner"]), _hold(e)
        if h is None:
            lines.append(f"| {label} | {e.get('k_chosen', float('nan')):.4f} | no hold: {_why_none(e)} |"
                         + " |" * 12)
            continue
        c = h["cosim"]
        missed = missed_targets(e, table)
        lines.append(f"| {label} | {e['k_chosen']:.4f} | x{h['factor']:g}, x{h['r_load_code']:g} | "
                     f"{h['k_steer']:.4f} | {c['cosim_i_write_nrmse_bias']:.4f} / "
                     f"{c['cosim_i_write_nrmse_input_300']:.4f} / {c['cosim_i_write_nrmse_input_400']:.4f} | "
                     f"{h['bench_node_line']['settling_1pct_fs_s'] * 1e9:.2f} ns | {pj(h['node']['total_J'])} pJ "
                     f"({pj(e['node_chosen_J'])}) | {learned_markdown(table, h)} | {mc_cells(e['montecarlo'])} | "
                     f"{misses_words(e)} | {'**all**' if not missed else 'misses ' + ', '.join(missed)} |")
    for e in table["not_run"]:
        lines.append(f"| {condition_label(e['temp_C'], e['corner'])} | not run |" + " |" * 13)
    lines += ["", "## Every code tried", "",
              "In order; a code over the bound is calibrated only; code 1 at the chosen followers is the point as "
              "chosen (the condition-trims study's row, not re-simulated).", "",
              "| condition | followers | r_load_dw | k_steer | NRMSE in 300 / in 400 | checks on the line | node | "
              "meets |", "|---|---|---|---|---|---|---|---|"]
    for e in table["conditions"]:
        label = condition_label(e["temp_C"], e["corner"])
        for i, t in enumerate(e.get("tried", [])):
            b = "**" if i == e["hold"] else ""
            if "refused" in t:
                lines.append(f"| {label} | x{t['factor']:g} | x{t['r_load_code']:g} | refused: {t['refused']} | | | "
                             "| |")
                continue
            if t["gains_clamped"]:
                rest = f"out: {', '.join(t['gains_clamped'])} clamped | | |"
            elif not t.get("measured"):
                rest = "over the bound | | |"
            else:
                c, m = t["cosim"], t["meets"]
                rest = (f"{c['cosim_i_write_nrmse_input_300']:.4f} / {c['cosim_i_write_nrmse_input_400']:.4f} | "
                        f"{'pass' if m['checks'] else 'fail'} | {b}{pj(t['node']['total_J'])} pJ{b} | "
                        + ("all" if m["all"] else ", ".join(k for k in ("nrmse", "checks", "energy") if not m[k])
                           + " missed"))
            lines.append(f"| {label} | {b}x{t['factor']:g}{b} | {b}x{t['r_load_code']:g}{b} | {t['k_steer']:.4f}"
                         + (" (as chosen)" if t.get("as_chosen") else "") + f" | {rest} |")
    lines += ["", "Run: " + "; ".join(f"{condition_label(e['temp_C'], e['corner'])} on {e['run_on']} at "
                                      f"{e['commit'] or 'no git checkout'}" for e in table["conditions"]) + ".", "",
              "Each held condition's draws: swing_hold_<condition>.csv (one row per draw, every metric).", "",
              "Leaves out:"] + [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    from cosim.circuit_training.studies import files_with_draws

    return files_with_draws("swing_hold", table, table_markdown(table))


def kept_table(out_dir: Path) -> dict | None:
    """An earlier run's table in ``out_dir`` (its JSON and CSVs), whose other conditions a run keeps; None if none."""
    from cosim.circuit_training.trim_yield import condition_tag

    path = Path(out_dir) / "swing_hold.json"
    if not path.is_file():
        return None
    table = json.loads(path.read_text())
    table["csv"] = {}
    for e in table["conditions"]:
        tag = condition_tag(e["temp_C"], e["corner"])
        csv = Path(out_dir) / f"swing_hold_{tag}.csv"
        if csv.is_file():
            table["csv"][tag] = csv.read_text()
    return table


def main(argv=None) -> int:
    from cosim.circuit_training.studies import MNIST_HELP, add_montecarlo_options, cache_option
    from cosim.engines import SharedEngine
    from cosim.output.files import study_main

    def arguments(parser):
        add_montecarlo_options(parser, "T:CORNER,... (e.g. 0:TT,27:FF); default every condition; the other "
                                       "conditions' entries already in --out are kept")

    def compute(mnist, log, args):
        cache = cache_option(args)
        with SharedEngine() as engine:  # swing_hold refuses bad --conditions / --workers before it simulates
            return swing_hold(engine, mnist, args.conditions, kept_table(Path(args.out)), cache_dir=cache,
                              workers=args.workers, log=log)

    return study_main(argv, "python -m cosim.circuit_training.swing_hold", __doc__.split("\n\n")[0],
                      "swing_hold.json, .md and the per-condition CSVs", MNIST_HELP, compute, files, arguments)


if __name__ == "__main__":
    sys.exit(main())
