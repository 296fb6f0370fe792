"""Where along the feedback's signal path a write's error is made: a stage budget of two co-simulations.

The same co-simulation twice, with ``probe_stages``: at the sample time under study and at a slower one at which
every stage settles. Each recorded stage (the neuron's output, then the feedback block's
:attr:`circuits.registry.Block.stage_probes`, in signal order) gets its lateness: the RMS of its value at the fast
sample points against its value at the slow run's, over its own settled range. That figure carries its inputs' lag,
scaled by the stage's slope (a squarer doubles its input's near |y| = 1), so each stage also gets its own lag: its DC
transfer, fitted on the settled run's samples (output against the inputs its StageProbe names), applied to its inputs
at the fast points gives what a stage without lag of its own would output there; the RMS difference is its own lag.
Read along the path, the stages whose own figure is large are the ones that lag.

The writes split the same way: the settling part (fast against slow circuit, over the analytic range), the write's
own settling from the stages that feed it (``StageProbe.feeds``), and the static part (the slow circuit against the
analytic writes); and the bias write's share that the neuron's y alone makes (the analytic update on the circuit's y,
eqs 11-12) at both sample times.

A stage's figure is against the same circuit settled, not against its analytic function: it says how late the
stage is, not how right. It is only as good as the slow run's settling: its unsettled samples are reported beside it.
"""

from __future__ import annotations

import numpy as np

from circuits.errors import InputError
from circuits.feedback_contract import analytic_dw
from cosim.cosimulation.waveform import compare

#: What a stage budget leaves out, said beside its figures.
LEAVES_OUT = ("a stage's figure is its lateness against the same circuit at the slower sample time, not its error "
              "against its analytic function; the slow run's own unsettled samples bound how far it can be trusted; "
              "an own figure rests on a polynomial fit of the stage's DC transfer over the settled run's samples "
              "(its residual is given), extended along its tangent where a fast input goes beyond their range (those "
              "samples are counted)")

#: Configuration fields two runs of one budget may differ in.
_MAY_DIFFER = ("t_sample",)


def check_pair(fast, settled) -> None:
    """Refuse a pair that is not one co-simulation at two sample times, the second slower, both probed."""
    if not fast.stages or not settled.stages:
        raise InputError("both co-simulations must record their stages (probe_stages)", "probe_stages")
    a, b = fast.config.__dict__, settled.config.__dict__
    differ = sorted(k for k in a if k not in _MAY_DIFFER and a[k] != b[k])
    if differ:
        raise InputError(f"the settled run must be the same co-simulation at another sample time; it differs in "
                         f"{', '.join(differ)}", "settled")
    if not settled.config.t_sample_s > fast.config.t_sample_s:
        raise InputError(f"must be slower than the run's {fast.config.t_sample_s:g} s per sample, got "
                         f"{settled.config.t_sample_s:g} s", "settled_t_sample")
    if fast.config.read.noise:
        raise InputError("needs a noiseless read: the read noise of two runs at two sample times differs, and would "
                         "count as lateness", "noise")
    if not np.array_equal(fast.stream["I_read_A"], settled.stream["I_read_A"]):
        raise InputError("the settled run must read the same stream", "settled")


def _column(result, key: str) -> np.ndarray:
    return np.array([s[key] for s in result.samples], float)


def _rms_over(difference: np.ndarray, span: float) -> float:
    """RMS of ``difference`` over ``span`` (NaN for a zero span: nothing to normalise by)."""
    return float(np.sqrt(np.mean(difference ** 2)) / span) if span > 0 else float("nan")


def _lateness(fast: np.ndarray, settled: np.ndarray) -> float:
    return _rms_over(fast - settled, float(np.ptp(settled)))


def y_share_nrmse(result) -> float:
    """The bias write's NRMSE that the circuit's y alone gives: the analytic update (eqs 11-12) on the sampled y_circuit
    and the stream's Y, at the feedback's write scale, against the analytic bias write."""
    fv = result.feedback_values
    Y = _column(result, "Y")
    from_y = fv["i_write_per_dw_a"] * analytic_dw(fv["eta_lambda_half"], _column(result, "y_circuit"), Y)
    return compare(from_y, _column(result, "i_write_analytic_A")).nrmse


