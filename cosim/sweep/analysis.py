"""Results of a sweep: rows, results.csv / results.json, plots, Monte-Carlo statistics, best point."""

from __future__ import annotations

import csv
import io
import math
import re
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from circuits.conditions import CONDITION_UNITS
from circuits.params import parse_number, spice_number

from cosim.output.files import atomic_write_text, write_json
from circuits.errors import InputError


def _with_conditions(command: str, conditions: dict) -> str:
    from circuits.conditions import Conditions

    return " ".join([command, *Conditions.from_mapping(conditions).cli_args()])


def axis_unit(target, name: str) -> str:
    """The unit of a swept axis: a target parameter's, or an operating condition's (temp_C, corner)."""
    return CONDITION_UNITS[name] if name in CONDITION_UNITS else target.param(name).unit


def axis_text(value) -> str:
    """A swept value as text: numbers as SPICE numbers, names (the corner axis) as they are."""
    return value if isinstance(value, str) else spice_number(value)

PERCENTILES = (1, 5, 50, 95, 99)


def available_metrics(records: Sequence[dict | None]) -> list[str]:
    names: dict[str, None] = {}
    for r in records:
        if r and r["status"] == "ok":
            for k in r.get("metrics", {}):
                names.setdefault(k, None)
    return list(names)


def check_metrics(run, names: Sequence[str], what: str = "metric", field: str | None = None) -> None:
    """Refuse metric names that no successful point produced (listing the ones that exist)."""
    have = available_metrics(run.records)
    if not have:
        return  # nothing succeeded: nothing to check against (the summary says so)
    unknown = [m for m in names if m not in have]
    if unknown:
        raise InputError(f"{what} {', '.join(repr(m) for m in unknown)} not produced by "
                         f"{run.spec.label}; available: {', '.join(have)}", field)


def selected_metrics(run) -> list[str]:
    if run.spec.metrics:
        check_metrics(run, run.spec.metrics)
        return list(run.spec.metrics)
    return available_metrics(run.records)


def _value(record: dict | None, metric: str) -> float:
    if not record or record["status"] != "ok":
        return math.nan
    v = record.get("metrics", {}).get(metric)
    return math.nan if v is None else float(v)


def rows(run, metrics: Sequence[str]) -> list[dict]:
    out = []
    for p, key, r in zip(run.points, run.keys, run.records):
        row = {"point": p.index}
        if run.spec.montecarlo:
            row.update(sample=p.sample, seed=p.seed)
        row.update(p.swept)
        for m in metrics:
            row[m] = _value(r, m)
        row.update(checks_ok=(r or {}).get("checks_ok"), status=(r or {}).get("status", "not_run"),
                   error=((r or {}).get("error") or "").strip().splitlines()[0][:300]
                   if (r or {}).get("error") else "",
                   wall_s=(r or {}).get("wall_s"), cached=(r or {}).get("cached"), key=key)
        out.append(row)
    return out


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.10g}"
    return str(v)


def metric_units(run, metrics: Sequence[str] | None = None) -> dict[str, str]:
    """Each metric's unit as the successful points reported it (``metrics``: only these)."""
    units: dict[str, str] = {}
    for r in run.records:
        if r and r["status"] == "ok":
            units.update(r.get("units", {}))
    return units if metrics is None else {k: v for k, v in units.items() if k in metrics}


def column_units(run, metrics: Sequence[str]) -> dict[str, str]:
    """The unit of every results.csv column that has one: swept parameters (the target's), metrics
    (as the points reported them), wall_s."""
    target = run.spec.target()
    units = {a.name: axis_unit(target, a.name) for a in run.spec.axes}
    units.update(metric_units(run, metrics))
    units["wall_s"] = "s"
    return {k: v for k, v in units.items() if v}


def csv_text(table: list[dict], units: dict[str, str] | None = None) -> str:
    """The table as CSV; a column with a unit in ``units`` is headed ``name [unit]``."""
    if not table:
        return ""
    units = units or {}
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([f"{k} [{units[k]}]" if k in units else k for k in table[0]])
    for row in table:
        writer.writerow([_fmt(v) for v in row.values()])
    return buf.getvalue()


