"""The one error tree (circuits.errors) and how the command line shows it."""

import importlib
import inspect
import pkgutil

import pytest

import circuits
import cosim
from circuits.errors import DwcosimError, InputError, ParameterError, RunError, SetupError, SimulationError
from cosim.cli import main


def _project_exceptions():
    """Every exception class defined in a project module."""
    found = {}
    for package in (circuits, cosim):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name == "cosim.testing":
                continue  # the pytest plugin: imports pytest, defines no errors
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == info.name:
                    found[f"{info.name}.{name}"] = obj
    return found


def test_every_project_error_is_in_the_tree_with_its_exit_code():
    errors = _project_exceptions()
    assert "cosim.engines.errors.NetlistError" in errors and "cosim.training.mnist.FetchError" in errors
    for name, cls in errors.items():
        if cls in (DwcosimError, RunError):
            continue  # the roots themselves
        assert issubclass(cls, DwcosimError), f"{name} is outside the error tree"
        assert issubclass(cls, (InputError, RunError)), f"{name}: neither an input nor a run error"
        assert cls.exit_code == (2 if issubclass(cls, InputError) else 1), name
    assert issubclass(ParameterError, InputError) and issubclass(SimulationError, RunError)
    assert issubclass(errors["cosim.engines.spinit.NgspiceNotFound"], SetupError)


def test_input_error_names_its_field():
    exc = InputError("must be > 0, got -1", "t_sample")
    assert str(exc) == "t_sample: must be > 0, got -1" and exc.field == "t_sample"
    assert exc.with_field_name("--t-sample") == "--t-sample: must be > 0, got -1"
    assert InputError("no field").with_field_name("--x") == "no field"


@pytest.mark.parametrize("argv, shown", [
    (["cosim", "--t-sample", "2u"], "dwcosim cosim: error: --t-sample: must be a finite number in [1e-10, 1e-06] s"),
    (["cosim", "--t-pulse", "1ns"], "dwcosim cosim: error: --t-pulse: pulse width must be one of 0.5ns, 5ns"),
    (["cosim", "--node", "11"], "dwcosim cosim: error: --node: must be an integer in 1..10, got 11"),
    (["cosim", "--sample-fraction", "nan"], "dwcosim cosim: error: --sample-fraction: must be a finite number"),
    (["closed-loop", "--t-read", "2u"], "dwcosim closed-loop: error: --t-read: must be a finite number in [1e-09, 1e-06] s"),
    (["closed-loop", "--outputs", "11"], "dwcosim closed-loop: error: --outputs: must be an integer in 1..10"),
    (["train", "--lambda", "0"], "dwcosim train: error: --lambda: must be a finite number > 0, got 0"),
    (["fetch-mnist", "--mirror", "ftp://x/", "--dest", "unused"],
     "dwcosim fetch-mnist: error: --mirror: must be an http:// or https:// base URL"),
])
def test_cli_shows_the_field_as_its_flag_and_exits_2(argv, shown, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(shown), err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_setup_error_exits_1_with_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no ngspice on PATH
    assert main(["characterize", "diffpair_neuron", "--engine", "batch", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "dwcosim characterize: failed: ngspice not found on PATH; install it: apt-get install" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()
