"""Materials and the names of the shading modes and illumination models.

A :class:`Material` holds the coefficients of the three-component illumination model
(ambient ``ka``, diffuse ``kd``, specular ``ks``, shininess ``alpha``) and an optional
texture. Kernels receive modes and models as the integer codes defined here.
"""

import numpy as np

from shading._validate import as_rgb, as_scalar
from shading.textures import Texture

__all__ = ["Material", "SHADING_MODES", "ILLUMINATION_MODELS", "CULL_MODES", "MODE_SHADING",
           "MODE_ILLUMINATION", "MODE_TWO_SIDED", "MODE_CULL", "MODE_COLORS", "MODE_WIDTH",
           "VERTEX_COLORS", "FACE_COLORS", "MAX_SHININESS"]

#: Shading mode name -> integer code used inside the kernels.
SHADING_MODES = {"unlit": 0, "flat": 1, "gouraud": 2, "phong": 3}
#: Illumination model name -> integer code used inside the kernels.
ILLUMINATION_MODELS = {"phong": 0, "blinn-phong": 1}
#: Face culling name -> integer code.
CULL_MODES = {"none": 0, "back": 1}

#: Largest Phong exponent accepted: beyond it the highlight is narrower than any pixel, and
#: the kernels raise whole exponents to their power by repeated squaring on an integer.
MAX_SHININESS = 100000.0

#: Columns of the per-object (O, MODE_WIDTH) int32 "modes" array the kernels read.
MODE_SHADING, MODE_ILLUMINATION, MODE_TWO_SIDED, MODE_CULL, MODE_COLORS = range(5)
MODE_WIDTH = 5
#: Bits of the MODE_COLORS column.
VERTEX_COLORS = 1
FACE_COLORS = 2


class Material:
    """Surface reflectance for ``I = ka*Ia + sum(kd*Il*max(0, s.n) + ks*Il*spec)``.

    Parameters
    ----------
    diffuse : float or (3,) array_like, default 0.8
        ``kd``, per RGB channel, each >= 0.
    specular : float or (3,) array_like, default 0.0
        ``ks``, per RGB channel, each >= 0.
    shininess : float, default 32
        Phong exponent ``alpha``, 0 .. ``MAX_SHININESS``.
    ambient : float or (3,) array_like, optional
        ``ka``; defaults to ``diffuse``.
    texture : Texture, image array or path, optional
        Multiplies ``kd`` and ``ka`` (see the README's conventions).
    """

    __slots__ = ("diffuse", "specular", "shininess", "ambient", "texture")

    def __init__(self, diffuse=0.8, specular=0.0, shininess=32.0, ambient=None, texture=None):
        self.diffuse = as_rgb(diffuse, "Material.diffuse")
        self.specular = as_rgb(specular, "Material.specular")
        self.shininess = as_scalar(shininess, "Material.shininess", minimum=0.0,
                                   maximum=MAX_SHININESS)
        self.ambient = (self.diffuse.copy() if ambient is None
                        else as_rgb(ambient, "Material.ambient"))
        if texture is not None and not isinstance(texture, Texture):
            texture = Texture(texture)
        self.texture = texture

    def __repr__(self):
        return (f"Material(diffuse={self.diffuse.tolist()}, specular={self.specular.tolist()}, "
                f"shininess={self.shininess:g}, ambient={self.ambient.tolist()}, "
                f"texture={self.texture!r})")

    def __eq__(self, other):
        if not isinstance(other, Material):
            return NotImplemented
        return (np.array_equal(self.diffuse, other.diffuse)
                and np.array_equal(self.specular, other.specular)
                and self.shininess == other.shininess
                and np.array_equal(self.ambient, other.ambient)
                and self.texture is other.texture)
