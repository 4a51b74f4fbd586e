"""Stage 4, binning: sort screen triangles into the screen tiles their bounding boxes touch.

No atomics: the pieces are split into consecutive chunks; each chunk counts its pieces per
tile, an exclusive prefix sum over (tile, chunk) gives every chunk its own write cursor in
every tile's list, and each chunk then scatters its pieces. A tile's list therefore holds
piece indices in submission order, whatever the number of threads (deterministic depth
ties). Bins hold indices only; the per-piece data stays where setup wrote it.
"""

import numba
import numpy as np

from rasterizer.limits import TILE_SIZE
from rasterizer.scheduling import item_bounds, next_item, run_workers, unpack
from shading._jit import inline_kernel, kernel

__all__ = ["bin_pieces"]

_NO_BINS = np.empty(0, np.int32)      # (the counting pass writes no bins)


@inline_kernel
def _tile_range(bbox, t):
    """Inclusive tile rows and columns (ty0, ty1, tx0, tx1) that piece t's box meets.
    TILE_SIZE is a compile-time constant, a power of two: shifts, not divisions (four
    integer divisions per piece were half of this stage's time)."""
    return (np.int64(bbox[t, 2]) // TILE_SIZE, np.int64(bbox[t, 3]) // TILE_SIZE,
            np.int64(bbox[t, 0]) // TILE_SIZE, np.int64(bbox[t, 1]) // TILE_SIZE)


@kernel
def _bin_worker(state, worker, workers, tid, packed):
    """One thread's chunks of a binning pass (``rasterizer.scheduling.next_item``).

    Arguments (unpacked): area (T,) int64, 0 for a piece that draws nothing; bbox (T, 4)
    int16, inclusive pixel bounds (col0, col1, row0, row1); chunk_len; table (C,
    n_tiles) int64; out_bins (N,) int32; tiles_x; fill. With ``fill`` 0, count chunk
    c's pieces per tile into ``table[c, tile]`` (zeroed); with 1, scatter their indices
    into ``out_bins`` at ``table[c, tile]``, chunk c's cursor in that tile's list
    (advanced in place). One worker for both passes: one compile."""
    area, bbox, chunk_len, table, out_bins, tiles_x, fill = unpack(unpack(packed)[0])
    n = area.shape[0]
    c, seg = next_item(state, worker, worker, table.shape[0], workers)
    while c >= 0:
        counts = table[np.uint64(c)]    # (unsigned indices: no wraparound checks)
        lo, hi = item_bounds(c, n, chunk_len)
        for t in range(lo, hi):
            if area[t] == 0:
                continue
            ty0, ty1, tx0, tx1 = _tile_range(bbox, t)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    tile = np.uint64(ty * tiles_x + tx)
                    if fill:
                        out_bins[np.uint64(counts[tile])] = t
                    counts[tile] += 1
        c, seg = next_item(state, worker, seg, table.shape[0], workers)


def bin_pieces(area, bbox, tiles_x, tiles_y, workspace=None):
    """Bin pieces into tiles of ``rasterizer.limits.TILE_SIZE`` pixels (``workspace``:
    optional ``pipeline.Workspace`` for scratch).

    Returns
    -------
    tile_start : (n_tiles + 1,) int64
        Tile k's pieces are ``bins[tile_start[k]:tile_start[k + 1]]``.
    bins : (N,) int32
        Piece indices, in submission order within each tile.
    """
    n_tiles = tiles_x * tiles_y
    n = len(area)
    # a few chunks per thread (of at least 512 pieces: the teddy's 3192 were one chunk,
    # both passes on one thread while the others waited), at most 64
    n_chunks = max(1, min(64, 4 * numba.get_num_threads(), n // 512))
    chunk_len = -(-n // n_chunks) if n else 1
    counts = (np.zeros((n_chunks, n_tiles), np.int64) if workspace is None
              else workspace.get("bin_counts", (n_chunks, n_tiles), np.int64))
    counts[...] = 0
    threads = numba.get_num_threads()
    run_workers(_bin_worker, ((area, bbox, np.int64(chunk_len), counts, _NO_BINS,
                               np.int64(tiles_x), False),), threads)
    per_tile_chunk = counts.T.ravel()                 # (tile, chunk) order
    starts = np.zeros(len(per_tile_chunk) + 1, np.int64)
    np.cumsum(per_tile_chunk, out=starts[1:])
    cursor = np.ascontiguousarray(starts[:-1].reshape(n_tiles, n_chunks).T)
    tile_start = starts[::n_chunks].copy()
    bins = (np.empty(int(starts[-1]), np.int32) if workspace is None
            else workspace.get("bins", (int(starts[-1]),), np.int32))
    run_workers(_bin_worker, ((area, bbox, np.int64(chunk_len), cursor, bins,
                               np.int64(tiles_x), True),), threads)
    return tile_start, bins
