"""Pack a validated Scene into the flat arrays the kernels read.

All objects are concatenated: vertex and face arrays use global indices, and per-object
data (transforms, materials, modes, texture location) is indexed by the object id. Packing
depends only on the scene, not on the camera or image size, so many views of one scene
can reuse one ``PackedScene``.
"""

import numpy as np

from shading._validate import MAX_COORDINATE
from shading.illumination import MATERIAL_WIDTH, pack_material
from shading.lights import pack_lights
from shading.normal_maps import compute_tangents
from shading.textures import (BASE_SLOT, FILTERS, MAX_LEVELS, NORMAL_SLOT, P_ALPHA_MASK,
                              P_ANISOTROPY, P_CUTOFF, P_FILTER, P_LEVELS, P_NORMAL_LEVELS,
                              P_NORMAL_SCALE, P_WRAP_S, P_WRAP_T, PARAM_WIDTH, WRAPS)
from shading.materials import (CULL_MODES, FACE_COLORS, ILLUMINATION_MODELS, MODE_COLORS,
                               MODE_CULL, MODE_ILLUMINATION, MODE_SHADING, MODE_TWO_SIDED,
                               MODE_WIDTH, SHADING_MODES, VERTEX_COLORS)

__all__ = ["PackedScene", "pack_scene", "refresh_packed", "check_mesh"]


class PackedScene:
    """Struct of arrays for one scene (shapes: V vertices, F faces, O objects, L lights).

    Attributes
    ----------
    vertices, normals : (V, 3) float32      model space; unit normals
    uv : (V, 2) float32                     zeros where a mesh has none
    vertex_colors : (V, 3) float32          ones where a mesh has none
    vertex_object : (V,) int32
    faces : (F, 3) int32                    global vertex indices
    face_object, face_local : (F,) int32    owning object; index within its mesh
    face_colors : (F, 3) float32            ones where a mesh has none
    models : (O, 4, 4) float64              model-to-world
    normal_matrices : (O, 3, 3) float64     inverse-transpose of the linear part
    materials : (O, 10) float64             rows of shading.illumination.pack_material
    modes : (O, 5) int32                    columns MODE_SHADING, MODE_ILLUMINATION,
                                            MODE_TWO_SIDED, MODE_CULL, MODE_COLORS
                                            (shading.materials)
    tex_levels : (O, 2, MAX_LEVELS, 3) int64  (first texel, width, height) of every mip
                                            level of each object's base colour texture
                                            (slot 0) and normal map (slot 1)
    tex_params : (O, PARAM_WIDTH) float64   sampler settings (shading.textures.P_*);
                                            P_LEVELS / P_NORMAL_LEVELS 0 = none
    texels : (N, 4) float32                 every level of every texture, linear RGBA,
                                            row-major, back to back
    tangents : (V, 4) float32               model-space unit tangents and handedness
                                            (zeros where an object has no normal map)
    lights : (L, LIGHT_WIDTH) float64       rows of shading.lights.pack_lights
    light_objects : list                    the lights themselves (their shadow settings)
    ambient, background : (3,) float64
    closed : list of int or None            per object, the mesh's closed_orientation
                                            (set by shadow_pass.shadow_modes on first use)
    sources : tuple                         what was packed, held (not by id(), which
                                            Python reuses): per object the Mesh, its
                                            arrays, the texture and its image
                                            (see refresh_packed)
    """

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    @property
    def n_faces(self):
        return len(self.faces)

    @property
    def has_colors(self):
        """Whether any object has vertex or face colours."""
        return bool(np.any(self.modes[:, MODE_COLORS] != 0))

    @property
    def has_textures(self):
        """Whether any object has a texture or a normal map."""
        return bool(np.any(self.tex_params[:, P_LEVELS] > 0)
                    or np.any(self.tex_params[:, P_NORMAL_LEVELS] > 0))

    def constant_objects(self, want_normal, shadows):
        """(O,) uint8: 1 for each object whose pieces are each one colour, the shade
        pass's constant-colour path (``rasterizer.bundles.Shading.constant``): flat
        (without shadow maps in the scene) or unlit (when no normal is wanted), with
        neither vertex or face colours nor a texture. (0,) when no object is."""
        plain = (self.modes[:, MODE_COLORS] == 0) & ~(self.tex_params[:, P_LEVELS] > 0)
        mode = self.modes[:, MODE_SHADING]
        one = (((mode == SHADING_MODES["flat"]) & (not shadows))
               | ((mode == SHADING_MODES["unlit"]) & (not want_normal))) & plain
        return one.astype(np.uint8) if one.any() else np.zeros(0, np.uint8)

    @property
    def has_alpha_masks(self):
        """Whether any object is alpha-masked and textured."""
        return bool(np.any((self.tex_params[:, P_ALPHA_MASK] != 0)
                           & (self.tex_params[:, P_LEVELS] > 0)))

    @property
    def has_normal_maps(self):
        """Whether any object has a normal map."""
        return bool(np.any(self.tex_params[:, P_NORMAL_LEVELS] > 0))

    def uses(self, mode):
        """Whether any object uses the named shading mode."""
        return bool(np.any(self.modes[:, MODE_SHADING] == SHADING_MODES[mode]))


