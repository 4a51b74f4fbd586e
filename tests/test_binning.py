"""Stage 4: every tile's bin lists exactly the pieces whose boxes meet it, in submission
order, however the pieces are split into chunks."""

import numba
import numpy as np
import pytest

from rasterizer.binning import bin_pieces
from rasterizer.limits import TILE_SIZE


def _expected(area, bbox, tiles_x, tiles_y):
    bins = [[] for _ in range(tiles_x * tiles_y)]
    for t, (col0, col1, row0, row1) in enumerate(bbox.tolist()):
        if area[t] == 0:
            continue
        for ty in range(row0 // TILE_SIZE, row1 // TILE_SIZE + 1):
            for tx in range(col0 // TILE_SIZE, col1 // TILE_SIZE + 1):
                bins[ty * tiles_x + tx].append(t)
    return bins


@pytest.mark.parametrize("n", [0, 1, 700, 5000, 40000])
def test_bins_hold_each_tiles_pieces_in_submission_order(n):
    # 700 pieces are one chunk, 5000 several (a few per thread), 40000 the most
    rng = np.random.default_rng(n)
    tiles_x, tiles_y = 5, 3
    col0 = rng.integers(0, tiles_x * TILE_SIZE, n)
    row0 = rng.integers(0, tiles_y * TILE_SIZE, n)
    col1 = np.minimum(col0 + rng.integers(0, 2 * TILE_SIZE, n), tiles_x * TILE_SIZE - 1)
    row1 = np.minimum(row0 + rng.integers(0, TILE_SIZE, n), tiles_y * TILE_SIZE - 1)
    bbox = np.column_stack([col0, col1, row0, row1]).astype(np.int16)
    area = rng.integers(0, 3, n).astype(np.int64)            # a third draw nothing
    expected = _expected(area, bbox, tiles_x, tiles_y)
    saved = numba.get_num_threads()
    try:
        for threads in {1, saved}:
            numba.set_num_threads(threads)
            tile_start, bins = bin_pieces(area, bbox, tiles_x, tiles_y)
            got = [bins[tile_start[k]:tile_start[k + 1]].tolist()
                   for k in range(tiles_x * tiles_y)]
            assert got == expected
    finally:
        numba.set_num_threads(saved)
    assert sum(map(len, expected)) >= n // 2