def _signal(result, name: str) -> np.ndarray:
    """A stage's input at the sample points: an earlier stage's voltage, or "target" (the stream's Y)."""
    return _column(result, "Y") if name == "target" else _column(result, f"stage_{name}_V")


def _terms(inputs: list[np.ndarray], centre: list[tuple[float, float]]) -> np.ndarray:
    """The terms of a stage's DC transfer: one input up to its cube; several, each up to its square and every
    product of two (inputs centred and scaled by the settled run's mean and spread, for a well-posed fit)."""
    z = [(u - m) / s for u, (m, s) in zip(inputs, centre)]
    cols = [np.ones_like(z[0])]
    cols += [u ** k for u in z for k in ((1, 2, 3) if len(z) == 1 else (1, 2))]
    cols += [z[i] * z[j] for i in range(len(z)) for j in range(i + 1, len(z))]
    return np.column_stack(cols)


def _transfer(coef: np.ndarray, inputs: list[np.ndarray], centre: list, lo: list, hi: list) -> np.ndarray:
    """The fitted transfer at ``inputs``: the polynomial inside the settled run's range of each input, extended along
    its tangent beyond it (a polynomial fitted over a range is no guide outside it, where a fast run's inputs can
    swing during a transient; the tangent keeps the stage's gain there)."""
    clipped = [np.clip(u, a, b) for u, a, b in zip(inputs, lo, hi)]
    value = _terms(clipped, centre) @ coef
    for k, (u, c) in enumerate(zip(inputs, clipped)):
        if np.any(u != c):
            h = 1e-6 * (centre[k][1] or 1.0)
            bumped = [c2 + h if j == k else c2 for j, c2 in enumerate(clipped)]
            value = value + (_terms(bumped, centre) @ coef - _terms(clipped, centre) @ coef) / h * (u - c)
    return value


def _own(out_f: np.ndarray, out_s: np.ndarray, ins_f: list, ins_s: list, span: float) -> dict:
    """Fit the output's DC transfer on the settled samples (:func:`_terms` of its inputs) and apply it at the fast
    ones (:func:`_transfer`): ``own`` RMS(fast output - the fit at the fast inputs) / span, ``fit_residual`` the same
    on the settled run, ``outside`` the fast samples with an input beyond the settled run's range."""
    centre = [(float(np.mean(u)), float(np.std(u)) or 1.0) for u in ins_s]
    coef, *_ = np.linalg.lstsq(_terms(ins_s, centre), out_s, rcond=None)
    lo, hi = [float(np.min(u)) for u in ins_s], [float(np.max(u)) for u in ins_s]
    outside = np.zeros(len(out_f), bool)
    for u, a, b in zip(ins_f, lo, hi):
        outside |= (u < a) | (u > b)
    return {"own": _rms_over(out_f - _transfer(coef, ins_f, centre, lo, hi), span),
            "fit_residual": _rms_over(out_s - _terms(ins_s, centre) @ coef, span), "outside": int(np.sum(outside))}


def own_lateness(fast, settled, stage: dict) -> dict | None:
    """A stage's own lag, apart from what its inputs bring: its DC transfer is fitted on the settled run (output
    against its inputs' settled values, :func:`_terms`), and applied to its inputs at the fast sample points: what a
    stage without lag of its own would give there. ``own``: RMS(fast output - that) over the settled range;
    ``fit_residual``: the same on the settled run itself (how well the fit describes the stage: the own figure's
    floor). None for a stage whose inputs are not recorded."""
    if not stage["inputs"]:
        return None
    out_s = _column(settled, stage["column"])
    return _own(_column(fast, stage["column"]), out_s, [_signal(fast, n) for n in stage["inputs"]],
                [_signal(settled, n) for n in stage["inputs"]], float(np.ptp(out_s)))


def write_feeds(stages: list[dict], write: str, k: int | None) -> list[str]:
    """The stages that drive a write: ``write`` "bias", or "input" with ``k`` its number among the run's inputs
    (1-based): a stage feeding "inputs" (shared by every input) or "input_<k>"."""
    wanted = {"bias"} if write == "bias" else {"inputs", f"input_{k}"}
    return [st["name"] for st in stages if wanted & set(st.get("feeds", ()))]


