"""Running a sweep: expand and validate, look up the cache, dispatch the rest, write results.

Backends: :class:`LocalBackend` (N worker processes, forked on Linux, one
engine and so one ngspice each) and :class:`cosim.sweep.dask_backend.DaskBackend`. Only
this (client) process writes files: cache entries as results arrive, the
result files at the end; all writes are atomic.
"""

from __future__ import annotations

import concurrent.futures as cf
import fcntl
import multiprocessing as mp
import os
import time
import weakref
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

from circuits.errors import InputError
from circuits.validate import check_int
from cosim.engines.version import ngspice_version, prefetch_ngspice_version
from cosim.output.messages import get_logger
from cosim.sweep.cache import ResultCache, cache_key, default_cache_dir
from cosim.sweep.progress import Progress
from cosim.sweep.spec import Point, SweepSpec


def check_engine(engine: str, field: str = "engine") -> None:
    """Refuse an engine name that is not one of ``cosim.engines.ENGINES``, naming ``field``."""
    from cosim.engines import ENGINES

    if engine not in ENGINES:
        raise InputError(f"{engine!r}: allowed values are {', '.join(ENGINES)}", field)


def local_start_method() -> str:
    """How local sweep workers start: ``fork`` where the platform has it, else ``spawn``.

    Why fork: a forked worker has the client's imports already and can fork its
    engine's worker in turn, so a worker is ready in about 0.1 s instead of about
    0.6 s with spawn (python, numpy, PySpice and the target's imports, twice). On
    a 64-point sweep of 8 ms points that start-up decides the parallel
    efficiency (docs/sweeps.md). The client never loads libngspice, so nothing
    of ngspice is copied. ``DWCOSIM_START_METHOD=spawn`` forces spawn, e.g. when
    the calling program runs threads that hold locks.
    """
    import sys

    wanted = os.environ.get("DWCOSIM_START_METHOD", "").strip().lower()
    allowed = mp.get_all_start_methods()
    if wanted:
        if wanted not in ("fork", "spawn") or wanted not in allowed:
            raise InputError(f"DWCOSIM_START_METHOD={wanted!r}: allowed values are "
                             f"{', '.join(m for m in ('fork', 'spawn') if m in allowed)}")
        return wanted
    return "fork" if sys.platform.startswith("linux") and "fork" in allowed else "spawn"


def worker_cpus(n: int) -> list[int] | None:
    """CPUs to pin the ``n`` local workers to, one each, or None (no pinning).

    Why: a worker and its engine's ngspice process take turns (the worker waits
    while ngspice runs), so they belong on one CPU. Left to the scheduler, they
    ping-pong between CPUs: on the 2-vCPU VM one worker's points took 9.0-11.9 ms
    unpinned and 8.1-8.4 ms pinned. Pinned only while a CPU is left over for the
    sweep's client (which receives and caches every result): with 2 workers
    pinned on 2 CPUs the client preempted the pinned pairs and points took
    11-12.6 ms against 8.8-9.1 ms unpinned. ``DWCOSIM_PIN_WORKERS=0`` turns it off.
    """
    if os.environ.get("DWCOSIM_PIN_WORKERS", "1").strip() == "0" or not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    return allowed[:n] if n < len(allowed) else None


_LOG = get_logger("sweep")


