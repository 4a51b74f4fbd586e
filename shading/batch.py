"""Phong shading for a row of pixels at once: the same arithmetic as
:func:`shading.surface.shade_surface` and :func:`shading.illumination.illuminate` (identical
results), organised as loops over pixels that LLVM turns into SIMD code.

The tile kernel gathers consecutive visible pixels of one plain Phong object (no texture,
no vertex or face colours) into a *batch* of at most ``BATCH`` pixels; triangle setup
lights flat faces in batches of ``BATCH`` faces the same way. Per pixel it stores
the perspective-correct barycentrics in a scratch array; :func:`interpolate_surface` turns
them into position, unit normal and unit view vector, piece by piece; then
:func:`illuminate_batch` loops over the lights outside and the pixels inside, with
``if``s written as selects (the scalar code's ``continue``s become "keep the old value").

The scratch array is flat float64: row r of the batch layout starts at ``r * BATCH``, so
every access is one base pointer plus a constant offset, which LLVM can prove does not
overlap the others.
"""

import math

import numpy as np

from rasterizer._jit import inline_kernel, kernel
from shading.illumination import BLINN_PHONG
from shading.lights import POINT
from shading.materials import MODE_COLORS, MODE_SHADING, SHADING_MODES

__all__ = ["BATCH", "SCRATCH_ROWS", "B0", "B1", "B2", "INV_S", "PX", "PY", "PZ", "NX", "NY",
           "NZ", "VX", "VY", "VZ", "AR", "AG", "AB", "SR", "SG", "SB", "plain_phong",
           "interpolate_surface", "illuminate_batch"]

PHONG = SHADING_MODES["phong"]

#: Most pixels in one batch (a tile row).
BATCH = 64
#: Scratch rows: barycentrics and 1/s (written by the caller), surface point, normal, view
#: vector, A and S, and the specular term's working rows.
#: (Unsigned offsets: Numba adds a negative-index check to signed ones, and adding a
#: signed offset to an unsigned index would make a float.)
SCRATCH_ROWS = 23
(B0, B1, B2, INV_S, PX, PY, PZ, NX, NY, NZ, VX, VY, VZ, AR, AG, AB, SR, SG, SB, COS, LIT,
 POWER, BASE) = (np.uint64(k * BATCH) for k in range(SCRATCH_ROWS))


@inline_kernel
def plain_phong(o, modes, tex_width):
    """Whether object o is Phong-shaded with neither texture nor vertex or face colours
    (T = 1: the colour is A + S)."""
    uo = np.uint64(o)
    return (modes[uo, MODE_SHADING] == PHONG and tex_width[uo] == 0
            and modes[uo, MODE_COLORS] == 0)


