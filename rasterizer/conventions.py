"""Numbers that fix the rendering rules; both renderers use them (README "Conventions").

- Projected vertices are snapped to a grid of 1/SUBPIXEL pixel before coverage is decided.
- Pixel (row i, column j) is sampled at its centre, (j + 0.5, i + 0.5) window units from
  the top-left corner: in fixed point ``(j*SUBPIXEL + SUBPIXEL/2, i*SUBPIXEL + SUBPIXEL/2)``.
- Besides the near and far planes, geometry is clipped against a guard band GUARD_BAND
  pixels outside each image edge. Nothing inside the image changes (those planes are far
  outside it), but every snapped coordinate stays below 2^29, so the int64 edge functions
  (products of two coordinates) can never overflow.
"""

__all__ = ["SUBPIXEL_BITS", "SUBPIXEL", "HALF_SUBPIXEL", "GUARD_BAND", "guard_factors"]

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS
HALF_SUBPIXEL = SUBPIXEL // 2
GUARD_BAND = 1 << 20


def guard_factors(width, height):
    """(gx, gy): the guard-band planes are ``|x| <= gx*w`` and ``|y| <= gy*w`` in clip space."""
    return 1.0 + 2.0 * GUARD_BAND / width, 1.0 + 2.0 * GUARD_BAND / height
