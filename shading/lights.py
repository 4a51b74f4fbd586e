"""Light sources: point, directional and spot lights. Intensities are scalars (white) or
RGB. Point and spot lights fall off with distance as ``1 / (kc + kl*d + kq*d^2)``
(``attenuation = (kc, kl, kq)``; the default (1, 0, 0) is the classic model: no falloff);
a spot light's cone is 1 inside ``inner_angle``, 0 outside ``outer_angle`` and a
smoothstep between (README "Conventions").

``shadows=True`` asks the renderer to test the light's visibility from every surface
point (shadow maps in the fast renderer, ray casting in the reference); each light's map
has ``shadow_resolution`` texels a side and is filtered over ``pcf_radius`` texels.
"""

import math
import numbers

import numpy as np

from shading._validate import as_bool, as_point, as_rgb, as_scalar, as_vec3

__all__ = ["PointLight", "DirectionalLight", "SpotLight", "POINT", "DIRECTIONAL", "SPOT",
           "LIGHT_WIDTH", "pack_lights", "spot_factor", "MIN_SHADOW_RESOLUTION",
           "MAX_SHADOW_RESOLUTION"]

#: Columns of a packed light row (``pack_lights``).
LIGHT_WIDTH = 17

#: Light type codes used inside the kernels.
POINT = 0
DIRECTIONAL = 1
SPOT = 2

MIN_SHADOW_RESOLUTION = 16
MAX_SHADOW_RESOLUTION = 16384


