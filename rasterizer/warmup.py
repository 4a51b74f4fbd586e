"""Compile every kernel variant into Numba's disk cache ahead of time (Docker images, CI).

A render compiles only the variant its scene needs (``rasterizer.bundles``); this renders
one tiny scene per variant, so that afterwards every process starts rendering in about a
second, whatever it renders. ``rasterizer warmup`` on the command line.
"""

import time

import numpy as np

__all__ = ["warmup", "VARIANTS"]

#: The compiled variants of stage 5 (which optional bundles a scene needs), and the
#: depth-only render: the objects of a tiny scene that needs each.
VARIANTS = {
    "plain (phong, unlit)": (("phong", ""), ("unlit", "")),
    "prelit (flat, gouraud)": (("flat", ""), ("gouraud", "")),
    "colors (textures, vertex and face colours)": (("phong", "texture"), ("unlit", "vertex")),
    "prelit + colors": (("flat", "face"), ("gouraud", "texture")),
    "colors + alpha masks": (("phong", "mask"),),
    "prelit + colors + alpha masks": (("gouraud", "mask"),),
    "depth only": (("phong", ""),),
    "shadow maps, multisampling": (("phong", ""), ("flat", "")),
}


def _scene(objects):
    import trimesh

    import rasterizer as rz
    sphere = trimesh.creation.icosphere(1)
    built = []
    for k, (shading, extra) in enumerate(objects):
        n_v, n_f = len(sphere.vertices), len(sphere.faces)
        mesh = rz.Mesh(sphere.vertices, sphere.faces,
                       uv=np.zeros((n_v, 2)) if extra in ("texture", "mask") else None,
                       vertex_colors=np.ones((n_v, 3)) if extra == "vertex" else None,
                       face_colors=np.ones((n_f, 3)) if extra == "face" else None)
        texture = {"texture": np.ones((2, 2, 3)), "mask": np.ones((2, 2, 4))}.get(extra)
        material = rz.Material(texture=texture, alpha_mode="mask" if extra == "mask" else "opaque")
        transform = np.eye(4)
        transform[0, 3] = 2.0 * k
        built.append(rz.Object(mesh, material, transform, shading=shading))
    camera = rz.Camera.look_at((1.0, 1.0, 6.0), (1.0, 0.0, 0.0))
    return rz.Scene(camera, [rz.PointLight((2, 3, 4))], 0.1, built)


def warmup(progress=False):
    """Compile (or load) every variant; returns {variant name: seconds}.

    Parameters
    ----------
    progress : bool
        Show a progress bar (tqdm) on standard error.
    """
    from tqdm import tqdm

    from rasterizer.pack import pack_scene
    from rasterizer.pipeline import render, render_depth
    seconds = {}
    with tqdm(VARIANTS.items(), unit="variant", disable=not progress) as bar:
        for name, objects in bar:
            bar.set_description(name)
            start = time.perf_counter()
            scene = _scene(objects)
            if name.startswith("depth"):
                render_depth(pack_scene(scene), scene.camera.view_projection(8, 8), 8, 8, 4)
            elif name.startswith("shadow"):
                from shading.lights import PointLight
                scene.lights = [PointLight((2, 3, 4), shadows=True, shadow_resolution=16)]
                render(scene, 8, 8)
                render(scene, 8, 8, samples=4)      # multisampling's kernels (any variant)
            else:
                render(scene, 8, 8)
            seconds[name] = time.perf_counter() - start
    return seconds
