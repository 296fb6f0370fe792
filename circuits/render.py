"""Rendering of registered blocks into ngspice netlists (Jinja2, StrictUndefined).

Templates receive only strings made by :mod:`circuits.params` (numbers through
``spice_number``, names through ``spice_identifier``, paths through
``spice_path``), never raw user text.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import jinja2

from circuits.conditions import NOMINAL, Conditions, apply_conditions, check_effective
from circuits.model_cards import MODEL_FILE_NAME, model_card_path
from circuits.netlist import Analysis, Op, compose
from circuits.params import spice_comment, spice_identifier, spice_number, spice_path
from circuits.registry import Block, get_block

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
GENERATOR = "dwcosim netlist --all"
#: Where a deck's copy of the model card goes, relative to the deck's folder.
DECK_MODEL_PATH = "models/" + MODEL_FILE_NAME


@dataclass(frozen=True)
class Provenance:
    """What a netlist file says about where it came from (its header; no clock time, so that the
    same command on the same checkout writes the same bytes)."""

    command: str = GENERATOR  # the exact command that wrote it, with every --set
    git_commit: str | None = None  # the checkout's commit, when run from one
    ngspice: str | None = None  # the ngspice version the tool ran with (netlists are checked on it)
    inline_models: bool = False  # the model card is in the file (else beside it, DECK_MODEL_PATH)


_COMMIT_IN_HEADER = re.compile(r" \(git [0-9a-f]{7,40}(\+dirty)?\)")


def without_commit(text: str) -> str:
    """A deck with its header's git commit taken out: what stays the same across commits (the
    stale-netlist checks compare this)."""
    return _COMMIT_IN_HEADER.sub("", text, count=1)


def model_card_sha256() -> str:
    import hashlib

    return hashlib.sha256(model_card_path().read_bytes()).hexdigest()


def model_card_text() -> str:
    """The model card's text for inlining in a deck, between comments that say what it is."""
    text = model_card_path().read_text()
    return (f"* ---- {MODEL_FILE_NAME} (SHA-256 {model_card_sha256()}), inlined ----\n{text.rstrip()}\n"
            f"* ---- end of {MODEL_FILE_NAME} ----")

_ENV = jinja2.Environment(
    loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
    undefined=jinja2.StrictUndefined,
    autoescape=False,
    keep_trailing_newline=True,
    trim_blocks=True,
    lstrip_blocks=True,
)


@dataclass(frozen=True)
class Netlist:
    """A rendered circuit (title line first, no analyses) and the analyses it is meant for."""

    block: str
    kind: str  # "block" (operating-point harness) or "testbench"
    circuit: str
    analyses: tuple[Analysis, ...]
    values: Mapping[str, float]

    def text(self, for_file: bool = True) -> str:
        """Runnable netlist text; ``for_file`` adds ``.print`` cards for ``ngspice -b FILE``."""
        return compose(self.circuit, self.analyses, for_file=for_file)


def model_include(include_dir: Path | None = None) -> str:
    """Path of the PTM model card for ``.include``: absolute, or relative to ``include_dir``.

    ngspice's binary resolves a relative ``.include`` against the including file's
    folder (so committed netlists run from anywhere); the shared library only
    against its working directory, so in-process runs use absolute paths.
    """
    target = model_card_path()
    if include_dir is not None:
        return spice_path(os.path.relpath(target, Path(include_dir).resolve()), "model path")
    return spice_path(str(target), "model path")


def _formatted(values: Mapping[str, float]) -> dict[str, str]:
    return {spice_identifier(k, "parameter name"): spice_number(v, k) for k, v in values.items()}


