"""Argument bundles of the stage-5 kernels: NamedTuples of arrays, which Numba passes as
one typed argument and caches like any other.

The two optional bundles (``Prelit``, ``Colors``) are ``None`` when no object of the scene
needs them; Numba then prunes every branch that uses them at compile time (``if colors is
not None:``), so each of the four combinations is its own compiled variant, compiled on
first use and kept in the disk cache (a scene of plain Phong objects compiles only plain
Phong shading). ``rasterizer.warmup`` compiles all four.

Shapes: T pieces, C clipped pieces, V vertices, F faces, O objects, L lights, H x W pixels.
Unsigned indices are not used here; kernels cast to ``np.uint64`` where they index.

The classes must live in a module (not ``__main__``) for the disk cache to recognise them.
"""

from typing import NamedTuple

import numpy as np

__all__ = ["Bins", "Pieces", "Masks", "Surface", "Shading", "Prelit", "Colors",
           "Targets", "Wants", "Scratch", "TileViews", "N_CALLS", "RASTER", "CLEAR", "SHADE",
           "WRITE", "BACKGROUND", "SHADOW_ROW", "SHADOWED_RUN", "GATHER_SAMPLES",
           "BARYCENTRICS_MS", "ADD_BATCH", "ILLUMINATE"]

# Slots of stage 5's ``calls`` table: (N_CALLS,) int64 addresses of the kernels the tile
# worker and the shade pass call by address (``shading._calls``), 0 where a scene needs
# none (no shadows, one sample): that code is then never compiled.
RASTER, CLEAR, SHADE, WRITE, BACKGROUND = 0, 1, 2, 3, 4     # rasterizer.tiles
SHADOW_ROW, SHADOWED_RUN = 5, 6                             # shadows: shading.batch
GATHER_SAMPLES, BARYCENTRICS_MS, ADD_BATCH = 7, 8, 9        # samples > 1: tile_shade
ILLUMINATE = 10                                             # Phong: shading.batch
N_CALLS = 11


class Bins(NamedTuple):
    """Stage 4's output: tile k's pieces are ``bins[tile_start[k]:tile_start[k + 1]]``, in
    ascending piece index (= submission order: object order, then face order)."""
    tile_start: np.ndarray      # (n_tiles + 1,) int64
    bins: np.ndarray            # (N,) int32


class Pieces(NamedTuple):
    """Stage 3's screen triangles (``rasterizer.triangle_setup.setup_pieces``); ``x``, ``y``,
    ``z``, ``area`` and ``bbox`` are field views of one ``RASTER_RECORD`` array."""
    x: np.ndarray               # (T, 3) int32, 1/256 pixel from the left edge
    y: np.ndarray               # (T, 3) int32, 1/256 pixel from the top edge (y down)
    z: np.ndarray               # (T, 3) float64 z/w
    area: np.ndarray            # (T,) int64, twice the snapped area; 0 = draws nothing
    bbox: np.ndarray            # (T, 4) int16 inclusive (col0, col1, row0, row1)
    invw: np.ndarray            # (T, 3) float32 1/w
    bary_index: np.ndarray      # (T,) int32 CORNERS, CORNERS_SWAPPED or a clip_bary row
    clip_bary: np.ndarray       # (C, 3, 3) float64 barycentrics of clipped pieces' vertices
    face: np.ndarray            # (T,) int32 global source face


class Masks(NamedTuple):
    """What the raster pass needs for alpha-masked objects (``shading.textures``); None
    when no object is masked and in depth-only renders (shadows ignore masks), so the
    masked path is compiled only for scenes that have one."""
    face_object: np.ndarray     # (F,) int32
    faces: np.ndarray           # (F, 3) int32 global vertex indices
    uv: np.ndarray              # (V, 2) float32
    tex_levels: np.ndarray      # (O, 2, MAX_LEVELS, 3) int64
    tex_params: np.ndarray      # (O, PARAM_WIDTH) float64
    texels: np.ndarray          # (N, 4) float32


class Surface(NamedTuple):
    """Geometry the shading reads, from the packed scene and stage 1."""
    faces: np.ndarray           # (F, 3) int32 global vertex indices
    face_object: np.ndarray     # (F,) int32
    face_local: np.ndarray      # (F,) int32 index within the object's mesh
    world: np.ndarray           # (V, 3) float32 world positions
    normal: np.ndarray          # (V, 3) float32 unit world normals


class Shading(NamedTuple):
    """Per-object codes and coefficients, lights and eye (world space), shadow maps.
    A light's column 16 is its first map row, -1 without shadows."""
    modes: np.ndarray           # (O, 5) int32 columns shading.materials.MODE_*
    materials: np.ndarray       # (O, 10) float64 rows of shading.illumination.pack_material
    lights: np.ndarray          # (L, LIGHT_WIDTH) float64 rows of shading.lights.pack_lights
    ambient: np.ndarray         # (3,) float64
    eye: np.ndarray             # (4,) float64 homogeneous view point (Camera.view_point)
    shadow_maps: np.ndarray     # (M, shading.shadowing.MAP_WIDTH) float64; M = 0: none
    shadow_depth: np.ndarray    # (N,) float32 linear depth per texel of every map
    zero3: np.ndarray           # (3,) float64 zeros (a light's own terms, no ambient)
    depth_map: np.ndarray       # (3,) float64 orthographic?, a, b: depth = a * z/w + b,
                                # or (perspective) a / (z/w + b): P[2, 3], P[2, 2]
    constant: np.ndarray        # (O,) uint8 1: the object's pieces are each one colour
                                # (PackedScene.constant_objects); (0,): no object's are


