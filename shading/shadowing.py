"""Shadow-map lookups: V_l, a light's visibility from a surface point, in [0, 1].

The maps (``rasterizer.shadow_pass``) hold, per texel, the linear depth along the light's
view axis of the nearest surface seen from the light (inf where none). A lookup moves the
point along its normal by one texel's world size (normal offset), projects it into the
light's map (a point light: the cube face of the major axis of its direction from the
light), and compares its own linear depth, less a slope-scaled bias, with the (2R+1)^2
texels around it (percentage-closer filtering): V = the fraction not nearer than it.
Texels outside the map's drawn rectangle are lit. References: shadow mapping,
https://developer.nvidia.com/gpugems/gpugems/part-ii-lighting-and-shadows/chapter-11-shadow-map-antialiasing
and normal-offset bias, https://web.archive.org/web/20220414083024/http://www.dissidentlogic.com/old/images/NormalOffsetShadows/GDC_Poster_NormalOffset.png

Map rows (``MAP_WIDTH`` float64 columns): 0-15 world-to-clip matrix (row-major), 16 size
in texels, 17 first texel in the depth array, 18 1 if orthographic, 19 near, 20 far,
21 world size of a texel (orthographic) or per unit of depth (perspective), 22 PCF radius,
23-26 the drawn rectangle (first row, first column, end row, end column, in texels): the
only texels written; every one outside it is lit (nothing was drawn there, and a map's
empty tiles are not written at all).
"""

import math

import numpy as np

from shading._jit import inline_kernel
from shading.lights import POINT

__all__ = ["MAP_WIDTH", "visibility", "MAX_SLOPE"]

MAP_WIDTH = 27
#: The slope-scaled bias uses tan(angle to the light), capped here (grazing light).
MAX_SLOPE = 10.0


@inline_kernel
def _linear_depth(maps, m, x, y, z, w):
    """Distance along the light's view axis of a point with clip coordinates (x, y, z, w)."""
    if maps[m, 18] != 0.0:
        near, far = maps[m, 19], maps[m, 20]
        return ((far - near) * z + (far + near)) * 0.5
    return w


@inline_kernel
def visibility(maps, depth, first, kind, lx, ly, lz, px, py, pz, nx, ny, nz, sx, sy, sz):
    """V in [0, 1] of a light from world point p with unit normal n, s the unit vector
    to the light; ``first`` is the light's first map row (point lights: six, in the order
    +x, -x, +y, -y, +z, -z), (lx, ly, lz) its position (point lights)."""
    m = np.int64(first)
    if kind == POINT:
        dx, dy, dz = px - lx, py - ly, pz - lz
        ax, ay, az = abs(dx), abs(dy), abs(dz)
        if ax >= ay and ax >= az:
            m += 0 if dx > 0 else 1
        elif ay >= az:
            m += 2 if dy > 0 else 3
        else:
            m += 4 if dz > 0 else 5
    M = maps
    # Texel size at p, for the normal offset and the bias.
    w = M[m, 12] * px + M[m, 13] * py + M[m, 14] * pz + M[m, 15]
    z = M[m, 8] * px + M[m, 9] * py + M[m, 10] * pz + M[m, 11]
    texel = M[m, 21] if M[m, 18] != 0.0 else M[m, 21] * max(w, 0.0)
    cos = min(max(nx * sx + ny * sy + nz * sz, 0.0), 1.0)
    tan = math.sqrt(1.0 - cos * cos) / cos if cos > 0.0 else MAX_SLOPE
    radius = np.int64(M[m, 22])
    bias = texel * (0.5 + (radius + 1) * min(tan, MAX_SLOPE))
    qx, qy, qz = px + nx * texel, py + ny * texel, pz + nz * texel
    x = M[m, 0] * qx + M[m, 1] * qy + M[m, 2] * qz + M[m, 3]
    y = M[m, 4] * qx + M[m, 5] * qy + M[m, 6] * qz + M[m, 7]
    z = M[m, 8] * qx + M[m, 9] * qy + M[m, 10] * qz + M[m, 11]
    w = M[m, 12] * qx + M[m, 13] * qy + M[m, 14] * qz + M[m, 15]
    if w <= 0.0:
        return 1.0                  # behind a perspective light: outside its map
    size = np.int64(M[m, 16])
    u = (x / w + 1.0) * 0.5 * size
    v = (1.0 - y / w) * 0.5 * size
    if not (abs(u) < 1e9 and abs(v) < 1e9):
        return 1.0
    receiver = _linear_depth(M, m, x, y, z, w) - bias
    cu, cv = np.int64(math.floor(u)), np.int64(math.floor(v))
    start = np.int64(M[m, 17])
    lit = 0
    r0, c0 = np.int64(M[m, 23]), np.int64(M[m, 24])
    r1, c1 = np.int64(M[m, 25]), np.int64(M[m, 26])
    for i in range(cv - radius, cv + radius + 1):
        for j in range(cu - radius, cu + radius + 1):
            if i < r0 or j < c0 or i >= r1 or j >= c1:      # nothing drawn there
                lit += 1
            elif receiver <= depth[np.uint64(start + i * size + j)]:
                lit += 1
    return lit / ((2 * radius + 1) * (2 * radius + 1))
