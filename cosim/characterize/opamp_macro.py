"""Characterization of ``opamp_macro`` on the same bench and metrics as ``opamp``."""

from __future__ import annotations

from typing import Mapping

from cosim.characterize import Characterization
from cosim.characterize.opamp_metrics import characterize_opamp


def characterize(engine, overrides: Mapping[str, object] | None = None) -> Characterization:
    return characterize_opamp("opamp_macro", engine, overrides)
