"""Stage 1, vertices: model -> world -> clip transforms, world normals, each vertex
classified against the clip planes and, inside them, projected and snapped to the
1/256-pixel grid (for clipping and triangle setup), and per-vertex lighting for Gouraud
objects (``shading.batch.illuminate_batch``, as flat objects' faces are lit in triangle
setup). Parallel over vertices.

The transforms are written term by term in float64 exactly as in
``rasterizer.reference.transform_points``, so clip coordinates agree bit for bit; the
snapping is ``rasterizer.reference.snap``'s.
"""

import math

import numba
import numpy as np

from rasterizer.clipping import outcode
from rasterizer.conventions import SUBPIXEL
from rasterizer.scheduling import (item_bounds, item_count, next_item, run_end, run_workers,
                                   unpack)
from shading._jit import inline_kernel, kernel
from shading.batch import (AB, AG, AR, BATCH, NX, NY, NZ, PX, PY, PZ, SB, SCRATCH_ROWS, SG,
                           SR, VX, VY, VZ, illuminate_batch)
from shading.illumination import face_toward
from shading.materials import MODE_ILLUMINATION, MODE_SHADING, MODE_TWO_SIDED, SHADING_MODES

__all__ = ["transform_vertices", "transform_clip", "light_vertices", "transform_tangents",
           "snap_vertex", "VERTEX_CHUNK"]

GOURAUD = SHADING_MODES["gouraud"]
#: Vertices per parallel work item (``rasterizer.scheduling.next_item``). Small enough
#: that a mesh of a few thousand vertices keeps both threads busy: at 4096 the teddy's
#: 1598 vertices were one item (one thread transformed them while the other waited).
VERTEX_CHUNK = 1024


@inline_kernel
def _world_and_clip(i, vertices, vertex_object, models, view_proj, out_clip):
    """Vertex i to world space (returned, float64) and clip space (into ``out_clip``).
    The matrices are indexed in place: a view of the object's matrix per vertex counted
    references each time (a fifth of ``transform_vertices``, bunny, one thread); the
    object's index unsigned (a signed one is checked for wraparound at every load)."""
    o = np.uint64(vertex_object[i])
    x = np.float64(vertices[i, 0])
    y = np.float64(vertices[i, 1])
    z = np.float64(vertices[i, 2])
    wx = models[o, 0, 0] * x + models[o, 0, 1] * y + models[o, 0, 2] * z + models[o, 0, 3]
    wy = models[o, 1, 0] * x + models[o, 1, 1] * y + models[o, 1, 2] * z + models[o, 1, 3]
    wz = models[o, 2, 0] * x + models[o, 2, 1] * y + models[o, 2, 2] * z + models[o, 2, 3]
    for r in range(4):
        out_clip[i, r] = (view_proj[r, 0] * wx + view_proj[r, 1] * wy
                          + view_proj[r, 2] * wz + view_proj[r, 3])
    return wx, wy, wz


@kernel
def snap_vertex(x, y, z, w, width, height):
    """Project a clip-space vertex and snap it: (X, Y, z_ndc, 1/w), X and Y in 1/256 pixel
    from the top-left corner, y down (``rasterizer.reference.snap``)."""
    inv_w = 1.0 / w
    X = np.int64(math.floor((x * inv_w + 1.0) * (width * (SUBPIXEL / 2)) + 0.5))
    Y = np.int64(math.floor((1.0 - y * inv_w) * (height * (SUBPIXEL / 2)) + 0.5))
    return X, Y, z * inv_w, inv_w


@inline_kernel
def _project(v, clip, gx, gy, width, height, out_outcode, out_snapped, out_zw):
    """Vertex v's outcode (bit p: outside clip plane p, ``rasterizer.clipping.outcode``)
    and, inside every plane, its snapped X, Y (1/256 pixel) and its z/w and 1/w (0
    outside)."""
    code = outcode(clip[v, 0], clip[v, 1], clip[v, 2], clip[v, 3], gx, gy)
    out_outcode[v] = code
    if code == 0:
        X, Y, z, iw = snap_vertex(clip[v, 0], clip[v, 1], clip[v, 2], clip[v, 3], width,
                                  height)
    else:
        X, Y, z, iw = np.int64(0), np.int64(0), 0.0, 0.0
    out_snapped[v, 0] = X
    out_snapped[v, 1] = Y
    out_zw[v, 0] = z
    out_zw[v, 1] = iw