def write_own(fast, settled, feeds: list[str], circuit: str, span: float, x=None) -> dict | None:
    """A write's own lag, as :func:`own_lateness` does it for a stage, from the stages that feed it (and, for an input
    fed by a stage every input shares, its x from the stream: the cell multiplies the two); over ``span``."""
    if not feeds:
        return None
    ins_f = [_signal(fast, n) for n in feeds] + ([] if x is None else [x])
    ins_s = [_signal(settled, n) for n in feeds] + ([] if x is None else [x])
    return _own(_column(fast, circuit), _column(settled, circuit), ins_f, ins_s, span)


def _own_fields(own: dict | None) -> dict:
    """A budget row's own-lag fields (None each where there is no own figure)."""
    return {"own_lateness": None if own is None else own["own"],
            "fit_residual": None if own is None else own["fit_residual"],
            "samples_outside_fit": None if own is None else own["outside"]}


def stage_budget(fast, settled) -> dict:
    """The stage budget of ``fast`` (a probed co-simulation) against ``settled`` (the same at a slower sample time):
    each stage's range (settled, V) and lateness; each write's NRMSE, its settling and static parts; the y share."""
    check_pair(fast, settled)
    stages = []
    for st in fast.stages:
        s = _column(settled, st["column"])
        stages.append({"name": st["name"], "description": st["description"], "nodes": st["nodes"],
                       "inputs": st["inputs"], "settled_range_V": float(np.ptp(s)),
                       "lateness": _lateness(_column(fast, st["column"]), s),
                       **_own_fields(own_lateness(fast, settled, st))})
    writes = [("bias", "i_write_circuit_A", "i_write_analytic_A")]
    writes += [(f"input_{m}", f"i_write_input_{m}_circuit_A", f"i_write_input_{m}_analytic_A")
               for m in fast.config.inputs]
    rows = []
    for k, (name, circuit, analytic) in enumerate(writes):
        a, c_fast, c_slow = _column(fast, analytic), _column(fast, circuit), _column(settled, circuit)
        span = float(np.ptp(a))
        feeds = write_feeds(fast.stages, "bias" if k == 0 else "input", k or None)
        # an input fed by a stage every input shares (the steering line) multiplies it by its own x
        shared = k > 0 and not any(f"input_{k}" in st.get("feeds", ()) for st in fast.stages)
        x = np.asarray(fast.stream["x_input"][name[len("input_"):]], float) if shared else None
        rows.append({"name": name, "analytic_range_A": span, "nrmse": _rms_over(c_fast - a, span),
                     "settling_nrmse": _rms_over(c_fast - c_slow, span), "static_nrmse": _rms_over(c_slow - a, span),
                     "fed_by": feeds + (["x"] if shared else []),
                     **_own_fields(write_own(fast, settled, feeds, circuit, span, x))})
    return {"t_sample_s": fast.config.t_sample_s, "settled_t_sample_s": settled.config.t_sample_s,
            "iterations": [fast.config.start, fast.config.stop],
            "settled_unsettled_samples": settled.metrics["settling_margin_s"]["samples_unsettled"],
            "stages": stages, "writes": rows,
            "y_share_nrmse": y_share_nrmse(fast), "settled_y_share_nrmse": y_share_nrmse(settled),
            "normalised": "a stage's lateness: RMS(fast - settled) over its settled range; its own lateness: RMS(fast - "
                          "its settled DC transfer fitted on the settled run, applied to its inputs at the fast "
                          "points) over the same range; a write's: over its analytic range (the co-simulation's NRMSE)",
            "leaves_out": LEAVES_OUT}


def budget_lines(budget: dict) -> list[str]:
    """The budget as printable lines, stages in signal order, then the writes."""
    t, ts = budget["t_sample_s"] * 1e9, budget["settled_t_sample_s"] * 1e9
    out = [f"stage budget at {t:g} ns per sample against {ts:g} ns (settled run: "
           f"{budget['settled_unsettled_samples']} unsettled samples); lateness = RMS(at {t:g} ns - at {ts:g} ns) "
           "over the settled range:"]
    out[-1] += (" own = what the stage adds to what its inputs bring (its DC transfer fitted on the settled run, +- the "
                "fit's residual; beyond the settled inputs' range the fit goes on along its tangent):")
    out += [f"  {s['name']:<18} {s['lateness']:.3f}   own {_own_text(s):<15} (range {s['settled_range_V'] * 1e3:.3g} mV; "
            f"{s['description']}{'; from ' + ', '.join(s['inputs']) if s['inputs'] else ''})" for s in budget["stages"]]
    out.append(f"  writes (over the analytic range): NRMSE = settling part (at {t:g} vs {ts:g} ns) with static part "
               f"(at {ts:g} ns vs analytic); own = the settling the write's last stage adds to what feeds it")
    out += [f"  {w['name']:<18} {w['nrmse']:.3f}   settling {w['settling_nrmse']:.3f}, static {w['static_nrmse']:.3f}"
            + (f"; own {_own_text(w)} (from {', '.join(w['fed_by'])})"
               if w["fed_by"] else "") for w in budget["writes"]]
    out.append(f"  the bias write the circuit's y alone gives: {budget['y_share_nrmse']:.3f} "
               f"({budget['settled_y_share_nrmse']:.3f} at {ts:g} ns)")
    out.append(f"  leaves out: {budget['leaves_out']}")
    return out


