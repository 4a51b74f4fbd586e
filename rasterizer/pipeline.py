"""The fast renderer: the only module that knows the order of the stages.

    pack (Python, once per scene)      rasterizer.pack
    1 vertices   transform, normals, Gouraud lighting       rasterizer.vertex_stage
      shadows    lights with shadows: depth-only maps (stages 1-4 + raster from the
                 light; closed meshes' front faces alone; alpha masks cut out;
                 cached while nothing moves)                rasterizer.shadow_pass
    2 clipping   near/far/guard band, inside setup          rasterizer.clipping
    3 setup      snap, area, cull, bbox, planes; flat light rasterizer.triangle_setup
    4 binning    pieces -> 64x64 tiles, submission order    rasterizer.binning
    5 tiles      per tile, three passes (rasterizer.tiles):
      raster     coverage + depth per sample (S samples and the centre, or the centre
                 alone; alpha-masked objects' alpha test per entry) -> tile visibility
                 buffer (bin slot per entry)
                                                            rasterizer.tile_raster
      shade      fragments (pixel, piece) sorted by piece, batched by object
                 (flat / Gouraud / Phong / unlit; texture, vertex and face colours)
                 -> float colour (resolved: each fragment's share), normal, depth, ids,
                 coverage in tile scratch                   rasterizer.tile_shade, shading.batch
      write-out  bytes and the buffers asked for            rasterizer.tile_output

Contract: Python validates, packs and allocates; every stage is a Numba kernel taking
inputs, then preallocated ``out_`` arrays, then scalars; stage 5 takes NamedTuple bundles
(``rasterizer.bundles``). Every limit is in ``rasterizer.limits``. Coverage and depth are
bit-identical to ``rasterizer.reference`` at every sample count; colour comes from one
batched path whatever the outputs asked for. Per-sample data never leaves the tile.
``render_depth`` runs stages 1-4 and the raster pass only (a depth-only render at 1..16
samples per pixel, for shadow maps). Multisampling rules: ``rasterizer.conventions``.
"""

import contextlib
import math
import sys
import threading
import time
from typing import NamedTuple

import numba
import numpy as np

from rasterizer import compile_ahead
from rasterizer.binning import bin_pieces
from rasterizer.bundles import (Bins, Colors, Masks, Pieces, Prelit, Scratch, Shading,
                                Surface, Targets, Wants)
from rasterizer.camera import Camera
from rasterizer.conventions import HALF_SUBPIXEL, raster_offsets, sample_offsets
from rasterizer.frame import DEFAULT_OUTPUTS, OUTPUTS, Frame, check_outputs
from rasterizer.limits import (MAX_PIECES, ROW_PAD, TILE_PIXELS, TILE_SIZE, as_image_size,
                               check_encoding, check_memory, check_samples, entry_stride,
                               guard_factors, render_bytes)
from rasterizer.pack import PackedScene, pack_scene
from rasterizer.scene import Scene
from rasterizer.shadow_pass import ShadowCache
from rasterizer.tiles import depth_tiles, render_arguments, render_tiles, shadow_map_tiles
from rasterizer.triangle_setup import (RASTER_RECORD, count_pieces, light_faces,
                                       piece_offsets, setup_pieces)
from rasterizer.vertex_stage import (light_vertices, transform_clip, transform_tangents,
                                     transform_vertices)
from shading.batch import BATCH, SCRATCH_ROWS
from shading.lights import PointLight
from shading.materials import MODE_CULL
from shading.shadowing import MAP_WIDTH


__all__ = ["render", "render_packed", "render_depth", "pack_scene", "Workspace"]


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


