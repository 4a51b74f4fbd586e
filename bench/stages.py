"""Per-stage times of the fast renderer and statistics of its tiles, from instrumented
runs (``render_packed(..., timings=...)``), to locate a regression."""

import numpy as np

from rasterizer.limits import TILE_SIZE
from rasterizer.pipeline import Workspace, pack_scene, render_packed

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
