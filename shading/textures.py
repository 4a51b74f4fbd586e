"""Textures: validated RGBA images, their mipmaps, and the sampler the kernels use.

Conventions (README "Conventions", both renderers):

- UV (0, 0) is the bottom-left corner of the image and (1, 1) the top-right (OBJ/OpenGL);
  texel (row r, column c) of a level W x H has its centre at ``u = (c + 0.5)/W``,
  ``v = 1 - (r + 0.5)/H``.
- Colour space: texel values are used as they are ("linear", the default) or decoded from
  sRGB first ("srgb", IEC 61966-2-1); alpha is never decoded. Mipmaps are built from the
  decoded values.
- Mipmaps: level k+1 halves each side of level k (``max(1, n // 2)``) with an exact box
  filter: output texel i averages the input over [i*r, (i+1)*r), r = n / (n // 2), each
  input texel weighted by how much of it lies inside (2 texels for even n, 3 with two
  partial ones for odd n). Built once per texture and colour space, kept on the Texture.
- Level of detail from the exact screen derivatives of (u, v) (``rasterizer.tile_shade``
  and the reference carry the barycentric gradients through the perspective divide):
  ``rho_x = |(du/dx * W, dv/dx * H)|``, ``rho_y`` likewise, W x H the level-0 size.
- Filters: "nearest" (level 0, the texel containing (u, v)); "bilinear" (level 0);
  "trilinear" (``lambda = log2(max(rho_x, rho_y))``, clamped to [0, levels - 1]: bilinear
  at floor(lambda) and the next level, mixed by the fraction); "anisotropic" (the Vulkan
  specification's example method: ``eta = min(rho_max / rho_min, max_anisotropy)``,
  ``N = ceil(eta)`` taps at ``lambda = log2(rho_max / eta)``, at pixel offsets
  ``i / (N + 1) - 1/2``, i = 1..N, along the screen axis of ``rho_max``, averaged, on
  level floor(lambda); mixed (trilinear) with the mean of ``ceil(N / 2)`` taps placed
  the same way on the next level, whose texels are twice as long; tap positions follow
  the derivatives: ``u + d * du/dx``).
- Wrap modes per axis, applied to texel indices of each level: "repeat" (i mod n),
  "clamp" (to the edge texel), "mirror" (mirrored repeat: i mod 2n, reflected).

``sample_texture`` is compiled out of line (not inlined into every caller: it holds eight
bilinear lookups, and inlining it everywhere multiplied the first compile by three).

Kernels read every texture of a scene from one flat (N, 4) float32 array: object o's
texture ``slot`` (0 base colour, 1 normal map) has its level k at ``levels[o, slot, k]``
= (first texel, width, height), row-major, row 0 at the top.
"""

import math
import os

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from shading._jit import inline_kernel, kernel
from shading.batch_rows import (BATCH, DUDX, DUDY, DVDX, DVDY, FOOTPRINT_0, FOOTPRINT_1, LEVEL, MIX,
                                 U, V, XB, XG, XR)
from shading._simd import data_pointers, load_four, splat

__all__ = ["Texture", "FILTERS", "WRAPS", "COLOR_SPACES", "MAX_LEVELS", "build_mipmaps",
           "srgb_to_linear", "linear_to_srgb", "sample_texture", "sample_bilinear",
           "P_FILTER", "P_WRAP_S", "P_WRAP_T", "P_ANISOTROPY", "P_ALPHA_MASK", "P_CUTOFF",
           "P_NORMAL_SCALE", "P_LEVELS", "P_NORMAL_LEVELS", "PARAM_WIDTH", "face_uv", "uv_at",
           "sample_rows",
           "BASE_SLOT", "NORMAL_SLOT"]

#: Filter name -> integer code used inside the kernels.
FILTERS = {"nearest": 0, "bilinear": 1, "trilinear": 2, "anisotropic": 3}
#: Wrap mode name -> integer code.
WRAPS = {"repeat": 0, "clamp": 1, "mirror": 2}
#: Texture colour space name -> integer code.
COLOR_SPACES = {"linear": 0, "srgb": 1}
NEAREST, BILINEAR, TRILINEAR, ANISOTROPIC = range(4)
REPEAT, CLAMP, MIRROR = range(3)
#: Mip levels a texture can have (a 16384-texel side has 15).
MAX_LEVELS = 16
#: Texture slots of an object.
BASE_SLOT, NORMAL_SLOT = 0, 1

#: Columns of the per-object (O, PARAM_WIDTH) float64 sampler array the kernels read:
#: filter, wrap s/t codes, max anisotropy, alpha mask (1 = mask), alpha cutoff, normal
#: map scale, mip levels of the base colour texture and of the normal map (0 = none).
(P_FILTER, P_WRAP_S, P_WRAP_T, P_ANISOTROPY, P_ALPHA_MASK, P_CUTOFF, P_NORMAL_SCALE,
 P_LEVELS, P_NORMAL_LEVELS) = range(9)
PARAM_WIDTH = 9


