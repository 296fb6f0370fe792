"""A non-editable install (wheel into a fresh venv) finds its models and templates and its netlists run."""

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # long SPICE or subprocess runs (CI runs them: `make test`)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory, ngspice_available):
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist)],
                   cwd=REPO, check=True, capture_output=True)
    wheel = next(dist.glob("dwcosim-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True)
    # Dependencies (numpy, PySpice, ...) from this interpreter's site-packages, as a
    # plain path: .pth files there (our editable install) are not processed.
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                        text=True).strip())
    (site / "zz_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv, tmp


def test_wheel_ships_models_and_templates(installed):
    venv, tmp = installed
    code = ("import cosim, circuits.render as r, circuits.model_cards as p; "
            "print(cosim.__file__); print(p.models_dir()); print(r.TEMPLATE_DIR)")
    out = subprocess.check_output([str(venv / "bin" / "python"), "-c", code], cwd=tmp, text=True).split()
    assert all(str(venv) in line for line in out), out
    assert out[1].endswith("circuits/_models")


def test_wheel_netlists_run(installed):
    """The wheel's `dwcosim netlist --all` writes the committed netlists (its --check against netlists/, which
    test_render runs one by one with plain ngspice); two of its own files run with plain ngspice from anywhere,
    and a characterization runs from the wheel."""
    venv, tmp = installed
    out = tmp / "netlists"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    dwcosim = str(venv / "bin" / "dwcosim")
    # from the repository, as its Makefile writes them (the command is in their headers); the console script
    # imports the wheel's packages, not the checkout's
    check = subprocess.run([dwcosim, "netlist", "--all", "--check", "--out", "netlists"],
                           cwd=REPO, capture_output=True, text=True, env=env)
    assert check.returncode == 0, check.stdout[-2000:] + check.stderr[-2000:]
    subprocess.run([dwcosim, "netlist", "--all", "--out", str(out)], cwd=tmp, check=True, capture_output=True, env=env)
    files = {f.name for f in out.glob("*.cir")}
    assert files == {f.name for f in (REPO / "netlists").glob("*.cir")}
    for name in ("diffpair_neuron.cir", "opfree_feedback_tb.cir"):
        proc = subprocess.run(["ngspice", "-b", str(out / name)], cwd="/", capture_output=True, text=True)
        assert proc.returncode == 0, name + proc.stdout[-1000:]
    proc = subprocess.run([dwcosim, "characterize", "diffpair_neuron", "--json",
                           "--out", str(tmp / "char")], cwd=tmp, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ok"] is True
