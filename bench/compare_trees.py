"""Two checkouts of this project in one process, frames interleaved: speed ratios that the
shared machine's swings (2x within minutes) cannot distort.

    git worktree add /tmp/old HEAD~3
    python -m bench.compare_trees /tmp/old . teddy:flat:1920x1080:color,bunny:phong:512x512:all

Each case is mesh:shading:WxH:color|all[:samples] (mesh from ../shared/meshes, or
``head`` for the textured head), or shadow:mesh:directional|point for building one light's
shadow maps over the mesh's 1920x1080 Phong scene (as ``test_renderers.test_shadow_pass``). Both trees are imported (the first, then its modules are set aside in
``sys.modules`` and the second imported), each compiles into NUMBA_CACHE_DIR as usual, and
the frames alternate (old, new, then new, old); prints the medians and new/old.

Resolution: on this project's shared machine an A/A run (one commit checked out twice)
read 1.15-1.30 on 2-4 ms frames, so differences below ~20% are not resolved; run both
orders (``OLD NEW`` and ``NEW OLD``) and look for agreement.
"""

import functools
import math
import sys
import time

import numpy as np


def load(tree):
    """Import the rasterizer, shading and bench packages of ``tree``, then set them aside."""
    sys.path.insert(0, tree)
    import bench.scenes  # noqa: F401
    import rasterizer.pipeline  # noqa: F401
    mods = {k: v for k, v in sys.modules.items()
            if k.split(".")[0] in ("rasterizer", "shading", "bench")}
    for k in mods:
        del sys.modules[k]
    sys.path.remove(tree)
    return mods


ALL = ("color", "depth", "normal", "object_id", "face_id")


def main(argv):
    old_tree, new_tree, spec = argv[:3]
    frames = int(argv[3]) if len(argv) > 3 else 9
    trees = [load(old_tree), load(new_tree)]
    ratios = []
    for case in spec.split(","):
        mesh, shading, size, *more = case.split(":")
        if mesh == "shadow":
            ratios.append(_shadow_case(trees, case, shading, size, frames))
            continue
        outs, *more = more
        width, height = map(int, size.split("x"))
        outputs = ALL if outs == "all" else ("color",)
        # an optional fifth field: samples per pixel (both trees must support it)
        kw = {"samples": int(more[0])} if more else {}
        runs = []
        for mods in trees:
            sc, pl = mods["bench.scenes"], mods["rasterizer.pipeline"]
            scene = (sc.textured_scene(width, height) if mesh == "head"
                     else sc.mesh_scene(sc.load_mesh(mesh), shading, width, height))
            frame = functools.partial(pl.render_packed, pl.pack_scene(scene), scene.camera,
                                      width, height, outputs, workspace=pl.Workspace(), **kw)
            frame()
            runs.append(frame)
        ratios.append(_interleave(case, runs, frames))
    print(f"geometric mean new/old {math.exp(sum(map(math.log, ratios)) / len(ratios)):.2f}")


def _shadow_case(trees, case, mesh, width_or_kind, frames):
    """Both trees build the maps of one light with shadows over ``mesh``; returns new/old."""
    runs = []
    for mods in trees:
        sc, pl = mods["bench.scenes"], mods["rasterizer.pipeline"]
        sp, lights = mods["rasterizer.shadow_pass"], mods["shading.lights"]
        scene = sc.mesh_scene(sc.load_mesh(mesh), "phong", 1920, 1080)
        packed, ws = pl.pack_scene(scene), pl.Workspace()
        world = pl._transform(packed, scene.camera.view_projection(1920, 1080), 1920, 1080,
                              ws)[0].copy()
        light = (lights.DirectionalLight((0.3, -1, 0.2), shadows=True)
                 if width_or_kind == "directional"
                 else lights.PointLight(scene.camera.eye + (0.0, 1.0, 0.0), shadows=True))
        build = (lambda sp=sp, packed=packed, light=light, world=world, pl=pl, ws=ws:
                 sp.build_shadow_maps(packed, [light], world, pl._shadow_map, ws))
        build()
        runs.append(build)
    return _interleave(case, runs, frames)


def _interleave(case, runs, frames):
    """Time the old and the new tree's ``runs`` frame by frame; print and return new/old."""
    times = [[], []]
    for frame in range(frames):
        # alternate who goes first, so neither tree always follows the other
        for k in ((0, 1) if frame % 2 == 0 else (1, 0)):
            start = time.perf_counter()
            runs[k]()
            times[k].append(time.perf_counter() - start)
    a, b = np.median(times[0]) * 1e3, np.median(times[1]) * 1e3
    print(f"{case:40s} old {a:7.2f} ms  new {b:7.2f} ms  new/old {b / a:5.2f}", flush=True)
    return b / a


if __name__ == "__main__":
    main(sys.argv[1:])
