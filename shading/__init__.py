"""Shading library: materials, lights, textures and the illumination models.

The plain objects are exported here; the Numba functions the kernels call live in
:mod:`shading.illumination` and :mod:`shading.textures`.
"""

from shading.lights import DirectionalLight, PointLight, SpotLight
from shading.materials import CULL_MODES, ILLUMINATION_MODELS, SHADING_MODES, Material
from shading.textures import Texture

__all__ = ["Material", "PointLight", "DirectionalLight", "SpotLight", "Texture",
           "SHADING_MODES", "ILLUMINATION_MODELS", "CULL_MODES"]
