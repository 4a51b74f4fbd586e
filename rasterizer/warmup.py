"""Compile every kernel variant into Numba's disk cache ahead of time (Docker images, CI).

A render compiles only the variant its scene needs (``rasterizer.bundles``); this renders
one tiny scene per variant, so that afterwards every process starts rendering in about a
second, whatever it renders; and writes the package's bytecode, which editable installs
and ``PYTHONDONTWRITEBYTECODE=1`` would otherwise compile in every process.
``rasterizer warmup`` on the command line.
"""

import json
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import types

__all__ = ["warmup", "VARIANTS", "SECOND_PROCESS"]

#: The compiled variants of stage 5 (which optional bundles a scene needs), and the
#: depth-only render (with and without alpha masks): the objects of a tiny scene that
#: needs each.
VARIANTS = {
    "plain (phong, unlit)": (("phong", ""), ("unlit", "")),
    "prelit (flat, gouraud)": (("flat", ""), ("gouraud", "")),
    "colors (textures, vertex and face colours)": (("phong", "texture"), ("unlit", "vertex")),
    "prelit + colors": (("flat", "face"), ("gouraud", "texture")),
    "colors + alpha masks": (("phong", "mask"),),
    "prelit + colors + alpha masks": (("gouraud", "mask"),),
    "depth only": (("phong", ""),),
    "depth only, alpha masks": (("phong", "mask"),),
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
        texture = {"texture": np.ones((2, 2, 3)),
                   "mask": np.dstack([np.ones((2, 2, 3)), np.eye(2)])}.get(extra)   # (cuts)
        material = rz.Material(texture=texture, alpha_mode="mask" if extra == "mask" else "opaque")
        transform = np.eye(4)
        transform[0, 3] = 2.0 * k
        built.append(rz.Object(mesh, material, transform, shading=shading))
    camera = rz.Camera.look_at((1.0, 1.0, 6.0), (1.0, 0.0, 0.0))
    return rz.Scene(camera, [rz.PointLight((2, 3, 4))], 0.1, built)


#: The variants the second process compiles (``warmup(processes=2)``), in this order:
#: stage 5 alone (``_compile_stage5``), and the masked objects' depth-only render whole,
#: after the masks' raster pass it shares (in the first process, which has not compiled
#: that, it took 8 s more). About half of the time, counting what each process compiles
#: for its first variant. Measured (two processes, alternating runs): see the README's
#: start-up paragraph (session 26).
SECOND_PROCESS = ("colors (textures, vertex and face colours)", "prelit + colors",
                  "colors + alpha masks", "depth only, alpha masks",
                  "prelit + colors + alpha masks")


def warmup(progress=False, processes=None):
    """Compile (or load) every variant; returns {variant name: seconds}. Also writes the
    bytecode of this package's and ``shading``'s modules beside their sources where it is
    missing or stale and the folders are writable (``_write_bytecode``).

    Parameters
    ----------
    progress : bool
        Show a progress bar (tqdm) on standard error.
    processes : {1, 2}, optional
        Compile in this process alone, or also in a second one (``SECOND_PROCESS``'s
        variants, into a cache folder of its own, copied into this one's by
        ``rasterizer.compile_ahead.merge_cache``). Default: 2 where a compile helper may
        run (``compile_ahead.may_help``: two cores, a writable cache folder).
    """
    from tqdm import tqdm

    from rasterizer import compile_ahead
    if processes is None:
        processes = 2 if compile_ahead.may_help() else 1
    if processes not in (1, 2):
        raise ValueError(f"processes: must be 1 or 2, got {processes!r}")
    names = list(VARIANTS)
    second = _Second(SECOND_PROCESS) if processes == 2 else None
    seconds = {}
    with tqdm(total=len(names), unit="variant", disable=not progress) as bar, \
            compile_ahead.serial():
        try:
            for name in names:
                if second is None or name not in SECOND_PROCESS:
                    bar.set_description(name)
                    seconds[name] = _compile(name)
                    bar.update()
            if second is not None:
                bar.set_description("the second process")
                for name, s in second.results():
                    seconds[name] = s
                    bar.update()
        finally:
            if second is not None:
                second.close()
        for name in names:              # what the second process did not compile
            if name not in seconds:
                seconds[name] = _compile(name)
                bar.update()
    _write_bytecode()
    return {name: seconds[name] for name in names}


def _write_bytecode():
    """Byte-compile the modules of ``rasterizer`` and ``shading`` into their
    ``__pycache__`` folders (what pip does when it installs a wheel), skipping those whose
    bytecode is current. Editable installs, checkouts and ``PYTHONDONTWRITEBYTECODE=1``
    (common in Docker images) otherwise compile all ~40 modules from source in every
    process: 0.08-0.1 s of a warm start's ~0.8 s. Unwritable folders are left as they are."""
    import compileall
    from pathlib import Path

    import shading
    for package in (Path(__file__).resolve().parent, Path(shading.__file__).resolve().parent):
        try:
            compileall.compile_dir(str(package), quiet=2, workers=1)
        except OSError:
            pass


def _compile(name):
    """Render variant ``name``'s tiny scene; the seconds it took."""
    from rasterizer.pack import pack_scene
    from rasterizer.pipeline import render, render_depth
    start = time.perf_counter()
    scene = _scene(VARIANTS[name])
    if name.startswith("depth"):
        # (a masked object's depth-only pass is a variant of its own: the Masks bundle)
        render_depth(pack_scene(scene), scene.camera.view_projection(8, 8), 8, 8, 4)
    elif name.startswith("shadow"):
        from shading.lights import PointLight
        scene.lights = [PointLight((2, 3, 4), shadows=True, shadow_resolution=16)]
        render(scene, 8, 8)
        render(scene, 8, 8, samples=4)      # multisampling's kernels (any variant)
        # the shadow maps' alpha test: the depth-only pass of a masked object alone (the
        # masked variants' shadow lookups are this one's; rendering them with a shadowed
        # light in the other process compiled these lookups there again: 6-9 s more)
        from rasterizer.pipeline import Workspace, _shadow_map
        _shadow_map(pack_scene(_scene((("phong", "mask"),))), np.eye(4), 16, True, 0.1, 10.0,
                    Workspace(), np.empty(16 * 16, np.float32))
    else:
        render(scene, 8, 8)
    return time.perf_counter() - start


class _Second:
    """The second warm-up process: compiles ``names`` into a cache folder of its own,
    reports each as a JSON line (then the addresses it gave out for types no call site
    passes: ``shading._calls.mismatched_calls``, exact there, as it compiled everything),
    and its cache is copied into this process's when done."""

    def __init__(self, names):
        from rasterizer.compile_ahead import child_environment
        self._dir = tempfile.mkdtemp(prefix="rasterizer-warmup-")
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from rasterizer.warmup import _second; _second()",
                 *names], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                env=child_environment(self._dir), text=True)
        except OSError:
            self._proc = None

    def results(self):
        """(name, seconds) of each variant as it is compiled; then copies the cache.
        RuntimeError if it gave out an address for types no call site passes."""
        if self._proc is None:
            return
        for line in self._proc.stdout:
            report = json.loads(line)
            if "mismatched" in report:
                if report["mismatched"]:
                    raise RuntimeError("kernel addresses for types no call site passes: "
                                       f"{report['mismatched']}")
            else:
                yield report["name"], report["seconds"]
        self._proc.wait()
        # (what it reported is complete in its cache, also if it failed after that)
        from rasterizer.compile_ahead import merge_cache
        merge_cache(self._dir)

    def close(self):
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.kill()
            self._proc.wait()
            self._proc.stdout.close()
        shutil.rmtree(self._dir, ignore_errors=True)


