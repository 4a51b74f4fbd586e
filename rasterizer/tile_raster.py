"""Stage 5, raster pass: coverage and depth of one tile's pieces, per sample, into the
tile-local visibility buffer (which of the tile's pieces owns each sample).

For every piece of the tile's bin, in submission order: step the three integer edge
functions over its bounding box clipped to the tile (top-left rule as a -1 bias on edges
that are neither top nor left), evaluate them at each sample position, and depth-test with
strict "<" (the earlier piece wins ties). With several samples, z/w at a sample is the
plane's at the pixel centre plus the plane's change over the sample's offset (both
renderers compute it so). The buffers hold R entries per pixel (``raster_offsets``: the
pixel centre alone, or the S samples then the centre), entry s of tile pixel k at
``k * limits.entry_stride(R) + s`` (several samples: padded to whole groups of four).
The visibility buffer stores the piece's *slot* in the bin (0 .. n-1, -1 = nothing): slots
are in submission order, so sorting fragments by slot groups them by object.

Coverage and depth use the same integer and float64 arithmetic as
``rasterizer.reference.rasterize_triangle``. At one sample per pixel, a piece whose edge
functions stay below 2^53 over its box in the tile (all but those reaching far into the
guard band) steps them in float64, which holds those integers exactly: the same values,
without the int64 -> float64 vector conversions that LLVM emits lane by lane where
AVX-512 is missing. Fill rule:
https://learn.microsoft.com/windows/win32/direct3d11/d3d10-graphics-programming-guide-rasterizer-stage-rules

Pieces of an alpha-masked object (``Material(alpha_mode="mask")``) take a plain scalar path
instead: an entry the piece wins by depth is kept only where the texture's alpha at that
entry's own position (the sample, or the centre) is at least the cutoff, so the surface is
simply absent elsewhere (no depth, no ids) and cut-out edges are multisampled too.

Indices in the hot loops are unsigned (``np.uint64``): Numba adds a negative-index
wraparound check to every signed index, which costs a compare per access and stops LLVM
from vectorising.
"""
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL
from rasterizer.interpolation import in_source, source_map, uv_gradients
from rasterizer.limits import ROW_PAD, TILE_SIZE, entry_stride
from shading._simd import data_pointers, lanes_below, load_four, splat
from shading._jit import inline_kernel, kernel
from shading.textures import (BASE_SLOT, P_ALPHA_MASK, P_CUTOFF, P_LEVELS, face_uv,
                              sample_texture, uv_at)

__all__ = ["raster_tile", "raster_depth_tile", "tile_bounds", "exact_in_float64"]