def transform_vertices(vertices, normals, vertex_object, models, normal_matrices, view_proj,
                       screen, out_world, out_clip, out_normal, out_screen):
    """Transform, classify and project every vertex.

    Parameters
    ----------
    vertices, normals : (V, 3) float32
        Model-space positions and unit normals.
    vertex_object : (V,) int32
    models : (O, 4, 4) float64
    normal_matrices : (O, 3, 3) float64
    view_proj : (4, 4) float64
        World to clip space (OpenGL).
    screen : (gx, gy, width, height)
        Guard-band factors (``rasterizer.limits.guard_factors``) and the image size.
    out_world : (V, 3) float32
        World positions (for shading).
    out_clip : (V, 4) float64
        Clip coordinates (for clipping and setup).
    out_normal : (V, 3) float32
        Unit world normals (0 if the input normal was 0).
    out_screen : (outcodes (V,) uint8, snapped (V, 2) int64, zw (V, 2) float64)
        Per vertex: the clip planes it is outside; inside them all, X and Y in 1/256
        pixel and z/w and 1/w (0 outside). (Here, not in triangle setup: one parallel
        launch fewer per frame.)
    """
    gx, gy, width, height = screen
    run_workers(_transform_worker, ((vertices, normals, vertex_object, models, normal_matrices,
                                     view_proj, np.float64(gx), np.float64(gy),
                                     np.int64(width), np.int64(height), out_world, out_clip,
                                     out_normal, *out_screen),),
                numba.get_num_threads())


@kernel
def _transform_worker(state, worker, workers, tid, packed):
    """One thread's chunks of vertices of ``transform_vertices``."""
    (vertices, normals, vertex_object, models, normal_matrices, view_proj, gx, gy, width,
     height, out_world, out_clip, out_normal, out_outcode, out_snapped,
     out_zw) = unpack(unpack(packed)[0])
    n = vertices.shape[0]
    chunk, seg = next_item(state, worker, worker, item_count(n, VERTEX_CHUNK), workers)
    while chunk >= 0:
        lo, hi = item_bounds(chunk, n, VERTEX_CHUNK)
        for i in range(lo, hi):
            wx, wy, wz = _world_and_clip(i, vertices, vertex_object, models, view_proj, out_clip)
            _project(i, out_clip, gx, gy, width, height, out_outcode, out_snapped, out_zw)
            out_world[i, 0] = wx
            out_world[i, 1] = wy
            out_world[i, 2] = wz
            o = np.uint64(vertex_object[i])
            nx = np.float64(normals[i, 0])
            ny = np.float64(normals[i, 1])
            nz = np.float64(normals[i, 2])
            nm = normal_matrices            # (indexed in place, as in _world_and_clip)
            tx = nm[o, 0, 0] * nx + nm[o, 0, 1] * ny + nm[o, 0, 2] * nz
            ty = nm[o, 1, 0] * nx + nm[o, 1, 1] * ny + nm[o, 1, 2] * nz
            tz = nm[o, 2, 0] * nx + nm[o, 2, 1] * ny + nm[o, 2, 2] * nz
            length = math.sqrt(tx * tx + ty * ty + tz * tz)
            if length > 0.0:
                tx /= length
                ty /= length
                tz /= length
            out_normal[i, 0] = tx
            out_normal[i, 1] = ty
            out_normal[i, 2] = tz
        chunk, seg = next_item(state, worker, seg, item_count(n, VERTEX_CHUNK), workers)


