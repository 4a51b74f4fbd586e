"""Textures: validated RGB images and the bilinear, repeat-wrapped sampler the kernels use.

Convention: UV (0, 0) is the bottom-left corner of the image and (1, 1) the top-right
(OBJ/OpenGL); texel (row r, column c) has its centre at ``u = (c + 0.5)/W``,
``v = 1 - (r + 0.5)/H``. Texel values are used as they are (no sRGB decoding).
"""

import math
import os

import numpy as np

from shading._jit import inline_kernel

__all__ = ["Texture", "sample_bilinear"]


class Texture:
    """An RGB image for texture mapping.

    Parameters
    ----------
    image : array_like or str or os.PathLike
        (H, W, 3) or (H, W, 4) (alpha is ignored) or (H, W) grey; uint8 (0..255) or float
        in [0, 1]. A path is read with imageio.

    Attributes
    ----------
    image : (H, W, 3) float32 ndarray in [0, 1], row 0 at the top.
    """

    __slots__ = ("image", "source")

    def __init__(self, image):
        self.source = None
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
        arr = arr[:, :, :3]
        if arr.dtype.kind in "ui":
            if arr.dtype != np.uint8:
                raise TypeError(f"Texture.image: integer images must be uint8, got {arr.dtype}")
            arr = arr.astype(np.float32) / np.float32(255.0)
        else:
            if not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
                raise ValueError("Texture.image: float images must be finite and in [0, 1]")
            arr = arr.astype(np.float32)
        self.image = np.ascontiguousarray(arr)

    @property
    def shape(self):
        return self.image.shape

    def __repr__(self):
        where = f", source={self.source!r}" if self.source else ""
        return f"Texture({self.image.shape[1]}x{self.image.shape[0]}{where})"


@inline_kernel
def sample_bilinear(texels, offset, width, height, u, v):
    """Bilinear, repeat-wrapped sample of one texture stored in a flat texel array.

    Parameters
    ----------
    texels : (N, 3) float32
        All textures of a scene, each stored row-major (row 0 at the top), back to back.
    offset, width, height : int
        Where this texture starts in ``texels`` and its size in texels.
    u, v : float
        Texture coordinates, (0, 0) = bottom-left.

    Returns
    -------
    r, g, b : float
    """
    x = u * width - 0.5
    y = (1.0 - v) * height - 0.5
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    tx = x - fx0
    ty = y - fy0
    x0 = int(fx0) % width
    y0 = int(fy0) % height
    x1 = (x0 + 1) % width
    y1 = (y0 + 1) % height
    i00 = np.uint64(offset + y0 * width + x0)    # unsigned: no negative-index check
    i01 = np.uint64(offset + y0 * width + x1)
    i10 = np.uint64(offset + y1 * width + x0)
    i11 = np.uint64(offset + y1 * width + x1)
    w00 = (1.0 - tx) * (1.0 - ty)
    w01 = tx * (1.0 - ty)
    w10 = (1.0 - tx) * ty
    w11 = tx * ty
    r = w00 * texels[i00, 0] + w01 * texels[i01, 0] + w10 * texels[i10, 0] + w11 * texels[i11, 0]
    g = w00 * texels[i00, 1] + w01 * texels[i01, 1] + w10 * texels[i10, 1] + w11 * texels[i11, 1]
    b = w00 * texels[i00, 2] + w01 * texels[i01, 2] + w10 * texels[i10, 2] + w11 * texels[i11, 2]
    return r, g, b
