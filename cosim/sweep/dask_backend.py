"""Distributed backend: the sweep's tasks on an existing Dask cluster (optional extra ``dask``).

``dwcosim sweep SPEC --dask tcp://HOST:PORT``: the client (this process)
expands the spec, looks every point up in its cache, submits only the missing
ones with :func:`cosim.sweep.worker.evaluate_task` (plain-dict tasks; workers
need dwcosim and ngspice installed) and stores the results in its own cache,
so workers need no shared file system. Engines: ``batch`` by default on Dask,
because Dask's worker processes are daemonic and may not start the
shared-library engine's worker process (set ``distributed.worker.daemon:
false`` on the workers to use ``--engine shared``).
"""

from __future__ import annotations

import re
from typing import Iterator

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


def _distributed():
    try:
        import distributed
    except ImportError:
        raise SetupError("a Dask sweep needs dask.distributed: pip install 'dwcosim[dask]'") from None
    return distributed


class DaskBackend:
    def __init__(self, address: str, client=None):
        distributed = _distributed()
        self.address = address
        self._own = client is None
        if client is None:
            check_dask_address(address)
            try:
                client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
            except Exception as exc:  # OSError, TimeoutError and distributed's own: unreachable
                raise SetupError(f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S} s "
                                 f"({type(exc).__name__}: {exc}); is it running?") from None
        self.client = client
        self._futures: list = []
        workers = client.scheduler_info().get("workers", {})
        self.workers = sum(int(w.get("nthreads", 1)) for w in workers.values()) or 1

    def run(self, tasks: list[tuple[str, dict]]) -> Iterator[tuple[str, dict]]:
        distributed = _distributed()
        from cosim.sweep.worker import evaluate_task

        futures = {}
        for key, task in tasks:
            # pure=False: a failed or timed-out point is retried on a rerun, not memoised by Dask
            future = self.client.submit(evaluate_task, task, pure=False,
                                        retries=0)
            futures[future] = key
        self._futures = list(futures)
        for future in distributed.as_completed(list(futures), loop=self.client.loop):
            key = futures[future]
            try:
                record = future.result()
            except Exception as exc:  # the worker process died mid-task
                record = {"status": "crash", "error": f"Dask task failed: {exc!r}", "metrics": {},
                          "units": {}, "checks": {}, "wall_s": 0.0}
            yield key, record

    def cancel(self) -> None:
        if self._futures:
            try:
                self.client.cancel(self._futures)
            except Exception:
                pass

    def close(self) -> None:
        if self._own:
            self.client.close()
