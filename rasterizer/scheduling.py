"""Handing tiles to threads: a shared counter each thread takes the next chunk from.

Numba's OpenMP layer runs a ``prange`` as a static ``#pragma omp parallel for``: with two
threads, the first gets the first half of the iterations and the second the rest, whatever
``numba.parallel_chunksize`` says. Tiles differ in cost (a textured plane receding to the
horizon costs 10x more per pixel near it than at the bottom of the image), so a static
split left one thread idle for most of a frame. Instead, ``prange`` runs one worker per
thread and each worker takes chunks from an atomic counter until none are left
(``fetch_add``: LLVM's ``atomicrmw add``), so a thread that is slowed down (by costly
tiles, or by another process on its core) simply takes fewer chunks. Which thread renders
a tile does not change its pixels: every pixel has one owner.
"""
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["fetch_add", "CHUNKS_PER_THREAD"]

#: Stage 5's work items per thread (runs of consecutive tiles; neighbours share pieces).
#: Finer chunks balance a busy machine a little better (256 per thread: busy/quiet 1.42
#: instead of 1.62 on the teapot) but make the quiet frame slower by about as much.
CHUNKS_PER_THREAD = 16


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
