"""Light sources. Intensities are scalars (white) or RGB; there is no distance
attenuation (the classic model)."""

import numpy as np

from shading._validate import as_rgb, as_vec3

__all__ = ["PointLight", "DirectionalLight", "POINT", "DIRECTIONAL", "LIGHT_WIDTH", "pack_lights"]

#: Columns of a packed light row: kind, vector (3), RGB intensity (3).
LIGHT_WIDTH = 7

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
    """Pack lights for the kernels: one (L, 7) float64 row per light.

    Column 0 is the kind (``POINT`` or ``DIRECTIONAL``); columns 1-3 the world position of
    a point light, or the unit vector *to* a directional light (``-direction``); columns
    4-6 the RGB intensity ``Il``.
    """
    packed = np.empty((len(lights), LIGHT_WIDTH), np.float64)
    for i, light in enumerate(lights):
        if isinstance(light, PointLight):
            packed[i, 0], packed[i, 1:4] = POINT, light.position
        else:
            packed[i, 0], packed[i, 1:4] = DIRECTIONAL, -light.direction
        packed[i, 4:7] = light.intensity
    return packed
