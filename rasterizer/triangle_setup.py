"""Stage 3, triangle setup: everything a triangle needs for rasterization, built once.

Each source face becomes 0..7 screen triangles ("pieces": 1 when it needs no clipping).
For each piece: project and snap the vertices to the 1/256-pixel grid, compute the integer
signed area (zero: dropped; culling by its sign), reorder so the area is positive, and
store the bounding box and z/w and 1/w per vertex. An unclipped piece's vertices are its
face's corners (in order, or with the last two swapped); only pieces of clipped faces
store barycentric coordinates in their face. Flat-shaded faces get their lighting
computed here, once per face.

Vertices come projected, snapped and classified against the clip planes once each
(outcodes: ``rasterizer.vertex_stage``); faces count their pieces, a prefix sum gives
every face its output slot, and the pieces are written in parallel in submission order.
Formulas mirror ``rasterizer.reference`` (``snap``, ``rasterize_triangle``) bit for bit.
"""

import math

import numba
import numpy as np

from shading._jit import entry_kernel, inline_kernel, kernel
from rasterizer.clipping import MAX_CLIPPED, clip_triangle
from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL
from rasterizer.limits import BBOX_DTYPE
from rasterizer.scheduling import (item_bounds, item_count, next_item, run_end, run_workers,
                                   unpack)
from rasterizer.vertex_stage import snap_vertex
from shading.batch import (AB, AG, AR, BATCH, NX, NY, NZ, PX, PY, PZ, SB, SCRATCH_ROWS, SG,
                           SR, VX, VY, VZ, illuminate_batch)
from shading.illumination import face_toward
from shading.materials import (MODE_CULL, MODE_ILLUMINATION, MODE_SHADING, MODE_TWO_SIDED,
                               SHADING_MODES)

__all__ = ["count_pieces", "piece_offsets", "setup_pieces", "light_faces", "CHUNK", "CORNERS",
           "CORNERS_SWAPPED", "RASTER_RECORD"]

FLAT = SHADING_MODES["flat"]
#: Faces per parallel work item: amortises the per-item scratch buffers.
CHUNK = 1024
#: ``bary_index`` values of unclipped pieces: vertices are the face's corners 0, 1, 2, or
#: 0, 2, 1. Non-negative values index the clipped pieces' barycentric matrices.
CORNERS = -1
CORNERS_SWAPPED = -2
#: What tile rasterization reads of each piece, as one 64-byte record (one cache line
#: when the array is 64-byte aligned). Tiles visit their pieces in scattered order, and
#: five separate arrays cost five cache misses per visit: a third of the raster stage's
#: time on the 70k-triangle bunny. The kernels take the fields as (T, k) array views.
RASTER_RECORD = np.dtype([("x", np.int32, 3), ("y", np.int32, 3), ("bbox", BBOX_DTYPE, 4),
                          ("area", np.int64), ("z", np.float64, 3)])
assert RASTER_RECORD.itemsize == 64


@kernel
def _invisible(area, cull):
    """Whether a snapped triangle of twice-signed ``area`` draws nothing: no area, or
    culled. y points down, so area < 0 is counter-clockwise on screen: front-facing;
    cull is 0 none, 1 back faces, 2 front faces (CULL_MODES, CULL_FRONT). The one test
    of ``count_pieces`` and ``setup_pieces``, which must agree."""
    return area == 0 or (cull == 1 and area > 0) or (cull == 2 and area < 0)


def count_pieces(faces, clip, outcodes, snapped, face_object, modes, gx, gy, out_count,
                 out_clipped):
    """Number of screen triangles each face becomes after clipping and culling.

    Parameters
    ----------
    faces : (F, 3) int32
    clip : (V, 4) float64
    outcodes, snapped : from ``rasterizer.vertex_stage.transform_vertices``
    face_object : (F,) int32
    modes : (O, 5) int32
        Column ``MODE_CULL`` as :func:`setup_pieces`.
    gx, gy : float
    out_count : (F,) int64
        Pieces of each face: 0 for a face wholly outside one plane and for an unclipped
        face of an object with culling that is culled or has no area (``_invisible``, on
        the same snapped vertices as ``setup_pieces``), so setup and binning never see it.
    out_clipped : (F,) int64
        The same for faces that needed clipping, else 0 (their pieces store barycentrics).
    """
    run_workers(_count_worker, ((faces, clip, outcodes, snapped, face_object, modes,
                                 np.float64(gx), np.float64(gy), out_count, out_clipped),),
                numba.get_num_threads())