def check_mesh(mesh, name):
    """Check the arrays a render is about to read (they are public and writable, so they
    may have changed since the Mesh was validated): shapes, dtypes, finite vertices and
    face indices in range. Raises ValueError/TypeError naming ``name`` and the field."""
    v = mesh.vertices
    if not isinstance(v, np.ndarray) or v.ndim != 2 or v.shape[1] != 3 or v.dtype.kind != "f":
        raise TypeError(f"{name}.vertices: must be a float (V, 3) array, got "
                        f"{getattr(v, 'dtype', type(v).__name__)} {getattr(v, 'shape', '')}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name}.vertices: must be finite")
    if v.size and np.abs(v).max() > MAX_COORDINATE:
        raise ValueError(f"{name}.vertices: coordinates must be within +-{MAX_COORDINATE:g}, "
                         f"got {np.abs(v).max():g}")
    n_v = len(v)
    f = mesh.faces
    if not isinstance(f, np.ndarray) or f.dtype.kind not in "iu" or f.ndim != 2 \
            or f.shape[1] != 3:
        raise TypeError(f"{name}.faces: must be an integer (F, 3) array, got "
                        f"{getattr(f, 'dtype', type(f).__name__)} {getattr(f, 'shape', '')}")
    if f.size and (f.min() < 0 or f.max() >= n_v):
        bad = int(f.min()) if f.min() < 0 else int(f.max())
        raise ValueError(f"{name}.faces: index {bad} out of range for {n_v} vertices")
    for field, width, count in (("normals", 3, n_v), ("uv", 2, n_v),
                                ("vertex_colors", 3, n_v), ("face_colors", 3, len(f))):
        a = getattr(mesh, field)
        if a is None and field != "normals":
            continue
        if not isinstance(a, np.ndarray) or a.shape != (count, width) or a.dtype.kind != "f":
            raise ValueError(f"{name}.{field}: must be a float ({count}, {width}) array, got "
                             f"{getattr(a, 'dtype', type(a).__name__)} "
                             f"{getattr(a, 'shape', '')}")


def check_world_bounds(obj, name):
    """The object's vertices in world space stay within +-MAX_COORDINATE (for an affine
    transform checked on the corners of the mesh's bounding box, which bound every
    transformed vertex; a projective one is checked vertex by vertex)."""
    v = obj.mesh.vertices
    if not v.size:
        return
    if np.array_equal(obj.transform[3], [0.0, 0.0, 0.0, 1.0]):
        lo, hi = v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)
        v = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
    world = np.c_[v.astype(np.float64), np.ones(len(v))] @ obj.transform.T
    with np.errstate(all="ignore"):
        world = world[:, :3] / world[:, 3:]
    if not np.all(np.isfinite(world)) or np.abs(world).max() > MAX_COORDINATE:
        raise ValueError(f"{name}.transform: puts vertices outside +-{MAX_COORDINATE:g} in "
                         f"world space (up to {np.nanmax(np.abs(world)):g})")