def transform_clip(vertices, vertex_object, models, view_proj, screen, out_clip, out_screen):
    """Clip coordinates, outcodes and projections alone, for depth-only renders (shadow
    maps, ``render_depth``): the arithmetic of :func:`transform_vertices`, so bit for bit
    the same ``out_clip`` and ``out_screen``.

    Parameters
    ----------
    vertices : (V, 3) float32
    vertex_object : (V,) int32
    models : (O, 4, 4) float64
    view_proj : (4, 4) float64
    screen : (gx, gy, width, height)
    out_clip : (V, 4) float64
    out_screen : (outcodes, snapped, zw), as :func:`transform_vertices`'
    """
    gx, gy, width, height = screen
    run_workers(_clip_worker, ((vertices, vertex_object, models, view_proj, np.float64(gx),
                                np.float64(gy), np.int64(width), np.int64(height), out_clip,
                                *out_screen),),
                numba.get_num_threads())


@kernel
def _clip_worker(state, worker, workers, tid, packed):
    """One thread's chunks of vertices of ``transform_clip``."""
    (vertices, vertex_object, models, view_proj, gx, gy, width, height, out_clip, out_outcode,
     out_snapped, out_zw) = unpack(unpack(packed)[0])
    n = vertices.shape[0]
    chunk, seg = next_item(state, worker, worker, item_count(n, VERTEX_CHUNK), workers)
    while chunk >= 0:
        lo, hi = item_bounds(chunk, n, VERTEX_CHUNK)
        for i in range(lo, hi):
            _world_and_clip(i, vertices, vertex_object, models, view_proj, out_clip)
            _project(i, out_clip, gx, gy, width, height, out_outcode, out_snapped, out_zw)
        chunk, seg = next_item(state, worker, seg, item_count(n, VERTEX_CHUNK), workers)


def light_vertices(world, normal, vertex_object, modes, materials, lights, ambient, eye,
                   maps, depth, out_a, out_s):
    """Gouraud lighting: A (ambient + diffuse) and S (specular) at every vertex of a
    Gouraud-shaded object; other vertices are left untouched.

    Parameters
    ----------
    world, normal : (V, 3) float32
        From :func:`transform_vertices`.
    vertex_object : (V,) int32
    modes : (O, 5) int32
        Per-object codes (columns ``shading.materials.MODE_*``).
    materials : (O, 10) float64
    lights : (L, LIGHT_WIDTH) float64
        Packed lights (``shading.lights.pack_lights``), none with a shadow map.
    ambient : (3,) float64
    eye : (4,) float64
        Homogeneous view point (``Camera.view_point``).
    maps, depth : shadow maps (``shading.shadowing``; unused here, but the tile stage's
        arrays, so that ``illuminate_batch`` compiles once)
    out_a, out_s : (V, 3) float32
    """
    # Batches of up to BATCH consecutive vertices of one Gouraud object, lit by
    # shading.batch.illuminate_batch (vectorised; identical to illuminate per vertex, as
    # triangle_setup.light_faces lights faces), on every thread.
    args = (world, normal, vertex_object, modes, materials, lights, ambient, eye, maps,
            depth, out_a, out_s)
    run_workers(_vertex_light_worker, (args,), numba.get_num_threads())


@kernel
def _vertex_light_worker(state, worker, workers, tid, packed):
    """One thread's batches of ``light_vertices`` (``rasterizer.scheduling.next_item``):
    per run of one Gouraud object in a chunk of BATCH vertices."""
    (world, normal, vertex_object, modes, materials, lights, ambient, eye, maps, depth,
     out_a, out_s) = unpack(unpack(packed)[0])
    n_vert = world.shape[0]
    n_chunks = (n_vert + BATCH - 1) // BATCH
    w = np.empty(SCRATCH_ROWS * BATCH)
    chunk, seg = next_item(state, worker, worker, n_chunks, workers)
    while chunk >= 0:
        start = chunk * BATCH
        stop = min(n_vert, start + BATCH)
        while start < stop:
            o = vertex_object[start]
            end = run_end(vertex_object, start, stop)
            if modes[o, MODE_SHADING] == GOURAUD:
                _vertex_geometry(start, end - start, world, normal,
                                 modes[o, MODE_TWO_SIDED] != 0, eye, w)
                illuminate_batch(np.int64(end - start), np.int64(o), lights, ambient,
                                 materials, np.int32(modes[o, MODE_ILLUMINATION]), w, maps,
                                 depth, np.int64(0))     # (the shade pass's types: one compile)
                for k in range(np.uint64(end - start)):
                    i = np.uint64(start) + k
                    out_a[i, 0], out_a[i, 1], out_a[i, 2] = w[AR + k], w[AG + k], w[AB + k]
                    out_s[i, 0], out_s[i, 1], out_s[i, 2] = w[SR + k], w[SG + k], w[SB + k]
            start = end
        chunk, seg = next_item(state, worker, seg, n_chunks, workers)


