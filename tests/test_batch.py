"""rasterizer.batch: batches of scene files in this process and on a real Dask cluster
(``distributed.LocalCluster`` of 2 worker processes), resumable, with a manifest."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rasterizer import batch
from rasterizer.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIZE = ["render.width=96", "render.height=72"]
STILLS = ["diffuse_sphere.toml", "specular_spheres.toml", "shading_modes.toml"]

ANIM = """version = 1
[render]
width = 80
height = 60
output = "{output}"
[camera]
eye = [0, 1.5, 5]
[[lights]]
type = "point"
position = [3, 4, 5]
[[objects]]
mesh = "torus"
[animation]
frames = {frames}
orbit_degrees = 90
"""


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster for the module (starting one takes seconds)."""
    distributed = pytest.importorskip("distributed")
    local, threads = batch.local_cluster(2, 1)
    client = distributed.Client(local)
    yield client, threads
    client.close()
    local.close()


def _scenes(tmp_path):
    """The example stills and two animations (numbered PNGs, a GIF), copied to tmp_path."""
    paths = []
    for name in STILLS:
        (tmp_path / name).write_text((ROOT / "scenes" / name).read_text())
        paths.append(tmp_path / name)
    (tmp_path / "anim.toml").write_text(ANIM.format(output="anim.png", frames=7))
    (tmp_path / "gif.toml").write_text(ANIM.format(output="anim.gif", frames=5))
    return [str(p) for p in paths + [tmp_path / "anim.toml", tmp_path / "gif.toml"]]


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir())
            if p.suffix != ".jsonl"}


def test_in_process_batch_writes_what_the_cli_writes_and_a_manifest(tmp_path):
    scenes = _scenes(tmp_path)
    assert main(["render", *scenes, "--out-dir", str(tmp_path / "cli"), "--quiet",
                 *[a for s in SIZE for a in ("--set", s)]]) == 0
    records = batch.render_many(scenes, None, SIZE, out_dir=str(tmp_path / "batch"))
    assert _files(tmp_path / "batch") == _files(tmp_path / "cli")
    lines = [json.loads(line) for line in
             (tmp_path / "batch" / "rasterizer-manifest.jsonl").read_text().splitlines()]
    assert lines == records and len(lines) == 3 + 7 + 1
    import hashlib
    for rec in lines:
        assert set(rec) == {"scene", "frame", "path", "sha256", "seconds", "worker"}
        assert hashlib.sha256(Path(rec["path"]).read_bytes()).hexdigest() == rec["sha256"]
        assert rec["worker"].startswith("local:")


def test_the_cluster_writes_byte_identical_outputs(tmp_path, cluster):
    client, threads = cluster
    scenes = _scenes(tmp_path)
    batch.render_many(scenes, None, SIZE, out_dir=str(tmp_path / "here"))
    records = batch.render_many(scenes, client, SIZE, out_dir=str(tmp_path / "there"),
                                chunk=2, numba_threads=threads)
    assert _files(tmp_path / "there") == _files(tmp_path / "here")
    workers = {r["worker"] for r in records}
    assert workers <= set(client.scheduler_info()["workers"]) and len(records) == 11
    frames = sorted(r["frame"] for r in records if r["path"].endswith(tuple(
        f"anim_{k:04d}.png" for k in range(7))))
    assert frames == list(range(7))


def test_resume_skips_done_frames_and_redoes_a_deleted_one(tmp_path, cluster):
    client, threads = cluster
    (tmp_path / "anim.toml").write_text(ANIM.format(output="a.png", frames=6))
    scene, out = [str(tmp_path / "anim.toml")], tmp_path / "out"
    first = batch.render_many(scene, client, out_dir=str(out), chunk=2, numba_threads=threads)
    assert len(first) == 6
    before = _files(out)
    (out / "a_0004.png").unlink()
    (out / "a_0001.png").write_bytes(b"not the frame")           # changed: redone too
    again = batch.render_many(scene, client, out_dir=str(out), chunk=2, resume=True,
                              numba_threads=threads)
    assert sorted(r["frame"] for r in again) == [1, 4]
    assert _files(out) == before
    nothing = batch.render_many(scene, None, out_dir=str(out), resume=True)
    assert nothing == []
    manifest = (out / "rasterizer-manifest.jsonl").read_text().splitlines()
    assert len(manifest) == 8


def test_a_killed_worker_loses_no_frame(tmp_path):
    """A worker process killed while it renders: the scheduler reruns its tasks on the
    other worker (a fresh cluster: this one loses a worker)."""
    distributed = pytest.importorskip("distributed")
    (tmp_path / "anim.toml").write_text(ANIM.format(output="a.png", frames=40).replace(
        "width = 80\nheight = 60", "width = 640\nheight = 480"))
    scene = [str(tmp_path / "anim.toml")]
    batch.render_many(scene, None, out_dir=str(tmp_path / "here"))
    local, threads = batch.local_cluster(2, 1)
    client = distributed.Client(local)
    try:
        pids = client.run(os.getpid)
        victim = sorted(pids)[0]
        killed = []

        def progress(n):        # after the first frames land, kill one worker's process
            if not killed:
                os.kill(pids[victim], signal.SIGKILL)
                killed.append(victim)

        records = batch.render_many(scene, client, out_dir=str(tmp_path / "there"), chunk=2,
                                    numba_threads=threads, progress=progress)
    finally:
        client.close()
        local.close()
    assert killed
    assert _files(tmp_path / "there") == _files(tmp_path / "here")
    assert sorted(r["frame"] for r in records) == list(range(40))