def srgb_to_linear(c):
    """IEC 61966-2-1 decoding of values in [0, 1] (float64 ndarray)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c):
    """IEC 61966-2-1 encoding of values in [0, 1] (float64 ndarray)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def _halve(a, axis):
    """One axis of a mip step: exact box filter from n to max(1, n // 2) texels."""
    n = a.shape[axis]
    if n == 1:
        return a
    m = n // 2
    a = np.moveaxis(a, axis, 0)
    if n % 2 == 0:
        out = (a[0::2] + a[1::2]) * 0.5
    else:
        r = n / m
        start = np.arange(m) * r
        end = start + r
        out = np.zeros((m,) + a.shape[1:])
        for tap in range(4):    # an interval of length r < 3 touches at most 4 texels
            j = np.floor(start).astype(np.int64) + tap
            weight = np.clip(np.minimum(end, j + 1) - np.maximum(start, j), 0.0, None) / r
            jj = np.minimum(j, n - 1)
            out += a[jj] * weight.reshape((m,) + (1,) * (a.ndim - 1))
    return np.moveaxis(out, 0, axis)


def build_mipmaps(image):
    """Mip levels of an (H, W, C) float image: [level 0 (the image), ..., 1 x 1], each
    float64 (see the module's conventions for the filter)."""
    levels = [np.asarray(image, np.float64)]
    while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
        levels.append(_halve(_halve(levels[-1], 0), 1))
    return levels


class Texture:
    """An RGB or RGBA image for texture mapping.

    Parameters
    ----------
    image : array_like or str or os.PathLike
        (H, W, 3), (H, W, 4) or (H, W) grey; uint8 (0..255) or float in [0, 1]. A path
        is read with imageio.

    Attributes
    ----------
    image : (H, W, 3) float32 ndarray in [0, 1], row 0 at the top.
    alpha : (H, W) float32 ndarray in [0, 1] (ones for an image without alpha).
    """

    __slots__ = ("image", "alpha", "source", "_mipmaps", "_min_alpha")

    def __init__(self, image):
        self.source = None
        self._mipmaps = {}
        self._min_alpha = None
        if isinstance(image, (str, os.PathLike)):
            import imageio.v3 as iio
            path = os.fspath(image)
            if not os.path.isfile(path):
                raise ValueError(f"Texture.image: file not found: {path!r}")
            try:
                image = iio.imread(path)
            except Exception as exc:  # imageio raises many types for unreadable files
                raise ValueError(f"Texture.image: cannot read {path!r}: {exc}") from None
            self.source = path
        arr = np.asarray(image)
        if arr.dtype == object or arr.dtype.kind not in "uif" or arr.dtype == np.bool_:
            raise TypeError(f"Texture.image: must be a numeric image array, got dtype {arr.dtype}")
        if arr.ndim == 2:
            arr = np.repeat(arr[:, :, None], 3, axis=2)
        if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.shape[0] < 1 or arr.shape[1] < 1:
            raise ValueError(f"Texture.image: must have shape (H, W, 3) or (H, W, 4), "
                             f"got shape {arr.shape}")
        if max(arr.shape[:2]) > 2 ** (MAX_LEVELS - 1):
            raise ValueError(f"Texture.image: at most {2 ** (MAX_LEVELS - 1)} texels a side, "
                             f"got {arr.shape[1]}x{arr.shape[0]}")
        if arr.dtype.kind in "ui":
            if arr.dtype != np.uint8:
                raise TypeError(f"Texture.image: integer images must be uint8, got {arr.dtype}")
            arr = arr.astype(np.float32) / np.float32(255.0)
        else:
            if not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
                raise ValueError("Texture.image: float images must be finite and in [0, 1]")
            arr = arr.astype(np.float32)
        self.image = np.ascontiguousarray(arr[:, :, :3])
        self.alpha = (np.ascontiguousarray(arr[:, :, 3]) if arr.shape[2] == 4
                      else np.ones(arr.shape[:2], np.float32))

    @property
    def shape(self):
        return self.image.shape

    @property
    def has_alpha(self):
        """Whether any texel is not fully opaque."""
        return bool(np.any(self.alpha < 1.0))

    def min_alpha(self):
        """The smallest alpha of any texel (kept while ``alpha`` is the same array): no
        filtered lookup is below it (mip levels and filters are weighted means)."""
        kept = self._min_alpha
        if kept is None or kept[0] is not self.alpha:
            kept = self._min_alpha = (self.alpha, float(self.alpha.min()))
        return kept[1]

    def mipmaps(self, color_space="linear"):
        """The mip levels, RGBA float32 (h, w, 4), RGB decoded from ``color_space`` first;
        built on first use and kept while ``image`` and ``alpha`` are the same arrays."""
        kept = self._mipmaps.get(color_space)
        if kept is not None and kept[0] is self.image and kept[1] is self.alpha:
            return kept[2]
        rgb = self.image.astype(np.float64)
        if color_space == "srgb":
            rgb = srgb_to_linear(rgb)
        rgba = np.concatenate([rgb, self.alpha[:, :, None].astype(np.float64)], axis=2)
        levels = [np.ascontiguousarray(level, np.float32) for level in build_mipmaps(rgba)]
        self._mipmaps[color_space] = (self.image, self.alpha, levels)
        return levels

    def __repr__(self):
        where = f", source={self.source!r}" if self.source else ""
        return f"Texture({self.image.shape[1]}x{self.image.shape[0]}{where})"


# ----------------------------------------------------------------------------- kernels

@kernel
def _wrap(i, n, mode):
    """Texel index i wrapped into 0 .. n-1 (repeat, clamp or mirrored repeat)."""
    if mode == CLAMP:
        return min(max(i, 0), n - 1)
    if mode == MIRROR:
        t = i % (2 * n)             # Python semantics: 0 <= t < 2n
        return t if t < n else 2 * n - 1 - t
    return i % n


