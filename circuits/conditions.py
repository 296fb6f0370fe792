"""Operating conditions of a simulation: the temperature and the global process corner.

This module is the one place for their numbers. Everything that simulates takes a
:class:`Conditions` (``--temp``, ``--corner`` on the command line; ``temp_C`` and ``corner`` as
sweep axes) and :func:`apply_conditions` writes it into the netlist text: a ``.temp`` card and,
off the typical corner, one global threshold shift and mobility factor per device type on every
MOSFET instance line (BSIM4 instance parameters ``delvto`` and ``mulu0``, the mechanism Monte-Carlo
mismatch uses per device, :mod:`circuits.mosfet_lines`). The model card is never edited.

**Temperature.** -40 .. 125 C (the usual industrial / automotive range); default 27 C, which is
the card's ``tnom`` and ngspice's own default, so a netlist without ``.temp`` runs at 27 C. What
follows temperature is what the BSIM4 card models (``kt1``, ``kt2``, ``ute``, ``ua1``, ``ub1``,
``uc1``, ``at``, junction terms) and ngspice's noise (4kT). Idealisations: resistors and
capacitors have no temperature coefficient (``tc1 = tc2 = 0``), and neither have the behavioural
models (``opamp_macro``, the ``dw_synapse`` state, the read path's ideal sources): the domain-wall
device's own temperature dependence is not modelled.

**Corners: assumptions, not foundry data.** PTM publishes typical cards only (the 2006 65 nm
bulk release, one NMOS and one PMOS card). The corner magnitudes below are assumed, taken over from
the one public PTM-derived kit with corner cards, NCSU FreePDK45 (its ``models_ff``,
``models_nom``, ``models_ss`` hspice cards of the general-purpose ``NMOS_VTG``/``PMOS_VTG``
devices, themselves built by NCSU from PTM 45 nm, :data:`FREEPDK45_VTG`), and cross-checked
against published measured corner lots of another process:

- |Vth|: FreePDK45 moves ``vth0`` by -25 / +25 mV (FF / SS) for both device types. That is 5.9 %
  of our NMOS ``vth0`` (0.423 V) and 6.8 % of our PMOS's (0.365 V); the MOSIS AMI C5N corner-wafer
  decks (lot T22Y, 2002) move the NMOS ``vth0`` by -44 / +39 mV on 0.670 V (6-7 %). We assume
  +-25 mV.
- Current factor: FreePDK45 also moves ``u0`` (NMOS +-2.2 %, PMOS 0), ``toxe`` (NMOS -3.5 / +2.6 %,
  PMOS -3.2 / +3.2 %) and ``lint`` (+-0.525 nm per side). An instance line can carry neither
  ``toxe`` nor ``lint``, so all three are folded into one mobility factor (``mulu0``), the current
  factor beta ~ u0 Cox / L_eff at our design length L = 80 nm (L_eff = L + xl - 2 lint = 39.5 nm
  on the PTM 65 nm card): :func:`freepdk45_shift` gives NMOS x1.088 / x0.928 and PMOS x1.061 /
  x0.944, rounded to x1.09 / x0.93 and x1.06 / x0.94. Longer devices see less of the L_eff part
  (at L = 400 nm it is 0.3 % instead of 2.7 %): for them the factor overstates the corner a little.
- FS / SF: NMOS fast and PMOS slow / NMOS slow and PMOS fast (first letter NMOS), with the same
  magnitudes; FreePDK45 has no skewed corners.
- Not varied: the oxide thickness and L_eff themselves (capacitances stay typical), series
  resistance, junction and gate leakage. Within-die mismatch is separate (Monte-Carlo,
  ``circuits.mismatch``) and adds to the corner shifts.

At W = 60 nm, L = 80 nm, |Vgs| = |Vds| = 1.1 V (27 C) these shifts give NMOS / PMOS on-currents of
+6.4 % / +10.9 % (FF) and -6.2 % / -10.4 % (SS) against TT (48.6 uA / 15.7 uA); FS and SF mix them
(tests/test_conditions.py measures them). Temperature moves them more: NMOS 59.3 / 48.6 / 32.7 uA,
PMOS 31.7 / 15.7 / 7.4 uA at -40 / 27 / 125 C.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from circuits.errors import InputError, ParameterError
from circuits.mosfet_lines import is_element, join_continuations, model_kinds, mosfet_model, shift_mosfet
from circuits.params import spice_number
from circuits.validate import check_choice, check_real

#: Default temperature (C): the PTM card's tnom and ngspice's default.
TEMP_DEFAULT_C = 27.0
#: Temperatures a run accepts (C), inclusive.
TEMP_RANGE_C = (-40.0, 125.0)
#: The temperatures the report shows every block's checks at (C).
REPORT_TEMPS_C = (-40.0, 27.0, 125.0)
#: The names of the conditions where parameters are given (sweep axes, fixed values).
CONDITION_NAMES = ("temp_C", "corner")
#: Their units (as a block parameter's unit is shown).
CONDITION_UNITS = MappingProxyType({"temp_C": "C", "corner": ""})
#: 0 C in kelvin (what ngspice adds to .temp).
ZERO_C_K = 273.15


@dataclass(frozen=True)
class DeviceShift:
    """A global shift of one device type: its |Vth| change (V; positive is slower) and the factor
    on its low-field mobility u0 (standing in for the current factor beta)."""

    delta_abs_vth_V: float
    mobility_factor: float

    def delvto_V(self, kind: str) -> float:
        """The ``delvto`` that changes |Vth| by ``delta_abs_vth_V``: ``delvto`` adds to ``vth0``,
        which is negative for PMOS."""
        return self.delta_abs_vth_V if kind == "n" else -self.delta_abs_vth_V

    @property
    def typical(self) -> bool:
        return self.delta_abs_vth_V == 0.0 and self.mobility_factor == 1.0

    def text(self) -> str:
        return f"|Vth| {self.delta_abs_vth_V * 1e3:+g} mV, u0 x{self.mobility_factor:g}"


@dataclass(frozen=True)
class Corner:
    name: str
    description: str
    nmos: DeviceShift
    pmos: DeviceShift

    def shift(self, kind: str) -> DeviceShift:
        return self.nmos if kind == "n" else self.pmos

    @property
    def typical(self) -> bool:
        return self.nmos.typical and self.pmos.typical

    def text(self) -> str:
        if self.typical:
            return f"{self.name} (typical: the PTM card as published)"
        return f"{self.name}: NMOS {self.nmos.text()}; PMOS {self.pmos.text()} (assumed, not foundry data)"


TYPICAL = DeviceShift(0.0, 1.0)
#: The assumed shifts (module docstring): fast and slow, per device type.
FAST = MappingProxyType({"n": DeviceShift(-0.025, 1.09), "p": DeviceShift(-0.025, 1.06)})
SLOW = MappingProxyType({"n": DeviceShift(+0.025, 0.93), "p": DeviceShift(+0.025, 0.94)})

#: The named global corners; first letter NMOS, second PMOS.
CORNERS = MappingProxyType({
    "TT": Corner("TT", "typical NMOS, typical PMOS", TYPICAL, TYPICAL),
    "FF": Corner("FF", "fast NMOS, fast PMOS", FAST["n"], FAST["p"]),
    "SS": Corner("SS", "slow NMOS, slow PMOS", SLOW["n"], SLOW["p"]),
    "FS": Corner("FS", "fast NMOS, slow PMOS", FAST["n"], SLOW["p"]),
    "SF": Corner("SF", "slow NMOS, fast PMOS", SLOW["n"], FAST["p"]),
})

#: The source values of the assumption: NCSU FreePDK45 hspice cards ``models_{ff,nom,ss}/
#: {NMOS,PMOS}_VTG.inc`` (vth0 in V, u0 in m^2/Vs, toxe and lint in m).
FREEPDK45_VTG = MappingProxyType({
    "n": {"ff": {"vth0": 0.3856, "u0": 0.046, "toxe": 1.10e-9, "lint": 4.275e-9},
          "nom": {"vth0": 0.4106, "u0": 0.045, "toxe": 1.14e-9, "lint": 3.75e-9},
          "ss": {"vth0": 0.4356, "u0": 0.044, "toxe": 1.17e-9, "lint": 3.225e-9}},
    "p": {"ff": {"vth0": -0.3592, "u0": 0.02, "toxe": 1.22e-9, "lint": 4.275e-9},
          "nom": {"vth0": -0.3842, "u0": 0.02, "toxe": 1.26e-9, "lint": 3.75e-9},
          "ss": {"vth0": -0.4092, "u0": 0.02, "toxe": 1.30e-9, "lint": 3.225e-9}},
})
#: The design length the lint change is folded in at, and the PTM 65 nm card's xl and lint (m).
L_REF_M = 80e-9
PTM65_XL_M = -30e-9
PTM65_LINT_M = 5.25e-9


def freepdk45_shift(kind: str, corner: str) -> DeviceShift:
    """The shift FreePDK45's ``corner`` ("ff" or "ss") card makes against its nominal card, as one
    |Vth| change and one current factor u0 Cox / L_eff at :data:`L_REF_M` on our card (unrounded)."""
    cards = FREEPDK45_VTG[kind]
    c, nom = cards[corner], cards["nom"]
    l_eff_nom = L_REF_M + PTM65_XL_M - 2 * PTM65_LINT_M
    l_eff = l_eff_nom - 2 * (c["lint"] - nom["lint"])
    factor = (c["u0"] / nom["u0"]) * (nom["toxe"] / c["toxe"]) * (l_eff_nom / l_eff)
    return DeviceShift(abs(c["vth0"]) - abs(nom["vth0"]), factor)


@dataclass(frozen=True)
class Conditions:
    """A temperature (C) and a global corner; validated (InputError naming ``temp_C`` or ``corner``)."""

    temp_C: float = TEMP_DEFAULT_C
    corner: str = "TT"

    def __post_init__(self) -> None:
        object.__setattr__(self, "temp_C", check_real("temp_C", self.temp_C, *TEMP_RANGE_C, unit="C"))
        check_choice("corner", self.corner, CORNERS)

    @classmethod
    def from_mapping(cls, data: Mapping | None) -> "Conditions":
        """From ``{"temp_C": ..., "corner": ...}`` (either may be missing; None: the defaults)."""
        data = dict(data or {})
        unknown = set(data) - set(CONDITION_NAMES)
        if unknown:
            raise ParameterError(f"operating conditions are temp_C and corner, not {', '.join(sorted(unknown))}")
        return cls(**data)

    @property
    def temp_K(self) -> float:
        return self.temp_C + ZERO_C_K

    @property
    def nominal(self) -> bool:
        """27 C, TT: what every characterization's checks and tolerances are stated for."""
        return self.temp_C == TEMP_DEFAULT_C and self.corner == "TT"

    def label(self) -> str:
        return f"{self.temp_C:g} C, {self.corner}"

    def as_dict(self) -> dict:
        return {"temp_C": self.temp_C, "corner": self.corner}

    def describe(self) -> dict:
        """What results files record: the conditions and what the corner assumes."""
        c = CORNERS[self.corner]
        return {**self.as_dict(), "corner_description": c.description,
                "nmos": {"delta_abs_vth_V": c.nmos.delta_abs_vth_V, "mobility_factor": c.nmos.mobility_factor},
                "pmos": {"delta_abs_vth_V": c.pmos.delta_abs_vth_V, "mobility_factor": c.pmos.mobility_factor},
                "note": "corner shifts are assumptions, not foundry data (circuits/conditions.py)"}

    def text(self) -> str:
        """One line for a netlist header."""
        return f"{self.temp_C:g} C (.temp {spice_number(self.temp_C)}), corner {CORNERS[self.corner].text()}"

    def cli_args(self) -> list[str]:
        """The command-line flags that ask for these conditions (none at the defaults)."""
        args = [] if self.temp_C == TEMP_DEFAULT_C else ["--temp", f"{self.temp_C:g}"]
        return args + ([] if self.corner == "TT" else ["--corner", self.corner])


