"""Materials and the names of the shading modes and illumination models.

A :class:`Material` holds the coefficients of the three-component illumination model
(ambient ``ka``, diffuse ``kd``, specular ``ks``, shininess ``alpha``) and an optional
texture. Kernels receive modes and models as the integer codes defined here.
"""

import numpy as np

from shading._validate import as_choice, as_rgb, as_scalar
from shading.textures import COLOR_SPACES, FILTERS, WRAPS, Texture

__all__ = ["Material", "SHADING_MODES", "ILLUMINATION_MODELS", "CULL_MODES", "CULL_FRONT",
           "MODE_SHADING",
           "MODE_ILLUMINATION", "MODE_TWO_SIDED", "MODE_CULL", "MODE_COLORS", "MODE_WIDTH",
           "VERTEX_COLORS", "FACE_COLORS", "MAX_SHININESS", "ALPHA_MODES", "MAX_ANISOTROPY"]

#: Shading mode name -> integer code used inside the kernels.
SHADING_MODES = {"unlit": 0, "flat": 1, "gouraud": 2, "phong": 3}
#: Illumination model name -> integer code used inside the kernels.
ILLUMINATION_MODELS = {"phong": 0, "blinn-phong": 1}
#: Face culling name -> integer code.
CULL_MODES = {"none": 0, "back": 1}
#: A further code, not a user's choice: cull the front faces (the shadow maps of closed
#: meshes keep their far side, ``rasterizer.pack.shadow_modes``).
CULL_FRONT = 2

#: Largest Phong exponent accepted: beyond it the highlight is narrower than any pixel, and
#: the kernels raise whole exponents to their power by repeated squaring on an integer.
MAX_SHININESS = 100000.0

#: Alpha mode name (glTF alphaMode; "blend" is not supported) -> integer code.
ALPHA_MODES = {"opaque": 0, "mask": 1}
#: Largest ``max_anisotropy`` (taps per pixel of the anisotropic filter).
MAX_ANISOTROPY = 16

#: Columns of the per-object (O, MODE_WIDTH) int32 "modes" array the kernels read.
MODE_SHADING, MODE_ILLUMINATION, MODE_TWO_SIDED, MODE_CULL, MODE_COLORS = range(5)
MODE_WIDTH = 5
#: Bits of the MODE_COLORS column.
VERTEX_COLORS = 1
FACE_COLORS = 2


def _texture(value, name):
    if value is None or isinstance(value, Texture):
        return value
    try:
        return Texture(value)
    except (TypeError, ValueError) as exc:
        raise type(exc)(str(exc).replace("Texture.image", name)) from None


