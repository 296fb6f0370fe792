"""Shared-library engine: PySpice's ``NgSpiceShared`` inside ``spawn`` worker processes.

Why workers: a fatal ngspice error (e.g. an undefined ``.param``) leaves the
library unusable ("cannot recover and awaits to be detached") and PySpice cannot
make a second instance in the same process. A crash or a hang would take the
caller down with it. In a worker each of these costs one process, which the
engine replaces; the next simulation runs in a fresh one.

Workers start with ``spawn`` by default (safe from any process). A caller that
knows it is single-threaded and has not loaded libngspice itself (a sweep's
forked pool worker) may pass ``start_method="fork"``: the worker then starts in
about 15 ms after :func:`preload_bindings` in the forking process (about 80 ms
without), against about 180 ms spawned (a new interpreter importing numpy and
PySpice). :meth:`SharedEngine.start` starts the worker without waiting, so the
caller can do other start-up work meanwhile.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
import traceback
from pathlib import Path
from typing import Sequence

from circuits.validate import check_timeout
from circuits.netlist import Analysis, compose
from cosim.engines.errors import EngineCrash, SimulationTimeout
from cosim.engines.log import analysis_aborted, classify_failure, log_run
from cosim.engines.result import Plot, SimulationResult, normalise_name, plot_kind
from cosim.engines.spinit import ONE_THREAD, ngspice_environment

_FATAL_MARKERS = ("cannot recover", "awaits to be detached")
START_METHODS = ("spawn", "fork")
_LIBRARY_LOADED_HERE = False  # set in a worker once it has loaded libngspice: never fork from one


# ---------------------------------------------------------------- worker side

_API_DECLARED = False


def preload_bindings() -> None:
    """Import PySpice and declare ngspice's C API to cffi in this process (about 60 ms),
    without loading the library. A process that forks engine workers afterwards
    (``start_method="fork"``) saves each of them that time."""
    global _API_DECLARED
    if _API_DECLARED:
        return
    import logging
    from pathlib import Path

    logging.getLogger("PySpice").setLevel(logging.CRITICAL)
    import PySpice.Spice.NgSpice.Shared as pyspice_shared

    # PySpice 1.5 parses this header in every NgSpiceShared() (_load_library): 28 ms of
    # pycparser. Declared once here; _Quiet._load_library below does the rest.
    pyspice_shared.ffi.cdef((Path(pyspice_shared.__file__).parent / "api.h").read_text())
    _API_DECLARED = True


def _make_ngspice():
    """A PySpice NgSpiceShared whose output goes to a list (not to logging, not raising)."""
    global _LIBRARY_LOADED_HERE
    os.environ.setdefault("NGSPICE_LIBRARY_PATH", "libngspice.so.0")
    preload_bindings()
    from PySpice.Spice.NgSpice.Shared import NgSpiceShared, ffi, ffi_string_utf8

    class _Quiet(NgSpiceShared):
        log: list[str] = []
        exited = False

        def _load_library(self, verbose):
            # PySpice 1.5's own, less the header parse (done once by preload_bindings)
            import locale

            locale.setlocale(locale.LC_NUMERIC, "C")
            self._ngspice_shared = ffi.dlopen(self.library_path)

        @staticmethod
        def _send_char(message_c, ngspice_id, user_data):
            self = ffi.from_handle(user_data)
            prefix, _, content = ffi_string_utf8(message_c).partition(" ")
            type(self).log.append(content)
            return 0

        @staticmethod
        def _exit(exit_status, immediate_unloading, quit_exit, ngspice_id, user_data):
            self = ffi.from_handle(user_data)
            type(self).exited = True
            return exit_status

    _LIBRARY_LOADED_HERE = True
    ng = _Quiet.new_instance()
    return ng, ffi


def _command(ng, text: str) -> int:
    return ng._ngspice_shared.ngSpice_Command(text.encode("ascii"))


def _load(ng, ffi, netlist: str) -> int:
    # the lines ngspice -b reads from the same text: compose() leaves "\n" the only break
    lines = [line for line in netlist.split("\n") if line.strip()] + [""]
    keep = [ffi.new("char[]", line.encode("utf8")) for line in lines] + [ffi.NULL]
    return ng._ngspice_shared.ngSpice_Circ(ffi.new("char *[]", keep))


def _plot_vectors(ng, ffi, plot_name: str) -> dict:
    import numpy as np

    from PySpice.Spice.NgSpice.Shared import ffi_string_utf8

    lib = ng._ngspice_shared
    names_c = lib.ngSpice_AllVecs(plot_name.encode("utf8"))
    vectors = {}
    i = 0
    while names_c[i] != ffi.NULL:
        name = ffi_string_utf8(names_c[i])
        i += 1
        info = lib.ngGet_Vec_Info(f"{plot_name}.{name}".encode("utf8"))
        if info == ffi.NULL:
            continue
        n = info.v_length
        if info.v_compdata == ffi.NULL:
            values = np.frombuffer(ffi.buffer(info.v_realdata, n * 8), dtype=np.float64).copy()
        else:
            pairs = np.frombuffer(ffi.buffer(info.v_compdata, n * 16), dtype=np.float64).reshape(n, 2)
            values = pairs[:, 0] + 1j * pairs[:, 1]
            if name.lower() == "frequency":
                values = values.real.copy()
        vectors[normalise_name(name)] = values
    return vectors


def _plots(ng) -> list[str]:
    from PySpice.Spice.NgSpice.Shared import ffi_string_utf8

    arr = ng._ngspice_shared.ngSpice_AllPlots()
    from PySpice.Spice.NgSpice.Shared import ffi

    names, i = [], 0
    while arr[i] != ffi.NULL:
        names.append(ffi_string_utf8(arr[i]))
        i += 1
    return names


def _write_raw(ng, plots: list[str], raw_path: str) -> None:
    """ngspice's own binary raw file of this run's plots (oldest first), as ``ngspice -b -r`` writes."""
    _command(ng, "set appendwrite")
    for plot in plots:
        _command(ng, f"setplot {plot}")
        _command(ng, f"write {raw_path}")
    _command(ng, "unset appendwrite")


def _simulate(ng, ffi, netlist: str, raw_path: str | None = None) -> tuple[str, object, str]:
    """One run in the worker: ('ok', plots, log) | ('error', message, log) | ('fatal', ...);
    with ``raw_path``, ngspice also writes the run's plots there (binary raw)."""
    cls = type(ng)
    cls.log.clear()
    rc = _load(ng, ffi, netlist)
    if cls.exited or any(m in line for line in cls.log for m in _FATAL_MARKERS):
        return "fatal", "ngspice hit a fatal error while loading the netlist", "\n".join(cls.log)
    load_log = "\n".join(cls.log)
    if rc != 0 or "circuit not parsed" in load_log.lower() or "error" in load_log.lower():
        _command(ng, "remcirc")
        return "error", "load", load_log
    before = set(_plots(ng))
    _command(ng, "run")
    log = "\n".join(cls.log)
    if cls.exited or any(m in log for m in _FATAL_MARKERS):
        return "fatal", "ngspice hit a fatal error while running", log
    new = [p for p in _plots(ng) if p not in before and p != "const"]
    if raw_path:
        _write_raw(ng, list(reversed(new)), raw_path)
    vectors = [_plot_vectors(ng, ffi, p) for p in reversed(new)]
    plots = [(plot_kind(_plot_type(ng, p), v), v) for p, v in zip(reversed(new), vectors)]
    _command(ng, "destroy all")
    _command(ng, "remcirc")
    return "ok", plots, log


