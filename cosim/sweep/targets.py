"""What a sweep point evaluates: the *target* interface and the registry of target kinds.

A target turns validated parameter values into metrics by running simulations
on an engine. Kinds:

- ``block``: a registered circuit block's characterization
  (``cosim.characterize.characterize``); spec ``block = "diffpair_neuron"``.
  Every block that has ``circuits/blocks/<name>.py`` and
  ``cosim/characterize/<name>.py`` works without any change here.
- ``cosim``: the co-simulation harness, with the ``i_write`` error as a metric
  (``cosim/sweep/target_cosim.py``).

A new kind is a module ``cosim/sweep/target_<kind>.py`` defining
``make_target(name, options) -> Target`` (or a :func:`register_target_kind`
call from anywhere imported before the sweep). :func:`make_target` imports
``cosim.sweep.target_<kind>`` on first use of an unregistered kind, in the
client and in every worker process, so nothing else needs editing.

A ``Target`` must provide (see :class:`BlockTarget`):

- ``kind``, ``name``, ``options`` (a JSON-able dict: workers rebuild the target
  from ``(kind, name, options)``, so targets are never pickled);
- ``param(name) -> circuits.params.Param`` (raises ParameterError for unknown
  names, listing the known ones) and ``resolve(overrides) -> dict`` (all
  values validated, cross-parameter constraints checked);
- ``cache_material(values, mismatch) -> str``: text that determines the
  result (rendered netlists, analyses, code versions). The runner hashes it
  with the engine name and the ngspice version into the cache key;
- ``evaluate(engine, values) -> dict`` with ``metrics`` (name -> float),
  ``units``, ``checks`` (name -> {value, limit, ok}). The engine given already
  applies the point's mismatch and time limit to every ``run()``;
- ``render_command(values) -> str``: a shell command reproducing the point's netlist.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import shlex
from pathlib import Path
from typing import Callable, Mapping

from circuits.errors import ParameterError

from circuits.params import Param, spice_number
from circuits.errors import InputError

TargetFactory = Callable[[str | None, Mapping[str, object]], object]
_KINDS: dict[str, TargetFactory] = {}


def register_target_kind(kind: str, factory: TargetFactory) -> None:
    """Make ``target = "<kind>"`` available in sweep specs (``factory(name, options)``)."""
    _KINDS[kind] = factory


def target_kinds() -> list[str]:
    """Registered kinds and those a ``cosim/sweep/target_<kind>.py`` module provides."""
    here = Path(__file__).parent
    return sorted(set(_KINDS) | {p.stem[len("target_"):] for p in here.glob("target_*.py")})


def make_target(kind: str, name: str | None, options: Mapping[str, object] | None = None):
    """The target of a spec; unknown kinds are refused with the known ones."""
    if not isinstance(kind, str) or not kind.isidentifier() or not kind.islower():
        raise InputError(f"{kind!r} is not a target kind; known target kinds: {', '.join(target_kinds())}",
                         "target")
    if kind not in _KINDS:
        try:
            module = importlib.import_module(f"cosim.sweep.target_{kind}")
        except ModuleNotFoundError as exc:
            if exc.name != f"cosim.sweep.target_{kind}":
                raise
            raise InputError(f"target {kind!r} is not available; known target kinds: "
                             f"{', '.join(target_kinds())} (a new kind is added as "
                             f"cosim/sweep/target_{kind}.py, see docs/sweeps.md)") from None
        if kind not in _KINDS and hasattr(module, "make_target"):
            register_target_kind(kind, module.make_target)
    return _KINDS[kind](name, dict(options or {}))


def warm_target(target: tuple | None) -> None:
    """Run the optional ``warm_up()`` of the target ``(kind, name, options)``: what a process
    does before its first point (imports, compiled templates). None: nothing."""
    if target is None:
        return
    warm = getattr(make_target(*target), "warm_up", None)
    if warm is not None:
        warm()


def _sha(text: str | bytes) -> str:
    data = text.encode("utf-8") if isinstance(text, str) else text
    return hashlib.sha256(data).hexdigest()


def _module_source(module: str) -> str:
    """A module's source text, found like an import would find it, without running it."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.origin or not spec.has_location:
        raise InputError(f"module {module} not found")
    return Path(spec.origin).read_text(encoding="utf-8")