@inline_kernel
def interpolate_surface(f, first, n, faces, world, normal, two_sided, eye, w):
    """Position, unit normal (flipped toward the eye if ``two_sided``) and unit view
    vector of batch pixels ``first .. first + n - 1``, all in face f, from their
    barycentrics in rows B0..B2 of the scratch array ``w`` ((SCRATCH_ROWS * BATCH,)
    float64)."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    wx0, wy0, wz0 = np.float64(world[i0, 0]), np.float64(world[i0, 1]), np.float64(world[i0, 2])
    wx1, wy1, wz1 = np.float64(world[i1, 0]), np.float64(world[i1, 1]), np.float64(world[i1, 2])
    wx2, wy2, wz2 = np.float64(world[i2, 0]), np.float64(world[i2, 1]), np.float64(world[i2, 2])
    nx0, ny0, nz0 = (np.float64(normal[i0, 0]), np.float64(normal[i0, 1]),
                     np.float64(normal[i0, 2]))
    nx1, ny1, nz1 = (np.float64(normal[i1, 0]), np.float64(normal[i1, 1]),
                     np.float64(normal[i1, 2]))
    nx2, ny2, nz2 = (np.float64(normal[i2, 0]), np.float64(normal[i2, 1]),
                     np.float64(normal[i2, 2]))
    ex, ey, ez = eye[0], eye[1], eye[2]
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = w[B0 + k], w[B1 + k], w[B2 + k]
        px = b0 * wx0 + b1 * wx1 + b2 * wx2
        py = b0 * wy0 + b1 * wy1 + b2 * wy2
        pz = b0 * wz0 + b1 * wz1 + b2 * wz2
        nx = b0 * nx0 + b1 * nx1 + b2 * nx2
        ny = b0 * ny0 + b1 * ny1 + b2 * ny2
        nz = b0 * nz0 + b1 * nz1 + b2 * nz2
        length2 = nx * nx + ny * ny + nz * nz
        inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 1.0    # x * 1.0 == x
        nx *= inv
        ny *= inv
        nz *= inv
        if two_sided:                           # shading.illumination.face_toward
            away = nx * (ex - px) + ny * (ey - py) + nz * (ez - pz) < 0.0
            nx = -nx if away else nx
            ny = -ny if away else ny
            nz = -nz if away else nz
        vx, vy, vz = ex - px, ey - py, ez - pz
        vlen2 = vx * vx + vy * vy + vz * vz
        inv = 1.0 / math.sqrt(vlen2) if vlen2 > 0.0 else 1.0
        w[PX + k], w[PY + k], w[PZ + k] = px, py, pz
        w[NX + k], w[NY + k], w[NZ + k] = nx, ny, nz
        w[VX + k], w[VY + k], w[VZ + k] = vx * inv, vy * inv, vz * inv


@kernel
def illuminate_batch(n, o, lights, ambient, materials, model, w):
    """A and S (rows AR..SB) of batch pixels 0 .. n-1 of object o, from the surface rows
    written by :func:`interpolate_surface`. See :func:`shading.illumination.illuminate`."""
    uo = np.uint64(o)
    un = np.uint64(n)
    ka_r, ka_g, ka_b = materials[uo, 3] * ambient[0], materials[uo, 4] * ambient[1], \
        materials[uo, 5] * ambient[2]
    for k in range(un):
        w[AR + k], w[AG + k], w[AB + k] = ka_r, ka_g, ka_b
        w[SR + k], w[SG + k], w[SB + k] = 0.0, 0.0, 0.0
    alpha = materials[uo, 9]
    whole = int(alpha)
    by_squaring = whole == alpha and whole <= 1024      # as shading.illumination.specular_power
    for li in range(lights.shape[0]):
        point = lights[li, 0] == POINT
        lx, ly, lz = lights[li, 1], lights[li, 2], lights[li, 3]
        dr = materials[uo, 0] * lights[li, 4]
        dg = materials[uo, 1] * lights[li, 5]
        db = materials[uo, 2] * lights[li, 6]
        for k in range(un):
            px, py, pz = w[PX + k], w[PY + k], w[PZ + k]
            nx, ny, nz = w[NX + k], w[NY + k], w[NZ + k]
            if point:
                sx, sy, sz = lx - px, ly - py, lz - pz
                slen2 = sx * sx + sy * sy + sz * sz
                inv = 1.0 / math.sqrt(slen2) if slen2 != 0.0 else 1.0
                sx *= inv
                sy *= inv
                sz *= inv
                lit = slen2 != 0.0
            else:
                sx, sy, sz = lx, ly, lz
                lit = True
            sn = sx * nx + sy * ny + sz * nz
            lit = lit & (sn > 0.0)
            w[AR + k] = w[AR + k] + dr * sn if lit else w[AR + k]
            w[AG + k] = w[AG + k] + dg * sn if lit else w[AG + k]
            w[AB + k] = w[AB + k] + db * sn if lit else w[AB + k]
            if model == BLINN_PHONG:
                hx, hy, hz = sx + w[VX + k], sy + w[VY + k], sz + w[VZ + k]
                hlen2 = hx * hx + hy * hy + hz * hz
                c = (nx * hx + ny * hy + nz * hz) / math.sqrt(hlen2)
                lit = lit & (hlen2 != 0.0)
            else:
                sn2 = 2.0 * sn
                rx, ry, rz = sn2 * nx - sx, sn2 * ny - sy, sn2 * nz - sz
                c = rx * w[VX + k] + ry * w[VY + k] + rz * w[VZ + k]
            w[COS + k] = c
            w[LIT + k] = 1.0 if lit else 0.0
        # specular_power(c, alpha), by repeated squaring with the exponent's bits outside.
        if by_squaring:
            for k in range(un):
                w[POWER + k] = 1.0
                w[BASE + k] = w[COS + k]
            e = whole
            while e > 0:
                if e & 1:
                    for k in range(un):
                        w[POWER + k] *= w[BASE + k]
                for k in range(un):
                    w[BASE + k] *= w[BASE + k]
                e >>= 1
        else:
            for k in range(un):
                w[POWER + k] = w[COS + k] ** alpha if w[COS + k] > 0.0 else 0.0
        zero = 1.0 if alpha == 0.0 else 0.0
        sr = materials[uo, 6] * lights[li, 4]
        sg = materials[uo, 7] * lights[li, 5]
        sb = materials[uo, 8] * lights[li, 6]
        for k in range(un):
            spec = w[POWER + k] if w[COS + k] > 0.0 else zero
            lit = w[LIT + k] != 0.0
            w[SR + k] = w[SR + k] + sr * spec if lit else w[SR + k]
            w[SG + k] = w[SG + k] + sg * spec if lit else w[SG + k]
            w[SB + k] = w[SB + k] + sb * spec if lit else w[SB + k]
