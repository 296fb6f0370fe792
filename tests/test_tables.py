"""Results as pandas DataFrames (issue 16): sweep, cosim and train, units kept beside the numbers."""

from __future__ import annotations

import numpy as np
import pytest

import pandas  # noqa: F401,E402  (in the test extra: CI has it; a missing pandas fails here)


def test_sweep_run_to_dataframe(tmp_path, ngspice_available):
    from cosim.sweep.runner import run_sweep
    from cosim.sweep.spec import spec_from_mapping

    data = {"block": "diffpair_neuron", "fixed": {"v_step": "20m"}, "params": {"w_in": ["120n", "240n"]},
            "metrics": ["lambda_circuit", "output_offset_V"]}
    run = run_sweep(spec_from_mapping(data), tmp_path / "s", workers=1, progress=False, plots=False)
    frame = run.to_dataframe()
    assert list(frame.index) == [0, 1] and frame.index.name == "point"
    assert frame["w_in"].tolist() == pytest.approx([120e-9, 240e-9])
    assert frame["lambda_circuit"].tolist() == [r["metrics"]["lambda_circuit"] for r in run.records]
    assert frame.attrs["units"]["w_in"] == "m" and frame.attrs["units"]["lambda_circuit"] == "1/V"
    assert (frame["status"] == "ok").all()


def test_cosim_result_to_dataframe(shared_engine):
    from cosim.cosimulation import harness
    from cosim.training.streams import golden_stream_for

    config = harness.CosimConfig(neuron="current", stop=5)
    stream, _ = golden_stream_for(config.node, config.epoch, 0, 5, ())
    result = harness.run(config, shared_engine, stream=stream)
    frame = result.to_dataframe()
    assert frame.index.name == "iteration" and len(frame) == 5
    np.testing.assert_array_equal(frame["i_write_circuit_A"].to_numpy(),
                                  [s["i_write_circuit_A"] for s in result.samples])
    assert frame.attrs["units"]["i_write_circuit_A"] == "A" and frame.attrs["units"]["settling_margin_s"] == "s"


def test_epochs_dataframe():
    from cosim.training.outputs import epochs_dataframe

    summary = {"train_accuracy": [0.5, 0.75], "test_accuracy": [0.25, 0.5],
               "energy_per_epoch_J": {"0.5ns": [1e-15, 2e-15], "5ns": [1e-17, 2e-17]}}
    frame = epochs_dataframe(summary)
    assert frame.index.tolist() == [1, 2]
    assert frame["train_accuracy"].tolist() == [50.0, 75.0]
    assert frame["write_energy_5ns"].tolist() == [1e-17, 2e-17]
    assert frame.attrs["units"] == {"train_accuracy": "%", "test_accuracy": "%", "write_energy_0.5ns": "J",
                                    "write_energy_5ns": "J"}


def test_without_pandas_the_error_says_how_to_get_it(monkeypatch):
    import builtins

    from cosim.output import tables

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"pip install 'dwcosim\[tables\]'"):
        tables.dataframe([{"a": 1}])