def pack_scene(scene):
    """Concatenate the objects of a validated :class:`~rasterizer.scene.Scene`.

    Every mesh is checked first (:func:`check_mesh`), so no kernel reads out of bounds.
    """
    objs = scene.objects
    for o, obj in enumerate(objs):
        check_mesh(obj.mesh, f"scene.objects[{o}].mesh")
        check_world_bounds(obj, f"scene.objects[{o}]")
    n_obj = len(objs)
    verts, norms, uvs, vcols, vobj = [], [], [], [], []
    faces, fobj, flocal, fcols = [], [], [], []
    models = np.zeros((n_obj, 4, 4))
    normal_mats = np.zeros((n_obj, 3, 3))
    materials = np.zeros((n_obj, MATERIAL_WIDTH))
    modes = np.zeros((n_obj, MODE_WIDTH), np.int32)
    tex_levels = np.zeros((n_obj, 2, MAX_LEVELS, 3), np.int64)
    tex_params = np.zeros((n_obj, PARAM_WIDTH))
    texels = [np.zeros((1, 4), np.float32)]
    placed = {}                 # (texture, colour space) -> its levels' table rows
    tangents = []
    base = 0
    for o, obj in enumerate(objs):
        m = obj.mesh
        nv, nf = len(m.vertices), len(m.faces)
        verts.append(m.vertices)
        norms.append(m.normals)
        uvs.append(m.uv if m.uv is not None else np.zeros((nv, 2), np.float32))
        vcols.append(m.vertex_colors if m.vertex_colors is not None
                     else np.ones((nv, 3), np.float32))
        vobj.append(np.full(nv, o, np.int32))
        faces.append(m.faces + np.int32(base))
        fobj.append(np.full(nf, o, np.int32))
        flocal.append(np.arange(nf, dtype=np.int32))
        fcols.append(m.face_colors if m.face_colors is not None
                     else np.ones((nf, 3), np.float32))
        models[o] = obj.transform
        normal_mats[o] = obj.normal_matrix
        materials[o] = pack_material(obj.material)
        modes[o, MODE_SHADING] = SHADING_MODES[obj.shading]
        modes[o, MODE_ILLUMINATION] = ILLUMINATION_MODELS[obj.illumination]
        modes[o, MODE_TWO_SIDED] = obj.two_sided
        modes[o, MODE_CULL] = CULL_MODES[obj.cull]
        modes[o, MODE_COLORS] = ((VERTEX_COLORS if m.vertex_colors is not None else 0)
                                 | (FACE_COLORS if m.face_colors is not None else 0))
        mat = obj.material
        tex_params[o] = sampler_row(mat)
        for slot, tex, space in ((BASE_SLOT, mat.texture, mat.texture_color_space),
                                 (NORMAL_SLOT, mat.normal_texture, "linear")):
            if tex is None:
                continue
            key = (id(tex), space)
            if key not in placed:           # a texture shared by objects is stored once
                rows = []
                for level in tex.mipmaps(space):
                    rows.append((sum(len(t) for t in texels), level.shape[1], level.shape[0]))
                    texels.append(level.reshape(-1, 4))
                placed[key] = rows
            rows = placed[key]
            tex_levels[o, slot, :len(rows)] = rows
            tex_params[o, P_LEVELS if slot == BASE_SLOT else P_NORMAL_LEVELS] = len(rows)
        if mat.normal_texture is not None and m.uv is not None:
            tangents.append(compute_tangents(m.vertices, m.faces, m.normals, m.uv))
        else:
            tangents.append(np.zeros((nv, 4), np.float32))
        if m.uv is None:
            tex_params[o, P_LEVELS] = tex_params[o, P_NORMAL_LEVELS] = 0
        base += nv

    def cat(parts, shape, dtype):
        return (np.ascontiguousarray(np.concatenate(parts), dtype=dtype) if parts
                else np.zeros(shape, dtype))

    return PackedScene(
        vertices=cat(verts, (0, 3), np.float32),
        normals=cat(norms, (0, 3), np.float32),
        uv=cat(uvs, (0, 2), np.float32),
        vertex_colors=cat(vcols, (0, 3), np.float32),
        vertex_object=cat(vobj, (0,), np.int32),
        faces=cat(faces, (0, 3), np.int32),
        face_object=cat(fobj, (0,), np.int32),
        face_local=cat(flocal, (0,), np.int32),
        face_colors=cat(fcols, (0, 3), np.float32),
        models=models, normal_matrices=normal_mats, materials=materials, modes=modes,
        tex_levels=tex_levels, tex_params=tex_params,
        texels=np.ascontiguousarray(np.concatenate(texels), dtype=np.float32),
        tangents=cat(tangents, (0, 4), np.float32),
        color_spaces=[obj.material.texture_color_space for obj in objs],
        lights=pack_lights(scene.lights), light_objects=list(scene.lights),
        ambient=scene.ambient.copy(), background=scene.background.copy(),
        sources=_sources(objs), closed=None,
    )


