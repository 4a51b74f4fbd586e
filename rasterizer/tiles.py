"""Stage 5, tile by tile. The only place that knows the order of stage 5's passes:

    raster     rasterizer.tile_raster   coverage + depth per sample -> tile visibility buffer
    shade      rasterizer.tile_shade    visible pixels by object -> float colour, normal, ids
    write-out  rasterizer.tile_output   bytes and buffers, only those asked for

``render_tiles`` runs all three; ``depth_tiles`` and ``shadow_map_tiles`` only the raster
pass (depth-only renders). Each runs a serial worker kernel on every thread
(``rasterizer.scheduling.run_workers``: one small launcher for all of them, the worker
called by address with its arguments packed). Each thread takes tiles one at a time, its
own run of consecutive tiles first, then helping the others (tile costs differ wildly;
``rasterizer.scheduling``); every variant (which optional bundles are None) compiles to
its own cached code. The render worker calls each pass by address too (the ``calls``
table of ``rasterizer.bundles``, built once per argument types by ``render_calls``): a
pass is compiled once for all the variants that share it, and the shade pass's shadow
and multisampling kernels only for scenes that use them.
"""
import numba
import numpy as np
from numba import types

from rasterizer.conventions import raster_offsets
from rasterizer.limits import TILE_SIZE, entry_stride
from rasterizer.bundles import BACKGROUND, CLEAR, RASTER, SHADE, WRITE
from rasterizer.scheduling import next_item, run_workers, unpack, worker_address
from rasterizer.tile_output import clear_tile, stream_fence, write_background, write_tile
from rasterizer.tile_raster import raster_depth_tile, raster_tile, tile_bounds
from rasterizer.tile_shade import call_table, shade_tile
from shading._calls import (address_caller, by_argument_types, is_built, kernel_address,
                            row_type)
from shading._jit import kernel

#: What the raster pass returns: the used rectangle (ux0, uy0, ux1, uy1).
_USED = types.UniTuple(types.int64, 4)

# The passes, called by address from the worker (``calls``: see ``_render_worker``).
_raster = address_caller(raster_tile, returns=_USED)
_clear = address_caller(clear_tile)
_shade = address_caller(shade_tile)
_write = address_caller(write_tile)
_background = address_caller(write_background)

__all__ = ["render_tiles", "render_arguments", "render_features", "render_calls",
           "render_calls_built", "render_groups", "depth_tiles", "shadow_map_tiles"]

def render_arguments(bins, pieces, masks, surface, shading, prelit, colors, targets, wants,
                     scratch, offsets, tiles_x, passes=3):
    """The arguments of a render, as ``render_calls`` and ``render_groups`` take them (see
    ``render_tiles``)."""
    return (bins, pieces, masks, surface, shading, prelit, colors, targets, wants, scratch,
            offsets, tiles_x, passes)


def render_tiles(bins, pieces, masks, surface, shading, prelit, colors, targets, wants,
                 scratch, offsets, tiles_x, workers, passes=3, cold=None):
    """Rasterize, shade and write out every tile.

    Parameters
    ----------
    bins, pieces, masks, surface, shading : rasterizer.bundles
    prelit, colors : rasterizer.bundles or None
    targets : rasterizer.bundles.Targets
        Out: every buffer ``wants`` names, and colour.
    wants : rasterizer.bundles.Wants
    scratch : rasterizer.bundles.Scratch
        One row per thread, sized for ``offsets``.
    offsets : (R, 2) int64
        What the raster pass tests per pixel (``rasterizer.conventions.raster_offsets``):
        the centre alone, or S samples and then the centre.
    tiles_x, workers : int
        Tiles per row; threads taking tiles (``numba.get_num_threads()``: called in a
        kernel, it would make the kernel uncacheable; ``rasterizer.scheduling``).
    passes : int
        3 (all passes); 1 or 2 stop after the raster or shade pass, leaving the outputs
        unwritten: only for timing the passes separately.
    cold : rasterizer.compile_ahead.ColdStart, optional
        A helper process compiling some of the kernels (a cold start).
    """
    args = render_arguments(bins, pieces, masks, surface, shading, prelit, colors, targets,
                            wants, scratch, offsets, tiles_x, passes)
    features = render_features(args)
    address, calls = by_argument_types(_render_worker, args, lambda: render_calls(
        args, *features, hook=None if cold is None else cold.hook), extra=features)
    if cold is not None:
        cold.finish()           # (the helper's packing of the worker's argument groups)
    run_workers(_render_worker, render_groups(args, calls), workers, address)


