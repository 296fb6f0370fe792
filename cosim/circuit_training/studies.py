"""The command line of the studies that simulate before they write committed results (energy_levers,
row_switches): :func:`cosim.output.files.study_main` with one shared ngspice engine for the computation; and the
words of a committed calibrated Monte-Carlo that several studies' files quote."""

from __future__ import annotations

MNIST_HELP = "MNIST directory (default $MNIST_DIR or the cache; else the golden stream only)"


def engine_study_main(argv, module: str, doc: str, outputs: str, compute, files,
                      mnist_help: str | None = MNIST_HELP) -> int:
    """``python -m <module>``: ``compute(engine, mnist, log)`` on a SharedEngine, then ``files(table)`` written;
    ``mnist_help`` None: a study that reads no MNIST has no ``--mnist``."""
    from cosim.engines import SharedEngine
    from cosim.output.files import study_main

    def with_engine(mnist, log):
        with SharedEngine() as engine:
            return compute(engine, mnist, log=log)

    return study_main(argv, f"python -m {module}", doc.split("\n\n")[0], outputs, mnist_help, with_engine, files)


def add_montecarlo_options(parser, conditions_help: str) -> None:
    """The options of a study that runs calibrated Monte-Carlo sweeps: ``--conditions``, ``--workers``, ``--cache``
    (read back by :func:`cache_option`)."""
    parser.add_argument("--conditions", help=conditions_help)
    parser.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    parser.add_argument("--cache", help="sweep result cache directory (default: a temporary one)")


def cache_option(args):
    """``--cache`` checked as an output directory (InputError naming it), or None where not given."""
    from cosim.output.files import check_output_dir

    return check_output_dir(args.cache, "cache") if args.cache else None


def condition_keys(text: str, known, allowed, where: str) -> list[tuple[float, str]]:
    """``--conditions`` text (``T:CORNER`` comma-separated, e.g. ``27:TT,0:tt``) as (temp_C, corner) keys in the order
    given, without repeats, each one of ``known``; InputError naming the parameter and ``allowed`` otherwise
    (``where``: the study whose conditions they are, in the message)."""
    from circuits.errors import InputError

    words = ", ".join(f"{t:g}:{c}" for t, c in allowed)
    chosen = []
    for part in text.split(","):
        temp, sep, corner = part.strip().partition(":")
        try:
            key = (float(temp), corner.strip().upper())
        except ValueError:
            key = None
        if not sep or key not in known:
            raise InputError(f"{part.strip()!r} is not a condition of {where}; allowed: {words}", "conditions")
        if key not in chosen:
            chosen.append(key)
    return chosen


def files_with_draws(stem: str, table: dict, markdown: str) -> dict:
    """A Monte-Carlo study's files: ``<stem>.json`` (the table without its "csv"), ``<stem>.md`` and one
    ``<stem>_<tag>.csv`` per entry of the table's "csv" ({tag: a sweep's results.csv text})."""
    import json

    body = {k: v for k, v in table.items() if k != "csv"}
    out = {f"{stem}.json": json.dumps(body, indent=1, sort_keys=True) + "\n", f"{stem}.md": markdown}
    out.update({f"{stem}_{tag}.csv": text for tag, text in table["csv"].items()})
    return out


#: The calibrated Monte-Carlo every opfree_feedback study runs: draws, first seed (1 x Pelgrom: the sweep's default
#: coefficients) and inputs, each instance calibrated (``tb_calibrate``), the block's checks as the yield.
MC_SAMPLES = 100
MC_SEED = 1
MC_N_INPUTS = 3


def block_checks() -> dict:
    """opfree_feedback's checks as Monte-Carlo yield limits ({metric: {"max": limit}}): the characterizer's own."""
    from cosim.characterize.opfree_feedback import MAX_ERROR_PCT_FS, MAX_SETTLING_S

    return {"bias_max_error_pct_fs": {"max": MAX_ERROR_PCT_FS}, "inputs_max_error_pct_fs": {"max": MAX_ERROR_PCT_FS},
            "settling_1pct_fs_s": {"max": MAX_SETTLING_S}}


def pct(fraction: float) -> str:
    """A fraction (an accuracy) as a percentage with two decimals, as every study's tables print it."""
    return f"{100 * fraction:.2f} %"


def pj(energy_J: float) -> str:
    """An energy (J) in pJ with two decimals (no unit: the tables and sentences add it)."""
    return f"{energy_J * 1e12:.2f}"


def mc_yield_words(run: dict) -> str:
    """A committed calibrated Monte-Carlo run's yield and worst writes, in words (a mc_summary.json "montecarlo"
    entry): the yield, the inputs' and the bias write's largest error (median / max) and the worst 1 % settling."""
    m = run["metrics"]
    return (f"yield **{100 * run['yield']['overall']:.0f} %**; the inputs' largest error median "
            f"{m['inputs_max_error_pct_fs']['p50']:.2f} / max {m['inputs_max_error_pct_fs']['max']:.2f} % FS, the bias "
            f"write's {m['bias_max_error_pct_fs']['p50']:.2f} / {m['bias_max_error_pct_fs']['max']:.2f} % FS, 1 % "
            f"settling at most {m['settling_1pct_fs_s']['max'] * 1e9:.2f} ns")
