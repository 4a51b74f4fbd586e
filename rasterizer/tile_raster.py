"""Stage 5, tile rasterization: one thread per screen tile, tiles handed out one at a time.

Per tile: clear a tile-local depth buffer and visibility buffer (which piece owns each
pixel), walk the tile's bin in submission order stepping the three integer edge functions
across each piece's bounding box (top-left rule as a -1 bias on edges that are not top or
left), depth-test with strict "<" (earlier piece wins ties), then shade each visible pixel
exactly once (deferred shading) and write the tile out. Coverage and depth use the same
integer and float64 arithmetic as ``rasterizer.reference.rasterize_triangle``.

Shading walks each tile row in runs of pixels owned by one piece: background runs are
block copies; flat/unlit runs without texture are one colour; plain Gouraud runs and
batches of plain Phong pixels (one object, several pieces) go through loops LLVM
vectorises (``_gouraud_run``, ``shading.batch``); everything else (textures, vertex and
face colours, or when normals are wanted) calls ``shading.surface.shade_surface`` per
pixel. All paths give identical colours.

Indices in the hot loops are unsigned (``np.uint64``): Numba adds a negative-index
wraparound check to every signed index, which costs a compare per access and stops
LLVM from vectorising (a background-copy micro-benchmark ran 40x slower with signed
indices).

Fill rule: https://learn.microsoft.com/windows/win32/direct3d11/d3d10-graphics-programming-guide-rasterizer-stage-rules
"""
import numba
import numpy as np

from rasterizer._jit import inline_kernel, kernel, parallel_kernel
from rasterizer.binning import TILE_SIZE
from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL
from rasterizer.triangle_setup import CORNERS_SWAPPED
from shading.batch import (AB, AG, AR, B0, B1, B2, BATCH, INV_S, SB, SCRATCH_ROWS, SG, SR,
                           illuminate_batch, interpolate_surface, plain_phong)
from shading.materials import (MODE_COLORS, MODE_ILLUMINATION, MODE_SHADING, MODE_TWO_SIDED,
                               SHADING_MODES, VERTEX_COLORS)
from shading.surface import shade_surface

__all__ = ["raster_tiles"]

FLAT = SHADING_MODES["flat"]
UNLIT = SHADING_MODES["unlit"]
GOURAUD = SHADING_MODES["gouraud"]
# Runs and batches are parts of one tile row and live in a shading.batch scratch array.
assert TILE_SIZE <= BATCH


@kernel
def _top_left_bias(dx, dy):
    """0 for a top or left edge (pixel centres on it are inside), else -1."""
    return 0 if (dy < 0 or (dy == 0 and dx > 0)) else -1


@kernel
def _to_byte(c):
    """round(255 * clamp(c, 0, 1)) as uint8."""
    c = min(max(c, 0.0), 1.0)
    return np.uint8(np.int32(c * 255.0 + 0.5))    # non-negative: truncation is floor


@kernel
def _raster_piece(t, px, py, pz, parea, pbbox, x0, y0, x1, y1, tile_size, zbuf, vis):
    """Depth-test piece t over its bounding box within tile [x0, x1] x [y0, y1]."""
    cj0 = max(pbbox[t, 0], x0)
    cj1 = min(pbbox[t, 1], x1)
    ci0 = max(pbbox[t, 2], y0)
    ci1 = min(pbbox[t, 3], y1)
    if cj0 > cj1 or ci0 > ci1:
        return
    X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
    Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
    z0, z1, z2 = pz[t, 0], pz[t, 1], pz[t, 2]
    inv_area = 1.0 / np.float64(parea[t])
    # e_k = A_k * (x - Xa) + B_k * (y - Ya) for edge k (opposite vertex k), exact in int64.
    a0, b0 = Y1 - Y2, X2 - X1
    a1, b1 = Y2 - Y0, X0 - X2
    a2, b2 = Y0 - Y1, X1 - X0
    bias0 = _top_left_bias(b0, -a0)
    bias1 = _top_left_bias(b1, -a1)
    bias2 = _top_left_bias(b2, -a2)
    sx = np.int64(cj0) * SUBPIXEL + HALF_SUBPIXEL
    sy = np.int64(ci0) * SUBPIXEL + HALF_SUBPIXEL
    r0 = a0 * (sx - X1) + b0 * (sy - Y1)
    r1 = a1 * (sx - X2) + b1 * (sy - Y2)
    r2 = a2 * (sx - X0) + b2 * (sy - Y0)
    step_x0, step_x1, step_x2 = a0 * SUBPIXEL, a1 * SUBPIXEL, a2 * SUBPIXEL
    step_y0, step_y1, step_y2 = b0 * SUBPIXEL, b1 * SUBPIXEL, b2 * SUBPIXEL
    for i in range(ci0, ci1 + 1):
        e0, e1, e2 = r0, r1, r2
        row = (i - y0) * tile_size - x0
        for j in range(cj0, cj1 + 1):
            if ((e0 + bias0) | (e1 + bias1) | (e2 + bias2)) >= 0:
                z = (np.float64(e0) * z0 + np.float64(e1) * z1 + np.float64(e2) * z2) * inv_area
                k = np.uint64(row + j)
                if z < zbuf[k]:
                    zbuf[k] = z
                    vis[k] = t
            e0 += step_x0
            e1 += step_x1
            e2 += step_x2
        r0 += step_y0
        r1 += step_y1
        r2 += step_y2


