"""Handing tiles to threads: each thread walks its own run of tiles, then helps the
others from the far end of theirs.

Stage 5 runs as ``run_workers``: a serial, nogil worker kernel called on the calling
thread and on ``workers - 1`` helper threads at once, not as a ``prange``. The tiles are
split into one segment per worker. A worker takes the tiles of its own segment front to
back, one at a time; when they are gone it takes tiles of the other segments from their
back ends, so the two ends meet wherever the work balances (tiles differ in cost: a
textured plane receding to the horizon costs 10x more per pixel near it than at the
bottom of the image, and a static split left one thread idle for most of a frame). A
tile is claimed by an atomic count per segment (``fetch_add``: LLVM's ``atomicrmw add``):
the owner's and the helpers' claims together never exceed the segment's length, so no
tile is taken twice. A thread that is slowed down (by costly tiles, or by another process
on its core) simply takes fewer tiles, and at most one tile is in flight when it is
descheduled. Each thread's tiles stay consecutive: neighbouring tiles share pieces, which
stay in cache, and threads writing neighbouring tiles of the same rows fight over the
cache lines the hardware prefetcher pulls in across the boundary (handing out single
tiles from one shared counter made writing an empty 2048^2 shadow map 2x slower). Which
thread renders a tile does not change its pixels: every pixel has one owner.

Why threads and not ``prange``: Numba compiles a ``prange`` body into a gufunc and two
wrappers, and finalising each links in and compiles again everything the body calls: for
stage 5 that was ~11 of the 45 s a cold ``render --default`` took (the worker was also
compiled twice, for a signed and an unsigned loop index). The helper threads block on a
queue between frames instead of spinning as OpenMP's do. A worker called from Python gets
its arrays with reference counts, and every out-of-line call of stage 5 (bundles of ~60
arrays, per tile) would then pay an atomic increment and decrement per array; a worker
first takes them ``borrowed`` (reference counts cleared, as a ``prange`` body has them:
the caller keeps them alive), which made it as fast as the ``prange`` version.
"""
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from shading._jit import kernel

__all__ = ["fetch_add", "next_item", "borrowed", "run_workers", "STATE_STRIDE"]

#: int64 entries per segment in the scheduling state (``next_item``): its claim count,
#: its helpers' count and its owner's position, a cache line apart from the next segment's.
STATE_STRIDE = 8


@intrinsic
def fetch_add(typingctx, counter, index, value):
    """Atomically ``counter[index] += value``; returns the value before the addition.

    ``counter`` is a C-contiguous int64 array, ``index`` and ``value`` integers
    (sequentially consistent, like ``std::atomic::fetch_add``)."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and isinstance(index, types.Integer) and isinstance(value, types.Integer)):
        return None
    sig = types.int64(counter, index, value)

    def codegen(context, builder, signature, args):
        array_type, index_type, value_type = signature.args
        array = context.make_array(array_type)(context, builder, args[0])
        i = context.cast(builder, args[1], index_type, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, array_type, array, [i],
                                       wraparound=False)
        v = context.cast(builder, args[2], value_type, types.int64)
        return builder.atomic_rmw("add", ptr, v, "seq_cst")

    return sig, codegen


@kernel
def next_item(state, worker, seg, n_items, workers):
    """The next item (tile) for ``worker``, now taking from segment ``seg`` (start with
    ``seg = worker``).

    Parameters
    ----------
    state : (workers * STATE_STRIDE,) int64
        Zeroed before the workers start; shared by them.
    worker, seg, n_items, workers : int
        Items 0 .. n_items - 1 are split into ``workers`` segments of consecutive items.

    Returns
    -------
    item, seg : int
        The item (-1 when every item is taken) and the segment to ask next time.

    (Out of line: inlined into a ``prange`` body, ``seg = worker`` reads to Numba as an
    overwrite of the loop index.)
    """
    worker, seg = np.int64(worker), np.int64(seg)        # one type: a prange index is
    n_items, workers = np.int64(n_items), np.int64(workers)   # unsigned
    while True:
        lo = seg * n_items // workers
        hi = (seg + 1) * n_items // workers
        base = seg * STATE_STRIDE
        if fetch_add(state, base, 1) < hi - lo:
            if seg == worker:               # the owner walks forward (only it uses base + 2)
                f = state[base + 2]
                state[base + 2] = f + 1
                return lo + f, seg
            return hi - 1 - fetch_add(state, base + 1, 1), seg     # helpers walk back
        seg = seg + 1 if seg + 1 < workers else 0
        if seg == worker:
            return np.int64(-1), seg


@intrinsic
def borrowed(typingctx, value):
    """``value`` (an array, a tuple of arrays and scalars, or None) with its arrays'
    reference-count pointers (meminfo) cleared: out-of-line calls taking it then change
    no reference counts. Only for values the caller keeps alive for as long as the
    result is used (a worker's arguments), and never stored or returned."""
    if isinstance(value, types.NoneType):
        return value(value), lambda context, builder, signature, args: args[0]
    if isinstance(value, types.Array):
        def codegen_array(context, builder, signature, args):
            return _cleared(context, builder, signature.args[0], args[0])
        return value(value), codegen_array
    if not isinstance(value, types.BaseTuple):
        return None

    def codegen(context, builder, signature, args):
        out = args[0]
        for i, member in enumerate(signature.args[0].types):
            if isinstance(member, types.Array):
                item = _cleared(context, builder, member, builder.extract_value(out, i))
                out = builder.insert_value(out, item, i)
        return out

    return value(value), codegen


def _cleared(context, builder, array_type, value):
    array = context.make_array(array_type)(context, builder, value)
    array.meminfo = ir.Constant(array.meminfo.type, None)
    return array._getvalue()


class _Helpers:
    """The threads ``run_workers`` borrows: started on first use, more when more are asked
    for, started anew in a forked child (threads do not survive ``fork``)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._pool, self._size, self._pid = None, 0, None

    def pool(self, size):
        with self._lock:
            if self._pool is None or self._pid != os.getpid() or self._size < size:
                if self._pool is not None and self._pid == os.getpid():
                    self._pool.shutdown(wait=False)
                self._pool = ThreadPoolExecutor(size, thread_name_prefix="rasterizer")
                self._size, self._pid = size, os.getpid()
            return self._pool


_HELPERS = _Helpers()


def run_workers(worker, workers, *args):
    """Call ``worker(state, w, workers, *args)`` for w = 0 .. workers-1 at once (w = 0 on
    the calling thread, the others on helper threads) and return when all are done.

    ``worker`` is a nogil kernel taking items with ``next_item(state, w, seg, n,
    workers)``; ``state`` is a fresh (workers * STATE_STRIDE,) int64 array and ``w`` the
    row of per-thread scratch it may use. A helper that has not started when the caller's
    worker returns is not waited for: the caller's worker took its items (so several
    Python threads may render at once, each getting done what the busy helpers do not).
    A worker's exception is raised here.
    """
    state = np.zeros(workers * STATE_STRIDE, np.int64)
    if workers <= 1:
        worker(state, 0, 1, *args)
        return
    pool = _HELPERS.pool(workers - 1)
    helpers = [pool.submit(worker, state, w, workers, *args) for w in range(1, workers)]
    try:
        worker(state, 0, workers, *args)
    finally:
        for helper in helpers:
            if not helper.cancel():
                helper.result()