# --------------------------------------------------------------- Monte-Carlo statistics

def distribution(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {"n": 0}
    stats = {"n": int(v.size), "mean": float(v.mean()), "sigma": float(v.std(ddof=1)) if v.size > 1 else 0.0,
             "min": float(v.min()), "max": float(v.max())}
    for q in PERCENTILES:
        stats[f"p{q}"] = float(np.percentile(v, q))
    return stats


def montecarlo_stats(run, metrics: Sequence[str]) -> list[dict]:
    """Per swept point (one group if nothing is swept): distribution of each metric and yield."""
    mc = run.spec.montecarlo
    if not mc:
        return []
    check_metrics(run, [y.metric for y in mc.yields], "yield metric")
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(run.points):
        groups.setdefault(tuple(sorted(p.swept.items())), []).append(i)
    out = []
    for swept, idx in groups.items():
        recs = [run.records[i] for i in idx]
        entry = {"swept": dict(swept), "samples": len(idx),
                 "failed": sum(1 for r in recs if not r or r["status"] != "ok"),
                 "metrics": {m: distribution(np.array([_value(r, m) for r in recs])) for m in metrics}}
        if mc.yields:
            per = {}
            passing = np.ones(len(recs), dtype=bool)
            for y in mc.yields:
                values = np.array([_value(r, y.metric) for r in recs])
                ok = np.array([y.ok(v) for v in values])
                passing &= ok
                per[y.metric] = {"spec": y.text(), "yield": float(ok.mean())}
                loose = _one_sided_passes(y, values)
                if loose:
                    per[y.metric]["note"] = loose
            entry["yield"] = {"overall": float(passing.mean()), "per_metric": per,
                              "note": "failed samples count as out of spec"}
        out.append(entry)
    return out


def mc_yield_line(document: dict) -> str:
    """One line of a Monte-Carlo sweep's results.json (:func:`results_document`): its yield and the median
    of every yield metric, for the first swept point, with the mismatch it was run at."""
    spec = document["spec"]["montecarlo"]
    entry = document["montecarlo"][0]
    units = document.get("units", {})
    y = entry.get("yield")
    if y is None:
        return f"{entry['samples']} Monte-Carlo samples, no yield spec"
    parts = [f"{100 * v['yield']:.0f} % {v['spec']} (median {entry['metrics'][m]['p50']:.3g} {units.get(m, '')})"
             .replace(" 1)", ")") for m, v in y["per_metric"].items()]
    trims = _trim_wording(document["spec"])
    return (f"yield {100 * y['overall']:.0f} % of {entry['samples']} samples ({entry['failed']} failed), Pelgrom A_VT "
            f"{spec['avt_n']:g} mV um, A_beta {spec['abeta_n']:g} % um{trims}: " + "; ".join(parts))


def _trim_wording(spec: dict) -> str:
    """", TRIMS" for a sweep of a block that words its trims (Block.trim_wording), else "": the block says how
    its fixed values set them."""
    if spec.get("target", "block") != "block":
        return ""
    from circuits.registry import get_block

    block = get_block(spec["name"])
    return f", {block.trim_wording(spec.get('fixed', {}))}" if block.trim_wording else ""


def _one_sided_passes(y, values: np.ndarray) -> str:
    """A one-sided spec on a metric that takes both signs (an offset) passes samples far out on the
    unbounded side: say how many passed beyond the mirrored bound, and the two-sided form."""
    if (y.min is None) == (y.max is None):
        return ""
    v = values[np.isfinite(values)]
    if y.max is not None and y.max > 0:
        far = int(np.sum(v < -y.max))
        if far:
            return (f"one-sided: {far} sample(s) below -{y.max:g} pass; for a two-sided limit write "
                    f"'|{y.metric}|<={y.max:g}' or '-{y.max:g}<={y.metric}<={y.max:g}'")
    if y.min is not None and y.min < 0:
        far = int(np.sum(v > -y.min))
        if far:
            return (f"one-sided: {far} sample(s) above {-y.min:g} pass; for a two-sided limit write "
                    f"'|{y.metric}|<={-y.min:g}'")
    return ""


# --------------------------------------------------------------- best point

_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_:]*)\s*(<=|>=|<|>)\s*(\S+)\s*$")
_OPS = {"<=": np.less_equal, ">=": np.greater_equal, "<": np.less, ">": np.greater}