@kernel
def _count_worker(state, worker, workers, tid, packed):
    """One thread's chunks of faces of ``count_pieces``."""
    (faces, clip, outcodes, snapped, face_object, modes, gx, gy, out_count,
     out_clipped) = unpack(unpack(packed)[0])
    n_faces = faces.shape[0]
    n_chunks = item_count(n_faces, CHUNK)
    poly = np.empty((MAX_CLIPPED, 7))
    scratch = np.empty((MAX_CLIPPED, 7))
    chunk, seg = next_item(state, worker, worker, n_chunks, workers)
    while chunk >= 0:
        lo, hi = item_bounds(chunk, n_faces, CHUNK)
        for f in range(lo, hi):
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            ua, ub, uc = np.uint64(a), np.uint64(b), np.uint64(c)     # (as in _setup_worker)
            oa, ob, oc = outcodes[ua], outcodes[ub], outcodes[uc]
            out_clipped[f] = 0
            if oa & ob & oc:
                out_count[f] = 0          # wholly outside one plane
            elif (oa | ob | oc) == 0:
                out_count[f] = 1
                cull = modes[np.uint64(face_object[f]), MODE_CULL]
                if cull != 0:             # (else no need to read the snapped vertices)
                    X0, Y0 = snapped[ua, 0], snapped[ua, 1]
                    area = ((snapped[ub, 0] - X0) * (snapped[uc, 1] - Y0)
                            - (snapped[ub, 1] - Y0) * (snapped[uc, 0] - X0))
                    if _invisible(area, cull):
                        out_count[f] = 0
            else:
                n = clip_triangle(clip, a, b, c, gx, gy, poly, scratch)
                out_count[f] = n - 2 if n >= 3 else 0
                out_clipped[f] = out_count[f]
        chunk, seg = next_item(state, worker, seg, n_chunks, workers)


@entry_kernel
def piece_offsets(counts, clipped, out_offsets, out_clip_offsets):
    """Exclusive prefix sums of :func:`count_pieces`' two outputs: each face's first
    piece and first clipped-piece row, (F + 1,) int64 each (one serial pass; two NumPy
    cumsums took 3x as long, 0.3 ms on a 70k-face mesh)."""
    total, total_clipped = np.int64(0), np.int64(0)
    out_offsets[0] = out_clip_offsets[0] = 0
    for f in range(counts.shape[0]):
        total += counts[f]
        total_clipped += clipped[f]
        out_offsets[f + 1] = total
        out_clip_offsets[f + 1] = total_clipped


def setup_pieces(faces, clip, outcodes, snapped, zw, face_object, modes, offsets,
                 clip_offsets, out_x, out_y, out_z, out_invw, out_bary_index, out_clip_bary,
                 out_area, out_bbox, out_face, gx, gy, width, height, margin):
    """Write the screen triangles of every face at ``offsets[f]`` onward.

    Parameters
    ----------
    faces : (F, 3) int32
    clip : (V, 4) float64
    outcodes, snapped, zw : from ``rasterizer.vertex_stage.transform_vertices``
    face_object : (F,) int32
    modes : (O, 5) int32
        Per-object codes; column ``MODE_CULL`` is 1 to cull back faces, 2 front faces.
    offsets, clip_offsets : (F + 1,) int64
        Exclusive prefix sums of :func:`count_pieces`' two outputs: T = offsets[-1]
        pieces, C = clip_offsets[-1] of them from clipped faces.
    out_x, out_y : (T, 3) int32
        Snapped window coordinates, 1/256 pixel, y down; ordered so the area is > 0
        (|value| < 2^29 thanks to the guard band).
    out_z : (T, 3) float64
        z/w (NDC depth) per vertex.
        (out_x, out_y, out_z, out_area and out_bbox may be fields of one
        ``RASTER_RECORD`` array.)
    out_invw : (T, 3) float32
        1/w per vertex.
    out_bary_index : (T,) int32
        CORNERS, CORNERS_SWAPPED, or a row of out_clip_bary.
    out_clip_bary : (C, 3, 3) float64
        Barycentrics of each clipped piece's vertices in its source face (float64: a
        piece of a huge ground plane near the eye has weights that differ from its far
        corners' in the 12th digit; float32 moved the highlight).
    out_area : (T,) int64
        Twice the snapped area in 1/256^2 pixel units; 0 marks a piece that draws nothing.
    out_bbox : (T, 4) int16 or int32
        Inclusive pixel bounds (col0, col1, row0, row1), clamped to the image.
    out_face : (T,) int32
        Global source face index.
    gx, gy : float
    width, height : int
    margin : int
        Widens the bounding boxes by this much (1/256 pixel): 0 when only pixel centres are
        sampled, half a pixel for multisampling.
    """
    run_workers(_setup_worker, ((faces, clip, outcodes, snapped, zw, face_object, modes, offsets,
                                 clip_offsets, out_x, out_y, out_z, out_invw, out_bary_index,
                                 out_clip_bary, out_area, out_bbox, out_face, np.float64(gx),
                                 np.float64(gy), np.int64(width), np.int64(height),
                                 np.int64(margin)),),
                numba.get_num_threads())


