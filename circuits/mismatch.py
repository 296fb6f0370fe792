"""Per-transistor Monte-Carlo mismatch (Pelgrom) applied to rendered netlist text.

Every MOSFET instance line (``m<name> d g s b <model> w=... l=... [m=...]``) gets
``delvto=`` (threshold shift, V) and ``mulu0=`` (mobility multiplier, standing
in for the current factor beta = mu Cox W/L) drawn from normal distributions:

    sigma(dVT)        = A_VT   / sqrt(2 W L m)
    sigma(dbeta/beta) = A_beta / sqrt(2 W L m)

``A_VT`` and ``A_beta`` are Pelgrom's coefficients as they are quoted in the
literature, i.e. for the *difference* between two identical devices
(Pelgrom, Duinmaijer, Welbers, IEEE JSSC 24(5), 1989: sigma(dP) = A_P / sqrt(WL));
each device therefore gets 1/sqrt(2) of it, so that a matched pair shows
sigma(VT1 - VT2) = A_VT / sqrt(W L).

Draws are reproducible: the random numbers of a device depend only on the
sample seed and the device's hierarchical name (``xdut.m_in1``), not on the
order of lines or on other devices. Each instance of a subcircuit that
contains MOSFETs (directly or deeper) is given its own copy
(``<subckt>__mc_<path>``) so that two instances of one subcircuit mismatch
independently.

ngspice 39 (BSIM4) accepts ``delvto`` and ``mulu0`` on instance lines, also
inside ``.subckt`` (checked: tests/test_mismatch.py). ``delvto`` adds to the
model's ``vth0``; for PMOS (negative ``vth0``) a positive shift lowers |VT|.
Since the distribution is symmetric this only fixes the sign convention.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from circuits.errors import ParameterError

from circuits import mosfet_lines
from circuits.params import Param, parse_number, spice_number

# Coefficients are given in the units designers quote them in.
MISMATCH_PARAMS = (
    Param("avt_n", "mV*um", 3.5, 0.0, 50.0,
          "NMOS threshold mismatch coefficient A_VT (pair difference); default: assumption for "
          "65 nm bulk (about 1 mV*um per nm of oxide plus halo-implant excess), see docs/sweeps.md"),
    Param("avt_p", "mV*um", 3.5, 0.0, 50.0,
          "PMOS threshold mismatch coefficient A_VT (pair difference)"),
    Param("abeta_n", "%*um", 1.0, 0.0, 20.0,
          "NMOS current-factor mismatch coefficient A_beta (pair difference)"),
    Param("abeta_p", "%*um", 1.0, 0.0, 20.0,
          "PMOS current-factor mismatch coefficient A_beta (pair difference)"),
)
MISMATCH_SCHEMA = {p.name: p for p in MISMATCH_PARAMS}

# MOSFET lines are found and rewritten as the global corner shifts do (circuits.mosfet_lines).
KNOWN_MODELS = mosfet_lines.KNOWN_MODELS


@dataclass(frozen=True)
class MismatchModel:
    """Pelgrom coefficients (pair-difference convention) in mV*um and %*um."""

    avt_n: float = 3.5
    avt_p: float = 3.5
    abeta_n: float = 1.0
    abeta_p: float = 1.0

    @classmethod
    def from_mapping(cls, values: Mapping[str, object] | None) -> "MismatchModel":
        checked = {}
        for key, raw in (values or {}).items():
            if key not in MISMATCH_SCHEMA:
                raise ParameterError(f"{key!r} is not a mismatch coefficient; known: "
                                     f"{', '.join(MISMATCH_SCHEMA)}")
            checked[key] = MISMATCH_SCHEMA[key].check(raw)
        return cls(**checked)

    def as_dict(self) -> dict[str, float]:
        return {"avt_n": self.avt_n, "avt_p": self.avt_p, "abeta_n": self.abeta_n,
                "abeta_p": self.abeta_p}

    def sigmas(self, kind: str, w: float, l: float, mult: float = 1.0) -> tuple[float, float]:
        """(sigma of delvto in V, sigma of dbeta/beta) of one device; W, L in metres."""
        area_um2 = (w * 1e6) * (l * 1e6) * mult
        avt, abeta = (self.avt_n, self.abeta_n) if kind == "n" else (self.avt_p, self.abeta_p)
        scale = 1.0 / math.sqrt(2.0 * area_um2)
        return avt * 1e-3 * scale, abeta * 1e-2 * scale


@dataclass(frozen=True)
class DeviceDraw:
    device: str
    kind: str
    w: float
    l: float
    mult: float
    delvto: float
    mulu0: float

    def as_dict(self) -> dict:
        return self.__dict__.copy()


@dataclass
class MismatchedCircuit:
    text: str
    draws: list[DeviceDraw] = field(default_factory=list)


def _device_rng(seed: int, device: str) -> np.random.Generator:
    digest = hashlib.sha256(device.encode("utf-8")).digest()
    return np.random.default_rng([int(seed), int.from_bytes(digest[:8], "little")])


def draw_device(model: MismatchModel, seed: int, device: str, kind: str, w: float, l: float,
                mult: float = 1.0) -> DeviceDraw:
    sigma_vt, sigma_beta = model.sigmas(kind, w, l, mult)
    z_vt, z_beta = _device_rng(seed, device).standard_normal(2)
    # A current factor cannot change sign; 8 sigma of a 1 %*um device is far from 0.
    mulu0 = max(1.0 + sigma_beta * z_beta, 0.05)
    return DeviceDraw(device, kind, w, l, mult, float(sigma_vt * z_vt), float(mulu0))


_join_continuations = mosfet_lines.join_continuations
_model_kinds = mosfet_lines.model_kinds
_is_element = mosfet_lines.is_element
_ASSIGN = mosfet_lines.ASSIGNMENT


def _subckt_ref(tokens: list[str]) -> int:
    """Index of the subcircuit name in an X line's tokens (last token before any parameter)."""
    end = len(tokens)
    for i, tok in enumerate(tokens[1:], start=1):
        if "=" in tok or tok.lower() == "params:":
            end = i
            break
    return end - 1