@kernel
def _wrap_pair(i, n, mode):
    """Indices i and i + 1 wrapped (one integer division, not two)."""
    if mode == CLAMP:
        return min(max(i, 0), n - 1), min(max(i + 1, 0), n - 1)
    if mode == MIRROR:
        n2 = 2 * n
        t0 = i % n2
        t1 = t0 + 1 if t0 + 1 < n2 else 0
        return (t0 if t0 < n else n2 - 1 - t0), (t1 if t1 < n else n2 - 1 - t1)
    # repeat: a power-of-two size (every level of a power-of-two texture) masks the
    # index (two's complement: also right for negative i) instead of dividing
    a = i & (n - 1) if n & (n - 1) == 0 else i % n
    return a, (a + 1 if a + 1 < n else 0)


@inline_kernel
def _bilinear_xy(texels, offset, width, height, x, y, wrap_s, wrap_t):
    """Bilinear RGBA (float32) of one level at texel-space (x, y) = (u W - 1/2,
    (1 - v) H - 1/2). The weights and sums are float32 like the texels (one rounding of
    1e-7 per sum, far below a byte), which spares a float64 conversion per texel read:
    the anisotropic taps are ~17% faster (microbenchmark)."""
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    tx = np.float32(x - fx0)
    ty = np.float32(y - fy0)
    x0, x1 = _wrap_pair(np.int64(fx0), width, wrap_s)
    y0, y1 = _wrap_pair(np.int64(fy0), height, wrap_t)
    one = np.float32(1.0)
    w00 = (one - tx) * (one - ty)
    w01 = tx * (one - ty)
    w10 = (one - tx) * ty
    w11 = tx * ty
    i00 = np.uint64(offset + y0 * width + x0)    # unsigned: no negative-index check
    i01 = np.uint64(offset + y0 * width + x1)
    i10 = np.uint64(offset + y1 * width + x0)
    i11 = np.uint64(offset + y1 * width + x1)
    return _blend_four(texels, i00, i01, i10, i11, w00, w01, w10, w11)


@intrinsic
def _blend_four(typingctx, texels, i00, i01, i10, i11, w00, w01, w10, w11):
    """``w00 * texels[i00] + w01 * texels[i01] + w10 * texels[i10] + w11 * texels[i11]``
    (RGBA, float32), each texel's four channels loaded and weighted as one LLVM vector:
    the operations and their order of four scalar sums, so the same bits, in a quarter
    of the instructions (LLVM leaves the scalar sums scalar: textured frames were ~1 ms
    slower at 1920x1080). ``texels``: (N, 4) float32, C-contiguous; indices uint64."""
    if not (isinstance(texels, types.Array) and texels.dtype == types.float32
            and texels.ndim == 2 and texels.layout == "C"):
        return None
    result = types.UniTuple(types.float32, 4)

    def codegen(context, builder, signature, args):
        data, = data_pointers(context, builder, signature, args, 1)
        total = None
        for index, weight in zip(args[1:5], args[5:9]):
            _, texel = load_four(builder, data, builder.mul(index, ir.Constant(index.type, 4)),
                                 ir.FloatType())
            term = builder.fmul(splat(builder, weight), texel)
            total = term if total is None else builder.fadd(total, term)
        return context.make_tuple(builder, result, [
            builder.extract_element(total, ir.Constant(ir.IntType(32), k)) for k in range(4)])
    return result(texels, i00, i01, i10, i11, w00, w01, w10, w11), codegen


@inline_kernel
def _bilinear(texels, offset, width, height, u, v, wrap_s, wrap_t):
    """Bilinear RGBA at (u, v) of one level, as float64."""
    r, g, b, a = _bilinear_xy(texels, offset, width, height, u * width - 0.5,
                              (1.0 - v) * height - 0.5, wrap_s, wrap_t)
    return np.float64(r), np.float64(g), np.float64(b), np.float64(a)


@inline_kernel
def _nearest(texels, offset, width, height, u, v, wrap_s, wrap_t):
    x = _wrap(np.int64(math.floor(u * width)), width, wrap_s)
    y = _wrap(np.int64(math.floor((1.0 - v) * height)), height, wrap_t)
    i = np.uint64(offset + y * width + x)
    return (np.float64(texels[i, 0]), np.float64(texels[i, 1]), np.float64(texels[i, 2]),
            np.float64(texels[i, 3]))


@inline_kernel
def _level(levels, o, slot, k):
    return levels[o, slot, k, 0], levels[o, slot, k, 1], levels[o, slot, k, 2]


@inline_kernel
def _sample(texels, levels, params, o, slot, u, v, dudx, dvdx, dudy, dvdy):
    """Filtered RGBA of object o's texture ``slot`` at (u, v) with screen derivatives.

    Parameters
    ----------
    texels : (N, 4) float32
        Every mip level of every texture of the scene (module docstring).
    levels : (O, 2, MAX_LEVELS, 3) int64
        (first texel, width, height) of each level of each object's textures.
    params : (O, PARAM_WIDTH) float64
        Sampler settings per object (``P_*`` columns).
    o, slot : int
    u, v : float
        Texture coordinates, (0, 0) = bottom-left.
    dudx, dvdx, dudy, dvdy : float
        Their derivatives per pixel along the image's x (right) and y (down) axes.

    Returns
    -------
    r, g, b, a : float

    Every filter but "nearest" is one loop: per level (one, or two mixed: trilinear),
    ``taps`` bilinear lookups (1, or N along the major axis; ceil(N / 2) on the coarser
    level); one or two lookups straight for bilinear and trilinear.
    """
    mode, wrap_s, wrap_t, n_levels, max_aniso = _sampler(params, o, slot)
    return _sample_at(texels, levels, o, slot, mode, wrap_s, wrap_t, n_levels, max_aniso,
                      u, v, dudx, dvdx, dudy, dvdy)