def parse_constraint(text: str, field: str = "best") -> tuple[str, str, float]:
    """``METRIC<=X`` (or >=, <, >) as (metric, operator, finite X); ``field`` names the setting
    (best, yield) in the error."""
    m = _CONSTRAINT.match(text)
    if not m:
        raise InputError(f"{text!r}: expected METRIC<=X, METRIC>=X, METRIC<X or METRIC>X "
                         "(X a number, SPICE suffixes allowed, e.g. 'max_deviation_pct<=3')", field)
    name, op, raw = m.groups()
    try:
        return name, op, parse_number(raw, name)
    except InputError as exc:
        raise InputError(str(exc), field) from None


def check_requested_metrics(spec, constraints: Sequence[str] = (), objective: str | None = None,
                            maximize: bool = False) -> None:
    """Before anything runs: every metric a spec, a constraint, a yield or an objective names must
    be one the target reports (when the target knows its metrics beforehand, as the cosim target
    does; a block's are known only from its characterization) or, for an objective, a swept axis."""
    target = spec.target()
    known = getattr(target, "metric_names", None)
    if known is None:
        return
    have = set(known())
    listing = ", ".join(sorted(have))

    def need(names, field, what):
        unknown = [n for n in names if n not in have]
        if unknown:
            raise InputError(f"{what} {', '.join(map(repr, unknown))} is not reported by {spec.label}; "
                             f"available: {listing}", field)

    need(spec.metrics, "metrics", "metric")
    need([n for n, _, _ in (parse_constraint(c) for c in constraints)], "best", "metric")
    if spec.montecarlo is not None:
        need([y.metric for y in spec.montecarlo.yields], "yield_spec", "yield metric")
    if objective is not None and objective not in {a.name for a in spec.axes}:
        need([objective], "maximize" if maximize else "minimize", "objective")


def select_best(run, constraints: Sequence[str], objective: str, maximize: bool = False) -> dict | None:
    """The successful point that meets every constraint with the smallest (largest) objective; the
    objective may be a metric or a swept parameter (e.g. the smallest read__v_source that meets
    'i_write_nrmse<=0.05')."""
    parsed = [parse_constraint(c) for c in constraints]
    swept = {a.name for a in run.spec.axes}
    check_metrics(run, [n for n, _, _ in parsed], "metric", "best")
    if objective not in swept:
        check_metrics(run, [objective], "objective", "maximize" if maximize else "minimize")
    best, best_value = None, None
    for p, r in zip(run.points, run.records):
        if not r or r["status"] != "ok":
            continue
        if not all(_OPS[op](_value(r, n), x) for n, op, x in parsed):
            continue
        v = float(p.swept[objective]) if objective in swept else _value(r, objective)
        if not math.isfinite(v):
            continue
        if best is None or (v > best_value if maximize else v < best_value):
            best, best_value = (p, r), v
    if best is None:
        return None
    p, r = best
    target = run.spec.target()
    return {"point": p.index, "sample": p.sample, "seed": p.seed, "swept": p.swept,
            "objective": {"metric": objective, "value": best_value,
                          "sense": "max" if maximize else "min"},
            "constraints": list(constraints), "metrics": r["metrics"], "values": p.values,
            "conditions": p.conditions, "command": _with_conditions(target.render_command(p.values), p.conditions)}


# --------------------------------------------------------------- plots

def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


