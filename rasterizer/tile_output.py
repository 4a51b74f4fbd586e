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

The frame's buffers are written with non-temporal ("streaming") stores, whole 64-byte
lines at a time (``_copy_row``, ``_fill_row``; the partial lines at a row's ends with
plain stores): at 1920x1080 the five buffers are 55 MB, more than the last-level cache, and
a plain store first reads each line it writes. Streaming wrote a 1080p normal buffer from
tile rows in 0.9 ms instead of 3.7 ms (two threads, this machine). Streaming stores are
weakly ordered: each worker ends with ``stream_fence`` before the frame is read.
"""
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from rasterizer.limits import TILE_PIXELS, TILE_SIZE
from rasterizer.tile_raster import tile_bounds
from shading._jit import kernel

__all__ = ["clear_tile", "write_tile", "write_background", "stream_fence"]

#: Bytes per cache line: the unit of a streaming store.
LINE = 64

_TP = np.uint64(TILE_PIXELS)


def _element_pointer(context, builder, array_type, array, index, index_type):
    a = context.make_array(array_type)(context, builder, array)
    i = context.cast(builder, index, index_type, types.intp)
    return cgutils.get_item_pointer(context, builder, array_type, a, [i], wraparound=False)


def _line_of(context, array_type):
    """The LLVM vector type of one 64-byte line of ``array_type``'s elements."""
    element = context.get_data_type(array_type.dtype)
    return ir.VectorType(element, LINE // (array_type.dtype.bitwidth // 8))


def _store_streaming(builder, value, pointer):
    store = builder.store(value, builder.bitcast(pointer, value.type.as_pointer()), align=LINE)
    store.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))


def _is_flat(array):
    return isinstance(array, types.Array) and array.ndim == 1 and array.layout == "C"


def _stream(context, builder, array_type, pointer, n, element_at):
    """Store ``element_at(i)`` (i an LLVM index) into ``pointer[0:n]``: plain stores up to
    the first 64-byte boundary, streaming stores of whole lines, plain stores after."""
    intp = context.get_value_type(types.intp)
    size = array_type.dtype.bitwidth // 8
    line = _line_of(context, array_type)
    per = ir.Constant(intp, line.count)
    address = builder.ptrtoint(pointer, intp)
    to_line = builder.urem(builder.sub(ir.Constant(intp, LINE),
                                       builder.urem(address, ir.Constant(intp, LINE))),
                           ir.Constant(intp, LINE))
    head = builder.udiv(to_line, ir.Constant(intp, size))
    head = builder.select(builder.icmp_unsigned("<", head, n), head, n)
    lines = builder.udiv(builder.sub(n, head), per)
    body_end = builder.add(head, builder.mul(lines, per))

    def scalar(i):
        builder.store(element_at(i, None), builder.gep(pointer, [i]))

    with cgutils.for_range(builder, head, intp=intp) as loop:
        scalar(loop.index)
    with cgutils.for_range(builder, lines, intp=intp) as loop:
        i = builder.add(head, builder.mul(loop.index, per))
        _store_streaming(builder, element_at(i, line), builder.gep(pointer, [i]))
    with cgutils.for_range(builder, n, start=body_end, intp=intp) as loop:
        scalar(loop.index)