def _own_text(stage: dict) -> str:
    if stage["own_lateness"] is None:
        return "-"
    beyond = f", {stage['samples_outside_fit']} beyond its range" if stage["samples_outside_fit"] else ""
    return f"{stage['own_lateness']:.3f} +- {stage['fit_residual']:.3f}{beyond}"


def budget_csv_rows(budget: dict) -> list[dict]:
    """One row per stage and per write, for stage_budget.csv."""
    def own(row):
        return {k: "" if row[k] is None else row[k] for k in ("own_lateness", "fit_residual", "samples_outside_fit")}

    blank = {"nrmse": "", "settling_nrmse": "", "static_nrmse": ""}
    rows = [{"kind": "stage", "name": s["name"], "lateness": s["lateness"], **own(s), "inputs": " ".join(s["inputs"]),
             **blank, "settled_range": s["settled_range_V"], "unit": "V"} for s in budget["stages"]]
    rows += [{"kind": "write", "name": w["name"], "lateness": "", **own(w), "inputs": " ".join(w["fed_by"]),
              **{k: w[k] for k in blank}, "settled_range": w["analytic_range_A"], "unit": "A"}
             for w in budget["writes"]]
    return rows


def write_files(budget: dict, out) -> list:
    """stage_budget.json, stage_budget.csv and stage_budget.png (each stage's lateness along the path, then the
    writes' settling and static parts) under ``out``."""
    import csv
    import io
    from pathlib import Path

    from cosim.output.files import atomic_write_text, write_json
    from cosim.output.plotting import new_figure, save_figure

    out = Path(out)
    paths = [out / "stage_budget.json", out / "stage_budget.csv"]
    write_json(paths[0], budget)
    rows = budget_csv_rows(budget)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(paths[1], buf.getvalue())
    fig, (ax, ax2) = new_figure(1, 2, size=(10, 3.6))
    names = [s["name"] for s in budget["stages"]]
    x = np.arange(len(names))
    ax.bar(x - 0.2, [s["lateness"] for s in budget["stages"]], 0.4, label="lateness")
    ax.bar(x + 0.2, [np.nan if s["own_lateness"] is None else s["own_lateness"] for s in budget["stages"]], 0.4,
           label="its own (fit on the settled run)")
    ax.legend(fontsize=7)
    ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("lateness (RMS over settled range)")
    t, ts = budget["t_sample_s"] * 1e9, budget["settled_t_sample_s"] * 1e9
    ax.set_title(f"stages at {t:g} ns against {ts:g} ns per sample", fontsize=9)
    writes = [w["name"] for w in budget["writes"]]
    x = np.arange(len(writes))
    ax2.bar(x - 0.27, [w["settling_nrmse"] for w in budget["writes"]], 0.27, label="settling part")
    ax2.bar(x, [np.nan if w["own_lateness"] is None else w["own_lateness"] for w in budget["writes"]], 0.27,
            label="its own settling (from what feeds it)")
    ax2.bar(x + 0.27, [w["static_nrmse"] for w in budget["writes"]], 0.27, label="static part")
    ax2.plot(x, [w["nrmse"] for w in budget["writes"]], "k_", ms=20, label="NRMSE")
    ax2.set_xticks(x, writes, fontsize=8)
    ax2.set_ylabel("over the analytic range")
    ax2.legend(fontsize=7)
    ax2.set_title("writes", fontsize=9)
    paths.append(save_figure(fig, out / "stage_budget.png"))
    return paths
