"""Shadow maps: for every light with ``shadows=True``, depth-only renders from the light
through the same setup, binning and raster stages (``pipeline._shadow_map``, no culling:
every triangle casts a shadow), as linear depth along the light's view axis for the
lookups of ``shading.shadowing``.

    directional  one orthographic map along the light, fitted to the scene's bounding sphere
    spot         one perspective map along the axis, covering the outer cone
    point        six 90-degree perspective maps, the faces of a cube (+x, -x, +y, -y, +z, -z)

``ShadowCache`` keeps the maps of a packed scene while neither the light nor any
geometry has moved (a camera orbit renders no shadow map twice).
"""

import hashlib
import math

import numpy as np

from rasterizer.camera import Camera
from shading.lights import DirectionalLight, SpotLight
from shading.shadowing import MAP_WIDTH

__all__ = ["light_views", "build_shadow_maps", "ShadowCache"]

#: The six cube faces of a point light: view direction and an up vector not parallel to it.
_CUBE = (((1, 0, 0), (0, -1, 0)), ((-1, 0, 0), (0, -1, 0)), ((0, 1, 0), (0, 0, 1)),
         ((0, -1, 0), (0, 0, -1)), ((0, 0, 1), (0, -1, 0)), ((0, 0, -1), (0, -1, 0)))


def _up_for(forward):
    return (1.0, 0.0, 0.0) if abs(forward[1]) > 0.9 else (0.0, 1.0, 0.0)


def light_views(light, centre, radius):
    """The views of one light over a scene within the sphere (centre, radius): a list of
    (world-to-clip (4, 4) float64, orthographic?, near, far, texel factor), one per map
    (the texel factor is a texel's world size for an orthographic map, its size per unit
    of depth for a perspective one)."""
    radius = max(float(radius), 1e-6)
    res = light.shadow_resolution
    if isinstance(light, DirectionalLight):
        d = light.direction
        eye = centre - d * 2.0 * radius
        view = Camera.look_at(eye, centre, _up_for(d)).view
        extent, near, far = radius * 1.01, radius * 0.9, radius * 3.1
        P = np.zeros((4, 4))
        P[0, 0] = P[1, 1] = 1.0 / extent
        P[2, 2] = -2.0 / (far - near)
        P[2, 3] = -(far + near) / (far - near)
        P[3, 3] = 1.0
        return [(P @ view, True, near, far, 2.0 * extent / res)]
    pos = light.position
    dist = float(np.linalg.norm(centre - pos))
    far = dist + radius * 1.01
    near = max(far * 1e-4, (dist - radius) * 0.9)     # far * 1e-4 for a light inside the scene
    if isinstance(light, SpotLight):
        fov = min(2.0 * light.outer_angle + 2.0, 178.0)
        cam = Camera.look_at(pos, pos + light.direction, _up_for(light.direction), fov,
                             near=near, far=far)
        return [(cam.view_projection(res, res), False, near, far,
                 2.0 * math.tan(math.radians(fov) / 2.0) / res)]
    views = []
    for forward, up in _CUBE:
        cam = Camera.look_at(pos, pos + np.asarray(forward, float), up, 90.0, near=near, far=far)
        views.append((cam.view_projection(res, res), False, near, far, 2.0 / res))
    return views


def build_shadow_maps(packed, lights, world, shadow_map, workspace=None):
    """Render the maps of every light with shadows.

    Parameters
    ----------
    packed : PackedScene
    lights : list of lights (the scene's, in order)
    world : (V, 3) float32
        World positions from stage 1 (for the scene's bounding sphere).
    shadow_map : callable
        ``pipeline._shadow_map(packed, view_proj, size, ortho, near, far, workspace, out)``
        writes a map's linear depth into ``out`` ((size * size,) float32; passed in: this
        module does not know the stages).

    Returns
    -------
    first : dict light index -> first map row
    maps : (M, MAP_WIDTH) float64
    depth : (N,) float32 linear depth per texel, inf where no surface
    """
    first, rows, views, offset = {}, [], [], 0
    if len(world):
        lo, hi = world.min(axis=0).astype(np.float64), world.max(axis=0).astype(np.float64)
        centre = (lo + hi) / 2.0
        radius = float(np.linalg.norm(hi - lo)) / 2.0
    else:
        centre, radius = np.zeros(3), 1.0
    for index, light in enumerate(lights):
        if not light.shadows:
            continue
        first[index] = len(rows)
        res = light.shadow_resolution
        for view_proj, ortho, near, far, texel in light_views(light, centre, radius):
            views.append((view_proj, res, ortho, near, far, offset))
            row = np.zeros(MAP_WIDTH)
            row[0:16] = view_proj.reshape(-1)
            row[16], row[17], row[18] = res, offset, float(ortho)
            row[19], row[20], row[21], row[22] = near, far, texel, light.pcf_radius
            rows.append(row)
            offset += res * res
    maps = np.array(rows, np.float64).reshape(-1, MAP_WIDTH)
    if not views:
        return first, maps, np.zeros(1, np.float32)
    # every map written in place into one array (no concatenation: a 2048^2 map is 16 MB),
    # kept in the workspace: the maps it held are the ones being replaced
    depth = (np.empty(offset, np.float32) if workspace is None
             else workspace.get("shadow_depth", (offset,), np.float32))
    for view_proj, res, ortho, near, far, start in views:
        shadow_map(packed, view_proj, res, ortho, near, far, workspace,
                   depth[start:start + res * res])
    return first, maps, depth


def _light_key(light):
    parts = [type(light).__name__, light.shadow_resolution, light.pcf_radius]
    for name in ("position", "direction", "outer_angle"):
        if hasattr(light, name):
            parts.append(np.asarray(getattr(light, name)).tobytes())
    return repr(parts)


class ShadowCache:
    """The shadow maps of the last frame, reused while the lights with shadows and the
    geometry (the packed vertices and every model matrix) are unchanged."""

    def __init__(self):
        self.key = None
        self.value = None

    def get(self, packed, lights, world, shadow_map, workspace=None):
        h = hashlib.blake2b(digest_size=16)
        h.update(np.ascontiguousarray(packed.models).tobytes())
        h.update(str(id(packed.vertices)).encode())
        h.update(str([_light_key(light) for light in lights if light.shadows]).encode())
        h.update(str([i for i, light in enumerate(lights) if light.shadows]).encode())
        key = h.digest()
        if key != self.key:
            self.value = build_shadow_maps(packed, lights, world, shadow_map, workspace)
            self.key = key
        return self.value

