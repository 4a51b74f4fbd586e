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
barycentrics. The fast renderer must reproduce steps 1-5 bit for bit (same formulas, same
order of floating-point operations), which is why the arithmetic below is spelled out
instead of using ``@``.

References: fill rule -- the Direct3D 10 rasterization rules
(https://learn.microsoft.com/windows/win32/direct3d11/d3d10-graphics-programming-guide-rasterizer-stage-rules);
clipping -- Blinn & Newell, "Clipping using homogeneous coordinates" (SIGGRAPH 1978);
perspective-correct interpolation -- https://www.comp.nus.edu.sg/~lowkl/publications/lowk_persp_interp_techrep.pdf
"""

import numpy as np

from rasterizer.limits import as_image_size
from rasterizer.conventions import HALF_SUBPIXEL, SUBPIXEL
from rasterizer.limits import guard_factors
from rasterizer.pack import check_mesh
from rasterizer.frame import OUTPUTS, Frame, check_outputs
from rasterizer.scene import Scene
from shading.lights import PointLight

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
    """Per-pixel visibility state: nearest depth and who is there."""

    def __init__(self, width, height):
        self.z = np.full((height, width), np.inf)
        self.object_id = np.full((height, width), -1, np.int32)
        self.face_id = np.full((height, width), -1, np.int32)
        self.bary = np.zeros((height, width, 3))    # barycentrics in the source triangle
        self.w = np.zeros((height, width))          # clip w = distance along the view axis


def rasterize_triangle(verts, width, height, cull_back, obj_index, face_index, buf):
    """Steps 3-5 for one clipped, fanned triangle.

    ``verts``: three 7-tuples (clip x, y, z, w, b0, b1, b2).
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

    j0 = max(0, (min(X0, X1, X2) - HALF_SUBPIXEL + SUBPIXEL - 1) // SUBPIXEL)
    j1 = min(width - 1, (max(X0, X1, X2) - HALF_SUBPIXEL) // SUBPIXEL)
    i0 = max(0, (min(Y0, Y1, Y2) - HALF_SUBPIXEL + SUBPIXEL - 1) // SUBPIXEL)
    i1 = min(height - 1, (max(Y0, Y1, Y2) - HALF_SUBPIXEL) // SUBPIXEL)
    if j0 > j1 or i0 > i1:
        return
    px = np.arange(j0, j1 + 1, dtype=np.int64)[None, :] * SUBPIXEL + HALF_SUBPIXEL
    py = np.arange(i0, i1 + 1, dtype=np.int64)[:, None] * SUBPIXEL + HALF_SUBPIXEL

    # Edge k is opposite vertex k; e_k / area is the screen-space barycentric of vertex k.
    e0 = (X2 - X1) * (py - Y1) - (Y2 - Y1) * (px - X1)
    e1 = (X0 - X2) * (py - Y2) - (Y0 - Y2) * (px - X2)
    e2 = (X1 - X0) * (py - Y0) - (Y1 - Y0) * (px - X0)
    inside = np.ones(e0.shape, bool)
    for e, dx, dy in ((e0, X2 - X1, Y2 - Y1), (e1, X0 - X2, Y0 - Y2), (e2, X1 - X0, Y1 - Y0)):
        inside &= (e > 0) | ((e == 0) & is_top_left(dx, dy))

    inv_area = 1.0 / float(area)
    f0, f1, f2 = e0.astype(np.float64), e1.astype(np.float64), e2.astype(np.float64)
    z = (f0 * z0 + f1 * z1 + f2 * z2) * inv_area       # z/w is affine in screen space
    region = (slice(i0, i1 + 1), slice(j0, j1 + 1))
    win = inside & (z < buf.z[region])                  # strict: ties keep the earlier one
    if not win.any():
        return
    buf.z[region][win] = z[win]
    buf.object_id[region][win] = obj_index
    buf.face_id[region][win] = face_index
    # Perspective-correct barycentrics: weight each vertex by l_k / w_k, then normalise.
    q0, q1, q2 = f0[win] * inv_area * iw0, f1[win] * inv_area * iw1, f2[win] * inv_area * iw2
    s = q0 + q1 + q2
    b = (q0[:, None] * np.asarray(bary[0]) + q1[:, None] * np.asarray(bary[1])
         + q2[:, None] * np.asarray(bary[2])) / s[:, None]
    buf.bary[region][win] = b
    buf.w[region][win] = 1.0 / s


def rasterize_object(obj, obj_index, view_proj, width, height, buf):
    """Steps 1-5 for every face of one object, in face order."""
    gx, gy = guard_factors(width, height)
    world = transform_points(obj.transform, obj.mesh.vertices)
    clip = transform_points(view_proj, world[:, :3])
    cull_back = obj.cull == "back"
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
                               obj_index, face_index, buf)


# ----------------------------------------------------------------------------- shading

def _normalize(v):
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def illuminate(p, n, eye, scene, material, model):
    """A = ka*Ia + sum kd*Il*max(0, s.n) and S = sum ks*Il*spec at points p with unit
    normals n, both (N, 3). Returns A, S as (N, 3) float64 (unclamped)."""
    v = _normalize(eye[None, :] - p)
    A = np.broadcast_to(material.ambient * scene.ambient, p.shape).astype(np.float64)
    S = np.zeros_like(A)
    for light in scene.lights:
        if isinstance(light, PointLight):
            s = _normalize(light.position[None, :] - p)
        else:
            s = np.broadcast_to(-light.direction, p.shape)
        sn = np.sum(s * n, axis=1)
        lit = sn > 0.0
        A = A + material.diffuse * light.intensity * np.where(lit, sn, 0.0)[:, None]
        if model == "blinn-phong":
            h = s + v
            hlen = np.linalg.norm(h, axis=1)
            c = np.divide(np.sum(n * h, axis=1), hlen, out=np.zeros_like(hlen), where=hlen > 0)
        else:
            r = 2.0 * sn[:, None] * n - s
            c = np.sum(r * v, axis=1)
        spec = np.where(lit, np.maximum(0.0, c) ** material.shininess, 0.0)
        S = S + material.specular * light.intensity * spec[:, None]
    return A, S


def sample_texture(image, uv):
    """Bilinear, repeat-wrapped lookup of (N, 2) UVs ((0, 0) = bottom-left) -> (N, 3)."""
    h, w = image.shape[:2]
    x = uv[:, 0].astype(np.float64) * w - 0.5
    y = (1.0 - uv[:, 1].astype(np.float64)) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    tx, ty = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    return ((1 - tx) * (1 - ty) * image[y0, x0] + tx * (1 - ty) * image[y0, x1]
            + (1 - tx) * ty * image[y1, x0] + tx * ty * image[y1, x1])


def shade_object(obj, scene, pix_faces, bary):
    """Colour and shading normal of the visible pixels of one object.

    pix_faces : (N,) face indices; bary : (N, 3) perspective-correct barycentrics.
    Returns colour (N, 3) float64 in [0, 1] and normal (N, 3).
    """
    mesh, mat = obj.mesh, obj.material
    eye = scene.camera.eye
    world = transform_points(obj.transform, mesh.vertices)[:, :3]
    vnormals = _normalize(mesh.normals.astype(np.float64) @ obj.normal_matrix.T)
    tri = mesh.faces[pix_faces]                                   # (N, 3) vertex indices

    def interp(attr):                                            # per-vertex -> per-pixel
        return sum(bary[:, k:k + 1] * attr[tri[:, k]] for k in range(3))

    p = interp(world)
    T = np.ones_like(p)                                          # multiplies kd and ka
    if mat.texture is not None:
        T = T * sample_texture(mat.texture.image, interp(mesh.uv.astype(np.float64)))
    if mesh.vertex_colors is not None:
        T = T * interp(mesh.vertex_colors.astype(np.float64))
    if mesh.face_colors is not None:
        T = T * mesh.face_colors[pix_faces]

    def toward_eye(n, at):
        if not obj.two_sided:
            return n
        back = np.sum(n * (eye[None, :] - at), axis=1) < 0.0
        return np.where(back[:, None], -n, n)

    if obj.shading == "flat":
        corners = world[mesh.faces]                              # (F, 3, 3)
        fn = _normalize(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
        centroid = corners.mean(axis=1)
        fn = toward_eye(fn, centroid)
        A, S = illuminate(centroid, fn, eye, scene, mat, obj.illumination)
        normal = fn[pix_faces]
        color = T * A[pix_faces] + S[pix_faces]
    elif obj.shading == "gouraud":
        vn = toward_eye(vnormals, world)
        A, S = illuminate(world, vn, eye, scene, mat, obj.illumination)
        normal = toward_eye(_normalize(interp(vnormals)), p)
        color = T * interp(A) + interp(S)
    else:
        normal = toward_eye(_normalize(interp(vnormals)), p)
        if obj.shading == "phong":
            A, S = illuminate(p, normal, eye, scene, mat, obj.illumination)
            color = T * A + S
        else:  # unlit: the surface colour as it is
            color = T * mat.diffuse
    return np.clip(color, 0.0, 1.0), normal


# ----------------------------------------------------------------------------- entry point

def render(scene, width, height, outputs=OUTPUTS):
    """Render ``scene`` at ``width`` x ``height`` following the conventions literally.

    Parameters
    ----------
    scene : Scene
    width, height : int
        Image size in pixels, 1..16384.
    outputs : sequence of str
        Which of ``Frame``'s buffers to fill besides colour (all by default).

    Returns
    -------
    Frame
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene: must be a Scene, got {type(scene).__name__}")
    width, height = as_image_size(width, height)
    outputs = check_outputs(outputs)
    for k, obj in enumerate(scene.objects):      # arrays may have changed since validation
        check_mesh(obj.mesh, f"scene.objects[{k}].mesh")
    view_proj = scene.camera.view_projection(width, height)
    buf = _Buffers(width, height)
    for obj_index, obj in enumerate(scene.objects):
        rasterize_object(obj, obj_index, view_proj, width, height, buf)

    color = np.empty((height, width, 3), np.uint8)
    color[...] = np.floor(scene.background * 255.0 + 0.5).astype(np.uint8)
    normal = np.zeros((height, width, 3), np.float32)
    for obj_index, obj in enumerate(scene.objects):
        mask = buf.object_id == obj_index
        if not mask.any():
            continue
        rgb, n = shade_object(obj, scene, buf.face_id[mask], buf.bary[mask])
        color[mask] = np.floor(rgb * 255.0 + 0.5).astype(np.uint8)
        normal[mask] = n
    return Frame(color,
                 depth=buf.w.astype(np.float32) if "depth" in outputs else None,
                 normal=normal if "normal" in outputs else None,
                 object_id=buf.object_id if "object_id" in outputs else None,
                 face_id=buf.face_id if "face_id" in outputs else None)
