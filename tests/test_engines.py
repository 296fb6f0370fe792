"""Both engines: same results, typed failures, and a working run after each failure."""

import numpy as np
import pytest

from circuits.netlist import DC, Noise, Op, Tran
from circuits.render import model_include
from cosim.engines import ConvergenceError, EngineCrash, NetlistError, SimulationTimeout
from cosim.engines.result import normalise_name


def diff_pair_circuit() -> str:
    return f"""* BSIM4 differential pair, PTM 65 nm
.include {model_include()}
vdd vdd 0 1.1
vin inp 0 dc 0.55 sin(0.55 0.05 10meg)
vref inn 0 0.55
rl1 vdd o1 20k
rl2 vdd o2 20k
m1 o1 inp t 0 ptm65n w=60n l=80n
m2 o2 inn t 0 ptm65n w=60n l=80n
itail t 0 20u
c1 o1 0 5f
c2 o2 0 5f
"""


OK_CIRCUIT = "* resistor divider\nv1 a 0 1\nr1 a b 1k\nr2 b 0 1k\n"


def assert_next_run_works(engine):
    result = engine.run(OK_CIRCUIT, [Op()])
    assert result["v(b)"][0] == pytest.approx(0.5)


def test_engines_agree_on_bsim4_diff_pair_transient(shared_engine, batch_engine):
    analyses = [Tran(1e-9, 300e-9)]
    shared = shared_engine.run(diff_pair_circuit(), analyses)
    batch = batch_engine.run(diff_pair_circuit(), analyses)
    assert set(shared.vectors) == set(batch.vectors)
    assert len(shared["time"]) > 100
    for name in shared.vectors:
        a, b = shared.vectors[name], batch.vectors[name]
        scale = max(np.max(np.abs(b)), 1e-15)
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, name
    swing = shared["v(o1)"].max() - shared["v(o1)"].min()
    assert swing > 0.05  # the pair really amplifies the input sine


def test_vector_names_are_normalised(engine):
    result = engine.run(diff_pair_circuit(), [DC("vin", 0.4, 0.7, 0.05)])
    for name in ("sweep", "v(o1)", "v(o2)", "i(vdd)", "i(vin)"):
        assert name in result.vectors
    assert result.plots[0].kind == "dc"


def test_noise_analysis_of_a_resistor(engine):
    """Both engines return the two noise plots under the same kinds and names; a 1 kohm resistor
    gives sqrt(4kTR) at its node and sqrt(4kT/R) referred to the current source that drives it."""
    from circuits.device import BOLTZMANN_J_PER_K, SIMULATION_TEMPERATURE_K

    kT = BOLTZMANN_J_PER_K * SIMULATION_TEMPERATURE_K  # ngspice's default temperature, 27 C
    result = engine.run("* resistor noise\ni1 0 a dc 0 ac 1\nr1 a 0 1k\n", [Noise("a", "i1", 5, 1e3, 1e9)])
    assert [p.kind for p in result.plots] == ["noise", "noise_total"]
    density = result.plot("noise").vectors
    assert set(density) == {"frequency", "onoise_spectrum", "inoise_spectrum"}
    assert len(density["frequency"]) == 31
    np.testing.assert_allclose(density["onoise_spectrum"], np.sqrt(4 * kT * 1e3), rtol=1e-6)
    np.testing.assert_allclose(density["inoise_spectrum"], np.sqrt(4 * kT / 1e3), rtol=1e-6)
    total = result.plot("noise_total").vectors
    assert total["inoise_total"][0] == pytest.approx(np.sqrt(4 * kT / 1e3 * (1e9 - 1e3)), rel=1e-3)
    assert "onoise_total" in total


def test_noise_card():
    assert Noise("out", "isc", 10, 1e3, 1e10).card() == ".noise v(out) isc dec 10 1k 10g"
    assert Noise("p", "vin", 5, 1.0, 1e6, reference="n").card() == ".noise v(p,n) vin dec 5 1 1meg"


@pytest.mark.parametrize("raw, name", [("out", "v(out)"), ("V(OUT)", "v(out)"), ("v1#branch", "i(v1)"),
                                       ("i(v1)", "i(v1)"), ("v-sweep", "sweep"), ("v(v-sweep)", "sweep"),
                                       ("time", "time"), ("frequency", "frequency"),
                                       ("inoise_spectrum", "inoise_spectrum"), ("v(onoise_total)", "onoise_total"),
                                       ("i(inoise_total)", "inoise_total")])
def test_normalise_name(raw, name):
    assert normalise_name(raw) == name


def test_broken_netlist_quotes_offending_lines(engine):
    broken = "* broken\nv1 a 0 1\nr1 a 0 1k\nxfoo a b nosuchsubckt\n"
    with pytest.raises(NetlistError) as exc:
        engine.run(broken, [Op()])
    assert "xfoo a b nosuchsubckt" in str(exc.value)
    assert_next_run_works(engine)


