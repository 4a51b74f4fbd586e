"""Stage 5, shade pass: the visible pixels (fragments) of one tile, grouped by object,
through the batched shading of ``shading.batch``; colours, normals, depth and ids stay in
tile scratch (float, unclamped) for the write-out pass.

1. Fragments: the tile's covered pixels with their bin slots. At one sample per pixel,
   those of objects whose pieces are each one colour (``Shading.constant``: flat, or
   unlit) are written at once from a table per slot (``_constant_pixels``); the rest are
   sorted by slot (a piece's fragments are one run). With several
   samples per pixel, a fragment is a (pixel, piece) pair for each piece covering any of
   the pixel's samples or its centre, with the number of samples it covers; it is shaded
   at the centre if it covers it, else at the mean of its samples, and its clamped colour
   is added in with weight (its samples) / S over the background's share. Only the
   centre's fragment writes depth, normal and ids.
2. Batches: up to ``BATCH`` consecutive fragments of one object. Within a batch, each run
   of fragments of one piece gets its perspective-correct barycentrics (and depth) where
   anything reads them, then the per-run shading functions with that piece's face data
   loaded once.
3. Per batch: Phong illumination (or unlit), then ``T*A + S`` into tile scratch.

Which functions run is decided per object by its codes; which exist at all is decided at
compile time by the optional bundles (``prelit`` and ``colors`` may be None: their code
is pruned). A pixel's colour does not depend on which outputs
were asked for: normals are extra work, never a different path for the colour.

Perspective-correct interpolation:
https://www.comp.nus.edu.sg/~lowkl/publications/lowk_persp_interp_techrep.pdf
"""
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from rasterizer.bundles import (ADD_BATCH, BARYCENTRICS_MS, GATHER_SAMPLES, ILLUMINATE,
                                N_CALLS, SHADOW_ROW, SHADOWED_RUN, TileViews)
from rasterizer.interpolation import clip_matrix, in_source, uv_gradients
from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL
from rasterizer.limits import TILE_PIXELS, TILE_SHIFT, TILE_SIZE, entry_stride
from rasterizer.tile_raster import exact_in_float64
from rasterizer.triangle_setup import CORNERS_SWAPPED
from rasterizer.scheduling import pack_local, unpack_field
from shading._calls import address_caller, kernel_address
from shading._jit import inline_kernel, kernel
from shading._simd import data_pointers, lanes_below, load_four, splat
from shading.batch import (AB, AG, AR, B0, B1, B2, BATCH, INV_S, NX, NY, NZ, SB, SG, SR, TB,
                           TG, TR, call_illuminate_batch, call_shadowed_light_run,
                           face_colors_run, flat_run, gouraud_run, illuminate_batch,
                           interpolate_normal, interpolate_surface, normal_map_run, reset_t,
                           shadow_row, shadowed_light_run, texture_run, unlit_batch, uv_run,
                           vertex_colors_run)
from shading.textures import P_LEVELS, P_NORMAL_LEVELS
from shading.materials import (FACE_COLORS, MODE_COLORS, MODE_ILLUMINATION, MODE_SHADING,
                               MODE_TWO_SIDED, SHADING_MODES, VERTEX_COLORS)

__all__ = ["shade_tile", "call_table", "CENTRE"]

#: Fragment info flag: the fragment's piece covers the pixel centre (multisampling).
CENTRE = 1 << 8
_COUNT = CENTRE - 1

FLAT = SHADING_MODES["flat"]
GOURAUD = SHADING_MODES["gouraud"]
PHONG = SHADING_MODES["phong"]
UNLIT = SHADING_MODES["unlit"]
_TP = np.uint64(TILE_PIXELS)


@inline_kernel
def _gather_fragments(vis, used, x0, y0, frag, coverage, want_coverage):
    """One sample per pixel: the covered pixels of the used rectangle in scan order: tile
    pixel indices into ``frag[0:n]``, their bin slots into ``frag[TP:TP + n]``.
    Branch-free (every pixel is written, the count advances only for covered ones).
    Returns n."""
    ux0, uy0, ux1, uy1 = used
    n = np.uint64(0)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))
        for c in range(np.uint64(ux1 - ux0 + 1)):
            k = row + c
            s = vis[k]
            frag[n] = k
            frag[_TP + n] = s
            n += np.uint64(s >= 0)
        if want_coverage:
            for c in range(np.uint64(ux1 - ux0 + 1)):
                coverage[row + c] = np.float32(1.0) if vis[row + c] >= 0 else np.float32(0.0)
    return n


@kernel
def _gather_samples(tv, used, want_coverage):
    """Several samples per pixel: the fragments of the used rectangle, pixel by pixel in
    scan order, a pixel's pieces in the order of their first sample (the centre last):
    pixel, slot and info into ``frag`` (rows of ``tv.cap``). Scales the background
    already in the colour scratch by the share of samples nothing covers, and writes
    the coverage if wanted. Returns the number of fragments.

    A pixel whose samples all belong to its centre's piece is one fragment. Any other
    lists its distinct pieces as it meets them: each sample is compared with the few
    found so far, not with every earlier sample (at 16 samples the pairwise search was
    most of this kernel)."""
    ux0, uy0, ux1, uy1 = used
    vis, frag, color = tv.vis, tv.frag, tv.color
    samples = np.uint64(tv.samples)
    stride = np.uint64(entry_stride(tv.offsets.shape[0]))
    small = samples <= np.uint64(4)
    cap = np.uint64(tv.cap)
    inv = np.float32(1.0 / tv.samples)
    three = np.uint64(3)
    n = np.uint64(0)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - tv.y0) * TILE_SIZE + (ux0 - tv.x0))
        for c in range(np.uint64(ux1 - ux0 + 1)):
            k = row + c
            base = k * stride
            centre = vis[base + samples]
            if small:                       # (one group of four entries)
                same = _four_equal(vis, base, samples, centre)
            else:                           # (LLVM vectorises this for 8 and 16)
                count = 0
                for s in range(samples):
                    count += vis[base + s] == centre
                same = count == samples
            if same:                        # one piece (or nothing) everywhere
                cov = np.float32(0.0)
                if centre >= 0:
                    frag[n], frag[cap + n] = k, centre
                    frag[2 * cap + n] = tv.samples | CENTRE
                    n += np.uint64(1)
                    color[three * k] = color[three * k + np.uint64(1)] = 0.0
                    color[three * k + np.uint64(2)] = 0.0
                    cov = np.float32(1.0)
            else:
                covered = 0
                found = np.uint64(0)        # this pixel's pieces so far: frag[n .. n + found)
                for s in range(samples + np.uint64(1)):     # the centre last
                    slot = vis[base + s]
                    if slot < 0:
                        continue
                    j = np.uint64(0)
                    while j < found and frag[cap + n + j] != slot:
                        j += np.uint64(1)
                    if j == found:
                        frag[n + j], frag[cap + n + j], frag[2 * cap + n + j] = k, slot, 0
                        found += np.uint64(1)
                    if s < samples:
                        covered += 1
                        frag[2 * cap + n + j] += 1
                    else:
                        frag[2 * cap + n + j] |= CENTRE
                n += found
                share = np.float32(tv.samples - covered) * inv
                for q in range(three):
                    color[three * k + q] *= share
                cov = np.float32(covered) * inv
            if want_coverage:
                tv.coverage[k] = cov
    return n


