"""The reference renderer: the rendering conventions written out plainly, in NumPy.

It is the oracle the fast renderer is tested against and the baseline the benchmarks
report against, so it is written to be read, not to be quick. For every triangle, in
object order then face order:

1. transform its vertices to world and clip space;
2. clip it against the near, far and guard-band planes (Sutherland-Hodgman in homogeneous
   space), every new vertex carrying its barycentric coordinates in the source triangle;
3. fan the clipped polygon into triangles, project and snap them to the 1/256-pixel grid;
4. over the bounding box, evaluate the three integer edge functions at pixel centres and
   keep the pixels inside under the top-left rule;
5. depth-test them (nearer z wins, ties go to the earlier triangle).

Then every visible pixel is shaded once from its source triangle and perspective-correct
barycentrics. With several samples per pixel, steps 4-5 run at every sample too (and at
the centre, for depth, normal and ids), and each piece is shaded once per pixel it
covers a sample of; the colour is the mean over the samples (``_resolve``). The fast renderer must reproduce steps 1-5 bit for bit (same formulas, same
order of floating-point operations), which is why the arithmetic below is spelled out
instead of using ``@``.

References: fill rule -- the Direct3D 10 rasterization rules
(https://learn.microsoft.com/windows/win32/direct3d11/d3d10-graphics-programming-guide-rasterizer-stage-rules);
clipping -- Blinn & Newell, "Clipping using homogeneous coordinates" (SIGGRAPH 1978);
perspective-correct interpolation -- https://www.comp.nus.edu.sg/~lowkl/publications/lowk_persp_interp_techrep.pdf
"""

import math

import numpy as np

from rasterizer.limits import (as_image_size, check_encoding, check_memory, check_samples,
                               render_bytes)
from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL, sample_offsets
from rasterizer.limits import guard_factors
from rasterizer.pack import check_mesh, check_world_bounds
from rasterizer.frame import DEFAULT_OUTPUTS, Frame, check_outputs
from rasterizer.scene import Scene
from shading.lights import DirectionalLight, SpotLight, spot_factor
from shading.normal_maps import compute_tangents
from shading.textures import linear_to_srgb, srgb_to_linear

__all__ = ["render"]


# ----------------------------------------------------------------------------- geometry

def transform_points(m, p):
    """Affine/projective transform of (N, 3) points by a 4x4 matrix -> (N, 4), in float64.

    Written term by term so that the fast renderer (scalar code) rounds identically.
    """
    x, y, z = p[:, 0].astype(np.float64), p[:, 1].astype(np.float64), p[:, 2].astype(np.float64)
    out = np.empty((len(p), 4))
    for r in range(4):
        out[:, r] = m[r, 0] * x + m[r, 1] * y + m[r, 2] * z + m[r, 3]
    return out


def clip_distances(v, gx, gy):
    """Signed distances of a clip-space vertex (x, y, z, w, ...) to the six planes;
    >= 0 means inside. Order: near, far, left, right, bottom, top (guard band)."""
    x, y, z, w = v[0], v[1], v[2], v[3]
    return (z + w, w - z, x + gx * w, gx * w - x, y + gy * w, gy * w - y)


def clip_polygon(poly, gx, gy):
    """Sutherland-Hodgman clipping of a convex polygon in homogeneous clip space.

    ``poly`` is a list of 7-tuples (x, y, z, w, b0, b1, b2): clip coordinates followed by
    barycentric coordinates in the source triangle. Each intersection is computed from
    the inside vertex toward the outside one, so an edge shared by two triangles is cut
    at exactly the same point from both sides (watertight).
    """
    for plane in range(6):
        out = []
        n = len(poly)
        for k in range(n):
            cur, nxt = poly[k], poly[(k + 1) % n]
            dc = clip_distances(cur, gx, gy)[plane]
            dn = clip_distances(nxt, gx, gy)[plane]
            if dc >= 0.0:
                out.append(cur)
            if (dc >= 0.0) != (dn >= 0.0):
                a, b, da, db = (cur, nxt, dc, dn) if dc >= 0.0 else (nxt, cur, dn, dc)
                t = da / (da - db)
                out.append(tuple(a[i] + t * (b[i] - a[i]) for i in range(7)))
        poly = out
        if len(poly) < 3:
            return []
    return poly


def snap(v, width, height):
    """Project a clip-space vertex and snap it to the 1/256-pixel grid.

    Returns (X, Y, z_ndc, 1/w): X, Y integer window coordinates in 1/256 pixel from the
    top-left corner (y down), z in NDC [-1, 1], and the reciprocal of clip w.
    """
    inv_w = 1.0 / v[3]
    X = int(np.floor((v[0] * inv_w + 1.0) * (width * (SUBPIXEL / 2)) + 0.5))
    Y = int(np.floor((1.0 - v[1] * inv_w) * (height * (SUBPIXEL / 2)) + 0.5))
    return X, Y, v[2] * inv_w, inv_w


def is_top_left(dx, dy):
    """Top-left rule for an edge of a triangle with positive area in our orientation
    (y down): a left edge goes up (dy < 0), a top edge is horizontal going right."""
    return dy < 0 or (dy == 0 and dx > 0)