def render(scene, width, height, outputs=DEFAULT_OUTPUTS, samples=1,
           output_encoding="linear"):
    """Render ``scene`` at ``width`` x ``height`` with the fast renderer.

    Parameters
    ----------
    scene : Scene
    width, height : int
        Image size in pixels, 1..16384.
    outputs : sequence of str or comma-separated str
        Buffers to fill besides colour, from ``OUTPUTS`` (``DEFAULT_OUTPUTS``, all but
        coverage, by default; ask for fewer to save memory and time on large images).
    samples : {1, 2, 4, 8, 16}
        Samples per pixel (multisampling, ``rasterizer.conventions``): edges are
        anti-aliased, depth, normal and ids stay those of the pixel centre.
    output_encoding : {"linear", "srgb"}
        How the resolved colour becomes bytes: as it is (the lecture's convention), or
        sRGB-encoded (the background colour is given encoded either way).

    Returns
    -------
    Frame
        Identical ids, and colours within 1/255, to ``rasterizer.reference.render``.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene: must be a Scene, got {type(scene).__name__}")
    width, height = as_image_size(width, height)
    check_memory(render_bytes(scene.triangle_count, width, height),
                 f"render of {scene.triangle_count} triangles at {width}x{height}")
    return render_packed(pack_scene(scene), scene.camera, width, height, outputs,
                         samples=samples, output_encoding=output_encoding)


def render_packed(packed, camera, width, height, outputs=DEFAULT_OUTPUTS, timings=None,
                  workspace=None, samples=1, output_encoding="linear"):
    """Render an already packed scene from ``camera`` (see :func:`render`).

    ``timings``, if a dict, receives the seconds spent in each stage ("vertex", "clip",
    "setup", "binning", "tiles") and in stage 5's passes ("raster", "shade", "write-out":
    the passes are fused per tile, so stage 5 then also runs twice more, stopping after
    the raster and after the shade pass), plus "pieces" (the number of screen triangles
    after clipping and culling) and "tile_pieces" (pieces binned to each tile, an array),
    for the benchmarks. ``workspace``, a
    :class:`Workspace`, keeps the scratch buffers for the next call, and hands out the
    memory of its earlier frames nothing refers to any more (the returned Frame's
    buffers never share memory with anything alive: ``Workspace.frame_buffers``).
    """
    if not isinstance(packed, PackedScene):
        raise TypeError(f"packed: must be a PackedScene, got {type(packed).__name__}")
    if not isinstance(camera, Camera):
        raise TypeError(f"camera: must be a Camera, got {type(camera).__name__}")
    width, height = as_image_size(width, height)
    outputs = check_outputs(outputs)
    samples = check_samples(samples)
    srgb = check_encoding(output_encoding) == "srgb"
    maps = sum(light.shadow_resolution ** 2 * (6 if isinstance(light, PointLight) else 1)
               for light in packed.light_objects if light.shadows)
    needed = render_bytes(packed.n_faces, width, height) + maps * 16
    # (reading the OS's figures costs ~35 us: once per workspace and size, whose buffers
    # then hold what a repeat of the render needs)
    if workspace is None or needed > workspace.checked_bytes:
        check_memory(needed, f"render of {packed.n_faces} triangles at {width}x{height}")
        if workspace is not None:
            workspace.checked_bytes = needed
    with _parallel_section():
        return _render_packed(packed, camera, width, height, outputs, timings, workspace,
                              samples, srgb)


def _render_packed(packed, camera, width, height, outputs, timings, workspace, samples, srgb):
    # A first render of its kind compiles stage 5 on the other core (rasterizer.compile_ahead)
    p, uses = packed, _uses(packed)
    cold = compile_ahead.start((uses, samples > 1, outputs, srgb), lambda: _dry_tile_arguments(
        p, uses, camera, width, height, outputs, samples, srgb))
    succeeded = False
    try:
        frame = _render_stages(p, uses, camera, width, height, outputs, timings, workspace,
                               samples, srgb, cold)
        succeeded = True
        return frame
    finally:
        if cold is not None:
            cold.close(succeeded)


class _Uses(NamedTuple):
    """What the objects (and lights) of a packed scene use, found once per frame
    (``_uses``) and handed to every stage."""
    flat: bool
    gouraud: bool
    colors: bool            # vertex or face colours, or textures
    alpha_masks: bool
    normal_maps: bool
    shadows: bool


def _uses(p):
    # The object flags are seven NumPy reductions (~25 us, a tenth of a small frame's
    # fixed cost): kept on the packed scene with the bytes they came from, which
    # refresh_packed may rewrite in place. The lights' flag is read every frame.
    # Kept with them, filled as asked: ``_constant_objects``' arrays.
    key = (p.modes.tobytes(), p.tex_params.tobytes())
    kept = getattr(p, "_object_uses", None)
    if kept is None or kept[0] != key:
        kept = (key, (p.uses("flat"), p.uses("gouraud"), p.has_colors or p.has_textures,
                      p.has_alpha_masks, p.has_normal_maps), {})
        p._object_uses = kept
    return _Uses(*kept[1], any(light.shadows for light in p.light_objects))


def _constant_objects(p, uses, want_normal, shadows):
    """``p.constant_objects(want_normal, shadows)``, kept with the flags of ``uses``
    (``_uses(p)``, which renews them when the packed codes change)."""
    kept = p._object_uses[2]
    flags = (bool(want_normal), bool(shadows))
    if flags not in kept:
        kept[flags] = p.constant_objects(*flags)
    return kept[flags]


def _render_stages(p, uses, camera, width, height, outputs, timings, workspace, samples, srgb,
                   cold):
    clock = _Clock(timings)
    ws = Workspace() if workspace is None else workspace
    view_proj = camera.view_projection(width, height)
    eye = camera.view_point         # (4,): the eye and 1, or toward it and 0 (orthographic)

    # 1. vertices
    world, clip, normal, screen = _transform(p, view_proj, width, height, ws)
    flat, gouraud = uses.flat, uses.gouraud
    # Shadow maps (rasterizer.shadow_pass), kept while no light or geometry moves; prelit
    # (flat, Gouraud) lighting leaves out the lights that have them.
    lights, maps, map_depth = _no_shadow_maps(p)
    if uses.shadows:
        first, maps, map_depth = ws.shadow_cache.get(p, p.light_objects, world,
                                                     _shadow_map, ws)
        lights = p.lights.copy()
        for index, row in first.items():
            lights[index, 16] = row
        clock.lap("shadows")
    plain_lights = np.ascontiguousarray(lights[lights[:, 16] < 0])
    prelit = _prelit_buffers(p, uses, ws)
    if gouraud:
        light_vertices(world, normal, p.vertex_object, p.modes, p.materials, plain_lights,
                       p.ambient, eye, maps, map_depth, prelit.vert_a, prelit.vert_s)
    tangent = _tangent_buffer(p, uses, ws)
    if uses.normal_maps:
        transform_tangents(p.tangents, p.vertex_object, p.models, tangent)
    else:
        tangent[:] = 0.0
    clock.lap("vertex")

    # 2 + 3. clipping and triangle setup (with several samples a pixel is touched by a
    # triangle that misses its centre)
    pieces, counts = _setup(p, clip, screen, width, height,
                            0 if samples == 1 else HALF_SUBPIXEL, ws, clock)
    if flat:
        light_faces(p.faces, world, p.face_object, p.modes, p.materials, plain_lights,
                    p.ambient, eye, maps, map_depth, counts, prelit.face_a, prelit.face_s,
                    prelit.face_n)
    clock.lap("setup")

    # 4. binning
    tiles_x, bins = _bin(pieces, width, height, ws)
    clock.lap("binning")
    if timings is not None:
        timings["pieces"] = int(np.count_nonzero(pieces.area))
        timings["tile_pieces"] = np.diff(bins.tile_start)

    # 5. raster, shade and write-out, tile by tile
    args, buffers, background = _tile_arguments(
        p, uses, camera, width, height, outputs, samples, srgb, ws,
        _Stages(world, normal, lights, maps, map_depth, prelit if flat or gouraud else None,
                tangent, pieces, bins, tiles_x))
    workers = numba.get_num_threads()
    if timings is not None:             # the passes are fused per tile: time them by parts
        upto = []                       # seconds to stop after the raster, the shade pass
        for passes in (1, 2):
            start = time.perf_counter()
            render_tiles(*args, workers, passes, cold=cold)
            upto.append(time.perf_counter() - start)
        clock.lap(None)
    render_tiles(*args, workers, cold=cold)
    clock.lap("tiles")
    if timings is not None:
        for stage, seconds in (("raster", upto[0]), ("shade", upto[1] - upto[0]),
                               ("write-out", timings["tiles"] - upto[1])):
            timings[stage] = timings.get(stage, 0.0) + max(seconds, 0.0)
    return Frame(buffers["color"],
                 **{k: buffers[k] if k in outputs else None for k in OUTPUTS[1:]},
                 background=background)


class _Stages(NamedTuple):
    """What stages 1-4 hand to stage 5 (``_tile_arguments``)."""
    world: np.ndarray
    normal: np.ndarray
    lights: np.ndarray
    maps: np.ndarray
    map_depth: np.ndarray
    prelit: Prelit
    tangent: np.ndarray
    pieces: Pieces
    bins: Bins
    tiles_x: int


def _tile_arguments(p, uses, camera, width, height, outputs, samples, srgb, ws, stages):
    """Stage 5's arguments (``tiles.render_tiles``'s, without ``workers``), the frame's
    buffers by output name, and the background colour in bytes."""
    want = {k: k in outputs for k in OUTPUTS}
    specs = {
        "color": ((height, width, 3), np.uint8),
        "depth": ((height, width) if want["depth"] else (1, 1), np.float32),
        "normal": ((height, width, 3) if want["normal"] else (1, 1, 3), np.float32),
        "object_id": ((height, width) if want["object_id"] else (1, 1), np.int32),
        "face_id": ((height, width) if want["face_id"] else (1, 1), np.int32),
        "coverage": ((height, width) if want["coverage"] else (1, 1), np.float32),
    }
    buffers = dict(zip(specs, ws.frame_buffers(list(specs.values()))))
    background, background_row = ws.background(p.background)
    targets = Targets(*(buffers[k].reshape(-1) for k in OUTPUTS), background_row, width,
                      height, srgb)
    s = stages
    surface = Surface(p.faces, p.face_object, p.face_local, s.world, s.normal)
    dm = camera.depth_map()
    if dm is None:                      # clip w from z/w: w = P23 / (z/w + P22)
        projection = camera.projection(width, height)
        depth_map = np.array([0.0, projection[2, 3], projection[2, 2]])
    else:
        depth_map = np.array([1.0, *dm])
    shading = Shading(p.modes, p.materials, s.lights, p.ambient, camera.view_point, s.maps,
                      s.map_depth, np.zeros(3), depth_map,
                      _constant_objects(p, uses, want["normal"], s.maps.shape[0] > 0))
    colors = None
    if uses.colors:
        colors = Colors(p.vertex_colors, p.face_colors, p.uv, p.tex_levels, p.tex_params,
                        p.texels, s.tangent)
    wants = Wants(*(want[k] for k in OUTPUTS[1:]))
    masks = _masks(p, uses.alpha_masks)
    offsets = raster_offsets(samples)
    scratch = _scratch(ws, len(offsets))
    args = (s.bins, s.pieces, masks, surface, shading, s.prelit, colors, targets, wants,
            scratch, offsets, s.tiles_x)
    return args, buffers, background


def _dry_tile_arguments(p, uses, camera, width, height, outputs, samples, srgb):
    """``tiles.render_arguments`` of a render of ``p`` (their types: what
    ``compile_ahead`` compiles ahead), made without running any kernel: stages 1-4's
    buffers are allocated as a render allocates them, and left unfilled."""
    ws = Workspace()
    world, _, normal = _vertex_buffers(p, ws)
    lights, maps, map_depth = _no_shadow_maps(p)
    if uses.shadows:
        maps = np.zeros((1, MAP_WIDTH))            # (a map's row; its depth: float32)
    prelit = _prelit_buffers(p, uses, ws) if uses.flat or uses.gouraud else None
    tiles_x, tiles_y = -(-width // TILE_SIZE), -(-height // TILE_SIZE)
    bins = Bins(np.zeros(tiles_x * tiles_y + 1, np.int64), ws.get("bins", (0,), np.int32))
    args, _, _ = _tile_arguments(p, uses, camera, width, height, outputs, samples, srgb, ws,
                                 _Stages(world, normal, lights, maps, map_depth, prelit,
                                         _tangent_buffer(p, uses, ws),
        _piece_buffers(ws, 0, 0), bins, tiles_x))
    return render_arguments(*args)


def _no_shadow_maps(p):
    """(lights, shadow maps, map depth) of a scene without shadows. (Empty maps made
    here, not module globals, which Numba types as read-only: another signature.)"""
    return p.lights, np.zeros((0, MAP_WIDTH)), np.zeros(1, np.float32)


def _prelit_buffers(p, uses, ws):
    """Stage 1's and 3's prelit colours (``Prelit``); parts no object uses are (1, 3)
    placeholders."""
    n_lit_vert = len(p.vertices) if uses.gouraud else 1
    n_lit_face = len(p.faces) if uses.flat else 1
    return Prelit(*(ws.get(k, (n_lit_face, 3), np.float32)
                    for k in ("face_a", "face_s", "face_n")),
                  *(ws.get(k, (n_lit_vert, 3), np.float32) for k in ("vert_a", "vert_s")))


def _tangent_buffer(p, uses, ws):
    """World tangents for normal maps ((V, 4) float32; (1, 4) when no object has one)."""
    return ws.get("tangent", (len(p.vertices) if uses.normal_maps else 1, 4), np.float32)


def render_depth(packed, view_proj, width, height, samples=1, workspace=None):
    """Depth-only render (stages 1-4 and the raster pass): the nearest z/w at every sample.

    Parameters
    ----------
    packed : PackedScene
    view_proj : (4, 4) float64
        World to clip space (any projection: a light's view, for shadow maps).
    width, height : int
    samples : {1, 2, 4, 8, 16}
        Samples per pixel, at ``rasterizer.conventions.SAMPLE_PATTERNS``.

    Returns
    -------
    (height, width, samples) float64
        NDC depth z/w in [-1, 1] per sample; inf where nothing covers it (alpha-masked
        objects with their alpha test). Bit-identical to the reference renderer's depth
        test at the same sample positions.
    """
    if not isinstance(packed, PackedScene):
        raise TypeError(f"packed: must be a PackedScene, got {type(packed).__name__}")
    width, height = as_image_size(width, height)
    samples = check_samples(samples)
    view_proj = np.ascontiguousarray(view_proj, np.float64)
    ws = Workspace() if workspace is None else workspace
    with _parallel_section():
        clip, screen = _transform_clip(packed, view_proj, width, height, ws)
        # With several samples a pixel is touched by a triangle that misses its centre.
        margin = 0 if samples == 1 else HALF_SUBPIXEL
        pieces, _ = _setup(packed, clip, screen, width, height, margin, ws, _Clock(None))
        tiles_x, bins = _bin(pieces, width, height, ws)
        out = np.empty((height, width, samples), np.float64)
        workers = numba.get_num_threads()
        depth_tiles(bins, pieces, _masks(packed, packed.has_alpha_masks),
                    sample_offsets(samples), _scratch(ws, samples), tiles_x, workers, out)
    return out


def _masks(packed, masked):
    """The ``Masks`` bundle of a render, or None when no object is alpha-masked
    (``masked``: ``packed.has_alpha_masks``), which compiles the masked path out."""
    if not masked:
        return None
    return Masks(packed.face_object, packed.faces, packed.uv, packed.tex_levels,
                 packed.tex_params, packed.texels)


def _shadow_map(packed, view_proj, size, ortho, near, far, workspace, out, modes=None):
    """A shadow map's linear depth into ``out`` ((size * size,) float32, inf where
    nothing, written only within the returned rectangle): stages 1-4 and the raster pass
    (``tiles.shadow_map_tiles``, alpha-masked objects with their alpha test), with the
    per-object culling of ``modes``
    (``shadow_pass.shadow_modes``; default: both sides of every face).

    Returns
    -------
    (row0, col0, row1, col1) : the texels written, ends exclusive: the tiles spanned by
        the tiles with pieces (all zero when nothing is drawn).
    """
    ws = workspace
    clip, screen = _transform_clip(packed, view_proj, size, size, ws)
    if modes is None:
        modes = packed.modes.copy()
        modes[:, MODE_CULL] = 0
    pieces, _ = _setup(packed, clip, screen, size, size, 0, ws, _Clock(None), modes)
    tiles_x, bins = _bin(pieces, size, size, ws)
    filled = np.flatnonzero(np.diff(bins.tile_start))
    if not len(filled):
        return 0, 0, 0, 0
    rows, cols = filled // tiles_x, filled % tiles_x
    rect = np.array([cols.min(), rows.min(), cols.max(), rows.max()], np.int64)
    workers = numba.get_num_threads()
    shadow_map_tiles(bins, pieces, _masks(packed, packed.has_alpha_masks), _scratch(ws, 1),
                     rect, tiles_x, size, bool(ortho), float(near), float(far), workers, out)
    return (int(rect[1]) * TILE_SIZE, int(rect[0]) * TILE_SIZE,
            min(size, (int(rect[3]) + 1) * TILE_SIZE), min(size, (int(rect[2]) + 1) * TILE_SIZE))


def _transform(p, view_proj, width, height, ws):
    """Stage 1's transforms: world positions, clip coordinates, world normals, and the
    vertices' outcodes and projections (``_screen_buffers``) for ``width`` x ``height``."""
    world, clip, normal = _vertex_buffers(p, ws)
    screen = _screen_buffers(p, ws, "")
    if len(p.vertices):
        transform_vertices(p.vertices, p.normals, p.vertex_object, p.models,
                           p.normal_matrices, view_proj, (*guard_factors(width, height),
                                                          width, height),
                           world, clip, normal, screen)
    return world, clip, normal, screen


