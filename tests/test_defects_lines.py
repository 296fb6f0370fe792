"""Issue 11, item 8: both engines see the same lines of a netlist."""

import pytest

from circuits.netlist import Op, compose
from circuits.errors import ParameterError

CIRCUIT = "* c\nr1 a 0 1k\nv1 a 0 dc 1"
# Each would hide "r2 a 0 1" in the title for ngspice -b, but not for the shared library.
HIDDEN = ["\r", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"]


@pytest.mark.parametrize("char", HIDDEN + ["\x00"])
def test_line_breaks_ngspice_does_not_know_are_refused_by_both_engines(engine, char):
    text = f"* c{char}r2 a 0 1\nr1 a 0 1k\nv1 a 0 dc 1"
    with pytest.raises(ParameterError, match=rf"netlist line 1: character U\+{ord(char):04X} is not allowed"):
        engine.run(text, [Op()])


def test_the_issue_example_no_longer_gives_two_answers(shared_engine, batch_engine):
    text = "* c\u2028r2 a 0 1\nr1 a 0 1k\nv1 a 0 dc 1"
    for engine in (shared_engine, batch_engine):
        with pytest.raises(ParameterError, match="U\\+2028"):
            engine.run(text, [Op()])
    # the same circuit with its break where ngspice sees one: one answer, on both
    plain = "* c\nr2 a 0 1\nr1 a 0 1k\nv1 a 0 dc 1"
    currents = [float(e.run(plain, [Op()])["i(v1)"][0]) for e in (shared_engine, batch_engine)]
    assert currents == pytest.approx([-1.001, -1.001])


def test_crlf_is_one_line_break_for_both(shared_engine, batch_engine):
    assert "\r" not in compose(CIRCUIT.replace("\n", "\r\n"), [Op()])
    currents = [float(e.run(CIRCUIT.replace("\n", "\r\n"), [Op()])["i(v1)"][0])
                for e in (shared_engine, batch_engine)]
    assert currents == pytest.approx([-0.001, -0.001])


@pytest.mark.parametrize("title", ["", "   "])
def test_blank_title_line_is_refused(engine, title):
    # the library skipped it and took "r1 a 0 1k" as the title (i(v1) = 0), ngspice -b did not
    with pytest.raises(ParameterError, match="netlist line 1 is blank"):
        engine.run(f"{title}\nr1 a 0 1k\nv1 a 0 dc 1", [Op()])


def test_netlist_files_carry_the_same_check():
    with pytest.raises(ParameterError, match="netlist line 3"):
        compose("* t\nr1 a 0 1k\nv1 a 0 dc 1\u2028", [Op()], for_file=True)
