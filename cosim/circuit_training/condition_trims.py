"""The 1 fF point at every condition, and the trims that win back what heat and the slow corners take (issue 19).

The wire-and-neuron study's chosen 1 fF try (docs/results/wire_neuron: 4.79 pJ per learning sample, NRMSE 0.0999 at
27 C, TT) is tuned at 27 C, TT. Off it, its dw swing changes: heat and the slow corners shrink it (the Gilbert cells'
gain falls with the mobility), so the gain calibration sets the steering cells' full scale from a smaller k_steer and
their tails, which go as 1 / k_steer, draw more. This study measures that point where it operates and what two kinds
of trims win back:

1. at each of CONDITIONS (conditions_learning's) the point as chosen, calibrated there as the chip powers up
   (:func:`calibrated_at`: its write gains and shared offsets solved at the condition, learning_read.CONDITION_TRIMS,
   then the "1" at saturation and those gains again with it), measured there (node_levers.measure on an
   AtConditions engine: bench alone and on the line, power, toggles, the co-simulated NRMSE at 1 ns behind the fast
   neuron, which runs at the condition too) and counted there (the read side at the 20 mV learning read with the
   column's thermal noise at its temperature);
2. where it misses (an input's NRMSE over 0.10, the block's checks on the line, or the node over 5 pJ), a search over
   the trims a chip can set where it operates: the dw line followers' bias (:data:`SEARCH_FACTORS`, the wire study's
   tries at those factors, each tuned at 27 C, TT) and a swing trim (:data:`SWING_CODES`: a bank of the dw cell's
   load resistors and the pre-amplifier's tail DAC, scales on the try's values), and, tier by tier where no candidate
   before meets, the bias transconductor's tail (:data:`BIAS_TAIL_CODES`). Every candidate is calibrated at
   the condition and its node counted (the feedback's power simulated there, the neuron's terms the point's there);
   a candidate whose gain calibration clamps a write stage (its write stays short) is out. The others are
   co-simulated cheapest first until one meets the NRMSE and the checks: the pick (:func:`band_pick`), the cheapest
   that meets, whatever its energy. The pick is made on the circuit's numbers, not on a training: at 60 C one seed's
   accuracy moves by about a point from seed to seed, more than between candidates. A chip picks its band's codes by
   an on-die temperature sensor (heat) or at test (a slow lot), from a table made at design time as this one;
3. the point as chosen (seed 0) and each pick (seeds :data:`PICK_SEEDS`) trained at its condition (that same
   calibration, the label levels solved on it, extracted there; 200 epochs through the 20 mV read at its
   temperature), classified through 40 and 60 mV.

The studies before this one (the node levers, the wire study) co-simulate their points with the "1" as given and
train them powered up; here the co-simulation, the power and the training all see the powered-up circuit.

    python -m cosim.circuit_training.condition_trims --out docs/results/condition_trims [--mnist DIR]

writes condition_trims.json and condition_trims.md (85 minutes here). It needs MNIST and the committed
wire-and-neuron, node-levers, learning-read, input-NRMSE, gating, conditions and front-end floor studies.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

from cosim.circuit_training.studies import pct, pj

#: The wire per cell of the point (F): the wire-and-neuron study's 1 fF row, its chosen try.
WIRE_F_PER_CELL = 1e-15
#: The dw line followers tried in the search: the wire study's tries at these factors (of the followers scaled with
#: the line), each tuned at 27 C, TT there; the chosen try is the first.
SEARCH_FACTORS = (0.5, 0.6, 0.7, 0.8)
#: The swing trim's codes: (r_load_dw, i_pre) as scales on the try's values, in the order of the swing they give at
#: 45 C (measured by hand: k_steer 0.088 / 0.115 / 0.139 / 0.146; 27 C, TT: 0.145 at the first).
SWING_CODES = ((1.0, 1.0), (1.0, 2.0), (1.2, 2.0), (1.4, 1.5))
#: The bias transconductor's tail trim (``i_gm_bias`` as a scale on the try's), tier by tier: the search goes to the
#: next only when no candidate at the tiers before meets the NRMSE and the checks. At 85 C every candidate at the
#: first clamps the bias write (its transconductor's gain is too low for its divider even at r_ser = 0); by hand,
#: x2 unclamps it at followers x0.8, code 1.4 / 1.5 while x1.5, x2.5 and x3 clamp it there again, so the tiers are
#: a sweep, not the one code known to work.
BIAS_TAIL_CODES = (1.0, 1.5, 2.0, 2.5, 3.0)
#: The learning read the node is counted at and the networks learn through; the inference reads (V).
LEARNING_V_SOURCE_V = 0.020
INFERENCE_V_SOURCES_V = (0.040, 0.060)
#: Seeds trained at each condition for the point as chosen (the learning-read study's conditions: seed 0), and for
#: each pick (at 60 C one seed's accuracy moves by about a point from seed to seed, so a pick is trained at three).
CONDITION_SEEDS = (0,)
PICK_SEEDS = (0, 1, 2)
LEAVES_OUT = (
    "the NRMSE is against the golden stream's analytic writes: off 27 C, TT the neuron's own transfer (not trimmed "
    "there) is in it, as the loop would see it",
    "one seed per condition as chosen, three per pick; no Monte-Carlo here: the trim-yield study runs the calibrated "
    "Monte-Carlo of each served point at its condition (docs/results/trim_yield)",
    "the trims' own circuits (the sensor, the resistor bank's switches, the DAC) are ideal: their codes are exact "
    "scales, their power not counted but the pre-amplifier's tail it sets",
    "the search's candidates are counted with the point's neuron terms at the condition before co-simulation; the "
    "pick's node is its own co-simulated total",
    "everything the wire-and-neuron study leaves out (the dw line's wire an assumption, the ideal virtual ground at "
    "gain 32, the read side the front-end floor's one-transistor bound, the trainings' DC extraction)",
)


def condition_label(temp_C: float, corner: str) -> str:
    return f"{temp_C:g} C, {corner}"


def swung(values: dict, code: tuple[float, float], bias_tail: float = 1.0) -> dict:
    """``values`` with the swing trim's code (the dw cell's loads and the pre-amplifier's tail times its scales) and
    the bias tail trim (the bias transconductor's tail times ``bias_tail``; 1: as it is, the key left alone)."""
    from circuits.registry import get_block

    v = get_block("opfree_feedback").resolve(values)
    r_scale, i_scale = code
    out = {**values, "r_load_dw": float(v["r_load_dw"]) * r_scale, "i_pre": float(v["i_pre"]) * i_scale}
    return out if bias_tail == 1.0 else {**out, "i_gm_bias": float(v["i_gm_bias"]) * bias_tail}


def _number(value):
    """A calibration's value as a number (calibrate_at_saturation sets the ones it solves as repr strings)."""
    return float(value) if isinstance(value, str) else value


def calibrated_at(engine, values: dict, w_max: float, temp_C: float, corner: str) -> tuple[dict, list[str], object]:
    """``values`` through the chip's power-up calibration at the condition (node_levers.powered_up with
    CONDITION_TRIMS: the write gains and shared offsets solved there, then the "1" at saturation, which solves them
    again with it; the label levels are the training's, :func:`labelled_model`): (the values, the gains it clamped,
    its ExtractionSpec)."""
    from cosim.circuit_training.learning_read import CONDITION_TRIMS
    from cosim.circuit_training.node_levers import powered_up

    spec, record = powered_up(engine, values, w_max, temp_C, corner, CONDITION_TRIMS, labels=False)
    values = {k: _number(v) for k, v in spec.feedback_overrides}
    return values, list(record["at_conditions"]["gains_clamped"]), spec


def labelled_model(engine, spec):
    """The circuit model a training runs: ``spec`` (:func:`calibrated_at`'s) with the label levels solved on it, as
    node_levers.calibrated_model's power-up ends, and extracted."""
    from cosim.circuit_training.calibration import calibrate_at_saturation
    from cosim.cosimulation.behavioural import load_or_extract

    return load_or_extract(calibrate_at_saturation(spec, engine, False, True)[0], engine=engine)[0]


def reads_at(temp_C: float, w_max: float) -> tuple[tuple, dict]:
    """The reads at a temperature, with the column's thermal noise there: ((the learning read, {v_key: each inference
    read}), the learning read's side: label_calibration.read_at's)."""
    from cosim.circuit_training.conditions_learning import noisy_read
    from cosim.circuit_training.label_calibration import read_at
    from cosim.circuit_training.learning_read import v_key
    from cosim.circuit_training.read_noise import inference_read

    base = noisy_read(temp_C)
    read, side = read_at(base, LEARNING_V_SOURCE_V, w_max)
    return (read, {v_key(v): inference_read(base, v) for v in INFERENCE_V_SOURCES_V}), side


def trained_there(engine, spec, training: tuple, reads: tuple, w_max: float, log, seeds: tuple[int, ...]) -> list:
    """``spec`` (calibrated at its condition: :func:`calibrated_at`) with its label levels, extracted, trained on
    ``training`` (label_calibration.training_inputs) through the learning read of ``reads`` (:func:`reads_at`) at
    ``seeds``, classified through its inference reads."""
    from cosim.circuit_training.learning_read import trained_seeds, v_key

    return trained_seeds(labelled_model(engine, spec), training, reads[0], w_max, reads[1], log,
                         v_key(LEARNING_V_SOURCE_V), seeds)


def meets_all(row: dict, target_J: float) -> dict:
    """What a measured row meets: the inputs' NRMSE, the block's checks on the line, the node's energy."""
    from cosim.circuit_training.node_levers import meets

    nrmse, checks = meets(row), bool(row["bench_node_line"]["checks_pass"])
    return {"nrmse": nrmse, "checks": checks, "energy": row["node"]["total_J"] <= target_J,
            "all": nrmse and checks and row["node"]["total_J"] <= target_J}


def measured_at(engine, bench, values: dict, line_F: float, temp_C: float, corner: str, side_J: float,
                neuron_A: float) -> dict:
    """``values`` (calibrated at the condition) measured there: node_levers.measure on the condition's engine, its
    node total with the read side ``side_J``; the circuits it ran without a temperature model named."""
    from circuits.conditions import Conditions
    from cosim.circuit_training.node_levers import measure, node_total
    from cosim.circuit_training.wire_neuron import neuron_point
    from cosim.engines.conditions import AtConditions

    at = AtConditions(engine, Conditions(temp_C=temp_C, corner=corner), mosfet_free_as_is=True)
    row = measure(at, values, line_F, bench.counts, bench.stream, neuron_point())
    row["node"] = node_total(row, side_J, neuron_A)
    row["ran_as_is"] = list(at.ran_as_is)
    return row


def candidates_at(engine, bench, tries: dict, w_max: float, temp_C: float, corner: str, side_J: float,
                  neuron_terms: dict, log, bias_tail: float = 1.0) -> tuple[list[dict], list]:
    """Every (followers, swing code) of the search at one bias tail code, calibrated at the condition and counted:
    its k_steer, the gains clamped, its feedback there and the node estimate (the point's neuron terms there),
    cheapest first; and their ExtractionSpecs in the same order (for the training, not in the JSON)."""
    from cosim.circuit_training.learning_read import feedback_at

    rows = []
    for factor in SEARCH_FACTORS:
        for code in SWING_CODES:
            log(f"  followers x{factor:g}, swing code r_load_dw x{code[0]:g}, i_pre x{code[1]:g}, bias tail "
                f"x{bias_tail:g}: calibrated, power ...")
            values, clamped, spec = calibrated_at(engine, swung(tries[factor], code, bias_tail), w_max, temp_C,
                                                  corner)
            feedback = feedback_at(engine, values, temp_C, corner, bench.counts)
            rows.append(({"factor": factor, "code": list(code), "bias_tail": bias_tail, "values": values,
                          "gains_clamped": clamped, "k_steer": float(values["k_steer"]), "feedback_J": feedback,
                          "node_estimate_J": feedback + side_J + sum(neuron_terms.values())}, spec))
    rows.sort(key=lambda r: r[0]["node_estimate_J"])
    return [r[0] for r in rows], [r[1] for r in rows]


def learns(training: dict, ideal: float, points: float) -> bool:
    """A training classifies within ``points`` of ``ideal`` through the first inference read (the design point's)."""
    from cosim.circuit_training.learning_read import v_key, within

    return within(training["inference"][v_key(INFERENCE_V_SOURCES_V[0])]["accuracy"], ideal, points)


def band_pick(candidates: list[dict]) -> int | None:
    """The index of the first candidate (cheapest first) co-simulated that meets the NRMSE and the checks, or None."""
    for i, c in enumerate(candidates):
        if c.get("measured") and c["meets"]["nrmse"] and c["meets"]["checks"]:
            return i
    return None


@dataclass(frozen=True)
class PointStart:
    """What the studies of the 1 fF point at conditions start from: the committed node-levers and learning-read
    studies, the StepBench, the wire study's chosen 1 fF try and its tries by follower factor, w_max, the ideal
    accuracy, the dw line (F) and the stream's largest neuron current (A)."""

    levers: dict
    learning: dict
    bench: object
    pick: dict
    tries: dict
    w_max: float
    ideal: float
    line_F: float
    neuron_A: float


def point_start(engine, mnist, log) -> PointStart:
    """The :class:`PointStart` of the committed studies (refused without MNIST or without the wire study's chosen
    1 fF try and its SEARCH_FACTORS tries)."""
    from circuits.errors import InputError
    from cosim.circuit_training import wire_neuron as wn
    from cosim.circuit_training.input_nrmse import largest_neuron_current_A
    from cosim.circuit_training.node_budget import committed_study
    from cosim.circuit_training.node_levers import committed_start
    from cosim.paths import wire_neuron_path

    levers, learning, bench = committed_start(engine, mnist, log)
    row = wn.wire_row(committed_study(wire_neuron_path, "wire-and-neuron study"), WIRE_F_PER_CELL)
    pick = wn.chosen(row)
    if pick is None:
        raise InputError("the wire-and-neuron study's 1 fF row has no chosen try", "wire_neuron")
    tries = {t["factor"]: t["values"] for t in row["tries"]}
    missing = [f for f in SEARCH_FACTORS if f not in tries]
    if missing or SEARCH_FACTORS[0] != pick["factor"]:
        raise InputError(f"the wire study's 1 fF row has no tries at {missing} or its chosen is not x"
                         f"{SEARCH_FACTORS[0]:g}", "wire_neuron")
    return PointStart(levers, learning, bench, pick, tries, float(levers["w_max"]),
                      float(levers["ideal_test_accuracy"]), float(row["c_dw_line_F"]),
                      largest_neuron_current_A(bench.stream, wn.NEURON_GAIN))


def condition_trims(engine, mnist=None, log=None, epochs: int | None = None) -> dict:
    """The point at every condition, the search where it misses, the trainings: a dict for condition_trims.json.
    ``epochs``: fewer than the paper's 200 for a quick look (the committed study has the 200)."""
    from circuits.errors import InputError, ParameterError
    from cosim.circuit_training import wire_neuron as wn
    from cosim.circuit_training.conditions_learning import CONDITIONS
    from cosim.circuit_training.input_nrmse import NRMSE_TARGET
    from cosim.circuit_training.label_calibration import training_inputs
    from cosim.circuit_training.node_budget import TARGET_J

    log = log or (lambda msg: None)
    start = point_start(engine, mnist, log)
    levers, learning, bench, pick, tries = start.levers, start.learning, start.bench, start.pick, start.tries
    w_max, ideal, line, neuron_A = start.w_max, start.ideal, start.line_F, start.neuron_A
    training = training_inputs(mnist, epochs)

    def trained_at(spec, reads: tuple, seeds: tuple[int, ...]) -> list[dict]:
        return trained_there(engine, spec, training, reads, w_max, log, seeds)

    rows = []
    for i, (temp_C, corner) in enumerate(CONDITIONS, 1):
        label = condition_label(temp_C, corner)
        log(f"[{i}/{len(CONDITIONS)}] {label}: the point as chosen, calibrated and measured there ...")
        out = {"temp_C": temp_C, "corner": corner}
        reads, side = reads_at(temp_C, w_max)
        out["read_side"] = side
        try:
            values, clamped, spec = calibrated_at(engine, pick["values"], w_max, temp_C, corner)
        except (InputError, ParameterError) as exc:
            rows.append({**out, "refused": str(exc)})
            log(f"  refused: {exc}")
            continue
        chosen = measured_at(engine, bench, values, line, temp_C, corner, side["read_side_J"], neuron_A)
        chosen.update({"values": values, "gains_clamped": clamped, "k_steer": float(values["k_steer"])})
        chosen["meets"] = meets_all(chosen, TARGET_J)
        c = chosen["cosim"]
        log(f"  k_steer {chosen['k_steer']:.4f}, inputs {c['cosim_i_write_nrmse_input_300']:.4f} / "
            f"{c['cosim_i_write_nrmse_input_400']:.4f}, node {chosen['node']['total_J'] * 1e12:.2f} pJ")
        out["as_chosen"] = chosen
        out["as_chosen"]["trainings"] = trained_at(spec, reads, CONDITION_SEEDS)
        if not chosen["meets"]["all"] or clamped:
            log(f"  {label}: misses; the search ...")
            terms = {k: v for k, v in chosen["node"]["terms"].items() if k in ("neuron_J", "vg_output_branch_J")}
            cands, specs = [], []
            for bias_tail in BIAS_TAIL_CODES:
                tier, tier_specs = candidates_at(engine, bench, tries, w_max, temp_C, corner, side["read_side_J"],
                                                 terms, log, bias_tail)
                cands += tier
                specs += tier_specs
                for cand in tier:
                    if cand["gains_clamped"]:
                        continue
                    log(f"  co-simulating followers x{cand['factor']:g}, code {cand['code']}, bias tail "
                        f"x{bias_tail:g} (node about {cand['node_estimate_J'] * 1e12:.2f} pJ) ...")
                    m = measured_at(engine, bench, cand["values"], line, temp_C, corner, side["read_side_J"], neuron_A)
                    cand.update({"measured": True, "meets": meets_all(m, TARGET_J),
                                 **{k: m[k] for k in ("bench", "bench_node_line", "power", "cosim", "node",
                                                      "ran_as_is", "node_feedback_J")}})
                    if cand["meets"]["nrmse"] and cand["meets"]["checks"]:
                        break
                if band_pick(cands) is not None:
                    break
            out["candidates"] = cands
            out["pick"] = band_pick(cands)
            if out["pick"] is not None:
                p = cands[out["pick"]]
                log(f"  pick: followers x{p['factor']:g}, code {p['code']}, bias tail x{p['bias_tail']:g}: node "
                    f"{p['node']['total_J'] * 1e12:.2f} pJ; trained there ...")
                p["trainings"] = trained_at(specs[out["pick"]], reads, PICK_SEEDS)
        rows.append(out)
    return {"conditions": rows, "wire_F_per_cell": WIRE_F_PER_CELL, "c_dw_line_F": line,
            "chosen_factor": pick["factor"], "search_factors": list(SEARCH_FACTORS),
            "swing_codes": [list(c) for c in SWING_CODES], "bias_tail_codes": list(BIAS_TAIL_CODES),
            "neuron_gain": wn.NEURON_GAIN, "neuron": dict(wn.NEURON),
            "largest_neuron_current_A": neuron_A, "learning_v_source_V": LEARNING_V_SOURCE_V,
            "inference_v_sources_V": list(INFERENCE_V_SOURCES_V), "seeds": list(CONDITION_SEEDS),
            "pick_seeds": list(PICK_SEEDS),
            "t_sample_s": levers["t_sample_s"], "target_J": TARGET_J, "nrmse_target": NRMSE_TARGET,
            "ideal_test_accuracy": ideal, "target_points": learning["target_points"], "w_max": w_max,
            "epochs": training[1].epochs, "leaves_out": list(LEAVES_OUT),
            "regenerate": "python -m cosim.circuit_training.condition_trims --out docs/results/condition_trims "
                          "--mnist ../shared/data/mnist"}


def picked(row: dict) -> dict | None:
    """A condition's pick, or None (no search, or none met)."""
    return None if row.get("pick") is None else row["candidates"][row["pick"]]


def learned_markdown(table: dict, run: dict | None) -> str:
    """A run's trained seeds through each inference read (", " between seeds, " / " between reads; bold: within)."""
    from cosim.circuit_training.learning_read import v_key, within

    if not run or not run.get("trainings"):
        return "-"
    reads = []
    for v in table["inference_v_sources_V"]:
        cells = []
        for s in run["trainings"]:
            a = s["inference"][v_key(v)]["accuracy"]
            cells.append(f"**{pct(a)}**" if within(a, table["ideal_test_accuracy"], table["target_points"])
                         else pct(a))
        reads.append(", ".join(cells))
    return " / ".join(reads)


def _learned_40(table: dict, run: dict) -> str:
    """A run's seeds through the first inference read, and how many are within the target points, in words."""
    from cosim.circuit_training.learning_read import v_key

    key = v_key(table["inference_v_sources_V"][0])
    accs = [s["inference"][key]["accuracy"] for s in run["trainings"]]
    ok = sum(learns(s, table["ideal_test_accuracy"], table["target_points"]) for s in run["trainings"])
    if len(accs) == 1:
        return (f"seed {run['trainings'][0]['seed']} learns {pct(accs[0])} through {key} "
                f"({'within' if ok else 'not within'} {table['target_points']:g} points)")
    return (f"{len(accs)} seeds learn {pct(min(accs))}-{pct(max(accs))} through {key} ({ok} of {len(accs)} within "
            f"{table['target_points']:g} points)")


def _none_served(candidates: list[dict]) -> str:
    """Why no candidate of a search serves, in words: how many clamp a write's gain, the best NRMSE of the rest."""
    clamped = sum(bool(c["gains_clamped"]) for c in candidates)
    measured = [c for c in candidates if c.get("measured")]
    if not measured:
        return f" (every one of the {len(candidates)} clamps a write's gain)"
    best = min(measured, key=lambda c: c["cosim"]["cosim_i_write_nrmse_input_300"])
    return (f" ({clamped} of {len(candidates)} clamp a write's gain; the best of the rest, followers x"
            f"{best['factor']:g}, swing code {best['code'][0]:g} / {best['code'][1]:g}, bias tail x"
            f"{best['bias_tail']:g}, reaches {best['cosim']['cosim_i_write_nrmse_input_300']:.3f} at "
            f"{pj(best['node']['total_J'])} pJ)")


def summary_line(table: dict | None) -> str:
    """One sentence for the report and the README."""
    if table is None:
        return "no committed condition-trims study (python -m cosim.circuit_training.condition_trims)"
    rows = [r for r in table["conditions"] if "refused" not in r]
    met = [condition_label(r["temp_C"], r["corner"]) for r in rows if r["as_chosen"]["meets"]["all"]]
    parts = []
    for r in rows:
        if "candidates" not in r:
            continue
        p, a = picked(r), r["as_chosen"]
        first = (f"{condition_label(r['temp_C'], r['corner'])}: {pj(a['node']['total_J'])} pJ at NRMSE "
                 f"{a['cosim']['cosim_i_write_nrmse_input_300']:.3f}, {_learned_40(table, a)}")
        parts.append(first + (", and no candidate meets NRMSE" + _none_served(r["candidates"]) if p is None else
            f"; trimmed (followers x{p['factor']:g}, swing code {p['code'][0]:g} / {p['code'][1]:g}"
            + (f", bias tail x{p['bias_tail']:g}" if p["bias_tail"] != 1.0 else "") + ") "
            f"{pj(p['node']['total_J'])} pJ at {p['cosim']['cosim_i_write_nrmse_input_300']:.3f}, "
            f"{_learned_40(table, p)}"))
    return (f"The 1 fF point (docs/results/condition_trims) meets NRMSE 0.10 and {table['target_J'] * 1e12:g} pJ per "
            f"learning sample as chosen at {' / '.join(met) or 'no condition'}; elsewhere, as chosen and with the "
            f"cheapest trims that meet NRMSE: {'; '.join(parts) or 'none'}")


def table_markdown(table: dict) -> str:
    from cosim.circuit_training.learning_read import v_key

    keys = " / ".join(f"through {v_key(v)}" for v in table["inference_v_sources_V"])
    lines = ["# The 1 fF point at every condition, and the trims that win back what heat and slow corners take", "",
             summary_line(table) + ".", "",
             f"The wire-and-neuron study's chosen 1 fF try (docs/results/wire_neuron; followers x"
             f"{table['chosen_factor']:g}) at {table['t_sample_s'] * 1e9:g} ns per sample behind the neuron at gain "
             f"{table['neuron_gain']:g}, calibrated at each condition as the chip powers up (its write gains and "
             "shared offsets solved there, then the \"1\" and those gains again with it), measured there (bench on "
             "the line, power, the co-simulated NRMSE on the realistic read, noiseless, inputs 300 and 400), its "
             f"node per learning sample counted at the {v_key(table['learning_v_source_V'])} learning read with the "
             "column's noise at the temperature. Learned: "
             f"{table['epochs']} epochs at the condition (as chosen seed 0), classified {keys} (bold: within "
             f"{table['target_points']:g} points of the ideal {pct(table['ideal_test_accuracy'])}).", "",
             "## As chosen", "",
             "| condition | k_steer | gains clamped | NRMSE bias / in 300 / in 400 | bench on the line | feedback | node "
             "per learning sample | meets | learned |", "|---|---|---|---|---|---|---|---|---|"]
    for r in table["conditions"]:
        label = condition_label(r["temp_C"], r["corner"])
        if "refused" in r:
            lines.append(f"| {label} | refused: {r['refused']} | | | | | | | |")
            continue
        a, c = r["as_chosen"], r["as_chosen"]["cosim"]
        m = a["meets"]
        lines.append(f"| {label} | {a['k_steer']:.4f} | {', '.join(a['gains_clamped']) or '-'} | "
                     f"{c['cosim_i_write_nrmse_bias']:.4f} / {c['cosim_i_write_nrmse_input_300']:.4f} / "
                     f"{c['cosim_i_write_nrmse_input_400']:.4f} | "
                     f"{'passes' if m['checks'] else 'fails'} ({a['bench_node_line']['settling_1pct_fs_s'] * 1e9:.2f} ns)"
                     f" | {pj(a['node_feedback_J'])} pJ | {pj(a['node']['total_J'])} pJ | "
                     f"{'all' if m['all'] else ', '.join(k for k in ('nrmse', 'checks', 'energy') if not m[k]) + ' missed'}"
                     f" | {learned_markdown(table, a)} |")
    lines += ["", "## The search where it misses", "",
              "Each candidate (followers x of those scaled with the line, tuned at 27 C, TT; swing code: r_load_dw x, "
              "i_pre x; bias tail: i_gm_bias x) calibrated at the condition and counted (node estimate: its feedback "
              "there, the read side, the point's neuron terms there), cheapest first within a bias tail code; "
              "co-simulated in that order until one meets the NRMSE and the checks (the pick, bold; trained at seeds "
              f"{', '.join(str(x) for x in table['pick_seeds'])}); the next bias tail code "
              f"(of {', '.join(f'x{b:g}' for b in table['bias_tail_codes'])}) only where none before meets. A "
              "candidate whose gain calibration clamps a write stage is out.", "",
              "| condition | followers | swing code | bias tail | k_steer | node estimate | NRMSE in 300 / in 400 | node "
              "| learned |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in table["conditions"]:
        if "candidates" not in r:
            continue
        label = condition_label(r["temp_C"], r["corner"])
        for i, cand in enumerate(r["candidates"]):
            b = "**" if i == r["pick"] else ""
            if cand["gains_clamped"]:
                nrmse, node = f"out: {', '.join(cand['gains_clamped'])} clamped", "-"
            elif cand.get("measured"):
                cc = cand["cosim"]
                nrmse = (f"{cc['cosim_i_write_nrmse_input_300']:.4f} / {cc['cosim_i_write_nrmse_input_400']:.4f}"
                         + ("" if cand["meets"]["checks"] else " (checks fail)"))
                node = f"{b}{pj(cand['node']['total_J'])} pJ{b}"
            else:
                nrmse, node = "not co-simulated", "-"
            lines.append(f"| {label} | {b}x{cand['factor']:g}{b} | {cand['code'][0]:g} / {cand['code'][1]:g} | "
                         f"x{cand['bias_tail']:g} | {cand['k_steer']:.4f} | {pj(cand['node_estimate_J'])} pJ | "
                         f"{nrmse} | {node} | "
                         f"{learned_markdown(table, cand)} |")
    lines += ["", "Leaves out:"] + [f"- {item}" for item in table["leaves_out"]]
    lines += ["", f"Regenerate: `{table['regenerate']}`", ""]
    return "\n".join(lines)


def files(table: dict) -> dict:
    return {"condition_trims.json": json.dumps(table, indent=1, sort_keys=True) + "\n",
            "condition_trims.md": table_markdown(table)}


def main(argv=None) -> int:
    from cosim.circuit_training.studies import engine_study_main

    return engine_study_main(argv, __name__, __doc__, "condition_trims.json and .md", condition_trims, files)


if __name__ == "__main__":
    sys.exit(main())