def _screen_buffers(p, ws, prefix):
    """Stage 1's per-vertex outcodes (V,) uint8, snapped X, Y (V, 2) int64 and z/w, 1/w
    (V, 2) float64, unfilled (``prefix``: a depth-only render's own, "depth_")."""
    n_vert = len(p.vertices)
    return (ws.get(prefix + "outcodes", (n_vert,), np.uint8),
            ws.get(prefix + "snapped", (n_vert, 2), np.int64),
            ws.get(prefix + "zw", (n_vert, 2), np.float64))


def _vertex_buffers(p, ws):
    """Stage 1's outputs, unfilled: world positions, clip coordinates, world normals."""
    n_vert = len(p.vertices)
    return (ws.get("world", (n_vert, 3), np.float32), ws.get("clip", (n_vert, 4), np.float64),
            ws.get("normal", (n_vert, 3), np.float32))


def _transform_clip(p, view_proj, width, height, ws):
    """Stage 1 for a depth-only render: clip coordinates, outcodes and projections alone
    (in buffers of their own: a shadow map rendered inside a frame keeps the frame's)."""
    n_vert = len(p.vertices)
    clip = ws.get("depth_clip", (n_vert, 4), np.float64)
    screen = _screen_buffers(p, ws, "depth_")
    if n_vert:
        transform_clip(p.vertices, p.vertex_object, p.models, view_proj,
                       (*guard_factors(width, height), width, height), clip, screen)
    return clip, screen


