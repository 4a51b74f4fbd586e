"""Numbers that fix the rendering rules; both renderers use them (README "Conventions").

- Projected vertices are snapped to a grid of 1/SUBPIXEL pixel before coverage is decided.
- Pixel (row i, column j) is sampled at its centre, (j + 0.5, i + 0.5) window units from
  the top-left corner: in fixed point ``(j*SUBPIXEL + SUBPIXEL/2, i*SUBPIXEL + SUBPIXEL/2)``.
- With several samples per pixel, sample k of an n-sample pixel sits at the centre plus
  ``SAMPLE_PATTERNS[n][k]`` sixteenths of a pixel (x right, y down): the standard
  Direct3D 11 / Vulkan patterns, exactly on the snapping grid.
  https://learn.microsoft.com/windows/win32/api/d3d11/ne-d3d11-d3d11_standard_multisample_quality_levels
- Multisampling (README "Conventions"): a piece *covers* a sample when the sample is
  inside it (top-left rule) and it is the nearest there. Each piece covering any sample of
  a pixel is shaded once for that pixel: at the centre if it covers the centre (tested as
  one more sample), else at the mean position of the samples it covers. The colour is the
  mean over the pixel's samples of their clamped colours (the background's where nothing
  covers one); depth, normal and ids are the centre's, as at one sample.
- The guard band and every other size limit are in ``rasterizer.limits``.
"""

__all__ = ["SUBPIXEL_BITS", "SUBPIXEL", "HALF_SUBPIXEL", "SAMPLE_PATTERNS",
           "sample_offsets", "raster_offsets"]

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS
HALF_SUBPIXEL = SUBPIXEL // 2

#: Sample positions per sample count, in 1/16 pixel from the pixel centre (x right, y down).
SAMPLE_PATTERNS = {
    1: ((0, 0),),
    2: ((4, 4), (-4, -4)),
    4: ((-2, -6), (6, -2), (-6, 2), (2, 6)),
    8: ((1, -3), (-1, 3), (5, 1), (-3, -5), (-5, 5), (-7, -1), (3, 7), (7, -7)),
    16: ((1, 1), (-1, -3), (-3, 2), (4, -1), (-5, -2), (2, 5), (5, 3), (3, -5),
         (-2, 6), (0, -7), (-4, -6), (-6, 4), (-8, 0), (7, -4), (6, 7), (-7, -8)),
}


def sample_offsets(samples):
    """(samples, 2) int64 offsets of the sample positions from the pixel centre, in
    1/SUBPIXEL pixel (what the raster pass adds to the centre's fixed-point position)."""
    import numpy as np
    return np.array(SAMPLE_PATTERNS[samples], np.int64) * (SUBPIXEL // 16)


def raster_offsets(samples):
    """What the raster pass tests per pixel: the centre alone for one sample, else the
    pattern's samples followed by the centre ((samples + 1, 2) int64, 1/SUBPIXEL pixel)."""
    import numpy as np
    if samples == 1:
        return sample_offsets(1)
    return np.concatenate([sample_offsets(samples), np.zeros((1, 2), np.int64)])