class LocalBackend:
    """``workers`` processes (default: number of cores), each with its own engine.

    :meth:`start` starts the workers and lets each import the target and start its
    engine while the client is still computing cache keys.
    """

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        self._executor: cf.ProcessPoolExecutor | None = None
        self.start_method = local_start_method()
        self.keep_open = False  # a LocalPool's backend outlives each sweep

    def start(self, n: int, engine: str, target: tuple | None) -> None:
        from cosim.sweep.worker import init_local_worker, warm_up

        forked = self.start_method == "fork"
        if forked:  # done once here and inherited, rather than in every worker
            from cosim.sweep.targets import warm_target

            warm_target(target)
            if engine == "shared":
                from cosim.engines.shared import preload_bindings

                preload_bindings()
            ngspice_version()
        n = max(1, min(self.workers, n))
        ctx = mp.get_context(self.start_method)
        self._executor = cf.ProcessPoolExecutor(
            max_workers=n, mp_context=ctx, initializer=init_local_worker,
            initargs=(os.getpid(), engine, target, forked, worker_cpus(n), ctx.Value("i", 0)))
        # A fork pool starts all its workers at the first submit; a spawn pool one per
        # submit, so one brief hold per worker makes it start all of them now.
        for _ in range(1 if forked else n):
            self._executor.submit(warm_up, 0.0 if forked else 0.05)

    def run(self, tasks: list[tuple[str, dict]]) -> Iterator[tuple[str, dict]]:
        from cosim.sweep.worker import evaluate_task

        if not tasks:
            return
        if self._executor is None:
            self.start(len(tasks), tasks[0][1]["engine"],
                       (tasks[0][1]["kind"], tasks[0][1]["name"], tasks[0][1]["options"]))
        try:
            futures = {self._executor.submit(evaluate_task, task): key for key, task in tasks}
        except BrokenProcessPool:  # a pool's worker died between sweeps
            self.cancel()
            raise InputError("this LocalPool is closed: one of its worker processes died") from None
        broken = False
        try:
            for future in cf.as_completed(futures):
                key = futures[future]
                try:
                    record = future.result()
                except Exception as exc:  # a worker process died (BrokenProcessPool)
                    broken = True
                    record = {"status": "crash", "error": f"worker process failed: {exc!r}",
                              "metrics": {}, "units": {}, "checks": {}, "wall_s": 0.0}
                yield key, record
        except BaseException:  # Ctrl-C or the consumer stopped: do not wait for points in flight
            self.cancel()
            raise
        finally:
            if not self.keep_open or broken:
                self.close()

    def cancel(self) -> None:
        ex = self._executor
        if ex is None:
            return
        processes = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in processes:  # points in flight are lost, by design
            if p.is_alive():
                p.terminate()
        self._executor = None

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    @property
    def running(self) -> bool:
        return self._executor is not None


class LocalPool:
    """Local sweep workers that outlive one sweep: start them once, run many sweeps.

    ``with LocalPool(workers=2) as pool: run_sweep(spec, out, pool=pool)``. Each
    worker keeps its engine (and so its loaded ngspice) between sweeps, so a
    sweep on the pool pays no start-up (about 0.1 s forked, 0.9 s spawned). For
    programs that run many small sweeps: a sizing loop, a notebook. Ctrl-C during
    a sweep stops the pool's workers (the points in flight are lost, as without
    a pool); so does a worker process dying; the pool is then closed and a
    sweep given it is refused.
    """

    def __init__(self, workers: int | None = None, engine: str = "shared"):
        if workers is not None:
            check_int("workers", workers, 1)
        check_engine(engine, "engine")
        self.backend = LocalBackend(workers)
        self.backend.keep_open = True
        self.workers = self.backend.workers
        self.engine = engine
        self.backend.start(self.workers, engine, None)

    def wait_ready(self, spec: SweepSpec | None = None, timeout_s: float = 60.0) -> set[int]:
        """Block until every worker has started its engine and, given a ``spec``, done its
        target's warm-up (imports, compiled templates: about 30 ms a worker's first point
        would otherwise pay). Optional: sweeps need not wait. Returns the worker pids
        that answered."""
        from cosim.sweep.targets import warm_target
        from cosim.sweep.worker import warm_up

        if not self.backend.running:
            raise InputError("this LocalPool is closed")
        target = (spec.kind, spec.name, spec.options) if spec is not None else None
        warm_target(target)  # the client renders cache keys with the same templates
        # one task per worker, each held a while after its warm-up: every worker takes one
        futures = [self.backend._executor.submit(warm_up, 0.2, target) for _ in range(self.workers)]
        done, _ = cf.wait(futures, timeout=timeout_s)
        return {f.result() for f in done if f.exception() is None}

    def close(self) -> None:
        self.backend.close()

    def __enter__(self) -> "LocalPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class SweepRun:
    spec: SweepSpec
    points: list[Point]
    keys: list[str]
    records: list[dict | None]
    engine: str
    ngspice: str
    out_dir: Path
    cache_dir: Path
    wall_s: float = 0.0
    computed: int = 0
    cached: int = 0
    complete: bool = True
    backend: str = "local"
    workers: int = 1
    commands: dict = field(default_factory=dict)
    # releases the output directory's lock: once, at close() or when the run is collected
    _release: Callable[[], None] = field(default=lambda: None, repr=False, compare=False)

    def hold(self, lock: _DirLock) -> None:
        """Keep ``lock`` until :meth:`close` (or until this run is no longer referenced)."""
        self._release = weakref.finalize(self, lock.release)

    def close(self) -> None:
        """Release the output directory: another sweep may write to it from now on."""
        self._release()

    def __enter__(self) -> "SweepRun":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def to_dataframe(self, metrics: Sequence[str] | None = None):
        """The results.csv table as a pandas DataFrame, one row per point (``metrics``: these,
        default the spec's or every reported one); units in ``attrs["units"]``."""
        from cosim.output.tables import dataframe
        from cosim.sweep.analysis import column_units, rows, selected_metrics

        metrics = list(metrics) if metrics is not None else selected_metrics(self)
        return dataframe(rows(self, metrics), column_units(self, metrics), index="point")

    def summary(self) -> dict:
        statuses: dict[str, int] = {}
        for r in self.records:
            s = r["status"] if r else "not_run"
            statuses[s] = statuses.get(s, 0) + 1
        failed = sum(n for s, n in statuses.items() if s not in ("ok", "not_run"))
        return {"points": len(self.points), "ok": statuses.get("ok", 0), "failed": failed,
                "not_run": statuses.get("not_run", 0), "statuses": statuses,
                "computed": self.computed, "cached": self.cached, "wall_s": self.wall_s,
                "points_per_min_computed": (self.computed / self.wall_s * 60) if self.wall_s > 0 else None,
                "complete": self.complete, "engine": self.engine, "ngspice": self.ngspice,
                "backend": self.backend, "workers": self.workers}


