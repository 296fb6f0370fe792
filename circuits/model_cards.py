"""Where the PTM 65 nm model cards and device data (``models/``) are found.

``models/`` sits at the top of a checkout; a wheel ships it as ``circuits/_models``
(see ``pyproject.toml``). Both layouts are looked up here, nowhere else.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent

#: The PTM 65 nm bulk card (NMOS ``ptm65n``, PMOS ``ptm65p``).
MODEL_FILE_NAME = "ptm65nm_bulk.lib"


def models_dir() -> Path:
    """Directory holding the model cards and device data."""
    for candidate in (_PACKAGE_DIR / "_models", _PACKAGE_DIR.parent / "models"):
        if (candidate / MODEL_FILE_NAME).is_file():
            return candidate
    raise FileNotFoundError(
        "dwcosim model directory not found (looked for circuits/_models and ./models); "
        "reinstall the package"
    )


def model_card_path() -> Path:
    """The PTM 65 nm bulk model card."""
    return models_dir() / MODEL_FILE_NAME
