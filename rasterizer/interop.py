"""Conversions from trimesh objects (never a hand-written loader).

- ``TextureVisuals`` (UV + image) -> a textured Material; ``ColorVisuals`` -> vertex or
  face colours (see ``Mesh.from_trimesh``).
- ``SimpleMaterial`` (OBJ/MTL): diffuse -> kd, ambient -> ka, specular -> ks,
  glossiness -> shininess, image -> texture. An exponent below 1 (``Ns 0``, which MeshLab
  writes for "no highlight") means no specular term, as pyrender and Blender show it.
- ``PBRMaterial`` (glTF): baseColorFactor -> kd, baseColorTexture -> texture (RGBA, marked
  sRGB as glTF requires), alphaMode MASK / alphaCutoff -> alpha_mode "mask" / alpha_cutoff
  with the texture's alpha times baseColorFactor's (a factor with no texture is ignored;
  BLEND is drawn opaque), normalTexture (and its scale) -> normal_texture / normal_scale,
  doubleSided -> two_sided. trimesh drops glTF samplers, so ``load_trimesh`` reads them
  from the file itself: the base colour texture's wrapS / wrapT (REPEAT, CLAMP_TO_EDGE,
  MIRRORED_REPEAT) -> wrap, its minFilter (NEAREST, LINEAR, or a mipmapped one) -> filter
  "nearest", "bilinear" or "trilinear".
- ``trimesh.Scene``: one Object per instance in its graph, with the graph's transform, and
  its camera when it has one.

trimesh fills in what a file does not say: grey (102, 102, 102) diffuse, ambient and
specular, glossiness 1, and for a mesh with UVs but no material a uniform 2x2 grey image
(``trimesh.visual.material.empty_material``). Those defaults are read as "not given", so
an OBJ without MTL renders with our defaults (kd 0.8, no specular) instead of dark grey, and
a texture is shown as it is (kd 1) unless the file gives a diffuse colour.
"""

import logging
import warnings

import numpy as np

from rasterizer.camera import Camera
from rasterizer.scene import Mesh, Object
from shading.materials import MAX_SHININESS, Material
from shading.textures import Texture

__all__ = ["load_trimesh", "from_trimesh", "material_fields", "object_from_trimesh", "objects_from_trimesh_scene",
           "camera_from_trimesh_scene", "material_from_trimesh"]


class _ImageFailures(logging.Handler):
    """Collects trimesh's (DEBUG-level) reports of texture images it could not load."""

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.missing = []

    def emit(self, record):
        if "failed to load image" in record.getMessage():
            exc = record.exc_info[1] if record.exc_info else None
            self.missing.append(str(exc) if exc else "unknown file")


def load_trimesh(path, force=None):
    """``trimesh.load`` that warns when a material names a texture image that cannot be
    loaded (trimesh itself only logs it at DEBUG level and renders untextured), and when
    the file holds no triangles at all."""
    import trimesh
    logger = logging.getLogger("trimesh")
    handler, level = _ImageFailures(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG)
    try:
        loaded = trimesh.load(path, force=force)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    if str(path).lower().endswith((".gltf", ".glb")):
        _attach_samplers(loaded, path)
    for name in handler.missing:
        warnings.warn(f"{path}: its material names a texture image that could not be loaded "
                      f"({name!r}); rendering with the material's colour", stacklevel=2)
    geometry = loaded.geometry.values() if isinstance(loaded, trimesh.Scene) else [loaded]
    if sum(len(getattr(g, "faces", ())) for g in geometry) == 0:
        # trimesh reads a file that is not a mesh (or whose faces use NaN vertices, which
        # it drops) as an empty mesh, and says nothing
        warnings.warn(f"{path}: contains no triangles (not a mesh file, or every face was "
                      "dropped, e.g. for NaN vertices); it renders as background",
                      stacklevel=2)
    return loaded


#: glTF sampler codes (WebGL enums).
_GLTF_WRAPS = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
_GLTF_MIN_FILTERS = {9728: "nearest", 9729: "bilinear", 9984: "trilinear", 9985: "trilinear",
                     9986: "trilinear", 9987: "trilinear"}


