"""The scene model: meshes, objects (a mesh placed in the world with a material and a
shading mode) and the scene (camera, lights, ambient light, objects, background).

Every constructor validates its input and raises ``TypeError``/``ValueError`` naming the
field and the bad value, so the renderers can assume clean arrays.
"""

import hashlib
import os
from pathlib import Path

import numpy as np

from shading._validate import (MAX_COORDINATE, as_bool, as_choice, as_finite_array,
                               as_model_matrix, as_rgb)
from rasterizer.camera import Camera
from shading.lights import DirectionalLight, PointLight, SpotLight
from shading.materials import CULL_MODES, ILLUMINATION_MODELS, SHADING_MODES, Material

__all__ = ["Mesh", "Object", "Scene", "default_scene", "default_meshes", "bounding_sphere",
           "world_vertices", "MAX_UV", "DEFAULT_PRIMITIVES", "DEFAULT_MESHES_FILE"]

#: Largest |u| or |v| accepted: u * texture width must stay exact in float32 and far from
#: the int64 limit of the texel index.
MAX_UV = 1e6


def _colors(value, name, count):
    """Vertex or face colours: (N, 3|4) uint8 0..255 or float 0..1 -> (N, 3) float32."""
    arr = np.asarray(value)
    if arr.ndim != 2 or arr.shape[0] != count or arr.shape[1] not in (3, 4):
        raise ValueError(f"{name}: must have shape ({count}, 3) or ({count}, 4), got shape {arr.shape}")
    arr = arr[:, :3]
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / np.float32(255.0)
    arr = as_finite_array(arr, name, (count, 3))
    if arr.size and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(f"{name}: float colours must be in [0, 1], got range "
                         f"[{arr.min():g}, {arr.max():g}]")
    return arr.astype(np.float32)