def _sanitize(path: str) -> str:
    return re.sub(r"[^a-z0-9_]", "_", path.lower())


#: A testbench comment naming top-level instances that stand for one physical instance measured in several
#: conditions (``* dwcosim mismatch: one instance xd0 xd1 ...``): all of them get the first one's draws.
ONE_INSTANCE_DIRECTIVE = "* dwcosim mismatch: one instance"


def one_instance_directive(instances) -> str:
    """The comment line that makes ``instances`` (top-level X names) share the first one's draws."""
    names = [str(n).lower() for n in instances]
    if not names or any(not re.fullmatch(r"x[a-z0-9_]*", n) for n in names):
        raise ParameterError(f"mismatch: one-instance names must be X instance names, got {names!r}")
    return f"{ONE_INSTANCE_DIRECTIVE} {' '.join(names)}"


def _instance_aliases(lines: list[str]) -> dict[str, str]:
    aliases: dict[str, str] = {}
    for line in lines:
        if line.strip().lower().startswith(ONE_INSTANCE_DIRECTIVE):
            names = line.strip().lower()[len(ONE_INSTANCE_DIRECTIVE):].split()
            aliases.update({n: names[0] for n in names[1:]})
    return aliases


def apply_mismatch(circuit: str, model: MismatchModel, seed: int,
                   base_dir: Path | None = None) -> MismatchedCircuit:
    """``circuit`` with per-device ``delvto``/``mulu0`` appended to every MOSFET line.

    Instances named in a :data:`ONE_INSTANCE_DIRECTIVE` line share the first one's draws (each keeps its
    own subcircuit copy); the draws are listed once.

    Refuses (ParameterError) MOSFETs whose W/L are not plain numbers, unknown
    model types, lines that already set ``delvto``/``mulu0`` and nested
    ``.subckt`` definitions.
    """
    lines = _join_continuations(circuit)
    aliases = _instance_aliases(lines)
    kinds = _model_kinds(circuit, base_dir)
    # Split into top-level lines and subcircuit definitions.
    top: list[tuple[str, object]] = []  # ("line", text) | ("subckt", name)
    subckts: dict[str, tuple[str, list[str], str]] = {}
    current: str | None = None
    for line in lines:
        s = line.strip().lower()
        if s.startswith(".subckt"):
            if current is not None:
                raise ParameterError("mismatch: nested .subckt definitions are not supported")
            current = s.split()[1]
            subckts[current] = (line, [], "")
            top.append(("subckt", current))
        elif s.startswith(".ends") and current is not None:
            header, body, _ = subckts[current]
            subckts[current] = (header, body, line)
            current = None
        elif current is not None:
            subckts[current][1].append(line)
        else:
            top.append(("line", line))

    has_mos: dict[str, bool] = {}

    def contains_mos(name: str, stack=()) -> bool:
        if name in has_mos:
            return has_mos[name]
        if name in stack:
            raise ParameterError(f"mismatch: recursive subcircuit {name}")
        found = False
        for line in subckts[name][1]:
            if _is_element(line, "m"):
                found = True
            elif _is_element(line, "x"):
                toks = line.split()
                ref = toks[_subckt_ref(toks)].lower()
                if ref in subckts and contains_mos(ref, stack + (name,)):
                    found = True
        has_mos[name] = found
        return found

    draws: list[DeviceDraw] = []
    drawn: set[str] = set()
    copies: dict[str, list[str]] = {name: [] for name in subckts}

    def mos_line(line: str, device: str) -> str:
        try:
            kind = mosfet_lines.mosfet_model(line, kinds, device)
        except ParameterError as exc:
            raise ParameterError(f"mismatch: {exc}") from None
        params = mosfet_lines.instance_values(line)
        for forbidden in ("delvto", "mulu0"):
            if forbidden in params:
                raise ParameterError(f"mismatch: device {device} already sets {forbidden} (mismatch is applied "
                                     "to the rendered circuit, before the corner's global shifts)")
        try:
            w = parse_number(params["w"], f"{device} w")
            l = parse_number(params["l"], f"{device} l")
            mult = parse_number(params.get("m", "1"), f"{device} m")
        except KeyError as exc:
            raise ParameterError(f"mismatch: device {device} has no {exc.args[0]}= (needed for "
                                 "sigma = A / sqrt(W L))") from None
        except ParameterError as exc:
            raise ParameterError(f"mismatch: device {device}: W, L and m must be plain numbers "
                                 f"({exc})") from None
        d = draw_device(model, seed, device, kind, w, l, mult)
        if device not in drawn:
            drawn.add(device)
            draws.append(d)
        return (f"{line.rstrip()} delvto={spice_number(d.delvto, 'delvto')} "
                f"mulu0={spice_number(d.mulu0, 'mulu0')}")

    def rewrite(line: str, prefix: str, key: str) -> str:
        """``prefix``: the hierarchical path (names the copies); ``key``: the path the draws depend on."""
        if _is_element(line, "m"):
            return mos_line(line, key + line.split()[0].lower())
        if _is_element(line, "x"):
            toks = line.split()
            i = _subckt_ref(toks)
            ref = toks[i].lower()
            if ref in subckts and contains_mos(ref):
                inst = toks[0].lower()
                toks[i] = instantiate(ref, prefix + inst, key + (aliases.get(inst, inst) if not key else inst))
                return " ".join(toks)
        return line

    def instantiate(name: str, path: str, key: str) -> str:
        new_name = f"{name}__mc_{_sanitize(path)}"
        header, body, ends = subckts[name]
        htoks = header.split()
        htoks[1] = new_name
        out = [" ".join(htoks)] + [rewrite(line, path + ".", key + ".") for line in body] + [f".ends {new_name}"]
        copies[name].extend(out)
        return new_name

    out: list[str] = []
    pending_top = [(k, v) for k, v in top]
    rewritten_top = [(k, rewrite(v, "", "") if k == "line" else v) for k, v in pending_top]
    for kind, value in rewritten_top:
        if kind == "line":
            out.append(value)
        else:
            header, body, ends = subckts[value]
            out.extend([header, *body, ends or f".ends {value}"])
            out.extend(copies[value])
    return MismatchedCircuit(text="\n".join(out) + ("\n" if circuit.endswith("\n") else ""),
                             draws=draws)