def gltf_json(path):
    """The JSON document of a .gltf or .glb file (None if it cannot be read)."""
    import json
    import struct
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        if data[:4] == b"glTF":                     # binary: header, then the JSON chunk
            length, kind = struct.unpack_from("<II", data, 12)
            if kind != 0x4E4F534A:
                return None
            return json.loads(data[20:20 + length])
        return json.loads(data)
    except (OSError, ValueError, struct.error):
        return None


def _attach_samplers(loaded, path):
    """Give each PBRMaterial of a loaded glTF the sampler settings of its base colour
    texture (``_rasterizer_sampler``: Material keywords), matched by material name."""
    import trimesh
    doc = gltf_json(path)
    if not doc:
        return
    by_name = {}
    for mat in doc.get("materials", []):
        if not isinstance(mat, dict):
            continue
        keys = {}
        normal = mat.get("normalTexture")
        if isinstance(normal, dict) and isinstance(normal.get("scale"), (int, float)):
            keys["normal_scale"] = float(normal["scale"])
        ref = mat.get("pbrMetallicRoughness", {}).get("baseColorTexture")
        try:
            sampler = doc["samplers"][doc["textures"][ref["index"]]["sampler"]]
        except (KeyError, IndexError, TypeError):
            sampler = {}
        wrap = (_GLTF_WRAPS.get(sampler.get("wrapS", 10497), "repeat"),
                _GLTF_WRAPS.get(sampler.get("wrapT", 10497), "repeat"))
        if wrap != ("repeat", "repeat"):
            keys["wrap"] = wrap
        if sampler.get("minFilter") in _GLTF_MIN_FILTERS:
            keys["filter"] = _GLTF_MIN_FILTERS[sampler["minFilter"]]
        by_name[mat.get("name")] = keys
    geometry = loaded.geometry.values() if isinstance(loaded, trimesh.Scene) else [loaded]
    for g in geometry:
        mat = getattr(getattr(g, "visual", None), "material", None)
        if isinstance(mat, trimesh.visual.material.PBRMaterial) and mat.name in by_name:
            mat._rasterizer_sampler = by_name[mat.name]


def _unit(color):
    """trimesh colours are uint8 RGBA (or floats): -> float channels in [0, 1] (RGB above
    1 means 0..255)."""
    c = np.asarray(color, dtype=np.float64).reshape(-1)
    return c / 255.0 if np.asarray(color).dtype.kind in "ui" or c[:3].max() > 1.0 else c


def _rgb(color):
    return _unit(color)[:3]


def _is_placeholder(image):
    """trimesh's stand-in texture for a mesh with UVs but no material: tiny and uniform."""
    arr = np.asarray(image)
    return arr.shape[0] <= 2 and arr.shape[1] <= 2 and bool(np.all(arr == arr.reshape(-1, arr.shape[-1])[0]))


def material_from_trimesh(visual, name="mesh"):
    """(Material, two_sided or None) for a trimesh visual."""
    fields, two_sided = material_fields(visual, name)
    return Material(**fields), two_sided


