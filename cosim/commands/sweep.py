"""``dwcosim sweep``: transistor-size sweeps and Monte-Carlo mismatch (docs/sweeps.md)."""

from __future__ import annotations

import argparse
import re
import sys
import textwrap
from pathlib import Path

from circuits.params import parse_assignments
from cosim.output.files import to_json, write_json
from cosim.output.messages import get_logger, progress_wanted
from circuits.errors import InputError
from cosim.commands._common import add_conditions_options, add_engine_option, conditions_from_args
from cosim.sweep.analysis import axis_text

EXAMPLES = """\
examples:
  dwcosim sweep examples/sweeps/diffpair_sizing.toml --workers 2 --out sizing
  dwcosim sweep --block diffpair_neuron --vary w_in=60n,120n,240n --vary 'i_bias=log:2u:20u:4' \\
      --set v_step=20m --metric lambda_circuit --metric max_deviation_pct
  dwcosim sweep examples/sweeps/diffpair_sizing.toml --out sizing \\
      --best 'max_deviation_pct<=3' --best 'lambda_circuit_error_pct<=10' --minimize supply_current_A
  dwcosim sweep examples/sweeps/diffpair_montecarlo.toml --out mc --yield '|output_offset_V|<=20m'
  dwcosim sweep SPEC --dask tcp://10.0.0.5:8786 --out DIR
exit codes: 0 sweep finished (failed points are recorded, see the summary), 1 every point failed
or no point satisfies --best, 2 bad input (nothing is run or written), 130 interrupted.
"""


_TWO_SIDED = re.compile(r"^\s*(\S+?)\s*<=\s*([A-Za-z_][A-Za-z0-9_:]*)\s*<=\s*(\S+)\s*$")
_ABSOLUTE = re.compile(r"^\s*\|\s*([A-Za-z_][A-Za-z0-9_:]*)\s*\|\s*<=\s*(\S+)\s*$")


def _parse_yield(text: str) -> tuple[str, dict]:
    """A yield spec from the command line: ``METRIC<=X``, ``METRIC>=X`` (one-sided),
    ``LO<=METRIC<=HI`` or ``|METRIC|<=X`` (two-sided: -X .. X), as the TOML table's min/max."""
    from circuits.params import parse_number
    from cosim.sweep.analysis import parse_constraint

    def number(raw: str, name: str) -> float:
        try:
            return parse_number(raw, name)
        except InputError as exc:
            raise InputError(str(exc), "yield_spec") from None

    two, absolute = _TWO_SIDED.match(text), _ABSOLUTE.match(text)
    if two:
        lo_text, name, hi_text = two.groups()
        lo, hi = number(lo_text, name), number(hi_text, name)
        if lo > hi:
            raise InputError(f"{text!r}: the lower bound {lo:g} is above the upper bound {hi:g}", "yield_spec")
        return name, {"min": lo, "max": hi}
    if absolute:
        name, raw = absolute.groups()
        bound = number(raw, name)
        if bound < 0:
            raise InputError(f"{text!r}: |{name}| <= {bound:g} can never hold (the bound must be >= 0)",
                             "yield_spec")
        return name, {"min": -bound, "max": bound}
    name, op, value = parse_constraint(text, "yield_spec")
    if op not in ("<=", ">="):
        raise InputError(f"{text!r}: use METRIC<=X, METRIC>=X, LO<=METRIC<=HI or |METRIC|<=X", "yield_spec")
    return name, {"max" if op == "<=" else "min": value}


