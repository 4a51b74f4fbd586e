"""Batched shading: the fast renderer's only shading code. A batch is up to ``BATCH``
visible pixels (fragments) of one object; a single pixel is a batch of one. The
arithmetic is that of :func:`shading.illumination.illuminate` and the lecture's model, in
the same order of operations (identical results), organised as loops over the fragments
that LLVM turns into SIMD code.

The tile shade pass (``rasterizer.tile_shade``) writes each fragment's perspective-correct
barycentrics into rows B0..B2 of a scratch array, then calls, per run of fragments of one
face, the functions below that fill the other rows:

    UV and its screen derivatives   uv_run (textures, normal maps)
    T (what multiplies kd and ka)   vertex_colors_run, face_colors_run; texture_run (once
                                    per batch, after every run has its UVs)
    A, S for flat / gouraud         flat_run, gouraud_run
    surface point, normal, view     interpolate_surface (Phong, and wherever normals are wanted)
    normal alone                    interpolate_normal (the normal buffer of Gouraud, unlit)
    normal-mapped normal            normal_map_run (Phong)

and per batch :func:`illuminate_batch` (Phong: lights outside, fragments inside, ``if``s as
selects) or :func:`unlit_batch`. The colour is then ``T*A + S``. Triangle setup lights flat
faces in batches of ``BATCH`` faces through the same :func:`illuminate_batch`.

The scratch array is flat float64: row r starts at ``r * BATCH``, so every access is one
base pointer plus a constant offset, which LLVM can prove does not overlap the others
(the rows: ``shading.batch_rows``).
"""

import math

import numpy as np

from shading._calls import address_caller
from shading.batch_rows import (AB, AG, AR, B0, B1, B2, BASE, BATCH, COS, DUDX, DUDY,
                                 DVDX, DVDY, FALL, INV_S, LIT, LX, LY, LZ, NX, NY, NZ, POWER,
                                 PX, PY, PZ,
                                 SB, SCRATCH_ROWS, SG, SR, TB, TG, TR, U, V, VIS, VX, VY, VZ,
                                 XB, XG, XR)
from shading._jit import inline_kernel, kernel
from shading.illumination import BLINN_PHONG, face_toward, illuminate, light_falloff
from shading.lights import DIRECTIONAL
from shading.shadowing import visibility
from shading.normal_maps import perturb_normal
from shading.textures import BASE_SLOT, NORMAL_SLOT, P_NORMAL_SCALE, face_uv, sample_rows, uv_at

__all__ = ["BATCH", "SCRATCH_ROWS", "B0", "B1", "B2", "INV_S", "PX", "PY", "PZ", "NX", "NY",
           "NZ", "VX", "VY", "VZ", "AR", "AG", "AB", "SR", "SG", "SB", "TR", "TG", "TB", "U", "V",
           "DUDX", "DVDX", "DUDY", "DVDY", "uv_run", "normal_map_run",
           "interpolate_surface", "interpolate_normal", "illuminate_batch", "unlit_batch", "flat_run",
           "gouraud_run", "vertex_colors_run", "face_colors_run", "texture_run", "reset_t",
           "shadow_row", "shadowed_light_run", "call_shadow_row", "call_shadowed_light_run",
           "call_illuminate_batch"]