@kernel
def tile_bounds(tile, tiles_x, width, height):
    """Inclusive pixel bounds (x0, y0, x1, y1) of a tile."""
    x0 = (tile % tiles_x) * TILE_SIZE
    y0 = (tile // tiles_x) * TILE_SIZE
    return x0, y0, min(x0 + TILE_SIZE, width) - 1, min(y0 + TILE_SIZE, height) - 1


@kernel
def _top_left_bias(dx, dy):
    """0 for a top or left edge (samples on it are inside), else -1."""
    return 0 if (dy < 0 or (dy == 0 and dx > 0)) else -1


@inline_kernel
def _edges(X, Y, cj0, ci0):
    """A piece's edge functions from its corners (``X``, ``Y``: 1/SUBPIXEL pixel): e_k =
    A_k * (x - Xa) + B_k * (y - Ya) for edge k (opposite vertex k), exact in int64.
    Returns ((A_k), (B_k), (top-left biases), (e_k at the centre of pixel (cj0, ci0))).
    Scalars only: an inlined helper given arrays counts references on them per call."""
    X0, X1, X2 = X
    Y0, Y1, Y2 = Y
    a0, b0 = Y1 - Y2, X2 - X1
    a1, b1 = Y2 - Y0, X0 - X2
    a2, b2 = Y0 - Y1, X1 - X0
    sx = np.int64(cj0) * SUBPIXEL + HALF_SUBPIXEL
    sy = np.int64(ci0) * SUBPIXEL + HALF_SUBPIXEL
    return ((a0, a1, a2), (b0, b1, b2),
            (_top_left_bias(b0, -a0), _top_left_bias(b1, -a1), _top_left_bias(b2, -a2)),
            (a0 * (sx - X1) + b0 * (sy - Y1), a1 * (sx - X2) + b1 * (sy - Y2),
             a2 * (sx - X0) + b2 * (sy - Y0)))


@kernel
def _raster_centres(start, n, bins, pieces, masks, box, offsets, zbuf, vis):
    """One sample per pixel: depth-test bin entries start .. start + n - 1 (bin slots 0 ..
    n - 1) in order at the pixel centres of their bounding boxes within the tile ``box``
    (x0, y0, x1, y1), a row four pixels at a time.

    One call per tile, the per-piece code written out in its loop: as an inlined helper
    called per piece, its array arguments were reference-counted at every call (twelve
    atomic updates per piece; the raster pass of the bunny at 1920x1080, every tile on
    one thread, 4.6-4.75 -> 3.6 ms without them). A box wider than ``_SPAN_MIN`` is
    tested per row from the first to the last column its edges may cover: the teddy's
    boxes at 1920x1080 hold 5.8 pixels for each it shows (its pass on one thread
    2.84 -> 2.45 ms, the teapot's 2.25 -> 2.12; narrower boxes gain less than the span
    costs)."""
    x0, y0, x1, y1 = box
    slots, bbox, px, py, pz, parea = bins.bins, pieces.bbox, pieces.x, pieces.y, pieces.z, \
        pieces.area
    for slot in range(n):
        t = np.uint64(slots[np.uint64(start + slot)])
        if masks is not None and _masked(t, pieces, masks):
            _raster_masked(t, np.int32(slot), pieces, masks, box, offsets, zbuf, vis)
            continue
        cj0, cj1 = max(bbox[t, 0], x0), min(bbox[t, 1], x1)
        ci0, ci1 = max(bbox[t, 2], y0), min(bbox[t, 3], y1)
        if cj0 > cj1 or ci0 > ci1:
            continue
        a, b, biases, (r0, r1, r2) = _edges((np.int64(px[t, 0]), np.int64(px[t, 1]),
                                             np.int64(px[t, 2])),
                                            (np.int64(py[t, 0]), np.int64(py[t, 1]),
                                             np.int64(py[t, 2])), cj0, ci0)
        steps = (a[0] * SUBPIXEL, a[1] * SUBPIXEL, a[2] * SUBPIXEL)
        plane = (np.float64(pz[t, 0]), np.float64(pz[t, 1]), np.float64(pz[t, 2]),
                 1.0 / np.float64(parea[t]))
        base = np.uint64((ci0 - y0) * TILE_SIZE + (cj0 - x0))
        w = np.uint64(cj1 - cj0 + 1)
        if exact_in_float64((r0, r1, r2), steps,
                            (b[0] * SUBPIXEL, b[1] * SUBPIXEL, b[2] * SUBPIXEL),
                            cj1 - cj0 + ROW_PAD, ci1 - ci0):
            # the same values as the int64 loop below, without its conversions
            fsteps = (np.float64(steps[0]), np.float64(steps[1]), np.float64(steps[2]))
            fbiases = (np.float64(biases[0]), np.float64(biases[1]), np.float64(biases[2]))
            if w > np.uint64(_SPAN_MIN):
                # a wide box: each row from the first to the last column its edges may
                # cover, not across the whole box (``_raster_wide``)
                _raster_wide(zbuf, vis, base, w, np.uint64(ci1 - ci0 + 1), (r0, r1, r2),
                             (b[0] * SUBPIXEL, b[1] * SUBPIXEL, b[2] * SUBPIXEL), fsteps,
                             fbiases, plane, np.int32(slot))
                continue
            for i in range(ci1 - ci0 + 1):
                e0, e1, e2 = np.float64(r0), np.float64(r1), np.float64(r2)
                for j in range(np.uint64(0), w, np.uint64(4)):
                    _test_row_four_float(zbuf, vis, base + j, w - j, (e0, e1, e2), fbiases,
                                         fsteps, plane, np.int32(slot))
                    e0 += 4.0 * fsteps[0]
                    e1 += 4.0 * fsteps[1]
                    e2 += 4.0 * fsteps[2]
                base += np.uint64(TILE_SIZE)
                r0 += b[0] * SUBPIXEL
                r1 += b[1] * SUBPIXEL
                r2 += b[2] * SUBPIXEL
            continue
        for i in range(ci1 - ci0 + 1):
            e0, e1, e2 = r0, r1, r2
            for j in range(np.uint64(0), w, np.uint64(4)):
                _test_row_four(zbuf, vis, base + j, w - j, (e0, e1, e2), biases, steps, plane,
                               np.int32(slot))
                e0 += 4 * steps[0]
                e1 += 4 * steps[1]
                e2 += 4 * steps[2]
            base += np.uint64(TILE_SIZE)
            r0 += b[0] * SUBPIXEL
            r1 += b[1] * SUBPIXEL
            r2 += b[2] * SUBPIXEL


@kernel
def _raster_wide(zbuf, vis, base, w, rows, first, row_steps, steps, biases, plane, slot):
    """``_raster_centres``' float64 loop for one piece whose box is wider than
    ``_SPAN_MIN``: each of its ``rows`` rows (``w`` columns from tile pixel ``base``; edge
    functions ``first`` at the box's first pixel, exact int64, changing by ``row_steps``
    per row and by ``steps`` per column) from the first to the last column its edges may
    cover (``_cover_span``). Out of line (called per wide piece, its arrays counted once
    per call): inlined, this loop was compiled again into every variant of the raster
    pass, ~2 s more for ``rasterizer warmup``. (A loop of its own, not bounds made
    optional in the narrow boxes' loop: that made the bunny's and dragon's narrow boxes
    25-35% slower, raster pass alone.)"""
    factors = (_span_factors(steps[0]), _span_factors(steps[1]), _span_factors(steps[2]))
    last = np.float64(w - np.uint64(1))
    r0, r1, r2 = first
    for i in range(rows):
        e0, e1, e2 = np.float64(r0), np.float64(r1), np.float64(r2)
        flo, fhi = _cover_span((e0, e1, e2), biases, factors, last)
        if flo <= fhi:
            lo = np.uint64(np.int64(flo))           # (flo >= 0: floor)
            hi = np.uint64(np.int64(np.ceil(fhi)))
            c = np.float64(np.int64(flo))
            e0, e1, e2 = e0 + c * steps[0], e1 + c * steps[1], e2 + c * steps[2]
            for j in range(lo, hi + np.uint64(1), np.uint64(4)):
                _test_row_four_float(zbuf, vis, base + j, hi + np.uint64(1) - j,
                                     (e0, e1, e2), biases, steps, plane, slot)
                e0 += 4.0 * steps[0]
                e1 += 4.0 * steps[1]
                e2 += 4.0 * steps[2]
        base += np.uint64(TILE_SIZE)
        r0 += row_steps[0]
        r1 += row_steps[1]
        r2 += row_steps[2]


#: Boxes at most this many pixels wide are tested across whole rows; wider ones from
#: each row's first to its last column the piece may cover (``_cover_span``).
_SPAN_MIN = 16


@inline_kernel
def _span_factors(step):
    """(L, H, O) of an edge with ``step`` per column, for ``_cover_span``: an edge whose
    value v grows along the row bounds its first column at -v / step (L = 1 / step, H = 0,
    O = inf), one that falls bounds the last (L = 0, H = 1 / step, O = 0), one parallel
    to the row excludes it all where v < 0 (L huge: -v L is then beyond every column)."""
    if step > 0.0:
        return 1.0 / step, 0.0, np.inf
    if step < 0.0:
        return 0.0, 1.0 / step, 0.0
    return 1e300, 0.0, np.inf


@inline_kernel
def _cover_span(edges, biases, factors, last):
    """The columns lo .. hi (of 0 .. ``last``; lo > hi when none) of a row that may be
    inside all three edges e_k + c * s_k + bias_k >= 0 (``edges``: e_k at column 0, exact
    integers in float64; ``factors``: ``_span_factors`` of each edge). Each edge bounds
    the row at c = -(e_k + bias_k) / s_k, computed with the rounded reciprocal: off by far
    less than a column, so rounding down (up) keeps every inside column, and the vector
    tests decide each one exactly, as across the whole box. Branch-free (an exact integer
    division per edge and row, ``_span``, cost more than it saved at one sample)."""
    (l0, h0, o0), (l1, h1, o1), (l2, h2, o2) = factors
    v0, v1, v2 = edges[0] + biases[0], edges[1] + biases[1], edges[2] + biases[2]
    lo = max(max(0.0, -v0 * l0), max(-v1 * l1, -v2 * l2))
    hi = min(min(last, -v0 * h0 + o0), min(-v1 * h1 + o1, -v2 * h2 + o2))
    return lo, hi


@inline_kernel
def exact_in_float64(first, column_steps, row_steps, columns, rows):
    """Whether three edge functions (``first`` at a pixel; changing by ``column_steps``
    per column and ``row_steps`` per row) stay below 2^53 in magnitude over ``columns``
    more columns and ``rows`` more rows: then float64 holds every value exactly, and
    sums of them and their steps are exact too. Only pieces reaching far into the guard
    band fail (their edges can reach 2^58). Used by the raster pass and
    ``tile_shade._barycentrics``."""
    bound = np.int64(1) << np.int64(53)
    ok = True
    for k in range(3):
        ok &= (abs(first[k]) + abs(column_steps[k]) * columns
               + abs(row_steps[k]) * rows) < bound
    return ok


@kernel
def _raster_samples(start, n, bins, pieces, masks, box, offsets, zbuf, vis, edge_table,
                    depth_table):
    """``_raster_centres`` with several samples (``offsets``) and the centre per pixel.

    Per piece, each sample's share of the edge functions (the top-left bias folded in;
    three rows of S, so a group of samples is one vector load) and of z/w first. Per row,
    only the columns where some sample may be inside are visited (``_span``, exact; a
    test and branch per pixel of the box instead: the teapot's 2x raster pass 7.4 -> 6.1
    ms), and a pixel where every sample is inside needs no coverage test; the rest is
    branch-free (edge pixels have unpredictable coverage): every entry is rewritten,
    with its old value where the piece loses. (The per-piece
    prologue repeats ``_raster_centres``': a shared helper would be given the arrays, and
    per piece that is the reference counting this split removed.)"""
    x0, y0, x1, y1 = box
    slots, bbox, px, py, pz, parea = bins.bins, pieces.bbox, pieces.x, pieces.y, pieces.z, \
        pieces.area
    samples = np.uint64(offsets.shape[0])
    stride = np.uint64(entry_stride(offsets.shape[0]))
    for slot in range(n):
        t = np.uint64(slots[np.uint64(start + slot)])
        if masks is not None and _masked(t, pieces, masks):
            _raster_masked(t, np.int32(slot), pieces, masks, box, offsets, zbuf, vis)
            continue
        cj0, cj1 = max(bbox[t, 0], x0), min(bbox[t, 1], x1)
        ci0, ci1 = max(bbox[t, 2], y0), min(bbox[t, 3], y1)
        if cj0 > cj1 or ci0 > ci1:
            continue
        a, b, biases, (r0, r1, r2) = _edges((np.int64(px[t, 0]), np.int64(px[t, 1]),
                                             np.int64(px[t, 2])),
                                            (np.int64(py[t, 0]), np.int64(py[t, 1]),
                                             np.int64(py[t, 2])), cj0, ci0)
        z0, z1, z2 = pz[t, 0], pz[t, 1], pz[t, 2]
        inv_area = 1.0 / np.float64(parea[t])
        emin0 = emin1 = emin2 = np.int64(2 ** 62)
        emax0 = emax1 = emax2 = -np.int64(2 ** 62)
        for s in range(samples):
            dx, dy = offsets[s, 0], offsets[s, 1]
            d0, d1, d2 = a[0] * dx + b[0] * dy, a[1] * dx + b[1] * dy, a[2] * dx + b[2] * dy
            o0, o1, o2 = d0 + biases[0], d1 + biases[1], d2 + biases[2]
            edge_table[s], edge_table[samples + s], edge_table[np.uint64(2) * samples + s] = o0, o1, o2
            emin0, emin1, emin2 = min(emin0, o0), min(emin1, o1), min(emin2, o2)
            emax0, emax1, emax2 = max(emax0, o0), max(emax1, o1), max(emax2, o2)
            depth_table[s] = (np.float64(d0) * z0 + np.float64(d1) * z1
                              + np.float64(d2) * z2) * inv_area
        last = np.int64(cj1 - cj0)
        for i in range(ci0, ci1 + 1):
            # the columns where some entry may be inside: where each edge plus its
            # largest share is >= 0 (an interval of the row per edge)
            lo0, hi0 = _span(r0 + emax0, a[0] * SUBPIXEL, last)
            lo1, hi1 = _span(r1 + emax1, a[1] * SUBPIXEL, last)
            lo2, hi2 = _span(r2 + emax2, a[2] * SUBPIXEL, last)
            lo, hi = max(lo0, lo1, lo2), min(hi0, hi1, hi2)
            e0 = r0 + lo * a[0] * SUBPIXEL
            e1 = r1 + lo * a[1] * SUBPIXEL
            e2 = r2 + lo * a[2] * SUBPIXEL
            row = np.uint64((i - y0) * TILE_SIZE - x0)
            for j in range(cj0 + lo, cj0 + hi + 1):
                # z/w at the centre, then at each sample along the plane
                zc = (np.float64(e0) * z0 + np.float64(e1) * z1 + np.float64(e2) * z2) * inv_area
                full = ((e0 + emin0) | (e1 + emin1) | (e2 + emin2)) >= 0
                # Entries four at a time, as vectors (``_test_four``; the last group
                # has spare lanes: S + 1 entries with the centre, padded to ``stride``).
                for g in range(np.uint64(0), samples, np.uint64(4)):
                    _test_four(edge_table, depth_table, zbuf, vis, g, samples,
                               (row + np.uint64(j)) * stride, (e0, e1, e2), zc, full,
                               np.int32(slot))
                e0 += a[0] * SUBPIXEL
                e1 += a[1] * SUBPIXEL
                e2 += a[2] * SUBPIXEL
            r0 += b[0] * SUBPIXEL
            r1 += b[1] * SUBPIXEL
            r2 += b[2] * SUBPIXEL


@inline_kernel
def _span(value, step, last):
    """(first, last) of the columns c in 0 .. ``last`` where value + step * c >= 0 (exact
    integers; first > last when there are none, and first <= last + 1)."""
    if step == 0:
        return (np.int64(0), last) if value >= 0 else (np.int64(1), np.int64(0))
    if step > 0:
        first = np.int64(0) if value >= 0 else min((step - 1 - value) // step, last + 1)
        return first, last
    if value < 0:
        return np.int64(1), np.int64(0)
    return np.int64(0), min(value // -step, last)


@inline_kernel
def _masked(t, pieces, masks):
    """Whether piece t belongs to an alpha-masked object with a texture."""
    o = masks.face_object[np.uint64(pieces.face[t])]
    return masks.tex_params[o, P_ALPHA_MASK] != 0.0 and masks.tex_params[o, P_LEVELS] > 0


def _depth_test_four(builder, zbuf, vis, at, count, inside, z, slot):
    """The depth test of entries at .. at + 3 (data pointers ``zbuf``, ``vis``): where a
    lane is below ``count``, ``inside`` and ``z`` is nearer than the stored z/w, store z
    and ``slot``; every other lane stores back what it read."""
    z_at, old = load_four(builder, zbuf, at, ir.DoubleType())
    vis_at, owner = load_four(builder, vis, at, ir.IntType(32))
    win = builder.and_(builder.and_(inside, lanes_below(builder, count)),
                       builder.fcmp_ordered("<", z, old))
    # (``old + 0.0``, not ``old``: a select of the value just loaded becomes a masked
    # store, ``vmaskmovpd``, which AMD's Zen 3 runs several times slower than a blend and
    # a plain store. The stored z/w is the same but for -0.0, which compares equal.)
    kept = builder.fadd(old, ir.Constant(old.type, [0.0] * 4))
    builder.store(builder.select(win, z, kept), z_at, align=4)
    builder.store(builder.select(win, splat(builder, slot), owner), vis_at, align=4)


def _is_raster_buffers(zbuf, vis):
    return (isinstance(zbuf, types.Array) and zbuf.layout == "C" and zbuf.dtype == types.float64
            and isinstance(vis, types.Array) and vis.layout == "C" and vis.dtype == types.int32)


@intrinsic
def _test_row_four(typingctx, zbuf, vis, k, count, edges, biases, steps, plane, slot):
    """Coverage and depth test of pixels k .. k + 3 of a row (those below ``count``) at
    one sample per pixel, as LLVM vectors of four (see ``_test_four``). ``edges`` are
    the first pixel's edge functions (e0, e1, e2), ``biases`` their top-left biases,
    ``steps`` their change per pixel, ``plane`` (z0, z1, z2, 1 / area): z/w is
    (e0 z0 + e1 z1 + e2 z2) / area, in float64 as the reference's. The lanes past
    ``count`` store back what they read (within the tile, or its ``ROW_PAD`` spare
    entries). Against the scalar loop with a branch per pixel: the raster pass of the
    dragon at 1920x1080 5.5 -> 3.4 ms, the bunny (flat, 512x512) 2.5 -> 1.5 ms; the
    teapot's large triangles unchanged."""
    triple = types.UniTuple(types.int64, 3)
    if not _is_raster_buffers(zbuf, vis):
        return None
    sig = types.none(zbuf, vis, types.uint64, types.uint64, triple, triple, triple,
                     types.UniTuple(types.float64, 4), types.int32)

    def codegen(context, builder, signature, args):
        zs, owners = data_pointers(context, builder, signature, args, 2)
        k, count, edges, biases, steps, plane, slot = args[2:]
        i64, f64 = ir.IntType(64), ir.DoubleType()
        lane = ir.Constant(ir.VectorType(i64, 4), [0, 1, 2, 3])
        inside = z = None
        for m in range(3):
            e = builder.add(splat(builder, builder.extract_value(edges, m)),
                            builder.mul(lane, splat(builder, builder.extract_value(steps, m))))
            biased = builder.add(e, splat(builder, builder.extract_value(biases, m)))
            inside = biased if inside is None else builder.or_(inside, biased)
            term = builder.fmul(builder.sitofp(e, ir.VectorType(f64, 4)),
                                splat(builder, builder.extract_value(plane, m)))
            z = term if z is None else builder.fadd(z, term)
        z = builder.fmul(z, splat(builder, builder.extract_value(plane, 3)))
        inside = builder.icmp_signed(">=", inside, ir.Constant(inside.type, None))
        _depth_test_four(builder, zs, owners, k, count, inside, z, slot)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _test_row_four_float(typingctx, zbuf, vis, k, count, edges, biases, steps, plane, slot):
    """``_test_row_four`` with the edge functions, biases and steps as float64 holding
    exact integers (``exact_in_float64``): the same coverage and the same z/w, bit for
    bit. Where AVX-512 is missing, LLVM converts a vector of int64 to float64 one lane
    at a time (four ``vcvtsi2sd`` and the shuffles around them for each of the three
    edges of a group): the 1x raster pass of the teddy at 512x512 on an AVX2 host spent
    most of its group's instructions there."""
    triple = types.UniTuple(types.float64, 3)
    if not _is_raster_buffers(zbuf, vis):
        return None
    sig = types.none(zbuf, vis, types.uint64, types.uint64, triple, triple, triple,
                     types.UniTuple(types.float64, 4), types.int32)

    def codegen(context, builder, signature, args):
        zs, owners = data_pointers(context, builder, signature, args, 2)
        k, count, edges, biases, steps, plane, slot = args[2:]
        f64 = ir.DoubleType()
        lane = ir.Constant(ir.VectorType(f64, 4), [0.0, 1.0, 2.0, 3.0])
        zero = ir.Constant(ir.VectorType(f64, 4), [0.0] * 4)
        inside = z = None
        for m in range(3):
            e = builder.fadd(splat(builder, builder.extract_value(edges, m)),
                             builder.fmul(lane, splat(builder, builder.extract_value(steps, m))))
            biased = builder.fadd(e, splat(builder, builder.extract_value(biases, m)))
            test = builder.fcmp_ordered(">=", biased, zero)
            inside = test if inside is None else builder.and_(inside, test)
            term = builder.fmul(e, splat(builder, builder.extract_value(plane, m)))
            z = term if z is None else builder.fadd(z, term)
        z = builder.fmul(z, splat(builder, builder.extract_value(plane, 3)))
        _depth_test_four(builder, zs, owners, k, count, inside, z, slot)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _test_four(typingctx, edge_table, depth_table, zbuf, vis, s, samples, base, edges, zc,
               full, slot):
    """Coverage (unless ``full``) and depth test of entries s .. s + 3 (those below
    ``samples``) of the pixel at ``base``, as LLVM vectors of four: compare, select,
    store. ``edges`` is the pixel centre's (e0, e1, e2).

    Written out because LLVM keeps per-entry code scalar: it turns each entry's selects
    into two unpredictable branches (edge pixels' coverage is random), which cost more
    than the arithmetic (the dragon at 1920x1080: the raster pass at 4 samples 25 -> 14
    ms, at 16 samples 50 -> 23 ms). A group may reach three entries past the pixel's
    (into its padding, ``limits.entry_stride``) and the tables': those lanes store back
    what they read (the tables have ``ROW_PAD`` spare entries)."""
    tables = (edge_table, depth_table)
    if not (_is_raster_buffers(zbuf, vis) and all(isinstance(a, types.Array) and a.layout == "C"
                                                  for a in tables)
            and edge_table.dtype == types.int64 and depth_table.dtype == types.float64):
        return None
    sig = types.none(edge_table, depth_table, zbuf, vis, types.uint64, types.uint64,
                     types.uint64, types.UniTuple(types.int64, 3), types.float64,
                     types.boolean, types.int32)

    def codegen(context, builder, signature, args):
        data = data_pointers(context, builder, signature, args, 4)
        s, n, base, edges, zc, full, slot = args[4:]
        i64 = ir.IntType(64)
        inside = None
        for k in range(3):
            row = builder.add(builder.mul(ir.Constant(i64, k), n), s)
            e = builder.add(load_four(builder, data[0], row, i64)[1],
                            splat(builder, builder.extract_value(edges, k)))
            inside = e if inside is None else builder.or_(inside, e)
        inside = builder.icmp_signed(">=", inside, ir.Constant(inside.type, None))
        inside = builder.or_(inside, splat(builder, full))
        z = builder.fadd(load_four(builder, data[1], s, ir.DoubleType())[1],
                         splat(builder, zc))
        _depth_test_four(builder, data[2], data[3], builder.add(base, s), builder.sub(n, s),
                         inside, z, slot)
        return context.get_dummy_value()

    return sig, codegen


@kernel
def _raster_masked(t, slot, pieces, masks, box, offsets, zbuf, vis):
    """``_raster_centres`` and ``_raster_samples`` for a piece of an alpha-masked object:
    the same coverage and depth arithmetic per entry, then the alpha test at the entry's
    position (perspective-correct UV and its exact derivatives, the material's filter).
    ``vis`` None: depth alone (``_raster_depths``, one entry per pixel)."""
    x0, y0, x1, y1 = box
    o = masks.face_object[np.uint64(pieces.face[t])]
    bbox = pieces.bbox
    cj0, cj1 = max(bbox[t, 0], x0), min(bbox[t, 1], x1)
    ci0, ci1 = max(bbox[t, 2], y0), min(bbox[t, 3], y1)
    if cj0 > cj1 or ci0 > ci1:
        return
    px, py, pz, pinvw = pieces.x, pieces.y, pieces.z, pieces.invw
    X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
    Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
    z0, z1, z2 = pz[t, 0], pz[t, 1], pz[t, 2]
    w0, w1, w2 = np.float64(pinvw[t, 0]), np.float64(pinvw[t, 1]), np.float64(pinvw[t, 2])
    inv_area = 1.0 / np.float64(pieces.area[t])
    a0, b0 = Y1 - Y2, X2 - X1
    a1, b1 = Y2 - Y0, X0 - X2
    a2, b2 = Y0 - Y1, X1 - X0
    bias0, bias1, bias2 = _top_left_bias(b0, -a0), _top_left_bias(b1, -a1), _top_left_bias(b2, -a2)
    swapped, clipped, m = source_map(t, pieces)
    corners, sums = face_uv(np.uint64(pieces.face[t]), masks.faces, masks.uv,
                            uv_gradients(t, pieces))
    cutoff = masks.tex_params[o, P_CUTOFF]
    entries = np.uint64(offsets.shape[0])
    stride = np.uint64(entry_stride(offsets.shape[0]))
    for i in range(ci0, ci1 + 1):
        sy = np.int64(i) * SUBPIXEL + HALF_SUBPIXEL
        for j in range(cj0, cj1 + 1):
            sx = np.int64(j) * SUBPIXEL + HALF_SUBPIXEL
            e0 = a0 * (sx - X1) + b0 * (sy - Y1)
            e1 = a1 * (sx - X2) + b1 * (sy - Y2)
            e2 = a2 * (sx - X0) + b2 * (sy - Y0)
            zc = (np.float64(e0) * z0 + np.float64(e1) * z1 + np.float64(e2) * z2) * inv_area
            base = np.uint64((i - y0) * TILE_SIZE + (j - x0)) * stride
            for s in range(entries):
                dx, dy = offsets[s, 0], offsets[s, 1]
                o0, o1, o2 = a0 * dx + b0 * dy, a1 * dx + b1 * dy, a2 * dx + b2 * dy
                if ((e0 + o0 + bias0) | (e1 + o1 + bias1) | (e2 + o2 + bias2)) < 0:
                    continue
                z = zc
                if entries > 1:     # as the depth table of _raster_samples
                    z = zc + (np.float64(o0) * z0 + np.float64(o1) * z1
                              + np.float64(o2) * z2) * inv_area
                if not z < zbuf[base + s]:
                    continue
                q0 = np.float64(e0 + o0) * w0
                q1 = np.float64(e1 + o1) * w1
                q2 = np.float64(e2 + o2) * w2
                inv_s = 1.0 / (q0 + q1 + q2)
                c0, c1, c2 = in_source(q0, q1, q2, inv_s, swapped, clipped, m)
                u, v, dudx, dvdx, dudy, dvdy = uv_at(c0, c1, c2, inv_s, corners, sums)
                alpha = sample_texture(masks.texels, masks.tex_levels, masks.tex_params, o,
                                       BASE_SLOT, u, v, dudx, dvdx, dudy, dvdy)[3]
                if alpha >= cutoff:
                    zbuf[base + s] = z
                    if vis is not None:
                        vis[base + s] = slot


@inline_kernel
def _used_rect(start, n, bins, pieces, x0, y0, x1, y1):
    """The union (ux0, uy0, ux1, uy1) of the bounding boxes of bin entries start ..
    start + n - 1 within the tile [x0, x1] x [y0, y1] (empty, ux0 > ux1, when n = 0)."""
    bbox = pieces.bbox
    ux0, ux1, uy0, uy1 = x1 + 1, x0 - 1, y1 + 1, y0 - 1
    for slot in range(n):
        t = np.uint64(bins.bins[np.uint64(start + slot)])
        ux0 = min(ux0, max(bbox[t, 0], x0))
        ux1 = max(ux1, min(bbox[t, 1], x1))
        uy0 = min(uy0, max(bbox[t, 2], y0))
        uy1 = max(uy1, min(bbox[t, 3], y1))
    return ux0, uy0, ux1, uy1


@kernel
def raster_tile(tile, bins, pieces, masks, tiles_x, width, height, offsets, zbuf, vis,
                edge_table, depth_table):
    """Raster pass of one tile: clear its buffers where its pieces' bounding boxes reach,
    then depth-test every piece of its bin.

    Parameters
    ----------
    tile : int
    bins : rasterizer.bundles.Bins
    pieces : rasterizer.bundles.Pieces
    masks : rasterizer.bundles.Masks or None
        For alpha-masked objects; None when the scene has none (or for depth-only
        renders), which compiles the masked path out.
    tiles_x, width, height : int
        Tiles per row; image size in pixels.
    offsets : (R, 2) int64
        Entry offsets from the pixel centre in 1/256 pixel
        (``rasterizer.conventions.raster_offsets``); R = 1 with (0, 0) is the centre.
    zbuf : (TILE_PIXELS * entry_stride(R) + ROW_PAD,) float64
        Out: nearest z/w per entry (inf where nothing), inside the used rectangle.
    vis : (TILE_PIXELS * entry_stride(R) + ROW_PAD,) int32
        Out: bin slot of the piece owning each entry (-1 where nothing), inside the
        used rectangle. The padding entries of a pixel stay inf and -1.
    edge_table : (3 * R + ROW_PAD,) int64
    depth_table : (R + ROW_PAD,) float64
        Scratch: a piece's per-sample shares of its edge functions and of z/w.

    Returns
    -------
    ux0, uy0, ux1, uy1 : int
        The used rectangle: the union of the pieces' bounding boxes within the tile
        (inclusive pixel bounds; empty, ux0 > ux1, when none reaches it). Outside it the
        tile is background and the buffers are not touched.
    """
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, height)
    start = bins.tile_start[tile]
    n = bins.tile_start[tile + 1] - start
    ux0, uy0, ux1, uy1 = _used_rect(start, n, bins, pieces, x0, y0, x1, y1)
    samples = np.uint64(offsets.shape[0])
    stride = np.uint64(entry_stride(offsets.shape[0]))
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0)) * stride
        for k in range(np.uint64(ux1 - ux0 + 1) * stride):
            zbuf[row + k] = np.inf
            vis[row + k] = -1
    if samples == 1:
        _raster_centres(start, n, bins, pieces, masks, (x0, y0, x1, y1), offsets, zbuf, vis)
    else:
        _raster_samples(start, n, bins, pieces, masks, (x0, y0, x1, y1), offsets, zbuf, vis,
                        edge_table, depth_table)
    return ux0, uy0, ux1, uy1