def sampler_row(material):
    """A material's row of the per-object sampler array (levels left 0)."""
    row = np.zeros(PARAM_WIDTH)
    row[P_FILTER] = FILTERS[material.filter]
    row[P_WRAP_S], row[P_WRAP_T] = WRAPS[material.wrap[0]], WRAPS[material.wrap[1]]
    row[P_ANISOTROPY] = material.max_anisotropy
    row[P_ALPHA_MASK] = material.alpha_mode == "mask" and not _never_cut(material)
    row[P_CUTOFF] = material.alpha_cutoff
    row[P_NORMAL_SCALE] = material.normal_scale
    return row


def _never_cut(material):
    """Whether an alpha mask cannot discard anything: every texel's alpha is at least the
    cutoff (a lookup is a weighted mean of texels, so no lookup is below the smallest;
    the margin covers the rounding of the weights). Such an object is drawn as opaque,
    the same pixels without the masked objects' scalar raster path (an RGBA texture
    whose alpha is all 1, as many glTF files have, cost its shadow map 14x)."""
    tex = material.texture
    return tex is not None and tex.min_alpha() * (1.0 - 1e-12) >= material.alpha_cutoff


def _sources(objects):
    """Everything of the objects that packing copies and refresh_packed does not: the
    meshes and their arrays, the textures and their images (compared by identity)."""
    out = []
    for obj in objects:
        m, mat = obj.mesh, obj.material
        tex, ntex = mat.texture, mat.normal_texture
        out.append((m, m.vertices, m.faces, m.normals, m.uv, m.vertex_colors, m.face_colors,
                    tex, None if tex is None else tex.image, None if tex is None else tex.alpha,
                    ntex, None if ntex is None else ntex.image))
    return tuple(out)


def refresh_packed(packed, scene):
    """Bring a PackedScene up to date with ``scene`` without repacking its meshes.

    Copies what is cheap and may have changed (transforms, materials, modes, lights,
    ambient, background). Returns False, changing nothing, when anything packing copied
    is not what was packed: another object list, Mesh, mesh array (a new ``m.faces``
    array counts) or texture (then call :func:`pack_scene` again). Arrays modified in
    place are not detected (assign a new array instead).
    """
    old, new = packed.sources, _sources(scene.objects)
    if len(old) != len(new) or any(a is not b for was, now in zip(old, new)
                                   for a, b in zip(was, now)):
        return False
    if packed.color_spaces != [obj.material.texture_color_space for obj in scene.objects]:
        return False                # the texels themselves change
    for o, obj in enumerate(scene.objects):     # checked before anything changes
        check_world_bounds(obj, f"scene.objects[{o}]")
    for o, obj in enumerate(scene.objects):
        packed.models[o] = obj.transform
        packed.normal_matrices[o] = obj.normal_matrix
        packed.materials[o] = pack_material(obj.material)
        row = sampler_row(obj.material)
        row[P_LEVELS:] = packed.tex_params[o, P_LEVELS:]
        packed.tex_params[o] = row
        packed.modes[o, MODE_SHADING] = SHADING_MODES[obj.shading]
        packed.modes[o, MODE_ILLUMINATION] = ILLUMINATION_MODELS[obj.illumination]
        packed.modes[o, MODE_TWO_SIDED] = obj.two_sided
        packed.modes[o, MODE_CULL] = CULL_MODES[obj.cull]
    packed.lights = pack_lights(scene.lights)
    packed.light_objects = list(scene.lights)
    packed.ambient = scene.ambient.copy()
    packed.background = scene.background.copy()
    return True