#: Below this many metrics the plots are drawn in this process (forking costs more than it saves).
PARALLEL_PLOTS_FROM = 4
_PLOT_RUN = None  # the run a forked plot worker draws from (inherited, never pickled)


def _plot_worker(args) -> list[str]:
    metrics, plot_dir, all_views = args
    return [str(p) for p in _write_plots_of(_PLOT_RUN, metrics, Path(plot_dir), all_views)]


def write_plots(run, metrics: Sequence[str], plot_dir: Path, workers: int | None = None,
                all_views: bool = False) -> list[Path]:
    """The sweep's plots (one or more per metric: :func:`_write_plots_of`; ``all_views``: on a
    two-axis grid also each metric against the second axis, which the heat map and the first
    axis' curves already show). With several metrics they are drawn in forked processes,
    ``workers`` of them (default: the CPUs this process may use, at most 4): drawing is CPU-bound
    matplotlib work, 60-170 ms a figure."""
    global _PLOT_RUN
    import multiprocessing
    import os

    metrics = list(metrics)
    pareto = [] if run.spec.montecarlo else _pareto_plots(run, metrics, plot_dir)  # over all the metrics, once
    if workers is None:
        workers = min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    workers = max(1, min(workers, len(metrics)))
    # Fork only a single-threaded process: a lock another thread holds would stay locked in the child.
    import threading

    if (workers == 1 or len(metrics) < PARALLEL_PLOTS_FROM or threading.active_count() > 1
            or "fork" not in multiprocessing.get_all_start_methods()):
        return pareto + _write_plots_of(run, metrics, plot_dir, all_views)
    import cosim.output.plotting  # noqa: F401  (matplotlib imported once, before the fork)

    chunks = [(metrics[k::workers], str(plot_dir), all_views) for k in range(workers)]
    _PLOT_RUN = run
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            done = pool.map(_plot_worker, chunks)
    finally:
        _PLOT_RUN = None
    return pareto + [Path(f) for files in done for f in files]