class _Buffers:
    """Visibility state: at every pixel centre the nearest depth and who is there; with
    several samples per pixel also, per sample, the nearest depth and which piece (fanned
    triangle, numbered in drawing order) owns it."""

    def __init__(self, width, height, samples=1):
        self.z = np.full((height, width), np.inf)
        self.object_id = np.full((height, width), -1, np.int32)
        self.face_id = np.full((height, width), -1, np.int32)
        self.bary = np.zeros((height, width, 3))    # barycentrics in the source triangle
        self.w = np.zeros((height, width))          # clip w = distance along the view axis
        self.samples = samples
        self.offsets = sample_offsets(samples)      # (S, 2) in 1/SUBPIXEL pixel
        self.owner = np.full((height, width), -1, np.int64)   # piece at the centre
        self.sample_z = np.full((height, width, samples), np.inf)
        self.sample_owner = np.full((height, width, samples), -1, np.int64)
        self.pieces = []    # per piece: (X, Y, 1/w, bary) after reordering, object, face
        self.depth_map = None   # (a, b) of an orthographic camera (Camera.depth_map)
        self.dbary = np.zeros((height, width, 3, 2))    # their screen derivatives
        self.textures = _Textures()


def _edge_functions(X, Y, px, py):
    """e_k at fixed-point positions (px, py): edge k is opposite vertex k, e_k / area is
    the screen-space barycentric of vertex k. Exact integers."""
    (X0, X1, X2), (Y0, Y1, Y2) = X, Y
    e0 = (X2 - X1) * (py - Y1) - (Y2 - Y1) * (px - X1)
    e1 = (X0 - X2) * (py - Y2) - (Y0 - Y2) * (px - X2)
    e2 = (X1 - X0) * (py - Y0) - (Y1 - Y0) * (px - X0)
    return e0, e1, e2


def _edge_steps(X, Y):
    """How each edge function changes per 1/SUBPIXEL step in x and in y (it is affine)."""
    (X0, X1, X2), (Y0, Y1, Y2) = X, Y
    return (Y1 - Y2, Y2 - Y0, Y0 - Y1), (X2 - X1, X0 - X2, X1 - X0)


def _inside(X, Y, e):
    """The top-left rule: inside where every edge function is > 0, or 0 on a top or left
    edge."""
    (X0, X1, X2), (Y0, Y1, Y2) = X, Y
    inside = np.ones(e[0].shape, bool)
    for ek, dx, dy in zip(e, (X2 - X1, X0 - X2, X1 - X0), (Y2 - Y1, Y0 - Y2, Y1 - Y0)):
        inside &= (ek > 0) | ((ek == 0) & is_top_left(dx, dy))
    return inside