class BlockTarget:
    """Characterization of one registered block (metrics of ``cosim/characterize/<block>.py``)."""

    kind = "block"

    def __init__(self, name: str | None, options: Mapping[str, object]):
        from circuits.registry import get_block
        from cosim.characterize import characterizable

        if not name:
            raise InputError("a block target needs a block name: block = \"diffpair_neuron\"")
        if options:
            raise InputError(f"block targets take no target options (got {', '.join(options)})")
        self.block = get_block(name)  # ParameterError listing known blocks
        if name not in characterizable():
            raise InputError(f"block {name!r} names no characterizer; "
                             f"sweepable blocks: {', '.join(characterizable())}")
        self.name = name
        self.options: dict = {}

    def warm_up(self) -> None:
        """Import the characterizer and render the default testbench once (a worker does this
        before its first point, so that the first point costs what the others cost)."""
        from circuits.render import render

        importlib.import_module(self.block.characterizer)
        render(self.name, {}, kind="testbench")

    def param(self, name: str) -> Param:
        if name not in self.block.schema:
            raise ParameterError(f"{name!r} is not a parameter of {self.name}; known: "
                                 f"{', '.join(self.block.schema.names())}")
        return self.block.schema[name]

    def resolve(self, overrides: Mapping[str, object]) -> dict[str, float]:
        return self.block.resolve(overrides)

    def _code_hash(self) -> str:
        if getattr(self, "_code", None) is None:
            self._code = self._compute_code_hash()
        return self._code

    def _compute_code_hash(self) -> str:
        from circuits.model_cards import models_dir
        from circuits.render import TEMPLATE_DIR
        from cosim.sweep.fingerprint import code_fingerprint

        # The import closure of the characterizer and of every block module (children are
        # found by name, not by import), read, not imported: the client needs none of a
        # characterizer's dependencies (scipy) to hash it.
        import circuits.blocks as blocks_pkg

        blocks = [f"circuits.blocks.{p.stem}" for p in sorted(Path(blocks_pkg.__file__).parent.glob("*.py"))]
        # with the code that runs the point: the sweep worker, the target, the engines
        parts = [code_fingerprint(self.block.characterizer, "cosim.sweep.worker", "cosim.sweep.targets",
                                  "cosim.engines", *blocks)]
        # Characterizers may render more than the testbench (other templates, harnesses):
        # every template counts, so no edit can leave a stale result in the cache.
        for template in sorted(TEMPLATE_DIR.glob("*.j2")):
            parts.append(f"{template.name}:{_sha(template.read_bytes())}")
        model = models_dir() / "ptm65nm_bulk.lib"
        parts.append(_sha(model.read_bytes()) if model.is_file() else "no-model-file")
        return _sha("\n".join(parts))

    def cache_material(self, values: Mapping[str, float], mismatch: dict | None) -> str:
        """Rendered testbench (with this point's mismatch applied) + the characterizer's and the
        block module's source + every template + the model card."""
        from circuits.render import render
        from circuits.mismatch import MismatchModel, apply_mismatch

        netlist = render(self.name, dict(values), kind="testbench")
        circuit = netlist.circuit
        if mismatch:
            circuit = apply_mismatch(circuit, MismatchModel.from_mapping(mismatch["model"]),
                                     mismatch["seed"]).text
        from circuits.netlist import compose

        from circuits import __version__

        return "\n".join(["target=block", f"block={self.name}", f"dwcosim={__version__}",
                          compose(circuit, netlist.analyses),
                          f"code={self._code_hash()}"])

    def evaluate(self, engine, values: Mapping[str, float]) -> dict:
        from cosim.characterize import characterize

        result = characterize(self.name, engine, dict(values))
        metrics = {k: float(v) for k, v in result.metrics.items()}
        units = dict(result.units)
        checks = {}
        for c in result.checks:
            checks[c.name] = {"value": float(c.value), "limit": float(c.limit), "ok": bool(c.ok),
                              "kind": "min" if c.at_least else "max"}
            if c.name not in metrics:  # check values are selectable metrics too
                metrics[c.name] = float(c.value)
                units[c.name] = c.unit
        return {"metrics": metrics, "units": units, "checks": checks,
                "checks_ok": all(c["ok"] for c in checks.values())}

    def render_command(self, values: Mapping[str, float]) -> str:
        sets = " ".join(f"--set {k}={spice_number(v)}" for k, v in values.items()
                        if v != self.block.schema[k].default)
        return f"dwcosim netlist {shlex.quote(self.name)} --testbench {sets}".rstrip()


register_target_kind("block", BlockTarget)