@inline_kernel
def _corner_normals(f, faces, normal):
    """The vertex normals of face f's three corners, as nine float64s."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    return (np.float64(normal[i0, 0]), np.float64(normal[i0, 1]), np.float64(normal[i0, 2]),
            np.float64(normal[i1, 0]), np.float64(normal[i1, 1]), np.float64(normal[i1, 2]),
            np.float64(normal[i2, 0]), np.float64(normal[i2, 1]), np.float64(normal[i2, 2]))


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
    nx0, ny0, nz0, nx1, ny1, nz1, nx2, ny2, nz2 = _corner_normals(f, faces, normal)
    ex, ey, ez, ew = eye[0], eye[1], eye[2], eye[3]      # homogeneous view point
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
            away = nx * (ex - px * ew) + ny * (ey - py * ew) + nz * (ez - pz * ew) < 0.0
            nx = -nx if away else nx
            ny = -ny if away else ny
            nz = -nz if away else nz
        vx, vy, vz = ex - px * ew, ey - py * ew, ez - pz * ew
        vlen2 = vx * vx + vy * vy + vz * vz
        inv = 1.0 / math.sqrt(vlen2) if vlen2 > 0.0 else 1.0
        w[PX + k], w[PY + k], w[PZ + k] = px, py, pz
        w[NX + k], w[NY + k], w[NZ + k] = nx, ny, nz
        w[VX + k], w[VY + k], w[VZ + k] = vx * inv, vy * inv, vz * inv


@inline_kernel
def interpolate_normal(f, first, n, faces, normal, w):
    """:func:`interpolate_surface`'s unit normal alone (rows NX..NZ), not flipped, for
    the normal buffer of a one-sided object whose colour needs no surface point
    (Gouraud, unlit): the same arithmetic, so the same bits."""
    nx0, ny0, nz0, nx1, ny1, nz1, nx2, ny2, nz2 = _corner_normals(f, faces, normal)
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = w[B0 + k], w[B1 + k], w[B2 + k]
        nx = b0 * nx0 + b1 * nx1 + b2 * nx2
        ny = b0 * ny0 + b1 * ny1 + b2 * ny2
        nz = b0 * nz0 + b1 * nz1 + b2 * nz2
        length2 = nx * nx + ny * ny + nz * nz
        inv = 1.0 / math.sqrt(length2) if length2 > 0.0 else 1.0
        w[NX + k], w[NY + k], w[NZ + k] = nx * inv, ny * inv, nz * inv


@kernel
def illuminate_batch(n, o, lights, ambient, materials, model, w, maps, depth, shadow_call):
    """A and S (rows AR..SB) of batch pixels 0 .. n-1 of object o, from the surface rows
    written by :func:`interpolate_surface`. See :func:`shading.illumination.illuminate`.
    A light with a shadow map (column 16 >= 0) is multiplied by its visibility
    (``shading.shadowing``; ``maps``, ``depth``) at each pixel, from :func:`shadow_row`
    at address ``shadow_call`` (``call_shadow_row``; 0 when no light has a map)."""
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
        positional = lights[li, 0] != DIRECTIONAL
        falloff = lights[li, 15] != 0.0
        shadowed = lights[li, 16] >= 0.0
        if shadowed:
            call_shadow_row(shadow_call, (np.int64(0), np.int64(n), np.int64(li), lights, maps,
                                          depth, w))
        lx, ly, lz = lights[li, 1], lights[li, 2], lights[li, 3]
        dr = materials[uo, 0] * lights[li, 4]
        dg = materials[uo, 1] * lights[li, 5]
        db = materials[uo, 2] * lights[li, 6]
        # One straight loop per step, the light's kind and the model decided outside
        # them, so that LLVM vectorises each (with those branches inside, the loop over
        # the batch stayed scalar): the unit direction to the light (rows LX..LZ; LIT
        # where it has one), its falloff and visibility (row FALL), then the diffuse
        # term and the specular cosine.
        if positional:
            for k in range(un):
                sx, sy, sz = lx - w[PX + k], ly - w[PY + k], lz - w[PZ + k]
                slen2 = sx * sx + sy * sy + sz * sz
                inv = 1.0 / math.sqrt(slen2) if slen2 != 0.0 else 1.0
                w[LX + k], w[LY + k], w[LZ + k] = sx * inv, sy * inv, sz * inv
                w[LIT + k] = 1.0 if slen2 != 0.0 else 0.0
                w[FALL + k] = 1.0
            if falloff:             # attenuation and spot cone (shading.illumination)
                for k in range(un):
                    sx, sy, sz = lx - w[PX + k], ly - w[PY + k], lz - w[PZ + k]
                    w[FALL + k] = light_falloff(lights, li, w[LX + k], w[LY + k], w[LZ + k],
                                                math.sqrt(sx * sx + sy * sy + sz * sz))
        else:
            for k in range(un):
                w[LX + k], w[LY + k], w[LZ + k] = lx, ly, lz
                w[LIT + k] = 1.0
                w[FALL + k] = 1.0
        if shadowed:
            for k in range(un):
                w[FALL + k] = w[FALL + k] * w[VIS + k]
        for k in range(un):         # Lambert: n . l into COS for the next loop
            sn = w[LX + k] * w[NX + k] + w[LY + k] * w[NY + k] + w[LZ + k] * w[NZ + k]
            lit = (w[LIT + k] != 0.0) & (sn > 0.0)
            snf = sn * w[FALL + k]
            # The term times 0 or 1, not ``A + t if lit else A``: LLVM makes a masked
            # store of that, several times slower than a plain one on AMD's Zen 3. The
            # same values: t is finite, and A + (+-0.0) is A (A is never -0.0).
            on = np.float64(lit)
            w[AR + k] = w[AR + k] + dr * snf * on
            w[AG + k] = w[AG + k] + dg * snf * on
            w[AB + k] = w[AB + k] + db * snf * on
            w[COS + k] = sn
            w[LIT + k] = 1.0 if lit else 0.0
        if model == BLINN_PHONG:
            for k in range(un):
                hx, hy, hz = w[LX + k] + w[VX + k], w[LY + k] + w[VY + k], w[LZ + k] + w[VZ + k]
                hlen2 = hx * hx + hy * hy + hz * hz
                w[COS + k] = (w[NX + k] * hx + w[NY + k] * hy + w[NZ + k] * hz) / math.sqrt(hlen2)
                w[LIT + k] = 1.0 if (w[LIT + k] != 0.0) & (hlen2 != 0.0) else 0.0
        else:
            for k in range(un):
                sn2 = 2.0 * w[COS + k]
                rx = sn2 * w[NX + k] - w[LX + k]
                ry = sn2 * w[NY + k] - w[LY + k]
                rz = sn2 * w[NZ + k] - w[LZ + k]
                w[COS + k] = rx * w[VX + k] + ry * w[VY + k] + rz * w[VZ + k]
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
            spec = (w[POWER + k] if w[COS + k] > 0.0 else zero) * w[FALL + k]
            lit = w[LIT + k] != 0.0
            on = np.float64(lit)              # (as for A above)
            w[SR + k] = w[SR + k] + sr * spec * on
            w[SG + k] = w[SG + k] + sg * spec * on
            w[SB + k] = w[SB + k] + sb * spec * on


@kernel
def shadow_row(first, n, li, lights, maps, depth, w):
    """V of light li (which has a shadow map) at batch fragments first .. first+n-1 into
    row VIS, from their surface points and normals (rows PX.., NX..)."""
    kind = lights[li, 0]
    lx, ly, lz = lights[li, 1], lights[li, 2], lights[li, 3]
    m = lights[li, 16]
    for k in range(np.uint64(first), np.uint64(first + n)):
        px, py, pz = w[PX + k], w[PY + k], w[PZ + k]
        if kind == DIRECTIONAL:
            sx, sy, sz = lx, ly, lz
        else:
            sx, sy, sz = lx - px, ly - py, lz - pz
            length = math.sqrt(sx * sx + sy * sy + sz * sz)
            inv = 1.0 / length if length > 0.0 else 1.0
            sx, sy, sz = sx * inv, sy * inv, sz * inv
        w[VIS + k] = visibility(maps, depth, m, kind, lx, ly, lz, px, py, pz, w[NX + k],
                                w[NY + k], w[NZ + k], sx, sy, sz)


#: Calls :func:`shadow_row` by address (``shading._calls``): shadow code is compiled only
#: for scenes with shadows. Arguments (first, n, li: int64, lights, maps, depth, w).
call_shadow_row = address_caller(shadow_row)

#: Calls :func:`illuminate_batch` by address (from the shade pass: compiled once, not
#: again inside each variant of it). Arguments (n, o: int64, lights, ambient, materials,
#: model: int32, w, maps, depth, shadow_call: int64).
call_illuminate_batch = address_caller(illuminate_batch)


@kernel
def _light_terms(px, py, pz, nx, ny, nz, two_sided, eye, lights, ambient, materials, o,
                 model):
    """A and S at one point (normal flipped toward the eye if ``two_sided``), out of line
    so that ``illuminate`` is compiled once for ``shadowed_light_run``."""
    if two_sided:
        nx, ny, nz = face_toward(px, py, pz, nx, ny, nz, eye[0], eye[1], eye[2], eye[3])
    return illuminate(px, py, pz, nx, ny, nz, eye[0], eye[1], eye[2], eye[3], lights,
                      ambient, materials, o, model)


@inline_kernel
def _vertex_terms(i, world, normal, two_sided, eye, lights, ambient, materials, o, model):
    """A and S at vertex i (as ``rasterizer.vertex_stage.light_vertices``)."""
    return _light_terms(np.float64(world[i, 0]), np.float64(world[i, 1]),
                        np.float64(world[i, 2]), np.float64(normal[i, 0]),
                        np.float64(normal[i, 1]), np.float64(normal[i, 2]), two_sided, eye,
                        lights, ambient, materials, o, model)


@kernel
def shadowed_light_run(f, first, n, li, flat, faces, world, normal, face_n, two_sided, eye,
                       lights, ambient0, materials, o, model, maps, depth, w):
    """Flat or Gouraud fragments first .. first+n-1 of face f: add light li's terms (it
    has a shadow map, so the prelit A and S leave it out) times its visibility at each
    fragment. Flat: the light's A and S at the centroid with the face normal ``face_n``;
    Gouraud: at the vertices (normals flipped toward the eye if two-sided), interpolated.
    ``ambient0`` is (3,) zeros (only the light's own terms)."""
    one = lights[li:li + 1]
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    if flat:
        cx = (np.float64(world[i0, 0]) + world[i1, 0] + world[i2, 0]) / 3.0
        cy = (np.float64(world[i0, 1]) + world[i1, 1] + world[i2, 1]) / 3.0
        cz = (np.float64(world[i0, 2]) + world[i1, 2] + world[i2, 2]) / 3.0
        nx, ny, nz = (np.float64(face_n[f, 0]), np.float64(face_n[f, 1]),
                      np.float64(face_n[f, 2]))
        a0 = _light_terms(cx, cy, cz, nx, ny, nz, np.int32(0), eye, one, ambient0, materials, o,
                          model)
        a1 = a2 = a0
        for k in range(np.uint64(first), np.uint64(first + n)):     # offset by the face normal
            w[NX + k], w[NY + k], w[NZ + k] = nx, ny, nz
    else:
        a0 = _vertex_terms(i0, world, normal, two_sided, eye, one, ambient0, materials, o, model)
        a1 = _vertex_terms(i1, world, normal, two_sided, eye, one, ambient0, materials, o, model)
        a2 = _vertex_terms(i2, world, normal, two_sided, eye, one, ambient0, materials, o, model)
    shadow_row(first, n, li, lights, maps, depth, w)
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = (1.0, 0.0, 0.0) if flat else (w[B0 + k], w[B1 + k], w[B2 + k])
        v = w[VIS + k]
        w[AR + k] += v * (b0 * a0[0] + b1 * a1[0] + b2 * a2[0])
        w[AG + k] += v * (b0 * a0[1] + b1 * a1[1] + b2 * a2[1])
        w[AB + k] += v * (b0 * a0[2] + b1 * a1[2] + b2 * a2[2])
        w[SR + k] += v * (b0 * a0[3] + b1 * a1[3] + b2 * a2[3])
        w[SG + k] += v * (b0 * a0[4] + b1 * a1[4] + b2 * a2[4])
        w[SB + k] += v * (b0 * a0[5] + b1 * a1[5] + b2 * a2[5])


#: Calls :func:`shadowed_light_run` by address. Arguments (f: uint64, first, n, li: int64,
#: flat: bool, faces, world, normal, face_n, two_sided: int32, eye, lights, ambient0,
#: materials, o: int64, model: int32, maps, depth, w).
call_shadowed_light_run = address_caller(shadowed_light_run)


@inline_kernel
def unlit_batch(n, o, materials, w):
    """Unlit: A = kd, S = 0 for fragments 0 .. n-1 (the colour is T*kd)."""
    uo = np.uint64(o)
    kr, kg, kb = materials[uo, 0], materials[uo, 1], materials[uo, 2]
    for k in range(np.uint64(n)):
        w[AR + k], w[AG + k], w[AB + k] = kr, kg, kb
        w[SR + k], w[SG + k], w[SB + k] = 0.0, 0.0, 0.0


@inline_kernel
def flat_run(f, first, n, face_a, face_s, w):
    """Flat: A and S of face f (lit once at its centroid) for fragments first .. first+n-1."""
    uf = np.uint64(f)
    ar, ag, ab = np.float64(face_a[uf, 0]), np.float64(face_a[uf, 1]), np.float64(face_a[uf, 2])
    sr, sg, sb = np.float64(face_s[uf, 0]), np.float64(face_s[uf, 1]), np.float64(face_s[uf, 2])
    for k in range(np.uint64(first), np.uint64(first + n)):
        w[AR + k], w[AG + k], w[AB + k] = ar, ag, ab
        w[SR + k], w[SG + k], w[SB + k] = sr, sg, sb


@inline_kernel
def gouraud_run(f, first, n, faces, vert_a, vert_s, w):
    """Gouraud: A and S interpolated from face f's vertices (unclamped) for fragments
    first .. first+n-1."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    ar0, ag0, ab0 = np.float64(vert_a[i0, 0]), np.float64(vert_a[i0, 1]), np.float64(vert_a[i0, 2])
    ar1, ag1, ab1 = np.float64(vert_a[i1, 0]), np.float64(vert_a[i1, 1]), np.float64(vert_a[i1, 2])
    ar2, ag2, ab2 = np.float64(vert_a[i2, 0]), np.float64(vert_a[i2, 1]), np.float64(vert_a[i2, 2])
    sr0, sg0, sb0 = np.float64(vert_s[i0, 0]), np.float64(vert_s[i0, 1]), np.float64(vert_s[i0, 2])
    sr1, sg1, sb1 = np.float64(vert_s[i1, 0]), np.float64(vert_s[i1, 1]), np.float64(vert_s[i1, 2])
    sr2, sg2, sb2 = np.float64(vert_s[i2, 0]), np.float64(vert_s[i2, 1]), np.float64(vert_s[i2, 2])
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = w[B0 + k], w[B1 + k], w[B2 + k]
        w[AR + k] = b0 * ar0 + b1 * ar1 + b2 * ar2
        w[AG + k] = b0 * ag0 + b1 * ag1 + b2 * ag2
        w[AB + k] = b0 * ab0 + b1 * ab1 + b2 * ab2
        w[SR + k] = b0 * sr0 + b1 * sr1 + b2 * sr2
        w[SG + k] = b0 * sg0 + b1 * sg1 + b2 * sg2
        w[SB + k] = b0 * sb0 + b1 * sb1 + b2 * sb2


@inline_kernel
def reset_t(n, w):
    """T = 1 for fragments 0 .. n-1."""
    for k in range(np.uint64(n)):
        w[TR + k], w[TG + k], w[TB + k] = 1.0, 1.0, 1.0


@inline_kernel
def vertex_colors_run(f, first, n, faces, vertex_colors, w):
    """T *= the vertex colour interpolated in face f (T is 1 before: 1 * x == x)."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    r0, g0, c0 = vertex_colors[i0, 0], vertex_colors[i0, 1], vertex_colors[i0, 2]
    r1, g1, c1 = vertex_colors[i1, 0], vertex_colors[i1, 1], vertex_colors[i1, 2]
    r2, g2, c2 = vertex_colors[i2, 0], vertex_colors[i2, 1], vertex_colors[i2, 2]
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = w[B0 + k], w[B1 + k], w[B2 + k]
        w[TR + k] *= b0 * r0 + b1 * r1 + b2 * r2
        w[TG + k] *= b0 * g0 + b1 * g1 + b2 * g2
        w[TB + k] *= b0 * c0 + b1 * c1 + b2 * c2


@inline_kernel
def face_colors_run(f, first, n, face_colors, w):
    """T *= face f's colour."""
    uf = np.uint64(f)
    r, g, b = face_colors[uf, 0], face_colors[uf, 1], face_colors[uf, 2]
    for k in range(np.uint64(first), np.uint64(first + n)):
        w[TR + k] *= r
        w[TG + k] *= g
        w[TB + k] *= b


@inline_kernel
def uv_run(f, first, n, faces, uv, grad, w):
    """UV and its derivatives per pixel (rows U, V, DUDX..DVDY) of fragments first ..
    first+n-1 in face f, from their barycentrics and 1/s (rows B0..B2, INV_S) and the
    piece's barycentric gradients ``grad`` (``shading.textures.uv_at``)."""
    corners, sums = face_uv(f, faces, uv, grad)
    for k in range(np.uint64(first), np.uint64(first + n)):
        u, v, dudx, dvdx, dudy, dvdy = uv_at(w[B0 + k], w[B1 + k], w[B2 + k], w[INV_S + k],
                                             corners, sums)
        w[U + k], w[V + k] = u, v
        w[DUDX + k], w[DVDX + k], w[DUDY + k], w[DVDY + k] = dudx, dvdx, dudy, dvdy


@inline_kernel
def texture_run(first, n, o, colors, w):
    """T *= the base colour texture's RGB (shading.textures.sample_rows) at the UV
    rows written by :func:`uv_run`."""
    # (int64 offsets whatever the caller passes: a literal 0 from the shade pass compiled
    # the whole sampler a second time for Literal[int](0), ~6 s of a cold textured render)
    sample_rows(colors.texels, colors.tex_levels, colors.tex_params, o, np.int64(BASE_SLOT), w,
                np.int64(first), np.int64(n))
    for k in range(np.uint64(first), np.uint64(first + n)):
        w[TR + k] *= w[XR + k]
        w[TG + k] *= w[XG + k]
        w[TB + k] *= w[XB + k]


@kernel
def normal_map_run(f, first, n, o, faces, normal, colors, w):
    """Replace the unit normals (rows NX..NZ, from :func:`interpolate_surface`) of
    fragments first .. first+n-1 in face f by the normal-mapped ones
    (``shading.normal_maps``), with the world tangents of ``colors.tangent``. A normal
    that was flipped toward the eye (two-sided) flips its whole frame."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    tan = colors.tangent
    scale = colors.tex_params[o, P_NORMAL_SCALE]
    tw = np.float64(tan[i0, 3])
    sample_rows(colors.texels, colors.tex_levels, colors.tex_params, o, np.int64(NORMAL_SLOT), w,
                np.int64(first), np.int64(n))
    for k in range(np.uint64(first), np.uint64(first + n)):
        b0, b1, b2 = w[B0 + k], w[B1 + k], w[B2 + k]
        tx = b0 * tan[i0, 0] + b1 * tan[i1, 0] + b2 * tan[i2, 0]
        ty = b0 * tan[i0, 1] + b1 * tan[i1, 1] + b2 * tan[i2, 1]
        tz = b0 * tan[i0, 2] + b1 * tan[i1, 2] + b2 * tan[i2, 2]
        rx = b0 * normal[i0, 0] + b1 * normal[i1, 0] + b2 * normal[i2, 0]
        ry = b0 * normal[i0, 1] + b1 * normal[i1, 1] + b2 * normal[i2, 1]
        rz = b0 * normal[i0, 2] + b1 * normal[i1, 2] + b2 * normal[i2, 2]
        nx, ny, nz = w[NX + k], w[NY + k], w[NZ + k]
        flipped = nx * rx + ny * ry + nz * rz < 0.0
        if flipped:
            nx, ny, nz = -nx, -ny, -nz
        px, py, pz = perturb_normal(nx, ny, nz, tx, ty, tz, tw, w[XR + k], w[XG + k], w[XB + k],
                                    scale)
        if flipped:
            px, py, pz = -px, -py, -pz
        w[NX + k], w[NY + k], w[NZ + k] = px, py, pz
