"""Stage 5, write-out pass: one tile's scratch into the frame's buffers, only those asked
for. ``clear_tile`` first fills the scratch with what an empty pixel shows (the background
colour, depth 0, normal 0, ids -1); the shade pass overwrites the covered pixels (or, with
several samples, scales the background by the uncovered share and adds each piece's
share; it also writes the coverage); then
``write_tile`` copies each tile row with plain contiguous loops, which LLVM vectorises.
Colour becomes bytes here: ``round(255 * clamp(c, 0, 1))``, or with sRGB output encoding
``round(255 * srgb(clamp(c, 0, 1)))`` (IEC 61966-2-1).

The background colour is kept in scratch as ``byte / 255`` in float32 (sRGB output: that
decoded to linear, so multisampled edges mix in linear light), which converts back to
exactly that byte. The outputs arrive as flat (H*W*k,) views (``rasterizer.bundles.Targets``), made
once per frame: every row is one base pointer plus a unit stride (a reshape per row would
update the array's reference count each time; slice assignment would pay an overlap check
per call).
"""
import numpy as np

from rasterizer.limits import TILE_PIXELS, TILE_SIZE
from rasterizer.tile_raster import tile_bounds
from shading._jit import inline_kernel, kernel

__all__ = ["clear_tile", "write_tile", "write_background"]

_TP = np.uint64(TILE_PIXELS)


@kernel
def _to_byte(c):
    """round(255 * clamp(c, 0, 1)) as uint8 (halves round up)."""
    c = min(max(np.float64(c), 0.0), 1.0)
    return np.uint8(np.int32(c * 255.0 + 0.5))    # non-negative: truncation is floor


@kernel
def _to_srgb_byte(c):
    """round(255 * srgb(clamp(c, 0, 1))) as uint8."""
    c = min(max(np.float64(c), 0.0), 1.0)
    e = c * 12.92 if c <= 0.0031308 else 1.055 * c ** (1.0 / 2.4) - 0.055
    return np.uint8(np.int32(e * 255.0 + 0.5))


@kernel
def _background_value(byte, srgb):
    c = byte / 255.0
    if srgb:
        c = c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    return np.float32(c)


@kernel
def clear_tile(tile, tiles_x, used, targets, wants, scratch, tid):
    """Fill row ``tid`` of the scratch with an empty pixel's values over the used
    rectangle, for the buffers written out (colour always)."""
    x0 = (tile % tiles_x) * TILE_SIZE
    y0 = (tile // tiles_x) * TILE_SIZE
    ux0, uy0, ux1, uy1 = used
    color, depth, normal, ids = (scratch.color[tid], scratch.depth[tid], scratch.normal[tid],
                                 scratch.ids[tid])
    bg = targets.background
    b0 = _background_value(bg[0], targets.srgb)
    b1 = _background_value(bg[1], targets.srgb)
    b2 = _background_value(bg[2], targets.srgb)
    three = np.uint64(3)
    n = np.uint64(ux1 - ux0 + 1)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))
        for c in range(n):
            k = three * (row + c)
            color[k], color[k + 1], color[k + 2] = b0, b1, b2
        if wants.depth:
            for c in range(n):
                depth[row + c] = 0.0
        if wants.normal:
            for c in range(three * n):
                normal[three * row + c] = 0.0
        if wants.object_id or wants.face_id:
            for c in range(n):
                ids[row + c] = -1
                ids[_TP + row + c] = -1


@kernel
def write_tile(tile, tiles_x, used, targets, wants, scratch, tid):
    """Tile ``tile`` of the wanted buffers: row ``tid`` of the scratch
    (``rasterizer.bundles.Scratch``) inside the used rectangle, background outside it."""
    width = targets.width
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, targets.height)
    ux0, uy0, ux1, uy1 = used
    color, depth, normal = scratch.color[tid], scratch.depth[tid], scratch.normal[tid]
    ids = scratch.ids[tid]
    out_color, out_depth, out_normal = targets.color, targets.depth, targets.normal
    out_object, out_face = targets.object_id, targets.face_id
    coverage, out_coverage = scratch.coverage[tid], targets.coverage
    n = np.uint64(ux1 - ux0 + 1)
    three = np.uint64(3)
    for i in range(y0, y1 + 1):
        inside = uy0 <= i <= uy1
        # background: the whole row outside the used rectangle, else its two sides (one
        # call site: each inlined copy of _background_span is six loops to compile)
        for side in range(2 if inside else 1):
            j0 = ux1 + 1 if side == 1 else x0
            j1 = ux0 - 1 if inside and side == 0 else x1
            _background_span(i, j0, j1, targets, wants)
        if not inside:
            continue
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))  # tile pixel index of (i, ux0)
        out = np.uint64(i * width + ux0)                     # frame pixel index of (i, ux0)
        if targets.srgb:
            for q in range(three * n):
                out_color[three * out + q] = _to_srgb_byte(color[three * row + q])
        else:
            for q in range(three * n):
                out_color[three * out + q] = _to_byte(color[three * row + q])
        if wants.depth:
            for c in range(n):
                out_depth[out + c] = depth[row + c]
        if wants.normal:
            for q in range(three * n):
                out_normal[three * out + q] = normal[three * row + q]
        if wants.object_id:
            for c in range(n):
                out_object[out + c] = ids[row + c]
        if wants.face_id:
            for c in range(n):
                out_face[out + c] = ids[_TP + row + c]
        if wants.coverage:
            for c in range(n):
                out_coverage[out + c] = coverage[row + c]


@inline_kernel
def _background_span(i, j0, j1, targets, wants):
    """Background for pixels j0..j1 of row i (nothing if j1 < j0)."""
    if j1 < j0:
        return
    out_color, out_depth, out_normal = targets.color, targets.depth, targets.normal
    out_object, out_face = targets.object_id, targets.face_id
    out = np.uint64(i * targets.width + j0)
    n = np.uint64(j1 - j0 + 1)
    three = np.uint64(3)
    # one copy of a row of background bytes (a byte at a time, three per pixel, was most
    # of an all-background frame's time)
    bg, at = targets.background, three * out
    for q in range(three * n):
        out_color[at + q] = bg[q]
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
    if wants.coverage:
        for c in range(n):
            targets.coverage[out + c] = 0.0


@kernel
def write_background(tile, tiles_x, targets, wants):
    """Write tile ``tile`` as background (a tile no piece touches)."""
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, targets.width, targets.height)
    for i in range(y0, y1 + 1):
        _background_span(i, x0, x1, targets, wants)