def _plot_type(ng, plot_name: str) -> str:
    # Plot names are e.g. 'tran1', 'dc2', 'op1', 'ac1': the kind is the alphabetic prefix.
    return plot_name.rstrip("0123456789")


def _worker_main(conn, env: dict, parent_end=None) -> None:
    # Ctrl-C is the parent's to handle: it stops this worker (or leaves, closing the pipe)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_end is not None:  # forked: our copy of the parent's end would hide the parent's exit
        parent_end.close()
    os.environ.update(env)  # before the library loads: it reads SPICE_SCRIPTS at init
    ng, ffi = _make_ngspice()
    _command(ng, ONE_THREAD)
    try:
        _serve(conn, ng, ffi)
    except (EOFError, OSError):  # the parent left (broken pipe, reset): no one to tell, exit quietly
        pass


def _serve(conn, ng, ffi) -> None:
    conn.send(("ready", os.getpid(), "\n".join(type(ng).log)))
    while True:
        message = conn.recv()
        if message is None:
            return
        netlist, raw_path = message if isinstance(message, tuple) else (message, None)
        try:
            status, payload, log = _simulate(ng, ffi, netlist, raw_path)
        except Exception:  # report, then let the parent replace this worker
            conn.send(("fatal", traceback.format_exc(), "\n".join(type(ng).log)))
            return
        conn.send((status, payload, log))
        if status == "fatal":
            return


# ---------------------------------------------------------------- parent side

