"""Costs a user pays once per process, and memory: compile time (cold and warm on-disk
cache), import time, and peak memory of the largest case. Each runs in a fresh process."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from bench.scenes import MESH_DIR

ROOT = Path(__file__).resolve().parents[1]

_FIRST_RENDER = """
import json, time, resource
t0 = time.perf_counter()
import rasterizer
t1 = time.perf_counter()
scene = rasterizer.default_scene()
frame = rasterizer.render(scene, 320, 240)
t2 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_render": t2 - t1, "total": t2 - t0}))
"""

_PEAK_MEMORY = """
import json, resource, sys
sys.path.insert(0, {root!r})
from bench.scenes import load_mesh, mesh_scene
import rasterizer
mesh = load_mesh("dragon", subdivisions=2)
scene = mesh_scene(mesh, "phong", 3840, 2160)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
frame = rasterizer.render(scene, 3840, 2160)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"triangles": int(len(mesh.faces)), "rss_before_mb": before / 1024,
                   "peak_rss_mb": peak / 1024}}))
"""


def _run(code, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_compile_cold_then_warm(benchmark, note):
    with tempfile.TemporaryDirectory() as cache:
        cold = _run(_FIRST_RENDER, cache)
        warm = benchmark.pedantic(_run, args=(_FIRST_RENDER, cache), rounds=3, iterations=1)
    benchmark.extra_info.update(cold=cold, warm=warm)
    note(f"cold cache: import {cold['import']:.2f} s + first render (compile) "
         f"{cold['first_render']:.2f} s = {cold['total']:.2f} s")
    note(f"warm cache: import {warm['import']:.2f} s + first render "
         f"{warm['first_render']:.2f} s = {warm['total']:.2f} s (process start to frame)")


def test_peak_memory_dragon_1_6m_4k(benchmark, note):
    if not (MESH_DIR / "dragon.obj").exists():
        pytest.skip("../shared/meshes/dragon.obj not available")
    with tempfile.TemporaryDirectory() as cache:
        _run(_FIRST_RENDER, cache)                                  # compile once
        result = benchmark.pedantic(_run, args=(_PEAK_MEMORY.format(root=str(ROOT)), cache),
                                    rounds=1, iterations=1)
    benchmark.extra_info.update(result)
    note(f"dragon {result['triangles']} triangles at 3840x2160, all outputs: peak RSS "
         f"{result['peak_rss_mb']:.0f} MB (process, {result['rss_before_mb']:.0f} MB "
         f"before rendering)")