@inline_kernel
def _sampler(params, o, slot):
    """Object o's sampler settings for its texture ``slot``: (filter, wrap s, wrap t,
    mip levels, max anisotropy)."""
    return (np.int64(params[o, P_FILTER]), np.int64(params[o, P_WRAP_S]),
            np.int64(params[o, P_WRAP_T]),
            np.int64(params[o, P_LEVELS if slot == BASE_SLOT else P_NORMAL_LEVELS]),
            params[o, P_ANISOTROPY])


@inline_kernel
def _sample_at(texels, levels, o, slot, mode, wrap_s, wrap_t, n_levels, max_aniso, u, v,
               dudx, dvdx, dudy, dvdy):
    """:func:`_sample` with the sampler settings given (``_sampler``)."""
    off, w, h = _level(levels, o, slot, 0)
    if mode == NEAREST:
        return _nearest(texels, off, w, h, u, v, wrap_s, wrap_t)
    lam = -math.inf                 # level of detail (bilinear: level 0)
    taps = 1
    du = dv = 0.0
    if mode != BILINEAR and n_levels > 1:
        ax, ay = dudx * w, dvdx * h
        bx, by = dudy * w, dvdy * h
        # squared lengths: lambda = log2(rho_max / eta) = log2(rho_max^2) / 2 - log2(eta),
        # no square root for trilinear
        qx = ax * ax + ay * ay
        qy = bx * bx + by * by
        q_max = max(qx, qy)
        if q_max > 0.0:
            lam = 0.5 * math.log2(q_max)
            if mode == ANISOTROPIC:
                q_min = min(qx, qy)
                eta = min(math.sqrt(q_max / q_min), max_aniso) if q_min > 0.0 else max_aniso
                taps = np.int64(math.ceil(eta))
                du, dv = (dudx, dvdx) if qx > qy else (dudy, dvdy)
                lam -= math.log2(eta)
    # trilinear: floor(lam) and the next level mixed by the fraction, lam in [0, top]
    k0, f = np.int64(0), 0.0
    if lam > 0.0:
        d = math.floor(lam)
        if d >= n_levels - 1:
            k0 = n_levels - 1
        else:
            k0, f = np.int64(d), lam - d
    off, w, h = _level(levels, o, slot, k0)
    if taps == 1:               # bilinear or trilinear: no tap loop
        r0, g0, b0, a0 = _bilinear(texels, off, w, h, u, v, wrap_s, wrap_t)
        if not f > 0.0:
            return r0, g0, b0, a0
        off, w, h = _level(levels, o, slot, k0 + 1)
        r1, g1, b1, a1 = _bilinear(texels, off, w, h, u, v, wrap_s, wrap_t)
        return r0 + f * (r1 - r0), g0 + f * (g1 - g0), b0 + f * (b1 - b0), a0 + f * (a1 - a0)
    r0 = g0 = b0 = a0 = r1 = g1 = b1 = a1 = 0.0
    for m in range(2 if f > 0.0 else 1):
        # the coarser level's texels are twice as long: half the taps (rounded up)
        n_t = taps if m == 0 else (taps + 1) // 2
        off, w, h = _level(levels, o, slot, k0 + m)
        # tap i (1..n_t) at u + (i / (n_t + 1) - 1/2) du (one tap: the centre), stepped
        # in texel space (a division per tap cost a quarter of the loop)
        step = 1.0 / (n_t + 1.0)
        sx, sy = du * w * step, -dv * h * step
        x = (u - 0.5 * du) * w - 0.5 + sx
        y = (1.0 - (v - 0.5 * dv)) * h - 0.5 + sy
        sr = sg = sb = sa = np.float32(0.0)
        for i in range(n_t):
            tr, tg, tb, ta = _bilinear_xy(texels, off, w, h, x + i * sx, y + i * sy, wrap_s,
                                          wrap_t)
            sr += tr
            sg += tg
            sb += tb
            sa += ta
        inv = 1.0 / n_t
        if m == 0:
            r0, g0, b0, a0 = sr * inv, sg * inv, sb * inv, sa * inv
        else:
            r1, g1, b1, a1 = sr * inv, sg * inv, sb * inv, sa * inv
    if not f > 0.0:
        return r0, g0, b0, a0
    return r0 + f * (r1 - r0), g0 + f * (g1 - g0), b0 + f * (b1 - b0), a0 + f * (a1 - a0)


@kernel
def sample_texture(texels, levels, params, o, slot, u, v, dudx, dvdx, dudy, dvdy):
    """:func:`_sample` at one point (the raster pass's alpha test)."""
    return _sample(texels, levels, params, o, slot, u, v, dudx, dvdx, dudy, dvdy)


