"""rasterizer.compile_ahead: a cold render's helper process compiles stage 5's biggest
kernels, this process loads them; a helper that fails or is too slow changes nothing but
the time."""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numba
import numpy as np
import pytest
from numba import types

import rasterizer as rz
from conftest import RECORD_COMPILES
from rasterizer import compile_ahead, pipeline
from rasterizer.bundles import Bins, Wants
from rasterizer.pack import pack_scene
from rasterizer.warmup import VARIANTS, _scene

ROOT = Path(__file__).resolve().parents[1]

# A cold render in a fresh cache (multisampled, textured Phong and flat objects, so the
# helper compiles every kernel it can), then the same in a second process.
COLD = RECORD_COMPILES + """
import json, sys
import numpy as np
import rasterizer as rz
from rasterizer import compile_ahead
from rasterizer.warmup import _scene

spawned = []
spawn = compile_ahead.ColdStart._spawn
def spy(self, *args):
    spawned.append(1)
    return spawn(self, *args)
compile_ahead.ColdStart._spawn = spy
compile_ahead.WAIT_SECONDS = float(sys.argv[2])
frame = rz.render(_scene((("phong", "texture"), ("flat", ""))), 64, 48, samples=4)
np.save(sys.argv[1], frame.color)
print(json.dumps({"compiled": compiled, "spawned": len(spawned)}))
"""


def _cold_render(cache, tmp, out, wait=300.0):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, TMPDIR=tmp)
    env.pop(compile_ahead.ENVIRONMENT, None)
    run = subprocess.run([sys.executable, "-c", COLD, str(out), str(wait)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1]), np.load(out)


@pytest.mark.skipif(not compile_ahead.may_help(),
                    reason="one core, or RASTERIZER_COMPILE_AHEAD=0")
def test_a_cold_render_loads_the_helpers_kernels_and_a_second_process_compiles_nothing():
    here = rz.render(_scene((("phong", "texture"), ("flat", ""))), 64, 48, samples=4).color
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as tmp:
        first, color = _cold_render(cache, tmp, Path(tmp) / "first.npy")
        assert first["spawned"] == 1
        # every kernel the helper compiles was loaded here, none compiled
        assert not set(first["compiled"]) & compile_ahead.HELPER_KERNELS
        assert {"_setup_worker", "raster_tile", "write_tile"} <= set(first["compiled"])  # here
        np.testing.assert_array_equal(color, here)
        assert sorted(os.listdir(tmp)) == ["first.npy"]     # the helper's folder is gone
        second, color = _cold_render(cache, tmp, Path(tmp) / "second.npy")
        assert second == {"compiled": [], "spawned": 0}     # marked compiled: no helper
        np.testing.assert_array_equal(color, here)


@pytest.mark.skipif(not compile_ahead.may_help(),
                    reason="one core, or RASTERIZER_COMPILE_AHEAD=0")
def test_a_helper_too_slow_is_stopped_and_this_process_compiles_everything():
    here = rz.render(_scene((("phong", ""),)), 64, 48, samples=4).color
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, TMPDIR=tmp)
        script = COLD.replace('(("phong", "texture"), ("flat", ""))', '(("phong", ""),)')
        run = subprocess.run([sys.executable, "-c", script, str(Path(tmp) / "c.npy"), "0"],
                             cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stderr
        result = json.loads(run.stdout.strip().splitlines()[-1])
        assert result["spawned"] == 1
        assert compile_ahead.HELPER_KERNELS <= set(result["compiled"])
        np.testing.assert_array_equal(np.load(Path(tmp) / "c.npy"), here)
        assert sorted(os.listdir(tmp)) == ["c.npy"]


def _fake_helper(code):
    """A ColdStart whose helper is ``python -c code`` (no cache folder of its own)."""
    cold = compile_ahead.ColdStart((), (False, False), Path("unused"), spawn=False)
    cold._proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE)
    return cold


