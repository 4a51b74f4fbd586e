"""Light sources. Intensities are scalars (white) or RGB; there is no distance
attenuation (the classic model)."""

import numpy as np

from rasterizer._validate import as_rgb, as_vec3

__all__ = ["PointLight", "DirectionalLight", "POINT", "DIRECTIONAL", "pack_lights"]

#: Light type codes used inside the kernels.
POINT = 0
DIRECTIONAL = 1


class PointLight:
    """A light at ``position`` (world space); ``s = normalize(position - p)``."""

    __slots__ = ("position", "intensity")

    def __init__(self, position, intensity=1.0):
        self.position = as_vec3(position, "PointLight.position")
        self.intensity = as_rgb(intensity, "PointLight.intensity")

    def __repr__(self):
        return f"PointLight(position={self.position.tolist()}, intensity={self.intensity.tolist()})"


class DirectionalLight:
    """A light infinitely far away whose rays travel along ``direction`` (world space);
    ``s = -normalize(direction)``."""

    __slots__ = ("direction", "intensity")

    def __init__(self, direction, intensity=1.0):
        d = as_vec3(direction, "DirectionalLight.direction")
        length = float(np.linalg.norm(d))
        if length == 0.0:
            raise ValueError("DirectionalLight.direction: must be non-zero, got [0, 0, 0]")
        self.direction = d / length
        self.intensity = as_rgb(intensity, "DirectionalLight.intensity")

    def __repr__(self):
        return (f"DirectionalLight(direction={self.direction.tolist()}, "
                f"intensity={self.intensity.tolist()})")


def pack_lights(lights):
    """Pack lights for the kernels.

    Returns
    -------
    kinds : (L,) int32
        ``POINT`` or ``DIRECTIONAL``.
    vectors : (L, 3) float64
        Point lights: world position. Directional lights: the unit vector *to* the light,
        ``-direction``.
    intensities : (L, 3) float64
        RGB intensity ``Il``.
    """
    n = len(lights)
    kinds = np.empty(n, np.int32)
    vectors = np.empty((n, 3), np.float64)
    intensities = np.empty((n, 3), np.float64)
    for i, light in enumerate(lights):
        if isinstance(light, PointLight):
            kinds[i], vectors[i] = POINT, light.position
        else:
            kinds[i], vectors[i] = DIRECTIONAL, -light.direction
        intensities[i] = light.intensity
    return kinds, vectors, intensities
