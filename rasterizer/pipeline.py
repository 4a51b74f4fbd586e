"""The fast renderer: the only module that knows the order of the stages.

    pack (Python, once per scene)      rasterizer.pack
    1 vertices   transform, normals, Gouraud lighting       rasterizer.vertex_stage
    2 clipping   near/far/guard band, inside setup          rasterizer.clipping
    3 setup      snap, area, cull, bbox, planes; flat light rasterizer.triangle_setup
    4 binning    pieces -> 64x64 tiles, submission order    rasterizer.binning
    5 raster     per tile: edges, depth, deferred shading   rasterizer.tile_raster
                                                            (shading.surface, .illumination)

Python validates and allocates; every stage is a Numba kernel taking inputs, then
preallocated ``out_`` arrays, then scalars.
"""

import contextlib
import math
import threading
import time

import numba
import numpy as np

from rasterizer._validate import as_image_size
from rasterizer.binning import TILE_SIZE, bin_pieces
from rasterizer.camera import Camera
from rasterizer.conventions import guard_factors
from rasterizer.frame import OUTPUTS, Frame, check_outputs
from rasterizer.pack import PackedScene, pack_scene
from rasterizer.scene import Scene
from rasterizer.tile_raster import raster_tiles
from rasterizer.triangle_setup import (RASTER_RECORD, count_pieces, light_faces,
                                       project_vertices, setup_pieces)
from rasterizer.vertex_stage import light_vertices, transform_vertices

__all__ = ["render", "render_packed", "pack_scene", "Workspace"]


# Numba's fallback "workqueue" threading layer aborts the process when two threads launch
# parallel kernels at once; the omp and tbb layers do not. Until a kernel has run the layer
# is unknown, so the first render serialises too.
_WORKQUEUE_LOCK = threading.Lock()


def _parallel_section():
    try:
        layer = numba.threading_layer()
    except ValueError:              # no parallel kernel has run yet
        layer = None
    return _WORKQUEUE_LOCK if layer in (None, "workqueue") else contextlib.nullcontext()


