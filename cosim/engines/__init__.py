"""ngspice engines behind one interface.

``engine.run(circuit_text, analyses, timeout_s) -> SimulationResult``; both
engines take the same text (see :func:`cosim.engines.analyses.compose`) and
return vectors under the same names (``v(out)``, ``i(vdd)``, ``time``, ``sweep``).
"""

from __future__ import annotations

from circuits.netlist import AC, DC, Op, Tran, compose
from cosim.engines.batch import BatchEngine
from cosim.engines.errors import (ConvergenceError, EngineCrash, NetlistError, SimulationError,
                                  SimulationTimeout)
from cosim.engines.result import SimulationResult, normalise_name
from cosim.engines.shared import SharedEngine

ENGINES = {"shared": SharedEngine, "batch": BatchEngine}


def get_engine(name: str = "shared"):
    """A new engine by name ('shared' or 'batch'); close it when done (or use ``with``)."""
    from circuits.errors import InputError

    try:
        return ENGINES[name]()
    except KeyError:
        raise InputError(f"{name!r}: allowed values are {', '.join(ENGINES)}", "engine") from None


__all__ = ["AC", "DC", "Op", "Tran", "compose", "BatchEngine", "SharedEngine", "get_engine",
           "SimulationResult", "normalise_name", "SimulationError", "NetlistError",
           "ConvergenceError", "SimulationTimeout", "EngineCrash", "ENGINES"]