def test_a_scene_failing_on_a_worker_is_named_and_the_others_finish(tmp_path, cluster,
                                                                    capsys):
    """Out of memory for its size on the workers only: their address space is capped
    (RLIMIT_AS, a real limit) below what a 8192x8192 frame needs; the client is not."""
    client, threads = cluster

    def cap():
        import resource
        size = next(int(line.split()[1]) * 1024 for line in open("/proc/self/status")
                    if line.startswith("VmSize:"))
        resource.setrlimit(resource.RLIMIT_AS, (size + (2 << 30), resource.RLIM_INFINITY))

    scenes = _scenes(tmp_path)[:2]
    big = tmp_path / "big.toml"
    big.write_text('version = 1\n[render]\nwidth = 8192\nheight = 8192\n[camera]\n'
                   'eye = [0, 1.5, 5]\n[[objects]]\nmesh = "torus"\n')
    bad = tmp_path / "bad.toml"
    bad.write_text('version = 1\n[camera]\neye = [0, 1, 4]\n[[objects]]\nmesh = "torsu"\n')
    client.run(cap)
    try:
        code = main(["render", str(scenes[0]), str(big), str(bad), str(scenes[1]),
                     "--out-dir", str(tmp_path / "o"), "--scheduler",
                     client.scheduler.address])
    finally:
        client.restart()                        # fresh workers, without the cap
    assert code == 1
    captured = capsys.readouterr()
    assert "bad.toml: objects[0].mesh: file 'torsu' not found" in captured.err
    assert f"rasterizer: error: {big}: render of " in captured.err
    assert "needs about" in captured.err and "memory is available" in captured.err
    assert "4 scenes, 2 frames" in captured.out and "2 failed" in captured.out
    assert sorted(_files(tmp_path / "o")) == ["diffuse_sphere.png", "specular_spheres.png"]


def test_workers_of_the_cli_cluster_drop_only_lost_connection_errors():
    # What a worker of the CLI's own cluster logs when the interrupted CLI tears the
    # cluster down mid-heartbeat (the traceback the Ctrl-C test saw about 1 run in 10 on a
    # busy machine) is dropped; every other record passes.
    pytest.importorskip("distributed")
    import logging

    from distributed.comm.core import CommClosedError
    from tornado.iostream import StreamClosedError

    from rasterizer._dask_worker import without_disconnect_errors

    def record(exc):
        info = (type(exc), exc, exc.__traceback__) if exc is not None else None
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1,
                                 "Failed to communicate with scheduler during heartbeat.",
                                 (), info)

    def raised(exc, cause=None):
        try:
            raise exc from cause
        except type(exc) as caught:
            return caught

    closed = raised(CommClosedError("in <TCP (closed)>: Stream is closed"),
                    StreamClosedError())
    assert not without_disconnect_errors(record(closed))
    assert not without_disconnect_errors(record(raised(StreamClosedError())))
    assert not without_disconnect_errors(record(raised(RuntimeError("wrapped"), closed)))
    assert without_disconnect_errors(record(raised(ValueError("a real bug"))))
    assert without_disconnect_errors(record(None))


def test_ctrl_c_cancels_and_leaves_no_partial_file(tmp_path):
    pytest.importorskip("distributed")
    (tmp_path / "anim.toml").write_text(ANIM.format(output="a.png", frames=400).replace(
        "width = 80\nheight = 60", "width = 800\nheight = 600"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "rasterizer", "render",
                             str(tmp_path / "anim.toml"), "--out-dir", str(out),
                             "--workers", "2", "--threads-per-worker", "1", "--chunk", "1",
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 180
    while not (out.exists() and len(list(out.glob("a_*.png"))) >= 3):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no frame was written"
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()[-2000:]
    assert "Traceback" not in err.decode()
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(".tmp-")]
    assert 3 <= len([n for n in names if n.endswith(".png")]) < 400
    import imageio.v3 as iio
    for name in names:
        if name.endswith(".png"):
            assert iio.imread(out / name).shape == (600, 800, 3)      # every file complete


def test_without_the_extra_the_error_says_what_to_install(tmp_path):
    (tmp_path / "s.toml").write_text((ROOT / "scenes" / "diffuse_sphere.toml").read_text())
    code = ("import sys; sys.modules['distributed'] = None\n"
            "from rasterizer.cli import main\n"
            f"sys.exit(main(['render', {str(tmp_path / 's.toml')!r}, '--workers', '2']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip() == ("rasterizer: error: --scheduler and --workers need "
                                  "dask.distributed: pip install \"rasterizer[distributed]\"")


def test_bad_batch_arguments(tmp_path):
    with pytest.raises(ValueError, match="chunk: must be a positive integer, got 0"):
        batch.render_many([], None, chunk=0)
    with pytest.raises(ValueError, match="more threads than this machine's"):
        batch.local_cluster(2, os.cpu_count())
