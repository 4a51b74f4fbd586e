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
from shading._jit import inline_kernel, parallel_kernel

__all__ = ["bin_pieces", "count_bins", "fill_bins"]


@inline_kernel
def _tile_range(bbox, t):
    """Inclusive tile rows and columns (ty0, ty1, tx0, tx1) that piece t's box meets.
    TILE_SIZE is a compile-time constant, a power of two: shifts, not divisions (four
    integer divisions per piece were half of this stage's time)."""
    return (np.int64(bbox[t, 2]) // TILE_SIZE, np.int64(bbox[t, 3]) // TILE_SIZE,
            np.int64(bbox[t, 0]) // TILE_SIZE, np.int64(bbox[t, 1]) // TILE_SIZE)


@parallel_kernel
def count_bins(area, bbox, chunk_len, out_counts, tiles_x):
    """out_counts[c, tile] = number of pieces of chunk c whose bounding box meets tile.

    Parameters
    ----------
    area : (T,) int64
        0 marks a piece that draws nothing.
    bbox : (T, 4) int16
        Inclusive pixel bounds (col0, col1, row0, row1).
    chunk_len : int
    out_counts : (C, n_tiles) int64, zeroed
    tiles_x : int
    """
    n = area.shape[0]
    for c in numba.prange(out_counts.shape[0]):
        for t in range(c * chunk_len, min(n, (c + 1) * chunk_len)):
            if area[t] == 0:
                continue
            ty0, ty1, tx0, tx1 = _tile_range(bbox, t)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    out_counts[c, ty * tiles_x + tx] += 1


@parallel_kernel
def fill_bins(area, bbox, chunk_len, cursor, out_bins, tiles_x):
    """Scatter piece indices into the bins; ``cursor[c, tile]`` is chunk c's next slot in
    ``out_bins`` for that tile (advanced in place)."""
    n = area.shape[0]
    for c in numba.prange(cursor.shape[0]):
        for t in range(c * chunk_len, min(n, (c + 1) * chunk_len)):
            if area[t] == 0:
                continue
            ty0, ty1, tx0, tx1 = _tile_range(bbox, t)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    tile = ty * tiles_x + tx
                    out_bins[cursor[c, tile]] = t
                    cursor[c, tile] += 1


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
    count_bins(area, bbox, chunk_len, counts, tiles_x)
    per_tile_chunk = counts.T.ravel()                 # (tile, chunk) order
    starts = np.zeros(len(per_tile_chunk) + 1, np.int64)
    np.cumsum(per_tile_chunk, out=starts[1:])
    cursor = np.ascontiguousarray(starts[:-1].reshape(n_tiles, n_chunks).T)
    tile_start = starts[::n_chunks].copy()
    bins = (np.empty(int(starts[-1]), np.int32) if workspace is None
            else workspace.get("bins", (int(starts[-1]),), np.int32))
    fill_bins(area, bbox, chunk_len, cursor, bins, tiles_x)
    return tile_start, bins
