"""rasterizer.scheduling: the counters threads take tiles from; workers run by address
with their arguments packed."""
import sys

import numba
import numpy as np
import pytest

from rasterizer.scheduling import (STATE_STRIDE, call_address, fetch_add, next_item,
                                   pack_args, pack_local, run_workers, unpack, unpack_field,
                                   worker_address)


@numba.njit(parallel=True)
def _take_all(n, out_taken, out_counter):
    """Workers (rows of out_taken) take 0 .. n-1 from the counter, marking what they took."""
    for worker in numba.prange(out_taken.shape[0]):
        i = fetch_add(out_counter, 0, 1)
        while i < n:
            out_taken[worker, i] += 1
            i = fetch_add(out_counter, 0, 1)


@numba.njit
def _add(counter, index, value):
    return fetch_add(counter, index, value)


def test_fetch_add_returns_the_old_value_and_adds():
    counter = np.array([5, 7], np.int64)
    assert _add(counter, 1, 3) == 7
    assert _add(counter, np.int32(1), -10) == 10
    assert counter.tolist() == [5, 0]


def test_every_item_is_taken_exactly_once_by_racing_threads():
    # a plain read-add-write hands items to two threads (checked: with
    # ``c = counter[0]; counter[0] = c + 1`` instead, every one of the 200k was taken
    # twice, the compiler kept each thread's counter in a register)
    n, workers = 200_000, max(2, numba.get_num_threads())
    taken, counter = np.zeros((workers, n), np.int64), np.zeros(1, np.int64)
    _take_all(n, taken, counter)
    assert counter[0] == n + workers            # each worker's last take is past the end
    assert (taken.sum(axis=0) == 1).all()


def test_fetch_add_refuses_other_types():
    with pytest.raises(numba.TypingError):
        _add(np.zeros(2, np.float64), 0, 1)


@numba.njit(parallel=True)
def _take_segments(n, workers, out_order, out_taken):
    """``workers`` workers take items 0 .. n-1 through ``next_item``; out_taken[w, i]
    counts worker w's takes of item i, out_order[w, i] is when (its k-th take)."""
    state = np.zeros(workers * STATE_STRIDE, np.int64)
    for worker in numba.prange(workers):
        k = 0
        item, seg = next_item(state, worker, worker, n, workers)
        while item >= 0:
            out_taken[worker, item] += 1
            out_order[worker, item] = k
            k += 1
            item, seg = next_item(state, worker, seg, n, workers)


@pytest.mark.parametrize("n, workers", [(200_000, 2), (100_003, 5), (3, 4), (1, 1)])
def test_segments_are_taken_exactly_once_and_owners_walk_forward(n, workers):
    # also with more workers than threads (several prange iterations on one thread)
    # and more workers than items
    order = np.full((workers, n), -1, np.int64)
    taken = np.zeros((workers, n), np.int64)
    _take_segments(n, workers, order, taken)
    assert (taken.sum(axis=0) == 1).all()
    for w in range(workers):
        lo, hi = w * n // workers, (w + 1) * n // workers
        own = np.flatnonzero(taken[w, lo:hi]) + lo
        # the owner took a prefix of its segment, in order; helpers took the rest
        assert (own == np.arange(lo, lo + len(own))).all()
        assert (np.diff(order[w, own]) > 0).all()
        helped = np.flatnonzero(taken[:, lo:hi].sum(axis=0) - taken[w, lo:hi]) + lo
        assert (helped == np.arange(lo + len(own), hi)).all()


@numba.njit(nogil=True)
def _marking_worker(state, worker, workers, tid, packed):
    """A worker of the shape ``worker_address`` compiles: marks the items it takes."""
    n, marks, bundle = unpack(unpack(packed)[0])
    weights, scale = bundle
    item, seg = next_item(state, worker, worker, n, workers)
    while item >= 0:
        marks[worker, item] += weights[item] * scale
        item, seg = next_item(state, worker, seg, n, workers)


@pytest.mark.parametrize("workers", [1, 2, 5])
def test_workers_run_by_address_take_every_item_once(workers):
    n = 100_000
    marks, weights = np.zeros((workers, n)), np.arange(n, dtype=np.float64)
    args = (n, marks, (weights, 2.0))
    address = worker_address(_marking_worker, (args,))
    assert worker_address(_marking_worker, ((n + 1, marks, (weights, 3.0)),)) == address
    for _ in range(3):
        marks[:] = 0.0
        run_workers(_marking_worker, (args,), workers)
        assert (marks.sum(axis=0) == 2.0 * weights).all()
        assert (np.count_nonzero(marks, axis=0)[1:] == 1).all()


