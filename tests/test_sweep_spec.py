"""Sweep specification: expansion, Latin hypercube, validation before anything runs (no ngspice)."""

import numpy as np
import pytest

from circuits.errors import ParameterError
from cosim.cli import main
from circuits.errors import InputError
from cosim.sweep.spec import parse_axis_text, spec_from_mapping


def spec(**kw):
    return spec_from_mapping({"block": "diffpair_neuron", **kw})


def test_grid_is_cartesian_product_of_lists_lin_and_log():
    s = spec(params={"w_in": ["60n", "120n", "240n"], "l_in": {"lin": ["80n", "160n"], "num": 3},
                     "i_bias": {"log": ["1u", "100u"], "num": 3}}, fixed={"v_step": "20m"})
    pts = s.points()
    assert len(pts) == 27
    assert sorted({p.swept["l_in"] for p in pts}) == pytest.approx([80e-9, 120e-9, 160e-9])
    assert sorted({p.swept["i_bias"] for p in pts}) == pytest.approx([1e-6, 10e-6, 100e-6])
    assert all(p.values["v_step"] == pytest.approx(0.02) for p in pts)
    # every combination exactly once
    combos = {(p.swept["w_in"], p.swept["l_in"], p.swept["i_bias"]) for p in pts}
    assert len(combos) == 27


def test_latin_hypercube_is_stratified_and_reproducible():
    kw = dict(method="lhs", samples=10, seed=7,
              params={"w_in": {"lin": ["60n", "1u"]}, "i_bias": {"log": ["1u", "100u"]}})
    a, b, c = spec(**kw).points(), spec(**kw).points(), spec(**{**kw, "seed": 8}).points()
    wa = np.array([p.swept["w_in"] for p in a])
    assert np.array_equal(wa, [p.swept["w_in"] for p in b])
    assert not np.array_equal(wa, [p.swept["w_in"] for p in c])
    # one sample per stratum on each axis
    strata = np.floor((wa - 60e-9) / (1e-6 - 60e-9) * 10).astype(int)
    assert sorted(strata) == list(range(10))
    ib = np.array([p.swept["i_bias"] for p in a])
    log_strata = np.floor(np.log(ib / 1e-6) / np.log(100) * 10).astype(int)
    assert sorted(log_strata) == list(range(10))


def test_unknown_parameter_is_refused_naming_it():
    with pytest.raises(ParameterError, match="'w_nope' is not a parameter of diffpair_neuron"):
        spec(params={"w_nope": ["1u"]}).points()
    with pytest.raises(ParameterError, match="'q' is not a parameter"):
        spec(fixed={"q": 1}).points()


@pytest.mark.parametrize("params", [{"w_in": ["30n", "60n"]}, {"w_in": {"lin": ["60n", "30u"], "num": 2}},
                                    {"i_bias": {"log": ["1u", "1"], "num": 3}}])
def test_value_outside_range_is_refused_naming_parameter_and_range(params):
    name = next(iter(params))
    with pytest.raises(ParameterError, match=rf"{name} = .*outside the allowed range \["):
        spec(params=params).points()


def test_constraint_violation_names_the_point():
    with pytest.raises(ParameterError, match="exceeds the 1.2 V.*sweep point vdd=1"):
        spec(params={"vdd": ["0.45", "1.0"]}).points()


@pytest.mark.parametrize("data, message", [
    ({"block": "diffpair_neuron", "paramz": {}}, "unknown key"),
    ({"block": "diffpair_neuron", "method": "random"}, "method"),
    ({"block": "diffpair_neuron", "method": "lhs"}, "needs samples"),
    ({"block": "diffpair_neuron", "params": {"w_in": {"log": ["0", "1u"], "num": 2}}}, "positive"),
    ({"block": "diffpair_neuron", "params": {"w_in": ["1u"]}, "fixed": {"w_in": "1u"}}, "both swept and fixed"),
    ({"block": "diffpair_neuron", "montecarlo": {"avt_x": 1}}, "unknown key"),
    ({"block": "diffpair_neuron", "montecarlo": {"avt_n": 99}}, r"avt_n = 99: outside the allowed range \[0, 50\]"),
    ({"params": {}}, "say what to sweep"),
])
def test_bad_specs_are_refused(data, message):
    with pytest.raises((InputError, ParameterError), match=message):
        spec_from_mapping(data).points()


def test_unknown_target_kind_points_to_the_extension_point():
    with pytest.raises(InputError, match=r"target 'nosuch' is not available.*cosim/sweep/target_nosuch.py"):
        spec_from_mapping({"target": "nosuch"}).points()


def test_monte_carlo_points_have_consecutive_seeds():
    s = spec(params={"w_in": ["60n", "120n"]}, montecarlo={"samples": 3, "seed": 10})
    pts = s.points()
    assert [(round(p.swept["w_in"] * 1e9), p.seed) for p in pts] == [
        (60, 10), (60, 11), (60, 12), (120, 10), (120, 11), (120, 12)]


def test_axis_text_forms():
    assert parse_axis_text("w_in=60n,120n").values == pytest.approx((60e-9, 120e-9))
    a = parse_axis_text("i_bias=log:1u:100u:3")
    assert a.grid_values() == pytest.approx((1e-6, 1e-5, 1e-4))
    assert parse_axis_text("l_in=lin:80n:160n").num is None
    with pytest.raises(InputError):
        parse_axis_text("w_in")


def test_cli_bad_input_exit_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", "--block", "diffpair_neuron", "--vary", "w_in=30n,60n", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "w_in = 30n: outside the allowed range [60n, 20u] m" in err
    assert not out.exists()
    spec_file = tmp_path / "s.toml"
    spec_file.write_text('block = "diffpair_neuron"\n[params]\nl_tail = ["1u"]\nw_bogus = ["1u"]\n')
    assert main(["sweep", str(spec_file), "--out", str(out)]) == 2
    assert "'w_bogus' is not a parameter of diffpair_neuron" in capsys.readouterr().err
    assert main(["sweep", "--block", "diffpair_neuron", "--best", "A_V<=1", "--out", str(out)]) == 2
    assert not out.exists()


def test_cli_dry_run_counts_points(capsys):
    assert main(["sweep", "examples/sweeps/diffpair_sizing.toml", "--dry-run"]) == 0
    assert "24 points, all valid" in capsys.readouterr().out


def test_help_explains_options_with_units(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    for word in ("--workers", "--dask", "--out", "--best", "--minimize", "mV*um", "seconds", "120 nm"):
        assert word in text.replace("\n", " ") or word in text


def test_progress_line_counts_failures_and_estimates_time_left():
    import io

    from cosim.sweep.progress import Progress

    stream = io.StringIO()
    bar = Progress(10, cached=2, stream=stream, interval_s=0)
    assert "estimating" in bar.line()
    bar.start -= 4.0  # pretend 4 s went by for the first 2 computed points
    bar.update(failed=False)
    bar.update(failed=True)
    line = bar.line()
    assert "4/10 done (2 cached), 1 failed" in line
    assert "0:12 left" in line  # 6 points left at 2 s per computed point
    assert stream.getvalue().count("\n") == 2  # not a terminal: one line per update here
