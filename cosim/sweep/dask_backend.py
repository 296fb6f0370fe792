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

from typing import Iterator

# the address check and the connection are shared with the closed loop's shards (cosim.engines.remote)
from cosim.engines.remote import check_dask_address, connect, distributed_module, worker_threads

__all__ = ["DaskBackend", "check_dask_address"]


class DaskBackend:
    def __init__(self, address: str, client=None):
        distributed_module()
        self.address = address
        self._own = client is None
        self.client = connect(address) if client is None else client
        self._futures: list = []
        self.workers = worker_threads(self.client)

    def run(self, tasks: list[tuple[str, dict]]) -> Iterator[tuple[str, dict]]:
        distributed = distributed_module()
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
