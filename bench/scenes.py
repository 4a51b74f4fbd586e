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
