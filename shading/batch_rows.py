"""The layout of the batch scratch array (``shading.batch``): one flat float64 array per
thread, row r starting at ``r * BATCH``. Every kernel addresses it as one base pointer plus
a constant offset, so LLVM can prove the rows never overlap and vectorise the loops over a
batch without run-time alias checks. (A module of its own: ``shading.textures`` works in
rows of it too, and ``shading.batch`` imports ``shading.textures``.)"""

import numpy as np

__all__ = ["BATCH", "SCRATCH_ROWS", "B0", "B1", "B2", "INV_S", "PX", "PY", "PZ", "NX", "NY",
           "NZ", "VX", "VY", "VZ", "AR", "AG", "AB", "SR", "SG", "SB", "COS", "LIT", "POWER",
           "BASE", "TR", "TG", "TB", "FALL", "VIS", "U", "V", "DUDX", "DVDX", "DUDY", "DVDY",
           "XR", "XG", "XB", "LEVEL", "MIX", "LX", "LY", "LZ", "FOOTPRINT_0", "FOOTPRINT_1"]

#: Most fragments (or faces) in one batch. Each batch costs a few hundred ns besides its
#: fragments (its calls, each run's per-piece set-up, loop remainders): 256 against 64,
#: Gouraud and Phong frames 3-10% shorter at 1920x1080 and 512x512, flat and
#: multisampled ones unchanged (best of three alternating processes, session 24); 32 was
#: 15-25% slower. The rows of a Phong batch (~50 KiB) then live in L2, not L1.
BATCH = 256
#: Rows: barycentrics and 1/s (written by the caller), surface point, normal, view vector,
#: A and S, the specular term's working rows, T, the shadow visibility, UV and its
#: screen derivatives, a texel's RGB, the texture sampler's working rows (each point's
#: mip level and mix), the unit direction to the light being added, then the sampler's
#: bilinear footprints per level (first texel, steps right and down, four weights).
#: (Unsigned offsets: Numba adds a negative-index check to signed ones, and adding a
#: signed offset to an unsigned index would make a float.)
SCRATCH_ROWS = 56
(B0, B1, B2, INV_S, PX, PY, PZ, NX, NY, NZ, VX, VY, VZ, AR, AG, AB, SR, SG, SB, COS, LIT,
 POWER, BASE, TR, TG, TB, FALL, VIS, U, V, DUDX, DVDX, DUDY, DVDY, XR, XG, XB, LEVEL, MIX,
 LX, LY, LZ, *_footprints) = (np.uint64(k * BATCH) for k in range(SCRATCH_ROWS))
#: The two mip levels' footprint rows (``shading.textures._corners``).
FOOTPRINT_0, FOOTPRINT_1 = tuple(_footprints[:7]), tuple(_footprints[7:])
del _footprints