class _DirLock:
    """An exclusive lock on the output directory (released by the kernel if we are killed).

    Taking it creates the directory and the lock file if missing; ``release(undo=True)``
    removes what it created (a sweep refused before any point ran leaves nothing)."""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / ".sweep.lock"
        self.fh = None
        self._created: list[Path] = []

    def acquire(self) -> "_DirLock":
        out_dir = self.path.parent
        created = [d for d in (out_dir, *out_dir.parents) if not d.exists()]
        out_dir.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():
            created.insert(0, self.path)
        self.fh = open(self.path, "a")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.close()
            self.fh = None
            raise InputError(f"another sweep is writing to {self.path.parent}; use another output directory", "out") from None
        self._created = created  # deepest first
        return self

    def release(self, undo: bool = False) -> None:
        if self.fh is None:
            return
        if undo:
            for path in self._created:
                try:
                    path.unlink() if path == self.path else path.rmdir()
                except OSError:  # no longer empty: someone else's now
                    break
        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()
        self.fh = None


def _clean_out_dir(out_dir: Path) -> None:
    """Temporary files of an atomic write interrupted by SIGKILL (we hold the directory lock)."""
    for tmp in list(out_dir.glob(".*.tmp")) + list((out_dir / "plots").glob(".*.tmp")):
        tmp.unlink(missing_ok=True)


def point_tasks(spec: SweepSpec, engine: str, points: list[Point], version: str
                ) -> Iterator[tuple[str, dict]]:
    """Each point's cache key and task, in order (rendering the netlists as it goes)."""
    target = spec.target()
    mc = spec.montecarlo
    for p in points:
        mismatch = {"model": mc.model.as_dict(), "seed": p.seed} if mc else None
        material = target.cache_material(p.values, mismatch)
        key = cache_key(material, engine, version)
        yield key, {"kind": spec.kind, "name": spec.name, "options": spec.options,
                    "values": p.values, "mismatch": mismatch, "engine": engine,
                    "timeout_s": spec.timeout_s, "key": key, "version": version}


def prepare(spec: SweepSpec, engine: str, points: list[Point] | None = None
            ) -> tuple[list[Point], list[str], list[dict], str]:
    """Points, cache keys and tasks; every input error surfaces here, before any file is written."""
    points = spec.points() if points is None else points
    version = ngspice_version()
    pairs = list(point_tasks(spec, engine, points, version))
    return points, [k for k, _ in pairs], [t for _, t in pairs], version


