"""The ``dwcosim`` command line.

Each command lives in a module of ``cosim.commands`` that exposes
``register(subparsers)``; this file only assembles them and maps errors to exit
codes: 0 success, 2 bad input, 1 simulation failure.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from circuits import __version__
from circuits.errors import InputError

# Order here is the order in ``dwcosim --help``.
COMMAND_MODULES = (
    "cosim.commands.blocks",
    "cosim.commands.reference",
    "cosim.commands.cosim",
    "cosim.commands.sweep",
    "cosim.commands.demo",
    "cosim.commands.closed_loop",
)

EXIT_OK, EXIT_SIMULATION, EXIT_INPUT = 0, 1, 2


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
    return parser


def main(argv: list[str] | None = None) -> int:
    from circuits.errors import ParameterError
    from cosim.engines.errors import SimulationError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or EXIT_OK)
    except (InputError, ParameterError) as exc:
        print(f"dwcosim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationError as exc:
        print(f"dwcosim {args.command}: simulation failed: {exc}", file=sys.stderr)
        return EXIT_SIMULATION


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