def render_features(args):
    """(shadows, multisampled) of ``render_arguments``: whether any light has a shadow
    map, whether there are several samples per pixel."""
    shading, offsets = args[4], args[10]
    return shading.shadow_maps.shape[0] > 0, offsets.shape[0] > 1


def render_calls_built(args):
    """Whether this process has the render worker and its calls for the types of
    ``args`` (``render_arguments``)."""
    return is_built(_render_worker, args, render_features(args))


def render_calls(args, shadows, multisampled, hook=None):
    """The worker's address and the table of what it and the shade pass call by address
    (``rasterizer.tile_shade.call_table``), for these argument types (``args``:
    ``render_arguments``) and features (``render_features``). ``hook``: passed to every
    ``shading._calls.kernel_address`` (``rasterizer.compile_ahead``)."""
    (bins, pieces, masks, surface, shading, prelit, colors, targets, wants, scratch,
     offsets) = args[:11]
    i64 = types.int64
    row = {name: row_type(numba.typeof(getattr(scratch, name))) for name in scratch._fields}
    calls = call_table(bins, pieces, surface, shading, prelit, wants, offsets, row,
                       shadows, multisampled, hook)
    calls[RASTER] = kernel_address(
        raster_tile, (i64, numba.typeof(bins), numba.typeof(pieces), numba.typeof(masks), i64,
                      i64, i64, numba.typeof(offsets), row["zbuf"], row["vis"],
                      row["edge_table"], row["depth_table"]), hook)
    lanes = (numba.typeof(targets), numba.typeof(wants), numba.typeof(scratch), i64)
    calls[CLEAR] = kernel_address(clear_tile, (i64, i64, _USED) + lanes, hook)
    calls[WRITE] = kernel_address(write_tile, (i64, i64, _USED) + lanes, hook)
    calls[BACKGROUND] = kernel_address(write_background, (i64, i64) + lanes[:2], hook)
    calls[SHADE] = kernel_address(shade_tile, (
        i64, i64, _USED, numba.typeof(bins), numba.typeof(pieces), numba.typeof(surface),
        numba.typeof(shading), numba.typeof(prelit), numba.typeof(colors), numba.typeof(wants),
        numba.typeof(scratch), i64, numba.typeof(offsets), numba.typeof(calls)), hook)
    return worker_address(_render_worker, render_groups(args, calls), hook), calls


def render_groups(args, calls):
    """The render worker's arguments in two groups: what every variant has the same types
    of, and the optional bundles (``scheduling.run_workers``: one compiled packing of the
    first for all variants)."""
    (bins, pieces, masks, surface, shading, prelit, colors, targets, wants, scratch, offsets,
     tiles_x, passes) = args
    return ((bins, pieces, surface, shading, targets, wants, scratch, offsets, tiles_x, passes,
             calls), (masks, prelit, colors))