def _attenuation(value, name):
    try:
        a = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be three numbers (kc, kl, kq), got {value!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be three finite numbers (kc, kl, kq), got {value!r}")
    if np.any(a < 0) or not np.any(a > 0):
        raise ValueError(f"{name}: must be >= 0 and not all 0, got {a.tolist()}")
    return a


def _shadow_options(self, name, shadows, shadow_resolution, pcf_radius):
    self.shadows = as_bool(shadows, f"{name}.shadows")
    if isinstance(shadow_resolution, bool) or not isinstance(shadow_resolution, numbers.Integral) \
            or not MIN_SHADOW_RESOLUTION <= shadow_resolution <= MAX_SHADOW_RESOLUTION:
        raise ValueError(f"{name}.shadow_resolution: must be an integer in "
                         f"{MIN_SHADOW_RESOLUTION}..{MAX_SHADOW_RESOLUTION}, got "
                         f"{shadow_resolution!r}")
    self.shadow_resolution = int(shadow_resolution)
    if isinstance(pcf_radius, bool) or not isinstance(pcf_radius, numbers.Integral) \
            or not 0 <= pcf_radius <= 8:
        raise ValueError(f"{name}.pcf_radius: must be an integer in 0..8 (texels; the "
                         f"filter is (2r+1)^2 texels), got {pcf_radius!r}")
    self.pcf_radius = int(pcf_radius)


def _unit(direction, name):
    d = as_vec3(direction, name)
    d = d / max(np.abs(d).max(), 1e-300)        # scaled first: no overflow for 1e308
    length = float(np.linalg.norm(d))
    if length == 0.0:
        raise ValueError(f"{name}: must be non-zero, got [0, 0, 0]")
    return d / length


class PointLight:
    """A light at ``position`` (world space); ``s = normalize(position - p)``."""

    __slots__ = ("position", "intensity", "attenuation", "shadows", "shadow_resolution",
                 "pcf_radius")

    def __init__(self, position, intensity=1.0, attenuation=(1.0, 0.0, 0.0), shadows=False,
                 shadow_resolution=1024, pcf_radius=1):
        self.position = as_point(position, "PointLight.position")
        self.intensity = as_rgb(intensity, "PointLight.intensity")
        self.attenuation = _attenuation(attenuation, "PointLight.attenuation")
        _shadow_options(self, "PointLight", shadows, shadow_resolution, pcf_radius)

    def __repr__(self):
        return f"PointLight(position={self.position.tolist()}, intensity={self.intensity.tolist()})"


class DirectionalLight:
    """A light infinitely far away whose rays travel along ``direction`` (world space);
    ``s = -normalize(direction)``."""

    __slots__ = ("direction", "intensity", "shadows", "shadow_resolution", "pcf_radius")

    def __init__(self, direction, intensity=1.0, shadows=False, shadow_resolution=2048,
                 pcf_radius=1):
        self.direction = _unit(direction, "DirectionalLight.direction")
        self.intensity = as_rgb(intensity, "DirectionalLight.intensity")
        _shadow_options(self, "DirectionalLight", shadows, shadow_resolution, pcf_radius)

    def __repr__(self):
        return (f"DirectionalLight(direction={self.direction.tolist()}, "
                f"intensity={self.intensity.tolist()})")


class SpotLight:
    """A light at ``position`` shining along ``direction`` in a cone: full strength within
    ``inner_angle`` degrees of the axis, none beyond ``outer_angle`` (half-angles of the
    cone; glTF's defaults 0 and 45), a smoothstep between; falls off with distance like a
    point light."""

    __slots__ = ("position", "direction", "intensity", "inner_angle", "outer_angle",
                 "attenuation", "shadows", "shadow_resolution", "pcf_radius")

    def __init__(self, position, direction, intensity=1.0, inner_angle=0.0, outer_angle=45.0,
                 attenuation=(1.0, 0.0, 0.0), shadows=False, shadow_resolution=2048,
                 pcf_radius=1):
        self.position = as_point(position, "SpotLight.position")
        self.direction = _unit(direction, "SpotLight.direction")
        self.intensity = as_rgb(intensity, "SpotLight.intensity")
        self.outer_angle = as_scalar(outer_angle, "SpotLight.outer_angle", minimum=0.0,
                                     strict_minimum=True)
        if self.outer_angle >= 90.0:
            raise ValueError(f"SpotLight.outer_angle: must be < 90 degrees, got {outer_angle!r}")
        self.inner_angle = as_scalar(inner_angle, "SpotLight.inner_angle", minimum=0.0)
        if self.inner_angle > self.outer_angle:
            raise ValueError(f"SpotLight.inner_angle: must be <= outer_angle "
                             f"({self.outer_angle:g}), got {inner_angle!r}")
        self.attenuation = _attenuation(attenuation, "SpotLight.attenuation")
        _shadow_options(self, "SpotLight", shadows, shadow_resolution, pcf_radius)

    def __repr__(self):
        return (f"SpotLight(position={self.position.tolist()}, direction="
                f"{self.direction.tolist()}, intensity={self.intensity.tolist()}, "
                f"inner_angle={self.inner_angle:g}, outer_angle={self.outer_angle:g})")


def spot_factor(cos_angle, cos_inner, cos_outer):
    """The cone: 1 for cos_angle >= cos_inner, 0 for cos_angle <= cos_outer, else
    smoothstep t^2 (3 - 2t) of t = (cos_angle - cos_outer) / (cos_inner - cos_outer).
    Scalars or arrays (the reference renderer's formula; kernels inline the same)."""
    span = cos_inner - cos_outer
    t = np.clip((cos_angle - cos_outer) / span, 0.0, 1.0) if span > 0 else \
        (cos_angle > cos_outer) * 1.0
    return t * t * (3.0 - 2.0 * t)


def pack_lights(lights, shadow_maps=None):
    """Pack lights for the kernels: one (L, LIGHT_WIDTH) float64 row per light.

    Columns: 0 kind (``POINT``, ``DIRECTIONAL``, ``SPOT``); 1-3 the world position of a
    point or spot light, or the unit vector *to* a directional light (``-direction``);
    4-6 the RGB intensity ``Il``; 7-9 a spot light's unit axis (the way it shines);
    10-12 the attenuation (kc, kl, kq); 13-14 cos(outer angle), cos(inner angle);
    15 1.0 when the light falls off at all (attenuation other than (1, 0, 0), or a
    spot), else 0; 16 the light's shadow map (index into ``shadow_maps``), -1 for none.
    """
    packed = np.zeros((len(lights), LIGHT_WIDTH), np.float64)
    for i, light in enumerate(lights):
        if isinstance(light, DirectionalLight):
            packed[i, 0], packed[i, 1:4] = DIRECTIONAL, -light.direction
            packed[i, 10] = 1.0
        else:
            packed[i, 0] = SPOT if isinstance(light, SpotLight) else POINT
            packed[i, 1:4] = light.position
            packed[i, 10:13] = light.attenuation
            if isinstance(light, SpotLight):
                packed[i, 7:10] = light.direction
                packed[i, 13] = math.cos(math.radians(light.outer_angle))
                packed[i, 14] = math.cos(math.radians(light.inner_angle))
        packed[i, 4:7] = light.intensity
        packed[i, 15] = float(packed[i, 0] == SPOT or tuple(packed[i, 10:13]) != (1.0, 0.0, 0.0))
        packed[i, 16] = -1.0 if shadow_maps is None else shadow_maps.get(i, -1)
    return packed
