"""The Dask worker plugin of ``rasterizer.batch`` (imported only when a cluster is used:
dask.distributed is an optional extra)."""

import os

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["WorkerSetup"]


class WorkerSetup(WorkerPlugin):
    """Once per worker process: Numba's thread count for this worker, then the batch's
    kernel variants compiled (or loaded from Numba's on-disk cache) by rendering each
    scene's one-triangle stand-in at 8x8, so no task pays for compilation."""

    name = "rasterizer-setup"

    def __init__(self, stand_ins, numba_threads=None, workers_per_host=None):
        self.stand_ins = stand_ins          # [(Scene, outputs, samples)]
        self.numba_threads = numba_threads
        self.workers_per_host = workers_per_host or {}      # as the client saw the cluster

    async def setup(self, worker):
        import asyncio

        import numba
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
        numba.set_num_threads(self.threads)
        for scene, outputs, samples in self.stand_ins:
            rasterizer.render(scene, 8, 8, outputs=outputs, samples=samples)