@intrinsic
def _four_equal(typingctx, vis, at, count, value):
    """Whether entries at .. at + count - 1 of ``vis`` (C-contiguous int32; at most four
    of them, within one pixel's padded entries, ``limits.entry_stride``) all equal
    ``value``: one vector compare. (As a loop over a pixel's 2 or 4 samples it stayed
    scalar, a load and compare each: ``_gather_samples`` of a bunny 4x frame -15%; at 16
    samples LLVM vectorises the loop, and four of these were 10% slower than it.)"""
    if not (isinstance(vis, types.Array) and vis.layout == "C" and vis.dtype == types.int32
            and isinstance(value, types.Integer)):
        return None
    sig = types.boolean(vis, types.uint64, types.uint64, value)

    def codegen(context, builder, signature, args):
        data, = data_pointers(context, builder, signature, args, 1)
        _, entries = load_four(builder, data, args[1], ir.IntType(32))
        v = context.cast(builder, args[3], signature.args[3], types.int32)
        equal = builder.or_(builder.icmp_signed("==", entries, splat(builder, v)),
                            builder.not_(lanes_below(builder, args[2])))
        bits = builder.bitcast(equal, ir.IntType(4))
        return builder.icmp_unsigned("==", bits, ir.Constant(ir.IntType(4), 15))
    return sig, codegen


@inline_kernel
def _weights(frag, planes, w0, w1, w2):
    """Perspective weights q_k = e_k / w_k at tile pixel ``frag`` (its edge functions
    exact in int64, as in the raster pass and the reference)."""
    a0, b0, c0, a1, b1, c1, a2, b2, c2 = planes
    k = np.uint64(np.uint32(frag))              # (non-negative: unsigned, shifts)
    cx = np.int64(k % np.uint64(TILE_SIZE))
    cy = np.int64(k // np.uint64(TILE_SIZE))
    return (np.float64(a0 * cx + b0 * cy + c0) * w0, np.float64(a1 * cx + b1 * cy + c1) * w1,
            np.float64(a2 * cx + b2 * cy + c2) * w2)


@inline_kernel
def _weights_float(frag, planes, w0, w1, w2):
    """``_weights`` with the planes in float64, for a piece whose edge functions are
    ``exact_in_float64`` over the whole tile (then every partial sum is exact too): the
    same values, bit for bit, but vectorised without int64 multiplies and conversions
    (LLVM emulates both lane by lane without AVX-512: most of the barycentrics' time on
    an AVX2 host). The pixel's column and row convert from int32."""
    a0, b0, c0, a1, b1, c1, a2, b2, c2 = planes
    k = np.int32(frag)
    cx = np.float64(np.int32(k & np.int32(TILE_SIZE - 1)))
    cy = np.float64(np.int32(k >> np.int32(TILE_SHIFT)))
    return ((a0 * cx + b0 * cy + c0) * w0, (a1 * cx + b1 * cy + c1) * w1,
            (a2 * cx + b2 * cy + c2) * w2)


@kernel
def _barycentrics(packed, i0, i1, want_depth):
    """Perspective-correct barycentrics (in the source face) of batch fragments i0 ..
    i1-1 (one sample per pixel), run by run of one piece, into rows B0..B2 and INV_S of
    the batch scratch (fragment i0 at 0); their depth into the tile's depth scratch if
    wanted.

    Screen weights e_k / area, each divided by its vertex's w, renormalised (1/area
    cancels), then mapped into the source face (corners, corners with the last two
    swapped, or the clip matrix). Depth w = 1 / sum(l_k / w_k) = area * inv_s (with an
    orthographic camera ``_ortho_depth``). One straight loop per kind of source map
    (LLVM vectorises each), the depth's scatter into the tile after it.

    A kernel (out of line, ``packed``: as ``_shade_runs``'s): its vectorised loops
    compiled once, not again at every call site (inlined into both
    per-run kernels they doubled the shade pass's compile time); called once per batch,
    not per run (on dense meshes a run is a few pixels, and a call per run cost more
    than its loops).
    """
    # Every array is taken out of the bundles here, once: an inlined helper given a
    # bundle reference-counts each of its arrays per call, and runs are a few pixels.
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    w, frag, depth, slots = tv.batch, tv.frag, tv.depth, bins.bins
    px, py, pz, pinvw, parea = pieces.x, pieces.y, pieces.z, pieces.invw, pieces.area
    bary_index, clip_bary = pieces.bary_index, pieces.clip_bary
    cap, start = np.uint64(tv.cap), np.uint64(tv.start)
    ox = np.int64(tv.x0) * SUBPIXEL + HALF_SUBPIXEL     # the tile's first pixel centre
    oy = np.int64(tv.y0) * SUBPIXEL + HALF_SUBPIXEL
    ortho, depth_a, depth_b = tv.ortho, tv.depth_a, tv.depth_b
    r = i0
    while r < i1:
        # the run r .. e-1 of piece t: ``_next_run`` written out, since an inlined helper
        # given arrays counts references on them per call (here: per run of a few pixels)
        slot = frag[cap + np.uint64(r)]
        e = r + 1
        while e < i1 and frag[cap + np.uint64(e)] == slot:
            e += 1
        t = np.uint64(slots[start + np.uint64(slot)])
        w0, w1, w2 = np.float64(pinvw[t, 0]), np.float64(pinvw[t, 1]), np.float64(pinvw[t, 2])
        planes = _planes(np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2]),
                         np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2]), ox, oy)
        bi = bary_index[t]
        swapped, clipped = bi == CORNERS_SWAPPED, bi >= 0
        ub = np.uint64(max(bi, 0))
        m = clip_matrix(clip_bary, ub) if clipped else _NO_CLIP
        n, rr, at = np.uint64(e - r), np.uint64(r), np.uint64(r - i0)
        j1, j2 = (B2, B1) if swapped else (B1, B2)
        if clipped:
            for i in range(n):
                q0, q1, q2 = _weights(frag[rr + i], planes, w0, w1, w2)
                inv_s = 1.0 / (q0 + q1 + q2)
                b0, b1, b2 = in_source(q0, q1, q2, inv_s, swapped, clipped, m)
                w[B0 + at + i], w[B1 + at + i], w[B2 + at + i] = b0, b1, b2
                w[INV_S + at + i] = inv_s
        elif exact_in_float64((planes[2], planes[5], planes[8]),
                              (planes[0], planes[3], planes[6]),
                              (planes[1], planes[4], planes[7]), TILE_SIZE - 1, TILE_SIZE - 1):
            fp = (np.float64(planes[0]), np.float64(planes[1]), np.float64(planes[2]),
                  np.float64(planes[3]), np.float64(planes[4]), np.float64(planes[5]),
                  np.float64(planes[6]), np.float64(planes[7]), np.float64(planes[8]))
            for i in range(n):
                q0, q1, q2 = _weights_float(frag[rr + i], fp, w0, w1, w2)
                inv_s = 1.0 / (q0 + q1 + q2)
                w[B0 + at + i], w[j1 + at + i], w[j2 + at + i] = (q0 * inv_s, q1 * inv_s,
                                                                  q2 * inv_s)
                w[INV_S + at + i] = inv_s
        else:
            for i in range(n):
                q0, q1, q2 = _weights(frag[rr + i], planes, w0, w1, w2)
                inv_s = 1.0 / (q0 + q1 + q2)
                w[B0 + at + i], w[j1 + at + i], w[j2 + at + i] = (q0 * inv_s, q1 * inv_s,
                                                                  q2 * inv_s)
                w[INV_S + at + i] = inv_s
        if want_depth:
            area = np.float64(parea[t])
            z0, z1, z2 = pz[t, 0], pz[t, 1], pz[t, 2]
            for i in range(n):
                k = np.uint64(np.uint32(frag[rr + i]))
                if ortho:
                    q0, q1, q2 = _weights(frag[rr + i], planes, w0, w1, w2)
                    depth[k] = _ortho_depth(depth_a, depth_b, z0, z1, z2, q0, q1, q2,
                                            w[INV_S + at + i])
                else:
                    depth[k] = area * w[INV_S + at + i]
        r = e