def material_fields(visual, name="mesh"):
    """What a trimesh visual's material says, as Material keywords (only those the file
    gives: a scene file's own material keys override them one by one), and its
    doubleSided (None when the file does not say)."""
    import trimesh
    if not isinstance(visual, trimesh.visual.TextureVisuals):
        return {}, None
    mat = visual.material
    has_uv = visual.uv is not None and len(visual.uv) > 0
    if isinstance(mat, trimesh.visual.material.PBRMaterial):
        kd = _rgb(mat.baseColorFactor) if mat.baseColorFactor is not None else np.full(3, 0.8)
        image = mat.baseColorTexture
        two_sided = bool(mat.doubleSided) if mat.doubleSided is not None else None
        result = dict(diffuse=kd)
        result.update(getattr(mat, "_rasterizer_sampler", {}))   # (load_trimesh)
        if image is not None:
            result["texture_color_space"] = "srgb"      # glTF: base colour is sRGB
        alpha_factor = 1.0
        if str(mat.alphaMode).upper() == "MASK":
            result["alpha_mode"] = "mask"
            if mat.alphaCutoff is not None:
                result["alpha_cutoff"] = float(mat.alphaCutoff)
            if mat.baseColorFactor is not None and len(mat.baseColorFactor) == 4:
                alpha_factor = _unit(mat.baseColorFactor)[3]
        normal_image = getattr(mat, "normalTexture", None)
        if normal_image is not None and has_uv:
            result["normal_texture"] = Texture(np.asarray(normal_image.convert("RGB")))

    else:
        from trimesh.visual.color import DEFAULT_COLOR
        image = getattr(mat, "image", None)
        if image is not None and _is_placeholder(image):
            image = None
        two_sided = None
        alpha_factor = 1.0

        def given(color):
            return color is not None and not np.array_equal(np.asarray(color), DEFAULT_COLOR)

        result = {}
        if given(mat.diffuse):
            result["diffuse"] = _rgb(mat.diffuse)
        elif image is not None:
            result["diffuse"] = 1.0
        if given(mat.ambient):
            result["ambient"] = _rgb(mat.ambient)
        if given(mat.specular):
            result["specular"] = _rgb(mat.specular)
            gloss = getattr(mat, "glossiness", None)
            if gloss is not None and np.isfinite(gloss) and gloss >= 1:
                result["shininess"] = min(float(gloss), MAX_SHININESS)
            elif gloss is not None and np.isfinite(gloss) and 0 <= gloss < 1:
                # MeshLab and many exporters write Ns 0 for "no highlight"; pyrender (via
                # trimesh's roughness 1) and Blender show none. alpha = 0 would make the
                # specular term ks on every lit pixel: drop it instead.
                result["specular"] = 0.0
    if image is not None:
        if not has_uv:
            warnings.warn(f"{name}: has a texture image but no UV coordinates; "
                          "rendering it untextured", stacklevel=3)
        else:
            keep_alpha = "A" in image.getbands() or image.mode == "P"
            texture = Texture(np.asarray(image.convert("RGBA" if keep_alpha else "RGB")))
            if alpha_factor < 1.0:          # glTF: alpha = baseColorFactor's * the texel's
                texture.alpha = (texture.alpha * np.float32(alpha_factor)).astype(np.float32)
            result["texture"] = texture
    return result, two_sided


def from_trimesh(tm, name="mesh"):
    """The one conversion of a ``trimesh.Trimesh`` (``Object(tm)``, :func:`object_from_trimesh`
    and scene files all use it): (Mesh, material keywords, two_sided or None). A texture
    is kept only where the mesh has UVs."""
    mesh = Mesh.from_trimesh(tm)
    fields, two_sided = material_fields(tm.visual, name)
    if mesh.uv is None:
        fields.pop("texture", None)
        fields.pop("normal_texture", None)
    return mesh, fields, two_sided


def object_from_trimesh(tm, transform=None, name=None, **options):
    """An Object from a ``trimesh.Trimesh``, its material and texture converted
    (``Object(tm, ...)`` does the same).

    ``options`` are Object keywords (shading, illumination, two_sided, cull, material).
    """
    return Object(tm, transform=transform, name=name, **options)


def objects_from_trimesh_scene(tscene, **options):
    """One Object per geometry instance of a ``trimesh.Scene``, graph transforms applied,
    ordered by node name (trimesh does not keep a file's node order); Trimesh geometry
    only, point clouds and paths are skipped."""
    import trimesh
    objects = []
    for node in sorted(tscene.graph.nodes_geometry, key=str):
        transform, geom_name = tscene.graph[node]
        geom = tscene.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        objects.append(object_from_trimesh(geom, transform=np.asarray(transform, float),
                                           name=str(node), **dict(options)))
    return objects


def camera_from_trimesh_scene(tscene):
    """The scene's own camera (trimesh cameras look down -Z, as ours; its vertical field of
    view is kept, the aspect ratio follows the image), or None."""
    if not tscene.has_camera:
        return None
    cam = tscene.camera
    pose = np.asarray(tscene.camera_transform, float)
    _, fov_y = cam.fov
    near = float(getattr(cam, "z_near", 0.01) or 0.01)
    far = float(getattr(cam, "z_far", 1000.0) or 1000.0)
    return Camera(pose, near=near, far=far, fov_y_deg=float(fov_y))