@kernel
def _render_worker(state, worker, workers, tid, packed):
    """One thread's tiles, one at a time (``rasterizer.scheduling.next_item``). Each pass
    is its own compiled function, called by address from the table ``calls`` (once per
    tile; no reference counts change: packed arrays have no owner): no function links in
    another pass, so each is compiled once for all the variants that share it."""
    shared, optional = unpack(packed)
    (bins, pieces, surface, shading, targets, wants, scratch, offsets, tiles_x, passes,
     calls) = unpack(shared)
    masks, prelit, colors = unpack(optional)
    width, height = np.int64(targets.width), np.int64(targets.height)
    tiles_x = np.int64(tiles_x)             # (the type the passes were compiled for)
    n_tiles = bins.tile_start.shape[0] - 1
    tile, seg = next_item(state, worker, worker, n_tiles, workers)
    while tile >= 0:
        if bins.tile_start[tile + 1] == bins.tile_start[tile]:
            if passes >= 3:             # writing an empty tile is write-out, in timings too
                _background(calls[BACKGROUND], (tile, tiles_x, targets, wants))
        else:
            used = _raster(calls[RASTER], (
                tile, bins, pieces, masks, tiles_x, width, height, offsets, scratch.zbuf[tid],
                scratch.vis[tid], scratch.edge_table[tid], scratch.depth_table[tid]))
            if passes >= 2:
                _clear(calls[CLEAR], (tile, tiles_x, used, targets, wants, scratch, tid))
                _shade(calls[SHADE], (tile, tiles_x, used, bins, pieces, surface, shading,
                                      prelit, colors, wants, scratch, tid, offsets, calls))
            if passes >= 3:
                _write(calls[WRITE], (tile, tiles_x, used, targets, wants, scratch, tid))
        tile, seg = next_item(state, worker, seg, n_tiles, workers)
    stream_fence()                      # the write-out's streaming stores, before the join


def depth_tiles(bins, pieces, masks, offsets, scratch, tiles_x, workers, out_z):
    """Depth-only render: the nearest z/w (NDC depth) at every sample.

    Parameters
    ----------
    bins, pieces : rasterizer.bundles
    masks : rasterizer.bundles.Masks or None
        As ``render_tiles``.
    offsets : (S, 2) int64
        Sample offsets (``rasterizer.conventions.sample_offsets``).
    scratch : rasterizer.bundles.Scratch
        Only ``zbuf`` and ``vis`` are used, S samples per pixel.
    tiles_x, workers : int
        As ``render_tiles``.
    out_z : (H, W, S) float64
        Out: z/w per sample, inf where nothing covers it.
    """
    run_workers(_depth_worker, ((bins, pieces, masks, offsets, scratch, tiles_x, out_z),),
                workers)


@kernel
def _depth_worker(state, worker, workers, tid, packed):
    """One thread's tiles of ``depth_tiles``."""
    bins, pieces, masks, offsets, scratch, tiles_x, out_z = unpack(unpack(packed)[0])
    n_tiles = bins.tile_start.shape[0] - 1
    tile, seg = next_item(state, worker, worker, n_tiles, workers)
    while tile >= 0:
        _depth_tile(tile, bins, pieces, masks, offsets, scratch, tid, tiles_x, out_z)
        tile, seg = next_item(state, worker, seg, n_tiles, workers)


@kernel
def _depth_tile(tile, bins, pieces, masks, offsets, scratch, tid, tiles_x, out_z):
    """One tile of ``depth_tiles``."""
    height, width = out_z.shape[0], out_z.shape[1]
    samples = np.uint64(offsets.shape[0])
    stride = np.uint64(entry_stride(offsets.shape[0]))
    zbuf = scratch.zbuf[tid]
    ux0, uy0, ux1, uy1 = raster_tile(tile, bins, pieces, masks, tiles_x, width,
                                     height, offsets, zbuf, scratch.vis[tid],
                                     scratch.edge_table[tid], scratch.depth_table[tid])
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, width, height)
    for i in range(y0, y1 + 1):
        for j in range(x0, x1 + 1):
            inside = ux0 <= j <= ux1 and uy0 <= i <= uy1
            k = np.uint64((i - y0) * TILE_SIZE + (j - x0)) * stride
            for s in range(samples):
                out_z[i, j, s] = zbuf[k + s] if inside else np.inf


