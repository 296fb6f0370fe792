"""Issue 11, item 1: documented range limits are accepted as typed (numbers parsed exactly)."""

import contextlib
import io
import re

import pytest

from circuits.errors import ParameterError
from circuits.params import Param, parse_number, spice_number
from circuits.registry import all_blocks
from cosim.cli import main
from circuits.mismatch import MISMATCH_PARAMS
from cosim.sweep.spec import parse_axis_text, spec_from_mapping


def _cli(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


@pytest.mark.parametrize("block, assignment", [
    ("diffpair_neuron", "v_step=10u"), ("current_neuron", "t_sample=100p"),
    ("opamp", "t_edge=100n"), ("subtractor", "t_edge=100n"), ("opamp_macro", "t_edge=100n"),
    ("sgd_feedback", "tb_t_hold=100n"),
])
def test_limits_named_in_the_issue_are_accepted(tmp_path, block, assignment):
    rc, err = _cli(["netlist", block, "--set", assignment, "--out", str(tmp_path)])
    assert (rc, err) == (0, "")
    assert (tmp_path / f"{block}.cir").is_file()


def _all_params():
    for block in all_blocks():
        for p in block.params:
            yield block, p


def test_every_limit_and_default_typed_as_printed_is_accepted():
    """What `dwcosim params` prints for a limit or a default is accepted when typed back."""
    refused = []
    for block, p in [*_all_params(), *((None, p) for p in MISMATCH_PARAMS)]:
        for value in (p.min, p.max, p.default):
            for given in (spice_number(value), value):
                try:
                    p.check(given)
                except ParameterError as exc:
                    refused.append(f"{block.name if block else 'mismatch'}.{p.name}={given!r}: {exc}")
    assert not refused, "\n".join(refused)


def test_every_limit_on_the_command_line_is_accepted_as_printed(tmp_path):
    """`netlist BLOCK --set NAME=<printed limit>` never fails on that parameter's own range
    (a cross-parameter constraint at an extreme may still refuse it, naming the constraint)."""
    own_range = []
    for block, p in _all_params():
        for limit in (p.min, p.max):
            text = spice_number(limit)
            rc, err = _cli(["netlist", block.name, "--set", f"{p.name}={text}", "--out", str(tmp_path)])
            assert rc in (0, 2) and "Traceback" not in err
            if rc and re.search(rf"\b{p.name} = \S+: outside the allowed range", err):
                own_range.append(f"{block.name} {p.name}={text}: {err.strip()}")
        assert block.resolve({p.name: spice_number(p.default) for p in block.params})
    assert not own_range, "\n".join(own_range)


def test_parsing_is_exact_and_the_range_test_compares_decimals():
    from circuits.params import parse_exact

    assert parse_exact("10u") == parse_exact("1e-5") == parse_exact("0.00001")
    assert parse_number("10u") == 1e-5 and parse_number("100p") == 1e-10
    p = Param("v_step", "V", 5e-3, 1e-5, 0.1, "step")
    assert p.check("10u") == 1e-5 and p.check("100m") == 0.1
    # just outside a limit: refused, although the nearest float is the limit itself
    for outside in ("9.99999999999999999999u", "100.0000000000000000001m"):
        assert float(parse_exact(outside)) in (1e-5, 0.1)
        with pytest.raises(ParameterError, match=rf"v_step = {re.escape(outside)}: outside"):
            p.check(outside)
    # a limit computed in floats (60 * 1e-9 = 6.000000000000001e-08) stands for what is printed
    w = Param("w_in", "m", 60 * 1e-9, 60 * 1e-9, 20 * 1e-6, "width")
    assert w.range_text() == "[60n, 20u] m"
    assert w.check("60n") == pytest.approx(60e-9) and w.check("20u") == pytest.approx(20e-6)
    assert w.check(w.min) == w.min and w.check(w.max) == w.max
    with pytest.raises(ParameterError, match="w_in = 59.9999999n: outside"):
        w.check("59.9999999n")
    # exponents past any float: refused cleanly, never a hang or another exception
    for huge in ("1e999999999", "1e-999999999", "1e99999999999999999999", "-1e-99999999999999999999"):
        with pytest.raises(ParameterError, match="v_step"):
            p.check(huge)
    with pytest.raises(ParameterError, match="finite"):
        p.check(10 ** 400)


def test_sweep_ranges_include_both_documented_ends():
    spec = spec_from_mapping({"block": "current_neuron",
                              "params": {"t_sample": parse_axis_text("t_sample=log:100p:100n:4")}})
    assert [p.swept["t_sample"] for p in spec.points()] == [1e-10, 1e-9, 1e-8, 1e-7]
    # Latin hypercube over the whole documented range: every sample inside it
    lhs = spec_from_mapping({"block": "current_neuron", "method": "lhs", "samples": 500,
                             "params": {"t_sample": parse_axis_text("t_sample=log:100p:100n"),
                                        "w_in": parse_axis_text("w_in=lin:60n:20u")}})
    points = lhs.points()
    assert all(1e-10 <= p.swept["t_sample"] <= 1e-7 for p in points)
    assert all(60e-9 <= p.swept["w_in"] <= 20e-6 for p in points)


def test_latin_hypercube_samples_never_step_past_the_ends():
    import numpy as np

    from cosim.sweep.spec import Axis

    u = np.array([0.0, 0.5, np.nextafter(1.0, 0.0)])
    for lo, hi in ((1e-10, 1e-7), (1e-5, 0.1), (0.1, 1e-5)):
        values = Axis("x", "log", lo=lo, hi=hi).from_unit(u)
        assert min(lo, hi) <= values.min() and values.max() <= max(lo, hi)
        assert values[0] == lo  # exp(log(1e-10)) alone is 9.999999999999982e-11