def _wrap(value):
    """"repeat" | "clamp" | "mirror", or a pair (s, t) of them -> (wrap_s, wrap_t)."""
    if isinstance(value, str):
        value = (value, value)
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"Material.wrap: must be one of {', '.join(map(repr, WRAPS))} or a "
                         f"pair of them (s, t), got {value!r}")
    return tuple(as_choice(v, f"Material.wrap[{k}]", WRAPS) for k, v in enumerate(value))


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
        Multiplies ``kd`` and ``ka`` (see the README's conventions); RGBA keeps its alpha.
    filter : {"trilinear", "bilinear", "nearest", "anisotropic"}
        How the textures are sampled (``shading.textures``).
    wrap : {"repeat", "clamp", "mirror"} or a pair (s, t) of them
        Outside [0, 1]; ``wrap`` reads back as the (s, t) pair.
    max_anisotropy : int, default 16
        Most taps of the "anisotropic" filter, 1 .. ``MAX_ANISOTROPY``.
    alpha_mode : {"opaque", "mask"}
        "mask": where the texture's alpha is below ``alpha_cutoff`` the surface is not
        there at all (no colour, depth or ids; also per sample when multisampling).
    alpha_cutoff : float, default 0.5
        In [0, 1].
    normal_texture : Texture, image array or path, optional
        Tangent-space normal map (glTF convention: +X right, +Y up, RGB = (n + 1) / 2),
        used by Phong shading.
    normal_scale : float, default 1
        Scales the map's X and Y (glTF normalTexture.scale), -1000 .. 1000.
    texture_color_space : {"linear", "srgb"}
        How ``texture``'s RGB is encoded ("srgb": decoded to linear before filtering).
    """

    __slots__ = ("diffuse", "specular", "shininess", "ambient", "texture", "filter", "wrap",
                 "max_anisotropy", "alpha_mode", "alpha_cutoff", "normal_texture",
                 "normal_scale", "texture_color_space")

    def __init__(self, diffuse=0.8, specular=0.0, shininess=32.0, ambient=None, texture=None,
                 filter="trilinear", wrap="repeat", max_anisotropy=16, alpha_mode="opaque",
                 alpha_cutoff=0.5, normal_texture=None, normal_scale=1.0,
                 texture_color_space="linear"):
        self.diffuse = as_rgb(diffuse, "Material.diffuse")
        self.specular = as_rgb(specular, "Material.specular")
        self.shininess = as_scalar(shininess, "Material.shininess", minimum=0.0,
                                   maximum=MAX_SHININESS)
        self.ambient = (self.diffuse.copy() if ambient is None
                        else as_rgb(ambient, "Material.ambient"))
        self.texture = _texture(texture, "Material.texture")
        self.filter = as_choice(filter, "Material.filter", FILTERS)
        self.wrap = _wrap(wrap)
        if isinstance(max_anisotropy, bool) or not isinstance(max_anisotropy, (int, np.integer)) \
                or not 1 <= max_anisotropy <= MAX_ANISOTROPY:
            raise ValueError(f"Material.max_anisotropy: must be an integer 1..{MAX_ANISOTROPY}, "
                             f"got {max_anisotropy!r}")
        self.max_anisotropy = int(max_anisotropy)
        self.alpha_mode = as_choice(alpha_mode, "Material.alpha_mode", ALPHA_MODES)
        self.alpha_cutoff = as_scalar(alpha_cutoff, "Material.alpha_cutoff", minimum=0.0,
                                      maximum=1.0)
        self.normal_texture = _texture(normal_texture, "Material.normal_texture")
        self.normal_scale = as_scalar(normal_scale, "Material.normal_scale", minimum=-1000.0,
                                      maximum=1000.0)
        self.texture_color_space = as_choice(texture_color_space,
                                             "Material.texture_color_space", COLOR_SPACES)

    def __repr__(self):
        extra = "".join(f", {k}={getattr(self, k)!r}" for k in _TEXTURE_KEYS
                        if getattr(self, k) != _DEFAULTS[k])
        return (f"Material(diffuse={self.diffuse.tolist()}, specular={self.specular.tolist()}, "
                f"shininess={self.shininess:g}, ambient={self.ambient.tolist()}, "
                f"texture={self.texture!r}{extra})")

    def __eq__(self, other):
        if not isinstance(other, Material):
            return NotImplemented
        return (np.array_equal(self.diffuse, other.diffuse)
                and np.array_equal(self.specular, other.specular)
                and self.shininess == other.shininess
                and np.array_equal(self.ambient, other.ambient)
                and self.texture is other.texture
                and self.normal_texture is other.normal_texture
                and all(getattr(self, k) == getattr(other, k) for k in _TEXTURE_KEYS))


#: Sampler and texture settings (compared by value) and their defaults.
_TEXTURE_KEYS = ("filter", "wrap", "max_anisotropy", "alpha_mode", "alpha_cutoff",
                 "normal_scale", "texture_color_space")
_DEFAULTS = dict(filter="trilinear", wrap=("repeat", "repeat"), max_anisotropy=16,
                 alpha_mode="opaque", alpha_cutoff=0.5, normal_scale=1.0,
                 texture_color_space="linear")