@kernel
def raster_depth_tile(tile, bins, pieces, masks, tiles_x, width, height, offsets, zbuf):
    """The raster pass at the pixel centre for depth alone (shadow maps): the same
    coverage, z/w and alpha test as ``raster_tile`` with one sample, so ``zbuf`` ends
    equal to its, but no visibility buffer. Without the owner to record, a pixel's
    update is a select (``min`` by strict "<"), so LLVM vectorises the pixel loop.

    Parameters
    ----------
    tile, bins, pieces, masks, tiles_x, width, height
        As ``raster_tile``.
    offsets : (1, 2) int64
        The pixel centre's offset, (0, 0) (``rasterizer.conventions.raster_offsets(1)``;
        only alpha-masked pieces read it).
    zbuf : (TILE_PIXELS + ROW_PAD,) float64
        Out: nearest z/w per pixel (inf where nothing), inside the used rectangle.

    Returns
    -------
    ux0, uy0, ux1, uy1 : int
        The used rectangle, as ``raster_tile``'s.
    """
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, height)
    start = bins.tile_start[tile]
    n = bins.tile_start[tile + 1] - start
    ux0, uy0, ux1, uy1 = _used_rect(start, n, bins, pieces, x0, y0, x1, y1)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))
        for k in range(np.uint64(ux1 - ux0 + 1)):
            zbuf[row + k] = np.inf
    _raster_depths(start, n, bins, pieces, masks, (x0, y0, x1, y1), offsets, zbuf)
    return ux0, uy0, ux1, uy1


