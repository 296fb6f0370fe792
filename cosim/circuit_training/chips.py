"""Simulated chips: circuit-in-the-loop training with per-instance Pelgrom mismatch.

A chip is the 784 x 10 network whose 10 output nodes each have their own neuron and SGD
feedback circuit. Chip c's node n gets one Monte-Carlo draw (circuits.mismatch, the sweep's
Pelgrom coefficients) seeded by (seed, c, n); its behaviour is extracted by the same DC
extraction as the nominal model (cosim.cosimulation.behavioural, ``ExtractionSpec.mismatch_seed``),
cached by that seed, and the kernel reads node n's tables for node n (loop.node_tables).

Assumptions (stated in train.json): the neuron of a node is one draw; its feedback is one draw,
shared by the bias stage and every input stage (the extraction's feedback copies are the same
mismatched circuit, so all 784 input stages of a node write through one mismatched s_x and Gilbert
cell); the synapse devices are the same on every chip (the run's device preset and seed). The
offset trims are the nominal ones (solved once on the mismatch-free circuit, as the block defaults).

Cost: one extraction per node and chip (10 N), about 2.7 s each on one core here; a cache hit is a
file read.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from circuits.errors import InputError
from cosim.training.reference import N_OUT

#: ``--chips`` range: chips trained per run.
CHIPS_RANGE = (1, 200)
#: A chip is "within" when its final test accuracy is at most this many points below the ideal run's.
WITHIN_POINTS = 3.0
#: Percentile reported as the low tail of the distribution.
LOW_PERCENTILE = 10.0
ASSUMPTIONS = (
    "one Pelgrom draw per output node's neuron and one per its feedback; the extraction's feedback copies "
    "are that one mismatched circuit, so its 4 input stages (each its own draw) stand for the node's 784",
    "synapse devices identical on every chip (the run's device preset and device seed)",
    "offset trims: the block defaults, solved once on the nominal mismatch-free circuit at 27 C",
)


#: ``--mismatch-scale`` range: the Pelgrom coefficients (and so every sigma) times this factor.
MISMATCH_SCALE_RANGE = (0.0, 3.0)


def mismatch_coefficients(scale: float = 1.0) -> tuple:
    """The sweep's Pelgrom coefficients (circuits.mismatch.MismatchModel defaults) times ``scale``, as
    ExtractionSpec.mismatch pairs."""
    from circuits.mismatch import MismatchModel
    from circuits.validate import check_real

    lo, hi = MISMATCH_SCALE_RANGE
    scale = check_real("mismatch_scale", scale, lo, hi)
    return tuple((name, value * scale) for name, value in MismatchModel().as_dict().items())


def check_chips(n) -> int:
    lo, hi = CHIPS_RANGE
    if isinstance(n, bool) or int(n) != n or not lo <= int(n) <= hi:
        raise InputError(f"must be an integer in [{lo}, {hi}], got {n!r}", "chips")
    return int(n)


def check_workers(n, n_chips: int = CHIPS_RANGE[1]) -> int:
    """``--workers``: chips at a time, 1 .. 64 (None: the cores), capped at the number of chips."""
    if n is None:
        import os

        n = os.cpu_count() or 1
    if isinstance(n, bool) or int(n) != n or not 1 <= int(n) <= 64:
        raise InputError(f"must be an integer in [1, 64], got {n!r}", "workers")
    return min(int(n), int(n_chips))


def node_seed(seed: int, chip: int, node: int) -> int:
    """The mismatch seed of chip ``chip``'s output node ``node`` (independent streams per node)."""
    state = np.random.SeedSequence([int(seed), int(chip), int(node)]).generate_state(2)
    return int((int(state[0]) << 31 | int(state[1])) & (2 ** 63 - 1))