@kernel
def sample_rows(texels, levels, params, o, slot, w, first, n):
    """:func:`_sample` for points first .. first+n-1 of a batch scratch array ``w``
    (``shading.batch_rows``): u, v and the four derivatives read from rows U..DVDY, RGB
    written to rows XR..XB (the shade pass has no use for alpha). One call per batch or
    run of fragments, not per fragment (an out-of-line call costs reference counts on its
    array arguments). The sampler settings are read once: as far as LLVM knows, each
    store into ``w`` may change any array, so it read them again for every point (~0.7
    ms of a textured 1920x1080 frame)."""
    mode, wrap_s, wrap_t, n_levels, max_aniso = _sampler(params, o, slot)
    if mode == BILINEAR or mode == TRILINEAR:
        _mip_rows(texels, levels, o, slot, mode == TRILINEAR and n_levels > 1, n_levels,
                  wrap_s, wrap_t, w, first, n)
        return
    if mode == NEAREST:
        _nearest_rows(texels, levels, o, slot, wrap_s, wrap_t, w, first, n)
        return
    for k in range(np.uint64(first), np.uint64(first + n)):
        r, g, b, _ = _sample_at(texels, levels, o, slot, mode, wrap_s, wrap_t, n_levels,
                                max_aniso, w[U + k], w[V + k], w[DUDX + k], w[DVDX + k],
                                w[DUDY + k], w[DVDY + k])
        w[XR + k], w[XG + k], w[XB + k] = r, g, b


# Bilinear and trilinear filtering of a run of points (the default filter, and the
# costliest part of a textured frame) as loops over the points with the values of
# ``_sample_at``: (1) level and mix, (2) per level used, the four texels' indices and
# weights, both branch-free and without library calls, so that LLVM vectorises them (the
# level table is read from the stack, which no store into the scratch can alias, and the
# rows are constant offsets); (3) the texel loads and blends, one point at a time (a
# vector of four channels per texel). In one loop per point, with the logarithm a library
# call and the wrap modes branches, a trilinear lookup took ~36 ns (one thread, texels in
# cache, batches of 64); so, ~16.

@kernel
def _mip_rows(texels, levels, o, slot, trilinear, n_levels, wrap_s, wrap_t, w, first, n):
    """Bilinear (level 0) or trilinear lookups of points first .. first+n-1 (see
    ``sample_rows``). The two vectorised loops run to a multiple of 8 points (within the
    batch): LLVM's vector body takes 8, and its scalar remainder cost as much as the rest;
    the extra points' rows hold whatever was there, their results are never read. Each
    loop is a kernel of its own (inlined into one function they took 7.7 s to compile
    instead of 2), taking scalars and the scratch: an array argument costs a few
    reference counts and a dozen words per call."""
    top = n_levels - 1
    padded = min((n + 7) & -8, BATCH - first)
    w0, h0 = levels[o, slot, 0, 1], levels[o, slot, 0, 2]
    firsts = _level_firsts(levels, o, slot)
    pow2 = w0 & (w0 - 1) == 0 and h0 & (h0 - 1) == 0     # (then so is every level)
    common = pow2 and wrap_s == REPEAT and wrap_t == REPEAT
    if trilinear:
        _lod(np.float64(w0), np.float64(h0), np.float64(top), w, first, padded)
        # Where no point of the run mixes two levels (all magnified, or all at the top
        # level), the second level's weights are all 0: its footprints and texels are
        # skipped, with the same sums (the four zero terms add 0.0 to the tree's last step).
        mixes = 0.0
        for k in range(np.uint64(first), np.uint64(first + n)):
            mixes = max(mixes, w[MIX + k])
        trilinear = mixes > 0.0
    else:
        for k in range(np.uint64(first), np.uint64(first + padded)):
            w[LEVEL + k] = 0.0
            w[MIX + k] = 0.0
    _footprints(firsts, w0, h0, 0, top, common, pow2, wrap_s, wrap_t, w, first, padded)
    if trilinear:
        _footprints(firsts, w0, h0, 1, top, common, pow2, wrap_s, wrap_t, w, first, padded)
    _blend(texels, trilinear, w, first, n)


#: How many points ahead of the one being blended its texels are prefetched (8: 16, or the
#: whole batch up front, measured the same).
_AHEAD = 8


@kernel
def _nearest_rows(texels, levels, o, slot, wrap_s, wrap_t, w, first, n):
    """Nearest lookups of points first .. first+n-1 (see ``sample_rows``), as
    ``_nearest``: each point's texel index in a vectorised loop (``_wrap_lanes``; into
    row FOOTPRINT_0[0], as bits), then the loads, prefetching ahead as ``_blend``. (Per
    point with ``_wrap``'s division and branches, a nearest frame cost as much as a
    trilinear one: 1.59x plain on the textured head.)"""
    padded = min((n + 7) & -8, BATCH - first)
    off, lw, lh = levels[o, slot, 0, 0], levels[o, slot, 0, 1], levels[o, slot, 0, 2]
    pow2 = lw & (lw - 1) == 0 and lh & (lh - 1) == 0
    row = FOOTPRINT_0[0]
    if pow2 and wrap_s == REPEAT and wrap_t == REPEAT:
        _texel_indices(off, lw, lh, True, REPEAT, REPEAT, w, first, padded)
    else:
        _texel_indices(off, lw, lh, pow2, wrap_s, wrap_t, w, first, padded)
    end = np.uint64(first + n)
    for k in range(np.uint64(first), end):
        ahead = k + np.uint64(_AHEAD)
        if ahead < end:
            _prefetch(texels, _bits(w[row + ahead]))
        i = np.uint64(_bits(w[row + k]))
        w[XR + k] = np.float64(texels[i, 0])
        w[XG + k] = np.float64(texels[i, 1])
        w[XB + k] = np.float64(texels[i, 2])