#: The clip matrix of a piece that is its face's corners (``source_map``).
_NO_CLIP = (0.0,) * 9


@kernel
def _planes(X0, X1, X2, Y0, Y1, Y2, ox, oy):
    """A piece's three edge functions as exact integer planes over the tile's pixel
    centres, from its corners (1/256 pixel) and the tile's first pixel centre (ox, oy):
    e_k = a_k * column + b_k * row + c_k (column, row within the tile), the same int64
    values as evaluating each edge at the pixel's subpixel position. Scalars only (see
    ``_barycentrics``)."""
    a0, a1, a2 = Y1 - Y2, Y2 - Y0, Y0 - Y1
    b0, b1, b2 = X2 - X1, X0 - X2, X1 - X0
    return (a0 * SUBPIXEL, b0 * SUBPIXEL, a0 * (ox - X1) + b0 * (oy - Y1),
            a1 * SUBPIXEL, b1 * SUBPIXEL, a1 * (ox - X2) + b1 * (oy - Y2),
            a2 * SUBPIXEL, b2 * SUBPIXEL, a2 * (ox - X0) + b2 * (oy - Y0))


@kernel
def _ortho_depth(depth_a, depth_b, z0, z1, z2, q0, q1, q2, inv_s):
    """An orthographic camera's distance along the view axis: the affine z/w (w = 1, so
    q_k = e_k) mapped back by ``depth_a``, ``depth_b``."""
    return depth_a * ((q0 * z0 + q1 * z1 + q2 * z2) * inv_s) + depth_b


@kernel
def _depths_from_z(packed, i0, i1):
    """Depth of batch fragments i0 .. i1-1 (multisampled: those at the centre) from the
    raster pass's z/w at the pixel centre, for flat and unlit objects (in the
    constant-colour paths they need no barycentrics otherwise): orthographic
    ``depth_a * z + depth_b``; perspective clip w = ``depth_a / (z + depth_b)``, as
    z/w = -P22 + P23 / w at every point in view. The raster's z/w is the barycentric mean
    of the corners' with exact integer weights, so z + P22 is exact to a few 1e-16; where
    it is below 1e-6 of P22 (beyond ~2e5 near-distances) the relative error could pass
    1e-9, and the depth is the barycentric one (``_barycentrics``' arithmetic). Per
    fragment, not per run: the barycentric depth per run cost a quarter of the flat
    bunny's shade pass at 512x512."""
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    frag, zbuf, depth, slots = tv.frag, tv.zbuf, tv.depth, bins.bins
    cap, start = np.uint64(tv.cap), np.uint64(tv.start)
    stride = np.uint64(entry_stride(tv.offsets.shape[0]))
    centre = np.uint64(tv.offsets.shape[0] - 1)        # (the centre is the last entry)
    a, b, ortho = tv.depth_a, tv.depth_b, tv.ortho
    near_enough = 1e-6 * abs(b)
    for idx in range(np.uint64(i0), np.uint64(i1)):
        if tv.samples == 1 or frag[2 * cap + idx] & CENTRE:
            k = np.uint64(frag[idx])
            d, exact = _depth_from_z(zbuf[k * stride + centre], ortho, a, b, near_enough)
            if not exact:
                t = np.uint64(slots[start + np.uint64(frag[cap + idx])])
                d = _exact_depth(t, k, np.int64(tv.x0), np.int64(tv.y0), pieces.x,
                                 pieces.y, pieces.invw, pieces.area)
            depth[k] = d


@inline_kernel
def _depth_from_z(z, ortho, a, b, near_enough):
    """(depth, whether it is exact enough) from the raster's z/w at a pixel centre (see
    ``_depths_from_z``); when not, the caller takes ``_exact_depth``."""
    if ortho:
        return a * z + b, True
    d = z + b
    return a / d, abs(d) >= near_enough


