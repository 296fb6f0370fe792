"""Typed simulation failures. All derive from :class:`circuits.errors.SimulationError`
(CLI exit code 1), the engines' branch of the project's one error tree."""

from __future__ import annotations

from circuits.errors import SimulationError


class NetlistError(SimulationError):
    """ngspice refused the netlist; ``lines`` are the offending lines it reported."""

    def __init__(self, message: str, lines: list[str], log: str = ""):
        quoted = "\n".join(f"    {line}" for line in lines) or "    (ngspice gave no line)"
        super().__init__(f"{message}\n  ngspice reported:\n{quoted}", log)
        self.lines = lines


class ConvergenceError(SimulationError):
    """The analysis did not converge (timestep too small, singular matrix, gmin/source stepping)."""


class SimulationTimeout(SimulationError):
    """The run exceeded its time limit and was killed."""


class EngineCrash(SimulationError):
    """ngspice hit a fatal error or its process died; the engine replaced its worker."""
