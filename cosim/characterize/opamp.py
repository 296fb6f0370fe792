"""Characterization of ``opamp`` (transistor level): see :mod:`cosim.characterize.opamp_metrics`."""

from __future__ import annotations

from typing import Mapping

from cosim.characterize import Characterization
from cosim.characterize.opamp_metrics import characterize_opamp


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    return characterize_opamp("opamp", engine, overrides)
