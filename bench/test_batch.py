"""Batches on a Dask cluster (rasterizer.batch): a 240-frame turntable of the bunny at
640x480, colour PNG, in this process (2 Numba threads) against a LocalCluster of 2 worker
processes with 1 Numba thread each, on this machine. Reported: frames/s of both, their
ratio, and the per-frame overhead of the cluster (scheduling, transfer, encoding and
writing on the client), from the workers' own per-frame render times."""

import time

import pytest

from bench.scenes import MESH_DIR
from rasterizer import batch

SCENE = """version = 1
[render]
width = 640
height = 480
output = "bunny.png"
[camera]
eye = [0.35, 0.3, 1]
frame = "all"
[[lights]]
type = "point"
position = [30, 40, 60]
[[objects]]
mesh = "{mesh}"
shading = "phong"
[animation]
frames = 240
orbit_degrees = 360
"""


def test_turntable_in_process_vs_two_workers(benchmark, note, tmp_path):
    distributed = pytest.importorskip("distributed")
    mesh = MESH_DIR / "bunny.obj"
    if not mesh.exists():
        pytest.skip(f"{mesh} not available")
    scene = tmp_path / "turntable.toml"
    scene.write_text(SCENE.format(mesh=mesh))
    batch.render_many([str(scene)], None, out_dir=str(tmp_path / "warm"),
                      overrides=["animation.frames=2"])                      # compiled
    start = time.perf_counter()
    local = batch.render_many([str(scene)], None, out_dir=str(tmp_path / "here"))
    here = time.perf_counter() - start
    cluster, threads = batch.local_cluster(2, 1)
    client = distributed.Client(cluster)
    try:
        batch.render_many([str(scene)], client, out_dir=str(tmp_path / "warm2"),
                          overrides=["animation.frames=2"], numba_threads=threads)
        start = time.perf_counter()
        records = benchmark.pedantic(
            batch.render_many, args=([str(scene)], client),
            kwargs=dict(out_dir=str(tmp_path / "there"), numba_threads=threads),
            rounds=1, iterations=1)
        there = time.perf_counter() - start
    finally:
        client.close()
        cluster.close()
    frames = len(records)
    assert frames == len(local) == 240
    per_frame_here = sum(r["seconds"] for r in local) / frames
    per_frame_there = sum(r["seconds"] for r in records) / frames
    overhead = (there * 2 - per_frame_there * frames) / frames
    benchmark.extra_info.update(in_process_s=here, cluster_s=there, overhead_s=overhead,
                                render_s_per_frame_cluster=per_frame_there,
                                render_s_per_frame_in_process=per_frame_here)
    note(f"turntable bunny 240 x 640x480: in-process {frames / here:.1f} frames/s "
         f"({per_frame_here * 1e3:.1f} ms render per frame, 2 threads); --workers 2 x 1 "
         f"thread {frames / there:.1f} frames/s ({per_frame_there * 1e3:.1f} ms render per "
         f"frame per worker); cluster/in-process {here / there:.2f}; overhead per frame "
         f"{overhead * 1e3:.1f} ms (wall x workers - render time, / frames)")