@inline_kernel
def _texel_indices(off, lw, lh, pow2, wrap_s, wrap_t, w, first, n):
    """The index of the level-0 texel containing each point of ``_nearest_rows``, as
    bits into row FOOTPRINT_0[0]; called with the common case's wraps as constants (as
    ``_footprints``), which LLVM vectorises (with run-time wrap codes it stayed a scalar
    loop of branches: most of a nearest lookup's time)."""
    row = FOOTPRINT_0[0]
    for k in range(np.uint64(first), np.uint64(first + n)):
        x, _ = _wrap_lanes(np.int64(math.floor(w[U + k] * lw)), lw, wrap_s, pow2)
        y, _ = _wrap_lanes(np.int64(math.floor((1.0 - w[V + k]) * lh)), lh, wrap_t, pow2)
        w[row + k] = _from_bits(off + y * lw + x)


@kernel
def _footprints(firsts, w0, h0, m, top, common, pow2, wrap_s, wrap_t, w, first, n):
    """``_corners`` on each point's level + m into rows FOOTPRINT_0 (m = 0) or
    FOOTPRINT_1; the common case (repeat, power-of-two sizes) with its wraps folded."""
    table = _on_stack(firsts)
    if common:
        _corners(table, w0, h0, m, top, True, REPEAT, REPEAT, w, first, n)
    else:
        _corners(table, w0, h0, m, top, pow2, wrap_s, wrap_t, w, first, n)


@intrinsic
def _level_firsts(typingctx, levels, o, slot):
    """The first texel of each of the MAX_LEVELS levels of object o's texture ``slot``
    (``levels[o, slot, :, 0]``), as a tuple (passed by value: no array argument)."""
    if not (isinstance(levels, types.Array) and levels.ndim == 4 and levels.layout == "C"
            and levels.dtype == types.int64):
        return None
    result = types.UniTuple(types.int64, MAX_LEVELS)

    def codegen(context, builder, signature, args):
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        i64 = ir.IntType(64)
        zero = ir.Constant(i64, 0)
        o_ = context.cast(builder, args[1], signature.args[1], types.int64)
        s_ = context.cast(builder, args[2], signature.args[2], types.int64)
        base = cgutils.get_item_pointer(context, builder, signature.args[0], arr,
                                        [o_, s_, zero, zero], wraparound=False)
        return context.make_tuple(builder, result, [
            builder.load(builder.gep(base, [ir.Constant(i64, 3 * k)]))
            for k in range(MAX_LEVELS)])
    return result(levels, o, slot), codegen


