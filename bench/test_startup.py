"""Costs a user pays once per process, and memory: compile time (cold and warm on-disk
cache), import time, the new user's first command and ``rasterizer warmup`` with an empty
cache, and peak memory of the largest case. Each runs in a fresh process."""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from bench.scenes import load_mesh

ROOT = Path(__file__).resolve().parents[1]

_FIRST_RENDER = """
import json, time
t0 = time.perf_counter()
import rasterizer
t1 = time.perf_counter()
scene = rasterizer.default_scene()
frame = rasterizer.render(scene, 320, 240)
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_render": t2 - t1, "total": t2 - t0}))
"""

_PEAK_MEMORY = """
import json, sys
import numpy as np


def peak_mb():
    # VmHWM (peak resident set) starts afresh at exec; ru_maxrss would inherit the
    # benchmark process's own peak through fork.
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024

sys.path.insert(0, {root!r})
import rasterizer
from bench.scenes import mesh_scene
data = np.load({mesh!r})
mesh = rasterizer.Mesh(data["vertices"], data["faces"], normals=data["normals"])
del data
scene = mesh_scene(mesh, "phong", 3840, 2160)
before = peak_mb()
frame = rasterizer.render(scene, 3840, 2160, samples={samples})
peak = peak_mb()
print(json.dumps({{"triangles": int(len(mesh.faces)), "rss_before_mb": before,
                   "peak_rss_mb": peak}}))
"""


def _run(code, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _bytecode():
    """Whether our modules' bytecode is read from ``__pycache__`` (written by a process
    allowed to, or by ``rasterizer warmup``) or compiled from source in each process."""
    import importlib.util
    sources = sorted((ROOT / "rasterizer").glob("*.py")) + sorted((ROOT / "shading").glob("*.py"))
    cached = all(os.path.isfile(importlib.util.cache_from_source(str(p))) and
                 os.path.getmtime(importlib.util.cache_from_source(str(p))) >= os.path.getmtime(p)
                 for p in sources)
    return ("bytecode cached" if cached else "bytecode compiled in each process") + \
        f", PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', 'unset')}"


def test_compile_cold_then_warm(benchmark, note):
    with tempfile.TemporaryDirectory() as cache:
        cold = _run(_FIRST_RENDER, cache)
        warm = benchmark.pedantic(_run, args=(_FIRST_RENDER, cache), rounds=3, iterations=1)
    benchmark.extra_info.update(cold=cold, warm=warm)
    note(f"cold cache: import {cold['import']:.2f} s + first render (compile) "
         f"{cold['first_render']:.2f} s = {cold['total']:.2f} s")
    note(f"warm cache: import {warm['import']:.2f} s + first render "
         f"{warm['first_render']:.2f} s = {warm['total']:.2f} s (process start to frame; "
         f"{_bytecode()})")


def _command_seconds(args, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rasterizer", *args], env=env, cwd=ROOT,
                   check=True, capture_output=True)
    return time.perf_counter() - start


def test_new_user_first_command_and_warmup(benchmark, note):
    # What a new user's first `rasterizer render --default` costs with an empty cache
    # (compiling only the variants the default scene needs), and what `rasterizer warmup`
    # costs to compile every variant; both whole processes, import included.
    # Then the same command again with the cache filled: process start to exit, PNG written.
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        args = ["render", "--default", "-o", os.path.join(out, "d.png"), "--quiet"]
        first = benchmark.pedantic(_command_seconds, args=(args, cache), rounds=1,
                                   iterations=1)
        again = sorted(_command_seconds(args, cache) for _ in range(5))
    before = _bytecode()
    with tempfile.TemporaryDirectory() as cache:
        warm_all = _command_seconds(["warmup", "--quiet"], cache)
    benchmark.extra_info.update(first_render_default=first, warmup=warm_all,
                                warm_render_default=again)
    note(f"empty cache: `rasterizer render --default` {first:.1f} s in all; "
         f"`rasterizer warmup` {warm_all:.1f} s; with the cache filled, `render --default` "
         f"{again[2]:.2f} s (median of 5, {again[0]:.2f}-{again[-1]:.2f}; {before}; the "
         "warm-up writes the bytecode)")


def test_peak_memory_dragon_1_6m_4k(benchmark, note):
    mesh = load_mesh("dragon", subdivisions=2)
    if mesh is None:
        pytest.skip("../shared/meshes/dragon.obj not available")
    with tempfile.TemporaryDirectory() as tmp:
        # the child loads plain arrays, so its peak is the renderer's, not trimesh's
        path = os.path.join(tmp, "dragon.npz")
        np.savez(path, vertices=mesh.vertices, faces=mesh.faces, normals=mesh.normals)
        _run(_FIRST_RENDER, tmp)                                    # compile once
        code = _PEAK_MEMORY.format(root=str(ROOT), mesh=path, samples=1)
        result = benchmark.pedantic(_run, args=(code, tmp), rounds=1, iterations=1)
        # 16 samples per pixel: per-sample data is tile-local, so the peak barely moves
        many = _run(_PEAK_MEMORY.format(root=str(ROOT), mesh=path, samples=16), tmp)
    benchmark.extra_info.update(result, peak_rss_16x_mb=many["peak_rss_mb"])
    note(f"dragon {result['triangles']} triangles at 3840x2160, all outputs: peak RSS "
         f"{result['peak_rss_mb']:.0f} MB for the whole process "
         f"({result['rss_before_mb']:.0f} MB before the render call); at 16 samples "
         f"{many['peak_rss_mb']:.0f} MB ({many['peak_rss_mb'] / result['peak_rss_mb']:.2f}x)")
