"""Perspective-correct interpolation over a piece (a screen triangle of stage 3), shared
by the raster pass (alpha masks) and the shade pass.

A piece's edge functions e_k are exact int64 in 1/256-pixel units; its perspective
weights are q_k = e_k / w_k (``Pieces.invw`` holds 1/w_k), and the barycentrics in its
source face are b = M q / sum(q), M mapping piece corners to source corners (the
identity, the last two swapped, or a clipped piece's matrix).
https://www.comp.nus.edu.sg/~lowkl/publications/lowk_persp_interp_techrep.pdf
"""
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from rasterizer.conventions import SUBPIXEL
from rasterizer.triangle_setup import CORNERS_SWAPPED
from shading._jit import inline_kernel, kernel

__all__ = ["source_map", "clip_matrix", "in_source", "uv_gradients"]


@intrinsic
def clip_matrix(typingctx, clip_bary, row):
    """The nine entries of ``clip_bary[row]`` ((N, 3, 3) float64, C-contiguous; ``row``
    in range), row-major, as a tuple. (Loaded in place: an inlined helper given the
    array would count references on it at every call, here once per run of pixels.)"""
    if not (isinstance(clip_bary, types.Array) and clip_bary.ndim == 3
            and clip_bary.dtype == types.float64 and clip_bary.layout == "C"
            and isinstance(row, types.Integer)):
        return None
    result = types.UniTuple(types.float64, 9)

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        i64 = ir.IntType(64)
        zero = ir.Constant(i64, 0)
        r = context.cast(builder, args[1], signature.args[1], types.int64)
        base = cgutils.get_item_pointer(context, builder, signature.args[0], array,
                                        [r, zero, zero], wraparound=False)
        return context.make_tuple(builder, result, [
            builder.load(builder.gep(base, [ir.Constant(i64, k)])) for k in range(9)])
    return result(clip_bary, row), codegen


@inline_kernel
def source_map(t, pieces):
    """How piece t's vertex weights map into its source face: (swapped, clipped, m), m the
    clip matrix's 9 entries row-major (zeros unless clipped)."""
    bi = pieces.bary_index[t]
    swapped = bi == CORNERS_SWAPPED
    clipped = bi >= 0
    m = (0.0,) * 9
    if clipped:
        m = clip_matrix(pieces.clip_bary, np.uint64(bi))
    return swapped, clipped, m


@kernel
def in_source(q0, q1, q2, inv_s, swapped, clipped, m):
    """Barycentrics in the source face from a piece's perspective weights q_k (and
    1 / sum q): the corners, the corners with the last two swapped, or the clip matrix."""
    if clipped:
        return ((q0 * m[0] + q1 * m[3] + q2 * m[6]) * inv_s,
                (q0 * m[1] + q1 * m[4] + q2 * m[7]) * inv_s,
                (q0 * m[2] + q1 * m[5] + q2 * m[8]) * inv_s)
    return q0 * inv_s, (q2 if swapped else q1) * inv_s, (q1 if swapped else q2) * inv_s


@inline_kernel
def uv_gradients(t, pieces):
    """Piece t's screen gradients of its perspective weights, mapped into the source
    face: (Dx0, Dx1, Dx2, Dxs, Dy0, Dy1, Dy2, Dys). With q_k = e_k / w_k (e_k the edge
    functions, affine) and s = sum q_k, the source barycentrics are b = M q / s, so per
    pixel d b_j / dx = (Dx_j - b_j * Dxs) / s with Dx = M dq/dx, Dxs = sum dq_k/dx
    (exact: the quotient rule, no differences between pixels; as nvdiffrast)."""
    px, py, pinvw = pieces.x, pieces.y, pieces.invw
    X0, X1, X2 = np.int64(px[t, 0]), np.int64(px[t, 1]), np.int64(px[t, 2])
    Y0, Y1, Y2 = np.int64(py[t, 0]), np.int64(py[t, 1]), np.int64(py[t, 2])
    w0, w1, w2 = np.float64(pinvw[t, 0]), np.float64(pinvw[t, 1]), np.float64(pinvw[t, 2])
    step = np.float64(SUBPIXEL)                 # edge functions per pixel, not per 1/256
    qx0, qx1, qx2 = (np.float64(Y1 - Y2) * step * w0, np.float64(Y2 - Y0) * step * w1,
                     np.float64(Y0 - Y1) * step * w2)
    qy0, qy1, qy2 = (np.float64(X2 - X1) * step * w0, np.float64(X0 - X2) * step * w1,
                     np.float64(X1 - X0) * step * w2)
    swapped, clipped, m = source_map(t, pieces)
    dx0, dx1, dx2 = in_source(qx0, qx1, qx2, 1.0, swapped, clipped, m)
    dy0, dy1, dy2 = in_source(qy0, qy1, qy2, 1.0, swapped, clipped, m)
    return (dx0, dx1, dx2, qx0 + qx1 + qx2, dy0, dy1, dy2, qy0 + qy1 + qy2)
