"""Tangent-space normal maps: per-vertex tangents, and the perturbed shading normal.

Tangents (no well-kept MikkTSpace binding for Python exists, so the classic method of
Lengyel, "Computing Tangent Space Basis Vectors for an Arbitrary Mesh", 2001): per face,
the directions of increasing u (tangent) and v (bitangent) solved from its edges and UV
differences, summed into its vertices unnormalised (so larger faces weigh more); then
per vertex the tangent made orthogonal to the normal (Gram-Schmidt) and unit, and the
handedness ``w = sign((n x t) . b)`` (+1 or -1). Faces with degenerate UVs add nothing;
a vertex left without a tangent gets any unit vector orthogonal to its normal.

Perturbation (glTF 2.0 normalTexture): ``m = normalize((2*rgb - 1) * (scale, scale, 1))``,
``T`` the interpolated world tangent made orthogonal to the interpolated unit normal
``N``, ``B = w * (N x T)``, shading normal ``normalize(m.x*T + m.y*B + m.z*N)``; on a
two-sided surface seen from behind the whole frame is flipped with the normal.
"""

import math

import numpy as np

from shading._jit import kernel

__all__ = ["compute_tangents", "perturb_normal"]


def compute_tangents(vertices, faces, normals, uv):
    """(V, 4) float32 unit tangents (xyz, orthogonal to ``normals``) and handedness (w)
    of a mesh with UVs; see the module docstring."""
    v = np.asarray(vertices, np.float64)
    n = np.asarray(normals, np.float64)
    t = np.asarray(uv, np.float64)
    f = np.asarray(faces, np.int64)
    tan = np.zeros_like(v)
    bit = np.zeros_like(v)
    if len(f):
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        t0, t1, t2 = t[f[:, 0]], t[f[:, 1]], t[f[:, 2]]
        e1, e2 = p1 - p0, p2 - p0
        d1, d2 = t1 - t0, t2 - t0
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        ok = np.abs(det) > 1e-20
        r = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
        sdir = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * r
        tdir = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * r
        for k in range(3):
            np.add.at(tan, f[:, k], sdir)
            np.add.at(bit, f[:, k], tdir)
    ortho = tan - n * np.sum(n * tan, axis=1, keepdims=True)
    length = np.linalg.norm(ortho, axis=1)
    # a vertex without a tangent: any unit vector orthogonal to its normal
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    fallback = np.cross(n, helper)
    fallback /= np.maximum(np.linalg.norm(fallback, axis=1, keepdims=True), 1e-300)
    good = length > 1e-12
    ortho = np.where(good[:, None], ortho / np.where(good, length, 1.0)[:, None], fallback)
    w = np.where(np.sum(np.cross(n, ortho) * bit, axis=1) < 0.0, -1.0, 1.0)
    return np.ascontiguousarray(np.c_[ortho, w], dtype=np.float32)


@kernel
def perturb_normal(nx, ny, nz, tx, ty, tz, tw, mr, mg, mb, scale):
    """The shading normal from unit normal N, interpolated tangent (tx, ty, tz; handedness
    tw) and a normal-map texel (mr, mg, mb) in [0, 1] (module docstring)."""
    mx, my, mz = (2.0 * mr - 1.0) * scale, (2.0 * mg - 1.0) * scale, 2.0 * mb - 1.0
    ml = math.sqrt(mx * mx + my * my + mz * mz)
    if ml > 0.0:
        mx, my, mz = mx / ml, my / ml, mz / ml
    else:
        mx, my, mz = 0.0, 0.0, 1.0
    d = tx * nx + ty * ny + tz * nz
    tx, ty, tz = tx - d * nx, ty - d * ny, tz - d * nz
    tl = math.sqrt(tx * tx + ty * ty + tz * tz)
    if not tl > 0.0:
        return nx, ny, nz
    tx, ty, tz = tx / tl, ty / tl, tz / tl
    sign = -1.0 if tw < 0.0 else 1.0
    bx = sign * (ny * tz - nz * ty)
    by = sign * (nz * tx - nx * tz)
    bz = sign * (nx * ty - ny * tx)
    px = mx * tx + my * bx + mz * nx
    py = mx * ty + my * by + mz * ny
    pz = mx * tz + my * bz + mz * nz
    pl = math.sqrt(px * px + py * py + pz * pz)
    if not pl > 0.0:
        return nx, ny, nz
    return px / pl, py / pl, pz / pl
