"""The benchmark scenarios, shared by the pytest-benchmark suite and ``bench.report``.

A scenario is a scene at a size, in a family (``meshes``, ``triangles``, ``pixels``,
``shading``, ``lights``) with a value on that family's axis (triangle count, pixel count,
or a label).
"""

from collections import namedtuple

from bench.scenes import MESHES, icosphere, load_mesh, mesh_scene, textured_scene

Scenario = namedtuple("Scenario", "group family axis scene width height gl_ok")

FAMILIES = ("meshes", "triangles", "pixels", "shading", "lights")
PIXEL_SIZES = [(256, 256), (512, 512), (1024, 1024), (1920, 1080), (3840, 2160)]


def meshes():
    for name in MESHES:
        mesh = load_mesh(name)
        if mesh is None:
            continue
        for mode in ("flat", "gouraud", "phong"):
            for w, h in [(512, 512), (1920, 1080)]:
                yield Scenario(f"{name} {mode} {w}x{h}", "meshes", f"{name} {mode}",
                               mesh_scene(mesh, mode, w, h), w, h, True)


def triangles(large=False):
    """The same object (a sphere) from 1,280 to 1.3M triangles (5.2M with ``large``)."""
    for level in range(3, 10 if large else 9):
        mesh = icosphere(level)
        n = len(mesh.faces)
        yield Scenario(f"sphere {n} triangles phong 1920x1080", "triangles", n,
                       mesh_scene(mesh, "phong", 1920, 1080), 1920, 1080, True)


def pixels(large=False):
    mesh = load_mesh("teapot")
    if mesh is None:
        return
    for w, h in PIXEL_SIZES:
        yield Scenario(f"teapot phong {w}x{h}", "pixels", w * h, mesh_scene(mesh, "phong", w, h),
                       w, h, True)


def shading(large=False):
    mesh = load_mesh("bunny")
    if mesh is None:
        return
    for mode in ("unlit", "flat", "gouraud", "phong"):
        yield Scenario(f"bunny {mode} 1920x1080", "shading", mode,
                       mesh_scene(mesh, mode, 1920, 1080), 1920, 1080, mode != "unlit")
    scene = textured_scene(1920, 1080)
    if scene is not None:
        yield Scenario("head textured phong 1920x1080", "shading", "textured", scene, 1920,
                       1080, False)


def lights(large=False):
    mesh = load_mesh("bunny")
    if mesh is None:
        return
    for n in (1, 2, 4, 8):
        yield Scenario(f"bunny phong {n} lights 1920x1080", "lights", n,
                       mesh_scene(mesh, "phong", 1920, 1080, n_lights=n), 1920, 1080, True)


def scenarios(families=FAMILIES, large=False):
    out = []
    for family in families:
        out += list(meshes() if family == "meshes" else globals()[family](large))
    return out