class Prelit(NamedTuple):
    """Lighting computed before stage 5: flat objects' per face (triangle setup's
    ``light_faces``), Gouraud objects' per vertex (vertex stage's ``light_vertices``). A
    part no object uses is a (1, 3) placeholder."""
    face_a: np.ndarray          # (F, 3) float32 ambient + diffuse
    face_s: np.ndarray          # (F, 3) float32 specular
    face_n: np.ndarray          # (F, 3) float32 unit geometric normal (after two-sided flip)
    vert_a: np.ndarray          # (V, 3) float32
    vert_s: np.ndarray          # (V, 3) float32


class Colors(NamedTuple):
    """What multiplies kd and ka (T), and what the textures need: vertex and face colours
    (ones where a mesh has none), UVs, every texture's mip levels back to back
    (``shading.textures``: object o's texture ``slot`` level k is ``tex_levels[o, slot,
    k]``), the per-object sampler settings, and world tangents for normal maps."""
    vertex_colors: np.ndarray   # (V, 3) float32
    face_colors: np.ndarray     # (F, 3) float32
    uv: np.ndarray              # (V, 2) float32
    tex_levels: np.ndarray      # (O, 2, MAX_LEVELS, 3) int64 first texel, width, height
    tex_params: np.ndarray      # (O, PARAM_WIDTH) float64 shading.textures.P_* columns
    texels: np.ndarray          # (N, 4) float32 linear RGBA, row-major, row 0 at the top
    tangent: np.ndarray         # (V, 4) float32 world unit tangent, handedness; (1, 4)
                                # zeros when no object has a normal map


class Targets(NamedTuple):
    """The frame's buffers as flat views (a buffer not asked for is a 1-element
    placeholder), the background colour and the image size. Pixel (i, j) of a buffer of
    k channels starts at ``(i * width + j) * k``: flat views are made once per frame, so
    every row is one base pointer plus a unit stride."""
    color: np.ndarray           # (H*W*3,) uint8
    depth: np.ndarray           # (H*W,) float32 distance along the view axis, 0 = empty
    normal: np.ndarray          # (H*W*3,) float32 world unit normal, 0 = empty
    object_id: np.ndarray       # (H*W,) int32, -1 = empty
    face_id: np.ndarray         # (H*W,) int32, -1 = empty
    coverage: np.ndarray        # (H*W,) float32 fraction of the samples covered
    background: np.ndarray      # (3 * TILE_SIZE,) uint8: the background colour's bytes,
                                # once per pixel of a tile row (a row's colour: one copy)
    width: int
    height: int
    srgb: bool                  # encode colour as sRGB at write-out (output_encoding)


class Wants(NamedTuple):
    """Which of the optional buffers to write."""
    depth: bool
    normal: bool
    object_id: bool
    face_id: bool
    coverage: bool


class Scratch(NamedTuple):
    """Stage 5's tile-local buffers, one row per thread (``numba.get_thread_id()``), kept
    between frames by ``rasterizer.pipeline.Workspace``. R raster entries per pixel
    (``rasterizer.conventions.raster_offsets``: 1, or S samples and the centre), FC
    fragment capacity (TP at one sample, TP * R with several), TP =
    ``rasterizer.limits.TILE_PIXELS``."""
    zbuf: np.ndarray            # (threads, TP * E + ROW_PAD, rounded up to whole 64-byte
                                # lines) float64 nearest z/w per entry; E =
                                # limits.entry_stride(R) entries kept per pixel
    vis: np.ndarray             # (threads, TP * E + ROW_PAD) int32 bin slot per entry,
                                # -1 = none
    frag: np.ndarray            # (threads, 6 * FC) int32 fragments (pixels, slots, info),
                                # as gathered, then sorted by slot
    batch: np.ndarray           # (threads, SCRATCH_ROWS * BATCH) float64 (shading.batch)
    color: np.ndarray           # (threads, 3 * TP) float32 shaded colour, unclamped
    normal: np.ndarray          # (threads, 3 * TP) float32 shading normal
    depth: np.ndarray           # (threads, TP) float32 view depth
    ids: np.ndarray             # (threads, 2 * TP) int32 object ids, then face ids
    coverage: np.ndarray        # (threads, TP) float32 fraction of samples covered
    edge_table: np.ndarray      # (threads, 3 * R) int64 a piece's per-sample edge shares
    depth_table: np.ndarray     # (threads, R) float64 a piece's per-sample z/w shares
    row_bytes: np.ndarray       # (threads, 3 * TILE_SIZE) uint8 a tile row's colour bytes


class TileViews(NamedTuple):
    """One thread's rows of ``Scratch``, where its tile is and how it is sampled (built
    inside the kernels). A fragment's info (multisampling only) is the number of samples
    its piece covers in its pixel, plus ``tile_shade.CENTRE`` if it covers the centre."""
    x0: int
    y0: int
    start: int                  # the tile's first entry in ``Bins.bins``
    samples: int                # S, samples per pixel
    cap: int                    # FC: fragment i's slot is frag[cap + i], its info frag[2cap + i]
    ortho: bool                 # orthographic camera: depth = depth_a * z/w + depth_b,
    depth_a: float              # else depth_a / (z/w + depth_b) (Shading.depth_map)
    depth_b: float
    offsets: np.ndarray         # (R, 2) int64 raster offsets
    vis: np.ndarray
    zbuf: np.ndarray            # the raster pass's z/w (S + 1 entries a pixel, the centre
                                # last, padded to limits.entry_stride(S + 1))
    frag: np.ndarray
    batch: np.ndarray
    color: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    ids: np.ndarray
    coverage: np.ndarray
