"""Analysis cards and the composition of a runnable netlist (plain data, no engine).

Both engines run exactly the text :func:`compose` returns, so they see the same
circuit. Every value is formatted by :func:`circuits.params.spice_number`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

from circuits.params import ParameterError, spice_identifier, spice_instance_path, spice_number


@dataclass(frozen=True)
class Op:
    """DC operating point."""

    def card(self) -> str:
        return ".op"

    kind = "op"
    printable: tuple[str, ...] = ()


@dataclass(frozen=True)
class DC:
    """DC sweep of independent source ``source`` from ``start`` to ``stop`` by ``step`` (V or A)."""

    source: str
    start: float
    stop: float
    step: float
    printable: tuple[str, ...] = ()
    kind = "dc"

    def card(self) -> str:
        if self.step == 0 or (self.stop - self.start) / self.step < 0:
            raise ValueError(f"DC sweep of {self.source}: step {self.step} does not reach stop")
        # a source inside a subcircuit instance is swept by its path (v.<instance>.<source>)
        return (f".dc {spice_instance_path(self.source, 'dc source')} {spice_number(self.start)} "
                f"{spice_number(self.stop)} {spice_number(self.step)}")


@dataclass(frozen=True)
class Tran:
    """Transient analysis: print step ``step_s``, end ``stop_s``, maximum step ``max_step_s``."""

    step_s: float
    stop_s: float
    start_s: float = 0.0
    max_step_s: float | None = None
    uic: bool = False
    printable: tuple[str, ...] = ()
    kind = "tran"

    def card(self) -> str:
        parts = [".tran", spice_number(self.step_s, "tran step"), spice_number(self.stop_s, "tran stop")]
        if self.max_step_s is not None or self.start_s:
            parts.append(spice_number(self.start_s, "tran start"))
        if self.max_step_s is not None:
            parts.append(spice_number(self.max_step_s, "tran max step"))
        if self.uic:
            parts.append("uic")
        return " ".join(parts)


@dataclass(frozen=True)
class AC:
    """Small-signal AC analysis, ``points_per_decade`` from ``f_start_hz`` to ``f_stop_hz``."""

    points_per_decade: int
    f_start_hz: float
    f_stop_hz: float
    printable: tuple[str, ...] = ()
    kind = "ac"

    def card(self) -> str:
        return (f".ac dec {int(self.points_per_decade)} {spice_number(self.f_start_hz)} "
                f"{spice_number(self.f_stop_hz)}")


@dataclass(frozen=True)
class Noise:
    """Small-signal noise analysis: the noise density at node ``output`` (against ``reference``) and,
    referred to the input, at independent source ``source`` (A/sqrtHz for a current source, V/sqrtHz
    for a voltage source), ``points_per_decade`` from ``f_start_hz`` to ``f_stop_hz``.

    Both engines return two plots: kind ``noise`` (``frequency``, ``onoise_spectrum``,
    ``inoise_spectrum``) and kind ``noise_total`` (``onoise_total``, ``inoise_total``, integrated
    over the analysed band).
    """

    output: str
    source: str
    points_per_decade: int
    f_start_hz: float
    f_stop_hz: float
    reference: str = "0"
    # `ngspice -b FILE` prints noise vectors only as `.print noise all` (names are refused)
    printable: tuple[str, ...] = ("all",)
    kind = "noise"

    def card(self) -> str:
        node = spice_identifier(self.output, "noise output node")
        ref = "" if self.reference == "0" else "," + spice_identifier(self.reference, "noise reference node")
        return (f".noise v({node}{ref}) {spice_identifier(self.source, 'noise input source')} "
                f"dec {int(self.points_per_decade)} {spice_number(self.f_start_hz)} {spice_number(self.f_stop_hz)}")


Analysis = Op | DC | Tran | AC | Noise


def _print_cards(analyses: Sequence[Analysis]) -> list[str]:
    # With any .print card, `ngspice -b` saves only the printed node vectors, and a noise analysis
    # then saves nothing ("no data saved for Noise analysis; analysis not run"): save everything.
    cards = [".save all"] if any(a.kind == "noise" for a in analyses) else []
    for a in analyses:
        if a.printable and a.kind != "op":
            cards.append(f".print {a.kind} " + " ".join(a.printable))
    return cards


# Line breaks to Python's str.splitlines() but not to ngspice -b, which splits its file at
# "\n" only (and takes "\r\n" as one break); NUL ends a line early in the shared library.
_NOT_A_LINE_BREAK_TO_NGSPICE = re.compile("[\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029\x00]")


def circuit_title(circuit: str) -> str:
    """The circuit's first line, its title, without a leading comment star (``* dwcosim ...``)."""
    return circuit.split("\n", 1)[0].lstrip("* ").strip()


def netlist_text(circuit: str) -> str:
    r"""``circuit`` with "\n" as its only line break ("\r\n" becomes "\n"), so that both
    engines see the same lines; other line-break characters and a blank title are refused."""
    text = circuit.replace("\r\n", "\n")
    bad = _NOT_A_LINE_BREAK_TO_NGSPICE.search(text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise ParameterError(
            f"netlist line {line}: character U+{ord(bad.group()):04X} is not allowed (the two "
            "engines would split the netlist into different lines); break lines with \\n only")
    if not text.split("\n", 1)[0].strip():
        raise ParameterError("netlist line 1 is blank: the first line is the title (the shared "
                             "library would take the next line as the title, ngspice -b would not)")
    return text


def compose(circuit: str, analyses: Sequence[Analysis], for_file: bool = False) -> str:
    """Full netlist: ``circuit`` (title line first), analysis cards, ``.end``.

    ``for_file`` adds ``.print`` cards so that ``ngspice -b FILE`` runs the file
    (batch mode without ``-r`` needs one); the engines run without them. The text is
    checked by :func:`netlist_text`: both engines run this text, line for line.
    """
    if not circuit.strip():
        raise ValueError("empty circuit")
    body = netlist_text(circuit).rstrip("\n")
    for number, line in enumerate(body.split("\n"), start=1):
        if line.strip().lower() == ".end":  # ngspice -b stops there, the shared library reads on
            raise ParameterError(f"netlist line {number}: .end is added by dwcosim after the analyses; "
                                 "the circuit text must not contain it")
    cards = [a.card() for a in analyses]
    if for_file:
        cards += _print_cards(analyses)
    return body + "\n" + "\n".join(cards) + ("\n" if cards else "") + ".end\n"
