"""Commands on registered blocks: ``params``, ``netlist``, ``characterize``."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from circuits.errors import InputError
from circuits.params import parse_assignments, parse_number, spice_number
from circuits.validate import check_choice
from circuits.registry import all_blocks, get_block
from circuits.render import file_name, render, render_all
from cosim.commands._common import (add_conditions_options, add_engine_option, add_keep_raw_option,
                                   conditions_from_args)
from cosim.output.files import to_json, write_json

SET_HELP = ("override a block parameter, NAME=VALUE with SI units implied by the parameter "
            "(e.g. w_in=120n for 120 nm, i_bias=5u for 5 uA); repeatable; "
            "see `dwcosim params BLOCK` for names, units and ranges")


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help=SET_HELP)


#: The block parameter ``--pulse`` sets (the write-current scale per unit dw of sgd_feedback).
WRITE_SCALE_PARAM = "i_write_per_dw_a"


def _add_pulse(parser: argparse.ArgumentParser) -> None:
    from circuits.device import PULSE_WIDTHS_S

    parser.add_argument("--pulse", default=None, choices=tuple(PULSE_WIDTHS_S),
                        help=f"write-pulse width whose eqs 13-14 scale sets {WRITE_SCALE_PARAM} (blocks that "
                             "have it: sgd_feedback; default: the parameter's default, 0.5 ns); refused with "
                             f"--set {WRITE_SCALE_PARAM}=...")


def _overrides(args) -> dict:
    """``--set`` assignments plus the write scale of ``--pulse`` (InputError naming ``pulse`` when the
    block has no write scale or ``--set`` gives it too)."""
    from circuits.hardware import block_write_scale_A

    overrides = parse_assignments(args.set)
    pulse = getattr(args, "pulse", None)
    if pulse is None:
        return overrides
    if WRITE_SCALE_PARAM not in get_block(args.block).schema:
        raise InputError(f"{args.block} has no write-current scale ({WRITE_SCALE_PARAM}); --pulse applies to "
                         "sgd_feedback", "pulse")
    if WRITE_SCALE_PARAM in overrides:
        raise InputError(f"give --pulse or --set {WRITE_SCALE_PARAM}=..., not both", "pulse")
    return {**overrides, WRITE_SCALE_PARAM: block_write_scale_A(pulse)}


def _cmd_params(args) -> int:
    block = get_block(args.block)
    rows = [p.as_dict() for p in block.params]
    if args.json:
        print(to_json(rows))
        return 0
    print(f"{block.name}: {block.title}")
    width = max(len(r["name"]) for r in rows)
    for p in block.params:
        print(f"  {p.name:<{width}}  default {spice_number(p.default):>8} {p.unit:<4} "
              f"range {p.range_text():<24} {p.description}")
    return 0


def _cmd_netlist(args) -> int:
    from circuits.errors import InputError
    from circuits.model_cards import model_card_path
    from circuits.render import DECK_MODEL_PATH, without_commit
    from cosim.engines.version import deck_provenance
    from cosim.output.files import write_deck

    out = Path(args.out)
    conditions = conditions_from_args(args)
    if not model_card_path().is_file():
        raise InputError(f"the model card {model_card_path()} is missing: reinstall dwcosim", "inline_models")
    # --check compares with what the same command without --check wrote
    command = shlex.join([w for w in shlex.split(args.command_line) if w != "--check"])
    provenance = deck_provenance(command, args.inline_models)
    if args.all:
        if args.block or args.set or args.testbench or args.pulse:
            raise InputError("--all renders every block at its defaults; give no BLOCK, --set, --pulse or "
                             "--testbench")
        files = render_all(provenance, conditions)  # everything rendered before anything is written
    else:
        if not args.block:
            raise InputError("give a BLOCK name or --all (blocks: "
                             + ", ".join(b.name for b in all_blocks()) + ")")
        kind = "testbench" if args.testbench else "block"
        netlist = render(args.block, _overrides(args), kind, provenance=provenance, conditions=conditions)
        files = {file_name(args.block, kind): netlist.text()}
    if args.check:
        expected = dict(files) if args.inline_models else {**files, DECK_MODEL_PATH: model_card_path().read_text()}
        stale = [name for name, text in expected.items()
                 if not (out / name).is_file() or without_commit((out / name).read_text()) != without_commit(text)]
        for name in stale:
            print(f"stale or missing: {out / name}", file=sys.stderr)
        return 1 if stale else 0
    for path in write_deck(out, files, args.inline_models):
        print(path)
    return 0


def _cmd_characterize(args) -> int:
    from cosim.characterize import characterize
    from cosim.engines import get_engine
    from cosim.engines.conditions import AtConditions
    from cosim.engines.recorder import DeckRecorder

    overrides = _overrides(args)
    get_block(args.block).resolve(overrides)  # refuse bad input before starting ngspice
    conditions = conditions_from_args(args)
    out = Path(args.out)
    with get_engine(args.engine) as engine:
        recorder = DeckRecorder(engine, out / "netlists", args.command_line, args.keep_raw)
        result = characterize(args.block, AtConditions(recorder, conditions), overrides)
    data = result.as_dict()
    data["conditions"] = conditions.describe()
    png = result.plot(out) if result.plot else None
    data["figure"] = str(png) if png else None
    data["curves"] = str(png.with_suffix(".csv")) if png else None
    data["decks"] = recorder.summary()
    write_json(out / f"{args.block}_characterization.json", data)
    if args.json:
        print(to_json(data))
    else:
        print(f"{args.block} on the {result.engine} engine at {conditions.label()}"
              + ("" if conditions.nominal else " (the checks' limits are stated for 27 C, TT)") + ":")
        for key, value in result.metrics.items():
            print(f"  {key:<22} {value:.6g} {result.units.get(key, '')}")
        for check in result.checks:
            op = ">=" if check.at_least else "<="
            print(f"  check {check.name:<28} {check.value:.4g} {op} {check.limit:g} {check.unit}: "
                  f"{'ok' if check.ok else 'FAIL'}")
        print(f"  wrote {out / f'{args.block}_characterization.json'}"
              + (f", {png} and its curves {png.with_suffix('.csv')}" if png else "")
              + f"; the {len(recorder.decks)} simulated decks in {out / 'netlists'}")
    return 0


def _cmd_conditions(args) -> int:
    from circuits.conditions import CORNERS
    from cosim.characterize.conditions_table import check_rows, conditions_table, markdown, summary_rows
    from cosim.engines import get_engine
    from cosim.output.files import atomic_write_text
    from cosim.output.report import Section, render_html

    corners = [c.strip() for c in args.corners.split(",") if c.strip()]
    for c in corners:
        check_choice("corners", c, CORNERS)
    try:
        temps = [parse_number(t.strip(), "temps") for t in args.temps.split(",") if t.strip()]
    except InputError:
        raise InputError(f"expected temperatures in C separated by commas, got {args.temps!r}", "temps") from None
    if not corners or not temps:
        raise InputError("give at least one corner and one temperature", "corners" if not corners else "temps")
    from circuits.conditions import Conditions

    for t in temps:  # range-checked before anything runs (the message names --temps)
        try:
            Conditions(t)
        except InputError as exc:
            raise InputError(exc.detail, "temps") from None
    out = Path(args.out)
    with get_engine(args.engine) as engine:
        table = conditions_table(engine, args.block or None, corners, temps,
                                 progress=None if args.json else (lambda m: print(f"  {m}", file=sys.stderr)),
                                 recalibrate=args.recalibrate)
    write_json(out / "conditions_table.json", table)
    atomic_write_text(out / "conditions_table.md", markdown(table) + "\n")
    sections = [Section("Corner x temperature", [f"Limits as stated for {table['limits_at']}; corners are "
                                                 "assumed shifts (circuits/conditions.py); n/a: no MOSFET."],
                        [summary_rows(table)])]
    if "TT" in corners:
        sections.append(Section("Each check at TT", [], [check_rows(table, "TT")]))
    atomic_write_text(out / "conditions_table.html", render_html("dwcosim: checks across operating conditions",
                                                                 sections))
    if args.json:
        print(to_json(table))
    else:
        print(markdown(table))
        print(f"wrote {out / 'conditions_table.json'}, {out / 'conditions_table.md'} and {out / 'conditions_table.html'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("params", help="list a block's parameters (unit, default, allowed range)",
                       description="List every parameter of BLOCK with its unit, default and allowed range.")
    p.add_argument("block", metavar="BLOCK", help="registered block name, e.g. diffpair_neuron")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of objects with name, unit, default, min, max, description")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("netlist", help="write ngspice netlists of blocks",
                       description="Render a block (in its operating-point harness) or its testbench "
                                   "as an ngspice netlist that runs with `ngspice -b FILE` from any directory.")
    p.add_argument("block", metavar="BLOCK", nargs="?", help="registered block name")
    p.add_argument("--all", action="store_true", help="every registered block and its testbench at defaults")
    p.add_argument("--testbench", action="store_true",
                   help="write the characterization testbench of BLOCK (the deck `characterize BLOCK` simulates)")
    _add_set(p)
    _add_pulse(p)
    add_conditions_options(p)
    p.add_argument("--out", default="netlists", metavar="DIR",
                   help="output directory (default: ./netlists); the model card is copied to DIR/models/ and "
                        "included from there, so the folder runs anywhere with `ngspice -b`")
    p.add_argument("--inline-models", action="store_true",
                   help="put the model card's text in every netlist instead (one self-contained file each)")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if any file in DIR differs from what would be rendered "
                        "(the header's git commit aside)")
    p.set_defaults(func=_cmd_netlist)

    p = sub.add_parser("characterize", help="simulate a block and compare it with its analytic model",
                       description="Run BLOCK's characterization testbench in ngspice, fit/compare with "
                                   "its analytic model, print metrics and pass/fail checks, write JSON and PNG.")
    p.add_argument("block", metavar="BLOCK", help="registered block name, e.g. diffpair_neuron")
    _add_set(p)
    _add_pulse(p)
    add_engine_option(p)
    add_conditions_options(p)
    add_keep_raw_option(p)
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument("--out", default="dwcosim-out", metavar="DIR",
                   help="directory for BLOCK_characterization.json, the PNG and its curves as CSV (default: "
                        "./dwcosim-out); the decks simulated go to DIR/netlists/")
    p.set_defaults(func=_cmd_characterize)

    p = sub.add_parser("conditions", help="every block's checks at every corner and temperature (a table)",
                       description="Characterize blocks at their defaults at each corner and temperature and "
                                   "tabulate which checks pass where (limits as stated for 27 C, TT). Writes "
                                   "DIR/conditions_table.json, .md and .html.")
    p.add_argument("block", metavar="BLOCK", nargs="*", help="blocks to include (default: every characterized block)")
    p.add_argument("--corners", default="TT,FF,SS,FS,SF", metavar="LIST", help="corners (default TT,FF,SS,FS,SF)")
    p.add_argument("--recalibrate", action="store_true",
                   help="solve the stored trims again at each condition (blocks with an auto_cal parameter: "
                        "gain_chain, rload_front_end, vg_front_end); default: the trims as stored, found at 27 C, TT")
    p.add_argument("--temps", default="-40,27,125", metavar="LIST", help="temperatures in C (default -40,27,125; a list starting with a minus sign needs --temps=-40,85)")
    add_engine_option(p)
    p.add_argument("--json", action="store_true", help="print the table as JSON on stdout")
    p.add_argument("--out", default="dwcosim-out", metavar="DIR", help="output directory (default ./dwcosim-out)")
    p.set_defaults(func=_cmd_conditions)
