"""Stage 2, clipping: triangles against the near, far and guard-band planes in homogeneous
clip space (Blinn & Newell 1978; Sutherland-Hodgman one plane at a time).

A clipped vertex carries its barycentric coordinates in the source triangle, so every
varying of every piece is interpolated from the original vertices. Intersections are
computed from the inside vertex toward the outside one, so the two triangles sharing an
edge cut it at the same point (no cracks). The arithmetic mirrors
``rasterizer.reference.clip_polygon`` operation for operation.
"""

from shading._jit import kernel

__all__ = ["outcode", "plane_distance", "clip_triangle", "MAX_CLIPPED"]

#: A triangle clipped by six planes has at most 3 + 6 vertices.
MAX_CLIPPED = 9


@kernel
def plane_distance(x, y, z, w, plane, gx, gy):
    """Signed distance to plane 0..5 (near, far, left, right, bottom, top); >= 0 inside."""
    if plane == 0:
        return z + w
    if plane == 1:
        return w - z
    if plane == 2:
        return x + gx * w
    if plane == 3:
        return gx * w - x
    if plane == 4:
        return y + gy * w
    return gy * w - y


@kernel
def outcode(x, y, z, w, gx, gy):
    """Bit p set when the vertex is outside plane p (distance < 0), as in Cohen-Sutherland.
    A face is wholly outside one plane when the AND of its three outcodes is non-zero,
    needs no clipping when their OR is zero, and needs clipping otherwise."""
    code = 0
    for plane in range(6):
        if plane_distance(x, y, z, w, plane, gx, gy) < 0.0:
            code |= 1 << plane
    return code


@kernel
def clip_triangle(clip, a, b, c, gx, gy, out_poly, scratch):
    """Clip triangle (a, b, c) and return the vertex count of the resulting polygon
    (0 if nothing is left).

    Parameters
    ----------
    clip : (V, 4) float64
    a, b, c : int
    gx, gy : float
        Guard-band factors (``rasterizer.conventions.guard_factors``).
    out_poly, scratch : (MAX_CLIPPED, 7) float64
        Work buffers; on return ``out_poly[:n]`` holds (x, y, z, w, b0, b1, b2) rows.
    """
    src = out_poly
    dst = scratch
    for k in range(3):
        v = (a, b, c)[k]
        for i in range(4):
            src[k, i] = clip[v, i]
        for i in range(3):
            src[k, 4 + i] = 1.0 if i == k else 0.0
    n = 3
    for plane in range(6):
        m = 0
        for k in range(n):
            k2 = k + 1 if k + 1 < n else 0
            dc = plane_distance(src[k, 0], src[k, 1], src[k, 2], src[k, 3], plane, gx, gy)
            dn = plane_distance(src[k2, 0], src[k2, 1], src[k2, 2], src[k2, 3], plane, gx, gy)
            if dc >= 0.0:
                for i in range(7):
                    dst[m, i] = src[k, i]
                m += 1
            if (dc >= 0.0) != (dn >= 0.0):
                if dc >= 0.0:
                    ia, ib, da, db = k, k2, dc, dn
                else:
                    ia, ib, da, db = k2, k, dn, dc
                t = da / (da - db)
                for i in range(7):
                    dst[m, i] = src[ia, i] + t * (src[ib, i] - src[ia, i])
                m += 1
        n = m
        src, dst = dst, src
        if n < 3:
            return 0
    return n  # six swaps: the result is back in out_poly
