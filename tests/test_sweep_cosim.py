"""The co-simulation as a sweep target: i_write error as a metric, neuron/feedback parameters swept."""

import json

import pytest

from circuits.errors import ParameterError
from circuits.errors import InputError
from cosim.sweep import run_sweep, spec_from_mapping

SPEC = {"target": "cosim", "name": "current", "metrics": ["i_write_nrmse", "y_nrmse", "samples_unsettled"],
        "target_options": {"iterations": "0:12"}, "params": {"neuron__r_load": ["45k", "55k"]}}


@pytest.fixture(autouse=True)
def golden_only(monkeypatch, tmp_path):
    # the golden stream, whatever MNIST the machine has, so the expected numbers hold
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))


def test_cosim_sweep_reports_i_write_error_and_caches(tmp_path, ngspice_available):
    out = tmp_path / "sw"
    run = run_sweep(spec_from_mapping(SPEC), out, workers=2, progress=False, cache_dir=tmp_path / "c")
    s = run.summary()
    assert (s["points"], s["ok"], s["computed"]) == (2, 2, 2)
    doc = json.loads((out / "results.json").read_text())
    for point in doc["points"]:
        # the 5 ns current-neuron configuration: NRMSE about 0.01 (tests/test_cosim.py)
        assert 0 < point["metrics"]["i_write_nrmse"] < 0.03
        assert point["metrics"]["samples_unsettled"] == 0
    again = run_sweep(spec_from_mapping(SPEC), out, workers=1, progress=False, cache_dir=tmp_path / "c")
    assert again.summary()["computed"] == 0


def test_cosim_sweep_refuses_bad_parameters_before_running(tmp_path):
    with pytest.raises(ParameterError, match="r_load"):
        run_sweep(spec_from_mapping({**SPEC, "params": {"neuron__r_load": ["1"]}}), tmp_path / "a", progress=False)
    with pytest.raises(ParameterError, match="neuron__NAME"):
        run_sweep(spec_from_mapping({**SPEC, "params": {"r_load": ["50k"]}}), tmp_path / "b", progress=False)
    with pytest.raises(InputError, match="unknown"):
        run_sweep(spec_from_mapping({**SPEC, "target_options": {"bogus": 1}}), tmp_path / "c", progress=False)
    with pytest.raises(InputError, match=r"^read__v_source: 300 mV: the current neuron can be sized for V_source "
                                         r"0\.216 \.\. 43\.1 mV only"):
        run_sweep(spec_from_mapping({**SPEC, "params": {"read__v_source": ["1m", "0.3"]}}), tmp_path / "d",
                  progress=False)
    with pytest.raises(InputError, match="feedback__n_inputs|n_inputs is set by the co-simulation"):
        run_sweep(spec_from_mapping({**SPEC, "params": {"feedback__n_inputs": [0, 1]}}), tmp_path / "e",
                  progress=False)
    assert not any((tmp_path / d).exists() for d in "abcde")


def test_cosim_sweep_accepts_the_default_as_a_swept_value(tmp_path):
    """An axis through the default (50k is current_neuron's r_load) is a sweep, not an echo."""
    spec = spec_from_mapping({**SPEC, "params": {"neuron__r_load": ["45k", "50k"]}})
    assert [p.values["neuron__r_load"] for p in spec.points()] == [45e3, 50e3]


def test_render_command_reproduces_the_point(tmp_path):
    from cosim.sweep.targets import make_target

    target = make_target("cosim", "current", {"iterations": "0:12"})
    command = target.render_command({"neuron__r_load": 55e3, "feedback__k_mult": 1.6})
    assert command == ("dwcosim cosim --neuron current --t-pulse 5ns --iterations 0:12 "
                       "--set-neuron r_load=55k --set-feedback k_mult=1.6")


def test_cosim_sweep_reports_energy_and_draws_the_pareto_plot(tmp_path, ngspice_available):
    """Energy per sample is a metric (issue 14): a sweep over the sample time shows it against the
    NRMSE, with a Pareto plot when both are metrics."""
    # four metrics: the plots are drawn in forked workers; the Pareto plots once, over all of them
    spec = {"target": "cosim", "name": "current", "metrics": ["i_write_nrmse", "y_nrmse", "energy_per_sample_J",
                                                               "energy_read_per_sample_J"],
            "target_options": {"iterations": "0:8"}, "params": {"run__t_sample": ["5n", "10n"]}}
    out = tmp_path / "sw"
    run_sweep(spec_from_mapping(spec), out, workers=2, progress=False, cache_dir=tmp_path / "c")
    doc = json.loads((out / "results.json").read_text())
    assert doc["units"]["energy_per_sample_J"] == "J"
    e = {p["swept"]["run__t_sample"]: p["metrics"]["energy_per_sample_J"] for p in doc["points"]}
    # the supplies draw about constant power: twice the sample time, about twice the energy
    assert e[10e-9] / e[5e-9] == pytest.approx(2.0, rel=0.05)
    terms = doc["points"][0]["all_metrics"]
    parts = sum(terms[f"energy_{t}_per_sample_J"] for t in ("neuron", "front_end", "feedback", "write", "read",
                                                            "stimulus"))
    assert parts == pytest.approx(terms["energy_per_sample_J"], rel=1e-9)
    assert sorted(p.name for p in (out / "plots").glob("pareto_*.png")) == [
        "pareto_energy_per_sample_J_vs_i_write_nrmse.png", "pareto_energy_per_sample_J_vs_y_nrmse.png"]
    assert doc["plots"].count(str(out / "plots" / "pareto_energy_per_sample_J_vs_y_nrmse.png")) == 1


def test_pareto_front_keeps_the_points_nothing_beats():
    from cosim.sweep.analysis import pareto_front

    cost = [1.0, 2.0, 3.0, 2.5, float("nan"), 0.5]
    error = [0.5, 0.2, 0.1, 0.3, 0.0, 0.9]
    assert pareto_front(cost, error).tolist() == [5, 0, 1, 2]
