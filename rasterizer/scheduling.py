"""Handing work to threads: each thread walks its own run of tiles (or chunks of vertices
or faces, in stages 1-4), then helps the others from the far end of theirs.

Numba's OpenMP layer runs a ``prange`` as a static ``#pragma omp parallel for``: with two
threads, the first gets the first half of the iterations and the second the rest, whatever
``numba.parallel_chunksize`` says. Tiles differ in cost (a textured plane receding to the
horizon costs 10x more per pixel near it than at the bottom of the image), so a static
split left one thread idle for most of a frame. Instead, ``prange`` runs one worker per
thread, and the tiles are split into one segment per worker. A worker takes the tiles of
its own segment front to back, one at a time; when they are gone it takes tiles of the
other segments from their back ends, so the two ends meet wherever the work balances. A
tile is claimed by an atomic count per segment (``fetch_add``: LLVM's ``atomicrmw add``):
the owner's and the helpers' claims together never exceed the segment's length, so no
tile is taken twice. A thread that is slowed down (by costly tiles, or by another process
on its core) simply takes fewer tiles, and at most one tile is in flight when it is
descheduled. Each thread's tiles stay consecutive: neighbouring tiles share pieces, which
stay in cache, and threads writing neighbouring tiles of the same rows fight over the
cache lines the hardware prefetcher pulls in across the boundary (handing out single
tiles from one shared counter made writing an empty 2048^2 shadow map 2x slower;
chunks of 1/16 of a thread's share were coarse enough for that, but left a busy machine
waiting for the chunk a descheduled thread held). Which thread renders a tile does not
change its pixels: every pixel has one owner. Stages 1-4 run their chunks the same way
(every output element has one writer), not as ``prange`` kernels of their own: each of
those compiled its loop into a gufunc and wrappers, 3.5 s of a cold start in all.
"""
import numba
from llvmlite import ir
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from shading._calls import by_argument_types, call_address, kernel_address
from shading._jit import entry_kernel, inline_kernel, kernel, parallel_kernel

__all__ = ["fetch_add", "next_item", "item_count", "item_bounds", "run_end", "call_address",
           "worker_address", "run_workers", "pack_local", "unpack_field", "pack_args", "unpack",
           "STATE_STRIDE"]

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


@inline_kernel
def run_end(keys, start, stop):
    """The end (exclusive, at most ``stop``) of the run of items equal to ``keys[start]``
    that starts at ``start``: a worker's chunk of items taken one object at a time."""
    key = keys[start]
    end = start + 1
    while end < stop and keys[end] == key:
        end += 1
    return end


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


@kernel
def item_count(n, size):
    """Work items of ``size`` elements (the last may be shorter) covering ``n``."""
    return (n + size - 1) // size


@kernel
def item_bounds(item, n, size):
    """The first and one past the last element of work item ``item`` (``item_count``),
    unsigned: indices in a worker's loops have no wraparound check."""
    return np.uint64(item * size), np.uint64(min(n, (item + 1) * size))


# Why workers are called by address (``shading._calls``), from one launcher: a prange body
# is compiled three times over (its gufunc and two wrappers), with everything it calls
# linked in, and its arguments become the gufunc's: a launcher taking stage 5's bundles
# cost ~2 s to compile, for each variant. So the arguments are packed into blocks of
# memory, group by group (``pack_args``, a small kernel per group's types), and a single
# prange kernel (``_launch``: compiled once, for every worker and variant) calls the
# worker with a pointer to the blocks' addresses; the worker unpacks them (``unpack``).

def _without_owners(context, builder, ty, value):
    """``value`` of Numba type ``ty`` with every array's meminfo and parent pointer
    nulled (as in a prange body: reference counting of them is then a no-op)."""
    if isinstance(ty, types.Array):
        array = context.make_array(ty)(context, builder, value)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        array.parent = cgutils.get_null_value(array.parent.type)
        return array._getvalue()
    if isinstance(ty, types.BaseTuple):
        for i, member in enumerate(ty.types):
            part = _without_owners(context, builder, member, builder.extract_value(value, i))
            value = builder.insert_value(value, part, i)
    return value


