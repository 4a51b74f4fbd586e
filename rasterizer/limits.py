"""Every size limit of the renderer, in one place, with the assertions that tie them
together. Change a number here and the import fails if another one no longer holds.

    MAX_IMAGE_SIZE  largest width or height accepted (validated by ``as_image_size``)
    GUARD_BAND      clip planes this many pixels outside each image edge (README "Clipping")
    TILE_SIZE       edge of a screen tile; stage 5's buffers are tile-local
    MAX_SAMPLES     most samples per pixel the raster pass supports (``SAMPLE_COUNTS``)
    BBOX_DTYPE      type of a piece's pixel bounding box in ``RASTER_RECORD``
    MAX_PIECES      most screen triangles in one frame (the visibility buffer holds int32)
    MAX_PRIMITIVE_TRIANGLES  most triangles one scene-file primitive may have
    *_BYTES_PER_*   what a render (and building a primitive) needs, for the early check
                    of ``check_memory`` against the memory this process can still get

Why they hold together, for 16 samples at 16384 pixels too:
- a snapped coordinate is at most (MAX_IMAGE_SIZE + GUARD_BAND) * SUBPIXEL + 1 in
  magnitude, so it fits the int32 fields of the raster record;
- an edge function is a sum of two products of coordinate differences: below 2^63, so the
  int64 edge functions cannot overflow, also at a sample offset of half a pixel;
- a pixel column or row fits BBOX_DTYPE;
- a tile's per-sample buffers (TILE_SIZE^2 * entry_stride(MAX_SAMPLES + 1) entries: the
  samples and the centre, padded to whole groups) stay below 1 MiB per thread (per-sample
  data never leaves the tile, so 16x costs no frame-sized memory).
"""

import numbers

import numpy as np
from numba.extending import register_jitable

from rasterizer.conventions import SAMPLE_PATTERNS, SUBPIXEL

__all__ = ["MAX_IMAGE_SIZE", "GUARD_BAND", "TILE_SIZE", "TILE_PIXELS", "TILE_SHIFT", "MAX_SAMPLES",
           "SAMPLE_COUNTS", "ROW_PAD", "entry_stride", "BBOX_DTYPE", "MAX_PIECES", "as_image_size", "check_samples",
           "guard_factors", "check_encoding", "OUTPUT_ENCODINGS", "MAX_PRIMITIVE_TRIANGLES", "InsufficientMemoryError",
           "available_memory", "check_memory", "render_bytes", "BUILD_BYTES_PER_TRIANGLE"]

MAX_IMAGE_SIZE = 16384
GUARD_BAND = 1 << 20
#: llvmpipe's choice too: a tile's depth and visibility buffers stay in L2 cache.
TILE_SIZE = 64
TILE_PIXELS = TILE_SIZE * TILE_SIZE
#: log2(TILE_SIZE): a tile pixel's row is its index shifted by this.
TILE_SHIFT = TILE_SIZE.bit_length() - 1
assert 1 << TILE_SHIFT == TILE_SIZE, "TILE_SIZE must be a power of two"
#: The depth-only raster pass runs its rows in whole steps of this many pixels (LLVM's
#: vector width, so no scalar remainder loop), the extra ones masked off; tile depth
#: buffers have this many spare entries at their end for the last row's overhang. The
#: raster pass tests four pixels of a row, or four entries of a pixel, at a time
#: (``tile_raster._test_row_four``, ``_test_four``), up to three past the last: its
#: buffers and tables have the same spare entries.
ROW_PAD = 4
assert ROW_PAD >= 3


@register_jitable
def entry_stride(entries):
    """Raster entries kept per pixel in a tile's buffers for ``entries`` tested (1, or the
    S samples and the centre): 1, or rounded up to whole groups of ``ROW_PAD``. The raster
    pass tests a pixel's entries four at a time as one vector load and store
    (``tile_raster._test_four``); with S + 1 entries per pixel, the last group of one
    pixel overlapped the first of the next, whose load then waited for that store to
    reach the cache (a partly overlapping load cannot take its data from the store
    queue; the teapot's raster pass at 1920x1080, one thread: 2x 9.7 -> 7.5 ms, 4x
    12.0 -> 10.1 ms). A plain function callable from Python and from kernels
    (``register_jitable``)."""
    if entries == 1:
        return entries
    return (entries + (ROW_PAD - 1)) // ROW_PAD * ROW_PAD


SAMPLE_COUNTS = tuple(sorted(SAMPLE_PATTERNS))
MAX_SAMPLES = max(SAMPLE_COUNTS)
BBOX_DTYPE = np.int16
MAX_PIECES = np.iinfo(np.int32).max
#: A sphere of 2048 x 1024 is 4.2M triangles: ample for any image, and about 1.3 GB to
#: build (trimesh's peak).
MAX_PRIMITIVE_TRIANGLES = 4_200_000
#: Measured peaks (``/proc/self/status`` VmHWM, a uv sphere of 0.5M-8M triangles; 640x480
#: to 3840x2160 at 1 and 16 samples), rounded up: building a primitive with trimesh
#: ~330 B per triangle; a render ~50 B per triangle (packed copies, clip-space vertices,
#: screen triangles, bins; more when clipping splits faces) and ~28 B per pixel (the five
#: outputs; per-sample buffers are tile-local).
BUILD_BYTES_PER_TRIANGLE = 400
RENDER_BYTES_PER_TRIANGLE = 200
RENDER_BYTES_PER_PIXEL = 40

