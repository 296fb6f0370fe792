"""The one formatter and the validation of every value that reaches a netlist."""

import math

import pytest

from circuits.errors import ParameterError
from circuits.params import (Param, parse_assignments, parse_number, spice_identifier, spice_number,
                             spice_path)


@pytest.mark.parametrize("value, text", [
    (80e-9, "80n"), (60e-9, "60n"), (1.2e6, "1.2meg"), (1e6, "1meg"), (2.5e3, "2.5k"), (1.0, "1"),
    (0.45, "450m"), (-0.75, "-750m"), (5e-6, "5u"), (1e-12, "1p"), (3e-15, "3f"), (0, "0"),
    (1e12, "1t"), (4.7e9, "4.7g"), (123.456, "123.456"), (1e-18, "1e-18"),
])
def test_spice_number_engineering_notation(value, text):
    assert spice_number(value) == text


def test_spice_number_never_writes_capital_m_for_mega():
    for x in (1e6, 3.3e6, 999e6):
        assert "meg" in spice_number(x) and "M" not in spice_number(x)


@pytest.mark.parametrize("value", [1.23456789e-7, 9.87654321e5, -4.2e-11, 0.1 + 0.2])
def test_spice_number_round_trips(value):
    assert math.isclose(parse_number(spice_number(value)), value, rel_tol=1e-9)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), "1u", None, True, [1]])
def test_spice_number_refuses_non_finite_and_non_numbers(bad):
    with pytest.raises(ParameterError, match="w_in"):
        spice_number(bad, "w_in")


@pytest.mark.parametrize("text, value", [("80n", 80e-9), ("1.2meg", 1.2e6), ("1.2MEG", 1.2e6),
                                         ("10k", 1e4), ("2e-3", 2e-3), (" 0.5 ", 0.5), ("1m", 1e-3)])
def test_parse_number(text, value):
    assert math.isclose(parse_number(text), value)


INJECTIONS = [
    "1u\n.control\nshell touch x\n.endc", "1u .control", "80n\nm9 a b c d nmos", "1u; rm -rf /",
    "{1u}", "1u*2", "nan", "inf", "1e400", "", " ", "80 n", "1u\r\n.end", ".include /etc/passwd",
]


@pytest.mark.parametrize("bad", INJECTIONS)
def test_param_check_refuses_injection(bad):
    p = Param("w_in", "m", 60e-9, 60e-9, 20e-6, "width")
    with pytest.raises(ParameterError) as exc:
        p.check(bad)
    assert "w_in" in str(exc.value)


def test_param_check_range_message_names_parameter_and_range():
    p = Param("i_bias", "A", 5e-6, 0.1e-6, 200e-6, "bias")
    with pytest.raises(ParameterError, match=r"i_bias = 1m: outside the allowed range \[100n, 200u\] A"):
        p.check("1m")
    assert p.check("20u") == pytest.approx(20e-6)


@pytest.mark.parametrize("bad", ["A", "1abc", "a b", "a\nb", "a.b", "a-b", "", ".control", "x;y"])
def test_identifiers(bad):
    with pytest.raises(ParameterError):
        spice_identifier(bad)
    assert spice_identifier("w_in2") == "w_in2"


@pytest.mark.parametrize("bad", ["/tmp/a b.lib", "/tmp/x\n.control", "/tmp/'x'", "a\"b"])
def test_paths(bad):
    with pytest.raises(ParameterError):
        spice_path(bad)


def test_parse_assignments():
    assert parse_assignments(["w_in=120n", "i_bias = 5u"]) == {"w_in": "120n", "i_bias": "5u"}
    for bad in (["w_in"], ["=5"], ["w_in="], ["W IN=5"], ["x\n.control=1"]):
        with pytest.raises(ParameterError):
            parse_assignments(bad)
