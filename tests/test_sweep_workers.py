"""How local sweep workers start: fork or spawn (same results), CPU pinning, bad settings."""

import multiprocessing as mp
import os

import pytest

from circuits.errors import InputError
from cosim.sweep import run_sweep, spec_from_mapping
from cosim.sweep.runner import local_start_method, worker_cpus
from cosim.sweep.worker import _pin

SMALL = {"block": "diffpair_neuron", "fixed": {"v_step": "20m"},
         "params": {"w_in": ["60n", "240n"], "i_bias": {"log": ["2u", "10u"], "num": 2}}}


def _metrics(run):
    return [r["metrics"] for r in run.records]


@pytest.mark.parametrize("engine", ["shared", "batch"])
def test_spawned_and_forked_workers_give_the_same_results(tmp_path, monkeypatch, engine, ngspice_available):
    monkeypatch.setenv("DWCOSIM_START_METHOD", "spawn")
    spawned = run_sweep(spec_from_mapping(SMALL), tmp_path / "spawn", workers=2, engine=engine,
                        progress=False, plots=False)
    monkeypatch.setenv("DWCOSIM_START_METHOD", "fork")
    forked = run_sweep(spec_from_mapping(SMALL), tmp_path / "fork", workers=2, engine=engine,
                       progress=False, plots=False)
    assert spawned.summary()["ok"] == forked.summary()["ok"] == 4
    assert forked.summary()["computed"] == 4  # its own cache: nothing reused from the spawn run
    assert _metrics(forked) == _metrics(spawned)
    # the work ran in the 2 forked workers, not the client (which of them took how many of 4 short
    # points depends on the machine's load: one may finish all before the other's first)
    pids = {r["pid"] for r in forked.records}
    assert forked.summary()["workers"] == 2 and 1 <= len(pids) <= 2 and os.getpid() not in pids


def test_default_start_method_is_fork_on_linux(monkeypatch):
    monkeypatch.delenv("DWCOSIM_START_METHOD", raising=False)
    assert local_start_method() == ("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def test_bad_start_method_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setenv("DWCOSIM_START_METHOD", "threads")
    with pytest.raises(InputError, match=r"DWCOSIM_START_METHOD='threads': allowed values are fork, spawn"):
        run_sweep(spec_from_mapping(SMALL), tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out").exists()


def test_workers_are_pinned_only_with_a_cpu_left_for_the_client(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3, 1, 2, 0})
    monkeypatch.delenv("DWCOSIM_PIN_WORKERS", raising=False)
    assert worker_cpus(1) == [0]
    assert worker_cpus(3) == [0, 1, 2]
    assert worker_cpus(4) is None and worker_cpus(8) is None
    monkeypatch.setenv("DWCOSIM_PIN_WORKERS", "0")
    assert worker_cpus(1) is None


def _report_affinity(cpus, counter, queue):
    _pin(cpus, counter)
    queue.put(sorted(os.sched_getaffinity(0)))


def test_each_worker_takes_the_next_cpu():
    ctx = mp.get_context("fork")
    allowed = sorted(os.sched_getaffinity(0))
    cpus = [allowed[-1], allowed[0]]
    counter, queue = ctx.Value("i", 0), ctx.Queue()
    seen = []
    for _ in range(3):  # start order picks the CPU; a third worker wraps around
        p = ctx.Process(target=_report_affinity, args=(cpus, counter, queue))
        p.start()
        seen.append(queue.get(timeout=30))
        p.join(timeout=30)
    assert seen == [[cpus[0]], [cpus[1]], [cpus[0]]]


# ------------------------------------------------------------------ LocalPool

def test_a_pool_runs_several_sweeps_on_the_same_workers(tmp_path, ngspice_available):
    from cosim.sweep import LocalPool

    plain = run_sweep(spec_from_mapping(SMALL), tmp_path / "plain", workers=2, progress=False, plots=False)
    with LocalPool(workers=2) as pool:
        pids = pool.wait_ready(spec_from_mapping(SMALL))
        assert len(pids) == 2
        first = run_sweep(spec_from_mapping(SMALL), tmp_path / "a", pool=pool, progress=False, plots=False)
        wider = dict(SMALL, params={**SMALL["params"], "w_in": ["120n", "480n"]})
        second = run_sweep(spec_from_mapping(wider), tmp_path / "b", pool=pool, progress=False, plots=False)
        assert pool.backend.running  # still there after two sweeps
    assert not pool.backend.running
    assert _metrics(first) == _metrics(plain)
    assert second.summary()["ok"] == 4 and second.summary()["computed"] == 4
    used = {r["pid"] for r in first.records} | {r["pid"] for r in second.records}
    assert used <= pids  # no new worker was started for either sweep


def test_a_pool_refuses_what_it_cannot_run(tmp_path, ngspice_available):
    from cosim.sweep import LocalPool

    spec = spec_from_mapping(SMALL)
    with pytest.raises(InputError, match="^workers: must be an integer >= 1, got 0"):
        LocalPool(workers=0)
    with pytest.raises(InputError, match="^engine: 'xyce': allowed values are"):
        LocalPool(workers=1, engine="xyce")
    with LocalPool(workers=1, engine="batch") as pool:
        with pytest.raises(InputError, match="this LocalPool's workers run the 'batch' engine"):
            run_sweep(spec, tmp_path / "x", pool=pool, engine="shared", progress=False)
        with pytest.raises(InputError, match="workers 2: this LocalPool has 1"):
            run_sweep(spec, tmp_path / "x", pool=pool, workers=2, progress=False)
        with pytest.raises(InputError, match="not both"):
            run_sweep(spec, tmp_path / "x", pool=pool, dask="tcp://127.0.0.1:1", progress=False)
        assert not (tmp_path / "x").exists()
        ok = run_sweep(spec, tmp_path / "ok", pool=pool, progress=False, plots=False)  # still usable
        assert ok.summary()["ok"] == 4 and ok.engine == "batch"
    with pytest.raises(InputError, match="this LocalPool is closed"):
        run_sweep(spec, tmp_path / "y", pool=pool, progress=False)


def test_a_pool_whose_worker_died_is_refused_not_hung(tmp_path, ngspice_available):
    from cosim.sweep import LocalPool

    with LocalPool(workers=2) as pool:
        pids = pool.wait_ready()
        os.kill(sorted(pids)[0], 9)
        with pytest.raises(InputError, match="worker processes died|LocalPool is closed"):
            for _ in range(50):  # until the executor has noticed the death
                run_sweep(spec_from_mapping(SMALL), tmp_path / "z", pool=pool, progress=False, plots=False)
        assert not pool.backend.running
