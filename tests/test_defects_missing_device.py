"""Issue 11, item 10: an analysis naming a device the circuit lacks is a netlist error."""

import pytest

from circuits.netlist import DC, Op
from cosim.engines import ConvergenceError, NetlistError
from cosim.engines.log import classify_failure

CIRCUIT = "* dc sweep of a source that is not there\nr1 a 0 1k\nvin a 0 dc 1"


@pytest.mark.parametrize("source", ["vinp", "rx", "iq"])
def test_dc_sweep_of_a_missing_source_is_a_netlist_error(engine, source):
    with pytest.raises(NetlistError) as exc:
        engine.run(CIRCUIT, [DC(source, 0, 1, 0.5)])
    assert not isinstance(exc.value, ConvergenceError)
    assert any(f'"{source}" is not in the circuit' in line for line in exc.value.lines)


def test_after_an_operating_point_too(engine):
    with pytest.raises(NetlistError, match='"vinp" is not in the circuit'):
        engine.run(CIRCUIT, [Op(), DC("vinp", 0, 1, 0.5)])


def test_non_convergence_is_still_told_apart():
    aborted = "doAnalyses: TRAN:  Timestep too small; time = 1e-09\nrun simulation(s) aborted"
    assert isinstance(classify_failure(aborted), ConvergenceError)
    missing = ('Fatal error: DC Transfer Function: Voltage source, current source, or resistor '
               'named "vinp" is not in the circuit\ndoAnalyses: no such device\nrun simulation(s) aborted')
    err = classify_failure(missing)
    assert type(err) is NetlistError and err.lines[-1] == "doAnalyses: no such device"
    # the shared library repeats an earlier run's doAnalyses message instead (seen after a
    # non-converging run in the same instance): the "not in the circuit" line decides
    stale = missing.replace("no such device", "Too many iterations without convergence")
    err = classify_failure(stale)
    assert type(err) is NetlistError and '"vinp" is not in the circuit' in err.lines[0]