@kernel
def _depths_wide(zbuf, base, w, rows, first, row_steps, steps, biases, plane):
    """``_raster_depths``' float64 loop for one piece whose box is wider than
    ``_SPAN_MIN`` (``rows`` rows of ``w`` columns from tile pixel ``base``; ``first``: the
    edge functions at its first pixel, exact int64, changing by ``row_steps`` per row and
    ``steps`` per column; ``biases``: their top-left biases; ``plane``: z0, z1, z2,
    1 / area): each row from its first to its last column the piece may cover
    (``_cover_span``), in whole steps of ROW_PAD, the same tests and values. Out of line
    and apart from the narrow boxes' loop, as ``_raster_wide`` (bounds made optional in
    that loop slowed the bunny's shadow maps by 5-15%)."""
    s0, s1, s2 = steps
    bias0, bias1, bias2 = biases
    z0, z1, z2, inv_area = plane
    factors = (_span_factors(s0), _span_factors(s1), _span_factors(s2))
    fb = (np.float64(bias0), np.float64(bias1), np.float64(bias2))
    last = np.float64(w - np.uint64(1))
    r0, r1, r2 = first
    for i in range(rows):
        row = base + np.uint64(i) * np.uint64(TILE_SIZE)
        f0, f1, f2 = np.float64(r0), np.float64(r1), np.float64(r2)
        flo, fhi = _cover_span((f0, f1, f2), fb, factors, last)
        if flo <= fhi:
            lo = np.uint64(np.int64(flo))           # (flo >= 0: floor)
            end = np.uint64(np.int64(np.ceil(fhi))) + np.uint64(1)
            n = (end - lo + np.uint64(ROW_PAD - 1)) & ~np.uint64(ROW_PAD - 1)
            for j in range(lo, lo + n):
                fj = np.float64(np.int32(j))
                e0, e1, e2 = f0 + fj * s0, f1 + fj * s1, f2 + fj * s2
                z = (e0 * z0 + e1 * z1 + e2 * z2) * inv_area
                inside = (e0 + bias0 >= 0.0) & (e1 + bias1 >= 0.0) & (e2 + bias2 >= 0.0)
                old = zbuf[row + j]
                zbuf[row + j] = z if (inside and j < end and z < old) else old + 0.0
        r0 += row_steps[0]
        r1 += row_steps[1]
        r2 += row_steps[2]


