"""Worker side of a sweep: evaluate one task (a plain dict) with this thread's engine.

The same function runs in the local process pool and on Dask workers. Each
worker thread owns one engine (a ``SharedEngine`` is one ngspice in its own
worker process; a ``BatchEngine`` starts ``ngspice -b`` per run); ngspice itself
always runs one thread (cosim.engines.spinit).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
import time
import traceback

from cosim.engines.errors import (ConvergenceError, EngineCrash, NetlistError, SimulationError,
                                  SimulationTimeout)
# this process's engines, one per worker thread (cosim.engines.threads: the closed loop's shards use them too)
from cosim.engines.threads import adopt_engine as _adopt_engine
from cosim.engines.threads import close_all as _close_all
from cosim.engines.threads import forget_inherited, thread_engine


class PointEngine:
    """Wraps an engine for one point: applies its mismatch, then its temperature and corner
    (circuits.conditions), enforces its time budget, counts runs.

    The budget ``timeout_s`` is for the point's simulations together (ngspice time as the
    engine measures it, the sum over all its ``run()`` calls); rendering and fitting in
    Python are not counted.
    """

    def __init__(self, inner, mismatch: dict | None, timeout_s: float, conditions: dict | None = None):
        from circuits.conditions import Conditions

        self.inner = inner
        self.conditions = Conditions.from_mapping(conditions)
        self.name = inner.name
        self.mismatch = mismatch
        self.timeout_s = timeout_s
        self.runs = 0
        self.sim_s = 0.0
        self.draws: list = []

    def run(self, circuit, analyses, timeout_s: float | None = None, workdir=None, **kwargs):
        if self.mismatch:
            from circuits.mismatch import MismatchModel, apply_mismatch

            mm = apply_mismatch(circuit, MismatchModel.from_mapping(self.mismatch["model"]),
                                self.mismatch["seed"])
            circuit = mm.text
            self.draws.extend(d.as_dict() for d in mm.draws)
        from circuits.conditions import apply_conditions, check_effective

        check_effective(circuit, self.conditions)
        circuit = apply_conditions(circuit, self.conditions)  # after the mismatch: the corner adds to it
        remaining = self.timeout_s - self.sim_s
        if remaining <= 0:
            raise SimulationTimeout(f"the point's simulations ran past its {self.timeout_s:g} s limit")
        limit = remaining if timeout_s is None else min(timeout_s, remaining)
        if workdir is not None:
            kwargs["workdir"] = workdir
        start = time.perf_counter()
        try:
            result = self.inner.run(circuit, analyses, timeout_s=limit, **kwargs)
        except SimulationTimeout:
            self.sim_s += time.perf_counter() - start
            raise
        self.runs += 1
        self.sim_s += result.elapsed_s
        return result

    def close(self) -> None:  # the thread's engine outlives the point
        pass


def _status(exc: BaseException) -> str:
    if isinstance(exc, ConvergenceError):
        return "convergence"
    if isinstance(exc, NetlistError):
        return "netlist"
    if isinstance(exc, SimulationTimeout):
        return "timeout"
    if isinstance(exc, EngineCrash):
        return "crash"
    if isinstance(exc, SimulationError):
        return "simulation"
    return "error"


def evaluate_task(task: dict) -> dict:
    """Evaluate one point; never raises: failures come back as records with status and error."""
    from cosim.engines.version import ngspice_version
    from cosim.sweep.targets import make_target

    start = time.perf_counter()
    started_at = time.time()
    record = {"status": "ok", "error": None, "metrics": {}, "units": {}, "checks": {},
              "checks_ok": None, "engine": task["engine"], "host": socket.gethostname(),
              "pid": os.getpid()}
    point = None
    try:
        record["ngspice"] = ngspice_version()
        target = make_target(task["kind"], task["name"], task["options"])
        point = PointEngine(thread_engine(task["engine"]), task.get("mismatch"), task["timeout_s"],
                            task.get("conditions"))
        out = target.evaluate(point, task["values"])
        record.update(out)
        bad = [k for k, v in record["metrics"].items() if not math.isfinite(v)]
        if bad:
            record["warning"] = f"non-finite metric(s): {', '.join(bad)}"
    except Exception as exc:  # recorded, the sweep goes on
        record["status"] = _status(exc)
        message = str(exc).strip() or type(exc).__name__
        if record["status"] == "error":
            message = f"{type(exc).__name__}: {message}\n" + "".join(
                traceback.format_exception(exc)[-3:])
        record["error"] = message[:4000]
    record["wall_s"] = time.perf_counter() - start
    record["started_at"], record["finished_at"] = started_at, time.time()
    record["sim_s"] = point.sim_s if point else 0.0
    record["runs"] = point.runs if point else 0
    if point and point.draws:
        record["mismatch_draws"] = point.draws
    return record


# ------------------------------------------------------------ local pool workers

def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:  # the sweep was killed: do not linger
            _close_all()
            os._exit(0)


def _pin(cpus: list[int] | None, slot_counter) -> None:
    """Pin this worker (and so its engine's process, started after) to its own CPU."""
    if not cpus or slot_counter is None:
        return
    with slot_counter.get_lock():
        slot = slot_counter.value
        slot_counter.value += 1
    try:
        os.sched_setaffinity(0, {cpus[slot % len(cpus)]})
    except OSError:  # not allowed here: run unpinned
        pass


def init_local_worker(parent: int, engine: str | None = None, target: tuple | None = None,
                      forked: bool = False, cpus: list[int] | None = None,
                      slot_counter=None) -> None:
    """Process-pool initializer: the parent handles Ctrl-C; exit when the parent is gone;
    import the target's code and start the engine before the first point arrives.

    ``cpus``, ``slot_counter``: the CPUs to pin workers to (one each, in start order), see
    ``cosim.sweep.runner.worker_cpus``.

    ``forked``: this pool worker was forked from the sweep's client, which has
    done the target's warm-up, PySpice's import and the ngspice version query (see
    ``LocalBackend.start``) and never loads libngspice; so the shared engine's own
    worker is forked too, first thing, while this process has one thread. Spawned
    workers do that work themselves.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if forked:  # engines the client may have had are its own, not this process's
        forget_inherited()
    _pin(cpus, slot_counter)
    try:
        if engine == "shared" and forked:
            from cosim.engines.shared import SharedEngine

            shared = SharedEngine(start_method="fork")
            shared.start()
            _adopt_engine("shared", shared)
    except Exception:  # reported by the first point instead
        pass
    # after the fork above (a process with one thread forks safely), before anything slow
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    try:
        if not forked:  # a forked worker inherited the client's warm-up
            from cosim.sweep.targets import warm_target

            warm_target(target)
        from cosim.engines.version import ngspice_version

        ngspice_version()
        if engine is not None:  # wait for the engine's ngspice: run a trivial circuit
            from circuits.netlist import Op

            thread_engine(engine).run("* dwcosim sweep worker warm-up\nr1 a 0 1k\nv1 a 0 dc 1", [Op()])
    except Exception:  # reported by the first point instead
        pass


def warm_up(hold_s: float = 0.0, target: tuple | None = None) -> int:
    """Do the target's warm-up, if given, then hold this worker for ``hold_s`` (so that each
    worker gets one of several such tasks); returns this worker's pid."""
    from cosim.sweep.targets import warm_target

    warm_target(target)
    time.sleep(hold_s)
    return os.getpid()


def evaluate_recorded(task: dict, deck_dir, command: str, keep_raw: bool = False, base=None) -> tuple[dict, dict]:
    """``task`` evaluated again here with every netlist it simulates written under ``deck_dir``
    (``sweep --best``: the chosen point's exact decks, its mismatch draws applied): the target's
    output and the decks' summary (cosim.engines.recorder)."""
    from cosim.engines import get_engine
    from cosim.engines.recorder import DeckRecorder
    from cosim.sweep.targets import make_target

    target = make_target(task["kind"], task["name"], task["options"])
    with get_engine(task["engine"]) as engine:
        recorder = DeckRecorder(engine, deck_dir, command, keep_raw)
        out = target.evaluate(PointEngine(recorder, task.get("mismatch"), task["timeout_s"],
                                               task.get("conditions")), task["values"])
    return out, recorder.summary(base)