NOMINAL = Conditions()

_MARKER = "* dwcosim operating conditions:"
_MARKER_LINE = re.compile(r"^\* dwcosim operating conditions: temp_C=(\S+) corner=(\S+)$", re.M)
_TEMP_CARD = re.compile(r"^\s*\.(temp\b|options?\b.*\btemp\s*=)", re.I | re.M)


def marker(conditions: Conditions) -> str:
    return f"{_MARKER} temp_C={conditions.temp_C!r} corner={conditions.corner}"


def conditions_in(circuit: str) -> Conditions | None:
    """The conditions :func:`apply_conditions` wrote into ``circuit``, or None."""
    found = _MARKER_LINE.search(circuit)
    return None if found is None else Conditions(float(found.group(1)), found.group(2))


def has_mosfets(circuit: str) -> bool:
    """Whether ``circuit`` has a MOSFET instance (the only devices temperature and corner act on)."""
    return any(is_element(line, "m") for line in circuit.splitlines())


def check_effective(circuit: str, conditions: Conditions) -> None:
    """Refuse conditions off 27 C / TT for a circuit they cannot change (no MOSFET: resistors,
    capacitors and behavioural models have no temperature or corner dependence here)."""
    if not conditions.nominal and not has_mosfets(circuit):
        field = "temp_C" if conditions.temp_C != TEMP_DEFAULT_C else "corner"
        raise InputError(f"{conditions.label()} would change nothing: the circuit simulated has no MOSFET "
                         "(resistors, capacitors and the behavioural models have no temperature or corner "
                         "dependence in dwcosim)", field)


