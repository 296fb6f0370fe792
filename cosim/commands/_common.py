"""Helpers shared by the command modules (argument parsing only)."""

from __future__ import annotations


def add_engine_option(parser, dask: bool = False) -> None:
    """``--engine shared|batch``, the same for every command that simulates; ``dask``: the
    command also runs on Dask (``--dask``), where the default is ``batch`` (the option's default
    is then None: shared locally, batch on Dask)."""
    from cosim.engines import ENGINES

    if dask:
        parser.add_argument("--engine", default=None, choices=tuple(ENGINES),
                            help="ngspice shared library in a worker process (default locally) or "
                                 "`ngspice -b` per run (default on Dask)")
        return
    parser.add_argument("--engine", default="shared", choices=tuple(ENGINES),
                        help="ngspice shared library in a worker process (default) or `ngspice -b` subprocess")


def add_keep_raw_option(parser) -> None:
    """``--keep-raw``: ngspice's binary raw file of every simulation, beside the decks."""
    parser.add_argument("--keep-raw", action="store_true",
                        help="keep ngspice's binary raw file of every simulation (DIR/netlists/raw/NAME.raw, "
                             "beside the decks; readable by any raw-file reader)")


def add_front_end_noise_option(group, needs: str) -> None:
    """``--front-end-noise V_PER_RTHZ``: the ideal virtual ground's white input noise, the same in every command
    that models the read noise (``needs``: the other flags it applies with, in words)."""
    from circuits.params import spice_number
    from cosim.cosimulation.read_path import FRONT_END_E_N_RANGE_V_PER_RTHZ

    lo, hi = (spice_number(v) for v in FRONT_END_E_N_RANGE_V_PER_RTHZ)
    group.add_argument("--front-end-noise", default=None, metavar="V_PER_RTHZ",
                       help=f"white input voltage noise of the ideal virtual ground, {lo} .. {hi} (V/sqrt(Hz); default "
                            f"none): what e_n a front end may have (needs {needs}; docs/results/front_end_floor says "
                            "what it costs at least)")


def add_conditions_options(parser) -> None:
    """``--temp C`` and ``--corner NAME``: the operating conditions of every simulation the command
    runs (circuits.conditions; checked, exit 2 naming the flag, before anything is simulated)."""
    from circuits.conditions import CORNERS, TEMP_DEFAULT_C, TEMP_RANGE_C

    lo, hi = TEMP_RANGE_C
    parser.add_argument("--temp", dest="temp_C", default=None, metavar="C",
                        help=f"temperature in degrees C, {lo:g} .. {hi:g} (default {TEMP_DEFAULT_C:g}: the "
                             "model card's tnom); written as .temp into every netlist")
    parser.add_argument("--corner", default=None, metavar="|".join(CORNERS),
                        help="global process corner (default TT, the card as published; FF/SS/FS/SF are assumed "
                             "NMOS/PMOS threshold and mobility shifts, see docs/conditions.md)")


def conditions_from_args(args):
    """The :class:`circuits.conditions.Conditions` of ``--temp``/``--corner`` (InputError naming
    ``temp_C`` or ``corner``, which the CLI shows as the flag)."""
    from circuits.conditions import TEMP_DEFAULT_C, Conditions
    from circuits.errors import InputError
    from circuits.params import parse_number

    raw = getattr(args, "temp_C", None)
    if raw is None:
        temp = TEMP_DEFAULT_C
    else:
        try:
            temp = parse_number(str(raw), "temp_C")
        except InputError:
            from circuits.conditions import TEMP_RANGE_C

            raise InputError(f"must be a number of degrees C in [{TEMP_RANGE_C[0]:g}, {TEMP_RANGE_C[1]:g}], "
                             f"got {raw!r}", "temp_C") from None
    return Conditions(temp, getattr(args, "corner", None) or "TT")