@inline_kernel
def _exact_depth(t, k, x0, y0, px, py, pinvw, parea):
    """Clip w of piece t at the centre of tile pixel k of the tile at (x0, y0), as
    ``_barycentrics`` (the same exact edge functions, weights and division)."""
    sx = (x0 + np.int64(k % np.uint64(TILE_SIZE))) * SUBPIXEL + HALF_SUBPIXEL
    sy = (y0 + np.int64(k // np.uint64(TILE_SIZE))) * SUBPIXEL + HALF_SUBPIXEL
    X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
    Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
    q0 = np.float64((Y1 - Y2) * (sx - X1) + (X2 - X1) * (sy - Y1)) * np.float64(pinvw[t, 0])
    q1 = np.float64((Y2 - Y0) * (sx - X2) + (X0 - X2) * (sy - Y2)) * np.float64(pinvw[t, 1])
    q2 = np.float64((Y0 - Y1) * (sx - X0) + (X1 - X0) * (sy - Y0)) * np.float64(pinvw[t, 2])
    return np.float64(parea[t]) * (1.0 / (q0 + q1 + q2))


@kernel
def _barycentrics_ms(packed, i0, i1, want_depth):
    """``_barycentrics`` for multisampled fragments (batch fragments i0 .. i1-1, run by
    run): at the pixel centre (the same arithmetic) when the piece covers it, else at the
    mean position of the samples it covers (the centre's exact edge functions plus the
    mean offset's share, in float64). Depth only for fragments at the centre (the
    pixel's depth is the centre's). ``packed``: the shade pass's ``pack_local`` (see
    ``_shade_runs``). Every array is taken out of the bundles once and the runs walked
    here, as in ``_barycentrics`` (a run body given the bundles counted references on
    each of their arrays per run: 1.5% of a teapot 4x frame's samples)."""
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    frag, vis, offsets, w, depth = tv.frag, tv.vis, tv.offsets, tv.batch, tv.depth
    slots = bins.bins
    px, py, pz, pinvw, parea = pieces.x, pieces.y, pieces.z, pieces.invw, pieces.area
    bary_index, clip_bary = pieces.bary_index, pieces.clip_bary
    cap, start = np.uint64(tv.cap), np.uint64(tv.start)
    x0, y0 = np.int64(tv.x0), np.int64(tv.y0)
    ortho, depth_a, depth_b = tv.ortho, tv.depth_a, tv.depth_b
    samples = np.uint64(tv.samples)
    stride = np.uint64(entry_stride(tv.offsets.shape[0]))
    r = i0
    while r < i1:
        slot = frag[cap + np.uint64(r)]                 # (``_next_run``, as above)
        e = r + 1
        while e < i1 and frag[cap + np.uint64(e)] == slot:
            e += 1
        t = np.uint64(slots[start + np.uint64(slot)])
        X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
        Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
        a0, a1, a2 = np.float64(Y1 - Y2), np.float64(Y2 - Y0), np.float64(Y0 - Y1)
        c0, c1, c2 = np.float64(X2 - X1), np.float64(X0 - X2), np.float64(X1 - X0)
        w0, w1, w2 = np.float64(pinvw[t, 0]), np.float64(pinvw[t, 1]), np.float64(pinvw[t, 2])
        bi = bary_index[t]                              # (``source_map``)
        swapped, clipped = bi == CORNERS_SWAPPED, bi >= 0
        ub = np.uint64(max(bi, 0))
        m = clip_matrix(clip_bary, ub) if clipped else _NO_CLIP
        area = np.float64(parea[t])
        at = np.uint64(r - i0)
        for idx in range(np.uint64(r), np.uint64(e)):
            k = np.uint64(frag[idx])
            info = frag[2 * cap + idx]
            sx = np.int64(x0 + k % TILE_SIZE) * SUBPIXEL + HALF_SUBPIXEL
            sy = np.int64(y0 + k // TILE_SIZE) * SUBPIXEL + HALF_SUBPIXEL
            f0 = np.float64((Y1 - Y2) * (sx - X1) + (X2 - X1) * (sy - Y1))
            f1 = np.float64((Y2 - Y0) * (sx - X2) + (X0 - X2) * (sy - Y2))
            f2 = np.float64((Y0 - Y1) * (sx - X0) + (X1 - X0) * (sy - Y0))
            if not info & CENTRE:
                sum_x = sum_y = 0
                for s_ in range(samples):
                    if vis[k * stride + s_] == slot:
                        sum_x += offsets[s_, 0]
                        sum_y += offsets[s_, 1]
                count = np.float64(info & _COUNT)
                dx, dy = np.float64(sum_x) / count, np.float64(sum_y) / count
                f0 = f0 + a0 * dx + c0 * dy
                f1 = f1 + a1 * dx + c1 * dy
                f2 = f2 + a2 * dx + c2 * dy
            q0, q1, q2 = f0 * w0, f1 * w1, f2 * w2
            inv_s = 1.0 / (q0 + q1 + q2)
            b0, b1, b2 = in_source(q0, q1, q2, inv_s, swapped, clipped, m)
            w[B0 + at], w[B1 + at], w[B2 + at], w[INV_S + at] = b0, b1, b2, inv_s
            if want_depth and info & CENTRE:
                if ortho:
                    depth[k] = _ortho_depth(depth_a, depth_b, pz[t, 0], pz[t, 1], pz[t, 2],
                                            q0, q1, q2, inv_s)
                else:
                    depth[k] = area * inv_s
            at += np.uint64(1)
        r = e


#: Multisampling's kernels, called by address (``call_table``): compiled only for
#: scenes rendered with several samples per pixel.
call_gather_samples = address_caller(_gather_samples, returns=types.uint64)
call_barycentrics_ms = address_caller(_barycentrics_ms)


@inline_kernel
def _bary(packed, i0, i1, want_depth, tv, calls):
    """Barycentrics (and depth if wanted) of batch fragments i0 .. i1-1: one call per
    batch (each call unpacks the bundles: a few dozen reference counts)."""
    if tv.samples > 1:
        call_barycentrics_ms(calls[BARYCENTRICS_MS], (packed, np.int64(i0), np.int64(i1),
                                                      want_depth))
    else:
        _barycentrics(packed, np.int64(i0), np.int64(i1), want_depth)


@inline_kernel
def _next_run(r, i1, frag, cap, start, slots, face):
    """The run of fragments r .. e-1 (e <= i1) of one piece (``frag``: the tile's sorted
    fragments, rows of ``cap``; ``slots``: the bins, the tile's from ``start``): returns e,
    the piece and its source face."""
    slot = frag[cap + np.uint64(r)]
    e = r + 1
    while e < i1 and frag[cap + np.uint64(e)] == slot:
        e += 1
    t = np.uint64(slots[start + np.uint64(slot)])
    return e, t, np.uint64(face[t])


@kernel
def _shade_runs(i0, i1, o, has_t, prelit, colors, packed):
    """Per run of one piece in batch fragments i0 .. i1-1 of object o: barycentrics, T,
    flat/Gouraud A and S, the interpolated surface where needed, and the ids; then the
    base colour texture for the whole batch (its UVs came run by run). ``packed``:
    ``scheduling.pack_local`` of (tv, bins, pieces, surface, shading, wants, calls); the
    optional bundles stay arguments (Numba prunes the code of one that is None only when
    it is an argument)."""
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    surface, shading = unpack_field(packed, 3), unpack_field(packed, 4)
    wants, calls = unpack_field(packed, 5), unpack_field(packed, 6)
    frag, cap, start, slots, face = (tv.frag, np.uint64(tv.cap), np.uint64(tv.start), bins.bins,
                                      pieces.face)
    ids, face_local = tv.ids, surface.face_local
    modes = shading.modes
    mode = modes[o, MODE_SHADING]
    # Flat and Gouraud lighting is prelit without the lights that have shadows: their
    # terms are added per run, times the visibility at each fragment.
    shadowed = shading.shadow_maps.shape[0] > 0 and (mode == FLAT or mode == GOURAUD)
    # Gouraud and unlit colours need no surface point; their normal buffer needs the
    # normal (and, two-sided, the point: the flip toward the eye).
    need_normal = wants.normal and mode != FLAT
    need_surface = mode == PHONG or shadowed or (need_normal and modes[o, MODE_TWO_SIDED])
    # Flat and unlit colours without T do not depend on where in the face a pixel is;
    # their depth is the constant-colour paths' (from z/w), whichever way they are shaded
    # (an unlit object takes those paths only when no normal is wanted).
    z_depth = wants.depth and (mode == FLAT or mode == UNLIT)
    need_bary = (need_surface or need_normal or has_t or (wants.depth and not z_depth)
                 or mode == GOURAUD)
    textured = mapped = False
    if colors is not None:
        textured = colors.tex_params[o, P_LEVELS] > 0
        mapped = mode == PHONG and colors.tex_params[o, P_NORMAL_LEVELS] > 0
    w = tv.batch
    if need_bary:
        _bary(packed, i0, i1, wants.depth and not z_depth, tv, calls)
    if z_depth:
        _depths_from_z(packed, i0, i1)
    r = i0
    while r < i1:
        e, t, f = _next_run(r, i1, frag, cap, start, slots, face)
        first, m = r - i0, e - r
        if colors is not None:
            if modes[o, MODE_COLORS] & VERTEX_COLORS:
                vertex_colors_run(f, first, m, surface.faces, colors.vertex_colors, w)
            if modes[o, MODE_COLORS] & FACE_COLORS:
                face_colors_run(f, first, m, colors.face_colors, w)
            if textured or mapped:
                uv_run(f, first, m, surface.faces, colors.uv, uv_gradients(t, pieces), w)
        if need_surface:
            interpolate_surface(f, first, m, surface.faces, surface.world, surface.normal,
                                modes[o, MODE_TWO_SIDED], shading.eye, w)
            if colors is not None:
                if mapped:
                    normal_map_run(f, first, m, o, surface.faces, surface.normal, colors, w)
        elif need_normal:
            interpolate_normal(f, first, m, surface.faces, surface.normal, w)
        if prelit is not None:
            if mode == FLAT:
                flat_run(f, first, m, prelit.face_a, prelit.face_s, w)
                if wants.normal:
                    for k in range(np.uint64(first), np.uint64(first + m)):
                        w[NX + k] = prelit.face_n[f, 0]
                        w[NY + k] = prelit.face_n[f, 1]
                        w[NZ + k] = prelit.face_n[f, 2]
            elif mode == GOURAUD:
                gouraud_run(f, first, m, surface.faces, prelit.vert_a, prelit.vert_s, w)
            if shadowed:
                lights = shading.lights
                for li in range(lights.shape[0]):
                    if lights[li, 16] >= 0.0:
                        call_shadowed_light_run(calls[SHADOWED_RUN], (
                            np.uint64(f), np.int64(first), np.int64(m), np.int64(li),
                            mode == FLAT, surface.faces, surface.world, surface.normal,
                            prelit.face_n, np.int32(modes[o, MODE_TWO_SIDED]), shading.eye,
                            lights, shading.zero3, shading.materials, np.int64(o),
                            np.int32(modes[o, MODE_ILLUMINATION]), shading.shadow_maps,
                            shading.shadow_depth, w))
        _store_ids(r, e, o, face_local[f], frag, ids, cap, tv.samples, wants.object_id,
                   wants.face_id)
        r = e
    if textured:                # one object, one texture: the whole batch at once
        texture_run(0, i1 - i0, o, colors, w)


@inline_kernel
def _store_ids(r0, r1, o, local, frag, ids, cap, samples, want_object, want_face):
    """Object and face ids of fragments r0 .. r1-1 (``frag``: the tile's sorted fragments,
    rows of ``cap``), if wanted (multisampled: of those at the centre). Arrays, not the
    tile views: called per run, an inlined helper reference-counts every array it is
    given."""
    if samples > 1:
        if want_object or want_face:
            cap2 = np.uint64(2 * cap)
            for idx in range(np.uint64(r0), np.uint64(r1)):
                if frag[cap2 + idx] & CENTRE:
                    k = np.uint64(frag[idx])
                    if want_object:
                        ids[k] = o
                    if want_face:
                        ids[_TP + k] = local
        return
    if want_object:
        for idx in range(np.uint64(r0), np.uint64(r1)):
            ids[np.uint64(frag[idx])] = o
    if want_face:
        for idx in range(np.uint64(r0), np.uint64(r1)):
            ids[_TP + np.uint64(frag[idx])] = local


@kernel
def _constant_runs(i0, i1, o, prelit, packed):
    """Flat or unlit fragments i0 .. i1-1 of object o without T: one colour (and normal)
    per piece, computed once per run and stored straight into the tile scratch. The
    values are those of the general path (A + S of the face, or kd). ``packed``: as
    ``_shade_runs``'s. Multisampled (one sample: ``_constant_pixels``)."""
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    surface, shading, wants = unpack_field(packed, 3), unpack_field(packed, 4), unpack_field(
        packed, 5)
    frag, cap, start, slots, face = (tv.frag, np.uint64(tv.cap), np.uint64(tv.start), bins.bins,
                                      pieces.face)
    ids, face_local = tv.ids, surface.face_local
    mode, materials = shading.modes[o, MODE_SHADING], shading.materials
    lit = mode == FLAT
    if prelit is not None:
        face_a, face_s, face_n = prelit.face_a, prelit.face_s, prelit.face_n
    if wants.depth:
        _depths_from_z(packed, i0, i1)
    r = i0
    while r < i1:
        e, t, f = _next_run(r, i1, frag, cap, start, slots, face)
        cr, cg, cb = materials[o, 0], materials[o, 1], materials[o, 2]     # unlit: kd
        nx = ny = nz = 0.0
        if prelit is not None:
            if lit:
                cr, cg, cb, nx, ny, nz = _lit_colour(f, face_a, face_s, face_n)
        _add_constant(r, e, cr, cg, cb, nx, ny, nz, wants.normal and mode == FLAT, tv)
        _store_ids(r, e, o, face_local[f], frag, ids, cap, tv.samples, wants.object_id,
                   wants.face_id)
        r = e


@inline_kernel
def _lit_colour(f, face_a, face_s, face_n):
    """A + S and the normal of face f of a flat object (``light_faces``' arrays, taken
    out of the prelit bundle once per call of the caller: per run, a helper given the
    bundle counted references on its arrays each time)."""
    return (np.float64(face_a[f, 0]) + np.float64(face_s[f, 0]),
            np.float64(face_a[f, 1]) + np.float64(face_s[f, 1]),
            np.float64(face_a[f, 2]) + np.float64(face_s[f, 2]),
            face_n[f, 0], face_n[f, 1], face_n[f, 2])


@kernel
def _constant_pixels(src, n, n_slots, prelit, packed):
    """One sample per pixel, before the sort: the gathered fragments 0 .. n-1 of ``src``
    (pixels and slots, scan order) of objects whose pieces are each one colour
    (``Shading.constant``) get their colour, normal, ids and depth here, the values of
    ``_constant_runs`` (A + S of the face, or kd); the others move to the front of
    ``src``, in order, for the sort and the batches. Returns how many are left.

    Each slot's values are found at its first fragment and kept in a table, so every
    fragment is a copy, in scan order: sorted and walked run by run, these fragments
    cost about three times as much (teddy, flat, 1920x1080: the sort and the runs were
    two thirds of the shade pass). ``packed``: as ``_shade_runs``'s."""
    tv, bins, pieces = unpack_field(packed, 0), unpack_field(packed, 1), unpack_field(packed, 2)
    surface, shading, wants = unpack_field(packed, 3), unpack_field(packed, 4), unpack_field(
        packed, 5)
    constant = shading.constant
    if constant.shape[0] == 0:
        return np.uint64(n)
    cap, start = np.uint64(tv.cap), np.uint64(tv.start)
    slots, face, face_object, face_local = bins.bins, pieces.face, surface.face_object, \
        surface.face_local
    modes, materials = shading.modes, shading.materials
    color, normal, ids, depth, zbuf = tv.color, tv.normal, tv.ids, tv.depth, tv.zbuf
    want_normal, want_depth = wants.normal, wants.depth
    want_object, want_face = wants.object_id, wants.face_id
    if prelit is not None:
        face_a, face_s, face_n = prelit.face_a, prelit.face_s, prelit.face_n
    ortho, a, b = tv.ortho, tv.depth_a, tv.depth_b
    near_enough = 1e-6 * abs(b)
    # per slot: its state (0 not yet seen, 1 constant, -1 not), zeroed; and 8 words, only
    # for the slots seen: object, face id, colour and normal (float32). (A dense mesh's
    # tile has more slots than pixels: zeroing a state inside each slot's row touched
    # every line of the table.)
    eight, three = np.uint64(8), np.uint64(3)
    states = np.zeros(n_slots, np.int8)
    table = np.empty(8 * n_slots, np.int32)
    values = table.view(np.float32)
    left = np.uint64(0)
    for i in range(np.uint64(n)):
        k, slot = np.uint64(src[i]), src[cap + i]
        row = eight * np.uint64(slot)
        state = states[np.uint64(slot)]
        if state == 0:
            f = np.uint64(face[np.uint64(slots[start + np.uint64(slot)])])
            o = face_object[f]
            state = -1
            if constant[o] != 0:
                state = 1
                cr, cg, cb = materials[o, 0], materials[o, 1], materials[o, 2]  # unlit: kd
                nx = ny = nz = np.float32(0.0)
                if prelit is not None:
                    if modes[o, MODE_SHADING] == FLAT:
                        cr, cg, cb, nx, ny, nz = _lit_colour(f, face_a, face_s, face_n)
                table[row] = o
                table[row + np.uint64(1)] = face_local[f]
                values[row + np.uint64(2)] = np.float32(cr)
                values[row + np.uint64(3)] = np.float32(cg)
                values[row + np.uint64(4)] = np.float32(cb)
                values[row + np.uint64(5)] = nx
                values[row + np.uint64(6)] = ny
                values[row + np.uint64(7)] = nz
            states[np.uint64(slot)] = state
        if state < 0:
            src[left], src[cap + left] = src[i], slot
            left += np.uint64(1)
            continue
        p = three * k
        color[p] = values[row + np.uint64(2)]
        color[p + np.uint64(1)] = values[row + np.uint64(3)]
        color[p + np.uint64(2)] = values[row + np.uint64(4)]
        if want_normal:
            normal[p] = values[row + np.uint64(5)]
            normal[p + np.uint64(1)] = values[row + np.uint64(6)]
            normal[p + np.uint64(2)] = values[row + np.uint64(7)]
        if want_object:
            ids[k] = table[row]
        if want_face:
            ids[_TP + k] = table[row + np.uint64(1)]
        if want_depth:
            d, exact = _depth_from_z(zbuf[k], ortho, a, b, near_enough)
            if not exact:
                t = np.uint64(slots[start + np.uint64(slot)])
                d = _exact_depth(t, k, np.int64(tv.x0), np.int64(tv.y0), pieces.x, pieces.y,
                                 pieces.invw, pieces.area)
            depth[k] = d
    return left                         # (uint64, as the count it replaces: mixed with
                                        # int64, Numba compares the two as floats)


@kernel
def _clamp(c):
    return min(max(c, 0.0), 1.0)


@inline_kernel
def _add_constant(r0, r1, cr, cg, cb, nx, ny, nz, want_normal, tv):
    """Multisampled constant colour: add each fragment's share of the clamped colour."""
    cap2 = np.uint64(2 * tv.cap)
    three = np.uint64(3)
    inv = 1.0 / tv.samples
    cr, cg, cb = _clamp(cr), _clamp(cg), _clamp(cb)
    for idx in range(np.uint64(r0), np.uint64(r1)):
        info = tv.frag[cap2 + idx]
        share = np.float64(info & _COUNT) * inv
        p = three * np.uint64(tv.frag[idx])
        one, two = np.uint64(1), np.uint64(2)
        tv.color[p] += np.float32(share * cr)
        tv.color[p + one] += np.float32(share * cg)
        tv.color[p + two] += np.float32(share * cb)
        if want_normal and info & CENTRE:
            tv.normal[p], tv.normal[p + one], tv.normal[p + two] = nx, ny, nz


@kernel
def _add_batch(i0, n, packed, has_t, want_normal):
    """Multisampled ``_store``: add each fragment's share of its clamped colour; the
    normal of the fragments at the centre. ``packed``: as ``_barycentrics_ms``'s."""
    tv = unpack_field(packed, 0)
    w = tv.batch
    cap2 = np.uint64(2 * tv.cap)
    inv = 1.0 / tv.samples
    for k in range(np.uint64(n)):
        idx = np.uint64(i0) + k
        info = tv.frag[cap2 + idx]
        share = np.float64(info & _COUNT) * inv
        p = np.uint64(3) * np.uint64(tv.frag[idx])
        if has_t:
            cr = w[TR + k] * w[AR + k] + w[SR + k]
            cg = w[TG + k] * w[AG + k] + w[SG + k]
            cb = w[TB + k] * w[AB + k] + w[SB + k]
        else:
            cr = w[AR + k] + w[SR + k]
            cg = w[AG + k] + w[SG + k]
            cb = w[AB + k] + w[SB + k]
        one, two = np.uint64(1), np.uint64(2)
        tv.color[p] += np.float32(share * _clamp(cr))
        tv.color[p + one] += np.float32(share * _clamp(cg))
        tv.color[p + two] += np.float32(share * _clamp(cb))
        if want_normal and info & CENTRE:
            tv.normal[p] = w[NX + k]
            tv.normal[p + one] = w[NY + k]
            tv.normal[p + two] = w[NZ + k]


call_add_batch = address_caller(_add_batch)


@inline_kernel
def _store(i0, n, tv, has_t, want_normal):
    """Colour ``T*A + S`` (``A + S`` when no object has a T factor: the same value) and
    the normal of batch fragments 0 .. n-1 into the tile scratch at their pixels. One
    loop per output, unsigned indices throughout (a signed ``p + 1`` gets a wraparound
    check per store)."""
    w, frag, color = tv.batch, tv.frag, tv.color
    one, two, three = np.uint64(1), np.uint64(2), np.uint64(3)
    first = np.uint64(i0)
    if has_t:
        for k in range(np.uint64(n)):
            p = three * np.uint64(np.uint32(frag[first + k]))
            color[p] = w[TR + k] * w[AR + k] + w[SR + k]
            color[p + one] = w[TG + k] * w[AG + k] + w[SG + k]
            color[p + two] = w[TB + k] * w[AB + k] + w[SB + k]
    else:
        for k in range(np.uint64(n)):
            p = three * np.uint64(np.uint32(frag[first + k]))
            color[p] = w[AR + k] + w[SR + k]
            color[p + one] = w[AG + k] + w[SG + k]
            color[p + two] = w[AB + k] + w[SB + k]
    if want_normal:
        normal = tv.normal
        for k in range(np.uint64(n)):
            p = three * np.uint64(np.uint32(frag[first + k]))
            normal[p] = w[NX + k]
            normal[p + one] = w[NY + k]
            normal[p + two] = w[NZ + k]


@kernel
def _sort_by_slot(src, dst, n, cap, with_info, n_slots):
    """Counting sort of fragments 0 .. n-1 (rows of ``cap``: pixel, slot, info) by slot,
    stable, from ``src`` into ``dst``: a piece's fragments become one run (its face data
    loaded once), and slots in submission order keep objects together.

    Fragments come in scan order, so a large triangle's are runs of one slot along each
    row. Counted and moved one fragment at a time, each costs a load and a store of its
    slot's counter (~1.6 ns a fragment whatever the runs, one thread: the sort cost as
    much as the barycentrics on teddy at 1920x1080); when runs are long, whole runs are
    counted and copied instead (~0.8 ns at 16 or more). A vectorised count of the slot
    changes decides."""
    first = np.zeros(n_slots + 1, np.int64)
    cap, n = np.uint64(cap), np.uint64(n)
    changes = 0
    for i in range(np.uint64(1), n):
        changes += src[cap + i] != src[cap + i - np.uint64(1)]
    if n >= np.uint64(_LONG_RUNS * (changes + 1)):
        _sort_runs(src, dst, n, cap, with_info, first)
        return
    one = np.uint64(1)      # (slots as unsigned indices: no wraparound check per access)
    for i in range(n):
        first[np.uint64(src[cap + i]) + one] += 1
    for k in range(n_slots):
        first[k + 1] += first[k]
    for i in range(n):
        slot = np.uint64(src[cap + i])
        at = np.uint64(first[slot])
        first[slot] += 1
        dst[at], dst[cap + at] = src[i], src[cap + i]
        if with_info:
            dst[np.uint64(2) * cap + at] = src[np.uint64(2) * cap + i]


#: Fragments per run (on average, in scan order) from which ``_sort_by_slot`` moves runs.
_LONG_RUNS = 8


@inline_kernel
def _sort_runs(src, dst, n, cap, with_info, first):
    """``_sort_by_slot`` run by run (``first``: zeros, one more than the slots): the runs
    found and counted in one walk, then each copied to its slot's place. Called once
    per tile."""
    starts = np.empty(n + np.uint64(1), np.uint32)
    runs = np.uint64(0)
    i = np.uint64(0)
    while i < n:
        slot = src[cap + i]
        j = i + np.uint64(1)
        while j < n and src[cap + j] == slot:
            j += np.uint64(1)
        first[slot + 1] += np.int64(j - i)
        starts[runs] = i
        runs += np.uint64(1)
        i = j
    starts[runs] = n
    for k in range(first.shape[0] - 1):
        first[k + 1] += first[k]
    for r in range(runs):
        i, j = np.uint64(starts[r]), np.uint64(starts[r + np.uint64(1)])
        slot = src[cap + i]
        at = np.uint64(first[slot])
        first[slot] += np.int64(j - i)
        for q in range(j - i):
            dst[at + q], dst[cap + at + q] = src[i + q], slot
        if with_info:
            for q in range(j - i):
                dst[2 * cap + at + q] = src[2 * cap + i + q]


@inline_kernel
def _object_of(i, tv, bins, pieces, surface):
    slot = tv.frag[np.uint64(tv.cap) + np.uint64(i)]
    t = np.uint64(bins.bins[np.uint64(tv.start + slot)])
    return surface.face_object[np.uint64(pieces.face[t])]


@kernel
def shade_tile(tile, tiles_x, used, bins, pieces, surface, shading, prelit, colors, wants,
               scratch, tid, offsets, calls):
    """Shade pass of one tile, after ``tile_raster.raster_tile`` filled ``scratch.vis``.

    Parameters
    ----------
    tile, tiles_x : int
    used : (ux0, uy0, ux1, uy1)
        The used rectangle from ``tile_raster.raster_tile``.
    bins, pieces, surface, shading : rasterizer.bundles
    prelit, colors : rasterizer.bundles or None
        None when no object of the scene needs them (their code is compiled out).
    wants : rasterizer.bundles.Wants
    scratch : rasterizer.bundles.Scratch
        Reads row ``tid`` of ``vis``; writes that row of ``color``, ``normal``, ``depth``
        and ``ids`` at every covered pixel (other pixels are left as they were).
    tid : int
        This thread's row.
    offsets : (R, 2) int64
        The raster pass's offsets (``rasterizer.conventions.raster_offsets``).
    calls : (N_CALLS,) int64
        Addresses of the optional kernels (``call_table``).
    """
    start = bins.tile_start[tile]
    samples = offsets.shape[0] - 1 if offsets.shape[0] > 1 else 1
    frag = scratch.frag[tid]
    cap = frag.shape[0] // 6
    dm = shading.depth_map
    gathered = TileViews((tile % tiles_x) * TILE_SIZE, (tile // tiles_x) * TILE_SIZE, start,
                         samples, cap, dm[0] != 0.0, dm[1], dm[2], offsets, scratch.vis[tid],
                         scratch.zbuf[tid], frag[:3 * cap], scratch.batch[tid],
                         scratch.color[tid], scratch.normal[tid], scratch.depth[tid],
                         scratch.ids[tid], scratch.coverage[tid])
    if samples > 1:
        n_frag = call_gather_samples(calls[GATHER_SAMPLES], (gathered, used, wants.coverage))
    else:
        n_frag = _gather_fragments(gathered.vis, used, gathered.x0, gathered.y0,
                                   gathered.frag, gathered.coverage, wants.coverage)
    tv = TileViews(gathered.x0, gathered.y0, start, samples, cap, gathered.ortho,
                   gathered.depth_a, gathered.depth_b, offsets, gathered.vis, gathered.zbuf,
                   frag[3 * cap:], gathered.batch, gathered.color, gathered.normal,
                   gathered.depth, gathered.ids, gathered.coverage)
    # what the per-batch kernels take, stored once (not written out again per call)
    packed = pack_local((tv, bins, pieces, surface, shading, wants, calls))
    n_slots = bins.tile_start[tile + 1] - start
    if samples == 1:                    # one colour per piece: no sort, no batches
        n_frag = _constant_pixels(gathered.frag, n_frag, n_slots, prelit, packed)
    _sort_by_slot(gathered.frag, tv.frag, n_frag, cap, samples > 1, n_slots)
    cap = np.uint64(tv.cap)
    i = np.uint64(0)
    while i < n_frag:
        slot = tv.frag[cap + i]
        o = _object_of(i, tv, bins, pieces, surface)
        j = i + np.uint64(1)
        while j < n_frag and j - i < BATCH:
            s = tv.frag[cap + j]
            if s != slot:                   # a new piece: same object?
                if _object_of(j, tv, bins, pieces, surface) != o:
                    break
                slot = s
            j += np.uint64(1)
        n = np.int64(j - i)
        has_t = False
        if colors is not None:
            has_t = shading.modes[o, MODE_COLORS] != 0 or colors.tex_params[o, P_LEVELS] > 0
        mode = shading.modes[o, MODE_SHADING]
        # one colour per piece (multisampled: at one sample _constant_pixels took them)
        if shading.constant.shape[0] > 0 and shading.constant[o] != 0:
            _constant_runs(np.int64(i), np.int64(j), o, prelit, packed)
            i = j
            continue
        if has_t:
            reset_t(n, tv.batch)
        _shade_runs(np.int64(i), np.int64(j), o, has_t, prelit, colors, packed)
        if mode == PHONG:
            call_illuminate_batch(calls[ILLUMINATE], (
                np.int64(n), np.int64(o), shading.lights, shading.ambient, shading.materials,
                np.int32(shading.modes[o, MODE_ILLUMINATION]), tv.batch, shading.shadow_maps,
                shading.shadow_depth, np.int64(calls[SHADOW_ROW])))
        elif mode == UNLIT:
            unlit_batch(n, o, shading.materials, tv.batch)
        if samples > 1:
            call_add_batch(calls[ADD_BATCH], (np.int64(i), n, packed, has_t, wants.normal))
        else:
            _store(np.int64(i), n, tv, has_t, wants.normal)
        i = j


def call_table(bins, pieces, surface, shading, prelit, wants, offsets, row, shadows,
               multisampled, hook=None):
    """A ``calls`` table (``rasterizer.bundles``: (N_CALLS,) int64) with the addresses of
    the shade pass's optional kernels this scene needs, zeros elsewhere.

    Parameters
    ----------
    bins, pieces, surface, shading, prelit, wants : rasterizer.bundles
        The frame's (``prelit`` may be None); only their types matter.
    offsets : (R, 2) int64
    row : dict
        Numba type of one thread's row of each field of ``rasterizer.bundles.Scratch``.
    shadows, multisampled : bool
        Whether any light has a shadow map; whether there are several samples per pixel.
    hook : callable, optional
        Passed to every ``shading._calls.kernel_address`` (``rasterizer.compile_ahead``).
    """
    calls = np.zeros(N_CALLS, np.int64)
    i64, i32, typeof = types.int64, types.int32, numba.typeof
    lights, maps, depth = (typeof(shading.lights), typeof(shading.shadow_maps),
                           typeof(shading.shadow_depth))
    calls[ILLUMINATE] = kernel_address(illuminate_batch, (
        i64, i64, lights, typeof(shading.ambient), typeof(shading.materials), i32,
        row["batch"], maps, depth, i64), hook)
    if shadows:
        calls[SHADOW_ROW] = kernel_address(shadow_row, (i64, i64, i64, lights, maps, depth,
                                                        row["batch"]), hook)
        if prelit is not None:
            calls[SHADOWED_RUN] = kernel_address(shadowed_light_run, (
                types.uint64, i64, i64, i64, types.boolean, typeof(surface.faces),
                typeof(surface.world), typeof(surface.normal), typeof(prelit.face_n), i32,
                typeof(shading.eye), lights, typeof(shading.zero3), typeof(shading.materials),
                i64, i32, maps, depth, row["batch"]), hook)
    if multisampled:
        tv = _tile_views_type(bins, shading, offsets, row)
        boolean = types.boolean
        calls[GATHER_SAMPLES] = kernel_address(_gather_samples,
                                               (tv, types.UniTuple(i64, 4), boolean), hook)
        # (what shade_tile packs: pack_local)
        packed = types.CPointer(types.BaseTuple.from_types(
            (tv, typeof(bins), typeof(pieces), typeof(surface), typeof(shading), typeof(wants),
             types.int64[::1])))
        calls[BARYCENTRICS_MS] = kernel_address(_barycentrics_ms, (packed, i64, i64, boolean),
                                                hook)
        calls[ADD_BATCH] = kernel_address(_add_batch, (i64, i64, packed, boolean, boolean),
                                          hook)
    return calls


def _tile_views_type(bins, shading, offsets, row):
    """The Numba type of the ``TileViews`` that ``shade_tile`` builds."""
    index, flag = numba.typeof(bins.tile_start).dtype, types.boolean
    scale = numba.typeof(shading.depth_map).dtype
    fields = (types.int64, types.int64, index, types.int64, types.int64, flag, scale, scale,
              numba.typeof(offsets), row["vis"], row["zbuf"], row["frag"], row["batch"],
              row["color"], row["normal"], row["depth"], row["ids"], row["coverage"])
    return types.BaseTuple.from_types(fields, TileViews)