def _setup(p, clip, screen, width, height, margin, ws, clock, modes=None):
    """Stages 2 and 3: clip, then set up every screen triangle; a ``Pieces`` bundle and
    the number of pieces of each face ((F,) int64). ``clip``, ``screen``: stage 1's
    (``_transform``) for this image size.
    ``margin`` (1/256 pixel) widens the pixel bounding boxes (for off-centre samples);
    ``modes`` replaces the packed per-object codes (a shadow map's culling)."""
    modes = p.modes if modes is None else modes
    n_face = len(p.faces)
    gx, gy = guard_factors(width, height)
    outcodes, snapped, zw = screen
    counts = ws.get("counts", (n_face,), np.int64)
    clipped = ws.get("clipped", (n_face,), np.int64)
    if n_face:
        count_pieces(p.faces, clip, outcodes, snapped, p.face_object, modes, gx, gy, counts,
                     clipped)
    offsets = ws.get("offsets", (n_face + 1,), np.int64)
    clip_offsets = ws.get("clip_offsets", (n_face + 1,), np.int64)
    piece_offsets(counts, clipped, offsets, clip_offsets)
    n_pieces, n_clipped = int(offsets[-1]), int(clip_offsets[-1])
    if n_pieces > MAX_PIECES:
        raise ValueError(f"scene: {n_pieces} screen triangles after clipping, more than the "
                         f"{MAX_PIECES} one frame can hold")
    clock.lap("clip")
    pieces = _piece_buffers(ws, n_pieces, n_clipped)
    if n_pieces:
        setup_pieces(p.faces, clip, outcodes, snapped, zw, p.face_object, modes, offsets,
                     clip_offsets, pieces.x, pieces.y, pieces.z, pieces.invw,
                     pieces.bary_index, pieces.clip_bary, pieces.area, pieces.bbox,
                     pieces.face, gx, gy, width, height, margin)
    return pieces, counts


