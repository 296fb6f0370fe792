"""MOSFET instance lines in netlist text: what global corner shifts (:mod:`circuits.conditions`) and
per-device Monte-Carlo mismatch (``circuits.mismatch``) both rewrite.

Both work the same way: every MOSFET instance line (``m<name> d g s b <model> w=... l=...``) gets
the BSIM4 instance parameters ``delvto`` (a threshold shift in V, added to the model's ``vth0``)
and ``mulu0`` (a multiplier of the low-field mobility ``u0``). The model card itself is never
edited. ngspice 39 accepts both on instance lines, also inside ``.subckt`` (tests/test_mismatch.py,
tests/test_conditions.py measure their effect).
"""

from __future__ import annotations

import re
from pathlib import Path

from circuits.errors import ParameterError
from circuits.params import parse_number, spice_number

#: Model names of the PTM card (models/ptm65nm_bulk.lib) and their type; ``.model`` cards found in a
#: circuit or in the files it includes extend this.
KNOWN_MODELS = {"ptm65n": "n", "ptm65p": "p"}

_MODEL_CARD = re.compile(r"^\s*\.model\s+([a-z0-9_.]+)\s+(nmos|pmos)\b", re.I | re.M)
_INCLUDE = re.compile(r"^\s*\.(?:include|lib)\s+(\S+)", re.I | re.M)
ASSIGNMENT = re.compile(r"([a-z_][a-z0-9_]*)\s*=\s*(\S+)", re.I)


def join_continuations(text: str) -> list[str]:
    """The lines of ``text`` with ``+`` continuation lines joined to the line they continue."""
    lines: list[str] = []
    for line in text.splitlines():
        if line.startswith("+") and lines:
            lines[-1] = lines[-1].rstrip() + " " + line[1:].strip()
        else:
            lines.append(line)
    return lines


def model_kinds(text: str, base_dir: Path | None = None) -> dict[str, str]:
    """Model name -> ``"n"`` or ``"p"``: the PTM card's and every ``.model`` card in ``text`` or in a
    file it includes (relative includes are looked up under ``base_dir``)."""
    kinds = dict(KNOWN_MODELS)
    sources = [text]
    for match in _INCLUDE.finditer(text):
        path = Path(match.group(1).strip("'\""))
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if path.is_file():
            sources.append(path.read_text(errors="replace"))
    for source in sources:
        for name, kind in _MODEL_CARD.findall(source):
            kinds[name.lower()] = kind.lower()[0]
    return kinds


def is_element(line: str, letter: str) -> bool:
    """Whether ``line`` is an element line of kind ``letter`` (``m``, ``x``, ...)."""
    s = line.lstrip()
    return bool(s) and s[0].lower() == letter and not s.startswith(("*", "."))


def mosfet_model(line: str, kinds: dict[str, str], device: str) -> str:
    """``"n"`` or ``"p"``: the type of the MOSFET on ``line`` (its sixth field names the model)."""
    toks = line.split()
    if len(toks) < 6:
        raise ParameterError(f"MOSFET line {line.strip()!r} has too few fields")
    model_name = toks[5].lower()
    if model_name not in kinds:
        raise ParameterError(f"device {device}: model {model_name!r} is not a known NMOS/PMOS model "
                             f"(known: {', '.join(sorted(kinds))})")
    return kinds[model_name]


def instance_values(line: str) -> dict[str, str]:
    """The ``name=value`` instance parameters of a MOSFET line (names lower-cased)."""
    return {k.lower(): v for k, v in ASSIGNMENT.findall(" ".join(line.split()[6:]))}


def shift_mosfet(line: str, delvto_V: float, mulu0: float, device: str) -> str:
    """``line`` with ``delvto_V`` added to its ``delvto`` and its ``mulu0`` multiplied by ``mulu0``
    (each written once, through :func:`circuits.params.spice_number`; absent means 0 and 1)."""
    params = instance_values(line)
    try:
        old_delvto = parse_number(params.get("delvto", "0"), f"{device} delvto")
        old_mulu0 = parse_number(params.get("mulu0", "1"), f"{device} mulu0")
    except ParameterError as exc:
        raise ParameterError(f"device {device}: delvto and mulu0 must be plain numbers ({exc})") from None
    line = re.sub(r"\s*=\s*", "=", line)
    kept = [tok for tok in line.split() if tok.split("=", 1)[0].lower() not in ("delvto", "mulu0")]
    indent = line[: len(line) - len(line.lstrip())]
    return (f"{indent}{' '.join(kept)} delvto={spice_number(old_delvto + delvto_V, 'delvto')} "
            f"mulu0={spice_number(old_mulu0 * mulu0, 'mulu0')}")


def count_mosfets(text: str) -> int:
    """Transistors of the circuit ``text`` describes: its top-level MOSFETs and those of every subcircuit
    instance, expanded through the hierarchy; a device with ``m=K`` counts K (K parallel devices)."""
    own: dict[str, int] = {}
    children: dict[str, list[str]] = {}
    top_m, top_x = 0, []
    current = None
    for line in join_continuations(text):
        s = line.strip()
        low = s.lower()
        if low.startswith(".subckt"):
            current = low.split()[1]
            own[current], children[current] = 0, []
        elif low.startswith(".ends"):
            current = None
        elif is_element(s, "m") or is_element(s, "x"):
            if is_element(s, "m"):
                count = int(round(float(instance_values(s).get("m", "1"))))
                if current is None:
                    top_m += count
                else:
                    own[current] += count
            else:
                name = [t for t in s.split()[1:] if "=" not in t][-1].lower()
                (top_x if current is None else children[current]).append(name)

    memo: dict[str, int] = {}

    def total(name: str) -> int:
        if name not in memo:
            memo[name] = own.get(name, 0) + sum(total(c) for c in children.get(name, []))
        return memo[name]

    return top_m + sum(total(name) for name in top_x)
