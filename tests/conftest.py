"""Shared fixtures: engines, the shared/ reference folder, and the CI rule.

In CI (``$CI`` set) nothing that matters may be skipped: a missing ngspice or
reference folder is a failure there, a skip only on a developer's machine.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def require(condition: bool, reason: str) -> None:
    """Skip locally, fail in CI, when a prerequisite is missing."""
    if condition:
        return
    if os.environ.get("CI"):
        pytest.fail(f"required in CI: {reason}")
    pytest.skip(reason)


def pytest_configure(config) -> None:
    """In CI the plugin's own rule agrees with ours: a test that needs ngspice fails without it."""
    if os.environ.get("CI") and config.pluginmanager.hasplugin("dwcosim"):
        config.option.dwcosim_simulator = "required"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    path = Path(os.environ.get("DWCOSIM_SHARED", REPO.parent / "shared")).resolve()
    require((path / "reference" / "ptm65" / "65nm_bulk.pm").is_file(),
            f"shared reference folder not found at {path} (set DWCOSIM_SHARED)")
    return path


@pytest.fixture(scope="session")
def ngspice_available() -> None:
    require(shutil.which("ngspice") is not None, "ngspice is not installed")


@pytest.fixture(scope="session")
def batch_engine(ngspice_available):
    from cosim.engines import BatchEngine

    with BatchEngine() as engine:
        yield engine


@pytest.fixture(scope="session")
def shared_engine(ngspice_available, dwcosim_engine):
    """The plugin's session engine (cosim.testing), so the suite runs one worker."""
    return dwcosim_engine


@pytest.fixture(params=["shared", "batch"])
def engine(request, shared_engine, batch_engine):
    return shared_engine if request.param == "shared" else batch_engine


@pytest.fixture(scope="session")
def default_characterization(shared_engine):
    """``default_characterization(block)``: the block's characterization at its defaults on the
    shared engine, computed once per session (the regression test and the block tests share it)."""
    from cosim.characterize import characterize

    done = {}

    def get(block: str):
        if block not in done:
            done[block] = characterize(block, shared_engine)
        return done[block]

    return get