def apply_conditions(circuit: str, conditions: Conditions, base_dir: Path | None = None) -> str:
    """``circuit`` (netlist text without ``.end``) at ``conditions``: a ``.temp`` card at its end and,
    off TT, the corner's ``delvto``/``mulu0`` on every MOSFET line (added to / multiplied with what a
    line already carries, e.g. a Monte-Carlo draw).

    Applying the same conditions twice changes nothing (the text carries a marker); different ones,
    or a circuit that sets its own temperature, are refused (ParameterError)."""
    if not isinstance(conditions, Conditions):
        raise TypeError(f"conditions must be a Conditions, not {type(conditions).__name__}")
    have = conditions_in(circuit)
    if have is not None:
        if have == conditions:
            return circuit
        raise ParameterError(f"the circuit is already at {have.label()}; it cannot also run at {conditions.label()}")
    if _TEMP_CARD.search(circuit):
        raise ParameterError("the circuit sets its own temperature (.temp or .options temp=); the operating "
                             "conditions write it (temp_C)")
    corner = CORNERS[conditions.corner]
    lines = circuit.splitlines()
    if not corner.typical:
        kinds = model_kinds(circuit, base_dir)
        out: list[str] = []
        group: list[str] = []

        def flush() -> None:
            if not group:
                return
            if is_element(group[0], "m"):
                (line,) = join_continuations("\n".join(group))
                device = line.split()[0].lower()
                kind = mosfet_model(line, kinds, device)
                shift = corner.shift(kind)
                out.append(shift_mosfet(line, shift.delvto_V(kind), shift.mobility_factor, device))
            else:
                out.extend(group)
            group.clear()

        for line in lines:
            if line.startswith("+") and group:
                group.append(line)
            else:
                flush()
                group.append(line)
        flush()
        lines = out
    lines += [f"* operating conditions: {conditions.text()}", marker(conditions),
              f".temp {spice_number(conditions.temp_C, 'temp_C')}"]
    return "\n".join(lines) + "\n"
