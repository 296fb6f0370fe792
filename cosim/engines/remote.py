"""Simulations on an existing Dask cluster (optional extra ``dask``): the scheduler address
checked before any connection, the connection, and an engine that runs each circuit on a
worker.

Workers need dwcosim and ngspice installed, not a shared file system: the circuit travels
as text, and the client's path of the PTM model card is replaced by the worker's own.
Engines on the workers: ``batch`` by default, because Dask's worker processes are daemonic
and may not start the shared-library engine's worker process (set
``distributed.worker.daemon: false`` on the workers to use ``shared``).
"""

from __future__ import annotations

import re
from typing import Sequence

from circuits.errors import InputError, SetupError

#: Schemes of a scheduler this client can reach over the network (inproc:// is in-process only).
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_ADDRESS = re.compile(r"(?P<scheme>[a-z]+)://(?P<host>[A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:]+\]):(?P<port>\d{1,5})\Z")
#: Seconds to wait for the scheduler before giving up.
CONNECT_TIMEOUT_S = 20


def check_dask_address(address: str) -> str:
    """``SCHEME://HOST:PORT`` with a network scheme and a port in 1..65535, before any connection."""
    m = _ADDRESS.match(address) if isinstance(address, str) else None
    if not m or m["scheme"] not in DASK_SCHEMES or not 1 <= int(m["port"]) <= 65535:
        raise InputError(f"{address!r}: expected SCHEME://HOST:PORT with SCHEME one of {', '.join(DASK_SCHEMES)} "
                         "and PORT in 1..65535, e.g. tcp://10.0.0.5:8786", "dask")
    return address


def distributed_module():
    """``dask.distributed``, or a setup error that says how to install it."""
    try:
        import distributed
    except ImportError:
        raise SetupError("Dask needs dask.distributed: pip install 'dwcosim[dask]'") from None
    return distributed


def connect(address: str):
    """A client of the scheduler at ``address`` (checked first), or a setup error naming it."""
    distributed = distributed_module()
    check_dask_address(address)
    try:
        return distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except Exception as exc:  # OSError, TimeoutError and distributed's own: unreachable
        raise SetupError(f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S} s "
                         f"({type(exc).__name__}: {exc}); is it running?") from None


def worker_threads(client) -> int:
    """The cluster's worker threads (at least 1)."""
    workers = client.scheduler_info().get("workers", {})
    return sum(int(w.get("nthreads", 1)) for w in workers.values()) or 1


def run_on_worker(circuit: str, analyses: Sequence, timeout_s: float, engine: str, client_model: str):
    """On a Dask worker: ``circuit`` with the worker's model card in place of the client's,
    simulated by this worker thread's engine ``engine``."""
    from circuits.render import model_include
    from cosim.engines.threads import thread_engine

    circuit = circuit.replace(client_model, model_include())
    return thread_engine(engine).run(circuit, analyses, timeout_s=timeout_s)


class DaskEngine:
    """An engine whose ``run`` simulates on a Dask worker and waits for the result; several
    client threads can run at once (one worker thread each). ``engine``: the workers' engine."""

    def __init__(self, address: str | None = None, client=None, engine: str = "batch"):
        from cosim.engines import ENGINES

        if engine not in ENGINES:
            raise InputError(f"{engine!r}: allowed values are {', '.join(ENGINES)}", "engine")
        self._own = client is None
        self.client = connect(address or "") if client is None else client
        self.address = address or getattr(self.client.scheduler, "address", "")
        self.engine = engine
        self.name = engine
        self.workers = worker_threads(self.client)

    def run(self, circuit: str, analyses: Sequence, timeout_s: float = 120.0, **kwargs):
        from circuits.render import model_include

        if kwargs.get("raw_path") is not None or kwargs.get("workdir") is not None:
            raise InputError("raw files and working folders stay on the Dask workers: not available with --dask",
                             "keep_raw")
        # pure=False: a failed run is run again when asked again, not memoised by Dask
        future = self.client.submit(run_on_worker, circuit, list(analyses), timeout_s, self.engine,
                                    model_include(), pure=False, retries=0)
        return future.result()

    def close(self) -> None:
        if self._own:
            self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