def run_sweep(spec: SweepSpec, out_dir: Path, *, workers: int | None = None, dask: str | None = None,
              dask_client=None, cache_dir: Path | None = None, engine: str | None = None,
              progress: bool = True, retry_failed: bool = False, write: bool = True,
              plots: bool = True, pool: LocalPool | None = None) -> SweepRun:
    """Run ``spec``; results in ``out_dir``. ``pool``: run on a :class:`LocalPool`'s workers
    (its engine; ``workers`` must be None or the pool's size).

    One sweep at a time writes to ``out_dir``: it is locked until the last result file is in
    place. With ``write=False`` the caller writes them, so the returned run keeps the lock
    until ``run.close()`` (``with run:``), or until the run is no longer referenced."""
    import cosim.sweep.analysis as analysis

    from cosim.output.files import check_output_dir

    if workers is not None:
        check_int("workers", workers, 1)
    use_dask = dask is not None or dask_client is not None
    if dask is not None:
        from cosim.sweep.dask_backend import check_dask_address

        check_dask_address(dask)
    if pool is not None:
        if use_dask:
            raise InputError("a sweep runs on a LocalPool or on Dask, not both")
        if not pool.backend.running:
            raise InputError("this LocalPool is closed (a worker died or a sweep on it was interrupted)")
        if engine is not None and engine != pool.engine:
            raise InputError(f"engine {engine!r}: this LocalPool's workers run the {pool.engine!r} engine")
        if workers is not None and workers != pool.workers:
            raise InputError(f"workers {workers}: this LocalPool has {pool.workers}")
        engine = pool.engine
    engine = engine or ("batch" if use_dask else "shared")
    check_engine(engine)
    prefetch_ngspice_version()  # runs while the points are validated
    points = spec.points()  # validation first: bad input starts nothing
    out_dir = check_output_dir(out_dir, "out")
    if cache_dir:
        cache_dir = check_output_dir(cache_dir, "cache")
    elif os.environ.get("DWCOSIM_SWEEP_CACHE"):
        cache_dir = check_output_dir(default_cache_dir(out_dir), "DWCOSIM_SWEEP_CACHE")
    else:
        cache_dir = default_cache_dir(out_dir)
    # Locked before any worker starts, so a sweep refused here has started none.
    lock = _DirLock(out_dir).acquire()
    backend = None
    try:
        if use_dask:
            from cosim.sweep.dask_backend import DaskBackend

            backend = DaskBackend(dask or "", client=dask_client)
        elif pool is not None:
            backend = pool.backend
        else:
            backend = LocalBackend(workers)
        version = ngspice_version()
        cache = ResultCache(cache_dir)
        records: list[dict | None] = [None] * len(points)
        keys: list[str] = []
        by_key: dict[str, list[int]] = {}
        found: dict[str, dict] = {}
        pending = []
        for i, (key, task) in enumerate(point_tasks(spec, engine, points, version)):
            keys.append(key)
            if key in by_key:
                by_key[key].append(i)
                continue
            by_key[key] = [i]
            record = cache.get(key)
            if record is not None and retry_failed and record["status"] != "ok":
                record = None
            if record is not None:
                found[key] = record
                continue
            pending.append((key, task))
            if not use_dask and pool is None and not backend.running:
                # the first point to compute: the workers start up while the other keys are
                # computed; a sweep the cache has whole starts none
                backend.start(len(points) - i, engine, (spec.kind, spec.name, spec.options))
    except BaseException:  # bad input or Ctrl-C before any point ran: a pool stays usable
        if use_dask and backend is not None:
            backend.close()
        elif pool is None and backend is not None:
            backend.cancel()
        lock.release(undo=True)
        raise
    try:
        _clean_out_dir(out_dir)
        cache.clean_stale_temporaries()
        cached_failed = 0
        for key, record in found.items():
            for i in by_key[key]:
                records[i] = {**record, "cached": True}
            cached_failed += len(by_key[key]) * (record["status"] != "ok")
        n_cached = sum(r is not None for r in records)
        run = SweepRun(spec, points, keys, records, engine, version, out_dir, cache_dir,
                       cached=n_cached, backend="dask" if use_dask else "local",
                       workers=backend.workers)
        bar = Progress(len(points), cached=n_cached, enabled=progress)
        bar.add_failed_cached(cached_failed)
        bar.begin()
        start = time.perf_counter()
        try:
            for key, record in backend.run(pending):
                record = {**record, "cached": False}
                if record.get("ngspice") and record["ngspice"] != version:
                    record.update(status="error", error=(
                        f"worker ngspice ({record['ngspice']}) differs from the client's ({version})"))
                cache.put(key, record)
                for i in by_key[key]:
                    _LOG.debug(f"point {points[i].index}: {record['status']}, {record.get('wall_s') or 0:.3f} s"
                               + (f" ({(record.get('error') or '').strip().splitlines()[0][:120]})"
                                  if record.get("error") else ""))
                    records[i] = record
                    run.computed += 1
                    bar.update(failed=record["status"] != "ok")
        except KeyboardInterrupt:
            backend.cancel()
            run.complete = False
            run.wall_s = time.perf_counter() - start
            try:  # what is done so far, marked incomplete (also when the caller writes later)
                analysis.write_outputs(run, plots=False)
            except InputError:
                pass
            raise
        finally:
            if use_dask:
                backend.close()
        run.wall_s = time.perf_counter() - start
        if write:
            analysis.write_outputs(run, plots=plots)
        else:
            run.hold(lock)  # the caller's writes are still to come
            lock = None
    finally:
        if lock is not None:
            lock.release()
    return run
