"""Helpers shared by the command modules (argument parsing only)."""

from __future__ import annotations


def add_engine_option(parser) -> None:
    """``--engine shared|batch``, the same for every command that simulates."""
    from cosim.engines import ENGINES

    parser.add_argument("--engine", default="shared", choices=tuple(ENGINES),
                        help="ngspice shared library in a worker process (default) or `ngspice -b` subprocess")


def add_keep_raw_option(parser) -> None:
    """``--keep-raw``: ngspice's binary raw file of every simulation, beside the decks."""
    parser.add_argument("--keep-raw", action="store_true",
                        help="keep ngspice's binary raw file of every simulation (DIR/netlists/raw/NAME.raw, "
                             "beside the decks; readable by any raw-file reader)")