def _piece_buffers(ws, n_pieces, n_clipped):
    """Stage 3's output for ``n_pieces`` pieces (``n_clipped`` of them clipped), unfilled
    but for the padding rows, which draw nothing. At least two records and clipped
    matrices, so the field views keep one memory layout (a single row would look
    C-contiguous to Numba: another compiled signature)."""
    record = ws.get("raster_record", (max(n_pieces, 2),), RASTER_RECORD, align=64)
    pieces = Pieces(record["x"], record["y"], record["z"], record["area"], record["bbox"],
                    ws.get("sinvw", (max(n_pieces, 2), 3), np.float32),
                    ws.get("sbary_index", (max(n_pieces, 2),), np.int32),
                    ws.get("sclip_bary", (max(n_clipped, 2), 3, 3), np.float64),
                    ws.get("sface", (max(n_pieces, 2),), np.int32))
    pieces.area[n_pieces:] = 0
    return pieces


def _bin(pieces, width, height, ws):
    """Stage 4: (tiles per row, ``Bins``)."""
    tiles_x = -(-width // TILE_SIZE)
    tiles_y = -(-height // TILE_SIZE)
    tile_start, bins = bin_pieces(pieces.area, pieces.bbox, tiles_x, tiles_y, ws)
    return tiles_x, Bins(tile_start, bins)


def _scratch(ws, entries):
    """Stage 5's per-thread tile buffers (``rasterizer.bundles.Scratch``) for ``entries``
    raster entries per pixel (``raster_offsets``); as many fragments per pixel at most.
    The raster pass's buffers and tables have ``ROW_PAD`` spare entries (it reads and
    writes back whole groups of four entries: ``tile_raster._test_four``)."""
    threads = numba.config.NUMBA_NUM_THREADS        # get_thread_id() < this, always
    tp = TILE_PIXELS
    kept = tp * entry_stride(entries) + ROW_PAD     # (padded per pixel: ``entry_stride``)
    row = -(-kept // 8) * 8                         # whole cache lines: rows start on one
    return Scratch(ws.get(f"zbuf{entries}", (threads, row), np.float64, align=64),
                   ws.get(f"vis{entries}", (threads, kept), np.int32),
                   ws.get(f"frag{entries}", (threads, 6 * tp * entries), np.int32),
                   ws.get("batch", (threads, SCRATCH_ROWS * BATCH), np.float64),
                   ws.get("tile_color", (threads, 3 * tp), np.float32),
                   ws.get("tile_normal", (threads, 3 * tp), np.float32),
                   ws.get("tile_depth", (threads, tp), np.float32),
                   ws.get("tile_ids", (threads, 2 * tp), np.int32),
                   ws.get("tile_coverage", (threads, tp), np.float32),
                   ws.get(f"edge_table{entries}", (threads, 3 * entries + ROW_PAD), np.int64),
                   ws.get(f"depth_table{entries}", (threads, entries + ROW_PAD), np.float64),
                   ws.get("row_bytes", (threads, 3 * TILE_SIZE), np.uint8))


#: A Workspace keeps the memory of up to this many earlier frames (each of at most
#: FRAME_KEEP_BYTES) to hand out again once nothing refers to it.
FRAME_BLOCKS = 2
FRAME_KEEP_BYTES = 256 << 20


class Workspace:
    """Scratch buffers reused across renders (per-vertex, per-piece and bin arrays), so a
    steady stream of frames does not pay for fresh memory every time; and the memory of
    earlier frames nothing refers to any more (``frame_buffers``). Not thread-safe: give
    each rendering thread its own."""

    def __init__(self):
        self._buffers = {}
        self._views = {}            # name: ((shape, dtype, align), the last view handed out)
        self._background = (None, None, None)
        self._frames = []
        self.shadow_cache = ShadowCache()
        #: The largest render (estimated bytes) whose memory check passed with this
        #: workspace: smaller ones skip the check (``render_packed``).
        self.checked_bytes = 0

    def frame_buffers(self, specs):
        """New output arrays, one per ``(shape, dtype)`` of ``specs``, each C-contiguous
        and 64-byte aligned within one block of memory.

        The block of an earlier frame is handed out again once nothing refers to it: the
        Frame, its arrays and every view of them are gone (CPython's reference count of
        the block is then ours alone), so a returned array never shares memory with
        anything alive. Fresh memory costs the kernel's zeroing of each page at first
        touch: at 1920x1080 with all five outputs (55 MB) that took longer than the
        render wrote into it."""
        sizes = [-(-math.prod(shape) * np.dtype(dtype).itemsize // 64) * 64
                 for shape, dtype in specs]
        total = sum(sizes) + 64
        block = None
        for i in range(len(self._frames)):
            # referenced by the list and by getrefcount's argument only: free
            if self._frames[i].size >= total and sys.getrefcount(self._frames[i]) == 2:
                block = self._frames[i]
                break
        if block is None:
            block = np.empty(total, np.uint8)
            if total <= FRAME_KEEP_BYTES:
                self._frames = ([b for b in self._frames if b.size >= total]
                                + [block])[-FRAME_BLOCKS:]
        at = -block.ctypes.data % 64
        arrays = []
        for (shape, dtype), size in zip(specs, sizes):
            dtype = np.dtype(dtype)
            count = math.prod(shape)
            arrays.append(block[at:at + count * dtype.itemsize].view(dtype).reshape(shape))
            at += size
        return arrays

    def background(self, color):
        """The background colour ((3,) float in [0, 1]) in bytes, and a tile row of it
        ((3 * TILE_SIZE,) uint8), kept while the colour stays the same."""
        key = color.tobytes()
        if self._background[0] != key:
            rgb = np.floor(color * 255.0 + 0.5).astype(np.uint8)
            self._background = (key, rgb, np.tile(rgb, TILE_SIZE))
        return self._background[1].copy(), self._background[2]

    def get(self, name, shape, dtype, align=None):
        """An uninitialised C-contiguous array of ``shape``, backed by a buffer kept under
        ``name`` and grown when too small; starting at a multiple of ``align`` bytes if
        given. The same request as the last one under ``name`` gets the same view (a
        frame asks for some 35 of them: 1.7 -> 0.2 us each)."""
        key = (shape, dtype, align)
        last = self._views.get(name)
        if last is not None and last[0] == key:
            return last[1]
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
        view = buf[:size].reshape(shape)
        self._views[name] = (key, view)
        return view


class _Clock:
    """Accumulates per-stage wall time into a dict when one is given."""

    def __init__(self, timings):
        self.timings = timings
        self.last = time.perf_counter()

    def lap(self, stage):
        """Charge the time since the last lap to ``stage`` (None: to nothing)."""
        if self.timings is not None:
            now = time.perf_counter()
            if stage is not None:
                self.timings[stage] = self.timings.get(stage, 0.0) + now - self.last
            self.last = now