@intrinsic
def _packed_words(typingctx, args):
    """int64 words that hold the tuple ``args`` (its in-memory form)."""
    if not isinstance(args, types.BaseTuple):
        return None

    def codegen(context, builder, signature, llargs):
        data_type = context.data_model_manager[signature.args[0]].get_data_type()
        return context.get_constant(types.int64, (context.get_abi_sizeof(data_type) + 7) // 8)

    return types.int64(args), codegen


@intrinsic
def _store_args(typingctx, out, args):
    """Store the tuple ``args`` (arrays without owners) at the start of ``out``."""
    if not (isinstance(out, types.Array) and out.dtype == types.int64
            and isinstance(args, types.BaseTuple)):
        return None

    def codegen(context, builder, signature, llargs):
        out_type, args_type = signature.args
        out_array = context.make_array(out_type)(context, builder, llargs[0])
        model = context.data_model_manager[args_type]
        data = model.as_data(builder, _without_owners(context, builder, args_type, llargs[1]))
        builder.store(data, builder.bitcast(out_array.data, data.type.as_pointer()))
        return context.get_dummy_value()

    return types.none(out, args), codegen


@intrinsic
def unpack(typingctx, packed):
    """The tuple at ``packed`` (a worker's last argument, ``types.CPointer(T)``)."""
    if not isinstance(packed, types.CPointer):
        return None

    def codegen(context, builder, signature, llargs):
        model = context.data_model_manager[signature.return_type]
        pointer = builder.bitcast(llargs[0], model.get_data_type().as_pointer())
        return model.from_data(builder, builder.load(pointer))

    return packed.dtype(packed), codegen


@intrinsic
def unpack_field(typingctx, packed, index):
    """Field ``index`` (a literal int) of the tuple at ``packed``, loaded alone: a kernel
    that needs a few of the bundles does not bind (and reference-count, one call per
    array) all of them."""
    if not (isinstance(packed, types.CPointer) and isinstance(packed.dtype, types.BaseTuple)
            and isinstance(index, types.IntegerLiteral)):
        return None
    i = index.literal_value
    field = packed.dtype.types[i]

    def codegen(context, builder, signature, llargs):
        model = context.data_model_manager[signature.args[0].dtype]
        pointer = builder.bitcast(llargs[0], model.get_data_type().as_pointer())
        zero = ir.Constant(ir.IntType(32), 0)
        at = builder.gep(pointer, [zero, ir.Constant(ir.IntType(32), i)])
        return context.data_model_manager[field].from_data(builder, builder.load(at))

    return field(packed, index), codegen


@intrinsic
def pack_local(typingctx, args):
    """A pointer to the tuple ``args`` (arrays without owners) in the calling kernel's
    stack frame, for ``unpack`` in a kernel it calls: valid until the caller returns, and
    one slot per call site (a later call there overwrites it). A kernel called by name
    gets every field of every array of its arguments as an argument of its own (~400
    for the shade pass's bundles): per call, the caller writes them all out again."""
    if not isinstance(args, types.BaseTuple):
        return None
    result = types.CPointer(args)

    def codegen(context, builder, signature, llargs):
        args_type = signature.args[0]
        model = context.data_model_manager[args_type]
        data = model.as_data(builder, _without_owners(context, builder, args_type, llargs[0]))
        slot = cgutils.alloca_once(builder, data.type)
        builder.store(data, slot)
        return builder.bitcast(slot, context.get_value_type(result))

    return result(args), codegen


@intrinsic
def _pointer_to(typingctx, block):
    """The address of ``block``'s data, as a pointer (what a worker's last argument is)."""
    if not isinstance(block, types.Array):
        return None

    def codegen(context, builder, signature, llargs):
        array = context.make_array(signature.args[0])(context, builder, llargs[0])
        return builder.bitcast(array.data, cgutils.voidptr_t)

    return types.voidptr(block), codegen


@intrinsic
def _address_of(typingctx, block):
    """The address of ``block``'s data, as an int64 (for Python)."""
    if not isinstance(block, types.Array):
        return None

    def codegen(context, builder, signature, llargs):
        array = context.make_array(signature.args[0])(context, builder, llargs[0])
        return builder.ptrtoint(array.data, ir.IntType(64))

    return types.int64(block), codegen


@entry_kernel
def pack_args(args):
    """The tuple ``args`` in one int64 block, and the block's address, for
    ``run_workers``: its arrays' data stay where they are (the caller keeps them alive
    while the workers run)."""
    block = np.empty(_packed_words(args), np.int64)
    _store_args(block, args)
    return block, _address_of(block)


@parallel_kernel
def _launch(address, workers, block):
    """``workers`` calls of the worker at ``address`` (one per thread: ``run_workers``),
    each with a pointer to ``block``."""
    state = np.zeros(workers * STATE_STRIDE, np.int64)
    for worker in numba.prange(workers):
        call_address(address, (state, np.int64(worker), np.int64(workers),
                               np.int64(numba.get_thread_id()), _pointer_to(block)))


def worker_address(worker, groups, hook=None):
    """The address of ``worker(state, worker_index, workers, thread_id, packed)``
    compiled for ``groups`` (a tuple of argument tuples): ``state`` is an int64 array,
    the three indices int64, and ``unpack(packed)`` gives one pointer per group, which
    ``unpack`` turns into that group's tuple. (``hook``: ``shading._calls.kernel_address``.)"""
    return by_argument_types(worker, groups, lambda: kernel_address(
        worker, (types.int64[::1], types.int64, types.int64, types.int64, types.CPointer(
            types.BaseTuple.from_types([types.CPointer(numba.typeof(g)) for g in groups]))),
        hook))


def run_workers(worker, groups, workers, address=None):
    """Run ``worker`` (see ``worker_address``; or the one at ``address``) on ``workers``
    threads with ``groups`` (a tuple of argument tuples), and wait for them. Every worker
    takes items with ``next_item`` from the same zeroed ``state``.

    Each group is packed by a ``pack_args`` compiled for its types (its Python wrapper
    unboxes every array: 0.5 s to compile for stage 5's bundles), so a group whose types
    recur with other workers or variants shares that compiled packing."""
    if address is None:
        address = worker_address(worker, groups)
    blocks = [pack_args(group) for group in groups]
    # the tuple of pointers the worker unpacks first: the blocks' addresses
    block = np.array([at for _, at in blocks], np.int64)
    # One worker per thread: at the default chunk size (0: the range split evenly, one
    # iteration per thread) or at 1; a caller's larger one is set to 1 for the launch.
    # (Not ``with numba.parallel_chunksize(1)``: that is one shared object keeping one
    # saved value, so nested uses, ours inside a caller's, restore the inner value: the
    # chunk size stayed 1 after every frame, and every other prange loop of the process
    # then handed out single iterations, 10x slower. Each of Numba's thread-setting calls
    # costs a few microseconds, several per frame: only the one query, unless needed.)
    saved = numba.get_parallel_chunksize()
    if saved <= 1:
        _launch(address, workers, block)
        return
    numba.set_parallel_chunksize(1)
    try:
        _launch(address, workers, block)
    finally:
        numba.set_parallel_chunksize(saved)