def build_spec(args):
    from cosim.sweep.spec import load_toml, parse_axis_text, spec_from_mapping

    data = load_toml(Path(args.spec)) if args.spec else {}
    source = args.spec or "command line"
    if args.block:
        data.pop("target", None)
        data["block"] = args.block
    for table in ("params", "fixed", "montecarlo"):
        if not isinstance(data.get(table, {}), dict):
            raise InputError(f"{table} must be a table, got {type(data[table]).__name__} {data[table]!r}", source)
    params = dict(data.get("params", {}))
    fixed = dict(data.get("fixed", {}))
    for text in args.vary:
        axis = parse_axis_text(text)
        params[axis.name] = axis
        fixed.pop(axis.name, None)
    for name, value in parse_assignments(args.set).items():
        fixed[name] = value
        params.pop(name, None)
    if args.temp_C is not None or args.corner is not None:  # every point's conditions (checked here)
        conditions = conditions_from_args(args)
        for name in (["temp_C"] if args.temp_C is not None else []) + (["corner"] if args.corner else []):
            fixed[name] = conditions.as_dict()[name]
            params.pop(name, None)
    if params:
        data["params"] = params
    if fixed:
        data["fixed"] = fixed
    if args.metric:
        data["metrics"] = [m.strip() for text in args.metric for m in text.split(",") if m.strip()]
    for key in ("method", "samples", "seed"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    if args.timeout is not None:
        data["timeout_s"] = args.timeout
    if args.mc is not None or args.mc_seed is not None or args.mismatch or args.yield_spec:
        mc = dict(data.get("montecarlo", {}))
        if args.mc is not None:
            mc["samples"] = args.mc
        if args.mc_seed is not None:
            mc["seed"] = args.mc_seed
        for name, value in parse_assignments(args.mismatch).items():
            mc[name] = value
        if args.yield_spec:
            ys = dict(mc.get("yield", {}))
            for text in args.yield_spec:
                name, bound = _parse_yield(text)
                ys[name] = {**ys.get(name, {}), **bound}
            mc["yield"] = ys
        data["montecarlo"] = mc
    return spec_from_mapping(data, source=source)


def _print_summary(run, doc) -> None:
    s = run.summary()
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(s["statuses"].items()) if k != "ok")
    rate = s["points_per_min_computed"]
    print(f"{run.spec.label}: {s['points']} points, {s['ok']} ok, {s['failed']} failed"
          + (f" ({statuses})" if statuses else "") +
          f"; {s['computed']} computed, {s['cached']} from cache; {s['wall_s']:.1f} s"
          + (f", {rate:.0f} points/min" if rate else "")
          + f" ({s['backend']}, {s['workers']} workers, {s['engine']} engine)")
    for entry in doc.get("montecarlo", []):
        where = ", ".join(f"{k}={axis_text(v)}" for k, v in entry["swept"].items())
        print(f"  Monte-Carlo{' at ' + where if where else ''}: {entry['samples']} samples, "
              f"{entry['failed']} failed")
        for m, st in entry["metrics"].items():
            if st.get("n"):
                print(f"    {m:<26} mean {st['mean']:+.4g}  sigma {st['sigma']:.4g}  "
                      f"p5 {st['p5']:+.4g}  p50 {st['p50']:+.4g}  p95 {st['p95']:+.4g}")
        if "yield" in entry:
            y = entry["yield"]
            specs = "; ".join(f"{v['spec']}: {v['yield'] * 100:.1f} %" for v in y["per_metric"].values())
            print(f"    yield {y['overall'] * 100:.1f} % ({specs})")
            for v in y["per_metric"].values():
                if v.get("note"):
                    print(f"    note: {v['note']}")
    print(f"  wrote {run.out_dir / 'results.csv'}, {run.out_dir / 'results.json'}"
          + (f" and {len(doc.get('plots', []))} plots in {run.out_dir / 'plots'} ({doc['plots_wall_s']:.1f} s)"
             if doc.get("plots") else ""))


def _best_decks(run, best: dict, args) -> dict:
    """The best point simulated again with its decks written to DIR/best/netlists (mismatch draws
    applied); says how close the rerun's metrics came to the sweep's (they are the same netlists)."""
    import math

    from cosim.sweep.runner import point_tasks
    from cosim.sweep.worker import evaluate_recorded

    get_logger("sweep").info(f"  writing the best point's decks to {run.out_dir / 'best' / 'netlists'} ...")
    point = next(p for p in run.points if p.index == best["point"] and p.sample == best["sample"])
    _, task = next(point_tasks(run.spec, run.engine, [point], run.ngspice))
    out, decks = evaluate_recorded(task, run.out_dir / "best" / "netlists", args.command_line, args.keep_raw,
                                   base=run.out_dir)
    differences = [abs(out["metrics"][m] - v) / max(abs(v), 1e-300) for m, v in best["metrics"].items()
                   if m in out["metrics"] and math.isfinite(v) and math.isfinite(out["metrics"][m])]
    decks["rerun_max_relative_difference"] = max(differences, default=0.0)
    return decks