class _Worker:
    START_TIMEOUT_S = 60.0

    def __init__(self, ctx, env: dict):
        self.conn, child = ctx.Pipe()
        forked = ctx.get_start_method() == "fork"
        self.process = ctx.Process(target=_worker_main, args=(child, env, self.conn if forked else None),
                                   daemon=True)
        self.process.start()
        child.close()
        self.ready = False

    def wait_ready(self) -> None:
        """Wait until the library is loaded, so that run timeouts measure the run alone."""
        if self.ready:
            return
        try:
            ready = self.conn.poll(self.START_TIMEOUT_S) and self.conn.recv()
        except (EOFError, OSError):
            ready = None
        self.ready = bool(ready) and ready[0] == "ready"
        if not self.ready:
            code = self.process.exitcode
            self.kill()
            raise EngineCrash(
                f"the ngspice worker process did not start (exit code {code}); its own error output, "
                "if any, is above (a script that starts engines needs `if __name__ == '__main__':`); "
                "if libngspice is missing: "
                "apt-get install -y --no-install-recommends ngspice libngspice0 libngspice0-dev"
            )

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)
        self.conn.close()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.process.join(timeout=5)
        self.kill()


class SharedEngine:
    """In-process ngspice library, one per worker process; failures replace the worker.

    A ``SharedEngine`` owns one worker; use several engines (one per process in a
    pool) for parallel work. Each worker's ngspice runs one OpenMP thread.

    ``start_method``: ``"spawn"`` (default) or ``"fork"`` (only from a single-threaded
    process; falls back to spawn in a process that has loaded libngspice itself).
    """

    name = "shared"

    def __init__(self, start_method: str = "spawn") -> None:
        from circuits.errors import InputError

        if start_method not in START_METHODS:
            raise InputError(f"start_method {start_method!r}: allowed values are {', '.join(START_METHODS)}")
        if start_method == "fork" and (_LIBRARY_LOADED_HERE or "fork" not in mp.get_all_start_methods()):
            start_method = "spawn"
        self.start_method = start_method
        self._ctx = mp.get_context(start_method)
        full = ngspice_environment()
        self._env = {k: full[k] for k in ("SPICE_SCRIPTS", "OMP_NUM_THREADS", "LC_NUMERIC")}
        self._worker: _Worker | None = None
        self.replacements = 0

    def start(self) -> None:
        """Start the worker process now without waiting for it (the next run waits)."""
        if self._worker is None or not self._worker.process.is_alive():
            if self._worker is not None:
                self._worker.kill()
                self.replacements += 1
            self._worker = _Worker(self._ctx, self._env)

    def _ensure_worker(self) -> _Worker:
        self.start()
        try:
            self._worker.wait_ready()
        except EngineCrash:
            self._worker = None
            raise
        return self._worker

    def _replace(self) -> None:
        if self._worker is not None:
            self._worker.kill()
            self._worker = None
            self.replacements += 1

    def run(self, circuit: str, analyses: Sequence[Analysis], timeout_s: float = 120.0,
            workdir=None, raw_path: Path | None = None) -> SimulationResult:
        """Simulate; with ``raw_path`` ngspice also writes the run's binary raw file there."""
        timeout_s = check_timeout(timeout_s)
        if workdir is not None:
            raise ValueError("the shared engine runs in its worker's directory; use absolute paths")
        netlist = compose(circuit, analyses)
        worker = self._ensure_worker()
        start = time.perf_counter()
        if raw_path is not None:
            raw_path = Path(raw_path).resolve()
            raw_path.unlink(missing_ok=True)  # ngspice appends the plots
        try:
            worker.conn.send((netlist, str(raw_path)) if raw_path is not None else netlist)
            if not worker.conn.poll(timeout_s):
                self._replace()
                raise SimulationTimeout(f"ngspice ran past its {timeout_s:g} s limit and was killed")
            status, payload, log = worker.conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError, OSError) as exc:
            code = worker.process.exitcode
            self._replace()
            raise EngineCrash(f"the ngspice worker died (exit code {code}): {exc!r}; replaced it") from exc
        elapsed = time.perf_counter() - start
        if status == "fatal":
            self._replace()
            err = classify_failure(log, "simulation")
            raise EngineCrash(f"{payload}; worker replaced.\n{err}", log)
        if status == "error" or analysis_aborted(log):
            raise classify_failure(log)
        plots = [Plot(kind=k, vectors=v) for k, v in payload]
        if len(plots) < len(analyses):
            raise classify_failure(log)
        log_run(self.name, circuit, analyses, elapsed)
        return SimulationResult(plots=plots, log=log, engine=self.name, elapsed_s=elapsed)

    def close(self) -> None:
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # pragma: no cover - best effort at interpreter exit
        try:
            if self._worker is not None:
                self._worker.kill()
        except Exception:
            pass