@kernel
def _setup_worker(state, worker, workers, tid, packed):
    """One thread's chunks of faces of ``setup_pieces``."""
    (faces, clip, outcodes, snapped, zw, face_object, modes, offsets, clip_offsets, out_x,
     out_y, out_z, out_invw, out_bary_index, out_clip_bary, out_area, out_bbox, out_face,
     gx, gy, width, height, margin) = unpack(unpack(packed)[0])
    n_faces = faces.shape[0]
    n_chunks = item_count(n_faces, CHUNK)
    poly = np.empty((MAX_CLIPPED, 7))
    scratch = np.empty((MAX_CLIPPED, 7))
    chunk, seg = next_item(state, worker, worker, n_chunks, workers)
    while chunk >= 0:
        # (unsigned indices: a signed one gets a wraparound check at every access, a
        # quarter of this loop's time)
        lo, hi = item_bounds(chunk, n_faces, CHUNK)
        for f in range(lo, hi):
            t = offsets[f]
            count = offsets[f + np.uint64(1)] - t
            if count == 0:
                continue
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            ua, ub, uc = np.uint64(a), np.uint64(b), np.uint64(c)
            cull = modes[np.uint64(face_object[f]), MODE_CULL]
            clipped = (outcodes[ua] | outcodes[ub] | outcodes[uc]) != 0
            if clipped:
                clip_triangle(clip, a, b, c, gx, gy, poly, scratch)
                X0, Y0, z0, w0 = snap_vertex(poly[0, 0], poly[0, 1], poly[0, 2], poly[0, 3],
                                             width, height)
            else:
                X0, Y0, z0, w0 = snapped[ua, 0], snapped[ua, 1], zw[ua, 0], zw[ua, 1]
            # One piece, or the clipped polygon's fan (0, k+1, k+2). The piece's code is
            # written once, here (as a function it cost 18 reference-count calls per piece
            # for its array arguments: setup_pieces 2x slower).
            for k in range(count):
                if clipped:
                    X1, Y1, z1, w1 = snap_vertex(poly[k + 1, 0], poly[k + 1, 1],
                                                 poly[k + 1, 2], poly[k + 1, 3], width, height)
                    X2, Y2, z2, w2 = snap_vertex(poly[k + 2, 0], poly[k + 2, 1],
                                                 poly[k + 2, 2], poly[k + 2, 3], width, height)
                else:
                    X1, Y1, z1, w1 = snapped[ub, 0], snapped[ub, 1], zw[ub, 0], zw[ub, 1]
                    X2, Y2, z2, w2 = snapped[uc, 0], snapped[uc, 1], zw[uc, 0], zw[uc, 1]
                u = np.uint64(t + k)
                out_face[u] = f
                area = (X1 - X0) * (Y2 - Y0) - (Y1 - Y0) * (X2 - X0)
                if _invisible(area, cull):
                    out_area[u] = 0
                    continue
                k1, k2 = k + 1, k + 2
                swapped = area < 0
                if swapped:
                    k1, k2 = k2, k1
                    X1, Y1, z1, w1, X2, Y2, z2, w2 = X2, Y2, z2, w2, X1, Y1, z1, w1
                    area = -area
                # Pixels whose centre (widened by margin) lies within the vertices' extent.
                j0 = max(0, (min(X0, X1, X2) - HALF_SUBPIXEL - margin + SUBPIXEL - 1) // SUBPIXEL)
                j1 = min(width - 1, (max(X0, X1, X2) - HALF_SUBPIXEL + margin) // SUBPIXEL)
                i0 = max(0, (min(Y0, Y1, Y2) - HALF_SUBPIXEL - margin + SUBPIXEL - 1) // SUBPIXEL)
                i1 = min(height - 1, (max(Y0, Y1, Y2) - HALF_SUBPIXEL + margin) // SUBPIXEL)
                if j0 > j1 or i0 > i1:
                    out_area[u] = 0
                    continue
                out_area[u] = area
                out_x[u, 0], out_x[u, 1], out_x[u, 2] = X0, X1, X2
                out_y[u, 0], out_y[u, 1], out_y[u, 2] = Y0, Y1, Y2
                out_z[u, 0], out_z[u, 1], out_z[u, 2] = z0, z1, z2
                out_invw[u, 0], out_invw[u, 1], out_invw[u, 2] = w0, w1, w2
                if clipped:     # the vertices' barycentrics in the source face
                    row = clip_offsets[f] + k
                    out_bary_index[u] = row
                    for i in range(3):
                        out_clip_bary[row, 0, i] = poly[0, 4 + i]
                        out_clip_bary[row, 1, i] = poly[k1, 4 + i]
                        out_clip_bary[row, 2, i] = poly[k2, 4 + i]
                else:
                    out_bary_index[u] = CORNERS_SWAPPED if swapped else CORNERS
                out_bbox[u, 0], out_bbox[u, 1], out_bbox[u, 2], out_bbox[u, 3] = j0, j1, i0, i1
        chunk, seg = next_item(state, worker, seg, n_chunks, workers)


def light_faces(faces, world, face_object, modes, materials, lights, ambient, eye, maps,
                depth, counts, out_a, out_s, out_normal):
    """Flat shading: the geometric normal (world space, winding order) and A, S at the
    centroid of every face of a flat-shaded object that has a screen triangle; other
    faces are left untouched (what they hold is never read: the shade pass reads the
    faces of pieces).

    Parameters
    ----------
    faces : (F, 3) int32
    world : (V, 3) float32
    face_object : (F,) int32
    modes : (O, 5) int32
        Per-object codes (columns ``shading.materials.MODE_*``).
    materials : (O, 10) float64
    lights, ambient, eye : packed lights (none with shadows), ambient intensity, eye
    maps, depth : shadow maps (``shading.shadowing``; unused: no light here has one, but
        the same arrays as the tile stage's, so ``illuminate_batch`` compiles once)
    counts : (F,) int64
        Screen triangles per face (:func:`count_pieces`): faces culled (back faces under
        ``cull="back"``), outside the view or degenerate have none, and are not lit.
    out_a, out_s, out_normal : (F, 3) float32
    """
    # Batches of up to BATCH consecutive faces of one flat object, lit by
    # shading.batch.illuminate_batch (vectorised; identical to illuminate per face), on
    # every thread (a worker run by address, rasterizer.scheduling.run_workers: the
    # lighting code is compiled once, not again inside a prange's wrappers).
    args = (faces, world, face_object, modes, materials, lights, ambient, eye, maps, depth,
            counts, out_a, out_s, out_normal)
    run_workers(_light_worker, (args,), numba.get_num_threads())


@kernel
def _light_worker(state, worker, workers, tid, packed):
    """One thread's batches of ``light_faces`` (``rasterizer.scheduling.next_item``):
    per run of one flat object in a chunk of BATCH faces, the faces with a screen
    triangle, gathered into ``live``."""
    (faces, world, face_object, modes, materials, lights, ambient, eye, maps, depth, counts,
     out_a, out_s, out_normal) = unpack(unpack(packed)[0])
    n_faces = faces.shape[0]
    n_chunks = (n_faces + BATCH - 1) // BATCH
    w = np.empty(SCRATCH_ROWS * BATCH)
    live = np.empty(BATCH, np.int64)
    chunk, seg = next_item(state, worker, worker, n_chunks, workers)
    while chunk >= 0:
        start = chunk * BATCH
        stop = min(n_faces, start + BATCH)
        while start < stop:
            o = face_object[start]
            end = run_end(face_object, start, stop)
            if modes[o, MODE_SHADING] == FLAT:
                n = 0
                for f in range(start, end):
                    live[n] = f
                    n += counts[f] > 0
                _face_geometry(live, n, faces, world, modes[o, MODE_TWO_SIDED], eye, w,
                               out_normal)
                illuminate_batch(np.int64(n), np.int64(o), lights, ambient, materials,
                                 np.int32(modes[o, MODE_ILLUMINATION]), w, maps, depth,
                                 np.int64(0))     # (the shade pass's types: one compile)
                for k in range(np.uint64(n)):
                    f = np.uint64(live[k])
                    out_a[f, 0], out_a[f, 1], out_a[f, 2] = w[AR + k], w[AG + k], w[AB + k]
                    out_s[f, 0], out_s[f, 1], out_s[f, 2] = w[SR + k], w[SG + k], w[SB + k]
            start = end
        chunk, seg = next_item(state, worker, seg, n_chunks, workers)


@inline_kernel
def _face_geometry(live, n, faces, world, two_sided, eye, w, out_normal):
    """Centroid, unit geometric normal (winding order, flipped toward the eye if
    ``two_sided``) and unit view vector of faces live[0..n-1], into the surface rows of
    the ``shading.batch`` scratch array ``w`` from position 0; the normals also into
    ``out_normal``.

    Three loops: the corners' edges and sums gathered into those rows, then the
    arithmetic on the rows (no gathers, no branches: LLVM vectorises it, so the square
    roots and divisions, most of the time per face, run several at a time; the same
    operations in the same order, so the same values), then the normals scattered."""
    ex, ey, ez, ew = eye[0], eye[1], eye[2], eye[3]      # homogeneous view point
    for k in range(np.uint64(n)):
        f = np.uint64(live[k])
        a, b, c = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
        for j in range(3):
            row = np.uint64(j) * np.uint64(BATCH) + k
            wa = np.float64(world[a, j])
            w[NX + row] = np.float64(world[b, j]) - wa              # edge a -> b
            w[VX + row] = np.float64(world[c, j]) - wa              # edge a -> c
            w[PX + row] = wa + world[b, j] + world[c, j]
    for k in range(np.uint64(n)):
        ux, uy, uz = w[NX + k], w[NY + k], w[NZ + k]
        vx, vy, vz = w[VX + k], w[VY + k], w[VZ + k]
        nx = uy * vz - uz * vy
        ny = uz * vx - ux * vz
        nz = ux * vy - uy * vx
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx = nx / length if length > 0.0 else nx
        ny = ny / length if length > 0.0 else ny
        nz = nz / length if length > 0.0 else nz
        px, py, pz = w[PX + k] / 3.0, w[PY + k] / 3.0, w[PZ + k] / 3.0
        if two_sided:
            nx, ny, nz = face_toward(px, py, pz, nx, ny, nz, ex, ey, ez, ew)
        vx, vy, vz = ex - px * ew, ey - py * ew, ez - pz * ew
        vlen2 = vx * vx + vy * vy + vz * vz
        inv = 1.0 / math.sqrt(vlen2) if vlen2 > 0.0 else 1.0    # as illuminate
        w[PX + k], w[PY + k], w[PZ + k] = px, py, pz
        w[NX + k], w[NY + k], w[NZ + k] = nx, ny, nz
        w[VX + k], w[VY + k], w[VZ + k] = vx * inv, vy * inv, vz * inv
    for k in range(np.uint64(n)):
        f = np.uint64(live[k])
        out_normal[f, 0], out_normal[f, 1], out_normal[f, 2] = w[NX + k], w[NY + k], w[NZ + k]
