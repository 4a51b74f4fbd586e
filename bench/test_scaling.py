"""How cost grows: triangles (1,280 to 1.3M; 5.2M with --bench-large), pixels (256x256
to 3840x2160), shading mode (unlit to textured) and number of lights; ours and llvmpipe
side by side. Plus per-stage times and tile statistics (in each benchmark's extra_info)
and a batch of scene files through the CLI as a whole process."""

import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from bench.scenarios import lights, pixels, shading, triangles
from bench.stages import raster_pass_times, stage_times, tile_statistics
from rasterizer.pipeline import Workspace, pack_scene, render_packed

ROOT = Path(__file__).resolve().parents[1]


def pytest_generate_tests(metafunc):
    if "case" in metafunc.fixturenames:
        large = metafunc.config.getoption("--bench-large")
        cases = (list(triangles(large)) + list(pixels(large)) + list(shading(large))
                 + list(lights(large)))
        metafunc.parametrize("case", cases, ids=[c.group for c in cases])


@pytest.mark.parametrize("peer", ["ours", "llvmpipe"])
def test_scaling(timed, request, peer, case):
    if peer == "ours":
        packed, ws = pack_scene(case.scene), Workspace()
        timed(case.group, peer, lambda: render_packed(
            packed, case.scene.camera, case.width, case.height, ("color",), workspace=ws),
            rounds=5)
        # kept in the saved JSON (--benchmark-save) beside the timing
        request.getfixturevalue("benchmark").extra_info["stages"] = stage_times(
            case.scene, case.width, case.height, rounds=3)
        return
    if not case.gl_ok:
        pytest.skip("the llvmpipe peer has no program for this case (unlit or textured)")
    gl = request.getfixturevalue("llvmpipe")(case.scene, case.width, case.height)
    try:
        timed(case.group, peer, gl.render, rounds=5)
    finally:
        gl.release()


def test_stages_and_tiles(benchmark, note):
    from bench.scenes import load_mesh, mesh_scene
    mesh = load_mesh("bunny")
    if mesh is None:
        pytest.skip("../shared/meshes/bunny.obj not available")
    scene = mesh_scene(mesh, "phong", 1920, 1080)
    stages = benchmark.pedantic(stage_times, args=(scene, 1920, 1080), rounds=1, iterations=1)
    tiles = tile_statistics(scene, 1920, 1080)
    benchmark.extra_info.update(stages=stages, tiles=tiles)
    note("bunny phong 1920x1080 per stage (ms): "
         + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in stages.items()))
    note(f"bunny phong 1920x1080 tiles: {tiles['tiles']} of 64x64, pieces per tile mean "
         f"{tiles['pieces_per_tile_mean']:.0f} max {tiles['pieces_per_tile_max']}; "
         f"{tiles['empty_tiles']} empty, {tiles['partial_tiles']} partly and "
         f"{tiles['full_tiles']} fully covered")


@pytest.mark.parametrize("name", ["bunny", "teapot"])
def test_raster_pass_alone(benchmark, note, name):
    """The raster pass over every tile of a 1920x1080 frame on one thread, at 1, 4 and 16
    samples: what a change to the raster code is worth, without the host's noise."""
    from bench.scenes import load_mesh, mesh_scene
    mesh = load_mesh(name)
    if mesh is None:
        pytest.skip(f"../shared/meshes/{name} not available")
    scene = mesh_scene(mesh, "phong", 1920, 1080)
    times = benchmark.pedantic(raster_pass_times, args=(scene, 1920, 1080), rounds=1,
                               iterations=1)
    benchmark.extra_info["raster_pass"] = times
    note(f"{name} phong 1920x1080 raster pass alone, one thread: "
         + ", ".join(f"{s}x {t * 1e3:.2f} ms" for s, t in times.items())
         + f" (4x/1x {times[4] / times[1]:.2f}, 16x/1x {times[16] / times[1]:.2f})")


def test_cli_batch_as_a_process(benchmark, note):
    """import + warm kernel cache + load + render + save, for every file in scenes/."""
    scenes = sorted(str(p) for p in (ROOT / "scenes").glob("*.toml")
                    if ".obj" not in p.read_text())
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "rasterizer", "render", *scenes, "--out-dir", out, "--quiet"]
        subprocess.run(cmd, check=True)                          # warm the kernel cache
        benchmark.pedantic(subprocess.run, args=(cmd,), kwargs={"check": True}, rounds=3,
                           iterations=1)
    note(f"CLI batch of {len(scenes)} scene files (primitives): "
         f"{benchmark.stats.stats.median:.2f} s per process, median of 3")


def _median_frame(fn, frames):
    import time
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return sorted(times)[frames // 2]


@pytest.mark.parametrize("peer", ["ours", "llvmpipe"])
def test_busy_machine(benchmark, request, note, peer):
    """One competing CPU-bound process (a second notebook, a browser tab): the teapot at
    1920x1080, Phong, default outputs, quiet and busy frames interleaved (three rounds of
    15 frames each), ratio busy/quiet of the medians. The issue's bound for ours: 1.5."""
    import time

    from bench.scenes import load_mesh, mesh_scene
    mesh = load_mesh("teapot")
    if mesh is None:
        pytest.skip("../shared/meshes/teapot.obj not available")
    scene = mesh_scene(mesh, "phong", 1920, 1080)
    outputs = ("color", "depth", "normal", "object_id", "face_id")
    gl = None
    if peer == "ours":
        packed, ws = pack_scene(scene), Workspace()
        fn = lambda: render_packed(packed, scene.camera, 1920, 1080, outputs, workspace=ws)  # noqa: E731
    else:
        gl = request.getfixturevalue("llvmpipe")(scene, 1920, 1080, "all")
        fn = gl.render
    try:
        for _ in range(3):
            fn()
        quiet, busy = [], []
        for _ in range(3):
            quiet.append(_median_frame(fn, 15))
            hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                time.sleep(0.2)
                busy.append(_median_frame(fn, 15))
            finally:
                hog.kill()
                hog.wait()
            time.sleep(0.2)
        benchmark.pedantic(fn, rounds=1, iterations=1)
    finally:
        if gl is not None:
            gl.release()
    q, b = sorted(quiet)[1], sorted(busy)[1]
    benchmark.extra_info.update(quiet=quiet, busy=busy)
    note(f"busy machine, {peer}, teapot phong 1920x1080 default outputs: quiet "
         f"{q * 1e3:.1f} ms, one competing process {b * 1e3:.1f} ms, busy/quiet {b / q:.2f}")
