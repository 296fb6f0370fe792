"""The ``dwcosim`` command line.

Each command lives in a module of ``cosim.commands`` that exposes
``register(subparsers)``; this file only assembles them and maps the project's one
error tree (:mod:`circuits.errors`) to exit codes: 0 success, 2 bad input
(:class:`InputError`), 1 a run that failed (:class:`RunError`: simulation, missing
ngspice, a refused download). Input errors name a library field; it is shown as the
command's flag.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys

from circuits import __version__
from circuits.errors import DwcosimError, InputError, SimulationError
from cosim.output.messages import configure_cli

# Order here is the order in ``dwcosim --help``.
COMMAND_MODULES = (
    "cosim.commands.blocks",
    "cosim.commands.training",
    "cosim.commands.cosim",
    "cosim.commands.sweep",
    "cosim.commands.demo",
    "cosim.commands.closed_loop",
)

EXIT_OK = 0  # errors carry their own exit code (DwcosimError.exit_code: 1 or 2)
EXIT_INTERRUPTED = 130  # Ctrl-C, as a shell reports SIGINT
EXIT_BROKEN_PIPE = 141  # the reader of stdout went away, as a shell reports SIGPIPE


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on bad usage already; keep that and say which command."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dwcosim",
        description=(
            "Circuit co-simulation of on-chip SGD learning with domain-wall MTJ synapses: "
            "ngspice netlists on PTM 65 nm, an analytic SGD reference, and checks of one "
            "against the other. Exit codes: 0 success, 1 simulation failure, 2 bad input."
        ),
    )
    parser.add_argument("--version", action="version", version=f"dwcosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a command module not shipped in this build
            if exc.name != name:
                raise
            continue
        module.register(sub)
    for command in sub.choices.values():  # every command: how much it says on stderr
        group = command.add_argument_group("messages (stderr)")
        group.add_argument("-q", "--quiet", action="store_true",
                           help="warnings and errors only: no progress lines or progress bar")
        group.add_argument("-v", "--verbose", action="store_true",
                           help="also debug messages: every ngspice run, every sweep point")
    return parser


def field_flags(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Library field -> this command's flag: every option's ``dest`` (``t_sample`` -> ``--t-sample``),
    then the command's own ``field_flags`` default (fields whose flag has another name)."""
    flags = {}
    for action in parser._actions:
        longs = [o for o in action.option_strings if o.startswith("--")]
        if longs and action.dest not in flags:
            flags[action.dest] = longs[0]
    flags.update(parser.get_default("field_flags") or {})
    return flags


def error_message(exc: DwcosimError, flags: dict[str, str]) -> str:
    """The one line the CLI prints for ``exc``: an input error's field shown as its flag."""
    if isinstance(exc, InputError) and exc.field in flags:
        return exc.with_field_name(flags[exc.field])
    return str(exc)


#: Options that name a directory the command writes into (checked before any work starts).
OUTPUT_DIR_OPTIONS = ("out", "cache", "dest")
#: Commands that neither simulate nor read MNIST, so never touch the per-user cache.
CACHE_FREE_COMMANDS = ("params", "netlist")


def check_outputs(args) -> None:
    """Refuse unusable output directories (a file, under a file, unwritable, /proc) up front:
    exit 2 before anything is simulated or written."""
    import os

    from cosim.output.files import check_output_dir

    if getattr(args, "check", False):  # netlist --check only reads
        return
    for field in OUTPUT_DIR_OPTIONS:
        value = getattr(args, field, None)
        if value:
            check_output_dir(value, field)
    if args.command not in CACHE_FREE_COMMANDS and os.environ.get("DWCOSIM_CACHE"):
        check_output_dir(os.environ["DWCOSIM_CACHE"], "DWCOSIM_CACHE")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # the exact command, for the provenance line of every netlist it writes
    args.command_line = "dwcosim " + shlex.join(sys.argv[1:] if argv is None else argv)
    if args.quiet and args.verbose:
        parser.error("--quiet and --verbose exclude each other")
    configure_cli(verbose=args.verbose, quiet=args.quiet)
    try:
        check_outputs(args)
        code = int(args.func(args) or EXIT_OK)
        sys.stdout.flush()  # a closed stdout shows here, inside the handler below, not at exit
        return code
    except KeyboardInterrupt:
        print(f"dwcosim {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (`dwcosim params X | head`): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except DwcosimError as exc:
        what = ("error" if isinstance(exc, InputError) else
                "simulation failed" if isinstance(exc, SimulationError) else "failed")
        message = error_message(exc, field_flags(_subparser(parser, args.command)))
        print(f"dwcosim {args.command}: {what}: {message}", file=sys.stderr)
        return exc.exit_code


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]
    raise LookupError(command)  # pragma: no cover - build_parser always adds the subcommands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
