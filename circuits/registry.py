"""The registry of circuit blocks: plain data that renderers and engines consume.

A :class:`Block` names its Jinja2 templates (the ``.subckt`` and the
characterization testbench), its ports, its parameter schema and any
cross-parameter constraints. Block modules in ``circuits.blocks`` call
:func:`register` at import time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from circuits.errors import ParameterError

from circuits.params import Param, ParamSchema, spice_identifier

if TYPE_CHECKING:
    from circuits.netlist import Analysis

# Largest voltage across any two terminals of a PTM 65 nm device we accept
# (nominal 1.1 V; 1.2 V is the common upper figure for this node).
MAX_DEVICE_VOLTAGE_V = 1.2


@dataclass(frozen=True)
class Port:
    """A subcircuit terminal. ``kind``: supply, input, output or reference.

    ``bias_param`` names the parameter giving the DC value the operating-point
    harness applies (supplies and inputs); inputs without one sit at 0 V.
    """

    name: str
    kind: str
    description: str
    bias_param: str | None = None

    def __post_init__(self) -> None:
        spice_identifier(self.name, "port name")
        if self.kind not in ("supply", "input", "output", "reference"):
            raise ValueError(f"port {self.name}: unknown kind {self.kind!r}")


@dataclass(frozen=True)
class StageProbe:
    """A point along a block's signal path that a co-simulation can record (``--stage-budget``): the voltage
    ``node_p`` - ``node_n`` (``node_n`` None: against ground). Nodes are the subcircuit's own (its internal nets, or its
    port names: the harness maps those to the nets they are wired to). ``inputs``: the signals that drive it, each an
    earlier stage's name, "neuron" (the neuron's output) or "target" (Y); with them the budget separates the stage's
    own lag from what it is given (cosim.cosimulation.stage_budget). ``feeds``: the writes it drives, "bias", "inputs"
    (every input's) or "input_<k>" (the block's k-th input's): the budget separates each write's own lag the same way."""

    name: str
    node_p: str
    node_n: str | None
    description: str
    inputs: tuple[str, ...] = ()
    feeds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        spice_identifier(self.name, "stage probe name")
        for node in (self.node_p, self.node_n):
            if node is not None:
                spice_identifier(node, f"stage probe {self.name}'s node")
        for signal in self.inputs:
            spice_identifier(signal, f"stage probe {self.name}'s input")
        for write in self.feeds:
            if write not in ("bias", "inputs") and not (write.startswith("input_") and write[6:].isdigit()):
                raise ValueError(f"stage probe {self.name}: feeds {write!r}; allowed: bias, inputs, input_<k>")


@dataclass(frozen=True)
class Block:
    """A registered circuit block."""

    name: str
    title: str
    summary: str
    ports: tuple[Port, ...]
    params: tuple[Param, ...]
    template: str
    testbench: str
    testbench_analyses: Callable[[Mapping[str, float]], Sequence["Analysis"]]
    constraints: tuple[Callable[[Mapping[str, float]], str | None], ...] = ()
    signal_scaling: str = ""
    # Sub-blocks: values -> {key: (block name, that block's overrides)}. The renderer
    # emits each child's .subckt (named "<parent>__<key>") before the parent's and
    # gives the template ``sub[key]``, the child's subckt name.
    children: Callable[[Mapping[str, float]], Mapping[str, tuple[str, Mapping[str, object]]]] | None = None
    # Ports that depend on the values (e.g. one write output per input synapse):
    # values -> extra ports appended after ``ports``.
    extra_ports: Callable[[Mapping[str, float]], tuple[Port, ...]] | None = None
    # Values computed from the parameters that the template needs (stage resistors, ...):
    # values -> nested dicts/lists of numbers, names (identifiers) and booleans. The
    # renderer formats them (spice_number / spice_identifier) and gives them as ``d``.
    derived: Callable[[Mapping[str, float]], Mapping] | None = None
    # Nominal signal scales stated by the design, e.g. {"y_V": 0.25} volts per unit of y.
    scales: Callable[[Mapping[str, float]], Mapping[str, float]] | None = None
    # Module (dotted name) whose ``characterize(engine, overrides)`` measures this block against its
    # analytic model, e.g. "cosim.characterize.opamp". A name, not an import: circuits never imports
    # cosim; cosim.characterize resolves it. None: the block has no characterization.
    characterizer: str | None = None
    # Overrides the testbench is rendered with unless the caller sets them (the configuration the
    # characterization simulates, e.g. sgd_feedback's three input synapses); the block harness
    # renders the parameter defaults.
    testbench_overrides: Mapping[str, object] | None = None
    # How a run's fixed parameter values (those it was given, the rest at their defaults) set the block's
    # trims, in words for result lines (e.g. "each instance calibrated (12-bit trim DACs)"). None: its
    # trims, if any, are the parameter values as given.
    trim_wording: Callable[[Mapping[str, float]], str] | None = None
    # The points along its signal path a co-simulation can record, in signal order: values -> StageProbes.
    # None: the block offers none (a co-simulation asking for them is refused).
    stage_probes: Callable[[Mapping[str, float]], Sequence[StageProbe]] | None = None
    schema: ParamSchema = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        spice_identifier(self.name, "block name")
        object.__setattr__(self, "schema", ParamSchema(self.params))
        for port in self.ports:
            if port.bias_param is not None and port.bias_param not in self.schema:
                raise ValueError(f"{self.name}: port {port.name} bias {port.bias_param} unknown")

    def port_list(self, values: Mapping[str, float]) -> tuple[Port, ...]:
        """All ports, in subcircuit order, for these parameter values."""
        return self.ports + (tuple(self.extra_ports(values)) if self.extra_ports else ())

    def resolve(self, overrides: Mapping[str, object] | None = None) -> dict[str, float]:
        """Validated parameter values (defaults plus overrides), constraints checked."""
        values = self.schema.resolve(overrides, block=self.name)
        for check in self.constraints:
            problem = check(values)
            if problem:
                raise ParameterError(f"{self.name}: {problem}")
        return values


def supply_span_constraint(high: str, low: str) -> Callable[[Mapping[str, float]], str | None]:
    """Constraint: ``high - low`` stays within the device voltage limit."""

    def check(values: Mapping[str, float]) -> str | None:
        span = values[high] - values[low]
        if span > MAX_DEVICE_VOLTAGE_V + 1e-12:
            return (f"{high} - {low} = {span:.3g} V exceeds the {MAX_DEVICE_VOLTAGE_V} V "
                    "allowed across PTM 65 nm devices")
        if span <= 0:
            return f"{high} ({values[high]:.3g} V) must be above {low} ({values[low]:.3g} V)"
        return None

    return check


_REGISTRY: dict[str, Block] = {}


def register(block: Block) -> Block:
    if block.name in _REGISTRY:
        raise ValueError(f"block {block.name} registered twice")
    _REGISTRY[block.name] = block
    return block


def _load_blocks() -> None:
    import circuits.blocks  # noqa: F401  (registers every block)


def get_block(name: str) -> Block:
    """The registered block ``name``; unknown names are refused with the list of known ones."""
    _load_blocks()
    if name not in _REGISTRY:
        raise ParameterError(f"block {name!r} is not registered; known blocks: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]


def all_blocks() -> list[Block]:
    _load_blocks()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]
