"""The three-component illumination model, as Numba functions called from the kernels.

Per colour channel, everything in world space (see README "Conventions")::

    A = ka*Ia + sum_l f_l*kd*Il*max(0, s.n)      (ambient + diffuse, multiplied by texture)
    S = sum_l f_l*ks*Il*spec                      (specular, added after the texture)
    f_l = att_l * spot_l                          (light_falloff; 1 for the classic lights)
    Phong:       spec = max(0, r.v)^alpha,  r = 2(s.n)n - s
    Blinn-Phong: spec = max(0, n.h)^alpha,  h = (s+v)/|s+v|
    spec = 0 wherever s.n <= 0

The final colour ``T*A + S`` is clamped to [0, 1] by the caller. Materials reach the
kernels packed as rows of :func:`pack_material`.
"""

import math

import numpy as np

from shading._jit import inline_kernel, kernel
from shading.lights import DIRECTIONAL, SPOT
from shading.materials import ILLUMINATION_MODELS

__all__ = ["illuminate", "specular_power", "face_toward", "light_falloff", "pack_material",
           "MATERIAL_WIDTH", "BLINN_PHONG"]

BLINN_PHONG = ILLUMINATION_MODELS["blinn-phong"]
#: Columns of a packed material row: kd rgb, ka rgb, ks rgb, shininess.
MATERIAL_WIDTH = 10


def pack_material(material):
    """One (10,) float64 row: ``kd[0:3], ka[3:6], ks[6:9], shininess[9]``."""
    return np.concatenate([material.diffuse, material.ambient, material.specular,
                           [material.shininess]]).astype(np.float64)


@kernel
def face_toward(px, py, pz, nx, ny, nz, ex, ey, ez, ew):
    """The normal flipped toward the eye where ``n.v < 0`` (two-sided lighting); (ex, ey,
    ez, ew) the homogeneous view point (``Camera.view_point``: ew = 0 for orthographic)."""
    if nx * (ex - px * ew) + ny * (ey - py * ew) + nz * (ez - pz * ew) < 0.0:
        return -nx, -ny, -nz
    return nx, ny, nz


@kernel
def specular_power(c, alpha):
    """``max(0, c) ** alpha``; by repeated squaring when alpha is a whole number up to
    1024 (the usual case, and 3-10x cheaper than ``pow``; equal to it within rounding)."""
    if c <= 0.0:
        return 1.0 if alpha == 0.0 else 0.0
    n = int(alpha)
    if n != alpha or n > 1024:
        return c ** alpha
    result = 1.0
    while n > 0:
        if n & 1:
            result *= c
        c *= c
        n >>= 1
    return result


@inline_kernel
def light_falloff(lights, li, sx, sy, sz, dist):
    """f = att * spot of point or spot light ``li`` for a surface point at distance
    ``dist`` from it, (sx, sy, sz) the unit vector from the point to the light:
    att = 1 / (kc + kl*d + kq*d^2); spot = smoothstep of the angle off the axis between
    the outer and inner cone (``shading.lights.spot_factor``)."""
    f = 1.0 / (lights[li, 10] + lights[li, 11] * dist + lights[li, 12] * dist * dist)
    if lights[li, 0] == SPOT:
        c = -(sx * lights[li, 7] + sy * lights[li, 8] + sz * lights[li, 9])
        cos_outer, cos_inner = lights[li, 13], lights[li, 14]
        span = cos_inner - cos_outer
        if span > 0.0:
            t = min(max((c - cos_outer) / span, 0.0), 1.0)
        else:
            t = 1.0 if c > cos_outer else 0.0
        f *= t * t * (3.0 - 2.0 * t)
    return f


@inline_kernel
def illuminate(px, py, pz, nx, ny, nz, ex, ey, ez, ew, lights, ambient, materials, o, model):
    """Evaluate A (ambient + diffuse) and S (specular) at one surface point.

    Parameters
    ----------
    px, py, pz : float
        World-space surface point.
    nx, ny, nz : float
        Unit world-space normal (already flipped for two-sided lighting).
    ex, ey, ez, ew : float
        Homogeneous view point (``Camera.view_point``): the eye and 1, or for an
        orthographic camera the unit direction toward it and 0.
    lights : (L, LIGHT_WIDTH) float64
        Rows of :func:`shading.lights.pack_lights`: kind, position (point, spot) or unit
        vector to the light (directional), RGB intensity, spot axis and cone,
        attenuation.
    ambient : (3,) float64
        Scene ambient intensity ``Ia``.
    materials : (O, 10) float64
        Rows of :func:`pack_material`.
    o : int
        Which row (the object).
    model : int
        Illumination model code (``ILLUMINATION_MODELS``).

    Returns
    -------
    ar, ag, ab, sr, sg, sb : float
        Unclamped A and S.
    """
    ar = materials[o, 3] * ambient[0]
    ag = materials[o, 4] * ambient[1]
    ab = materials[o, 5] * ambient[2]
    sr = 0.0
    sg = 0.0
    sb = 0.0
    vx = ex - px * ew
    vy = ey - py * ew
    vz = ez - pz * ew
    vlen2 = vx * vx + vy * vy + vz * vz
    if vlen2 > 0.0:
        inv = 1.0 / math.sqrt(vlen2)
        vx *= inv
        vy *= inv
        vz *= inv
    alpha = materials[o, 9]
    for li in range(lights.shape[0]):
        f = 1.0
        if lights[li, 0] != DIRECTIONAL:
            sx = lights[li, 1] - px
            sy = lights[li, 2] - py
            sz = lights[li, 3] - pz
            slen2 = sx * sx + sy * sy + sz * sz
            if slen2 == 0.0:
                continue
            inv = 1.0 / math.sqrt(slen2)
            sx *= inv
            sy *= inv
            sz *= inv
            if lights[li, 15] != 0.0:
                f = light_falloff(lights, li, sx, sy, sz, math.sqrt(slen2))
        else:
            sx = lights[li, 1]
            sy = lights[li, 2]
            sz = lights[li, 3]
        sn = sx * nx + sy * ny + sz * nz
        if sn <= 0.0:
            continue
        ar += materials[o, 0] * lights[li, 4] * (sn * f)
        ag += materials[o, 1] * lights[li, 5] * (sn * f)
        ab += materials[o, 2] * lights[li, 6] * (sn * f)
        if model == BLINN_PHONG:
            hx = sx + vx
            hy = sy + vy
            hz = sz + vz
            hlen2 = hx * hx + hy * hy + hz * hz
            if hlen2 == 0.0:
                continue
            c = (nx * hx + ny * hy + nz * hz) / math.sqrt(hlen2)
        else:
            rx = 2.0 * sn * nx - sx
            ry = 2.0 * sn * ny - sy
            rz = 2.0 * sn * nz - sz
            c = rx * vx + ry * vy + rz * vz
        spec = specular_power(c, alpha) * f
        sr += materials[o, 6] * lights[li, 4] * spec
        sg += materials[o, 7] * lights[li, 5] * spec
        sb += materials[o, 8] * lights[li, 6] * spec
    return ar, ag, ab, sr, sg, sb