def chip_models(base, chip: int, seed: int, cache=None, engine=None, trims: str = "nominal", design=None,
                cal_conditions=None, recorder=None) -> tuple[list, int, float, list]:
    """The 10 per-node CircuitModels of chip ``chip`` (extracted or cached): (models, cache hits, wall s,
    calibration reports). ``trims`` (calibration.TRIM_MODES): nominal and none set fixed trims; ideal and
    dac run the node's power-up calibration (calibration.calibrate_node, at ``cal_conditions``, default
    the extraction's) before the node is extracted with the trims it found. ``recorder``: an engine
    (DeckRecorder) that runs, and so saves, node 0's calibration sweeps."""
    from cosim.circuit_training.calibration import CALIBRATED_MODES, calibrate_node, fixed_trims
    from cosim.cosimulation.behavioural import load_or_extract

    start = time.perf_counter()
    models, hits, reports = [], 0, []
    # zero coefficients draw zero shifts: every node is then the nominal circuit and shares its extraction
    drawn = any(base.mismatch_model.as_dict().values())
    for node in range(N_OUT):
        n_seed = node_seed(seed, chip, node)
        spec = replace(base, mismatch_seed=n_seed if drawn else None)
        if trims in CALIBRATED_MODES:
            cal_engine = recorder if (recorder is not None and node == 0) else engine
            spec, report = calibrate_node(spec, trims, cal_engine, design, cal_conditions, dac_seed=n_seed)
            reports.append(report)
        else:
            spec = fixed_trims(spec, trims)
        model, cached = load_or_extract(spec, cache=cache, engine=engine)
        models.append(model)
        hits += bool(cached)
    return models, hits, time.perf_counter() - start, reports


def extraction_errors(models) -> dict:
    """Per-chip summary of its nodes' extractions (% of the feedback's full scale): the quadratic-in-x
    fit residual (the extraction's own error: the tables are exact at the grid points) and what the
    mismatch does (bias error vs the analytic update, write at x = 0, y at z = 0)."""
    fits = [m.meta["fit"] for m in models]
    return {
        "quadratic_fit_max_residual_pct_fs": max(f["quadratic_fit_max_residual_pct_fs"] for f in fits),
        "quadratic_fit_rms_residual_pct_fs": max(f["quadratic_fit_rms_residual_pct_fs"] for f in fits),
        "bias_max_error_pct_fs": max(f["bias_max_error_pct_fs"] for f in fits),
        "input_offset_x0_max_pct_fs": max(f["input_offset_x0_max_pct_fs"] for f in fits),
        "y_at_z0_per_node": [f["y_at_z0"] for f in fits],
    }


def distribution(final_test: list[float], ideal_test: float) -> dict:
    """Median, 10th percentile and how many chips are within WITHIN_POINTS of the ideal (fractions)."""
    acc = np.asarray(final_test, float)
    return {"n_chips": int(acc.size), "median_test_accuracy": float(np.median(acc)),
            "p10_test_accuracy": float(np.percentile(acc, LOW_PERCENTILE)),
            "min_test_accuracy": float(acc.min()), "max_test_accuracy": float(acc.max()),
            "ideal_test_accuracy": float(ideal_test), "within_points": WITHIN_POINTS,
            "n_within": int(np.sum(100 * (ideal_test - acc) <= WITHIN_POINTS + 1e-9))}


def parse_mismatch_parts(text: str) -> tuple[str, ...]:
    """``--mismatch-parts``: a comma-separated subset of neuron, feedback (InputError naming it)."""
    from cosim.cosimulation.behavioural import MISMATCH_PARTS

    parts = tuple(p.strip() for p in str(text).split(",") if p.strip())
    if not parts or any(p not in MISMATCH_PARTS for p in parts):
        raise InputError(f"takes a comma-separated subset of {', '.join(MISMATCH_PARTS)}, got {text!r}",
                         "mismatch_parts")
    return tuple(p for p in MISMATCH_PARTS if p in parts)


def assumptions(trims: str, cal_conditions=None, base=None) -> list[str]:
    """ASSUMPTIONS with the trims line of mode ``trims``."""
    from cosim.circuit_training.calibration import IDEALISATIONS

    lines = list(ASSUMPTIONS[:2])
    if trims == "nominal":
        lines.append(ASSUMPTIONS[2])
    elif trims == "none":
        lines.append("offset trims: none (the feedback's v_trim_ys, v_trim_dw, v_trim_x and the voltage neuron's "
                     "chain trim at 0)")
    else:
        at = base.temp_C if cal_conditions is None else cal_conditions.temp_C
        lines.append(f"offset trims: per instance ({trims}), found by each node's power-up calibration at {at:g} C "
                     "(cosim/circuit_training/calibration.py)")
        # the DAC and comparator idealisations apply to dac only; ideal trims are exact by definition
        lines += list(IDEALISATIONS if trims == "dac" else IDEALISATIONS[2:])
    return lines


