"""The package layers hold (import-linter contracts in pyproject.toml) and every module imports on its own."""

import os
import pkgutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import circuits
import cosim

REPO = Path(__file__).resolve().parents[1]


def _modules() -> list[str]:
    names = ["circuits", "cosim"]
    for package in (circuits, cosim):
        names += [m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")]
    return sorted(names)


def test_import_contracts_hold():
    """circuits never imports cosim; the CLI sits on the library, never the reverse; no cycles."""
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run([str(lint), "--config", str(REPO / "pyproject.toml"), "--no-cache"], cwd=REPO,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "Contracts: 3 kept, 0 broken." in proc.stdout


@pytest.mark.slow
def test_every_module_imports_on_its_own():
    """A fresh interpreter per module: no module relies on another having been imported first."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def run(name):
        proc = subprocess.run([sys.executable, "-c", f"import {name}"], cwd=REPO, capture_output=True, text=True,
                              env=env)
        return name, proc.returncode, proc.stderr[-1500:]

    modules = _modules()
    assert len(modules) > 80
    with ThreadPoolExecutor(max_workers=2) as pool:
        failed = [(n, err) for n, rc, err in pool.map(run, modules) if rc != 0]
    assert not failed, "\n".join(f"{n}:\n{err}" for n, err in failed)


def test_lint_clean():
    """ruff (pyproject.toml [tool.ruff]): no unused imports, undefined names or syntax slips."""
    ruff = Path(sys.executable).with_name("ruff")
    proc = subprocess.run([str(ruff), "check", "--no-cache", "."], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-4000:]