def _second():
    """The second warm-up process (``_Second``)."""
    from rasterizer import compile_ahead
    from shading._calls import mismatched_calls
    with compile_ahead.serial():
        for name in sys.argv[1:]:
            seconds = _compile(name) if name.startswith("depth") else _compile_stage5(name)
            print(json.dumps({"name": name, "seconds": seconds}), flush=True)
    print(json.dumps({"mismatched": mismatched_calls()}), flush=True)


#: What the second process leaves to the first, which compiles them for its own variants
#: with the same types (besides stages 1-4, which the second does not run): stage 5's
#: write-out kernels and the illumination the shade pass calls, whose types are the same
#: for every variant, and the raster pass without alpha masks (``_first_process_compiles``).
#: Compiled in both, they were ~6 s of the second process's first variant (the plain
#: variant's compile events: raster_tile 3.5 s, illuminate_batch 1.4 s, the shared
#: group's pack_args 0.9 s).
_FIRST_PROCESS_KERNELS = frozenset({"clear_tile", "write_tile", "write_background",
                                    "illuminate_batch"})


def _first_process_compiles(kernel, arg_types):
    """Whether the first warm-up process compiles ``kernel`` for ``arg_types`` in a
    variant of its own (``_FIRST_PROCESS_KERNELS``; ``raster_tile`` when its ``masks``
    argument is None: the plain variant's)."""
    name = kernel.py_func.__qualname__
    return name in _FIRST_PROCESS_KERNELS or (name == "raster_tile"
                                              and arg_types[3] == types.none)


def _compile_stage5(name):
    """Variant ``name``'s stage 5 alone (its shade and raster passes, its render worker and
    the packing of its arguments), for the types of a dry run of its render (as
    ``rasterizer.compile_ahead``'s helper compiles them): stages 1-4 and the write-out are
    the first process's, compiled there for the same types (~13 s of a process's first
    variant). The seconds it took."""
    from rasterizer import pipeline
    from rasterizer.frame import DEFAULT_OUTPUTS, check_outputs
    from rasterizer.pack import pack_scene
    from rasterizer.scheduling import pack_args
    from rasterizer.tiles import render_calls, render_features, render_groups
    start = time.perf_counter()
    scene = _scene(VARIANTS[name])
    packed = pack_scene(scene)
    args = pipeline._dry_tile_arguments(packed, pipeline._uses(packed), scene.camera, 8, 8,
                                        check_outputs(DEFAULT_OUTPUTS), 1, False)

    def hook(kernel, arg_types, compile):
        return 0 if _first_process_compiles(kernel, arg_types) else compile()
    _, calls = render_calls(args, *render_features(args), hook=hook)
    _, optional = render_groups(args, calls)
    pack_args(optional)     # (the shared group's packing has the same types in every variant)
    return time.perf_counter() - start