def render(scene, width, height, outputs=OUTPUTS):
    """Render ``scene`` at ``width`` x ``height`` with the fast renderer.

    Parameters
    ----------
    scene : Scene
    width, height : int
        Image size in pixels, 1..16384.
    outputs : sequence of str or comma-separated str
        Buffers to fill besides colour, from ``OUTPUTS`` (all by default; ask for fewer to
        save memory and time on large images).

    Returns
    -------
    Frame
        Identical ids, and colours within 1/255, to ``rasterizer.reference.render``.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene: must be a Scene, got {type(scene).__name__}")
    return render_packed(pack_scene(scene), scene.camera, width, height, outputs)


def render_packed(packed, camera, width, height, outputs=OUTPUTS, timings=None,
                  workspace=None):
    """Render an already packed scene from ``camera`` (see :func:`render`).

    ``timings``, if a dict, receives the seconds spent in each stage, plus "pieces" (the
    number of screen triangles after clipping and culling) and "tile_pieces" (pieces binned
    to each tile, an array), for the benchmarks. ``workspace``, a
    :class:`Workspace`, keeps the scratch buffers for the next call (the returned Frame's
    buffers are always new).
    """
    if not isinstance(packed, PackedScene):
        raise TypeError(f"packed: must be a PackedScene, got {type(packed).__name__}")
    if not isinstance(camera, Camera):
        raise TypeError(f"camera: must be a Camera, got {type(camera).__name__}")
    width, height = as_image_size(width, height)
    outputs = check_outputs(outputs)
    with _parallel_section():
        return _render_packed(packed, camera, width, height, outputs, timings, workspace)


def _render_packed(packed, camera, width, height, outputs, timings, workspace):
    clock = _Clock(timings)
    ws = Workspace() if workspace is None else workspace
    p = packed
    view_proj = camera.view_projection(width, height)
    eye = camera.eye
    n_vert, n_face = len(p.vertices), len(p.faces)

    # 1. vertices
    world = ws.get("world", (n_vert, 3), np.float32)
    clip = ws.get("clip", (n_vert, 4), np.float64)
    normal = ws.get("normal", (n_vert, 3), np.float32)
    if n_vert:
        transform_vertices(p.vertices, p.normals, p.vertex_object, p.models,
                           p.normal_matrices, view_proj, world, clip, normal)

    if p.uses("gouraud"):
        vert_a = ws.get("vert_a", (n_vert, 3), np.float32)
        vert_s = ws.get("vert_s", (n_vert, 3), np.float32)
        light_vertices(world, normal, p.vertex_object, p.modes, p.materials, p.lights,
                       p.ambient, eye, vert_a, vert_s)
    else:
        vert_a = vert_s = np.zeros((1, 3), np.float32)
    clock.lap("vertex")

    # 2 + 3. clipping and triangle setup
    gx, gy = guard_factors(width, height)
    outcodes = ws.get("outcodes", (n_vert,), np.uint8)
    snapped = ws.get("snapped", (n_vert, 2), np.int64)
    zw = ws.get("zw", (n_vert, 2), np.float64)
    counts = ws.get("counts", (n_face,), np.int64)
    clipped = ws.get("clipped", (n_face,), np.int64)
    if n_face:
        project_vertices(clip, gx, gy, width, height, outcodes, snapped, zw)
        count_pieces(p.faces, clip, outcodes, gx, gy, counts, clipped)
    offsets = ws.get("offsets", (n_face + 1,), np.int64)
    clip_offsets = ws.get("clip_offsets", (n_face + 1,), np.int64)
    offsets[0] = clip_offsets[0] = 0
    np.cumsum(counts, out=offsets[1:])
    np.cumsum(clipped, out=clip_offsets[1:])
    n_pieces, n_clipped = int(offsets[-1]), int(clip_offsets[-1])
    clock.lap("clip")
    record = ws.get("raster_record", (n_pieces,), RASTER_RECORD, align=64)
    sx, sy, sz, sarea, sbbox = (record[k] for k in ("x", "y", "z", "area", "bbox"))
    sinvw = ws.get("sinvw", (n_pieces, 3), np.float32)
    sbary_index = ws.get("sbary_index", (n_pieces,), np.int32)
    sface = ws.get("sface", (n_pieces,), np.int32)
    sclip_bary = ws.get("sclip_bary", (max(n_clipped, 1), 3, 3), np.float32)
    if n_pieces:
        setup_pieces(p.faces, clip, outcodes, snapped, zw, p.face_object, p.modes, offsets,
                     clip_offsets, sx, sy, sz, sinvw, sbary_index, sclip_bary, sarea, sbbox,
                     sface, gx, gy, width, height)
    if p.uses("flat"):
        face_a = ws.get("face_a", (n_face, 3), np.float32)
        face_s = ws.get("face_s", (n_face, 3), np.float32)
        face_n = ws.get("face_n", (n_face, 3), np.float32)
        light_faces(p.faces, world, p.face_object, p.modes, p.materials, p.lights, p.ambient,
                    eye, face_a, face_s, face_n)
    else:
        face_a = face_s = face_n = np.zeros((1, 3), np.float32)
    clock.lap("setup")

    # 4. binning
    tiles_x = -(-width // TILE_SIZE)
    tiles_y = -(-height // TILE_SIZE)
    tile_start, bins = bin_pieces(sarea, sbbox, tiles_x, tiles_y, TILE_SIZE, ws)
    clock.lap("binning")
    if timings is not None:
        timings["pieces"] = int(np.count_nonzero(sarea))
        timings["tile_pieces"] = np.diff(tile_start)

    # 5. rasterization and shading, tile by tile
    color = np.empty((height, width, 3), np.uint8)
    want = {k: k in outputs for k in OUTPUTS}
    depth = np.empty((height, width) if want["depth"] else (1, 1), np.float32)
    nbuf = np.empty((height, width, 3) if want["normal"] else (1, 1, 3), np.float32)
    obj_id = np.empty((height, width) if want["object_id"] else (1, 1), np.int32)
    face_id = np.empty((height, width) if want["face_id"] else (1, 1), np.int32)
    background = np.floor(p.background * 255.0 + 0.5).astype(np.uint8)
    with numba.parallel_chunksize(1):   # tiles differ wildly in cost: hand out one at a time
        raster_tiles(tile_start, bins, sx, sy, sz, sinvw, sbary_index, sclip_bary, sarea,
                     sbbox, sface,
                     p.faces, p.face_object, p.face_local, world, normal, p.uv,
                     p.vertex_colors, p.face_colors, vert_a, vert_s, face_a, face_s, face_n,
                     p.modes, p.materials, p.tex_offset, p.tex_width, p.tex_height, p.texels,
                     p.lights, p.ambient, eye,
                     np.ascontiguousarray(np.broadcast_to(background, (width, 3))),
                     color, depth, nbuf, obj_id, face_id, TILE_SIZE, tiles_x,
                     want["depth"], want["normal"], want["object_id"], want["face_id"])
    clock.lap("raster")
    return Frame(color,
                 depth=depth if want["depth"] else None,
                 normal=nbuf if want["normal"] else None,
                 object_id=obj_id if want["object_id"] else None,
                 face_id=face_id if want["face_id"] else None)


class Workspace:
    """Scratch buffers reused across renders (per-vertex, per-piece and bin arrays), so a
    steady stream of frames does not pay for fresh memory every time. Not thread-safe:
    give each rendering thread its own."""

    def __init__(self):
        self._buffers = {}

    def get(self, name, shape, dtype, align=None):
        """An uninitialised C-contiguous array of ``shape``, backed by a buffer kept under
        ``name`` and grown when too small; starting at a multiple of ``align`` bytes if
        given."""
        size = math.prod(shape)
        dtype = np.dtype(dtype)
        buf = self._buffers.get(name)
        if buf is None or buf.dtype != dtype or buf.size < size:
            if align is None:
                buf = np.empty(max(size, 1), dtype)
            else:
                raw = np.empty(max(size, 1) * dtype.itemsize + align, np.uint8)
                skip = -raw.ctypes.data % align
                buf = raw[skip:skip + max(size, 1) * dtype.itemsize].view(dtype)
            self._buffers[name] = buf
        return buf[:size].reshape(shape)


class _Clock:
    """Accumulates per-stage wall time into a dict when one is given."""

    def __init__(self, timings):
        self.timings = timings
        self.last = time.perf_counter()

    def lap(self, stage):
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[stage] = self.timings.get(stage, 0.0) + now - self.last
            self.last = now