@intrinsic
def _on_stack(typingctx, values):
    """A pointer to a copy of the int64 tuple ``values`` in the calling function's stack
    frame: loads from it are known not to alias any array, which lets LLVM vectorise a
    loop that gathers from it (from an array, or from a pointer argument, it cannot)."""
    if not (isinstance(values, types.UniTuple) and values.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        n = signature.args[0].count
        table = cgutils.alloca_once(builder, ir.ArrayType(i64, n))
        zero = ir.Constant(i64, 0)
        for j in range(n):
            builder.store(builder.extract_value(args[0], j),
                          builder.gep(table, [zero, ir.Constant(i64, j)]))
        return builder.bitcast(table, i64.as_pointer())
    return types.CPointer(types.int64)(values), codegen


@kernel
def _lod(w0, h0, top, w, first, n):
    """Trilinear: each point's level floor(lambda), clamped to [0, top] (as float64),
    and the mix with the next level (rows LEVEL, MIX), lambda =
    log2(max(rho_x, rho_y)) (``_sample_at``), for a w0 x h0 level 0."""
    for k in range(np.uint64(first), np.uint64(first + n)):
        ax, ay = w[DUDX + k] * w0, w[DVDX + k] * h0
        bx, by = w[DUDY + k] * w0, w[DVDY + k] * h0
        q_max = max(ax * ax + ay * ay, bx * bx + by * by)
        lam = 0.5 * _log2(q_max) if q_max > 0.0 else -math.inf
        d = math.floor(lam) if lam > 0.0 else 0.0
        w[LEVEL + k] = min(d, top)
        w[MIX + k] = lam - d if lam > 0.0 and d < top else 0.0


@inline_kernel
def _corners(table, w0, h0, m, top, pow2, wrap_s, wrap_t, w, first, n):
    """The bilinear footprint of each point on its level + m (m = 0 or 1, at most
    ``top``): into rows FOOTPRINT_0 (m = 0) or FOOTPRINT_1 the first texel's index, the
    steps to its right and lower neighbours (wrapped), and the four weights, as
    ``_bilinear_xy`` computes them but in float64 and times the level's share of the
    trilinear mix (1 - MIX on the point's level, MIX on the next: a bilinear lookup has
    MIX 0, so its weights are unchanged). Indices are stored as the bits of int64s.
    Level k of a w0 x h0 texture is max(1, w0 >> k) x max(1, h0 >> k)
    (``build_mipmaps``): only its first texel is gathered from ``table`` (``_on_stack``;
    a gather is the costliest instruction here)."""
    at = np.uint64(m) * (FOOTPRINT_1[0] - FOOTPRINT_0[0])      # (the same rows, shifted)
    i_row, dx_row, dy_row, a_row, b_row, c_row, d_row = (
        FOOTPRINT_0[0] + at, FOOTPRINT_0[1] + at, FOOTPRINT_0[2] + at, FOOTPRINT_0[3] + at,
        FOOTPRINT_0[4] + at, FOOTPRINT_0[5] + at, FOOTPRINT_0[6] + at)
    for k in range(np.uint64(first), np.uint64(first + n)):
        lv = max(min(np.int64(w[LEVEL + k]) + m, top), 0)
        off = table[lv]
        lw, lh = max(w0 >> lv, 1), max(h0 >> lv, 1)
        x = w[U + k] * lw - 0.5
        y = (1.0 - w[V + k]) * lh - 0.5
        fx0 = math.floor(x)
        fy0 = math.floor(y)
        tx = x - fx0
        ty = y - fy0
        share = w[MIX + k] if m == 1 else 1.0 - w[MIX + k]
        x0, x1 = _wrap_lanes(np.int64(fx0), lw, wrap_s, pow2)
        y0, y1 = _wrap_lanes(np.int64(fy0), lh, wrap_t, pow2)
        w[i_row + k] = _from_bits(off + y0 * lw + x0)
        w[dx_row + k] = _from_bits(x1 - x0)
        w[dy_row + k] = _from_bits((y1 - y0) * lw)
        w[a_row + k] = (1.0 - tx) * (1.0 - ty) * share
        w[b_row + k] = tx * (1.0 - ty) * share
        w[c_row + k] = (1.0 - tx) * ty * share
        w[d_row + k] = tx * ty * share


@kernel
def _wrap_lanes(i, n, mode, pow2):
    """``_wrap_pair`` without a division or a branch (for a vectorised loop): repeat of
    a power-of-two size masks; of another size, i mod n from a float64 quotient (exact
    for |i| < 2^52 / n, corrected by one step either way), clamped into [0, n) whatever
    i is, so that no index can leave the level."""
    if mode == CLAMP:               # (i + 1 is never formed: no overflow at any i)
        a = min(max(i, 0), n - 1)
        return a, (min(a + 1, n - 1) if i >= 0 else 0)
    period = 2 * n if mode == MIRROR else n
    if pow2:
        t0 = i & (period - 1)
    else:
        t0 = i - period * np.int64(math.floor(np.float64(i) / np.float64(period)))
        t0 = t0 + period if t0 < 0 else t0
        t0 = t0 - period if t0 >= period else t0
        t0 = min(max(t0, 0), period - 1)
    t1 = t0 + 1 if t0 + 1 < period else 0
    if mode == MIRROR:
        return (t0 if t0 < n else period - 1 - t0), (t1 if t1 < n else period - 1 - t1)
    return t0, t1


@kernel
def _blend(texels, trilinear, w, first, n):
    """The texel loads and blends of ``_corners``' footprints (both levels for
    trilinear: the weights carry the mix), RGB into rows XR..XB. One weighted sum of
    four or eight texels per point (``_weighted_sum``: a vector of four channels per
    texel, in float64): half the instructions of a float32 sum per level mixed in
    float64 afterwards (the conversions of weights and sums, the mix's scalar steps),
    but in a frame mostly a wait for the texels: textured head 1920x1080, trilinear /
    plain 1.53 -> 1.49."""
    end = np.uint64(first + n)
    for k in range(np.uint64(first), end):
        ahead = k + np.uint64(_AHEAD)
        if ahead < end:
            _prefetch_footprint(texels, w, ahead, FOOTPRINT_0)
            if trilinear:
                _prefetch_footprint(texels, w, ahead, FOOTPRINT_1)
        i0, w0 = _footprint(w, k, FOOTPRINT_0)
        if trilinear:
            i1, w1 = _footprint(w, k, FOOTPRINT_1)
            r, g, b, _ = _weighted_sum(texels, i0 + i1, w0 + w1)
        else:
            r, g, b, _ = _weighted_sum(texels, i0, w0)
        w[XR + k], w[XG + k], w[XB + k] = r, g, b


@intrinsic
def _prefetch(typingctx, texels, index):
    """Ask for the cache line of texel ``index`` of ``texels`` ((N, 4) float32,
    C-contiguous) to be loaded (``llvm.prefetch``: a hint, never a fault)."""
    if not (isinstance(texels, types.Array) and texels.dtype == types.float32
            and texels.ndim == 2 and texels.layout == "C" and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        data, = data_pointers(context, builder, signature, args, 1)
        at = builder.gep(data, [builder.mul(args[1], ir.Constant(args[1].type, 4))])
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(
            ir.VoidType(), [i8p, i32, i32, i32]), "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(at, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3),
                          ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.none(texels, index), codegen


@inline_kernel
def _prefetch_footprint(texels, w, k, rows):
    i00 = _bits(w[rows[0] + k])
    _prefetch(texels, i00)
    _prefetch(texels, i00 + _bits(w[rows[2] + k]))


@inline_kernel
def _footprint(w, k, rows):
    """One point's footprint (rows written by ``_corners``): its four texel indices and
    their weights, as two tuples."""
    i00 = _bits(w[rows[0] + k])
    dx, dy = _bits(w[rows[1] + k]), _bits(w[rows[2] + k])
    return ((np.uint64(i00), np.uint64(i00 + dx), np.uint64(i00 + dy),
             np.uint64(i00 + dx + dy)),
            (w[rows[3] + k], w[rows[4] + k], w[rows[5] + k], w[rows[6] + k]))


@intrinsic
def _weighted_sum(typingctx, texels, indices, weights):
    """``sum_k weights[k] * texels[indices[k]]`` (RGBA, float64): each texel's four
    float32 channels loaded as one LLVM vector, widened to float64; pairs of terms by a
    fused multiply-add, the pairs summed as a tree (in one chain the latencies of eight
    FMAs would add up per point). ``texels``: (N, 4) float32, C-contiguous; ``indices``:
    a tuple of uint64, ``weights`` one of float64, as long."""
    if not (isinstance(texels, types.Array) and texels.dtype == types.float32
            and texels.ndim == 2 and texels.layout == "C"
            and isinstance(indices, types.UniTuple) and indices.dtype == types.uint64
            and isinstance(weights, types.UniTuple) and weights.dtype == types.float64
            and indices.count == weights.count):
        return None
    result = types.UniTuple(types.float64, 4)

    def codegen(context, builder, signature, args):
        data, = data_pointers(context, builder, signature, args, 1)
        wide = ir.VectorType(ir.DoubleType(), 4)
        fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(
            wide, [wide, wide, wide]), "llvm.fma.v4f64")
        terms = []
        for k in range(indices.count):
            index = builder.extract_value(args[1], k)
            _, texel = load_four(builder, data, builder.mul(index, ir.Constant(index.type, 4)),
                                 ir.FloatType())
            weight = splat(builder, builder.extract_value(args[2], k))
            texel = builder.fpext(texel, wide)
            if k % 2 == 0:
                terms.append(builder.fmul(weight, texel))
            else:
                terms.append(builder.call(fma, [weight, texel, terms.pop()]))
        while len(terms) > 1:               # a tree: the sum's latency, not the count's
            pairs = [builder.fadd(x, y) for x, y in zip(terms[::2], terms[1::2])]
            terms = pairs + terms[2 * len(pairs):]          # (an odd one out carried up)
        total = terms[0]
        return context.make_tuple(builder, result, [
            builder.extract_element(total, ir.Constant(ir.IntType(32), j)) for j in range(4)])
    return result(texels, indices, weights), codegen


@intrinsic
def _bits(typingctx, x):
    """The bits of float64 ``x`` as an int64."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(x), codegen


@intrinsic
def _from_bits(typingctx, i):
    """The float64 whose bits are int64 ``i``."""
    if i != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(i), codegen


#: 2 / ((2k + 1) ln 2), k = 0..10: log2(m) = sum_k c_k s^(2k+1), s = (m - 1) / (m + 1).
_LOG2_SERIES = tuple(2.0 / ((2 * k + 1) * math.log(2.0)) for k in range(11))
_MANTISSA = (1 << 52) - 1
_SQRT2_MANTISSA = 0x6A09E667F3BCD      # the mantissa bits of sqrt(2)


@kernel
def _log2(q):
    """log2(q) for positive, normal float64 q without a library call (so that a loop of
    them vectorises): q = m 2^e with m in [sqrt(1/2), sqrt(2)), and log2(m) from the
    series of atanh in s = (m - 1) / (m + 1), |s| <= 0.172, to degree 21 (relative error
    below 1e-16 of the series itself; a few ulps in all). Subnormal q give a value below
    -1022 (only its sign matters to the level of detail)."""
    bits = _bits(q)
    big = (bits & _MANTISSA) > _SQRT2_MANTISSA
    e = (bits >> 52) - 1023 + np.int64(big)
    m = _from_bits((bits & _MANTISSA) | ((1022 if big else 1023) << 52))
    s = (m - 1.0) / (m + 1.0)
    z = s * s
    c = _LOG2_SERIES
    p = c[10]
    p = p * z + c[9]
    p = p * z + c[8]
    p = p * z + c[7]
    p = p * z + c[6]
    p = p * z + c[5]
    p = p * z + c[4]
    p = p * z + c[3]
    p = p * z + c[2]
    p = p * z + c[1]
    p = p * z + c[0]
    return np.float64(e) + s * p


@inline_kernel
def face_uv(f, faces, uv, grad):
    """Face f's corner UVs and the per-piece sums its UV derivatives need, from the
    piece's barycentric gradients ``grad`` (``rasterizer.interpolation.uv_gradients``):
    ((u0, v0, u1, v1, u2, v2), (sum u_j Dx_j, sum v_j Dx_j, sum u_j Dy_j, sum v_j Dy_j,
    Dxs, Dys))."""
    i0, i1, i2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
    u0, v0 = np.float64(uv[i0, 0]), np.float64(uv[i0, 1])
    u1, v1 = np.float64(uv[i1, 0]), np.float64(uv[i1, 1])
    u2, v2 = np.float64(uv[i2, 0]), np.float64(uv[i2, 1])
    return ((u0, v0, u1, v1, u2, v2),
            (grad[0] * u0 + grad[1] * u1 + grad[2] * u2, grad[0] * v0 + grad[1] * v1 + grad[2] * v2,
             grad[4] * u0 + grad[5] * u1 + grad[6] * u2, grad[4] * v0 + grad[5] * v1 + grad[6] * v2,
             grad[3], grad[7]))


@kernel
def uv_at(b0, b1, b2, inv_s, corners, sums):
    """(u, v, du/dx, dv/dx, du/dy, dv/dy) at a point with source barycentrics b and
    1/s (``face_uv``'s corners and sums): d b_j/dx = (Dx_j - b_j * Dxs) / s, so
    du/dx = (sum_j u_j Dx_j - u * Dxs) / s."""
    u = b0 * corners[0] + b1 * corners[2] + b2 * corners[4]
    v = b0 * corners[1] + b1 * corners[3] + b2 * corners[5]
    return (u, v, (sums[0] - u * sums[4]) * inv_s, (sums[1] - v * sums[4]) * inv_s,
            (sums[2] - u * sums[5]) * inv_s, (sums[3] - v * sums[5]) * inv_s)


@inline_kernel
def sample_bilinear(texels, offset, width, height, u, v):
    """Bilinear, repeat-wrapped RGB of one level stored at ``offset`` in ``texels``
    ((N, 4) float32): today's sampler, kept for tests of the conventions."""
    r, g, b, _ = _bilinear(texels, offset, width, height, u, v, REPEAT, REPEAT)
    return r, g, b