@intrinsic
def _copy_row(typingctx, dst, d0, src, s0, n):
    """``dst[d0:d0 + n] = src[s0:s0 + n]`` (1-D C-contiguous, one dtype): the whole
    64-byte lines of dst with streaming stores, the partial ones at the ends with plain
    stores (a neighbouring tile's thread may write the rest of such a line). One
    intrinsic, not Numba code: its loops are written once as LLVM IR at each call site
    (inlined Numba functions cost the compiler far more per copy)."""
    if not (_is_flat(dst) and _is_flat(src) and dst.dtype == src.dtype
            and all(isinstance(a, types.Integer) for a in (d0, s0, n))):
        return None

    def codegen(context, builder, signature, args):
        dt, d0t, st, s0t, nt = signature.args
        out = _element_pointer(context, builder, dt, args[0], args[1], d0t)
        source = _element_pointer(context, builder, st, args[2], args[3], s0t)
        n = context.cast(builder, args[4], nt, types.intp)

        def element_at(i, line):
            at = builder.gep(source, [i])
            if line is None:
                return builder.load(at)
            return builder.load(builder.bitcast(at, line.as_pointer()),
                                align=dt.dtype.bitwidth // 8)

        _stream(context, builder, dt, out, n, element_at)
        return context.get_dummy_value()

    return types.void(dst, d0, src, s0, n), codegen


@intrinsic
def _fill_row(typingctx, dst, d0, value, n):
    """``dst[d0:d0 + n] = value``, streamed like ``_copy_row``."""
    if not (_is_flat(dst) and isinstance(d0, types.Integer) and isinstance(n, types.Integer)
            and isinstance(value, (types.Integer, types.Float))):
        return None

    def codegen(context, builder, signature, args):
        dt, d0t, vt, nt = signature.args
        out = _element_pointer(context, builder, dt, args[0], args[1], d0t)
        n = context.cast(builder, args[3], nt, types.intp)
        v = context.cast(builder, args[2], vt, dt.dtype)
        line = _line_of(context, dt)
        splat = ir.Constant(line, ir.Undefined)
        for lane in range(line.count):
            splat = builder.insert_element(splat, v, ir.IntType(32)(lane))

        _stream(context, builder, dt, out, n, lambda i, wide: v if wide is None else splat)
        return context.get_dummy_value()

    return types.void(dst, d0, value, n), codegen


@intrinsic
def stream_fence(typingctx):
    """Order this thread's streaming stores before its later stores (a full fence:
    ``mfence`` on x86, which drains the write-combining buffers)."""
    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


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
    one, two, three = np.uint64(1), np.uint64(2), np.uint64(3)
    n = np.uint64(ux1 - ux0 + 1)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))
        for c in range(n):          # (unsigned offsets: ``k + 1`` got a wraparound check)
            k = three * (row + c)
            color[k], color[k + one], color[k + two] = b0, b1, b2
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
    ids, row_bytes = scratch.ids[tid], scratch.row_bytes[tid]
    out_color, out_depth, out_normal = targets.color, targets.depth, targets.normal
    out_object, out_face = targets.object_id, targets.face_id
    coverage, out_coverage = scratch.coverage[tid], targets.coverage
    n = np.uint64(ux1 - ux0 + 1)
    three = np.uint64(3)
    # background: the rows above and below the used rectangle, and its two sides
    _background_rows(y0, min(uy0, y1 + 1) - 1, x0, x1, targets, wants)
    _background_rows(max(uy1 + 1, uy0), y1, x0, x1, targets, wants)
    _background_rows(uy0, uy1, x0, ux0 - 1, targets, wants)
    _background_rows(uy0, uy1, ux1 + 1, x1, targets, wants)
    for i in range(uy0, uy1 + 1):
        row = np.uint64((i - y0) * TILE_SIZE + (ux0 - x0))  # tile pixel index of (i, ux0)
        out = np.uint64(i * width + ux0)                     # frame pixel index of (i, ux0)
        if targets.srgb:
            for q in range(three * n):
                row_bytes[q] = _to_srgb_byte(color[three * row + q])
        else:
            for q in range(three * n):
                row_bytes[q] = _to_byte(color[three * row + q])
        _copy_row(out_color, three * out, row_bytes, 0, three * n)
        if wants.depth:
            _copy_row(out_depth, out, depth, row, n)
        if wants.normal:
            _copy_row(out_normal, three * out, normal, three * row, three * n)
        if wants.object_id:
            _copy_row(out_object, out, ids, row, n)
        if wants.face_id:
            _copy_row(out_face, out, ids, _TP + row, n)
        if wants.coverage:
            _copy_row(out_coverage, out, coverage, row, n)


@kernel
def _background_rows(i0, i1, j0, j1, targets, wants):
    """Background for pixels j0..j1 of rows i0..i1 (nothing if the block is empty).
    Out of line and over a block of rows: inlined per row, it reference-counted every
    array of ``targets`` once per row (~1.7% of a bunny frame's samples)."""
    if j1 < j0 or i1 < i0:
        return
    out_color, out_depth, out_normal = targets.color, targets.depth, targets.normal
    out_object, out_face = targets.object_id, targets.face_id
    out_coverage, background = targets.coverage, targets.background
    n = np.uint64(j1 - j0 + 1)
    three = np.uint64(3)
    for i in range(i0, i1 + 1):
        out = np.uint64(i * targets.width + j0)
        # one copy of a row of background bytes (a byte at a time, three per pixel, was
        # most of an all-background frame's time)
        _copy_row(out_color, three * out, background, 0, three * n)
        if wants.depth:
            _fill_row(out_depth, out, np.float32(0.0), n)
        if wants.normal:
            _fill_row(out_normal, three * out, np.float32(0.0), three * n)
        if wants.object_id:
            _fill_row(out_object, out, np.int32(-1), n)
        if wants.face_id:
            _fill_row(out_face, out, np.int32(-1), n)
        if wants.coverage:
            _fill_row(out_coverage, out, np.float32(0.0), n)


@kernel
def write_background(tile, tiles_x, targets, wants):
    """Write tile ``tile`` as background (a tile no piece touches)."""
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, targets.width, targets.height)
    _background_rows(y0, y1, x0, x1, targets, wants)
