"""Co-simulation of the paper's Fig. 7 configurations on the golden stream.

Tolerances (measured with ngspice 39 on PTM 65 nm; see README, "Co-simulation"):
- Fig. 7(c), current_neuron + sgd_feedback at 5 ns per sample: i_write NRMSE
  0.0052 measured (0.0113 before the feedback's offset trims); the issue's target is
  0.05, asserted here at 0.01.
- Fig. 7(b), voltage_neuron + sgd_feedback at 0.5 ns per sample: the issue's
  target (NRMSE <= 0.10) is NOT reached: measured 0.538, because the three-stage
  gain chain (total gain 2.13e6 from 1 Ohm) needs about 120 ns to settle to 1 %
  (docs/blocks/gain_chain.md). Asserted: what is achieved (<= 0.60), that the
  chain's settling time is over 100 sample periods, and that the same circuits
  given 200 ns per sample match (NRMSE 0.0202 measured, asserted <= 0.03).
"""

import json

import numpy as np
import pytest

from cosim.cosimulation import harness
from cosim.training.streams import slice_stream
from cosim.cli import main
from cosim.training.streams import load_golden
from cosim.testing import assert_waveform_close


@pytest.fixture(scope="module")
def golden():
    return load_golden()


@pytest.fixture(scope="module")
def current_5ns(shared_engine, golden):
    return harness.run(harness.CosimConfig(neuron="current"), shared_engine, stream=golden)


def samples(result, key):
    return np.array([s[key] for s in result.samples])


def test_fig7c_current_neuron_5ns_i_write(current_5ns):
    assert current_5ns.config.pulse == "5ns"
    assert len(current_5ns.samples) == 50
    assert_waveform_close(samples(current_5ns, "i_write_circuit_A"), samples(current_5ns, "i_write_analytic_A"),
                          nrmse=0.01, min_pearson_r=0.99, label="i_write bias, current neuron, 5 ns", unit="A")


def test_fig7c_y_comes_from_the_circuit(current_5ns):
    y_c, y_a = samples(current_5ns, "y_circuit"), samples(current_5ns, "y_analytic")
    assert_waveform_close(y_c, y_a, nrmse=0.02, max_abs=0.03, label="y, current neuron")
    assert not np.array_equal(y_c, y_a)  # measured from the transient, not copied
    assert current_5ns.metrics["settling_margin_s"]["samples_unsettled"] == 0


def test_chunked_run_reproduces_the_continuous_run(shared_engine, golden, current_5ns, tmp_path):
    config = harness.CosimConfig(neuron="current")
    chunked = harness.run_chunked(config, shared_engine, golden, 20, tmp_path / "s.csv")
    np.testing.assert_allclose(samples(chunked, "i_write_circuit_A"), samples(current_5ns, "i_write_circuit_A"),
                               rtol=0, atol=1e-3 * np.ptp(samples(current_5ns, "i_write_analytic_A")))
    assert (tmp_path / "s.csv").read_text().count("\n") == 51
    assert not list(tmp_path.glob(".*partial"))


def test_parallel_windows_match_serial(golden, current_5ns):
    windows = [(0, 25), (25, 50)]
    jobs = [(harness.CosimConfig(neuron="current", start=a, stop=b), slice_stream(golden, a, b))
            for a, b in windows]
    results = harness.run_parallel(jobs, workers=2)
    joined = np.concatenate([samples(r, "i_write_circuit_A") for r in results])
    serial = samples(current_5ns, "i_write_circuit_A")
    # the second window starts from its own operating point instead of sample 24's state
    np.testing.assert_allclose(joined[1:25], serial[1:25], rtol=0, atol=1e-12)
    np.testing.assert_allclose(joined[26:], serial[26:], rtol=0,
                               atol=1e-3 * np.ptp(samples(current_5ns, "i_write_analytic_A")))


def test_cli_cosim_json_and_files(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    rc = main(["cosim", "--neuron", "current", "--iterations", "0:10", "--json", "--out", str(tmp_path / "o")])
    assert rc == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert "golden" in data["stream_source"]
    for key in ("nrmse", "max_abs_error_A", "pearson_r"):
        assert key in data["metrics"]["i_write"]
    assert {"nrmse", "max_abs_error", "pearson_r"} <= set(data["metrics"]["y"])
    assert set(data["samples"][0]) >= {"iteration", "I_read_A", "y_analytic", "y_circuit",
                                       "i_write_analytic_A", "i_write_circuit_A"}
    for name in ("results.json", "samples.csv", "fig7a_iread.png", "fig7c_iwrite.png"):
        assert (tmp_path / "o" / name).is_file(), name
    # the configuration is Fig. 7(c)'s: the verdict against its implied target, on stderr
    nrmse = data["headline"]["i_write_nrmse"]
    assert ("PASS" if nrmse <= 0.05 else "FAIL") + f": i_write NRMSE {nrmse:.4f}" in captured.err
    assert "the match Fig. 7(c) implies (informational" in captured.err


def test_cli_refuses_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("MNIST_DIR", raising=False)
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    assert main(["cosim", "--t-pulse", "2ns", "--out", str(tmp_path / "a")]) == 2
    assert main(["cosim", "--node", "11", "--out", str(tmp_path / "b")]) == 2
    assert main(["cosim", "--node", "2", "--out", str(tmp_path / "c")]) == 2  # needs MNIST
    assert "MNIST" in capsys.readouterr().err
    assert main(["cosim", "--neuron", "current", "--set-feedback", "k_mult=99", "--out", str(tmp_path / "d")]) == 2
    assert not any((tmp_path / d).exists() for d in "abcd")


@pytest.fixture(scope="module")
def voltage_0p5ns(shared_engine, golden):
    return harness.run(harness.CosimConfig(neuron="voltage"), shared_engine, stream=golden)


def test_fig7b_voltage_neuron_0p5ns_is_settling_limited(voltage_0p5ns, shared_engine):
    from cosim.characterize import characterize

    assert voltage_0p5ns.config.pulse == "0.5ns"
    i_c, i_a = samples(voltage_0p5ns, "i_write_circuit_A"), samples(voltage_0p5ns, "i_write_analytic_A")
    assert_waveform_close(i_c, i_a, nrmse=0.60, label="i_write bias, voltage neuron, 0.5 ns (achieved)", unit="A")
    assert voltage_0p5ns.metrics["i_write"]["nrmse"] > 0.10  # the 0.5 ns target is missed: see the docstring
    chain = characterize("gain_chain", shared_engine).metrics
    assert chain["settling_1pct_s"] > 100 * voltage_0p5ns.config.t_sample_s


def test_voltage_neuron_matches_given_time_to_settle(shared_engine, golden):
    slow = harness.run(harness.CosimConfig(neuron="voltage", t_sample=200e-9), shared_engine, stream=golden)
    assert slow.config.pulse == "0.5ns"  # write-current scale of 0.5 ns pulses, 200 ns to settle
    assert_waveform_close(samples(slow, "i_write_circuit_A"), samples(slow, "i_write_analytic_A"), nrmse=0.03,
                          min_pearson_r=0.99, label="i_write bias, voltage neuron, 200 ns samples", unit="A")
    assert slow.metrics["settling_margin_s"]["samples_unsettled"] == 0
