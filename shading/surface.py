"""Shading one visible pixel: the colour and shading normal of a surface point, given its
source face and perspective-correct barycentrics. Called from the tile kernel once per
visible pixel (deferred shading), with the mode chosen by integer code.

    flat     A, S of the face (computed once in triangle setup); T per pixel
    gouraud  A, S of the vertices (vertex stage), interpolated; T per pixel
    phong    normal and position interpolated, normal renormalised, A and S per pixel
    unlit    T * kd

with T = texture(uv) * vertex colour * face colour, and colour = T*A + S, clamped.
"""

import math

import numpy as np

from rasterizer._jit import inline_kernel
from shading.illumination import face_toward, illuminate
from shading.materials import (FACE_COLORS, MODE_COLORS, MODE_ILLUMINATION, MODE_SHADING,
                               MODE_TWO_SIDED, SHADING_MODES, VERTEX_COLORS)
from shading.textures import sample_bilinear

__all__ = ["shade_surface"]

UNLIT = SHADING_MODES["unlit"]
FLAT = SHADING_MODES["flat"]
GOURAUD = SHADING_MODES["gouraud"]
PHONG = SHADING_MODES["phong"]


@inline_kernel
def shade_surface(f, b0, b1, b2, faces, face_object, world, normal, uv, vertex_colors,
                  face_colors, vert_a, vert_s, face_a, face_s, face_n, modes, materials,
                  tex_offset, tex_width, tex_height, texels, lights, ambient, eye, want_normal):
    """Colour and normal at barycentrics (b0, b1, b2) of global face f.

    Parameters
    ----------
    f : uint64
        Global face index (unsigned: see ``rasterizer.tile_raster``).
    b0, b1, b2 : float
        Perspective-correct barycentrics in the face (sum 1).
    faces, face_object, face_colors : packed faces (see ``rasterizer.pack.PackedScene``)
    world, normal : (V, 3) float32
        World positions and unit normals from the vertex stage.
    uv, vertex_colors : packed per-vertex attributes
    vert_a, vert_s : (V, 3) float32
        Gouraud A and S per vertex (only read for Gouraud objects).
    face_a, face_s, face_n : (F, 3) float32
        Flat A, S and geometric normal per face (only read for flat objects).
    modes, materials, tex_offset, tex_width, tex_height, texels : packed per-object data
    want_normal : bool
        Whether the caller uses the returned normal (Gouraud and unlit skip it if not).
    lights, ambient, eye : packed lights, ambient intensity and eye, world space

    Returns
    -------
    r, g, b : float
        Unclamped colour.
    nx, ny, nz : float
        Unit world-space shading normal (0 when not wanted and not needed).
    """
    # Unsigned indices: Numba adds a negative-index check to every signed one.
    o = np.uint64(face_object[f])
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    mode = modes[o, MODE_SHADING]
    # T: what multiplies kd and ka.
    tr = 1.0
    tg = 1.0
    tb = 1.0
    if modes[o, MODE_COLORS] & VERTEX_COLORS:
        tr = b0 * vertex_colors[i0, 0] + b1 * vertex_colors[i1, 0] + b2 * vertex_colors[i2, 0]
        tg = b0 * vertex_colors[i0, 1] + b1 * vertex_colors[i1, 1] + b2 * vertex_colors[i2, 1]
        tb = b0 * vertex_colors[i0, 2] + b1 * vertex_colors[i1, 2] + b2 * vertex_colors[i2, 2]
    if modes[o, MODE_COLORS] & FACE_COLORS:
        tr *= face_colors[f, 0]
        tg *= face_colors[f, 1]
        tb *= face_colors[f, 2]
    if tex_width[o] > 0:
        u = b0 * uv[i0, 0] + b1 * uv[i1, 0] + b2 * uv[i2, 0]
        v = b0 * uv[i0, 1] + b1 * uv[i1, 1] + b2 * uv[i2, 1]
        xr, xg, xb = sample_bilinear(texels, tex_offset[o], tex_width[o], tex_height[o], u, v)
        tr *= xr
        tg *= xg
        tb *= xb

    if mode == FLAT:
        nx, ny, nz = np.float64(face_n[f, 0]), np.float64(face_n[f, 1]), np.float64(face_n[f, 2])
        return (tr * face_a[f, 0] + face_s[f, 0], tg * face_a[f, 1] + face_s[f, 1],
                tb * face_a[f, 2] + face_s[f, 2], nx, ny, nz)

    r = 0.0
    g = 0.0
    b = 0.0
    if mode == GOURAUD:
        r = tr * (b0 * vert_a[i0, 0] + b1 * vert_a[i1, 0] + b2 * vert_a[i2, 0]) \
            + (b0 * vert_s[i0, 0] + b1 * vert_s[i1, 0] + b2 * vert_s[i2, 0])
        g = tg * (b0 * vert_a[i0, 1] + b1 * vert_a[i1, 1] + b2 * vert_a[i2, 1]) \
            + (b0 * vert_s[i0, 1] + b1 * vert_s[i1, 1] + b2 * vert_s[i2, 1])
        b = tb * (b0 * vert_a[i0, 2] + b1 * vert_a[i1, 2] + b2 * vert_a[i2, 2]) \
            + (b0 * vert_s[i0, 2] + b1 * vert_s[i1, 2] + b2 * vert_s[i2, 2])
    elif mode == UNLIT:
        r = tr * materials[o, 0]
        g = tg * materials[o, 1]
        b = tb * materials[o, 2]
    if mode != PHONG and not want_normal:
        return r, g, b, 0.0, 0.0, 0.0

    px = b0 * world[i0, 0] + b1 * world[i1, 0] + b2 * world[i2, 0]
    py = b0 * world[i0, 1] + b1 * world[i1, 1] + b2 * world[i2, 1]
    pz = b0 * world[i0, 2] + b1 * world[i1, 2] + b2 * world[i2, 2]
    nx = b0 * normal[i0, 0] + b1 * normal[i1, 0] + b2 * normal[i2, 0]
    ny = b0 * normal[i0, 1] + b1 * normal[i1, 1] + b2 * normal[i2, 1]
    nz = b0 * normal[i0, 2] + b1 * normal[i1, 2] + b2 * normal[i2, 2]
    length2 = nx * nx + ny * ny + nz * nz
    if length2 > 0.0:
        inv = 1.0 / math.sqrt(length2)
        nx *= inv
        ny *= inv
        nz *= inv
    if modes[o, MODE_TWO_SIDED]:
        nx, ny, nz = face_toward(px, py, pz, nx, ny, nz, eye[0], eye[1], eye[2])
    if mode != PHONG:
        return r, g, b, nx, ny, nz
    ar, ag, ab, sr, sg, sb = illuminate(px, py, pz, nx, ny, nz, eye[0], eye[1], eye[2],
                                        lights, ambient, materials, o,
                                        modes[o, MODE_ILLUMINATION])
    return tr * ar + sr, tg * ag + sg, tb * ab + sb, nx, ny, nz