def test_other_argument_types_get_their_own_compiled_worker():
    n, marks = 10, np.zeros((1, 10))
    as_float = worker_address(_marking_worker, ((n, marks, (np.ones(10), 1.0)),))
    as_int = worker_address(_marking_worker, ((n, marks, (np.ones(10, np.int64), 1.0)),))
    assert as_float != as_int
    run_workers(_marking_worker, ((n, marks, (np.arange(10, dtype=np.int64), 1.0)),), 1)
    assert marks[0].tolist() == list(range(10))


@numba.njit(nogil=True)
def _echo_worker(state, worker, workers, tid, packed):
    """Copies what it unpacked into ``out`` (worker 0)."""
    (a, flags), (small, out) = unpack(unpack(packed)[0]), unpack(unpack(packed)[1])
    if worker == 0:
        out[0], out[1], out[2] = a[1, 1], a.shape[1], a.strides[1]
        out[3], out[4], out[5], out[6] = flags[0], flags[1], flags[2], flags[3]
        out[7] = small[2]


def test_packed_arguments_arrive_as_they_were_and_are_not_owned_by_the_block():
    a = np.arange(6.0).reshape(2, 3)[:, ::2]            # strided: shape, strides kept
    small, out = np.arange(3, dtype=np.int16), np.zeros(8)
    args = (a, (True, False, np.int32(-7), 2.5), small, out)
    refs = [sys.getrefcount(x) for x in (a, small, out)]
    block, address = pack_args(args)
    assert block.dtype == np.int64 and block.ndim == 1
    assert address == block.__array_interface__["data"][0]
    run_workers(_echo_worker, ((a, args[1]), (small, out)), 2)     # two groups
    assert out.tolist() == [5.0, 2.0, 16.0, 1.0, 0.0, -7.0, 2.5, 2.0]
    del block
    assert [sys.getrefcount(x) for x in (a, small, out)] == refs


@numba.njit(nogil=True)
def _add_unpacked(packed, scale):
    """out[0] += a[1, 1] * scale, from the packed (a, out)."""
    a, out = unpack(packed)
    out[0] += a[1, 1] * scale


@numba.njit(nogil=True)
def _pack_and_call(a, out):
    packed = pack_local((a, out))           # once, then used by several calls
    for scale in range(1, 4):
        _add_unpacked(packed, scale)


def test_a_tuple_packed_on_the_stack_reaches_the_kernels_called_with_it():
    a = np.arange(6.0).reshape(2, 3)[:, ::2]            # strided: shape, strides kept
    out = np.zeros(1)
    refs = [sys.getrefcount(x) for x in (a, out)]
    _pack_and_call(a, out)
    assert out[0] == 5.0 * (1 + 2 + 3)
    assert [sys.getrefcount(x) for x in (a, out)] == refs       # not owned, not freed


@numba.njit(nogil=True)
def _fields_of(a, k, nested, out):
    packed = pack_local((a, k, nested))
    first, second, third = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    out[0] = first[1, 1]
    out[1] = second
    out[2] = third[0][2] + third[1]


def test_unpack_field_loads_one_field_of_the_packed_tuple():
    a = np.arange(6.0).reshape(2, 3)[:, ::2]            # strided: shape, strides kept
    b = np.array([7.0, 8.0, 9.0])
    out = np.zeros(3)
    refs = [sys.getrefcount(x) for x in (a, b, out)]
    _fields_of(a, np.int64(11), (b, 0.5), out)
    assert out.tolist() == [5.0, 11.0, 9.5]
    assert [sys.getrefcount(x) for x in (a, b, out)] == refs


def test_call_address_refuses_other_types():
    with pytest.raises(numba.TypingError):
        numba.njit(lambda a: call_address(a, 1.0))(0)


def test_running_workers_leaves_the_callers_parallel_chunk_size_as_it_was():
    # numba.parallel_chunksize is one shared object: used inside a caller's own `with`,
    # it restored the inner value, and every later prange ran single iterations
    marks = np.zeros((2, 10))
    args = (10, marks, (np.ones(10), 1.0))
    numba.set_parallel_chunksize(0)
    run_workers(_marking_worker, (args,), 2)
    assert numba.get_parallel_chunksize() == 0
    with numba.parallel_chunksize(5):
        run_workers(_marking_worker, (args,), 2)
        assert numba.get_parallel_chunksize() == 5
    assert numba.get_parallel_chunksize() == 0
    assert marks.sum() == 20.0