def _formatted_tree(obj, name: str = "derived"):
    """Derived values as template text: numbers via spice_number, names via spice_identifier."""
    if isinstance(obj, Mapping):
        return {spice_identifier(k, f"{name} key"): _formatted_tree(v, f"{name}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_formatted_tree(v, name) for v in obj]
    if isinstance(obj, bool):
        return obj
    if isinstance(obj, str):
        return spice_identifier(obj, name)
    return spice_number(obj, name)


def _derived(block: Block, values: Mapping[str, float]) -> dict:
    return _formatted_tree(block.derived(values)) if block.derived else {}


def _context(block: Block, values: Mapping[str, float], models: str, kind: str,
             provenance: Provenance | None = None, conditions: Conditions | None = None) -> dict:
    subckt_text = render_subckt(block, values)
    for text in (block.title, block.summary):
        if "\n" in text:
            raise ValueError(f"{block.name}: title and summary must be one line each")
    from circuits import __version__

    return {
        "block": block,
        "p": _formatted(values),
        "d": _derived(block, values),
        "name": block.name,
        "ports": block.port_list(values),
        "subckt": subckt_text,
        "models": models,
        "models_card": (model_card_text() if provenance and provenance.inline_models
                        else f".include {models}"),
        "model_sha256": model_card_sha256(),
        "kind": kind,
        "generator": spice_comment((provenance or Provenance()).command),
        "for_file": provenance is not None,  # a deck for a reviewer, or text for an in-process run
        "git_commit": spice_comment((provenance or Provenance()).git_commit or "") or None,
        "ngspice": spice_comment((provenance or Provenance()).ngspice or "") or None,
        "version": __version__,
        "conditions": spice_comment(conditions.text()) if conditions is not None else None,
        "param_rows": [(p.name, spice_number(values[p.name]), p.unit, p.description) for p in block.params],
    }


def render_subckt(block: Block, values: Mapping[str, float], name: str | None = None) -> str:
    """The ``.subckt`` text of ``block`` (named ``name``) and of all its sub-blocks.

    ``values`` are already validated; each child's overrides are validated by the
    child's own schema here.
    """
    name = spice_identifier(name or block.name, "subcircuit name")
    texts, sub = [], {}
    for key, (child_name, overrides) in (block.children(values) if block.children else {}).items():
        child = get_block(child_name)
        sub[key] = f"{name}__{spice_identifier(key, 'sub-block key')}"
        texts.append(render_subckt(child, child.resolve(overrides), sub[key]))
    texts.append(_ENV.get_template(block.template).render(p=_formatted(values), d=_derived(block, values),
                                                          block=block, name=name, sub=sub))
    return "".join(texts)


def render_data_subckt(template: str, derived: Mapping, name: str) -> str:
    """A ``.subckt`` rendered from data rather than block parameters (e.g. a crossbar's
    trained weights): ``derived`` is formatted like a block's derived values (numbers via
    spice_number, names via spice_identifier) and given to ``template`` as ``d``."""
    return _ENV.get_template(template).render(d=_formatted_tree(derived), p={},
                                              name=spice_identifier(name, "subcircuit name"))


def _harness_analyses(block: Block, values: Mapping[str, float]) -> tuple[Analysis, ...]:
    """The operating point (``.op``: what a reviewer expects of a bias harness; ngspice -b lists
    every node, device nodes included)."""
    return (Op(),)


def render(block_name: str, overrides: Mapping[str, object] | None = None, kind: str = "testbench",
           include_dir: Path | None = None, provenance: Provenance | None = None,
           conditions: Conditions | None = None) -> Netlist:
    """Render ``block_name`` with validated ``overrides``.

    ``kind="block"``: the subcircuit in an operating-point harness (supplies and
    inputs at their bias parameters); ``kind="testbench"``: its characterization
    bench with the block's own analyses. ``include_dir``: write the model path
    relative to that folder (for files), else absolute (for in-process runs).
    ``provenance``: a file for a reviewer (a deck): the header says which command wrote it,
    and the model card is included from the deck's own copy (``models/``) or inlined.
    ``conditions``: written into the netlist (``.temp``, the corner's shifts) and its header; None for
    in-process renders, whose engine applies the run's conditions (cosim.engines.conditions).
    """
    block = get_block(block_name)
    if kind == "testbench" and block.testbench_overrides:
        overrides = {**block.testbench_overrides, **(overrides or {})}
    values = block.resolve(overrides)
    models = DECK_MODEL_PATH if provenance is not None else model_include(include_dir)
    if kind == "block":
        template, analyses = "_harness.cir.j2", _harness_analyses(block, values)
    elif kind == "testbench":
        template, analyses = block.testbench, tuple(block.testbench_analyses(values))
    else:
        raise ValueError(f"kind must be 'block' or 'testbench', not {kind!r}")
    text = _ENV.get_template(template).render(**_context(block, values, models, kind, provenance, conditions))
    if conditions is not None:
        check_effective(text, conditions)  # --temp/--corner on a block without MOSFETs is refused
        text = apply_conditions(text, conditions)
    return Netlist(block=block.name, kind=kind, circuit=text, analyses=analyses, values=values)


def file_name(block_name: str, kind: str) -> str:
    return f"{block_name}.cir" if kind == "block" else f"{block_name}_tb.cir"


def render_all(provenance: Provenance, conditions: Conditions = NOMINAL) -> dict[str, str]:
    """Every registered block at its defaults and its testbench, as decks at ``conditions``: file
    name -> text."""
    from circuits.registry import all_blocks

    files = {}
    for block in all_blocks():
        for kind in ("block", "testbench"):
            files[file_name(block.name, kind)] = render(block.name, None, kind, provenance=provenance,
                                                            conditions=conditions).text()
    return files



def instance_card(instance: str, block: Block, values: Mapping[str, float], subckt_name: str,
                  nets: Mapping[str, str]) -> str:
    """``x<instance> net... <subckt>``: every port of ``block`` connected to ``nets[port]``.

    Ports missing from ``nets`` connect to the net of the same name.
    """
    from circuits.params import spice_node

    ports = block.port_list(values)
    unknown = set(nets) - {p.name for p in ports}
    if unknown:
        raise ValueError(f"{block.name} has no ports {sorted(unknown)}")
    connected = " ".join(spice_node(nets.get(p.name, p.name), f"net of {p.name}") for p in ports)
    return f"x{spice_identifier(instance, 'instance name')} {connected} {spice_identifier(subckt_name)}"


def port_nets(block, values, tag: str, rename: Mapping[str, str]) -> dict[str, str]:
    """Top-level net of every port: supplies get their own net per block (``vdd_n``),
    references are ground, the rest keep their names unless renamed."""
    nets = {}
    for port in block.port_list(values):
        if port.kind == "supply":
            nets[port.name] = f"{port.name}_{tag}"
        elif port.kind == "reference":
            nets[port.name] = "0"
        else:
            nets[port.name] = rename.get(port.name, port.name)
    return nets
