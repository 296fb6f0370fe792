"""The pytest plugin as a researcher's own suite uses it (issue 16): a block-vs-analytic test with
the fixtures, failure messages (vector names, worst samples with x, rtol/atol, checks), waveforms
kept when a test fails, and the --dwcosim-simulator modes when ngspice is absent."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.testing import VectorNotFound, assert_checks_pass, assert_waveform_close

pytest_plugins = ["pytester"]

# pytester's in-process runs drop the modules they imported afterwards; the block modules register
# themselves on import, so import them all here, once, before any inner run.
__import__("circuits.registry").registry.all_blocks()

USER_TESTS = '''
import pytest
from cosim.characterize.fitting import tan_sigmoid
from cosim.testing import assert_checks_pass, assert_waveform_close


def test_wide_pair_follows_eq9(dwcosim_block):
    run = dwcosim_block("diffpair_neuron", w_in="240n", v_step="20m")
    v_in, v_out = run.x, run["v(outp)"] - run["v(outn)"]
    c = run.characterize()
    assert c.parameters["w_in"] == pytest.approx(240e-9)
    assert_checks_pass(c, only=["max_deviation_pct"])
    assert_waveform_close(v_out, tan_sigmoid(v_in, c.metrics["A_V"], c.metrics["lambda_circuit"]),
                          nrmse=0.03, x=v_in, x_label="V_in")


def test_too_tight(dwcosim_block):
    run = dwcosim_block("diffpair_neuron", params={"v_step": "20m"})
    v_in, v_out = run.x, run["v(outp)"] - run["v(outn)"]
    assert_waveform_close(v_out, tan_sigmoid(v_in, 0.3, 6.0), rtol=1e-6, x=v_in, x_label="V_in", unit="V")


@pytest.mark.dwcosim_simulator
def test_marked():
    pass
'''


def test_users_suite_passes_and_a_failure_keeps_its_waveforms(pytester, ngspice_available):
    pytester.makepyfile(test_user=USER_TESTS)
    result = pytester.runpytest_inprocess("--dwcosim-simulator=required")
    result.assert_outcomes(passed=2, failed=1)
    out = result.stdout.str()
    assert "samples outside atol 0 V + rtol 1e-06 x |analytic|" in out
    assert "V_in " in out  # the worst samples name their input
    assert "dwcosim waveforms" in out and "kept (deck, vectors as CSV, raw file)" in out
    kept = next(line.strip() for line in out.splitlines() if line.strip().endswith("01_diffpair_neuron"))
    from pathlib import Path

    kept = Path(kept)
    assert (kept / "diffpair_neuron_testbench.cir").read_text().startswith("* dwcosim diffpair_neuron")
    header = (kept / "diffpair_neuron_testbench.csv").read_text().splitlines()[0].split(",")
    assert "sweep" in header and "v(outp)" in header
    assert (kept / "01_diffpair_neuron.raw").stat().st_size > 1000


@pytest.mark.parametrize("mode, outcome", [("required", "errors"), ("if_available", "skipped"),
                                           ("disabled", "skipped")])
def test_simulator_modes_without_ngspice(pytester, monkeypatch, tmp_path, mode, outcome):
    monkeypatch.setenv("PATH", str(tmp_path))  # no ngspice anywhere on it; "required" fails at set-up (errors)
    pytester.makepyfile(test_user=USER_TESTS)
    result = pytester.runpytest_inprocess(f"--dwcosim-simulator={mode}")
    result.assert_outcomes(**{outcome: 3})
    if mode == "required":
        assert "--dwcosim-simulator=required: ngspice is not installed" in result.stdout.str()


def test_disabled_skips_even_with_ngspice(pytester, ngspice_available):
    pytester.makepyfile(test_user=USER_TESTS)
    pytester.makeini("[pytest]\ndwcosim_simulator = disabled\n")
    result = pytester.runpytest_inprocess()
    result.assert_outcomes(skipped=3)


def test_wrong_vector_name_lists_the_ports_first(dwcosim_block):
    run = dwcosim_block("diffpair_neuron", v_step="50m")
    with pytest.raises(VectorNotFound) as info:
        run["v(outpp)"]
    message = str(info.value)
    first, ports, internal = message.splitlines()
    assert "did you mean 'v(outp)'" in first
    assert ports.startswith("  ports and named nodes: ") and "v(outn)" in ports and "xdut" not in ports
    assert "device-internal vectors" in internal
    assert isinstance(info.value, KeyError)


def test_rtol_atol_and_worst_samples_with_x():
    analytic = np.array([1.0, 2.0, 3.0, 4.0])
    circuit = analytic * np.array([1.0, 1.01, 1.0, 1.1])
    assert_waveform_close(circuit, analytic, rtol=0.11)
    assert_waveform_close(circuit, analytic, atol=0.41)
    with pytest.raises(AssertionError) as info:
        assert_waveform_close(circuit, analytic, rtol=0.02, x=[10, 20, 30, 40], x_label="I_in", n_worst=1)
    text = str(info.value)
    assert "1 of 4 samples outside atol 0 + rtol 0.02" in text
    assert "sample     3: I_in +40" in text and "analytic +4" in text
    with pytest.raises(ValueError, match="give at least one"):
        assert_waveform_close(circuit, analytic)


def test_checks_assertion_lists_values_and_limits():
    from cosim.characterize import Characterization, Check

    c = Characterization(block="diffpair_neuron", parameters={"w_in": 240e-9}, metrics={}, units={},
                         checks=[Check("max_deviation_pct", 4.2, 3.0, "%"), Check("gain", 10.0, 5.0, "V/V", True)],
                         engine="shared")
    with pytest.raises(AssertionError) as info:
        assert_checks_pass(c)
    lines = str(info.value).splitlines()
    assert lines[0] == "diffpair_neuron: 1 of 2 checks fail at w_in=240n"
    assert lines[1] == "    FAIL max_deviation_pct: 4.2 % (limit <= 3 %)"
    assert lines[2] == "    ok   gain: 10 V/V (limit >= 5 V/V)"
    assert_checks_pass(c, only=["gain"])
    with pytest.raises(ValueError, match="no checks"):
        assert_checks_pass(c, only=["nope"])
