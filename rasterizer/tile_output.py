"""Stage 5, write-out pass: one tile's scratch into the frame's buffers, only those asked
for, each in its own loop over a tile row with selects (covered ? scratch : background),
which LLVM vectorises. Colour becomes bytes here: ``round(255 * clamp(c, 0, 1))``.

Flat (H*W*k,) views of the outputs make every row one base pointer plus a unit stride;
slice assignment would pay an overlap check per call.
"""
import numpy as np

from rasterizer.limits import TILE_PIXELS, TILE_SIZE
from rasterizer.tile_raster import tile_bounds
from shading._jit import inline_kernel, kernel

__all__ = ["write_tile", "write_background"]

_TP = np.uint64(TILE_PIXELS)


@inline_kernel
def _to_byte(c):
    """round(255 * clamp(c, 0, 1)) as uint8 (halves round up)."""
    c = min(max(np.float64(c), 0.0), 1.0)
    return np.uint8(np.int32(c * 255.0 + 0.5))    # non-negative: truncation is floor


@kernel
def write_tile(tile, tiles_x, targets, wants, vis, scratch, tid):
    """Write tile ``tile``: pixels whose ``vis`` entry is >= 0 from row ``tid`` of the
    scratch (``rasterizer.bundles.Scratch``), the others as background.

    ``vis`` : (TILE_PIXELS,) int32, one entry per pixel (the raster pass's buffer at one
    sample per pixel).
    """
    height, width = targets.color.shape[0], targets.color.shape[1]
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, height)
    color, depth, normal = scratch.color[tid], scratch.depth[tid], scratch.normal[tid]
    ids = scratch.ids[tid]
    out_color, out_depth = targets.color.reshape(-1), targets.depth.reshape(-1)
    out_normal = targets.normal.reshape(-1)
    out_object, out_face = targets.object_id.reshape(-1), targets.face_id.reshape(-1)
    bg0, bg1, bg2 = targets.background[0], targets.background[1], targets.background[2]
    n = np.uint64(x1 - x0 + 1)
    three = np.uint64(3)
    for i in range(y0, y1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE)       # tile pixel index of (i, x0)
        out = np.uint64(i * width + x0)             # frame pixel index of (i, x0)
        for c in range(n):
            k = row + c
            hit = vis[k] >= 0
            o = three * (out + c)
            out_color[o] = _to_byte(color[three * k]) if hit else bg0
            out_color[o + 1] = _to_byte(color[three * k + 1]) if hit else bg1
            out_color[o + 2] = _to_byte(color[three * k + 2]) if hit else bg2
        if wants.depth:
            for c in range(n):
                k = row + c
                out_depth[out + c] = depth[k] if vis[k] >= 0 else np.float32(0.0)
        if wants.normal:
            for c in range(n):
                k = row + c
                hit = vis[k] >= 0
                o = three * (out + c)
                out_normal[o] = normal[three * k] if hit else np.float32(0.0)
                out_normal[o + 1] = normal[three * k + 1] if hit else np.float32(0.0)
                out_normal[o + 2] = normal[three * k + 2] if hit else np.float32(0.0)
        if wants.object_id:
            for c in range(n):
                k = row + c
                out_object[out + c] = ids[k] if vis[k] >= 0 else np.int32(-1)
        if wants.face_id:
            for c in range(n):
                k = row + c
                out_face[out + c] = ids[_TP + k] if vis[k] >= 0 else np.int32(-1)


@kernel
def write_background(tile, tiles_x, targets, wants):
    """Write tile ``tile`` as background (a tile no piece touches)."""
    height, width = targets.color.shape[0], targets.color.shape[1]
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, height)
    out_color, out_depth = targets.color.reshape(-1), targets.depth.reshape(-1)
    out_normal = targets.normal.reshape(-1)
    out_object, out_face = targets.object_id.reshape(-1), targets.face_id.reshape(-1)
    bg0, bg1, bg2 = targets.background[0], targets.background[1], targets.background[2]
    n = np.uint64(x1 - x0 + 1)
    three = np.uint64(3)
    for i in range(y0, y1 + 1):
        out = np.uint64(i * width + x0)
        for c in range(n):
            o = three * (out + c)
            out_color[o], out_color[o + 1], out_color[o + 2] = bg0, bg1, bg2
        if wants.depth:
            for c in range(n):
                out_depth[out + c] = 0.0
        if wants.normal:
            for c in range(three * n):
                out_normal[three * out + c] = 0.0
        if wants.object_id:
            for c in range(n):
                out_object[out + c] = -1
        if wants.face_id:
            for c in range(n):
                out_face[out + c] = -1
