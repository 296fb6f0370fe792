"""Held-sample sources (PWL and filesource agree), sampling, metrics, and the pytest helper."""

import numpy as np
import pytest

from circuits.netlist import Tran
from circuits.errors import ParameterError
from cosim.cosimulation.stimulus import HeldStream, filesource_card, pwl_card, source_card
from cosim.testing import assert_waveform_close
from cosim.cosimulation.waveform import compare, sample, settling_margins

VALUES = np.array([1e-6, -2e-6, 0.5e-6, 3e-6, -1e-6])
T = 5e-9


def circuit_with(card: str) -> str:
    return f"* held current into a resistor\n{card}\nr1 a 0 1k\n"


def test_pwl_and_filesource_give_the_same_held_samples(shared_engine, tmp_path):
    stream = HeldStream(VALUES, T, 50e-12)
    tran = [Tran(10e-12, stream.duration_s, 0.0, 20e-12)]
    pwl = shared_engine.run(circuit_with(pwl_card("iin", "0", "a", stream, "i")), tran)
    fs = shared_engine.run(circuit_with(filesource_card("iin", "0", "a", stream, "i", tmp_path / "i.txt")), tran)
    at = stream.sample_times(0.9)
    v_pwl = sample(pwl["time"], pwl["v(a)"], at)
    v_fs = sample(fs["time"], fs["v(a)"], at)
    np.testing.assert_allclose(v_pwl, VALUES * 1e3, rtol=1e-6)  # current flows into node a
    np.testing.assert_allclose(v_fs, VALUES * 1e3, rtol=1e-6)


def test_source_card_switches_to_filesource_for_long_streams(tmp_path):
    short = HeldStream(np.ones(10), T, 1e-10)
    long = HeldStream(np.ones(1001), T, 1e-10)
    assert "pwl(" in source_card("vy", "y", "0", short, "v")
    assert "filesource" in source_card("vy", "y", "0", long, "v", tmp_path)
    with pytest.raises(ValueError, match="data_dir"):
        source_card("vy", "y", "0", long, "v")


def test_cards_refuse_bad_names_and_values(tmp_path):
    with pytest.raises(ParameterError):
        pwl_card("iin\n.control", "0", "a", HeldStream(VALUES, T, 1e-10), "i")
    with pytest.raises(ValueError):
        HeldStream(np.array([1.0, np.nan]), T, 1e-10)
    with pytest.raises(ParameterError):
        filesource_card("iin", "0", "a", HeldStream(VALUES, T, 1e-10), "i", tmp_path / "bad name.txt")


def test_compare_metrics():
    a = np.array([0.0, 1.0, 2.0, 3.0])
    c = a + np.array([0.0, 0.1, -0.1, 0.0])
    m = compare(c, a)
    assert m.nrmse == pytest.approx(np.sqrt(0.02 / 4) / 3)
    assert m.max_abs_error == pytest.approx(0.1)
    assert m.pearson_r == pytest.approx(np.corrcoef(c, a)[0, 1])
    assert m.worst[0][0] in (1, 2)


def test_settling_margins():
    t = np.linspace(0, 2 * T, 2001)
    # first period: settles at 0.3 T; second period: still ramping at the sampling instant
    v = np.where(t < 0.3 * T, t / (0.3 * T), 1.0)
    v = np.where(t >= T, 1.0 + (t - T) / T, v)
    m = settling_margins(t, v, T, 0.9, 1e-3)
    assert m[0] == pytest.approx(0.6 * T, abs=0.01 * T)
    assert m[1] == pytest.approx(0.0, abs=0.002 * T)


def test_assert_waveform_close_passes_and_reports_worst_samples():
    a = np.linspace(-1, 1, 50)
    assert_waveform_close(a + 0.001, a, nrmse=0.01, max_abs=0.002, min_pearson_r=0.999)
    bad = a.copy()
    bad[17] += 0.5
    with pytest.raises(AssertionError) as exc:
        assert_waveform_close(bad, a, nrmse=0.01, label="i_write", unit="A")
    text = str(exc.value)
    assert "i_write" in text and "NRMSE" in text and "sample    17" in text
    with pytest.raises(ValueError):
        assert_waveform_close(a, a)


def test_filesource_data_ends_beyond_the_last_corner_with_the_last_values(tmp_path):
    """ngspice's filesource marks itself at the end once the transient reaches the file's last time
    and then outputs the last value at any earlier time a rejected step goes back to: the file holds
    one more line, at twice the last time, so that the runs (which stop at the last corner) never
    reach its end."""
    from cosim.cosimulation.stimulus import filesource_vector_card

    stream = HeldStream(VALUES, T, 50e-12)
    filesource_card("iin", "0", "a", stream, "i", tmp_path / "i.txt")
    rows = np.loadtxt(tmp_path / "i.txt")
    times, values = stream.corners()
    np.testing.assert_allclose(rows[:-1, 0], times, rtol=1e-11)  # written with 12 digits
    np.testing.assert_allclose(rows[:-1, 1], values, rtol=1e-11)
    assert rows[-1, 0] == pytest.approx(2 * stream.duration_s) and rows[-1, 1] == values[-1]
    other = HeldStream(-VALUES, T, 50e-12)
    filesource_vector_card("vx", ["x1", "x2"], [stream, other], tmp_path / "x.txt")
    rows = np.loadtxt(tmp_path / "x.txt")
    assert rows.shape == (len(times) + 1, 3)
    assert rows[-1].tolist() == pytest.approx([2 * stream.duration_s, VALUES[-1], -VALUES[-1]])
