"""The Dask worker plugin of ``rasterizer.batch`` (imported only when a cluster is used:
dask.distributed is an optional extra)."""

import contextlib
import logging
import os

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["WorkerSetup", "without_disconnect_errors"]

#: The loggers a worker reports a lost scheduler connection on.
_DISCONNECT_LOGGERS = ("distributed.worker", "distributed.core", "distributed.comm",
                       "distributed.batched", "distributed.utils_comm")


def without_disconnect_errors(record):
    """A ``logging`` filter: False for a record whose exception says the connection to the
    scheduler is gone (``CommClosedError``, tornado's ``StreamClosedError``, or an
    ``OSError``, or one of these as its cause), which a worker of the CLI's own cluster
    logs with a traceback when the CLI is interrupted and tears the cluster down while it
    sends a heartbeat."""
    from distributed.comm.core import CommClosedError
    from tornado.iostream import StreamClosedError
    exc = record.exc_info[1] if record.exc_info else None
    while exc is not None:
        if isinstance(exc, (CommClosedError, StreamClosedError, OSError)):
            return False
        exc = exc.__cause__ or exc.__context__
    return True


class WorkerSetup(WorkerPlugin):
    """Once per worker process: Numba's thread count for this worker, then the batch's
    kernel variants compiled (or loaded from Numba's on-disk cache) by rendering each
    scene's one-triangle stand-in at 8x8, so no task pays for compilation."""

    name = "rasterizer-setup"

    def __init__(self, stand_ins, numba_threads=None, workers_per_host=None,
                 own_cluster=False):
        self.stand_ins = stand_ins          # [(Scene, outputs, samples)]
        self.numba_threads = numba_threads
        self.workers_per_host = workers_per_host or {}      # as the client saw the cluster
        self.own_cluster = own_cluster      # the CLI's LocalCluster: its logs are ours

    async def setup(self, worker):
        import asyncio

        import numba
        if self.own_cluster:
            for name in _DISCONNECT_LOGGERS:
                logging.getLogger(name).addFilter(without_disconnect_errors)
        threads = self.numba_threads
        if threads is None:                 # a user's cluster: share this host's cores
            workers = self.workers_per_host.get(worker.address.rsplit(":", 1)[0], 1)
            threads = max(1, (os.cpu_count() or 1) // workers)
        #: Numba's thread count is per calling thread: each task applies it
        #: (``rasterizer.batch.render_task``).
        self.threads = max(1, min(threads, numba.config.NUMBA_NUM_THREADS))
        # Off the worker's event loop: compiling must not stall its heartbeats.
        await asyncio.to_thread(self._warm)

    def _warm(self):
        import numba

        import rasterizer
        from rasterizer import compile_ahead
        numba.set_num_threads(self.threads)
        # A worker with fewer threads than the host's cores shares it with other workers,
        # compiling at the same time: no compile helper process besides (compile_ahead).
        shared = self.threads < (os.cpu_count() or 1)
        with compile_ahead.serial() if shared else contextlib.nullcontext():
            for scene, outputs, samples in self.stand_ins:
                rasterizer.render(scene, 8, 8, outputs=outputs, samples=samples)