@kernel
def _raster_depths(start, n, bins, pieces, masks, box, offsets, zbuf):
    """``_raster_centres`` for depth alone: bin entries start .. start + n - 1 in order
    (one call per tile, the per-piece code written out, as there). A box wider than
    ``_SPAN_MIN`` is tested per row from its first to its last column the piece may
    cover, as there: the maps of ``scenes/shadows.toml`` (a 12-unit floor of two
    triangles) 4.5 -> 3.1 ms (directional light) and 9.4 -> 5.8 ms (spot light)."""
    x0, y0, x1, y1 = box
    slots, bbox, px, py, pz, parea = bins.bins, pieces.bbox, pieces.x, pieces.y, pieces.z, \
        pieces.area
    for slot in range(n):
        t = np.uint64(slots[np.uint64(start + slot)])
        cj0, cj1 = max(bbox[t, 0], x0), min(bbox[t, 1], x1)
        ci0, ci1 = max(bbox[t, 2], y0), min(bbox[t, 3], y1)
        if cj0 > cj1 or ci0 > ci1:
            continue
        if masks is not None:
            if _masked(t, pieces, masks):
                _raster_masked(t, np.int32(slot), pieces, masks, box, offsets, zbuf, None)
                continue
        a, b, (bias0, bias1, bias2), first = _edges(
            (np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])),
            (np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])), cj0, ci0)
        z0, z1, z2 = pz[t, 0], pz[t, 1], pz[t, 2]
        inv_area = 1.0 / np.float64(parea[t])
        # the bias folded in: inside where all three are >= 0; a select, not a branch, and
        # the edges stepped by addition, so LLVM vectorises the row (4 pixels per step).
        # Rows run in whole steps of ROW_PAD (most are under 16 pixels wide, and the
        # scalar remainder loop cost 15% of the pass): the overhang (j >= w) writes back
        # what it read, within the tile row or the next one (or zbuf's spare entries).
        r0, r1, r2 = first[0] + bias0, first[1] + bias1, first[2] + bias2
        w = np.uint64(cj1 - cj0 + 1)
        steps = (w + np.uint64(ROW_PAD - 1)) & ~np.uint64(ROW_PAD - 1)
        step = (a[0] * SUBPIXEL, a[1] * SUBPIXEL, a[2] * SUBPIXEL)
        if exact_in_float64(first, step, (b[0] * SUBPIXEL, b[1] * SUBPIXEL, b[2] * SUBPIXEL),
                            cj1 - cj0 + ROW_PAD, ci1 - ci0):
            # as below in float64, exactly (``_test_row_four_float``); the old value plus
            # 0.0 where the piece loses, so that the select is not made a masked store
            s0, s1, s2 = np.float64(step[0]), np.float64(step[1]), np.float64(step[2])
            base = np.uint64((ci0 - y0) * TILE_SIZE + (cj0 - x0))
            if w > np.uint64(_SPAN_MIN):    # a wide box: ``_depths_wide``
                _depths_wide(zbuf, base, w, np.uint64(ci1 - ci0 + 1), first,
                             (b[0] * SUBPIXEL, b[1] * SUBPIXEL, b[2] * SUBPIXEL),
                             (s0, s1, s2), (bias0, bias1, bias2), (z0, z1, z2, inv_area))
                continue
            for i in range(ci0, ci1 + 1):
                row = np.uint64((i - y0) * TILE_SIZE + (cj0 - x0))
                f0, f1, f2 = np.float64(first[0]), np.float64(first[1]), np.float64(first[2])
                for j in range(steps):
                    fj = np.float64(np.int32(j))
                    e0, e1, e2 = f0 + fj * s0, f1 + fj * s1, f2 + fj * s2
                    z = (e0 * z0 + e1 * z1 + e2 * z2) * inv_area
                    inside = (e0 + bias0 >= 0.0) & (e1 + bias1 >= 0.0) & (e2 + bias2 >= 0.0)
                    old = zbuf[row + j]
                    zbuf[row + j] = z if (inside and j < w and z < old) else old + 0.0
                first = (first[0] + b[0] * SUBPIXEL, first[1] + b[1] * SUBPIXEL,
                         first[2] + b[2] * SUBPIXEL)
            continue
        for i in range(ci0, ci1 + 1):
            row = np.uint64((i - y0) * TILE_SIZE + (cj0 - x0))
            e0, e1, e2 = r0, r1, r2
            for j in range(steps):
                z = (np.float64(e0 - bias0) * z0 + np.float64(e1 - bias1) * z1
                     + np.float64(e2 - bias2) * z2) * inv_area
                old = zbuf[row + j]
                zbuf[row + j] = z if ((e0 | e1 | e2) >= 0 and j < w and z < old) else old
                e0 += a[0] * SUBPIXEL
                e1 += a[1] * SUBPIXEL
                e2 += a[2] * SUBPIXEL
            r0 += b[0] * SUBPIXEL
            r1 += b[1] * SUBPIXEL
            r2 += b[2] * SUBPIXEL