class Mesh:
    """Triangle geometry with optional per-vertex normals, UVs and colours.

    Parameters
    ----------
    vertices : (V, 3) array_like
        Model-space positions; stored as float32.
    faces : (F, 3) array_like of int
        Vertex indices, counter-clockwise seen from the front; stored as int32.
    normals : (V, 3) array_like, optional
        Vertex normals (normalised on construction). Default: trimesh's ``vertex_normals``.
    uv : (V, 2) array_like, optional
        Texture coordinates, (0, 0) = bottom-left of the image.
    vertex_colors, face_colors : (V|F, 3 or 4) array_like, optional
        uint8 0..255 or float 0..1; alpha is ignored. They multiply ``kd`` and ``ka``.
    """

    __slots__ = ("vertices", "faces", "normals", "uv", "vertex_colors", "face_colors",
                 "_closed")

    def __init__(self, vertices, faces, normals=None, uv=None, vertex_colors=None,
                 face_colors=None):
        v = as_finite_array(vertices, "Mesh.vertices", (-1, 3))
        if v.size and np.abs(v).max() > MAX_COORDINATE:
            raise ValueError(f"Mesh.vertices: coordinates must be within +-{MAX_COORDINATE:g}, "
                             f"got {np.abs(v).max():g}")
        try:
            f = np.asarray(faces)
        except (TypeError, ValueError):
            raise TypeError(f"Mesh.faces: must be an integer array, got {faces!r}") from None
        if f.size == 0:
            f = f.reshape(0, 3)
        if f.dtype.kind not in "iu":
            if f.dtype.kind == "f" and np.all(np.isfinite(f)) and np.all(f == np.round(f)):
                f = f.astype(np.int64)
            else:
                raise TypeError(f"Mesh.faces: must be integers, got dtype {f.dtype}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"Mesh.faces: must have shape (F, 3), got shape {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            bad = int(f.min()) if f.min() < 0 else int(f.max())
            raise ValueError(f"Mesh.faces: index {bad} out of range for {len(v)} vertices")
        self.vertices = np.ascontiguousarray(v, dtype=np.float32)
        self.faces = np.ascontiguousarray(f, dtype=np.int32)
        if normals is None:
            normals = self._trimesh_normals()
        n = as_finite_array(normals, "Mesh.normals", (len(v), 3))
        length = np.linalg.norm(n, axis=1, keepdims=True)
        self.normals = np.ascontiguousarray(
            np.divide(n, length, out=np.zeros_like(n), where=length > 0), dtype=np.float32)
        if uv is not None:
            uv = as_finite_array(uv, "Mesh.uv", (len(v), 2))
            if uv.size and np.abs(uv).max() > MAX_UV:
                raise ValueError(f"Mesh.uv: coordinates must be within +-{MAX_UV:g} "
                                 f"(texture repeats), got {np.abs(uv).max():g}")
            uv = np.ascontiguousarray(uv, dtype=np.float32)
        self.uv = uv
        self.vertex_colors = (None if vertex_colors is None
                              else _colors(vertex_colors, "Mesh.vertex_colors", len(v)))
        self.face_colors = (None if face_colors is None
                            else _colors(face_colors, "Mesh.face_colors", len(f)))

    def closed_orientation(self):
        """Whether the faces bound a solid: +1 when they form a closed surface (every edge
        shared by exactly two faces, in opposite directions: trimesh's watertight and
        winding tests, on the faces with vertices at the same position merged, so that a
        mesh split along its UV or normal seams still counts) enclosing a positive volume
        (counter-clockwise seen from outside), -1 when wound inward, 0 when open or flat.
        Computed once per content of ``vertices`` and ``faces``."""
        h = hashlib.blake2b(digest_size=16)
        h.update(memoryview(np.ascontiguousarray(self.faces)).cast("B"))
        h.update(memoryview(np.ascontiguousarray(self.vertices)).cast("B"))
        key = h.digest()
        cached = getattr(self, "_closed", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        result = 0
        f = self.faces
        if len(f) >= 4:
            import trimesh
            watertight, consistent = trimesh.graph.is_watertight(
                f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2))
            if not (watertight and consistent):
                # Seam vertices share a position exactly: rasterized, their edges snap to
                # the same points, so the surface is as closed as if they were one vertex.
                # (Merged only when the faces as indexed are open: np.unique costs ~100 ms
                # on 50k vertices, the test as indexed a few.)
                _, same = np.unique(self.vertices, axis=0, return_inverse=True)
                merged = same.reshape(-1)[f]
                watertight, consistent = trimesh.graph.is_watertight(
                    merged[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2))
            if watertight and consistent:
                v = self.vertices.astype(np.float64)
                a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
                volume = np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0
                result = 1 if volume > 0 else -1 if volume < 0 else 0
        self._closed = (key, result)
        return result

    def _trimesh_normals(self):
        if len(self.faces) == 0:
            return np.zeros((len(self.vertices), 3))
        import trimesh
        tm = trimesh.Trimesh(self.vertices.astype(np.float64), self.faces, process=False)
        return np.asarray(tm.vertex_normals)

    @classmethod
    def from_trimesh(cls, tm):
        """Convert a ``trimesh.Trimesh``: geometry, its vertex normals (the file's own when
        it had them, else computed by trimesh), UVs and vertex/face colours."""
        import trimesh
        if not isinstance(tm, trimesh.Trimesh):
            raise TypeError(f"Mesh.from_trimesh: expected trimesh.Trimesh, got {type(tm).__name__}")
        uv = vertex_colors = face_colors = None
        visual = tm.visual
        if isinstance(visual, trimesh.visual.TextureVisuals):
            if visual.uv is not None and len(visual.uv) == len(tm.vertices):
                uv = np.asarray(visual.uv)
        elif isinstance(visual, trimesh.visual.ColorVisuals):
            if visual.kind == "vertex":
                vertex_colors = np.asarray(visual.vertex_colors)
            elif visual.kind == "face":
                face_colors = np.asarray(visual.face_colors)
        normals = np.asarray(tm.vertex_normals) if len(tm.faces) else None
        return cls(np.asarray(tm.vertices), np.asarray(tm.faces), normals=normals, uv=uv,
                   vertex_colors=vertex_colors, face_colors=face_colors)

    @classmethod
    def load(cls, path):
        """Load a mesh file (OBJ, PLY, STL, GLB, OFF...) through trimesh."""
        return cls.from_trimesh(_load_trimesh(path))

    @property
    def triangle_count(self):
        return len(self.faces)

    def __repr__(self):
        extras = [k for k in ("uv", "vertex_colors", "face_colors") if getattr(self, k) is not None]
        more = (", " + ", ".join(extras)) if extras else ""
        return f"Mesh(vertices={len(self.vertices)}, faces={len(self.faces)}{more})"


def _load_trimesh(path):
    import trimesh

    from rasterizer.interop import load_trimesh
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: mesh file not found")
    try:
        tm = load_trimesh(path, force="mesh")
    except Exception as exc:  # trimesh raises many exception types for bad files
        raise ValueError(f"{path}: cannot load mesh: {exc}") from None
    if not isinstance(tm, trimesh.Trimesh):
        raise ValueError(f"{path}: contains no triangle mesh")
    return tm


class Object:
    """A mesh placed in the world, with a material and a shading mode.

    Parameters
    ----------
    mesh : Mesh or trimesh.Trimesh
    material : Material, optional
        Default ``Material()``; for a trimesh, its own material converted
        (``rasterizer.interop``).
    transform : (4, 4) array_like, optional
        Model-to-world matrix (invertible, entries and inverse scales within
        ``shading._validate.MAX_COORDINATE``); identity by default.
    shading : {"flat", "gouraud", "phong", "unlit"}
    illumination : {"phong", "blinn-phong"}
    two_sided : bool, optional
        Flip normals toward the viewer where ``n.v < 0`` before lighting. Default: a
        trimesh's own ``doubleSided`` (glTF) where it has one, else False.
    cull : {"none", "back"}
        ``"back"`` skips triangles that are clockwise on screen (seen from behind).
    name : str, optional
    """

    __slots__ = ("mesh", "material", "transform", "shading", "illumination", "two_sided",
                 "cull", "name")

    def __init__(self, mesh, material=None, transform=None, shading="phong",
                 illumination="phong", two_sided=None, cull="none", name=None):
        if not isinstance(mesh, Mesh):
            import trimesh
            if not isinstance(mesh, trimesh.Trimesh):
                raise TypeError(f"Object.mesh: must be a Mesh or trimesh.Trimesh, "
                                f"got {type(mesh).__name__}")
            from rasterizer.interop import from_trimesh
            mesh, fields, file_two_sided = from_trimesh(mesh, name or "Object.mesh")
            if material is None:
                material = Material(**fields)
            if two_sided is None:
                two_sided = file_two_sided
        if two_sided is None:
            two_sided = False
        if material is None:
            material = Material()
        if not isinstance(material, Material):
            raise TypeError(f"Object.material: must be a Material, got {type(material).__name__}")
        self.mesh = mesh
        self.material = material
        self.transform = np.eye(4) if transform is None else as_model_matrix(transform, "Object.transform")
        self.shading = as_choice(shading, "Object.shading", tuple(SHADING_MODES))
        self.illumination = as_choice(illumination, "Object.illumination",
                                      tuple(ILLUMINATION_MODELS))
        self.two_sided = as_bool(two_sided, "Object.two_sided")
        self.cull = as_choice(cull, "Object.cull", tuple(CULL_MODES))
        for key in ("texture", "normal_texture"):
            if getattr(material, key) is not None and mesh.uv is None:
                raise ValueError(f"Object.material.{key}: the mesh has no UV coordinates, "
                                 "so the texture cannot be mapped")
        self.name = name

    @property
    def normal_matrix(self):
        """(3, 3) float64 inverse-transpose of the model matrix's linear part."""
        return np.linalg.inv(self.transform[:3, :3]).T

    def __repr__(self):
        name = f"{self.name!r}, " if self.name else ""
        return (f"Object({name}{self.mesh!r}, shading={self.shading!r}, "
                f"illumination={self.illumination!r})")


class Scene:
    """Everything one render needs besides the image size.

    Parameters
    ----------
    camera : Camera
    lights : sequence of PointLight / DirectionalLight / SpotLight
    ambient : float or (3,) array_like
        Scene ambient intensity ``Ia`` (default 0.1).
    objects : sequence of Object
        Drawn in this order; on an exact depth tie the earlier object wins.
    background : float or (3,) array_like
        RGB in [0, 1] where no surface is visible.
    """

    __slots__ = ("camera", "lights", "ambient", "objects", "background")

    def __init__(self, camera, lights=(), ambient=0.1, objects=(), background=(0.0, 0.0, 0.0)):
        if not isinstance(camera, Camera):
            raise TypeError(f"Scene.camera: must be a Camera, got {type(camera).__name__}")
        self.camera = camera
        self.lights = list(lights)
        for i, light in enumerate(self.lights):
            if not isinstance(light, (PointLight, DirectionalLight, SpotLight)):
                raise TypeError(f"Scene.lights[{i}]: must be a PointLight, DirectionalLight or "
                                f"SpotLight, got {type(light).__name__}")
        self.ambient = as_rgb(ambient, "Scene.ambient")
        self.objects = list(objects)
        for i, obj in enumerate(self.objects):
            if not isinstance(obj, Object):
                raise TypeError(f"Scene.objects[{i}]: must be an Object, got {type(obj).__name__}")
        self.background = as_rgb(background, "Scene.background", maximum=1.0)

    @property
    def triangle_count(self):
        return sum(o.mesh.triangle_count for o in self.objects)

    def bounding_sphere(self):
        """(centre, radius) of the world-space bounding box of all objects' vertices."""
        return bounding_sphere(self.objects)

    def __repr__(self):
        return (f"Scene({len(self.objects)} objects, {self.triangle_count} triangles, "
                f"{len(self.lights)} lights, camera={self.camera!r})")


def world_vertices(objects):
    """(N, 3) float64: every vertex of ``objects`` in world space."""
    pts = [(np.c_[o.mesh.vertices, np.ones(len(o.mesh.vertices))] @ o.transform.T)[:, :3]
           for o in objects if len(o.mesh.vertices)]
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def bounding_sphere(objects):
    """(centre (3,), radius) around the world-space vertices of ``objects`` (centre of their
    bounding box; radius at least 1e-6). Unit sphere at the origin when there are none."""
    pts = world_vertices(objects)
    if not len(pts):
        return np.zeros(3), 1.0
    centre = (pts.min(0) + pts.max(0)) / 2
    return centre, max(float(np.linalg.norm(pts - centre, axis=1).max()), 1e-6)


#: The built-in scene's meshes: trimesh.creation calls (function, keywords) by name.
DEFAULT_PRIMITIVES = {
    "floor": ("box", {"extents": (8.0, 0.1, 8.0)}),
    "sphere": ("icosphere", {"subdivisions": 4, "radius": 0.8}),
    "torus": ("torus", {"major_radius": 0.6, "minor_radius": 0.22, "major_sections": 48,
                        "minor_sections": 24}),
    "cube": ("box", {"extents": (0.8, 0.8, 0.8)}),
}
#: What trimesh builds for them, stored with the package (74 kB), so the built-in scene
#: needs no trimesh import (0.5 s of a 1.3 s warm start to the first frame). Written by
#: ``default_meshes(rebuild=True)``; tests/test_scene.py checks it still matches trimesh.
DEFAULT_MESHES_FILE = Path(__file__).with_name("data") / "default_scene.npz"


def default_meshes(rebuild=False):
    """The built-in scene's meshes, name -> (vertices (V, 3) float64, faces (F, 3) int32,
    vertex normals (V, 3) float64) as ``trimesh.creation`` makes them (``rebuild=True``:
    made now, and written to ``DEFAULT_MESHES_FILE``; else read from it, or made when the
    file is missing)."""
    if not rebuild and DEFAULT_MESHES_FILE.is_file():
        with np.load(DEFAULT_MESHES_FILE) as data:
            return {name: (data[f"{name}_vertices"], data[f"{name}_faces"],
                           data[f"{name}_normals"]) for name in DEFAULT_PRIMITIVES}
    import trimesh.creation as tc
    meshes = {}
    for name, (function, keywords) in DEFAULT_PRIMITIVES.items():
        tm = getattr(tc, function)(**keywords)
        meshes[name] = (np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int32),
                        np.asarray(tm.vertex_normals, np.float64))
    if rebuild:
        DEFAULT_MESHES_FILE.parent.mkdir(exist_ok=True)
        np.savez_compressed(DEFAULT_MESHES_FILE, **{
            f"{name}_{field}": array for name, arrays in meshes.items()
            for field, array in zip(("vertices", "faces", "normals"), arrays)})
    return meshes


def default_scene():
    """The built-in scene: primitives only, so it renders on a fresh machine.

    A glossy red sphere (Phong), a gold torus (Blinn-Phong), a flat-shaded blue box and a
    grey floor, under one point light and one directional light.
    """
    mesh = {name: Mesh(v, f, normals=n) for name, (v, f, n) in default_meshes().items()}

    def place(x, y, z, rot_x_deg=0.0):
        m = np.eye(4)
        a = np.radians(rot_x_deg)
        m[1:3, 1:3] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        m[:3, 3] = (x, y, z)
        return m

    objects = [
        Object(mesh["floor"], Material(diffuse=0.7), place(0, -0.05, 0), shading="flat"),
        Object(mesh["sphere"], Material(diffuse=(0.8, 0.15, 0.1), specular=0.6, shininess=60),
               place(-1.2, 0.8, 0.0), shading="phong"),
        Object(mesh["torus"], Material(diffuse=(0.85, 0.65, 0.2), specular=0.5, shininess=40),
               place(0.9, 0.6, 0.6, rot_x_deg=60), shading="phong", illumination="blinn-phong"),
        Object(mesh["cube"], Material(diffuse=(0.2, 0.35, 0.85), specular=0.2, shininess=16),
               place(0.6, 0.4, -1.2), shading="flat"),
    ]
    lights = [PointLight((3.0, 5.0, 4.0), 0.7), DirectionalLight((-0.3, -1.0, -0.5), 0.35)]
    camera = Camera.look_at(eye=(0.0, 2.6, 5.2), target=(0.0, 0.5, 0.0), fov_y_deg=40,
                            near=0.1, far=50.0)
    return Scene(camera, lights, ambient=0.12, objects=objects, background=(0.9, 0.93, 0.97))
