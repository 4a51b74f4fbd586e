"""Per-stage times of the fast renderer and statistics of its tiles, from instrumented
runs (``render_packed(..., timings=...)``), to locate a regression; and the raster pass
alone on one thread (``raster_pass_times``), the steadiest number on a shared host."""

import time

import numpy as np

import rasterizer.pipeline as pipeline
from rasterizer.limits import TILE_SIZE
from rasterizer.pipeline import Workspace, pack_scene, render_packed
from rasterizer.tile_raster import raster_tile
from shading._jit import entry_kernel

STAGES = ("vertex", "clip", "setup", "binning", "raster", "shade", "write-out")


def stage_times(scene, width, height, rounds=7):
    """Median seconds per stage over ``rounds`` steady-state colour-only renders."""
    packed, ws = pack_scene(scene), Workspace()
    render_packed(packed, scene.camera, width, height, ("color",), workspace=ws)
    runs = []
    for _ in range(rounds):
        t = {}
        render_packed(packed, scene.camera, width, height, ("color",), timings=t, workspace=ws)
        runs.append(t)
    return {stage: float(np.median([r.get(stage, 0.0) for r in runs])) for stage in STAGES}


def tile_statistics(scene, width, height):
    """Pieces per tile (mean, max), and how many tiles are empty, partly or fully covered."""
    info = {}
    frame = render_packed(pack_scene(scene), scene.camera, width, height, ("object_id",),
                          timings=info)
    covered = frame.object_id >= 0
    ty, tx = -(-height // TILE_SIZE), -(-width // TILE_SIZE)
    full = partial = empty = 0
    for i in range(ty):
        for j in range(tx):
            c = covered[i * TILE_SIZE:(i + 1) * TILE_SIZE, j * TILE_SIZE:(j + 1) * TILE_SIZE]
            if c.all():
                full += 1
            elif c.any():
                partial += 1
            else:
                empty += 1
    per_tile = info["tile_pieces"]
    return {"tiles": int(len(per_tile)), "pieces": info["pieces"],
            "pieces_per_tile_mean": float(per_tile.mean()),
            "pieces_per_tile_max": int(per_tile.max()), "empty_tiles": empty,
            "partial_tiles": partial, "full_tiles": full}


@entry_kernel
def _raster_every_tile(bins, pieces, masks, tiles_x, width, height, offsets, scratch):
    """``raster_tile`` of every tile in turn, on the calling thread (scratch row 0)."""
    used = 0
    for tile in range(len(bins.tile_start) - 1):
        ux0, uy0, ux1, uy1 = raster_tile(tile, bins, pieces, masks, tiles_x, width, height,
                                         offsets, scratch.zbuf[0], scratch.vis[0],
                                         scratch.edge_table[0], scratch.depth_table[0])
        used += max(ux1 - ux0 + 1, 0) * max(uy1 - uy0 + 1, 0)
    return used


def raster_pass_times(scene, width, height, samples=(1, 4, 16), rounds=9):
    """Median seconds of the raster pass alone over every tile of a frame, on one thread
    (no parallel launch, no other pass, no Python), per sample count: the steadiest of
    the bench's numbers (two runs in a quiet hour of this shared host agreed within ~2%
    where frame times swung 1.5x; a busy hour moves it too). Stage 5's arguments are
    those of a real render of ``scene`` (``pipeline.render_tiles`` is wrapped for that
    one call)."""
    packed = pack_scene(scene)
    real, captured = pipeline.render_tiles, {}

    def capture(*args, **kwargs):
        captured["args"] = args
        return real(*args, **kwargs)
    out = {}
    for s in samples:
        pipeline.render_tiles = capture
        try:
            render_packed(packed, scene.camera, width, height, ("color",), samples=s)
        finally:
            pipeline.render_tiles = real
        bins, pieces, masks = captured["args"][:3]
        scratch, offsets, tiles_x = captured["args"][9:12]
        args = (bins, pieces, masks, tiles_x, width, height, offsets, scratch)
        _raster_every_tile(*args)
        runs = []
        for _ in range(rounds):
            start = time.perf_counter()
            _raster_every_tile(*args)
            runs.append(time.perf_counter() - start)
        out[s] = float(np.median(runs))
    return out