def rasterize_triangle(verts, width, height, cull_back, obj_index, face_index, buf,
                       mask=None):
    """Steps 3-5 for one clipped, fanned triangle.

    ``verts``: three 7-tuples (clip x, y, z, w, b0, b1, b2). ``mask``: for an
    alpha-masked object, ``mask(face_index, X, Y, iw, bary, inv_area, e)`` is True where
    the texture's alpha at the positions of edge functions ``e`` passes the cutoff; other
    positions are not covered.
    """
    snapped = [snap(v, width, height) for v in verts]
    bary = [v[4:7] for v in verts]
    (X0, Y0, _, _), (X1, Y1, _, _), (X2, Y2, _, _) = snapped
    area = (X1 - X0) * (Y2 - Y0) - (Y1 - Y0) * (X2 - X0)
    if area == 0:
        return
    # With y down, area < 0 means counter-clockwise on screen: front-facing.
    if cull_back and area > 0:
        return
    if area < 0:  # reorder so that area > 0 and "inside" means every edge function >= 0
        snapped[1], snapped[2] = snapped[2], snapped[1]
        bary[1], bary[2] = bary[2], bary[1]
        area = -area
    (X0, Y0, z0, iw0), (X1, Y1, z1, iw1), (X2, Y2, z2, iw2) = snapped
    X, Y = (X0, X1, X2), (Y0, Y1, Y2)
    piece = len(buf.pieces)
    buf.pieces.append((X, Y, (iw0, iw1, iw2), bary, obj_index, face_index))
    inv_area = 1.0 / float(area)

    def depth(e):
        f0, f1, f2 = (ek.astype(np.float64) for ek in e)
        return (f0 * z0 + f1 * z1 + f2 * z2) * inv_area    # z/w is affine in screen space

    if buf.samples > 1:     # every sample, over the box widened by a pixel
        j0 = max(0, (min(X) - SUBPIXEL) // SUBPIXEL)
        j1 = min(width - 1, max(X) // SUBPIXEL)
        i0 = max(0, (min(Y) - SUBPIXEL) // SUBPIXEL)
        i1 = min(height - 1, max(Y) // SUBPIXEL)
        if j0 <= j1 and i0 <= i1:
            region = (slice(i0, i1 + 1), slice(j0, j1 + 1))
            px = np.arange(j0, j1 + 1, dtype=np.int64)[None, :] * SUBPIXEL + HALF_SUBPIXEL
            py = np.arange(i0, i1 + 1, dtype=np.int64)[:, None] * SUBPIXEL + HALF_SUBPIXEL
            zc = depth(_edge_functions(X, Y, px, py))   # z/w at the centre ...
            for k, (dx, dy) in enumerate(buf.offsets):
                e = _edge_functions(X, Y, px + dx, py + dy)
                # ... plus the plane's change over the sample's offset
                share = [np.float64(a * dx + b * dy) for a, b in zip(*_edge_steps(X, Y))]
                z = zc + (share[0] * z0 + share[1] * z1 + share[2] * z2) * inv_area
                win = _inside(X, Y, e) & (z < buf.sample_z[region][:, :, k])
                if mask is not None and win.any():
                    win &= mask(face_index, X, Y, (iw0, iw1, iw2), bary, inv_area, e)
                buf.sample_z[region][:, :, k][win] = z[win]
                buf.sample_owner[region][:, :, k][win] = piece

    j0 = max(0, (min(X) - HALF_SUBPIXEL + SUBPIXEL - 1) // SUBPIXEL)
    j1 = min(width - 1, (max(X) - HALF_SUBPIXEL) // SUBPIXEL)
    i0 = max(0, (min(Y) - HALF_SUBPIXEL + SUBPIXEL - 1) // SUBPIXEL)
    i1 = min(height - 1, (max(Y) - HALF_SUBPIXEL) // SUBPIXEL)
    if j0 > j1 or i0 > i1:
        return
    px = np.arange(j0, j1 + 1, dtype=np.int64)[None, :] * SUBPIXEL + HALF_SUBPIXEL
    py = np.arange(i0, i1 + 1, dtype=np.int64)[:, None] * SUBPIXEL + HALF_SUBPIXEL
    e = _edge_functions(X, Y, px, py)
    z = depth(e)
    region = (slice(i0, i1 + 1), slice(j0, j1 + 1))
    win = _inside(X, Y, e) & (z < buf.z[region])        # strict: ties keep the earlier one
    if mask is not None and win.any():
        win &= mask(face_index, X, Y, (iw0, iw1, iw2), bary, inv_area, e)
    if not win.any():
        return
    buf.z[region][win] = z[win]
    buf.object_id[region][win] = obj_index
    buf.face_id[region][win] = face_index
    buf.owner[region][win] = piece
    f0, f1, f2 = (ek[win].astype(np.float64) for ek in e)
    b, w = _perspective(f0, f1, f2, inv_area, (iw0, iw1, iw2), bary)
    buf.bary[region][win] = b
    buf.dbary[region][win] = _bary_gradients(b, w, inv_area, (iw0, iw1, iw2), bary, X, Y)
    # depth along the view axis: clip w, or for an orthographic camera (w = 1) the
    # affine z/w mapped back to the axis
    buf.w[region][win] = w if buf.depth_map is None else \
        buf.depth_map[0] * z[win] + buf.depth_map[1]


def _perspective(f0, f1, f2, inv_area, iw, bary):
    """Perspective-correct barycentrics in the source triangle, and clip w, from the edge
    functions (float64 arrays): weight each vertex by l_k / w_k, then normalise."""
    q0, q1, q2 = f0 * inv_area * iw[0], f1 * inv_area * iw[1], f2 * inv_area * iw[2]
    s = q0 + q1 + q2
    b = (q0[:, None] * np.asarray(bary[0]) + q1[:, None] * np.asarray(bary[1])
         + q2[:, None] * np.asarray(bary[2])) / s[:, None]
    return b, 1.0 / s


def _bary_gradients(b, w, inv_area, iw, bary, X, Y):
    """Exact screen derivatives of the perspective-correct barycentrics (per pixel, x
    right, y down): b = sum_k q_k B_k / s with q_k = e_k * inv_area / w_k affine in
    screen space, so db/dx = (sum_k dq_k/dx B_k - b * sum_k dq_k/dx) / s (the quotient
    rule; s = 1 / w). Returns (N, 3, 2): [..., 0] along x, [..., 1] along y."""
    a, c = _edge_steps(X, Y)
    out = np.empty(b.shape + (2,))
    for axis, steps in enumerate((a, c)):
        dq = [np.float64(steps[k]) * SUBPIXEL * inv_area * iw[k] for k in range(3)]
        d = sum(dq[k] * np.asarray(bary[k], np.float64) for k in range(3))
        out[:, :, axis] = (d[None, :] - b * sum(dq)) * w[:, None]
    return out


def rasterize_object(obj, obj_index, view_proj, width, height, buf):
    """Steps 1-5 for every face of one object, in face order."""
    gx, gy = guard_factors(width, height)
    world = transform_points(obj.transform, obj.mesh.vertices)
    clip = transform_points(view_proj, world[:, :3])
    cull_back = obj.cull == "back"
    mask = _alpha_mask(obj, buf.textures)
    corners = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    for face_index, face in enumerate(obj.mesh.faces):
        poly = [tuple(clip[face[k]]) + corners[k] for k in range(3)]
        dist = np.array([clip_distances(v, gx, gy) for v in poly])
        if np.any(np.all(dist < 0.0, axis=0)):
            continue                        # wholly outside one plane
        if np.any(dist < 0.0):
            poly = clip_polygon(poly, gx, gy)
        for k in range(1, len(poly) - 1):   # fan: (0, k, k+1)
            rasterize_triangle((poly[0], poly[k], poly[k + 1]), width, height, cull_back,
                               obj_index, face_index, buf, mask)


# ----------------------------------------------------------------------------- shading

def _normalize(v):
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def light_factor(light, p, s):
    """f = att * spot of a light at points p (N, 3), s the unit vectors to it: 1 for a
    directional light; 1 / (kc + kl*d + kq*d^2) for point and spot lights, a spot light's
    times its cone (``shading.lights.spot_factor``)."""
    if isinstance(light, DirectionalLight):
        return np.ones(len(p))
    d = np.linalg.norm(light.position[None, :] - p, axis=1)
    kc, kl, kq = light.attenuation
    f = 1.0 / (kc + kl * d + kq * d * d)
    if isinstance(light, SpotLight):
        cos_angle = -np.sum(s * light.direction[None, :], axis=1)
        f = f * spot_factor(cos_angle, math.cos(math.radians(light.inner_angle)),
                            math.cos(math.radians(light.outer_angle)))
    return f


def illuminate(p, n, eye, scene, material, model, lights=None, vis=None, ambient=True):
    """A = ka*Ia + sum V*f*kd*Il*max(0, s.n) and S = sum V*f*ks*Il*spec at points p with
    unit normals n, both (N, 3), f = ``light_factor``; over ``lights`` (default: the
    scene's), V = ``vis[k]`` ((N,) visibility of light k, default 1), the ambient term only
    if ``ambient``. Returns A, S as (N, 3) float64 (unclamped)."""
    lights = scene.lights if lights is None else lights
    v = _normalize(eye[None, :3] - p * eye[3])     # eye: the homogeneous view point
    A = np.broadcast_to(material.ambient * scene.ambient if ambient else np.zeros(3),
                        p.shape).astype(np.float64)
    S = np.zeros_like(A)
    for k, light in enumerate(lights):
        if isinstance(light, DirectionalLight):
            s = np.broadcast_to(-light.direction, p.shape)
        else:
            s = _normalize(light.position[None, :] - p)
        f = light_factor(light, p, s)
        if vis is not None:
            f = f * vis[k]
        sn = np.sum(s * n, axis=1)
        lit = sn > 0.0
        A = A + material.diffuse * light.intensity * np.where(lit, sn * f, 0.0)[:, None]
        if model == "blinn-phong":
            h = s + v
            hlen = np.linalg.norm(h, axis=1)
            c = np.divide(np.sum(n * h, axis=1), hlen, out=np.zeros_like(hlen), where=hlen > 0)
        else:
            r = 2.0 * sn[:, None] * n - s
            c = np.sum(r * v, axis=1)
        spec = np.where(lit, np.maximum(0.0, c) ** material.shininess * f, 0.0)
        S = S + material.specular * light.intensity * spec[:, None]
    return A, S


#: Shadow rays ignore hits nearer than this fraction of the scene's bounding radius (the
#: surface the ray starts on).
SHADOW_EPSILON = 1e-5


def scene_triangles(scene):
    """(T, 3, 3) float64 world-space corners of every triangle of every object (all of
    them cast shadows, whatever their culling)."""
    parts = [transform_points(o.transform, o.mesh.vertices)[:, :3][o.mesh.faces]
             for o in scene.objects if len(o.mesh.faces)]
    return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


def visibility(points, light, tris, eps, cutouts=()):
    """V in {0, 1} of ``light`` from each of ``points`` (N, 3), by ray casting: the segment
    from the point to the light (to infinity against a directional light's direction) is
    tested against every triangle (Moller-Trumbore); hits nearer than ``eps`` (world
    units) are the surface itself and ignored, as are hits beyond the light.
    ``cutouts``: (first, end, passes) per alpha-masked object, its triangles
    ``tris[first:end]``; a hit on one counts only where ``passes(faces, u, w)`` (the
    object's faces, the hit's barycentrics of corners 1 and 2) is True."""
    if isinstance(light, DirectionalLight):
        d = np.broadcast_to(-light.direction, points.shape)
        t_max = np.full(len(points), np.inf)
    else:
        d = light.position[None, :] - points
        t_max = np.linalg.norm(d, axis=1)
        d = d / np.maximum(t_max, 1e-300)[:, None]
        t_max = t_max - eps
    lit = np.ones(len(points), bool)
    for start in range(0, len(tris), 128):
        a, b, c = (tris[start:start + 128, k][None] for k in range(3))   # (1, C, 3)
        e1, e2 = b - a, c - a
        pv = np.cross(d[:, None], e2)                                     # (N, C, 3)
        det = np.sum(e1 * pv, axis=2)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = points[:, None] - a
        u = np.sum(tv * pv, axis=2) * inv
        qv = np.cross(tv, e1)
        w = np.sum(d[:, None] * qv, axis=2) * inv
        t = np.sum(e2 * qv, axis=2) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > eps) & (t < t_max[:, None])
        for first, end, passes in cutouts:
            lo, hi = max(first - start, 0), min(end - start, hit.shape[1])
            if lo >= hi:
                continue
            i, j = np.nonzero(hit[:, lo:hi])
            j = j + lo
            if len(i):
                hit[i, j] = passes(start + j - first, u[i, j], w[i, j])
        lit &= ~hit.any(axis=1)
    return lit.astype(np.float64)


# ----------------------------------------------------------------------------- textures

def mip_levels(rgba):
    """Mip levels of an (H, W, 4) float64 image by the box filter of ``shading.textures``,
    written independently: each output texel is the integral of the (piecewise constant)
    input over its footprint [i*r, (i+1)*r), from the cumulative sums, divided by r."""
    levels = [np.asarray(rgba, np.float64)]
    while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
        level = levels[-1]
        for axis in (0, 1):
            level = _box_down(level, axis)
        levels.append(level)
    return levels


def _box_down(a, axis):
    n = a.shape[axis]
    if n == 1:
        return a
    m = n // 2
    r = n / m
    a = np.moveaxis(a, axis, 0)
    cumulative = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])

    def integral(x):                    # of the input over [0, x]
        k = np.minimum(np.floor(x).astype(np.int64), n - 1)
        frac = (x - k).reshape((-1,) + (1,) * (a.ndim - 1))
        return cumulative[k] + frac * a[k]

    edges = np.arange(m + 1) * r
    out = (integral(edges[1:]) - integral(edges[:-1])) / r
    return np.moveaxis(out, 0, axis)


class _Textures:
    """Mip levels per (texture, colour space), built once per render."""

    def __init__(self):
        self._kept = {}

    def levels(self, texture, color_space):
        key = (id(texture), color_space)
        if key not in self._kept:
            rgb = texture.image.astype(np.float64)
            if color_space == "srgb":
                rgb = srgb_to_linear(rgb)
            rgba = np.concatenate([rgb, texture.alpha[:, :, None].astype(np.float64)], axis=2)
            self._kept[key] = (texture, mip_levels(rgba))
        return self._kept[key][1]


def _wrap_index(i, n, mode):
    if mode == "clamp":
        return np.clip(i, 0, n - 1)
    if mode == "mirror":
        t = np.mod(i, 2 * n)
        return np.where(t < n, t, 2 * n - 1 - t)
    return np.mod(i, n)


def _bilinear(level, u, v, wrap):
    """Bilinear RGBA of one level (h, w, 4) at UVs u, v (N,)."""
    h, w = level.shape[:2]
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xa, xb = _wrap_index(x0, w, wrap[0]), _wrap_index(x0 + 1, w, wrap[0])
    ya, yb = _wrap_index(y0, h, wrap[1]), _wrap_index(y0 + 1, h, wrap[1])
    return ((1 - tx) * (1 - ty) * level[ya, xa] + tx * (1 - ty) * level[ya, xb]
            + (1 - tx) * ty * level[yb, xa] + tx * ty * level[yb, xb])


def _mipmapped(levels, u, v, lam, wrap, taps=None, du=None, dv=None):
    """``taps`` bilinear lookups per point (default one: the point itself; else along
    (du, dv)) on level floor(lam), mixed by the fraction with ceil(taps / 2) on the next
    level (trilinear); lam clamped to [0, levels - 1]."""
    if taps is None:
        taps, du, dv = np.ones(len(u), np.int64), np.zeros(len(u)), np.zeros(len(u))
    top = len(levels) - 1
    lam = np.clip(np.where(lam > 0.0, lam, 0.0), 0.0, top)
    d = np.floor(lam).astype(np.int64)
    f = (lam - d)[:, None]
    lo = _tap_mean(levels, d, u, v, du, dv, taps, wrap)
    hi = _tap_mean(levels, np.minimum(d + 1, top), u, v, du, dv, (taps + 1) // 2, wrap)
    return np.where(f > 0.0, lo + f * (hi - lo), lo)


def sample_texture(levels, uv, duv, material):
    """RGBA (N, 4) of a texture's mip ``levels`` at UVs (N, 2) with screen derivatives
    ``duv`` (N, 4): du/dx, dv/dx, du/dy, dv/dy; the filter, wrap modes and anisotropy of
    ``material`` (the rules are in ``shading.textures``)."""
    u, v = uv[:, 0].astype(np.float64), uv[:, 1].astype(np.float64)
    wrap = material.wrap
    h, w = levels[0].shape[:2]
    if material.filter == "nearest":
        x = _wrap_index(np.floor(u * w).astype(np.int64), w, wrap[0])
        y = _wrap_index(np.floor((1.0 - v) * h).astype(np.int64), h, wrap[1])
        return levels[0][y, x]
    if material.filter == "bilinear" or len(levels) == 1:
        return _bilinear(levels[0], u, v, wrap)
    ax, ay, bx, by = duv[:, 0] * w, duv[:, 1] * h, duv[:, 2] * w, duv[:, 3] * h
    rho_x, rho_y = np.sqrt(ax * ax + ay * ay), np.sqrt(bx * bx + by * by)
    rho_max = np.maximum(rho_x, rho_y)
    with np.errstate(divide="ignore", invalid="ignore"):
        if material.filter == "trilinear":
            return _mipmapped(levels, u, v, np.where(rho_max > 0, np.log2(rho_max), -np.inf),
                              wrap)
        rho_min = np.minimum(rho_x, rho_y)
        top = float(material.max_anisotropy)
        eta = np.where(rho_min > 0, np.minimum(rho_max / rho_min, top), top)
        eta = np.where(rho_max > 0, eta, 1.0)
        lam = np.where(rho_max > 0, np.log2(rho_max / eta), -np.inf)
    taps = np.ceil(eta).astype(np.int64)
    major_x = rho_x > rho_y
    du = np.where(major_x, duv[:, 0], duv[:, 2])
    dv = np.where(major_x, duv[:, 1], duv[:, 3])
    return _mipmapped(levels, u, v, lam, wrap, taps, du, dv)


def _tap_mean(levels, level, u, v, du, dv, taps, wrap):
    """Mean of ``taps`` bilinear lookups per point at offsets i / (taps + 1) - 1/2
    (i = 1..taps; the point itself for one tap) along (du, dv), on mip ``level``."""
    out = np.zeros((len(u), 4))
    for i in range(1, int(taps.max(initial=1)) + 1):
        idx = np.nonzero(taps >= i)[0]
        t = np.where(taps[idx] > 1, i / (taps[idx] + 1.0) - 0.5, 0.0)
        tu, tv = u[idx] + t * du[idx], v[idx] + t * dv[idx]
        for k in np.unique(level[idx]):
            sel = level[idx] == k
            out[idx[sel]] += _bilinear(levels[k], tu[sel], tv[sel], wrap)
    return out / taps[:, None]


def _uv_at(mesh, faces, bary, dbary):
    """UVs (N, 2) and their screen derivatives (N, 4) at barycentrics of ``faces``."""
    corners = mesh.uv.astype(np.float64)[mesh.faces[faces]]             # (N, 3, 2)
    uv = np.einsum("nk,nkc->nc", bary, corners)
    dx = np.einsum("nk,nkc->nc", dbary[:, :, 0], corners)
    dy = np.einsum("nk,nkc->nc", dbary[:, :, 1], corners)
    return uv, np.c_[dx[:, 0], dx[:, 1], dy[:, 0], dy[:, 1]]


def _alpha_mask(obj, textures):
    """``rasterize_triangle``'s mask test for an alpha-masked object, else None."""
    mat = obj.material
    if mat.alpha_mode != "mask" or mat.texture is None or obj.mesh.uv is None:
        return None
    levels = textures.levels(mat.texture, mat.texture_color_space)

    def passes(face_index, X, Y, iw, bary, inv_area, e):
        shape = np.broadcast(*e).shape
        f0, f1, f2 = (np.broadcast_to(ek, shape).reshape(-1).astype(np.float64) for ek in e)
        b, w = _perspective(f0, f1, f2, inv_area, iw, bary)
        db = _bary_gradients(b, w, inv_area, iw, bary, X, Y)
        faces = np.full(len(b), face_index)
        uv, duv = _uv_at(obj.mesh, faces, b, db)
        alpha = sample_texture(levels, uv, duv, mat)[:, 3]
        return (alpha >= mat.alpha_cutoff).reshape(shape)

    return passes


def _normal_mapped(obj, normal, back, faces, bary, uv, duv, textures):
    """Phong shading normals (N, 3) with the object's normal map (``shading.normal_maps``):
    ``normal`` is the unit interpolated normal after the two-sided flip (``back`` where
    flipped); the frame is built on the unflipped normal and flipped with it."""
    mesh, mat = obj.mesh, obj.material
    tangents = compute_tangents(mesh.vertices, mesh.faces, mesh.normals, mesh.uv)
    lin = obj.transform[:3, :3]
    t_world = tangents[:, :3].astype(np.float64) @ lin.T
    t_world = _normalize(t_world)
    hand = tangents[:, 3] * (-1.0 if np.linalg.det(lin) < 0 else 1.0)
    tri = mesh.faces[faces]
    t = sum(bary[:, k:k + 1] * t_world[tri[:, k]] for k in range(3))
    n = np.where(back[:, None], -normal, normal)
    m = sample_texture(textures.levels(mat.normal_texture, "linear"), uv, duv, mat)[:, :3]
    m = (2.0 * m - 1.0) * np.array([mat.normal_scale, mat.normal_scale, 1.0])
    mlen = np.linalg.norm(m, axis=1, keepdims=True)
    m = np.where(mlen > 0, m / np.where(mlen > 0, mlen, 1.0), [[0.0, 0.0, 1.0]])
    t = t - n * np.sum(t * n, axis=1, keepdims=True)
    tlen = np.linalg.norm(t, axis=1, keepdims=True)
    ok = tlen[:, 0] > 0
    t = t / np.where(ok[:, None], tlen, 1.0)
    sign = np.where(hand[tri[:, 0]] < 0, -1.0, 1.0)[:, None]
    b = sign * np.cross(n, t)
    p = _normalize(m[:, :1] * t + m[:, 1:2] * b + m[:, 2:3] * n)
    p = np.where((ok & (np.linalg.norm(p, axis=1) > 0))[:, None], p, n)
    return np.where(back[:, None], -p, p)


def shade_object(obj, scene, pix_faces, bary, shadows=None, dbary=None, textures=None):
    """Colour and shading normal of the visible pixels of one object.

    pix_faces : (N,) face indices; bary : (N, 3) perspective-correct barycentrics;
    shadows : None, or ``visibility``'s (triangles, eps, cutouts) when a light has shadows;
    dbary : (N, 3, 2) their screen derivatives (zeros if None: textures at level 0);
    textures : the render's mip levels (``_Textures``).
    Returns colour (N, 3) float64 in [0, 1] and normal (N, 3).

    A light with shadows is visible or not from each pixel's surface point (V_l, per
    pixel in every mode): flat and Gouraud shading add its terms, evaluated at the
    centroid or interpolated from the vertices, times V_l at the pixel.
    """
    mesh, mat = obj.mesh, obj.material
    eye = scene.camera.view_point       # (4,): the eye and 1, or toward it and 0 (orthographic)
    world = transform_points(obj.transform, mesh.vertices)[:, :3]
    vnormals = _normalize(mesh.normals.astype(np.float64) @ obj.normal_matrix.T)
    tri = mesh.faces[pix_faces]                                   # (N, 3) vertex indices

    def interp(attr):                                            # per-vertex -> per-pixel
        return sum(bary[:, k:k + 1] * attr[tri[:, k]] for k in range(3))

    p = interp(world)
    T = np.ones_like(p)                                          # multiplies kd and ka
    textures = _Textures() if textures is None else textures
    if mesh.uv is not None and (mat.texture is not None or mat.normal_texture is not None):
        uv, duv = _uv_at(mesh, pix_faces, bary,
                         np.zeros(bary.shape + (2,)) if dbary is None else dbary)
    if mat.texture is not None and mesh.uv is not None:
        T = T * sample_texture(textures.levels(mat.texture, mat.texture_color_space), uv,
                               duv, mat)[:, :3]
    if mesh.vertex_colors is not None:
        T = T * interp(mesh.vertex_colors.astype(np.float64))
    if mesh.face_colors is not None:
        T = T * mesh.face_colors[pix_faces]

    def is_back(n, at):
        if not obj.two_sided:
            return np.zeros(len(n), bool)
        return np.sum(n * (eye[None, :3] - at * eye[3]), axis=1) < 0.0

    def toward_eye(n, at):
        return np.where(is_back(n, at)[:, None], -n, n)

    shadowed = [light for light in scene.lights if light.shadows] if shadows else []
    plain = [light for light in scene.lights if not (shadows and light.shadows)]
    vis = [visibility(p, light, *shadows) for light in shadowed]
    if obj.shading == "flat":
        corners = world[mesh.faces]                              # (F, 3, 3)
        fn = _normalize(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
        centroid = corners.mean(axis=1)
        fn = toward_eye(fn, centroid)
        A, S = illuminate(centroid, fn, eye, scene, mat, obj.illumination, plain)
        A, S = A[pix_faces], S[pix_faces]
        for light, v in zip(shadowed, vis):
            Al, Sl = illuminate(centroid, fn, eye, scene, mat, obj.illumination, [light],
                                ambient=False)
            A, S = A + v[:, None] * Al[pix_faces], S + v[:, None] * Sl[pix_faces]
        normal = fn[pix_faces]
        color = T * A + S
    elif obj.shading == "gouraud":
        vn = toward_eye(vnormals, world)
        A, S = illuminate(world, vn, eye, scene, mat, obj.illumination, plain)
        A, S = interp(A), interp(S)
        for light, v in zip(shadowed, vis):
            Al, Sl = illuminate(world, vn, eye, scene, mat, obj.illumination, [light],
                                ambient=False)
            A, S = A + v[:, None] * interp(Al), S + v[:, None] * interp(Sl)
        normal = toward_eye(_normalize(interp(vnormals)), p)
        color = T * A + S
    else:
        raw = _normalize(interp(vnormals))
        back = is_back(raw, p)
        normal = np.where(back[:, None], -raw, raw)
        if obj.shading == "phong" and mat.normal_texture is not None and mesh.uv is not None:
            normal = _normal_mapped(obj, normal, back, pix_faces, bary, uv, duv, textures)
        if obj.shading == "phong":
            by_light = dict(zip(map(id, shadowed), vis))
            A, S = illuminate(p, normal, eye, scene, mat, obj.illumination, scene.lights,
                              [by_light.get(id(light), 1.0) for light in scene.lights])
            color = T * A + S
        else:  # unlit: the surface colour as it is
            color = T * mat.diffuse
    return np.clip(color, 0.0, 1.0), normal


def _shadow_setup(scene, textures):
    """(triangles, eps, cutouts) for ``shade_object`` when any light casts shadows, else
    None (``visibility``'s arguments)."""
    if not any(light.shadows for light in scene.lights):
        return None
    tris = scene_triangles(scene)
    if not len(tris):
        return None
    pts = tris.reshape(-1, 3)
    radius = float(np.linalg.norm(pts - pts.mean(axis=0), axis=1).max())
    cutouts, first = [], 0
    for obj in scene.objects:           # in scene_triangles' order
        n = len(obj.mesh.faces)
        passes = _shadow_alpha(obj, textures) if n else None
        if passes is not None:
            cutouts.append((first, first + n, passes))
        first += n
    return tris, SHADOW_EPSILON * max(radius, 1e-30), cutouts


def _shadow_alpha(obj, textures):
    """For an alpha-masked object, ``visibility``'s test of a hit: whether the texture's
    alpha at the hit passes the cutoff (sampled without a footprint, on level 0: a ray
    has none; the fast renderer's shadow map samples it as seen from the light, which
    is level 0 too wherever the map's texels are smaller than the texture's). Else
    None."""
    mat = obj.material
    if mat.alpha_mode != "mask" or mat.texture is None or obj.mesh.uv is None:
        return None
    levels = textures.levels(mat.texture, mat.texture_color_space)
    corners = obj.mesh.uv.astype(np.float64)[obj.mesh.faces]             # (F, 3, 2)

    def passes(faces, u, w):
        c = corners[faces]
        uv = (1.0 - u - w)[:, None] * c[:, 0] + u[:, None] * c[:, 1] + w[:, None] * c[:, 2]
        alpha = sample_texture(levels, uv, np.zeros((len(uv), 4)), mat)[:, 3]
        return alpha >= mat.alpha_cutoff

    return passes


# ----------------------------------------------------------------------------- entry point

def _fragments(buf):
    """With several samples per pixel: every (pixel, piece) pair where the piece covers a
    sample or the centre. Returns flat pixel index, piece, the number of samples it covers,
    and its shading position in 1/SUBPIXEL pixel (float): the centre if it covers the
    centre, else the mean of the samples it covers."""
    h, w, n = buf.sample_owner.shape
    owners = np.concatenate([buf.sample_owner, buf.owner[:, :, None]], axis=2)
    owners = owners.reshape(h * w, n + 1)
    cols = np.arange(w, dtype=np.int64)[None, :].repeat(h, 0).reshape(-1)
    rows = np.arange(h, dtype=np.int64)[:, None].repeat(w, 1).reshape(-1)
    out = []
    for k in range(n + 1):
        piece = owners[:, k]
        first = (piece >= 0) & ~np.any(owners[:, :k] == piece[:, None], axis=1)
        pix = np.nonzero(first)[0]
        piece = piece[pix]
        mine = owners[pix, :n] == piece[:, None]               # samples it covers
        count = mine.sum(axis=1)
        at_centre = owners[pix, n] == piece
        mean = (mine[:, :, None] * buf.offsets[None]).sum(axis=1) / np.maximum(count, 1)[:, None]
        sx = cols[pix] * SUBPIXEL + HALF_SUBPIXEL + np.where(at_centre, 0.0, mean[:, 0])
        sy = rows[pix] * SUBPIXEL + HALF_SUBPIXEL + np.where(at_centre, 0.0, mean[:, 1])
        out.append((pix, piece, count, sx, sy, at_centre))
    return [np.concatenate(parts) for parts in zip(*out)]


def _resolve(scene, buf, background, shadows):
    """Multisampled colour: each covering piece shaded once per pixel, the pixel the mean
    of its samples' clamped colours (background where none covers one, given as
    ``background`` (3,) float in the output's linear space). (H, W, 3) float64."""
    h, w, n = buf.sample_owner.shape
    pix, piece, count, sx, sy, at_centre = _fragments(buf)
    acc = np.zeros((h * w, 3))
    uncovered = (buf.sample_owner < 0).sum(axis=2).reshape(-1)
    acc += (uncovered / n)[:, None] * background[None, :]
    obj_of = np.array([p[4] for p in buf.pieces], np.int64)
    for obj_index, obj in enumerate(scene.objects):
        sel = np.nonzero(obj_of[piece] == obj_index)[0]
        if not len(sel):
            continue
        bary = np.empty((len(sel), 3))
        dbary = np.empty((len(sel), 3, 2))
        faces = np.empty(len(sel), np.int64)
        for m, f in enumerate(sel):
            (X, Y, iw, b, _, face) = buf.pieces[piece[f]]
            if at_centre[f]:                        # exactly the one-sample arithmetic
                e = _edge_functions(X, Y, np.int64(sx[f]), np.int64(sy[f]))
                fe = [np.float64(ek) for ek in e]
            else:   # the edge functions are affine: the centre's plus the offset's share
                cx = (pix[f] % w) * SUBPIXEL + HALF_SUBPIXEL
                cy = (pix[f] // w) * SUBPIXEL + HALF_SUBPIXEL
                e = _edge_functions(X, Y, np.int64(cx), np.int64(cy))
                dx, dy = sx[f] - cx, sy[f] - cy
                a, c = _edge_steps(X, Y)
                fe = [np.float64(e[k]) + np.float64(a[k]) * dx + np.float64(c[k]) * dy
                      for k in range(3)]
            area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0])
            bb, ww = _perspective(*(np.array([v]) for v in fe), 1.0 / float(area), iw, b)
            bary[m], faces[m] = bb[0], face
            dbary[m] = _bary_gradients(bb, ww, 1.0 / float(area), iw, b, X, Y)[0]
        rgb, _ = shade_object(obj, scene, faces, bary, shadows, dbary, buf.textures)
        np.add.at(acc, pix[sel], (count[sel] / n)[:, None] * rgb)
    return acc.reshape(h, w, 3)


def render(scene, width, height, outputs=DEFAULT_OUTPUTS, samples=1,
           output_encoding="linear"):
    """Render ``scene`` at ``width`` x ``height`` following the conventions literally.

    Parameters
    ----------
    scene : Scene
    width, height : int
        Image size in pixels, 1..16384.
    outputs : sequence of str
        Which of ``Frame``'s buffers to fill besides colour (``DEFAULT_OUTPUTS`` unless
        told; ``coverage`` on request).
    samples : {1, 2, 4, 8, 16}
        Samples per pixel (``rasterizer.conventions`` for the positions and the rules).
    output_encoding : {"linear", "srgb"}
        Colour bytes as ``round(255 * c)`` or ``round(255 * srgb(c))`` (the background
        is given encoded; with several samples it is decoded, mixed, encoded again).

    Returns
    -------
    Frame
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene: must be a Scene, got {type(scene).__name__}")
    width, height = as_image_size(width, height)
    outputs = check_outputs(outputs)
    samples = check_samples(samples)
    srgb = check_encoding(output_encoding) == "srgb"
    encode = linear_to_srgb if srgb else (lambda c: c)
    for k, obj in enumerate(scene.objects):      # arrays may have changed since validation
        check_mesh(obj.mesh, f"scene.objects[{k}].mesh")
        check_world_bounds(obj, f"scene.objects[{k}]")
    # per-sample depth, owner and colour (samples + the centre), plus the outputs
    check_memory(render_bytes(scene.triangle_count, width, height)
                 + width * height * (samples + 1) * 40,
                 f"reference render of {scene.triangle_count} triangles at {width}x{height}")
    view_proj = scene.camera.view_projection(width, height)
    buf = _Buffers(width, height, samples)
    buf.depth_map = scene.camera.depth_map()
    for obj_index, obj in enumerate(scene.objects):
        rasterize_object(obj, obj_index, view_proj, width, height, buf)

    background = np.floor(scene.background * 255.0 + 0.5).astype(np.uint8)
    shadows = _shadow_setup(scene, buf.textures)
    color = np.empty((height, width, 3), np.uint8)
    color[...] = background
    normal = np.zeros((height, width, 3), np.float32)
    for obj_index, obj in enumerate(scene.objects):
        mask = buf.object_id == obj_index
        if not mask.any():
            continue
        rgb, n = shade_object(obj, scene, buf.face_id[mask], buf.bary[mask], shadows,
                              buf.dbary[mask], buf.textures)
        color[mask] = np.floor(encode(rgb) * 255.0 + 0.5).astype(np.uint8)
        normal[mask] = n
    if samples > 1:
        linear_bg = background / 255.0
        if srgb:
            linear_bg = srgb_to_linear(linear_bg)
        resolved = np.clip(_resolve(scene, buf, linear_bg, shadows), 0.0, 1.0)
        color = np.floor(encode(resolved) * 255.0 + 0.5).astype(np.uint8)
        coverage = (buf.sample_owner >= 0).mean(axis=2).astype(np.float32)
    else:
        coverage = (buf.object_id >= 0).astype(np.float32)
    return Frame(color,
                 depth=buf.w.astype(np.float32) if "depth" in outputs else None,
                 normal=normal if "normal" in outputs else None,
                 object_id=buf.object_id if "object_id" in outputs else None,
                 face_id=buf.face_id if "face_id" in outputs else None,
                 coverage=coverage if "coverage" in outputs else None,
                 background=background)
