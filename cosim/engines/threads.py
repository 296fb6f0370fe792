"""One engine per thread: the engines of a process's worker threads, and an engine that
dispatches each run to the calling thread's own.

A ``SharedEngine`` is one ngspice in its own worker process and runs one circuit at a time;
a ``BatchEngine`` starts ``ngspice -b`` per run. Threads that simulate in parallel (a sweep's
pool worker, the closed loop's column shards) each get their own, made on first use and
closed when the process exits; ngspice itself always runs one thread (cosim.engines.spinit).
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import threading
from typing import Sequence

from cosim.engines.errors import EngineCrash

_LOCAL = threading.local()
_ALL_ENGINES: list = []
_LOCK = threading.Lock()


def close_all() -> None:
    """Close every engine made by :func:`thread_engine` in this process."""
    with _LOCK:
        engines = list(_ALL_ENGINES)
    for engine in engines:
        try:
            engine.close()
        except Exception:
            pass


atexit.register(close_all)


def forget_inherited() -> None:
    """In a forked child: the engines the parent made are the parent's, not this process's."""
    _LOCAL.engines = {}
    with _LOCK:
        _ALL_ENGINES.clear()


def thread_engine(name: str):
    """This thread's engine called ``name`` ('shared' or 'batch'), made on first use."""
    engines = getattr(_LOCAL, "engines", None)
    if engines is None:
        engines = _LOCAL.engines = {}
    if name not in engines:
        if name == "shared" and mp.current_process().daemon:
            raise EngineCrash("the shared-library engine needs to start a worker process, which this "
                              "daemonic worker may not (Dask: set distributed.worker.daemon: false, "
                              "or use the batch engine)")
        from cosim.engines import get_engine

        adopt_engine(name, get_engine(name))
    return engines[name]


def adopt_engine(name: str, engine) -> None:
    """Make ``engine`` this thread's engine called ``name`` (see :func:`thread_engine`)."""
    engines = getattr(_LOCAL, "engines", None)
    if engines is None:
        engines = _LOCAL.engines = {}
    engines[name] = engine
    with _LOCK:
        _ALL_ENGINES.append(engine)


class ThreadLocalEngine:
    """An engine whose ``run`` uses the calling thread's own engine ``name`` (made on the
    thread's first run): give it to code that simulates from several threads at once.
    ``close()`` closes every engine it made."""

    def __init__(self, name: str):
        from cosim.engines import ENGINES

        if name not in ENGINES:
            from circuits.errors import InputError

            raise InputError(f"{name!r}: allowed values are {', '.join(ENGINES)}", "engine")
        self.name = name
        self._local = threading.local()
        self._made: list = []
        self._made_lock = threading.Lock()

    def run(self, circuit: str, analyses: Sequence, timeout_s: float = 120.0, **kwargs):
        engine = getattr(self._local, "engine", None)
        if engine is None:
            from cosim.engines import get_engine

            engine = self._local.engine = get_engine(self.name)
            with self._made_lock:
                self._made.append(engine)
        return engine.run(circuit, analyses, timeout_s=timeout_s, **kwargs)

    def close(self) -> None:
        with self._made_lock:
            made, self._made = self._made, []
            self._local = threading.local()
        for engine in made:
            try:
                engine.close()
            except Exception:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
