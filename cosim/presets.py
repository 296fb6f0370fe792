"""The paper's run configurations as named data, used by cosim, train, closed-loop and the report.

Paper Fig. 7(b) pairs the voltage neuron (Fig. 3(a)) with 0.5 ns per sample and write pulse;
Fig. 7(c) pairs the current neuron (Fig. 4(a)) with 5 ns. dwcosim adds the voltage neuron with
0.5 ns pulses but 200 ns per sample, to show what the same circuits give once they settle.

Everything that needs "the paper's neuron for this pulse" or "the pulse for this neuron"
reads it here: :data:`PAPER_PULSE`, :data:`NEURON_FOR_PULSE`, :data:`PRESETS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

from circuits.device import PULSE_WIDTHS_S

#: Neuron kinds of the co-simulation -> their registered blocks.
NEURONS = MappingProxyType({"voltage": "voltage_neuron", "current": "current_neuron",
                            "current_opfree": "current_neuron"})
#: The feedback block behind each neuron kind: the paper's op-amp circuit, or (``current_opfree``, issue 19)
#: the op-amp-free one behind the same current neuron.
FEEDBACKS = MappingProxyType({"voltage": "sgd_feedback", "current": "sgd_feedback",
                              "current_opfree": "opfree_feedback"})
#: Neuron parameters a kind sets on its block (before the user's --set-neuron): the fast path's current
#: neuron has its input clamp, so that y stays monotonic where the input node leaves the pair's range.
NEURON_DEFAULTS = MappingProxyType({"current_opfree": MappingProxyType({"clamp": 1.0})})
#: The kinds built on the paper's feedback: the chips' zeroed and calibrated trims (train --trims none|ideal|dac)
#: are sgd_feedback's, so only these kinds have them.
PAPER_NEURONS = ("voltage", "current")


@dataclass(frozen=True)
class RunPreset:
    """One named configuration: which neuron, which write pulse, how long each sample is held."""

    name: str
    figure: str  # where it comes from ("Fig. 7(b)", or "dwcosim" for our own)
    neuron: str  # a key of NEURONS
    pulse: str  # a key of circuits.device.PULSE_WIDTHS_S: sets di/dC, hence the write-current scale
    t_sample_s: float | None  # time per sample (s); None: the pulse width
    i_write_nrmse_target: float | None  # the match the figure implies (None: no claim)
    description: str

    def __post_init__(self) -> None:
        if self.neuron not in NEURONS or self.pulse not in PULSE_WIDTHS_S:
            raise ValueError(f"preset {self.name}: unknown neuron {self.neuron!r} or pulse {self.pulse!r}")

    @property
    def neuron_block(self) -> str:
        return NEURONS[self.neuron]

    @property
    def sample_time_s(self) -> float:
        return self.t_sample_s if self.t_sample_s is not None else PULSE_WIDTHS_S[self.pulse]


PRESETS = MappingProxyType({p.name: p for p in (
    RunPreset("fig7b", "Fig. 7(b)", "voltage", "0.5ns", None, 0.10,
              "voltage neuron (gain chain + differential pair), 0.5 ns per sample"),
    RunPreset("fig7c", "Fig. 7(c)", "current", "5ns", None, 0.05,
              "current-input neuron, 5 ns per sample"),
    RunPreset("fig7b_settled", "dwcosim", "voltage", "0.5ns", 200e-9, None,
              "voltage neuron with 0.5 ns write pulses, 200 ns per sample (time to settle)"),
)})

def preset_for(neuron: str, pulse: str, t_sample_s: float) -> RunPreset | None:
    """The preset a run configuration is (same neuron, pulse and time per sample), or None."""
    return next((p for p in PRESETS.values() if (p.neuron, p.pulse, p.sample_time_s) == (neuron, pulse, t_sample_s)),
                None)


#: The paper's pairings, both ways.
PAPER_PULSE = MappingProxyType({PRESETS["fig7b"].neuron: PRESETS["fig7b"].pulse,
                                PRESETS["fig7c"].neuron: PRESETS["fig7c"].pulse})
NEURON_FOR_PULSE = MappingProxyType({pulse: neuron for neuron, pulse in PAPER_PULSE.items()})
#: The pulse a co-simulation uses when none is given: the paper's pairing, and 0.5 ns for the fast path.
DEFAULT_PULSE = MappingProxyType({**PAPER_PULSE, "current_opfree": "0.5ns"})

#: The closed loop runs the current neuron: it settles in ~5 ns (the voltage neuron needs 120 ns).
CLOSED_LOOP_NEURON = PRESETS["fig7c"].neuron
#: The neuron kinds the closed loop can run: the paper's current neuron with sgd_feedback, and the same
#: neuron with the op-amp-free feedback (issue 19).
CLOSED_LOOP_NEURONS = (CLOSED_LOOP_NEURON, "current_opfree")
