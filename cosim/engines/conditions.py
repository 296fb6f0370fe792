"""An engine at operating conditions: every netlist it simulates gets the conditions' ``.temp`` card
and, off the typical corner, the corner's global ``delvto``/``mulu0`` shifts
(:func:`circuits.conditions.apply_conditions`).

Wrap it outside a :class:`cosim.engines.recorder.DeckRecorder` (``AtConditions(DeckRecorder(engine),
conditions)``) so that the recorded decks are what was simulated; conditions off 27 C / TT on a
circuit without MOSFETs are refused (InputError: they would change nothing); inside a sweep's per-point engine
the point's Monte-Carlo mismatch is applied first and the corner's shifts add to it.
"""

from __future__ import annotations

from typing import Sequence

from circuits.conditions import NOMINAL, Conditions, apply_conditions, check_effective, has_mosfets
from circuits.netlist import Analysis, circuit_title
from cosim.engines.wrapper import WrappedEngine


class AtConditions(WrappedEngine):
    """``inner`` (any engine) running every circuit at ``conditions``; the rest is ``inner``'s."""

    def __init__(self, inner, conditions: Conditions = NOMINAL, mosfet_free_as_is: bool = False):
        """``mosfet_free_as_is``: run a circuit without MOSFETs unchanged instead of refusing it (for a
        command that runs many circuits, some of which have no temperature or corner model: their
        titles are collected in ``ran_as_is`` so the output can name them)."""
        if not isinstance(conditions, Conditions):
            raise TypeError(f"conditions must be a Conditions, not {type(conditions).__name__}")
        super().__init__(inner)
        self.conditions = conditions
        self.mosfet_free_as_is = mosfet_free_as_is
        self.ran_as_is: list[str] = []

    def run(self, circuit: str, analyses: Sequence[Analysis], timeout_s: float = 120.0, **kwargs):
        if self.mosfet_free_as_is and not has_mosfets(circuit):
            title = circuit_title(circuit)
            if title not in self.ran_as_is:
                self.ran_as_is.append(title)
            return self.inner.run(circuit, analyses, timeout_s=timeout_s, **kwargs)
        check_effective(circuit, self.conditions)  # --temp on a circuit without MOSFETs is refused
        return self.inner.run(apply_conditions(circuit, self.conditions), analyses, timeout_s=timeout_s, **kwargs)