@inline_kernel
def _run_end(vis, row, j, last):
    """The last column, at most ``last``, of the run of pixels from column j that the
    visibility buffer gives to the same piece (or to none)."""
    owner = vis[np.uint64(row + j)]
    end = j
    while end < last and vis[np.uint64(row + end + 1)] == owner:
        end += 1
    return end


@inline_kernel
def _constant_colour(o, modes, tex_width):
    """Whether object o's colour is the same at every pixel of a face: flat or unlit,
    with neither texture nor vertex colours."""
    uo = np.uint64(o)
    mode = modes[uo, MODE_SHADING]
    return ((mode == FLAT or mode == UNLIT) and tex_width[uo] == 0
            and not (modes[uo, MODE_COLORS] & VERTEX_COLORS))


@inline_kernel
def _plain_gouraud(o, modes, tex_width):
    """Whether object o is Gouraud-shaded with neither texture nor vertex or face colours
    (T = 1: the colour is the interpolated A + S)."""
    uo = np.uint64(o)
    return (modes[uo, MODE_SHADING] == GOURAUD and tex_width[uo] == 0
            and modes[uo, MODE_COLORS] == 0)


@inline_kernel
def _gouraud_run(t, f, i, j0, j1, px, py, pinvw, pbary_index, pclip_bary, parea, faces,
                 vert_a, vert_s, scratch, out_color, out_depth, want_depth):
    """Colour (and depth) of pixels j0..j1 of row i, all in plain Gouraud piece t of face f.

    The barycentrics of ``_barycentric_run`` and the arithmetic of ``shade_surface``
    (identical results), in passes over the run that LLVM vectorises, with the vertex
    colours loaded once. ``scratch`` is a ``shading.batch`` scratch array.
    """
    _barycentric_run(t, i, j0, j1, 0, px, py, pinvw, pbary_index, pclip_bary, parea, scratch,
                     out_depth, want_depth)
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    ar0, ag0, ab0 = np.float64(vert_a[i0, 0]), np.float64(vert_a[i0, 1]), np.float64(vert_a[i0, 2])
    ar1, ag1, ab1 = np.float64(vert_a[i1, 0]), np.float64(vert_a[i1, 1]), np.float64(vert_a[i1, 2])
    ar2, ag2, ab2 = np.float64(vert_a[i2, 0]), np.float64(vert_a[i2, 1]), np.float64(vert_a[i2, 2])
    sr0, sg0, sb0 = np.float64(vert_s[i0, 0]), np.float64(vert_s[i0, 1]), np.float64(vert_s[i0, 2])
    sr1, sg1, sb1 = np.float64(vert_s[i1, 0]), np.float64(vert_s[i1, 1]), np.float64(vert_s[i1, 2])
    sr2, sg2, sb2 = np.float64(vert_s[i2, 0]), np.float64(vert_s[i2, 1]), np.float64(vert_s[i2, 2])
    n = np.uint64(j1 - j0 + 1)
    for k in range(n):
        b0, b1, b2 = scratch[B0 + k], scratch[B1 + k], scratch[B2 + k]
        scratch[AR + k] = (b0 * ar0 + b1 * ar1 + b2 * ar2) + (b0 * sr0 + b1 * sr1 + b2 * sr2)
        scratch[AG + k] = (b0 * ag0 + b1 * ag1 + b2 * ag2) + (b0 * sg0 + b1 * sg1 + b2 * sg2)
        scratch[AB + k] = (b0 * ab0 + b1 * ab1 + b2 * ab2) + (b0 * sb0 + b1 * sb1 + b2 * sb2)
    ui = np.uint64(i)
    uj0 = np.uint64(j0)
    for k in range(n):
        out_color[ui, uj0 + k, 0] = _to_byte(scratch[AR + k])
        out_color[ui, uj0 + k, 1] = _to_byte(scratch[AG + k])
        out_color[ui, uj0 + k, 2] = _to_byte(scratch[AB + k])