def shadow_map_tiles(bins, pieces, masks, scratch, rect, tiles_x, size, ortho, near, far,
                     workers, out_depth):
    """Depth-only render at the pixel centre, as linear depth along the view axis for a
    shadow map (``rasterizer.shadow_pass``): orthographic ``((far - near) z + far + near)
    / 2``, perspective ``2 near far / (far + near - z (far - near))`` of z/w; inf where
    nothing is drawn.

    Parameters
    ----------
    bins, pieces : rasterizer.bundles
    masks : rasterizer.bundles.Masks or None
        As ``render_tiles``: an alpha-masked object casts no shadow where its texture's
        alpha, sampled at the texel centre as seen from the light, is below the cutoff.
    scratch : rasterizer.bundles.Scratch
        Only ``zbuf`` is used, one entry per texel.
    rect : (4,) int64
        Inclusive tile columns and rows (tx0, ty0, tx1, ty1) of the tiles with pieces:
        tiles outside it are not written (lookups treat them as empty).
    tiles_x, size : int
        Tiles per row; the map's edge in texels.
    ortho : bool
    near, far : float
    workers : int
        As ``render_tiles``.
    out_depth : (size * size,) float32
        Out: row-major linear depth, within ``rect``.
    """
    run_workers(_shadow_worker, ((bins, pieces, masks, scratch, rect, tiles_x, size, ortho,
                                  near, far, raster_offsets(1), out_depth),), workers)


@kernel
def _shadow_worker(state, worker, workers, tid, packed):
    """One thread's tiles of ``shadow_map_tiles``: those within ``rect``."""
    (bins, pieces, masks, scratch, rect, tiles_x, size, ortho, near, far, offsets,
     out_depth) = unpack(unpack(packed)[0])
    n_tiles = bins.tile_start.shape[0] - 1
    tile, seg = next_item(state, worker, worker, n_tiles, workers)
    while tile >= 0:
        tx, ty = tile % tiles_x, tile // tiles_x
        if rect[0] <= tx <= rect[2] and rect[1] <= ty <= rect[3]:
            _shadow_tile(tile, bins, pieces, masks, scratch, tid, tiles_x, size, ortho, near,
                         far, offsets, out_depth)
        tile, seg = next_item(state, worker, seg, n_tiles, workers)


@kernel
def _shadow_tile(tile, bins, pieces, masks, scratch, tid, tiles_x, size, ortho, near, far,
                 offsets, out_depth):
    """One tile of ``shadow_map_tiles``."""
    x0, y0, x1, y1 = tile_bounds(tile, tiles_x, size, size)
    empty = bins.tile_start[tile + 1] == bins.tile_start[tile]
    ux0, uy0, ux1, uy1 = x1 + 1, y1 + 1, x0 - 1, y0 - 1
    zbuf = scratch.zbuf[tid]
    if not empty:
        ux0, uy0, ux1, uy1 = raster_depth_tile(tile, bins, pieces, masks, tiles_x, size, size,
                                               offsets, zbuf)
    a, b = (far - near) * 0.5, (far + near) * 0.5
    two_nf, fpn, fmn = 2.0 * near * far, far + near, far - near
    inf = np.float32(np.inf)
    for i in range(y0, y1 + 1):
        row = np.uint64(i * size)
        if i < uy0 or i > uy1:              # nothing drawn on this row (contiguous fills)
            for j in range(np.uint64(x0), np.uint64(x1 + 1)):
                out_depth[row + j] = inf
            continue
        for j in range(np.uint64(x0), np.uint64(ux0)):
            out_depth[row + j] = inf
        for j in range(np.uint64(ux1 + 1), np.uint64(x1 + 1)):
            out_depth[row + j] = inf
        t = np.uint64((i - y0) * TILE_SIZE - x0)
        for j in range(np.uint64(ux0), np.uint64(ux1 + 1)):
            z = zbuf[t + j]
            d = a * z + b if ortho else two_nf / (fpn - z * fmn)
            out_depth[row + j] = np.float32(d) if z != np.inf else inf