_SHADE = SimpleNamespace(py_func=SimpleNamespace(__qualname__="shade_tile"))


def test_a_helper_that_never_reports_is_killed_after_the_wait():
    cold = _fake_helper("import time; time.sleep(60)")
    proc = cold._proc
    saved, compile_ahead.WAIT_SECONDS = compile_ahead.WAIT_SECONDS, 0.3
    try:
        start = time.monotonic()
        assert cold.hook(_SHADE, (), lambda: 1234) == 1234
        assert time.monotonic() - start < 10
    finally:
        compile_ahead.WAIT_SECONDS = saved
    assert not cold.helping and proc.returncode is not None


def test_a_helper_that_fails_or_reports_lets_this_process_go_on():
    failed = _fake_helper("import sys; sys.exit(3)")
    assert failed.hook(_SHADE, (), lambda: 7) == 7
    failed.finish()
    assert not failed.helping
    # reports in pieces: waits for the kernel's line, then for "end" in finish
    done = _fake_helper("import sys, time\nfor line in ('sha', 'de_tile\\n', 'end\\n'):\n"
                        "    sys.stdout.write(line); sys.stdout.flush(); time.sleep(0.1)\n"
                        "sys.stdin.read()")
    assert done.hook(_SHADE, (), lambda: 8) == 8
    assert "shade_tile" in done._reported
    done.finish()
    assert "end" in done._reported and not done.helping


def test_no_helper_in_serial_sections():
    with compile_ahead.serial():
        assert not compile_ahead.may_help()
        with compile_ahead.serial():
            assert not compile_ahead.may_help()
        assert not compile_ahead.may_help()


@pytest.mark.parametrize("numba_type", [
    types.none, types.boolean, types.int64, types.int32, types.float32, types.float64,
    types.float32[:, ::1], types.int64[::1], types.float64[:, :, ::1], types.int16[:, :],
    types.int32[:], types.Array(types.float64, 2, "F"),
    types.Array(types.float32, 1, "C", readonly=True),
    numba.typeof(Bins(np.zeros(3, np.int64), np.zeros(0, np.int32))),
    numba.typeof(Wants(True, False, True, False, True)),
    types.Tuple((types.int64, types.float32[::1], types.none)),
])
def test_a_stand_in_has_the_type_it_stands_in_for(numba_type):
    assert numba.typeof(compile_ahead.stand_in(numba_type)) == numba_type


def test_a_type_without_a_stand_in_is_a_type_error():
    with pytest.raises(TypeError, match="no stand-in value for the Numba type unicode_type"):
        compile_ahead.stand_in(types.unicode_type)


@pytest.mark.parametrize("name", sorted(VARIANTS))
@pytest.mark.parametrize("samples", [1, 4])
def test_the_dry_run_has_the_types_of_a_render(monkeypatch, name, samples):
    """compile_ahead compiles for ``pipeline._dry_tile_arguments``'s types: they must be
    those a render passes stage 5 (else the helper compiled the wrong variant)."""
    scene = _scene(VARIANTS[name])
    if name.startswith("shadow"):
        scene.lights = [rz.PointLight((2, 3, 4), shadows=True, shadow_resolution=16)]
    passed = []
    monkeypatch.setattr(pipeline, "render_tiles", lambda *args, **kw: passed.append(args))
    monkeypatch.setattr(compile_ahead, "start", lambda variant, probe: None)
    outputs = ("color", "depth", "coverage") if samples > 1 else rz.DEFAULT_OUTPUTS
    rz.render(scene, 70, 40, outputs=outputs, samples=samples)
    packed = pack_scene(scene)
    dry = pipeline._dry_tile_arguments(packed, pipeline._uses(packed), scene.camera, 70, 40,
                                       rz.frame.check_outputs(outputs), samples, False)
    real = passed[0][:12] + (3,)                    # (then workers; passes defaults to 3)
    assert [numba.typeof(a) for a in dry] == [numba.typeof(a) for a in real]