@inline_kernel
def _barycentric_run(t, i, j0, j1, first, px, py, pinvw, pbary_index, pclip_bary, parea,
                     scratch, out_depth, want_depth):
    """Perspective-correct barycentrics (in the source face) of pixels j0..j1 of row i in
    piece t, into rows B0, B1, B2 and INV_S of a ``shading.batch`` scratch array from
    position ``first``; and their depth if wanted.

    Screen weights e_k / area, each divided by its vertex's w, renormalised (1/area
    cancels), then mapped into the source face (corners, corners with the last two
    swapped, or the clip matrix). Depth w = 1 / sum(l_k / w_k) = area * inv_s with
    inv_s = 1 / sum(e_k / w_k). The edge functions are stepped exactly in int64.
    https://www.comp.nus.edu.sg/~lowkl/publications/lowk_persp_interp_techrep.pdf
    """
    X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
    Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
    sx = np.int64(j0) * SUBPIXEL + HALF_SUBPIXEL
    sy = np.int64(i) * SUBPIXEL + HALF_SUBPIXEL
    e0 = (Y1 - Y2) * (sx - X1) + (X2 - X1) * (sy - Y1)
    e1 = (Y2 - Y0) * (sx - X2) + (X0 - X2) * (sy - Y2)
    e2 = (Y0 - Y1) * (sx - X0) + (X1 - X0) * (sy - Y0)
    d0, d1, d2 = (Y1 - Y2) * SUBPIXEL, (Y2 - Y0) * SUBPIXEL, (Y0 - Y1) * SUBPIXEL
    w0, w1, w2 = np.float64(pinvw[t, 0]), np.float64(pinvw[t, 1]), np.float64(pinvw[t, 2])
    bi = pbary_index[t]
    swapped = bi == CORNERS_SWAPPED
    clipped = bi >= 0
    m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
    if clipped:
        ub = np.uint64(bi)
        m00, m01, m02 = (np.float64(pclip_bary[ub, 0, 0]), np.float64(pclip_bary[ub, 0, 1]),
                         np.float64(pclip_bary[ub, 0, 2]))
        m10, m11, m12 = (np.float64(pclip_bary[ub, 1, 0]), np.float64(pclip_bary[ub, 1, 1]),
                         np.float64(pclip_bary[ub, 1, 2]))
        m20, m21, m22 = (np.float64(pclip_bary[ub, 2, 0]), np.float64(pclip_bary[ub, 2, 1]),
                         np.float64(pclip_bary[ub, 2, 2]))
    n = np.uint64(j1 - j0 + 1)
    at = np.uint64(first)
    for k in range(n):
        q0 = np.float64(e0 + d0 * np.int64(k)) * w0
        q1 = np.float64(e1 + d1 * np.int64(k)) * w1
        q2 = np.float64(e2 + d2 * np.int64(k)) * w2
        inv_s = 1.0 / (q0 + q1 + q2)
        if clipped:
            b0 = (q0 * m00 + q1 * m10 + q2 * m20) * inv_s
            b1 = (q0 * m01 + q1 * m11 + q2 * m21) * inv_s
            b2 = (q0 * m02 + q1 * m12 + q2 * m22) * inv_s
        else:
            b0 = q0 * inv_s
            b1 = (q2 if swapped else q1) * inv_s
            b2 = (q1 if swapped else q2) * inv_s
        scratch[B0 + at + k] = b0
        scratch[B1 + at + k] = b1
        scratch[B2 + at + k] = b2
        scratch[INV_S + at + k] = inv_s
    if want_depth:
        area = np.float64(parea[t])
        ui = np.uint64(i)
        uj0 = np.uint64(j0)
        for k in range(n):
            out_depth[ui, uj0 + k] = area * scratch[INV_S + at + k]


@inline_kernel
def _background_span(i, j0, j1, width, flat_background, flat_color, flat_depth, flat_normal,
                     flat_object, flat_face, want_depth, want_normal, want_object, want_face):
    """Background for pixels j0..j1 of row i (nothing if j1 < j0) of flattened (H*W*k,)
    views of the outputs, as plain loops that LLVM turns into vector stores (slice
    assignment would pay an overlap check per call)."""
    if j1 < j0:
        return
    first = np.uint64(i * width + j0)     # flat pixel index of (i, j0)
    n = np.uint64(j1 - j0 + 1)
    for k in range(np.uint64(3) * n):
        flat_color[np.uint64(3) * first + k] = flat_background[np.uint64(3 * j0) + k]
    if want_depth:
        for k in range(n):
            flat_depth[first + k] = 0.0
    if want_normal:
        for k in range(np.uint64(3) * n):
            flat_normal[np.uint64(3) * first + k] = 0.0
    if want_object:
        for k in range(n):
            flat_object[first + k] = -1
    if want_face:
        for k in range(n):
            flat_face[first + k] = -1


