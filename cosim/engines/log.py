"""Classification of ngspice's log into typed failures (one place for both engines)."""

from __future__ import annotations

import re

from cosim.engines.errors import ConvergenceError, NetlistError, SimulationError

_CONVERGENCE = re.compile(
    r"timestep too small|singular matrix|gmin stepping failed|source stepping failed|"
    r"iteration limit reached|no convergence|doanalyses: .*(?:failed|too small)|"
    r"transient op failed|dc solution failed",
    re.I,
)
_NETLIST = re.compile(
    r"^(?:\s*error[: ].*|.*\berror on line\b.*|.*unknown (?:model|subckt|device|parameter).*|"
    r".*could not find .*|.*undefined (?:parameter|variable|symbol).*|.*unable to find definition.*|"
    r".*can't find .*|.*no such (?:vector|file|device).*|.*is not in the circuit.*|"
    r".*syntax error.*|.*there is no circuit.*|"
    r".*fatal error.*|.*cannot recover.*|.*circuit not parsed.*|.*instance .* not found.*|"
    r".*too few nodes.*|.*not enough parameters.*|.*unrecognized .*|.*unknown device.*|"
    r".*unsupported.*|.*cannot open.*|.*mismatch.*)$",
    re.I | re.M,
)
# Lines that mean an analysis was given up (warnings such as "singular matrix"
# alone may be followed by a successful gmin or source stepping).
_ABORTED = re.compile(
    r"timestep too small|simulation\(s\) aborted|dc solution failed|transient op failed|"
    r"op(?:erating point)? failed|gmin stepping failed.*\n.*source stepping failed",
    re.I,
)


# An analysis that names a device the circuit lacks (a DC sweep of "vinp" for "vin"): ngspice
# aborts the analysis, which is the netlist's fault, not non-convergence.
_MISSING_DEVICE = re.compile(r"no such device|is not in the circuit", re.I)


def analysis_aborted(log: str) -> bool:
    """True when the log says an analysis was abandoned (non-convergence)."""
    return bool(_ABORTED.search(log))


# Lines ngspice always prints that match the patterns above but mean nothing.
_HARMLESS = re.compile(r"error = 7>>|dtox ignored|no compatibility mode", re.I)


def offending_lines(log: str) -> list[str]:
    lines = []
    for match in _NETLIST.finditer(log):
        text = match.group(0).strip()
        if text and not _HARMLESS.search(text) and text not in lines:
            lines.append(text)
    return lines


def classify_failure(log: str, what: str = "simulation") -> SimulationError:
    """The typed error a failed run's log points to."""
    if _MISSING_DEVICE.search(log):
        return NetlistError(f"the {what} names a device that is not in the circuit",
                            offending_lines(log), log)
    conv = [m.group(0) for m in _ABORTED.finditer(log)] + [m.group(0) for m in _CONVERGENCE.finditer(log)]
    if conv:
        lines = [l.strip()[:200] for l in log.splitlines() if _ABORTED.search(l) or _CONVERGENCE.search(l)]
        return ConvergenceError(
            f"{what} did not converge ({conv[0].lower()}):\n" + "\n".join(f"    {l}" for l in lines[:6]),
            log,
        )
    lines = offending_lines(log)
    if lines:
        return NetlistError(f"ngspice refused the netlist of the {what}", lines, log)
    tail = "\n".join(f"    {l}" for l in log.strip().splitlines()[-8:])
    return SimulationError(f"{what} produced no results; last lines of the ngspice log:\n{tail}", log)


def log_run(engine: str, circuit: str, analyses, elapsed_s: float) -> None:
    """One DEBUG line per finished simulation (``dwcosim --verbose``): engine, title, analyses, time."""
    from circuits.netlist import circuit_title
    from cosim.output.messages import get_logger

    logger = get_logger("engines")
    if logger.isEnabledFor(10):  # logging.DEBUG; build the line only when it is shown
        title = circuit_title(circuit)[:90]
        kinds = ", ".join(type(a).__name__.lower() for a in analyses)
        logger.debug(f"ngspice ({engine}): {title} [{kinds}] {elapsed_s * 1e3:.1f} ms")