def handler(args) -> int:
    from cosim.sweep import analysis
    from cosim.sweep.runner import prepare, run_sweep

    if (args.minimize or args.maximize) is None and args.best:
        raise InputError("--best needs an objective: --minimize METRIC or --maximize METRIC")
    if args.minimize and args.maximize:
        raise InputError("give --minimize or --maximize, not both")
    if args.keep_raw and (args.minimize or args.maximize) is None:
        raise InputError("keeps the raw files of the best point's decks: give --minimize or --maximize",
                         "keep_raw")
    for c in args.best:
        analysis.parse_constraint(c)  # syntax checked before anything runs
    spec = build_spec(args)
    analysis.check_requested_metrics(spec, args.best, args.minimize or args.maximize, bool(args.maximize))
    if args.dry_run:
        points, keys, _, _ = prepare(spec, args.engine or ("batch" if args.dask else "shared"))
        print(f"{spec.label}: {len(points)} points, all valid; nothing run")
        return 0
    try:
        run = run_sweep(spec, Path(args.out), workers=args.workers, dask=args.dask,
                        cache_dir=Path(args.cache) if args.cache else None, engine=args.engine,
                        progress=progress_wanted(), retry_failed=args.retry_failed,
                        write=False)
    except KeyboardInterrupt:
        print("dwcosim sweep: interrupted; finished points are cached in the cache directory, "
              "rerun the same command to finish the rest", file=sys.stderr)
        return 130
    best = None
    objective = args.minimize or args.maximize
    with run:  # --out stays locked until the last file is in place
        if objective:
            best = analysis.select_best(run, args.best, objective, maximize=bool(args.maximize))
        if best is not None:
            best["decks"] = _best_decks(run, best, args)
        doc = analysis.write_outputs(run, plots=not args.no_plots, all_plots=args.all_plots,
                                     extra={"best": best} if objective else None)
        if objective:
            write_json(run.out_dir / "best.json", best)
    if args.json:
        print(to_json({k: v for k, v in doc.items() if k != "points"}))
    else:
        _print_summary(run, doc)
    if objective:
        if best is None:
            print(f"no successful point satisfies {' and '.join(args.best) or 'the selection'}",
                  file=sys.stderr)
            return 1
    if objective and not args.json:  # with --json the best point is in the JSON printed above
        sense = "largest" if args.maximize else "smallest"
        swept = ", ".join(f"{k}={axis_text(v)}" for k, v in best["swept"].items())
        print(f"best point ({sense} {objective} = {best['objective']['value']:.6g}"
              + (f" subject to {' and '.join(args.best)}" if args.best else "") + f"): point {best['point']}"
              + (f", {swept}" if swept else "") + (f", Monte-Carlo seed {best['seed']}" if best["seed"] is not None else ""))
        for m, v in best["metrics"].items():
            print(f"    {m:<26} {v:.6g}")
        print(f"  render its netlist: {best['command']}")
        print(f"  its simulated decks: {run.out_dir / best['decks']['dir']} ({len(best['decks']['files'])} decks; "
              f"rerun metrics within {best['decks']['rerun_max_relative_difference']:.2g} relative of the sweep's)")
        if best["seed"] is not None:
            print("  (the netlist command renders the nominal circuit; the decks have this sample's "
                  "mismatch draws applied)")
    summary = run.summary()
    return 1 if summary["points"] and summary["ok"] == 0 else 0


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="sweep block parameters (grid or Latin hypercube) and Monte-Carlo mismatch",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
        description=textwrap.fill(
            "Evaluate a target (a block's characterization) over a set of points: explicit lists, "
            "linear or log ranges (Cartesian product) or Latin-hypercube samples, optionally each "
            "with Monte-Carlo transistor mismatch. Points run in parallel (local processes or a "
            "Dask cluster); results are cached by content, so rerunning a killed or repeated sweep "
            "only computes what is missing. Writes DIR/results.csv, DIR/results.json and "
            "DIR/plots/*.png. Values take SI units implied by the parameter (w_in=120n is 120 nm, "
            "i_bias=5u is 5 uA; see `dwcosim params BLOCK`). Spec format: docs/sweeps.md.", 88))
    p.add_argument("spec", metavar="SPEC", nargs="?",
                   help="sweep file (TOML); the options below add to or override it")
    p.add_argument("--block", metavar="BLOCK", help="block to characterize, e.g. diffpair_neuron")
    p.add_argument("--vary", action="append", default=[], metavar="NAME=VALUES",
                   help="swept parameter: NAME=v1,v2,... (e.g. w_in=60n,120n: metres), "
                        "NAME=lin:LO:HI:N or NAME=log:LO:HI:N (N points; without :N for --method lhs); "
                        "repeatable")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="fixed override for every point, e.g. v_step=20m (20 mV); repeatable")
    add_conditions_options(p)
    p.add_argument("--metric", action="append", default=[], metavar="NAME",
                   help="metric to record (repeatable or comma-separated; default: all the target gives)")
    p.add_argument("--method", choices=("grid", "lhs"),
                   help="grid: Cartesian product of the values (default); lhs: Latin-hypercube samples")
    p.add_argument("--samples", type=int, metavar="N", help="number of Latin-hypercube samples (--method lhs)")
    p.add_argument("--seed", type=int, metavar="N", help="seed of the Latin-hypercube sampling (default 0)")
    p.add_argument("--mc", type=int, metavar="N",
                   help="Monte-Carlo mismatch: N samples at every point (sample k uses seed MC_SEED + k)")
    p.add_argument("--mc-seed", type=int, metavar="N", help="first Monte-Carlo seed (default 1)")
    p.add_argument("--mismatch", action="append", default=[], metavar="NAME=VALUE",
                   help="Pelgrom coefficient: avt_n / avt_p in mV*um (default 3.5), abeta_n / abeta_p "
                        "in %%*um (default 1.0); pair-difference convention, see docs/sweeps.md")
    p.add_argument("--yield", dest="yield_spec", action="append", default=[], metavar="SPEC",
                   help="Monte-Carlo yield spec, in the metric's units: one-sided 'METRIC<=X' or 'METRIC>=X', "
                        "two-sided 'LO<=METRIC<=HI' or '|METRIC|<=X' (e.g. '|output_offset_V|<=20m'); repeatable")
    p.add_argument("--timeout", type=float, metavar="S",
                   help="ngspice time limit per point in seconds, all its simulations together (default 120); "
                        "a point past it is recorded as failed (status timeout)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes, one ngspice each (default: number of cores); "
                        "forked on Linux ($DWCOSIM_START_METHOD=spawn to spawn them), a lone worker "
                        "pinned to one CPU ($DWCOSIM_PIN_WORKERS=0 not to)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://HOST:8786 (needs dwcosim[dask])")
    add_engine_option(p, dask=True)
    p.add_argument("--out", default="dwcosim-sweep", metavar="DIR",
                   help="output directory (default: ./dwcosim-sweep)")
    p.add_argument("--cache", metavar="DIR",
                   help="result cache directory (default: DIR/cache, or $DWCOSIM_SWEEP_CACHE); "
                        "share it between sweeps to reuse points")
    p.add_argument("--retry-failed", action="store_true",
                   help="recompute points whose cached result is a failure")
    p.add_argument("--best", action="append", default=[], metavar="'METRIC<=X'",
                   help="constraint for the best-point selection (<=, >=, <, >; X in the metric's unit, "
                        "SPICE suffixes allowed); repeatable; needs --minimize or --maximize")
    p.add_argument("--minimize", metavar="METRIC", help="print the point with the smallest METRIC "
                   "(within --best constraints) and the command that renders its netlist")
    p.add_argument("--maximize", metavar="METRIC", help="as --minimize, largest METRIC")
    plots = p.add_mutually_exclusive_group()
    plots.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    plots.add_argument("--all-plots", action="store_true",
                       help="on a two-axis grid also plot each metric against the second axis (by default the "
                            "heat map and the curves against the first axis show it)")
    p.add_argument("--keep-raw", action="store_true",
                   help="with --minimize/--maximize: keep ngspice's binary raw files of the best point's decks "
                        "(DIR/best/netlists/raw/)")
    p.add_argument("--dry-run", action="store_true", help="validate the spec and count points; run nothing")
    p.add_argument("--json", action="store_true", help="print the summary (and statistics, best point) as JSON")
    p.set_defaults(func=handler, field_flags={"timeout_s": "--timeout", "block": "--block", "metrics": "--metric"})
