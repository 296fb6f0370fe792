"""Issue 18: the closed loop sharded by output column, in chunks of samples, resumable, on
local threads and on Dask, with the solver options it accepts.

Tolerances (ngspice 39, measured; docs/closed_loop.md):
- 4 x 4 + 1 inputs x 4 outputs, 3 samples, macro op-amps: the 4 column netlists run one
  sample per transient (each from the previous one's final states, after its own 10 ns
  power-up) against one netlist of the whole network in one transient: the synapse states
  agree to 5.4e-7 V (1.4e-4 of the largest weight change); asserted: ngspice's vntol, 1 uV.
  From the operating point instead of the power-up they agree to 2.4e-7 of the change.
- A resumed run (killed after some samples) equals an unbroken one with the same settings
  exactly (the same transients); asserted 1e-12.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from circuits.errors import InputError
from cosim.cli import main
from cosim.cosimulation import closed_loop as cl

slow = pytest.mark.slow


# ---------------------------------------------------------------- configuration and netlist

def test_shards_and_windows():
    cfg = cl.ClosedLoopConfig(outputs=3, samples=5)
    assert cfg.shard_outputs() == [(0,), (1,), (2,)] and cfg.windows() == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
    cfg = cl.ClosedLoopConfig(outputs=3, samples=5, shard="none", chunk_samples=2)
    assert cfg.shard_outputs() == [(0, 1, 2)] and cfg.windows(1) == [(1, 3), (3, 5)]
    assert cl.ClosedLoopConfig(samples=5, chunk_samples=0).windows(2) == [(2, 5)]


@pytest.mark.parametrize("kwargs, field", [
    (dict(shard="row"), "shard"), (dict(chunk_samples=-1), "chunk_samples"),
    (dict(spice_options=(("klu", 1),)), "spice_options"), (dict(spice_options=(("bogus", 1),)), "spice_options"),
    (dict(spice_options=(("reltol", 0.5),)), "spice_options"),
    (dict(spice_options=(("method", "euler"),)), "spice_options"),
    (dict(spice_options=(("maxord", 2.5),)), "spice_options"),
    (dict(max_step_s=1e-6), "max_step_s"), (dict(power_up_s=1e-12), "power_up_s")])
def test_config_refuses_bad_sharding_and_options(kwargs, field):
    with pytest.raises(InputError) as exc:
        cl.ClosedLoopConfig(**kwargs)
    assert exc.value.field == field


def test_a_column_netlist_has_only_its_column_and_starts_from_the_previous_sample():
    cfg = cl.ClosedLoopConfig(inputs_side=4, outputs=3, samples=4, spice_options=(("reltol", 1e-4), ("method", "gear")),
                              max_step_s=0.1e-9)
    inp = cl.load_inputs(cfg, builtin=True)
    w0 = cl.initial_weights(cfg)
    text, analyses, info = cl.build_circuit(cfg, inp, w0, outputs=(1,), window=(2, 4))
    lines = text.splitlines()
    assert "(output 1), samples 2..3, 2 samples" in lines[0]
    assert sum(1 for line in lines if line.startswith("xsyn1_")) == 17
    assert not any(line.startswith(("xsyn0_", "xsyn2_", "xneu0", "xfb2_")) for line in lines)
    assert list(info["state_nodes"]) == [1] and len(info["state_nodes"][1]) == 17
    # only its own synapses' subcircuits (dw_synapse renders one per synapse)
    assert text.count(".subckt dws1_") == 17 and ".subckt dws0_" not in text and ".subckt dws2_" not in text
    assert ".options method=gear reltol=100u" in lines
    assert analyses[0].max_step_s == pytest.approx(1e-10)
    # the inputs start at sample 1's values, held through the 10 ns power-up, then step into sample 2
    x = inp.x_aug
    m = int(np.argmax(np.abs(x[2] - x[1])))
    from circuits.params import parse_number

    def corners(netlist):
        card = netlist[netlist.index(f"vxp{m} xp{m} 0 pwl("):]
        v = [parse_number(p, "pwl") for p in card.split("pwl(")[1].split(")")[0].replace("+", " ").split()]
        return v[0::2], v[1::2]

    times, values = corners(text)
    assert times[:3] == pytest.approx([0, 10e-9, 10.1e-9])
    assert values[:3] == pytest.approx([1e-3 * x[1, m], 1e-3 * x[1, m], 1e-3 * x[2, m]], rel=1e-5)
    assert analyses[0].uic and analyses[0].stop_s == pytest.approx(10e-9 + 2 * 15e-9)
    # from the operating point instead: no power-up, the step at t = 0
    op_start = cl.ClosedLoopConfig(inputs_side=4, outputs=3, samples=4, power_up_s=0.0)
    text0, analyses0, _ = cl.build_circuit(op_start, inp, w0, outputs=(1,), window=(2, 4))
    times, values = corners(text0)
    assert times[:2] == pytest.approx([0, 0.1e-9]) and not analyses0[0].uic
    assert values[:2] == pytest.approx([1e-3 * x[1, m], 1e-3 * x[2, m]], rel=1e-5)
    # the first window starts from sample 0's own values, as one netlist of the whole run does
    first, _, _ = cl.build_circuit(cfg, inp, w0, outputs=(1,), window=(0, 1))
    whole, _, _ = cl.build_circuit(cfg, inp, w0, outputs=None, window=None)
    assert f"vxp{m} xp{m} 0 pwl(" in whole and f"vxp{m} xp{m} 0 dc" in first


# ---------------------------------------------------------------- SPICE: shards equal one netlist

@pytest.fixture(scope="module")
def cache_root(tmp_path_factory):
    return tmp_path_factory.mktemp("dwcosim_cache_shards")


@slow
def test_column_shards_equal_one_netlist_at_4x4x4(shared_engine, cache_root):
    """Four column netlists, one sample per transient, two threads at once, against the whole
    network in one netlist and one transient."""
    from cosim.engines.threads import ThreadLocalEngine

    base = dict(inputs_side=4, outputs=4, samples=3, opamp_macro=True)
    whole = cl.run(cl.ClosedLoopConfig(**base, shard="none", chunk_samples=0), shared_engine, builtin=True,
                   cache=cache_root / "behavioural")
    with ThreadLocalEngine("shared") as threads:
        sharded = cl.run(cl.ClosedLoopConfig(**base), threads, builtin=True, cache=cache_root / "behavioural",
                         workers=2)
    assert whole.spice.info["transients"] == 1 and whole.spice.info["shards"] == 1
    assert sharded.spice.info["transients"] == 12 and sharded.spice.info["workers"] == 2
    ws, wo = sharded.spice.weights, whole.spice.weights
    change = np.abs(wo - wo[0]).max()
    assert change > 0.01  # the weights move
    # within solver tolerance: the synapse state nodes (s = 1/2 + w / (2 w_max) volts) agree to
    # ngspice's vntol (1 uV); measured 5.4e-7 V, 1.4e-4 of the largest weight change
    d_state_v = np.abs(ws - wo).max() / (2 * cl.ClosedLoopConfig().w_max_value)
    assert d_state_v <= 1e-6, d_state_v
    # the reads: z measured 4.2e-5 apart (the twin's own z error is ~1e-4), y less
    np.testing.assert_allclose(sharded.spice.z_read, whole.spice.z_read, rtol=0, atol=2e-4)
    np.testing.assert_allclose(sharded.spice.y_read, whole.spice.y_read, rtol=0, atol=2e-4)
    assert sharded.comparison["nrmse_overall"] <= 0.005


@slow
def test_a_run_resumes_from_its_checkpoints(shared_engine, cache_root, tmp_path):
    """A run stopped by a failing transient keeps its finished samples; the rerun simulates
    only the rest and equals an unbroken run; other settings do not reuse the checkpoints."""

    class FailsAfter:
        name = "shared"

        def __init__(self, n):
            self.left = n

        def run(self, circuit, analyses, **kwargs):
            if self.left == 0:
                raise RuntimeError("killed")
            self.left -= 1
            return shared_engine.run(circuit, analyses, **kwargs)

    from cosim.cosimulation import behavioural

    cfg = cl.ClosedLoopConfig(samples=4)
    behavioural.load_or_extract(cl.extraction_spec(cfg), cache=cache_root / "behavioural", engine=shared_engine)
    kw = dict(builtin=True, cache=cache_root / "behavioural", checkpoint_dir=tmp_path / "ck")
    with pytest.raises(RuntimeError, match="killed"):
        cl.run(cfg, FailsAfter(5), **kw)  # column 0: samples 0-3, column 1: sample 0
    done = {p.name: json.loads(str(np.load(p)["meta"]))["samples"] for p in (tmp_path / "ck").glob("*.npz")}
    assert done == {"column_00.npz": 4, "column_01.npz": 1}
    counting = FailsAfter(100)
    resumed = cl.run(cfg, counting, **kw)
    assert 100 - counting.left == 3 and resumed.spice.info["resumed_samples"] == {"column 0": 4, "column 1": 1}
    unbroken = cl.run(cfg, shared_engine, builtin=True, cache=cache_root / "behavioural")
    np.testing.assert_allclose(resumed.spice.weights, unbroken.spice.weights, rtol=0, atol=1e-12)
    np.testing.assert_allclose(resumed.spice.y_read, unbroken.spice.y_read, rtol=0, atol=1e-12)
    # more samples: only the new ones; another seed: nothing reused
    more = FailsAfter(100)
    cl.run(cl.ClosedLoopConfig(samples=5), more, **kw)
    assert 100 - more.left == 2
    messages = []
    other = FailsAfter(100)
    cl.run(cl.ClosedLoopConfig(samples=2, seed=3), other, **kw, progress=messages.append)
    assert 100 - other.left == 4
    assert any("checkpoint column_00.npz not used (another configuration" in m for m in messages)


@slow
def test_a_failing_shard_stops_the_others(shared_engine, cache_root, tmp_path):
    """Two workers: column 0's second transient fails; column 1 stops after the transient it
    is in instead of running all its samples, and keeps its checkpoint."""
    import threading

    from cosim.cosimulation import behavioural
    from cosim.engines.threads import ThreadLocalEngine

    cfg = cl.ClosedLoopConfig(samples=8)
    behavioural.load_or_extract(cl.extraction_spec(cfg), cache=cache_root / "behavioural", engine=shared_engine)

    class Flaky:
        name = "shared"

        def __init__(self, inner):
            self.inner, self.runs, self.lock = inner, {0: 0, 1: 0}, threading.Lock()

        def run(self, circuit, analyses, **kwargs):
            column = 0 if "(output 0)" in circuit.split("\n", 1)[0] else 1
            with self.lock:
                self.runs[column] += 1
            if column == 0 and "samples 1..1" in circuit.split("\n", 1)[0]:
                raise RuntimeError("column 0 failed")
            return self.inner.run(circuit, analyses, **kwargs)

    with ThreadLocalEngine("shared") as threads:
        flaky = Flaky(threads)
        with pytest.raises(RuntimeError, match="column 0 failed"):
            cl.run(cfg, flaky, builtin=True, cache=cache_root / "behavioural", workers=2,
                   checkpoint_dir=tmp_path / "ck")
    assert flaky.runs[0] == 2 and 1 <= flaky.runs[1] < 8, flaky.runs
    done = json.loads(str(np.load(tmp_path / "ck" / "column_01.npz")["meta"]))["samples"]
    assert done == flaky.runs[1]


@slow
def test_a_killed_command_restarts_where_each_shard_stopped(tmp_path, ngspice_available):
    """SIGKILL mid-run (the whole process group), then the same command: the finished samples
    of each column come from the checkpoints, the trajectories equal an unbroken run's."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "cosim.cli", "closed-loop", "--builtin", "--samples", "12", "--json",
            "--engine", "batch", "--out", str(out)]
    env = {**os.environ, "DWCOSIM_CACHE": str(tmp_path / "cache")}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    ck = out / "checkpoints"

    def finished():
        return {p.name: json.loads(str(np.load(p)["meta"]))["samples"] for p in ck.glob("*.npz")} if ck.is_dir() else {}

    try:
        while time.time() < deadline and sum(finished().values()) < 6 and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = finished()
    assert 6 <= sum(before.values()) < 24, before  # killed part-way
    rerun = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    data = json.loads(rerun.stdout)
    resumed = data["spice"]["resumed_samples"]
    assert sum(resumed.values()) >= sum(before.values())
    assert data["spice"]["transients"] == 24 - sum(resumed.values())
    assert "from the checkpoint, not simulated again" in rerun.stderr
    fresh = subprocess.run(argv[:-1] + [str(tmp_path / "fresh")], env=env, capture_output=True, text=True,
                           timeout=300)
    assert fresh.returncode == 0, fresh.stderr
    a = np.load(out / "trajectories.npz")["w_spice"]
    b = np.load(tmp_path / "fresh" / "trajectories.npz")["w_spice"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@slow
def test_dask_shards_give_the_local_results(tmp_path, ngspice_available, monkeypatch):
    from conftest import require

    try:
        from distributed import LocalCluster
    except ImportError:
        require(False, "dask.distributed is not installed (pip install '.[dask]')")
    monkeypatch.setenv("DWCOSIM_CACHE", str(tmp_path / "cache"))
    argv = ["closed-loop", "--builtin", "--samples", "3", "--json", "--quiet"]
    assert main(argv + ["--engine", "batch", "--out", str(tmp_path / "local")]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      processes=True) as cluster:
        assert main(argv + ["--dask", cluster.scheduler_address, "--out", str(tmp_path / "dask")]) == 0
    local = json.loads((tmp_path / "local" / "closed_loop.json").read_text())
    dist = json.loads((tmp_path / "dask" / "closed_loop.json").read_text())
    assert dist["spice"]["backend"].startswith("dask tcp://127.0.0.1:") and dist["spice"]["workers"] == 2
    a = np.load(tmp_path / "local" / "trajectories.npz")["w_spice"]
    b = np.load(tmp_path / "dask" / "trajectories.npz")["w_spice"]
    np.testing.assert_array_equal(a, b)  # the same netlists on the same ngspice
    def loop_decks(doc):  # the extraction ran once, in the first command (then cached)
        return [f for f in doc["decks"]["files"] if "closed_loop" in f]

    assert len(loop_decks(dist)) == len(loop_decks(local)) == 6


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("argv, message", [
    (["--spice-option", "klu=1"], "--spice-option: this ngspice (Debian's 39 build) has no KLU solver"),
    (["--spice-option", "reltol"], "--spice-option: 'reltol': expected NAME=VALUE"),
    (["--spice-option", "reltol=0.5"], "--spice-option: reltol: must be a finite number in [1e-06, 0.1]"),
    (["--spice-option", "itl4=ten"], "--spice-option: 'itl4=ten': itl4 must be an integer"),
    (["--max-step", "1u"], "--max-step: must be a finite number in [1e-13, 3.75e-09] s"),
    (["--workers", "0"], "--workers: must be an integer in 1..64"),
    (["--chunk-samples", "-2"], "--chunk-samples: must be an integer in 0..100000"),
    (["--dask", "localhost"], "--dask: 'localhost': expected SCHEME://HOST:PORT"),
    (["--dask", "tcp://127.0.0.1:8786", "--keep-raw"], "--keep-raw: raw files stay on the Dask workers"),
])
def test_cli_refuses_bad_sharding_input(argv, message, tmp_path, capsys):
    assert main(["closed-loop", "--builtin", "--samples", "1", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"dwcosim closed-loop: error: {message}" in err, err
    assert not (tmp_path / "o").exists()