_MAX_COORD = (MAX_IMAGE_SIZE + GUARD_BAND) * SUBPIXEL + 1
assert _MAX_COORD <= np.iinfo(np.int32).max, "snapped coordinates must fit int32"
_MAX_DIFF = 2 * _MAX_COORD + SUBPIXEL            # a difference, a half-pixel offset included
assert 2 * _MAX_DIFF * _MAX_DIFF < 2 ** 63, "edge functions must fit int64"
assert MAX_IMAGE_SIZE - 1 <= np.iinfo(BBOX_DTYPE).max, "pixel bounds must fit BBOX_DTYPE"
# A multisampled tile keeps the pixel centre as one more sample (depth and ids are the
# centre's): MAX_SAMPLES + 1 entries per pixel, and as many fragments at most.
assert TILE_PIXELS * (MAX_SAMPLES + 1) * 3 <= np.iinfo(np.int32).max
assert TILE_PIXELS * entry_stride(MAX_SAMPLES + 1) * (8 + 4) <= 1 << 20, "tile sample buffers stay <= 1 MiB"
assert all(abs(o) <= 8 for p in SAMPLE_PATTERNS.values() for xy in p for o in xy), \
    "samples lie within half a pixel of the centre (1/16 pixel units)"


def as_image_size(width, height):
    """Validate an output size: integers in 1..MAX_IMAGE_SIZE. Returns (width, height)."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise TypeError(f"{name}: must be an integer, got {v!r}")
        if v < 1 or v > MAX_IMAGE_SIZE:
            raise ValueError(f"{name}: must be between 1 and {MAX_IMAGE_SIZE}, got {v}")
    return int(width), int(height)


def check_samples(samples):
    """Validate a sample count: one of SAMPLE_COUNTS (an int, not a bool or a string)."""
    if isinstance(samples, bool) or not isinstance(samples, numbers.Integral) \
            or samples not in SAMPLE_COUNTS:
        raise ValueError(f"samples: must be one of {', '.join(map(str, SAMPLE_COUNTS))}, "
                         f"got {samples!r}")
    return int(samples)


#: Output encodings of the colour buffer (``render(..., output_encoding=...)``).
OUTPUT_ENCODINGS = ("linear", "srgb")


def check_encoding(encoding):
    """Validate an output encoding: "linear" or "srgb"."""
    if not isinstance(encoding, str) or encoding not in OUTPUT_ENCODINGS:
        raise ValueError(f"output_encoding: must be one of "
                         f"{', '.join(map(repr, OUTPUT_ENCODINGS))}, got {encoding!r}")
    return encoding


def guard_factors(width, height):
    """(gx, gy): the guard-band planes are ``|x| <= gx*w`` and ``|y| <= gy*w`` in clip space."""
    return 1.0 + 2.0 * GUARD_BAND / width, 1.0 + 2.0 * GUARD_BAND / height


class InsufficientMemoryError(MemoryError, ValueError):
    """A render or a scene needs more memory than this process can get (raised before
    anything is allocated; a ValueError too, so the CLI reports it as bad input)."""


def available_memory():
    """Bytes this process can still allocate, as far as the OS tells: the least of the
    machine's MemAvailable, the cgroup's limit less its usage (containers), and the
    address-space rlimit less the process's size. None where none of these is known."""
    import resource
    limits = []
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            top = fh.read().strip()
        if top != "max":
            with open("/sys/fs/cgroup/memory.current") as fh:
                limits.append(int(top) - int(fh.read()))
    except (OSError, ValueError):
        pass
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    if soft != resource.RLIM_INFINITY:
        size = 0
        try:
            with open("/proc/self/status") as fh:
                for line in fh:
                    if line.startswith("VmSize:"):
                        size = int(line.split()[1]) * 1024
        except OSError:
            pass
        limits.append(soft - size)
    return max(0, min(limits)) if limits else None


def render_bytes(n_triangles, width, height):
    """Estimated peak bytes of one render of ``n_triangles`` at ``width`` x ``height``."""
    return n_triangles * RENDER_BYTES_PER_TRIANGLE + width * height * RENDER_BYTES_PER_PIXEL


def check_memory(needed, what):
    """Raise InsufficientMemoryError when ``needed`` bytes exceed ``available_memory()``."""
    have = available_memory()
    if have is not None and needed > have:
        raise InsufficientMemoryError(
            f"{what}: needs about {needed / 1e9:.1f} GB, only {have / 1e9:.1f} GB of memory "
            "is available; render a smaller image or fewer triangles")
