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

from circuits.errors import InputError


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError("--dask needs dask.distributed: pip install 'dwcosim[dask]'") from None
    return distributed


class DaskBackend:
    def __init__(self, address: str, client=None):
        distributed = _distributed()
        self.address = address
        self._own = client is None
        if client is None:
            try:
                client = distributed.Client(address, timeout=30, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--dask {address}: cannot connect to the scheduler ({exc})") from None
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
