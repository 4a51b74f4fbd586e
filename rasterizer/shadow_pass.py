"""Shadow maps: for every light with ``shadows=True``, depth-only renders from the light
through the same setup, binning and raster stages (``pipeline._shadow_map``; open meshes
with both sides, closed ones with their front faces alone: ``shadow_modes``), as linear
depth along the light's view axis for the lookups of ``shading.shadowing``.

    directional  one orthographic map along the light, fitted to the scene's bounding sphere
    spot         one perspective map along the axis, covering the outer cone
    point        six 90-degree perspective maps, the faces of a cube (+x, -x, +y, -y, +z, -z)

An alpha-masked object (``Material(alpha_mode="mask")``) casts no shadow where its
texture's alpha, sampled at the map texel's centre as seen from the light, is below the
cutoff (the raster pass's alpha test, ``tile_raster``).

``ShadowCache`` keeps the maps of a packed scene while neither the light nor any
geometry has moved (a camera orbit renders no shadow map twice).
"""

import hashlib
import math

import numpy as np

from rasterizer.camera import Camera
from shading.lights import DirectionalLight, SpotLight
from shading.materials import CULL_FRONT, CULL_MODES, MODE_CULL
from shading.shadowing import MAP_WIDTH

__all__ = ["light_views", "shadow_modes", "build_shadow_maps", "ShadowCache"]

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


def shadow_modes(packed, world, light, reach):
    """The per-object modes one light's maps are rendered with: ``packed.modes`` with
    the culling replaced. A closed mesh (``Mesh.closed_orientation``) draws its front
    faces alone: along any ray from outside a closed surface the first face it meets is
    one it enters by, a front face, so the nearest depth is the same with half the
    triangles. Not when a point or spot light is within ``reach`` of the mesh's bounding
    box (it may be inside, or the near plane may cut the mesh open), and not under a
    projective transform;
    a mirroring one (negative determinant) or inward winding swaps the faces' screen
    winding. Open meshes draw both sides, whatever their own culling: a sheet casts a
    shadow from either side.

    Parameters
    ----------
    packed : PackedScene
    world : (V, 3) float32
        World positions (stage 1).
    light : a light of shading.lights
    reach : float
        World distance from the light within which the map's near plane may cut
        (``_near_reach``; unused for a directional light, whose map starts before the
        scene's bounding sphere).

    Returns
    -------
    modes : (O, MODE_WIDTH) int32
    """
    if packed.closed is None:           # once per PackedScene: its meshes stay
        packed.closed = [source[0].closed_orientation() for source in packed.sources]
    modes = packed.modes.copy()
    modes[:, MODE_CULL] = 0
    starts = np.searchsorted(packed.vertex_object, np.arange(len(packed.models) + 1))
    for o, model in enumerate(packed.models):
        sign = packed.closed[o]
        if not sign or starts[o] == starts[o + 1]:
            continue
        if not np.array_equal(model[3], [0.0, 0.0, 0.0, 1.0]):
            continue
        if not isinstance(light, DirectionalLight):
            lo, hi = _bounds(world[starts[o]:starts[o + 1]])
            gap = np.maximum(np.maximum(lo - light.position, light.position - hi), 0.0)
            if np.linalg.norm(gap) <= reach:
                continue
        sign *= int(np.sign(np.linalg.det(model[:3, :3])))
        # outward and counter-clockwise seen from outside: the far side is clockwise on
        # screen, culled as back faces
        modes[o, MODE_CULL] = CULL_MODES["back"] if sign > 0 else CULL_FRONT if sign < 0 else 0
    return modes


def _bounds(points):
    """(lo, hi) float64 corners of the bounding box of (N, 3) points, N > 0 (column by
    column: NumPy's axis-0 min/max of a (N, 3) array is 10x slower)."""
    return (np.array([points[:, k].min() for k in range(3)], np.float64),
            np.array([points[:, k].max() for k in range(3)], np.float64))


def _near_reach(ortho, near, texel, res):
    """How far from a perspective light its near plane reaches: a point of the frustum
    at depth ``near`` lies at most near / cos(corner angle) away, tan(corner) = sqrt(2)
    tan(fov / 2), with tan(fov / 2) = texel * res / 2 (``light_views``)."""
    if ortho:
        return 0.0
    t = texel * res / 2.0
    return near * math.sqrt(1.0 + 2.0 * t * t)


def build_shadow_maps(packed, lights, world, shadow_map, workspace=None):
    """Render the maps of every light with shadows.

    Parameters
    ----------
    packed : PackedScene
    lights : list of lights (the scene's, in order)
    world : (V, 3) float32
        World positions from stage 1 (for the scene's bounding sphere).
    shadow_map : callable
        ``pipeline._shadow_map(packed, view_proj, size, ortho, near, far, workspace, out,
        modes)`` writes a map's linear depth into ``out`` ((size * size,) float32; passed
        in: this module does not know the stages), with the per-object ``modes`` of
        ``shadow_modes``, and returns the rectangle of texels it wrote (map columns 23-26).

    Returns
    -------
    first : dict light index -> first map row
    maps : (M, MAP_WIDTH) float64
    depth : (N,) float32 linear depth per texel, inf where no surface (only within each
        map's drawn rectangle)
    """
    first, rows, views, offset = {}, [], [], 0
    if len(world):
        lo, hi = _bounds(world)
        centre = (lo + hi) / 2.0
        radius = float(np.linalg.norm(hi - lo)) / 2.0
    else:
        centre, radius = np.zeros(3), 1.0
    for index, light in enumerate(lights):
        if not light.shadows:
            continue
        first[index] = len(rows)
        res = light.shadow_resolution
        light_maps = light_views(light, centre, radius)
        # one culling for all of a light's maps (a point light's six share near and fov)
        modes = shadow_modes(packed, world, light,
                             max(_near_reach(o, n, t, res) for _, o, n, _, t in light_maps))
        for view_proj, ortho, near, far, texel in light_maps:
            views.append((view_proj, res, ortho, near, far, offset, modes))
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
    for row, (view_proj, res, ortho, near, far, start, modes) in zip(maps, views):
        row[23:27] = shadow_map(packed, view_proj, res, ortho, near, far, workspace,
                                depth[start:start + res * res], modes)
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
        h.update(np.ascontiguousarray(packed.tex_params).tobytes())     # (alpha masks)
        h.update(str((id(packed.vertices), id(packed.texels))).encode())
        h.update(str([_light_key(light) for light in lights if light.shadows]).encode())
        h.update(str([i for i, light in enumerate(lights) if light.shadows]).encode())
        key = h.digest()
        if key != self.key:
            self.value = build_shadow_maps(packed, lights, world, shadow_map, workspace)
            self.key = key
        return self.value

