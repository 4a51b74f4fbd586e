"""Benchmark scenes: the classic meshes framed to fill most of the image."""

import functools
from pathlib import Path

import numpy as np

import rasterizer as rz

MESH_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "meshes"
MESHES = ("bunny", "teapot", "teddy", "dragon")


def framed_camera(vertices, width, height, fill=0.9, direction=(0.3, 0.25, 1.0)):
    """A camera looking at the mesh's bounding sphere so that it fills ``fill`` of the
    image's smaller dimension."""
    pts = np.asarray(vertices, np.float64)
    centre = (pts.min(0) + pts.max(0)) / 2
    radius = np.linalg.norm(pts - centre, axis=1).max()
    fov = 40.0
    half = np.radians(fov / 2)
    if width < height:          # fit the narrower horizontal field instead
        half = np.arctan(np.tan(half) * width / height)
    dist = radius / np.sin(half * fill)
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    return rz.Camera.look_at(centre + d * dist, centre, fov_y_deg=fov, near=dist * 0.2,
                             far=dist * 2.0)


@functools.lru_cache(maxsize=None)
def load_mesh(name, subdivisions=0):
    """A shared mesh as a rasterizer Mesh (None when ../shared/meshes is absent)."""
    import trimesh
    path = MESH_DIR / f"{name}.obj"
    if not path.exists():
        return None
    tm = trimesh.load(path, force="mesh")
    for _ in range(subdivisions):
        tm = tm.subdivide()
    return rz.Mesh.from_trimesh(tm)


def mesh_scene(mesh, shading, width, height, n_lights=1):
    """One object in the given shading mode, Phong illumination, ``n_lights`` lights."""
    obj = rz.Object(mesh, rz.Material(diffuse=(0.8, 0.7, 0.6), specular=0.4, shininess=32),
                    shading=shading)
    lights = [rz.PointLight((5.0 * np.cos(k), 5.0, 5.0 * np.sin(k) + 3.0), 0.8 / n_lights + 0.1)
              for k in range(n_lights)]
    return rz.Scene(framed_camera(mesh.vertices, width, height), lights, 0.1, [obj],
                    background=(0.1, 0.1, 0.1))


@functools.lru_cache(maxsize=None)
def icosphere(subdivisions):
    """A unit icosphere: 20 * 4**subdivisions triangles (1,280 at 3 ... 5.2M at 9)."""
    import trimesh
    return rz.Mesh.from_trimesh(trimesh.creation.icosphere(subdivisions=subdivisions))


@functools.lru_cache(maxsize=None)
def textured_head():
    """The textured head with its diffuse map, or None when ../shared/meshes is absent."""
    import trimesh
    path = MESH_DIR / "african_head" / "african_head.obj"
    if not path.exists():
        return None
    mesh = rz.Mesh.from_trimesh(trimesh.load(path, force="mesh"))
    return mesh, rz.Texture(path.parent / "african_head_diffuse.tga")


def textured_scene(width, height):
    head = textured_head()
    if head is None:
        return None
    mesh, texture = head
    obj = rz.Object(mesh, rz.Material(diffuse=1.0, specular=0.3, shininess=20, texture=texture),
                    shading="phong")
    return rz.Scene(framed_camera(mesh.vertices, width, height), [rz.PointLight((3, 3, 5), 0.9)],
                    0.1, [obj], background=(0.1, 0.1, 0.1))


@functools.lru_cache(maxsize=None)
def checker_texture(size=1024, square=16):
    """A black-and-white checkerboard texture, ``square`` texels per square."""
    cells = (np.indices((size, size)) // square).sum(axis=0) % 2
    return rz.Texture(np.repeat(cells[:, :, None], 3, axis=2).astype(np.float32))


def checker_plane_scene(filter, width, height, repeats=16):
    """A ground plane 200 units deep under a low camera, the checkerboard repeated
    ``repeats`` times: minified from a few texels per pixel to thousands at the horizon
    (the case mipmaps and anisotropic filtering exist for)."""
    v = np.array([[-100, 0, 10], [100, 0, 10], [100, 0, -190], [-100, 0, -190]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * repeats
    mesh = rz.Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 1.0, 0], (4, 1)), uv=uv)
    mat = rz.Material(diffuse=1.0, texture=checker_texture(), filter=filter)
    camera = rz.Camera.look_at((0, 1.5, 4), (0, 0.5, -20), (0, 1, 0), fov_y_deg=50, near=0.1,
                               far=400)
    return rz.Scene(camera, [rz.DirectionalLight((0.2, -1, -0.3), 0.9)], 0.1,
                    [rz.Object(mesh, mat, shading="phong")], background=(0.6, 0.7, 0.9))


def textured_filter_scene(filter, width, height):
    """The textured head (``textured_scene``) with the given texture filter, or None."""
    scene = textured_scene(width, height)
    if scene is None:
        return None
    scene.objects[0].material.filter = filter
    return scene