@parallel_kernel
def raster_tiles(tile_start, bins, px, py, pz, pinvw, pbary_index, pclip_bary, parea, pbbox,
                 pface,
                 faces, face_object, face_local, world, normal, uv, vertex_colors, face_colors,
                 vert_a, vert_s, face_a, face_s, face_n, modes, materials,
                 tex_offset, tex_width, tex_height, texels, lights, ambient, eye, background_row,
                 out_color, out_depth, out_normal, out_object, out_face,
                 tile_size, tiles_x, want_depth, want_normal, want_object, want_face):
    """Rasterize and shade every tile.

    Parameters
    ----------
    tile_start, bins : from ``rasterizer.binning.bin_pieces``
    px, py : (T, 3) int32 snapped coordinates (widened to int64 for edge functions)
    px, py, pz, pinvw, pbary_index, pclip_bary, parea, pbbox, pface : pieces from
        ``rasterizer.triangle_setup.setup_pieces``
    faces ... texels : packed scene and per-vertex/per-face shading inputs
        (see ``shading.surface.shade_surface``)
    lights, ambient, eye : packed lights, ambient intensity, eye; world space
    background_row : (W, 3) uint8
        The background colour repeated across a row (copied in spans).
    out_color : (H, W, 3) uint8
    out_depth : (H, W) float32
        Camera-space distance along the view axis; 0 where empty.
    out_normal : (H, W, 3) float32
    out_object, out_face : (H, W) int32
        -1 where empty.
    tile_size, tiles_x : int
        Tile edge (at most ``shading.batch.BATCH``) and tiles per row.
    want_depth, want_normal, want_object, want_face : bool
        Whether to write that buffer (an unused buffer may be a (1, 1[, 3]) placeholder).
    """
    height, width = out_color.shape[0], out_color.shape[1]
    n_tiles = tile_start.shape[0] - 1
    flat_background = background_row.reshape(-1)
    flat_color, flat_depth, flat_normal = (out_color.reshape(-1), out_depth.reshape(-1),
                                           out_normal.reshape(-1))
    flat_object, flat_face = out_object.reshape(-1), out_face.reshape(-1)
    for tile in numba.prange(n_tiles):
        x0 = (tile % tiles_x) * tile_size
        y0 = (tile // tiles_x) * tile_size
        x1 = min(x0 + tile_size, width) - 1
        y1 = min(y0 + tile_size, height) - 1
        # Only the part of the tile that some piece's bounding box touches needs a depth
        # and visibility buffer; the rest is background.
        ux0, ux1, uy0, uy1 = x1 + 1, x0 - 1, y1 + 1, y0 - 1
        for k in range(tile_start[tile], tile_start[tile + 1]):
            t = np.uint64(bins[np.uint64(k)])
            ux0 = min(ux0, max(pbbox[t, 0], x0))
            ux1 = max(ux1, min(pbbox[t, 1], x1))
            uy0 = min(uy0, max(pbbox[t, 2], y0))
            uy1 = max(uy1, min(pbbox[t, 3], y1))
        if ux0 > ux1:
            for i in range(y0, y1 + 1):
                _background_span(i, x0, x1, width, flat_background, flat_color, flat_depth,
                                 flat_normal, flat_object, flat_face, want_depth, want_normal,
                                 want_object, want_face)
            continue
        zbuf = np.full(tile_size * tile_size, np.inf)
        vis = np.full(tile_size * tile_size, -1, np.int32)
        scratch = np.empty(SCRATCH_ROWS * BATCH)
        for k in range(tile_start[tile], tile_start[tile + 1]):
            _raster_piece(np.uint64(bins[np.uint64(k)]), px, py, pz, parea, pbbox, x0, y0, x1,
                          y1, tile_size, zbuf, vis)

        for i in range(y0, y1 + 1):
            if i < uy0 or i > uy1:
                _background_span(i, x0, x1, width, flat_background, flat_color, flat_depth,
                                 flat_normal, flat_object, flat_face, want_depth, want_normal,
                                 want_object, want_face)
                continue
            _background_span(i, x0, ux0 - 1, width, flat_background, flat_color, flat_depth,
                             flat_normal, flat_object, flat_face, want_depth, want_normal,
                             want_object, want_face)
            _background_span(i, ux1 + 1, x1, width, flat_background, flat_color, flat_depth,
                             flat_normal, flat_object, flat_face, want_depth, want_normal,
                             want_object, want_face)
            row = (i - y0) * tile_size - x0
            ui = np.uint64(i)
            cr = cg = cb = np.uint8(0)
            c0 = c1 = c2 = nx = ny = nz = 0.0
            j = ux0
            while j <= ux1:
                # The run j..end of pixels owned by the same piece (or by none).
                vt = vis[np.uint64(row + j)]
                end = _run_end(vis, row, j, ux1)
                if vt < 0:
                    _background_span(i, j, end, width, flat_background, flat_color, flat_depth,
                                     flat_normal, flat_object, flat_face, want_depth,
                                     want_normal, want_object, want_face)
                    j = end + 1
                    continue
                t = np.uint64(vt)
                f = np.uint64(pface[t])
                o = face_object[f]
                if plain_phong(o, modes, tex_width) and not want_normal:
                    # A batch: this run and the following ones of the same object.
                    while end < ux1 and end - j + 1 < BATCH:
                        nt = vis[np.uint64(row + end + 1)]
                        if nt < 0 or face_object[np.uint64(pface[np.uint64(nt)])] != o:
                            break
                        end += 1
                    js = j
                    while js <= end:
                        ts = vis[np.uint64(row + js)]
                        je = _run_end(vis, row, js, end)
                        _barycentric_run(np.uint64(ts), i, js, je, js - j, px, py, pinvw,
                                         pbary_index, pclip_bary, parea, scratch, out_depth,
                                         want_depth)
                        interpolate_surface(np.uint64(pface[np.uint64(ts)]), js - j, je - js + 1,
                                            faces, world, normal, modes[o, MODE_TWO_SIDED], eye,
                                            scratch)
                        js = je + 1
                    illuminate_batch(end - j + 1, o, lights, ambient, materials,
                                     modes[o, MODE_ILLUMINATION], scratch)
                    for k in range(np.uint64(end - j + 1)):
                        uj = np.uint64(j) + k
                        out_color[ui, uj, 0] = _to_byte(scratch[AR + k] + scratch[SR + k])
                        out_color[ui, uj, 1] = _to_byte(scratch[AG + k] + scratch[SG + k])
                        out_color[ui, uj, 2] = _to_byte(scratch[AB + k] + scratch[SB + k])
                elif _plain_gouraud(o, modes, tex_width) and not want_normal:
                    _gouraud_run(t, f, i, j, end, px, py, pinvw, pbary_index, pclip_bary,
                                 parea, faces, vert_a, vert_s, scratch, out_color, out_depth,
                                 want_depth)
                else:
                    # Flat or unlit without texture or vertex colours: the colour does not
                    # depend on the barycentrics, so it is computed once for the run.
                    constant = _constant_colour(o, modes, tex_width) and not want_normal
                    if want_depth or not constant:
                        _barycentric_run(t, i, j, end, 0, px, py, pinvw, pbary_index,
                                         pclip_bary, parea, scratch, out_depth, want_depth)
                    for k in range(np.uint64(end - j + 1)):
                        uj = np.uint64(j) + k
                        if k == 0 or not constant:
                            if constant and not want_depth:
                                c0 = c1 = c2 = 1.0 / 3.0
                            else:
                                c0, c1, c2 = scratch[B0 + k], scratch[B1 + k], scratch[B2 + k]
                            r, g, b, nx, ny, nz = shade_surface(
                                f, c0, c1, c2, faces, face_object, world, normal, uv,
                                vertex_colors, face_colors, vert_a, vert_s, face_a, face_s,
                                face_n, modes, materials, tex_offset, tex_width, tex_height,
                                texels, lights, ambient, eye, want_normal)
                            cr, cg, cb = _to_byte(r), _to_byte(g), _to_byte(b)
                        out_color[ui, uj, 0] = cr
                        out_color[ui, uj, 1] = cg
                        out_color[ui, uj, 2] = cb
                        if want_normal:
                            out_normal[ui, uj, 0] = nx
                            out_normal[ui, uj, 1] = ny
                            out_normal[ui, uj, 2] = nz
                for jj in range(j, end + 1):
                    uj = np.uint64(jj)
                    if want_object:
                        out_object[ui, uj] = o
                    if want_face:       # a Phong batch spans several pieces
                        out_face[ui, uj] = face_local[np.uint64(
                            pface[np.uint64(vis[np.uint64(row + jj)])])]
                j = end + 1