#: Most chips trained side by side in one kernel pass (memory: the lazy kernel's range tables are
#: about 2 x 14 x (samples + 1) x 10 doubles per chip, 11 MB per chip at 5,000 samples).
MAX_BATCH_CHIPS = 16


def batches(n_chips: int, workers: int, max_batch: int = MAX_BATCH_CHIPS) -> list[list[int]]:
    """The chips' indices in contiguous batches: at least one per worker, none above ``max_batch``,
    sizes as equal as possible."""
    count = max(min(workers, n_chips), -(-n_chips // max_batch))
    edges = np.linspace(0, n_chips, count + 1).round().astype(int)
    return [list(range(a, b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def train_chips(n_chips: int, seed: int, base, run_batch, ideal_test: float, cache=None, log=None,
                mismatch_scale: float | None = 1.0, trims: str = "nominal", design=None,
                cal_conditions=None, deck_dir=None, command: str = "", workers: int = 1) -> dict:
    """Train ``n_chips`` chips: ``run_batch([models, ...])`` trains one network per chip (``models``:
    one CircuitModel per node) and returns their HardwareResults (loop.train_hardware_batch trains
    them side by side in one pass). ``mismatch_scale``: the Pelgrom coefficients times this (None:
    ``base.mismatch`` as given). ``trims``, ``design``, ``cal_conditions``: the offset trims
    (chip_models); ``deck_dir``: where chip 0's node 0 calibration sweeps are saved as ngspice decks
    (``command`` names the run in their headers). ``workers``: threads; each simulates chips (its own
    ngspice), then trains a batch of them (numba's kernels release the GIL). Returns the chips
    section of train.json (rows, distribution, costs)."""
    from cosim.circuit_training.calibration import (CALIBRATED_MODES, NEURON_TRIM_INPUT_OHM,
                                                    calibration_summary, check_trims, design_for)
    from cosim.engines import SharedEngine
    from cosim.engines.threads import ThreadLocalEngine

    n_chips = check_chips(n_chips)
    check_trims(trims)
    if trims in CALIBRATED_MODES and design is None:
        design = design_for(base.neuron)
    if mismatch_scale is not None:
        base = replace(base, mismatch=mismatch_coefficients(mismatch_scale))
    log = log or (lambda msg: None)
    workers = check_workers(workers, n_chips)
    engine = SharedEngine() if workers == 1 else ThreadLocalEngine("shared")

    def simulate(chip: int) -> tuple:
        recorder = None
        if deck_dir is not None and chip == 0 and trims in CALIBRATED_MODES:
            from cosim.engines.recorder import DeckRecorder

            recorder = DeckRecorder(engine, deck_dir, command)
        models, hits, ext_s, reports = chip_models(base, chip, seed, cache, engine, trims, design,
                                                   cal_conditions, recorder)
        log(f"chip {chip}: {'calibration and ' if reports else ''}extraction {ext_s:.1f} s "
            f"({hits}/{N_OUT} extractions cached)")
        return models, hits, ext_s, reports

    def train(batch: list[int]) -> list:
        return run_batch([tuple(simulated[c][0]) for c in batch])

    def mapped(fn, items):
        if workers == 1:
            return [fn(item) for item in items]
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="chip") as pool:
            return list(pool.map(fn, items))

    start = time.perf_counter()
    try:
        simulated = mapped(simulate, range(n_chips))
    finally:
        engine.close()
    groups = batches(n_chips, workers)
    trained = [res for group in mapped(train, groups) for res in group]
    rows = []
    for chip, ((models, hits, ext_s, reports), res) in enumerate(zip(simulated, trained)):
        errs = extraction_errors(models)
        if reports:
            errs.update(calibration_summary(reports))
            errs["calibration"] = reports
        rows.append({"chip": chip, "final_train_accuracy": float(res.train_accuracy[-1]),
                     "final_test_accuracy": float(res.test_accuracy[-1]),
                     "best_test_accuracy": float(np.nanmax(res.test_accuracy)),
                     "extraction_wall_s": ext_s, "extractions_cached": hits, "train_wall_s": res.wall_s,
                     "node_seeds": [node_seed(seed, chip, n) for n in range(N_OUT)], **errs})
        log(f"chip {chip}: train {100 * rows[-1]['final_train_accuracy']:.2f} %, test "
            f"{100 * rows[-1]['final_test_accuracy']:.2f} %; quadratic fit residual <= "
            f"{errs['quadratic_fit_max_residual_pct_fs']:.3g} % FS, bias error vs analytic <= "
            f"{errs['bias_max_error_pct_fs']:.3g} % FS; training {res.wall_s:.1f} s (its share of its batch)")
    wall_s = time.perf_counter() - start
    dist = distribution([r["final_test_accuracy"] for r in rows], ideal_test)
    return {"seed": int(seed), "mismatch": dict(base.mismatch_model.as_dict()),
            "mismatch_scale": None if mismatch_scale is None else float(mismatch_scale),
            "mismatch_parts": list(base.mismatch_parts), "assumptions": assumptions(trims, cal_conditions, base),
            "trims": trims, "temp_C": float(base.temp_C),
            "cal_temp_C": None if trims not in CALIBRATED_MODES else float(
                base.temp_C if cal_conditions is None else cal_conditions.temp_C),
            "trim_design": None if design is None else {
                "dacs": design.as_dict(),
                "cost": design.cost(NEURON_TRIM_INPUT_OHM[base.neuron])},
            "distribution": dist, "rows": rows,
            "extraction_wall_s_total": float(sum(r["extraction_wall_s"] for r in rows)),
            "train_wall_s_total": float(sum(r["train_wall_s"] for r in rows)),
            "train_batches": [len(g) for g in groups],
            "workers": workers, "wall_s": wall_s}


CSV_COLUMNS = ("chip", "final_train_accuracy", "final_test_accuracy", "best_test_accuracy",
               "quadratic_fit_max_residual_pct_fs", "bias_max_error_pct_fs", "input_offset_x0_max_pct_fs",
               "extraction_wall_s", "extractions_cached", "train_wall_s")


#: Extra columns of a run whose nodes were calibrated (calibration.calibration_summary).
CALIBRATION_COLUMNS = ("trims_out_of_range", "neuron_residual_y_max", "ys_residual_V_max", "dw_residual_V_max",
                       "x_residual_V_max")


def chips_csv(section: dict) -> str:
    cols = CSV_COLUMNS + (CALIBRATION_COLUMNS if section.get("cal_temp_C") is not None else ())
    lines = [",".join(cols)]
    for r in section["rows"]:
        lines.append(",".join(f"{r[c]:.6g}" if isinstance(r[c], float) else str(r[c]) for c in cols))
    return "\n".join(lines) + "\n"


def distribution_lines(section: dict) -> list[str]:
    d = section["distribution"]
    scale = section["mismatch_scale"]
    return [f"{d['n_chips']} chips (seed {section['seed']}, Pelgrom sigma x {'as given' if scale is None else f'{scale:g}'} on "
            f"{'+'.join(section['mismatch_parts'])}): test accuracy median {100 * d['median_test_accuracy']:.2f} %, "
            f"10th percentile {100 * d['p10_test_accuracy']:.2f} %, range {100 * d['min_test_accuracy']:.2f} .. "
            f"{100 * d['max_test_accuracy']:.2f} %; {d['n_within']}/{d['n_chips']} within {d['within_points']:g} "
            f"points of the ideal {100 * d['ideal_test_accuracy']:.2f} %",
            f"  at {section.get('temp_C', 27.0):g} C; trims: {section.get('trims', 'nominal')}"
            + ("" if section.get("cal_temp_C") is None else f", calibrated at {section['cal_temp_C']:g} C; "
               f"{sum(r['trims_out_of_range'] for r in section['rows'])} trims out of their DAC's range"),
            f"  extraction {section['extraction_wall_s_total']:.1f} s, training {section['train_wall_s_total']:.1f} s "
            "in total"]
