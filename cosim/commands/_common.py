"""Helpers shared by the command modules (argument parsing only)."""

from __future__ import annotations


def add_engine_option(parser) -> None:
    """``--engine shared|batch``, the same for every command that simulates."""
    from cosim.engines import ENGINES

    parser.add_argument("--engine", default="shared", choices=tuple(ENGINES),
                        help="ngspice shared library in a worker process (default) or `ngspice -b` subprocess")
