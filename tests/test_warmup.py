"""rasterizer.warmup: after it, rendering any variant compiles nothing (a fresh cache, a
warm-up process, then a second process that renders every variant, multisampled too, with
shadows, a 1-pixel-wide image, and scenes of no and of one screen triangle)."""

import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from conftest import RECORD_COMPILES

ROOT = Path(__file__).resolve().parents[1]

CHECK = RECORD_COMPILES + """
import rasterizer as rz
from rasterizer.pack import pack_scene
from rasterizer.pipeline import render_depth
from rasterizer.warmup import VARIANTS, _scene

for name, objects in VARIANTS.items():
    scene = _scene(objects)
    if name.startswith("depth"):
        for objs in (objects, (("gouraud", "mask"),)):
            render_depth(pack_scene(_scene(objs)), scene.camera.view_projection(20, 10), 20, 10,
                         8)
    elif name.startswith("shadow"):
        for light in (rz.DirectionalLight((0, -1, 0), shadows=True),
                      rz.SpotLight((0, 3, 3), (0, -1, -1), shadows=True),
                      rz.PointLight((1, 2, 3), shadows=True, shadow_resolution=64)):
            scene.lights = [light]
            rz.render(scene, 21, 13, samples=4)
        rz.render(scene, 33, 17)
        rz.render(scene, 1, 5, outputs=("color",))      # a 1-pixel-wide image, one output
        for samples in (4, 16):                         # multisampling and coverage: the
            rz.render(scene, 9, 7, outputs=("coverage",), samples=samples)   # same code
    elif "alpha masks" in name:                         # cut-out shadows
        scene.lights = [rz.SpotLight((0, 3, 3), (0, -1, -1), shadows=True)]
        rz.render(scene, 21, 13)
# No screen triangle, and exactly one (the field views of a one-row record array would
# look C-contiguous to Numba: another signature, compiled for 40 s).
empty = rz.Scene(rz.Camera.look_at((0, 0, 5)), objects=[rz.Object(rz.Mesh(
    [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]]), transform=[[1, 0, 0, 0], [0, 1, 0, 0],
                                                                [0, 0, 1, 99], [0, 0, 0, 1]])])
one = rz.Scene(rz.Camera.look_at((0, 0, 5)), objects=[rz.Object(rz.Mesh(
    [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]]))])
for scene in (empty, one):
    rz.render(scene, 16, 16)
print(sorted(set(compiled)))
"""


# The CLI's warmup, then (everything was compiled in this process) every address given
# out checked against the types its call sites pass (shading._calls).
WARM = """
from rasterizer.cli import main
from shading._calls import mismatched_calls
assert main(["warmup"]) == 0
print("mismatched:", mismatched_calls())
"""


def test_after_warmup_no_variant_compiles():
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        warm = subprocess.run([sys.executable, "-c", WARM], cwd=ROOT,
                              env=env, capture_output=True, text=True, timeout=900)
        assert warm.returncode == 0, warm.stderr
        assert "compiled 9 variants in" in warm.stdout
        assert "mismatched: []" in warm.stdout
        check = subprocess.run([sys.executable, "-c", CHECK], cwd=ROOT, env=env,
                               capture_output=True, text=True, timeout=900)
        assert check.returncode == 0, check.stderr
        assert check.stdout.strip() == "[]"


WRITE_BYTECODE = """
import sys
from rasterizer.warmup import _write_bytecode
assert sys.dont_write_bytecode
print(_write_bytecode.__code__.co_filename)
_write_bytecode()
"""


def test_warmup_writes_the_bytecode_that_imports_would_not(tmp_path):
    # A copy of both packages imported with PYTHONDONTWRITEBYTECODE=1 (as in many Docker
    # images): importing writes nothing, the warm-up writes every module's bytecode.
    for package in ("rasterizer", "shading"):
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path), PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run([sys.executable, "-c", WRITE_BYTECODE], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(tmp_path / "rasterizer" / "warmup.py")
    sources = sorted(tmp_path.rglob("*.py"))
    assert len(sources) > 30
    missing = [str(p.relative_to(tmp_path)) for p in sources
               if not Path(importlib.util.cache_from_source(str(p))).is_file()]
    assert missing == []