def _write_plots_of(run, metrics: Sequence[str], plot_dir: Path, all_views: bool = False) -> list[Path]:
    from cosim.output.plotting import axis_label, new_figure, save_figure

    files: list[Path] = []
    spec = run.spec
    units = metric_units(run)
    target = spec.target()
    punit = {a.name: axis_unit(target, a.name) for a in spec.axes}
    yields = {y.metric: y for y in spec.montecarlo.yields} if spec.montecarlo else {}
    if spec.montecarlo:
        groups: dict[tuple, list[int]] = {}
        for i, p in enumerate(run.points):
            groups.setdefault(tuple(sorted(p.swept.items())), []).append(i)
        for m in metrics:
            fig, ax = new_figure()
            for swept, idx in list(groups.items())[:8]:
                v = np.array([_value(run.records[i], m) for i in idx])
                v = v[np.isfinite(v)]
                if v.size:
                    name = ", ".join(f"{k}={axis_text(x)}" for k, x in swept) or "samples"
                    ax.hist(v, bins=min(40, max(5, v.size // 4)), alpha=0.6,
                            label=f"{name} (mean {v.mean():.4g}, sigma {v.std(ddof=1) if v.size > 1 else 0:.3g})")
            y = yields.get(m)
            for bound, side in ((y.min, "min"), (y.max, "max")) if y else ():
                if bound is not None:  # the spec limits the yield counts against
                    ax.axvline(bound, color="tab:red", ls="--", lw=1.2, label=f"spec {side} {bound:g}")
            ax.set_xlabel(axis_label(m, units.get(m), ax.xaxis))
            ax.set_ylabel("samples")
            ax.set_title(f"{spec.label}: Monte-Carlo mismatch, {len(run.points)} samples")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
            files.append(save_figure(fig, plot_dir / f"{_safe(m)}_hist.png", dpi=100, curves_csv=True))
        return files
    axes = spec.axes
    for m in metrics:
        y = np.array([_value(r, m) for r in run.records])
        line_axes = axes if all_views or len(axes) != 2 or spec.method != "grid" else axes[:1]
        for axis in line_axes:
            x = np.array([p.swept[axis.name] for p in run.points])
            fig, ax = new_figure()
            others = [a for a in axes if a.name != axis.name]
            if spec.method == "grid" and len(others) == 1:  # one curve per value of the other axis
                other = others[0]
                for ov in other.grid_values():
                    sel = np.array([p.swept[other.name] == ov for p in run.points])
                    order = np.argsort(x[sel])
                    ax.plot(x[sel][order], y[sel][order], "o-", label=f"{other.name}={axis_text(ov)}")
                ax.legend(fontsize=8)
            elif spec.method == "grid" and not others:
                order = np.argsort(x)
                ax.plot(x[order], y[order], "o-")
            else:
                ax.plot(x, y, "o", alpha=0.7)
            if axis.kind == "log":
                ax.set_xscale("log")
            ax.set_xlabel(axis_label(axis.name, punit.get(axis.name), ax.xaxis))
            ax.set_ylabel(axis_label(m, units.get(m), ax.yaxis))
            ax.set_title(f"{spec.label}: {m} vs {axis.name}")
            files.append(save_figure(fig, plot_dir / f"{_safe(m)}_vs_{_safe(axis.name)}.png", dpi=100, curves_csv=True))
        if len(axes) == 2:
            a1, a2 = axes
            fig, ax = new_figure()
            if spec.method == "grid":
                g1, g2 = a1.grid_values(), a2.grid_values()
                grid = np.full((len(g2), len(g1)), np.nan)
                for p, v in zip(run.points, y):
                    grid[g2.index(p.swept[a2.name]), g1.index(p.swept[a1.name])] = v
                im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
                ax.set_xticks(range(len(g1)), [axis_text(v) for v in g1], rotation=45)
                ax.set_yticks(range(len(g2)), [axis_text(v) for v in g2])
                for (j, i), v in np.ndenumerate(grid):
                    if np.isfinite(v) and grid.size <= 100:
                        ax.text(i, j, f"{v:.3g}", ha="center", va="center", fontsize=7, color="w")
            else:
                x1 = np.array([p.swept[a1.name] for p in run.points])
                x2 = np.array([p.swept[a2.name] for p in run.points])
                im = ax.scatter(x1, x2, c=y, cmap="viridis", s=60)
                if a1.kind == "log":
                    ax.set_xscale("log")
                if a2.kind == "log":
                    ax.set_yscale("log")
            bar = fig.colorbar(im, ax=ax)
            bar.set_label(axis_label(m, units.get(m), bar.ax.yaxis))
            if spec.method == "grid":  # the ticks are the grid values, already in SPICE notation
                ax.set_xlabel(f"{a1.name} [{punit[a1.name]}]" if punit.get(a1.name) else a1.name)
                ax.set_ylabel(f"{a2.name} [{punit[a2.name]}]" if punit.get(a2.name) else a2.name)
            else:
                ax.set_xlabel(axis_label(a1.name, punit.get(a1.name), ax.xaxis))
                ax.set_ylabel(axis_label(a2.name, punit.get(a2.name), ax.yaxis))
            ax.set_title(f"{spec.label}: {m}")
            files.append(save_figure(fig, plot_dir / f"{_safe(m)}_heatmap.png", dpi=100))
    return files


#: The energy metric a Pareto plot sets against every error metric (cosim target).
PARETO_ENERGY = "energy_per_sample_J"


def pareto_front(cost, error) -> np.ndarray:
    """Indices of the points no other point beats in both (lower is better in each; NaN points are
    never on the front), in order of increasing cost."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    front, best = [], math.inf
    for i in ok[np.lexsort((error[ok], cost[ok]))]:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, int)


def _pareto_plots(run, metrics: Sequence[str], plot_dir: Path) -> list[Path]:
    """When energy per sample and an NRMSE are both metrics: energy against each NRMSE, every point,
    its Pareto front joined (the points no other beats in both)."""
    from cosim.output.plotting import axis_label, new_figure, save_figure

    if PARETO_ENERGY not in metrics:
        return []
    units = metric_units(run)
    files = []
    energy = np.array([_value(r, PARETO_ENERGY) for r in run.records])
    for m in [m for m in metrics if m.endswith("_nrmse")]:
        error = np.array([_value(r, m) for r in run.records])
        front = pareto_front(energy, error)
        if not front.size:
            continue
        fig, ax = new_figure()
        ax.plot(error, energy, "o", alpha=0.5, label="points")
        ax.plot(error[front], energy[front], "s-", color="C3", label=f"Pareto front ({front.size} points)")
        for i in front:
            swept = run.points[i].swept
            ax.annotate(", ".join(f"{k.split('__')[-1]}={spice_number(v)}" for k, v in swept.items()),
                        (error[i], energy[i]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        if np.nanmin(energy) > 0:
            ax.set_yscale("log")
        ax.set_xlabel(axis_label(m, units.get(m), ax.xaxis))
        ax.set_ylabel(axis_label(PARETO_ENERGY, units.get(PARETO_ENERGY), ax.yaxis))
        if ax.get_yscale() == "log":  # the minor (2x, 5x) ticks in the same engineering form
            ax.yaxis.set_minor_formatter(ax.yaxis.get_major_formatter())
        ax.set_title(f"{run.spec.label}: energy per sample vs {m}")
        ax.legend(fontsize=8)
        files.append(save_figure(fig, plot_dir / f"pareto_{_safe(PARETO_ENERGY)}_vs_{_safe(m)}.png", curves_csv=True))
    return files


# --------------------------------------------------------------- files

def _finite_or_none(v):
    """JSON has no NaN/inf: a missing or non-finite metric is written as null."""
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def results_document(run, metrics: Sequence[str]) -> dict:
    units = metric_units(run, metrics)
    points = []
    for p, key, r in zip(run.points, run.keys, run.records):
        r = r or {"status": "not_run"}
        entry = {"point": p.index, "swept": p.swept, "values": p.values, "conditions": p.conditions,
                 "metrics": {m: _finite_or_none(_value(r, m)) for m in metrics},
                 "all_metrics": {k: _finite_or_none(v) for k, v in r.get("metrics", {}).items()}, "checks": r.get("checks", {}),
                 "checks_ok": r.get("checks_ok"), "status": r["status"], "error": r.get("error"),
                 "wall_s": r.get("wall_s"), "sim_s": r.get("sim_s"), "cached": r.get("cached"),
                 "key": key}
        if run.spec.montecarlo:
            entry.update(sample=p.sample, seed=p.seed, mismatch=r.get("mismatch_draws"))
        points.append(entry)
    doc = {"format": "dwcosim-sweep-results-1", "spec": run.spec.describe(), "summary": run.summary(),
           "metrics": list(metrics), "units": units, "points": points}
    if run.spec.montecarlo:
        doc["montecarlo"] = montecarlo_stats(run, metrics)
    return doc


def write_outputs(run, plots: bool = True, extra: dict | None = None, all_plots: bool = False) -> dict:
    """Check metric names, then write results.csv, results.json and PNGs (each atomically);
    ``all_plots``: every view (:func:`write_plots`)."""
    metrics = selected_metrics(run)
    doc = results_document(run, metrics)  # may refuse unknown yield metrics: before any write
    if extra:
        doc.update(extra)
    atomic_write_text(run.out_dir / "results.csv", csv_text(rows(run, metrics), column_units(run, metrics)))
    write_json(run.out_dir / "results.json", doc)
    if plots and metrics and any(r and r["status"] == "ok" for r in run.records):
        start = time.perf_counter()
        doc["plots"] = [str(p) for p in write_plots(run, metrics, run.out_dir / "plots", all_views=all_plots)]
        doc["plots_wall_s"] = time.perf_counter() - start  # what the user waits for beyond the simulation
        write_json(run.out_dir / "results.json", doc)  # again, now with the plots and their time
    return doc
