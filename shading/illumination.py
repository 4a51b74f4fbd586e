"""The three-component illumination model, as Numba functions called from the kernels.

Per colour channel, everything in world space (see README "Conventions")::

    A = ka*Ia + sum_l kd*Il*max(0, s.n)          (ambient + diffuse, multiplied by texture)
    S = sum_l ks*Il*spec                          (specular, added after the texture)
    Phong:       spec = max(0, r.v)^alpha,  r = 2(s.n)n - s
    Blinn-Phong: spec = max(0, n.h)^alpha,  h = (s+v)/|s+v|
    spec = 0 wherever s.n <= 0

The final colour ``T*A + S`` is clamped to [0, 1] by the caller. Materials reach the
kernels packed as rows of :func:`pack_material`.
"""

import math

import numpy as np

from rasterizer._jit import kernel
from shading.lights import POINT
from shading.materials import ILLUMINATION_MODELS

__all__ = ["illuminate", "face_toward", "pack_material", "MATERIAL_WIDTH", "BLINN_PHONG"]

BLINN_PHONG = ILLUMINATION_MODELS["blinn-phong"]
#: Columns of a packed material row: kd rgb, ka rgb, ks rgb, shininess.
MATERIAL_WIDTH = 10


def pack_material(material):
    """One (10,) float64 row: ``kd[0:3], ka[3:6], ks[6:9], shininess[9]``."""
    return np.concatenate([material.diffuse, material.ambient, material.specular,
                           [material.shininess]]).astype(np.float64)


@kernel
def face_toward(px, py, pz, nx, ny, nz, ex, ey, ez):
    """The normal flipped toward the eye where ``n.v < 0`` (two-sided lighting)."""
    if nx * (ex - px) + ny * (ey - py) + nz * (ez - pz) < 0.0:
        return -nx, -ny, -nz
    return nx, ny, nz


@kernel
def illuminate(px, py, pz, nx, ny, nz, ex, ey, ez,
               light_kinds, light_vectors, light_rgb, ambient, material, model):
    """Evaluate A (ambient + diffuse) and S (specular) at one surface point.

    Parameters
    ----------
    px, py, pz : float
        World-space surface point.
    nx, ny, nz : float
        Unit world-space normal (already flipped for two-sided lighting).
    ex, ey, ez : float
        World-space eye position.
    light_kinds : (L,) int32
    light_vectors : (L, 3) float64
        Position (point) or unit vector to the light (directional).
    light_rgb : (L, 3) float64
    ambient : (3,) float64
        Scene ambient intensity ``Ia``.
    material : (10,) float64
        A row of :func:`pack_material`.
    model : int
        Illumination model code (``ILLUMINATION_MODELS``).

    Returns
    -------
    ar, ag, ab, sr, sg, sb : float
        Unclamped A and S.
    """
    ar = material[3] * ambient[0]
    ag = material[4] * ambient[1]
    ab = material[5] * ambient[2]
    sr = 0.0
    sg = 0.0
    sb = 0.0
    vx = ex - px
    vy = ey - py
    vz = ez - pz
    vlen = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vlen > 0.0:
        vx /= vlen
        vy /= vlen
        vz /= vlen
    alpha = material[9]
    for li in range(light_kinds.shape[0]):
        if light_kinds[li] == POINT:
            sx = light_vectors[li, 0] - px
            sy = light_vectors[li, 1] - py
            sz = light_vectors[li, 2] - pz
            slen = math.sqrt(sx * sx + sy * sy + sz * sz)
            if slen == 0.0:
                continue
            sx /= slen
            sy /= slen
            sz /= slen
        else:
            sx = light_vectors[li, 0]
            sy = light_vectors[li, 1]
            sz = light_vectors[li, 2]
        sn = sx * nx + sy * ny + sz * nz
        if sn <= 0.0:
            continue
        ar += material[0] * light_rgb[li, 0] * sn
        ag += material[1] * light_rgb[li, 1] * sn
        ab += material[2] * light_rgb[li, 2] * sn
        if model == BLINN_PHONG:
            hx = sx + vx
            hy = sy + vy
            hz = sz + vz
            hlen = math.sqrt(hx * hx + hy * hy + hz * hz)
            if hlen == 0.0:
                continue
            c = (nx * hx + ny * hy + nz * hz) / hlen
        else:
            rx = 2.0 * sn * nx - sx
            ry = 2.0 * sn * ny - sy
            rz = 2.0 * sn * nz - sz
            c = rx * vx + ry * vy + rz * vz
        spec = max(0.0, c) ** alpha
        sr += material[6] * light_rgb[li, 0] * spec
        sg += material[7] * light_rgb[li, 1] * spec
        sb += material[8] * light_rgb[li, 2] * spec
    return ar, ag, ab, sr, sg, sb