def test_undefined_parameter(engine):
    """Fatal in library mode: the worker is replaced; the batch engine reports it."""
    bad = "* undefined parameter\nv1 a 0 1\nr1 a 0 {rload}\n"
    with pytest.raises((NetlistError, EngineCrash)) as exc:
        engine.run(bad, [Op()])
    assert "rload" in str(exc.value).lower()
    if engine.name == "shared":
        assert isinstance(exc.value, EngineCrash)
    assert_next_run_works(engine)


TIMESTEP_TOO_SMALL = """* diode with unreachable tolerances
.options itl4=1 reltol=1e-14 trtol=1e-6
.model dd d(is=1e-14 n=1)
v1 a 0 pulse(-5 5 0 1p 1p 1n 2n)
d1 a b dd
r1 b 0 1
c1 b 0 1n
"""


def test_timestep_too_small_is_a_convergence_error(engine):
    with pytest.raises(ConvergenceError, match="(?i)timestep too small"):
        engine.run(TIMESTEP_TOO_SMALL, [Tran(1e-12, 1e-9)], timeout_s=60)
    assert_next_run_works(engine)


def test_singular_matrix_is_a_convergence_error(engine):
    with pytest.raises(ConvergenceError, match="(?i)singular matrix|dc solution failed"):
        engine.run("* two sources in parallel\nv1 a 0 1\nv2 a 0 2\n", [Op()])
    assert_next_run_works(engine)


def test_hanging_run_is_killed(engine):
    hang = "* femtosecond steps for a second\nv1 a 0 sin(0 1 1g)\nr1 a b 1k\nc1 b 0 1p\n"
    with pytest.raises(SimulationTimeout, match="limit"):
        engine.run(hang, [Tran(1e-15, 1.0, 0.0, 1e-15)], timeout_s=2)
    assert_next_run_works(engine)


def test_crashed_worker_is_replaced(shared_engine):
    shared_engine.run(OK_CIRCUIT, [Op()])
    before = shared_engine.replacements
    shared_engine._worker.process.kill()  # as if ngspice had segfaulted
    shared_engine._worker.process.join()
    assert_next_run_works(shared_engine)
    assert shared_engine.replacements == before + 1


def test_one_thread_spinit():
    from cosim.engines.spinit import ONE_THREAD, spinit_dir

    text = (spinit_dir() / "spinit").read_text()
    assert text.rstrip().endswith(ONE_THREAD)
    assert "codemodel" in text  # the system's XSPICE code models are still loaded


# ------------------------------------------------------- shared engine: fork start method

def test_fork_started_worker_gives_the_spawned_results(shared_engine):
    from cosim.engines.shared import SharedEngine, preload_bindings

    preload_bindings()  # what a sweep client does before forking its workers
    analyses = [Tran(1e-9, 300e-9)]
    spawned = shared_engine.run(diff_pair_circuit(), analyses)
    with SharedEngine(start_method="fork") as forked:
        assert forked.start_method == "fork"
        result = forked.run(diff_pair_circuit(), analyses)
        assert_next_run_works(forked)
    for name in ("time", "v(o1)", "v(o2)"):
        np.testing.assert_array_equal(result[name], spawned[name])


def test_fork_started_worker_exits_with_its_parent(tmp_path):
    """A forked worker must not keep its parent's end of the pipe open, or it would outlive
    a parent killed without closing the engine (e.g. a sweep worker at SIGKILL)."""
    import os
    import subprocess
    import sys
    import time

    script = tmp_path / "orphan.py"
    script.write_text(
        "import os, sys\n"
        "from circuits.netlist import Op\n"
        "from cosim.engines.shared import SharedEngine\n"
        "e = SharedEngine(start_method='fork')\n"
        "e.run('* r\\nv1 a 0 1\\nr1 a 0 1k\\n', [Op()])\n"
        "print(e._worker.process.pid, flush=True)\n"
        "os._exit(0)  # no close(), no atexit: as if killed\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60,
                         check=True)
    pid = int(out.stdout.split()[-1])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    pytest.fail(f"the forked ngspice worker {pid} outlived its parent by 10 s")


def test_start_method_is_checked_and_fork_falls_back_where_unsafe(monkeypatch):
    from cosim.engines import shared
    from circuits.errors import InputError

    with pytest.raises(InputError, match="start_method 'forkserver': allowed values are spawn, fork"):
        shared.SharedEngine(start_method="forkserver")
    # in a process that has loaded libngspice itself a fork would copy it: spawn instead
    monkeypatch.setattr(shared, "_LIBRARY_LOADED_HERE", True)
    assert shared.SharedEngine(start_method="fork").start_method == "spawn"