@inline_kernel
def _vertex_geometry(start, n, world, normal, two_sided, eye, w):
    """Position, unit normal (flipped toward the eye if ``two_sided``) and unit view
    vector (as ``illuminate`` computes it) of vertices start .. start + n - 1, into the
    surface rows of the ``shading.batch`` scratch array ``w`` from position 0."""
    ex, ey, ez, ew = eye[0], eye[1], eye[2], eye[3]      # homogeneous view point
    for k in range(np.uint64(n)):
        i = np.uint64(start) + k
        px, py, pz = np.float64(world[i, 0]), np.float64(world[i, 1]), np.float64(world[i, 2])
        nx, ny, nz = np.float64(normal[i, 0]), np.float64(normal[i, 1]), np.float64(normal[i, 2])
        if two_sided:
            nx, ny, nz = face_toward(px, py, pz, nx, ny, nz, ex, ey, ez, ew)
        vx, vy, vz = ex - px * ew, ey - py * ew, ez - pz * ew
        vlen2 = vx * vx + vy * vy + vz * vz
        inv = 1.0 / math.sqrt(vlen2) if vlen2 > 0.0 else 1.0    # x * 1.0 == x
        w[PX + k], w[PY + k], w[PZ + k] = px, py, pz
        w[NX + k], w[NY + k], w[NZ + k] = nx, ny, nz
        w[VX + k], w[VY + k], w[VZ + k] = vx * inv, vy * inv, vz * inv


def transform_tangents(tangents, vertex_object, models, out_tangent):
    """World tangents for normal maps.

    Parameters
    ----------
    tangents : (V, 4) float32
        Model-space unit tangents and handedness (``shading.normal_maps``).
    vertex_object : (V,) int32
    models : (O, 4, 4) float64
    out_tangent : (V, 4) float32
        Unit world tangents (tangents transform with the linear part of the model
        matrix); handedness times the sign of its determinant (a mirror flips it).
    """
    run_workers(_tangent_worker, ((tangents, vertex_object, models, out_tangent),),
                numba.get_num_threads())


@kernel
def _tangent_worker(state, worker, workers, tid, packed):
    """One thread's chunks of vertices of ``transform_tangents``."""
    tangents, vertex_object, models, out_tangent = unpack(unpack(packed)[0])
    n = tangents.shape[0]
    chunk, seg = next_item(state, worker, worker, item_count(n, VERTEX_CHUNK), workers)
    while chunk >= 0:
        lo, hi = item_bounds(chunk, n, VERTEX_CHUNK)
        for i in range(lo, hi):
            o = np.uint64(vertex_object[i])     # (as in _world_and_clip)
            m00, m01, m02 = models[o, 0, 0], models[o, 0, 1], models[o, 0, 2]
            m10, m11, m12 = models[o, 1, 0], models[o, 1, 1], models[o, 1, 2]
            m20, m21, m22 = models[o, 2, 0], models[o, 2, 1], models[o, 2, 2]
            x = np.float64(tangents[i, 0])
            y = np.float64(tangents[i, 1])
            z = np.float64(tangents[i, 2])
            tx = m00 * x + m01 * y + m02 * z
            ty = m10 * x + m11 * y + m12 * z
            tz = m20 * x + m21 * y + m22 * z
            length = math.sqrt(tx * tx + ty * ty + tz * tz)
            inv = 1.0 / length if length > 0.0 else 0.0
            det = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
                   + m02 * (m10 * m21 - m11 * m20))
            out_tangent[i, 0] = tx * inv
            out_tangent[i, 1] = ty * inv
            out_tangent[i, 2] = tz * inv
            out_tangent[i, 3] = -tangents[i, 3] if det < 0.0 else tangents[i, 3]
        chunk, seg = next_item(state, worker, seg, item_count(n, VERTEX_CHUNK), workers)
