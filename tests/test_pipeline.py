"""The fast renderer against the reference renderer, plus determinism and robustness.

Agreement required: object_id and face_id identical; colour within 1/255 per channel on
at least 99.99% of covered pixels and within 2/255 everywhere; depth within 1e-5
relative; normals within 1e-4.
"""

import numba
import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rasterizer as rz
from conftest import mesh_path, screen_camera, screen_scene
from rasterizer import reference
from rasterizer.pipeline import pack_scene, render_packed


def assert_matches_reference(scene, width, height):
    fast = rz.render(scene, width, height)
    ref = reference.render(scene, width, height)
    np.testing.assert_array_equal(fast.object_id, ref.object_id)
    np.testing.assert_array_equal(fast.face_id, ref.face_id)
    covered = ref.object_id >= 0
    diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max(axis=2)
    assert diff.max() <= 2, f"colour differs by {diff.max()}/255"
    if covered.any():
        assert (diff[covered] <= 1).mean() >= 0.9999
    np.testing.assert_allclose(fast.depth, ref.depth, rtol=1e-5, atol=0)
    np.testing.assert_allclose(fast.normal, ref.normal, atol=1e-4)
    # Fewer outputs take other code paths (run-wise Gouraud, colour reuse): same pixels.
    for outputs in (("color",), ("color", "depth", "face_id")):
        lean = rz.render(scene, width, height, outputs=outputs)
        np.testing.assert_array_equal(lean.color, fast.color)
        if "depth" in outputs:
            np.testing.assert_array_equal(lean.depth, fast.depth)
            np.testing.assert_array_equal(lean.face_id, fast.face_id)
    return fast


def fit_camera(points, direction=(1.0, 0.6, 1.4), fov=40.0):
    """A camera looking at the bounding sphere of (N, 3) world points from ``direction``."""
    pts = np.asarray(points, float)
    centre = (pts.min(0) + pts.max(0)) / 2
    radius = np.linalg.norm(pts - centre, axis=1).max()
    d = np.asarray(direction) / np.linalg.norm(direction)
    dist = radius / np.sin(np.radians(fov / 2)) * 1.05
    return rz.Camera.look_at(centre + d * dist, centre, fov_y_deg=fov,
                             near=dist * 0.05, far=dist * 3)


def two_lights():
    return [rz.PointLight((4, 5, 6), (1.0, 0.8, 0.6)), rz.DirectionalLight((-1, -0.2, -0.4), 0.5)]


# ----------------------------------------------------------------------------- agreement

def test_default_scene_matches_reference():
    assert_matches_reference(rz.default_scene(), 160, 120)


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong", "unlit"])
@pytest.mark.parametrize("illumination", ["phong", "blinn-phong"])
def test_primitives_every_mode_match_reference(shading, illumination):
    mat = rz.Material(diffuse=(0.7, 0.5, 0.3), specular=0.5, shininess=30)
    objs = []
    for k, tm in enumerate([trimesh.creation.icosphere(3), trimesh.creation.torus(1.0, 0.3),
                            trimesh.creation.box((1, 1, 1))]):
        m = np.eye(4)
        m[:3, 3] = (k * 1.6 - 1.6, 0.2 * k, -0.5 * k)
        objs.append(rz.Object(tm, mat, m, shading=shading, illumination=illumination,
                              two_sided=k == 1, cull="back" if k == 2 else "none"))
    cam = fit_camera(np.concatenate([o.mesh.vertices + o.transform[:3, 3] for o in objs]))
    assert_matches_reference(rz.Scene(cam, two_lights(), 0.15, objs, (0.2, 0.3, 0.4)), 96, 72)


def test_textures_and_vertex_and_face_colours_match_reference():
    rng = np.random.default_rng(3)
    grid = trimesh.creation.box((2, 2, 2))
    tex = rng.uniform(0, 1, (16, 24, 3))
    sphere = trimesh.creation.uv_sphere(1.0, count=[16, 16])
    uv = np.column_stack([np.arctan2(sphere.vertices[:, 1], sphere.vertices[:, 0]) / (2 * np.pi),
                          sphere.vertices[:, 2] * 0.5 + 0.5]) * 3.0
    textured = rz.Object(rz.Mesh(sphere.vertices, sphere.faces, uv=uv),
                         rz.Material(diffuse=0.9, specular=0.3, texture=tex), shading="phong")
    vcol = rz.Object(rz.Mesh(grid.vertices, grid.faces,
                             vertex_colors=rng.integers(0, 255, (8, 3), dtype=np.uint8)),
                     shading="gouraud")
    vcol.transform[:3, 3] = (2.5, 0, 0)
    fcol = rz.Object(rz.Mesh(grid.vertices, grid.faces, face_colors=rng.uniform(0, 1, (12, 3))),
                     shading="flat")
    fcol.transform[:3, 3] = (-2.5, 0, 0)
    cam = rz.Camera.look_at((1, 3, 7), (0, 0, 0), fov_y_deg=50)
    assert_matches_reference(rz.Scene(cam, two_lights(), 0.1, [textured, vcol, fcol]), 120, 64)


@pytest.mark.parametrize("name,shading", [("suzanne.obj", "flat"), ("teddy.obj", "gouraud"),
                                          ("teapot.obj", "phong"),
                                          ("african_head/african_head.obj", "phong")])
def test_shared_meshes_match_reference(name, shading):
    obj = rz.Object(trimesh.load(mesh_path(name), force="mesh"), shading=shading,
                    illumination="blinn-phong", two_sided=True)
    obj.material.specular[:] = 0.4
    scene = rz.Scene(fit_camera(obj.mesh.vertices), two_lights(), 0.1, [obj])
    assert_matches_reference(scene, 128, 128)


def test_bunny_matches_reference():
    obj = rz.Object(trimesh.load(mesh_path("bunny.obj"), force="mesh"), shading="phong")
    assert_matches_reference(rz.Scene(fit_camera(obj.mesh.vertices), two_lights(), 0.1, [obj]), 96, 96)


def test_clipping_cases_match_reference():
    # Camera inside a box, a plane through the near plane, geometry beyond the far plane.
    box = rz.Object(trimesh.creation.box((4, 4, 4)), shading="phong", two_sided=True)
    floor = rz.Object(rz.Mesh([(-1e3, -1, 1e3), (1e3, -1, 1e3), (1e3, -1, -1e3), (-1e3, -1, -1e3)],
                              [[0, 1, 2], [0, 2, 3]]), shading="gouraud")
    cam = rz.Camera.look_at((0.5, 0.1, 0.3), (2, -0.5, -1), fov_y_deg=110, near=0.02, far=3.0)
    assert_matches_reference(rz.Scene(cam, [rz.PointLight((0, 1.5, 0), 0.9)], 0.1,
                                      [floor, box]), 80, 60)



@pytest.mark.parametrize("samples", [1, 4])
def test_tiles_of_long_and_short_runs_match_reference(samples):
    # The shade pass sorts a tile's fragments by piece run by run where the runs (in scan
    # order) are long, one fragment at a time where they are short. Of the four tiles of
    # 128x128 (large triangles of three objects, a fine sphere in the lower right), the
    # upper right and lower left take the first way, the others the second (runs of ~7
    # fragments where three objects overlap; one or two on the sphere).
    size = 128
    big = screen_scene([[(0, 0), (127, 0), (0, 127)], [(20, 5), (60, 5), (20, 120)],
                        [(127, 10), (40, 60), (127, 60)]], size, size).objects
    ball = trimesh.creation.icosphere(4, radius=0.45)
    sphere = rz.Object(ball, rz.Material(diffuse=(0.8, 0.4, 0.2), specular=0.4),
                       np.array([[1, 0, 0, 0.45], [0, 1, 0, -0.45], [0, 0, 1, -2.0],
                                 [0, 0, 0, 1]]), shading="gouraud")
    scene = rz.Scene(screen_camera(size, size), [rz.PointLight((1, 1, 1))], 0.1,
                     [*big, sphere], background=(0.1, 0.2, 0.3))
    if samples == 1:
        frame = assert_matches_reference(scene, size, size)
    else:
        frame = assert_multisampled_matches_reference(scene, size, size, samples)
    assert set(np.unique(frame.object_id)) == {-1, 0, 1, 2, 3}


@pytest.mark.parametrize("ortho", [False, True])
def test_constant_colour_pieces_among_shaded_ones_match_reference(ortho):
    # At one sample, the pixels of flat and unlit objects (one colour per piece) are
    # written from a table per slot before the others are sorted and shaded in batches.
    # Here the four modes cross one another within each tile (tilted planes through a
    # fine flat sphere), so a tile's fragments alternate between the two ways; with the
    # normal asked for, unlit pixels take the batches instead (assert_matches_reference
    # renders all outputs, then fewer).
    objects = []
    for k, shading in enumerate(("flat", "unlit", "phong", "gouraud")):
        a = k * np.pi / 4
        c, s_ = np.cos(a), np.sin(a)
        plane = trimesh.creation.box((2.4, 2.4, 0.01))
        m = np.eye(4)
        m[:3, :3] = [[c, 0, s_], [0, 1, 0], [-s_, 0, c]]
        objects.append(rz.Object(plane, rz.Material((0.3 + 0.2 * k, 0.6, 0.4), 0.5, 20), m,
                                 shading=shading))
    objects.append(rz.Object(trimesh.creation.icosphere(4, radius=0.7),
                             rz.Material((0.9, 0.5, 0.2), 0.3, 10), shading="flat"))
    if ortho:
        cam = rz.Camera.orthographic((1.5, 1.0, 4.0), (0, 0, 0), height=3.0, near=0.5, far=20)
    else:
        cam = rz.Camera.look_at((1.5, 1.0, 4.0), (0, 0, 0), near=0.5, far=20)
    scene = rz.Scene(cam, two_lights(), 0.1, objects, (0.2, 0.3, 0.4))
    frame = assert_matches_reference(scene, 100, 80)
    ids = frame.object_id
    assert set(np.unique(ids)) == {-1, 0, 1, 2, 3, 4}
    # every mode owns pixels in the tile at the origin (the flat sphere, 4, for flat)
    assert set(np.unique(ids[:64, :64])) >= {1, 2, 3, 4}


def _ground_plane(size):
    return rz.Object(rz.Mesh([(-size, 0, -size), (size, 0, -size), (size, 0, size),
                              (-size, 0, size)], [[0, 2, 1], [0, 3, 2]]),
                     rz.Material((0.8, 0.6, 0.4), 0.5, 20), shading="phong")


@pytest.mark.parametrize("size", [1e7, 1e8])
def test_huge_clipped_ground_plane_matches_reference(size):
    # Was 6/255 (1e7) and 60/255 (1e8) off on most pixels: float32 clip barycentrics.
    cam = rz.Camera.look_at((0, 2, 5), (0, 0, -3), near=0.1, far=1e9)
    frame = assert_matches_reference(
        rz.Scene(cam, [rz.PointLight((0, 3, 0), 0.8)], 0.1, [_ground_plane(size)]), 160, 120)
    # Horizon 14.04 degrees above the centre of a 45 degree view: rows below it covered.
    assert (frame.object_id >= 0).all(axis=1).sum() == round(60 + 60 * 0.25 / np.tan(np.radians(22.5)))



@pytest.mark.parametrize("samples", [1, 4])
def test_flat_depth_near_and_far_matches_reference(samples):
    # Flat (and unlit) depth is clip w from the raster's z/w, w = P23 / (z/w + P22), or
    # the barycentric w where z/w + P22 is too small for that (beyond ~2e5 near-distances,
    # here 2e4): quads 3 away on the left, 1e10 away on the right (where the first would
    # be ~1e-5 off), the upper ones flat, the lower ones unlit.
    cam = rz.Camera.look_at((0, 0, 0), (0, 0, -1), near=0.1, far=1e12)
    objects = []
    for d in (3.0, 1e10):
        for shading, y0, y1 in (("flat", 0, d), ("unlit", -d, 0)):
            x0, x1 = (-d, 0) if d == 3.0 else (0, d)
            mesh = rz.Mesh([(x0, y0, -d), (x1, y0, -d), (x1, y1, -d), (x0, y1, -d)],
                           [[0, 1, 2], [0, 2, 3]])
            objects.append(rz.Object(mesh, rz.Material((0.8, 0.6, 0.4)), shading=shading))
    scene = rz.Scene(cam, [rz.PointLight((0, 1, 1), 0.8)], 0.1, objects)
    if samples == 1:
        frame = assert_matches_reference(scene, 96, 64)
    else:
        frame = assert_multisampled_matches_reference(scene, 96, 64, samples)
    ref = reference.render(scene, 96, 64)
    covered = frame.object_id >= 0
    np.testing.assert_allclose(frame.depth[covered], ref.depth[covered], rtol=1e-6)
    assert set(np.unique(frame.object_id)) == {0, 1, 2, 3}
    assert ((frame.depth > 2.9) & (frame.depth < 3.1)).sum() > 1000
    assert (frame.depth > 9e9).sum() > 1000


def _limit_cameras():
    from rasterizer.camera import MAX_FAR, MAX_FOCAL, MIN_FOV_DEG, MIN_HEIGHT
    from shading._validate import MAX_COORDINATE as M
    look = rz.Camera.look_at((0, 2, 5), (0, 0, -3))
    return {  # name: (camera, fraction of the image the plane covers)
        "far": (rz.Camera.look_at((0, 2, 5), (0, 0, -3), near=0.1, far=MAX_FAR), 0.8),
        "eye at the edge": (rz.Camera.look_at((M - 1e9, 2, 5), (M - 1e9, 0, -3), near=0.1,
                                              far=MAX_FAR), 0.8),
        "fov": (rz.Camera.look_at((0, 2, 5), (0, 0, -3), fov_y_deg=MIN_FOV_DEG, near=0.1,
                                  far=MAX_FAR), 1.0),
        "focal": (rz.Camera.from_intrinsics(MAX_FOCAL, MAX_FOCAL, 79.5, 59.5, look.pose,
                                            near=0.1, far=MAX_FAR), 1.0),
        "ortho height": (rz.Camera.orthographic((0, 2, 5), (0, 0, -3), height=MIN_HEIGHT,
                                                near=0.1, far=MAX_FAR), 1.0),
        "ortho wide": (rz.Camera.orthographic((0, M / 4, M / 4), (0, 0, 0), height=2 * M,
                                              near=0.1, far=MAX_FAR), 0.525),
    }


@pytest.mark.parametrize("name", list(_limit_cameras()))
def test_at_the_validated_limits_both_renderers_agree(name):
    """A ground plane of the largest accepted size, seen through cameras at the edges of
    the accepted ranges: the renderers agree (1/255) on the analytically right coverage,
    at 1 and 4 samples (within the limits the arithmetic holds; #15 items 9 and 10)."""
    from shading._validate import MAX_COORDINATE
    cam, fraction = _limit_cameras()[name]
    e = cam.eye
    scene = rz.Scene(cam, [rz.PointLight((e[0], e[1] + 1, e[2]), 0.8)], 0.1,
                     [_ground_plane(MAX_COORDINATE)])
    frame = assert_matches_reference(scene, 160, 120)
    assert abs((frame.object_id >= 0).mean() - fraction) < 0.01
    if fraction < 1:                                    # an edge to anti-alias
        assert_multisampled_matches_reference(scene, 160, 120, 4)


def test_beyond_the_limits_is_a_value_error_naming_the_field():
    from shading._validate import MAX_COORDINATE as M
    V = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    cases = [
        (lambda: rz.Mesh([(0, 0, 0), (1.01 * M, 0, 0), (0, 1, 0)], [[0, 1, 2]]), "Mesh.vertices"),
        (lambda: rz.Camera.look_at((0, 0, 2 * M)), "Camera.eye"),
        (lambda: rz.Camera.look_at((0, 0, 1), (0, 0, -1e308)), "Camera.target"),
        (lambda: rz.Camera.look_at((0, 0, 1), far=1e308), "Camera.far"),
        (lambda: rz.Camera.look_at((0, 0, 1), fov_y_deg=1e-300), "Camera.fov_y_deg"),
        (lambda: rz.Camera.from_intrinsics(1e300, 1, 0, 0), "Camera.fx"),
        (lambda: rz.Camera.from_intrinsics(1, 1, 1e300, 0), "Camera.cx"),
        (lambda: rz.Camera.orthographic((0, 0, 1), height=1e-300), "Camera.height"),
        (lambda: rz.Object(rz.Mesh(V, [[0, 1, 2]]), transform=np.diag([1e300, 1, 1, 1])),
         "Object.transform"),
        (lambda: rz.Object(rz.Mesh(V, [[0, 1, 2]]), transform=np.diag([1e-200, 1, 1, 1])),
         "Object.transform"),
        (lambda: rz.PointLight((1e300, 0, 0)), "PointLight.position"),
    ]
    for make, field in cases:
        with pytest.raises(ValueError, match=field.replace(".", r"\.")):
            make()
    # A transform within range that still moves the mesh out of range: refused at render.
    far_out = rz.Object(rz.Mesh([(0, 0, 0), (M / 2, 0, 0), (0, 1, 0)], [[0, 1, 2]]),
                        transform=np.diag([4.0, 1, 1, 1]))
    with pytest.raises(ValueError, match=r"scene\.objects\[0\]\.transform: puts vertices"):
        rz.render(far_out, 8, 8, camera=rz.Camera.look_at((0, 0, 5)))
    # A direction of huge magnitude is just a direction.
    np.testing.assert_allclose(rz.DirectionalLight((1e308, 0, 0)).direction, [1, 0, 0])


finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(verts=st.lists(st.tuples(finite, finite, st.floats(-6, 1.5, width=32)), min_size=3,
                      max_size=30),
       n_faces=st.integers(1, 25), seed=st.integers(0, 2**31 - 1),
       shading=st.sampled_from(["flat", "gouraud", "phong", "unlit"]),
       cull=st.sampled_from(["none", "back"]))
def test_random_triangle_soups_match_reference(verts, n_faces, seed, shading, cull):
    rng = np.random.default_rng(seed)
    faces = rng.integers(0, len(verts), (n_faces, 3))
    obj = rz.Object(rz.Mesh(verts, faces), rz.Material(0.8, 0.4, 12), shading=shading,
                    cull=cull, two_sided=bool(seed % 2))
    cam = rz.Camera.look_at((0, 0, 2), (0, 0, -1), fov_y_deg=70, near=0.1, far=8)
    assert_matches_reference(rz.Scene(cam, two_lights(), 0.1, [obj]), 33, 27)


# ----------------------------------------------------------------------------- multisampling

ALL = ("depth", "normal", "object_id", "face_id", "coverage")


def assert_multisampled_matches_reference(scene, width, height, samples):
    """At ``samples`` per pixel: ids and coverage identical to the reference's, colour
    within 1/255 on 99.99% of pixels (2/255 everywhere); depth, normal and ids identical
    to the fast renderer's one-sample frame."""
    fast = rz.render(scene, width, height, outputs=ALL, samples=samples)
    ref = reference.render(scene, width, height, outputs=ALL, samples=samples)
    one = rz.render(scene, width, height, outputs=ALL)
    np.testing.assert_array_equal(fast.object_id, ref.object_id)
    np.testing.assert_array_equal(fast.face_id, ref.face_id)
    np.testing.assert_array_equal(fast.coverage, ref.coverage)
    diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max(axis=2)
    assert diff.max() <= 2, f"colour differs by {diff.max()}/255"
    assert (diff <= 1).mean() >= 0.9999
    for name in ("depth", "normal", "object_id", "face_id"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(one, name))
    assert (fast.color != one.color).any()              # there are edges to anti-alias
    lean = rz.render(scene, width, height, outputs=("color",), samples=samples)
    np.testing.assert_array_equal(lean.color, fast.color)
    return fast


@pytest.mark.parametrize("samples", [2, 4, 8, 16])
def test_multisampled_primitives_match_reference(samples):
    mat = rz.Material(diffuse=(0.7, 0.5, 0.3), specular=0.5, shininess=30)
    objs = []
    for k, (tm, shading) in enumerate([(trimesh.creation.icosphere(3), "phong"),
                                       (trimesh.creation.torus(1.0, 0.3), "gouraud"),
                                       (trimesh.creation.box((1, 1, 1)), "flat"),
                                       (trimesh.creation.cylinder(0.4, 1.0), "unlit")]):
        m = np.eye(4)
        m[:3, 3] = (k * 1.4 - 2.1, 0.2 * k, -0.5 * k)
        objs.append(rz.Object(tm, mat, m, shading=shading, two_sided=k == 1,
                              illumination="blinn-phong" if k % 2 else "phong",
                              cull="back" if k == 2 else "none"))
    cam = fit_camera(np.concatenate([o.mesh.vertices + o.transform[:3, 3] for o in objs]))
    assert_multisampled_matches_reference(rz.Scene(cam, two_lights(), 0.15, objs,
                                                   (0.2, 0.3, 0.4)), 96, 72, samples)


@pytest.mark.parametrize("samples", [4, 16])
def test_multisampled_textures_and_colours_match_reference(samples):
    rng = np.random.default_rng(5)
    sphere = trimesh.creation.uv_sphere(1.0, count=[16, 16])
    uv = np.column_stack([np.arctan2(sphere.vertices[:, 1], sphere.vertices[:, 0]) / (2 * np.pi),
                          sphere.vertices[:, 2] * 0.5 + 0.5]) * 3.0
    textured = rz.Object(rz.Mesh(sphere.vertices, sphere.faces, uv=uv),
                         rz.Material(diffuse=0.9, specular=0.3,
                                     texture=rng.uniform(0, 1, (16, 24, 3))))
    box = trimesh.creation.box((2, 2, 2))
    vcol = rz.Object(rz.Mesh(box.vertices, box.faces,
                             vertex_colors=rng.integers(0, 255, (8, 3), dtype=np.uint8)),
                     shading="gouraud")
    vcol.transform[:3, 3] = (2.5, 0, 0)
    fcol = rz.Object(rz.Mesh(box.vertices, box.faces, face_colors=rng.uniform(0, 1, (12, 3))),
                     shading="flat")
    fcol.transform[:3, 3] = (-2.5, 0, 0)
    cam = rz.Camera.look_at((1, 3, 7), (0, 0, 0), fov_y_deg=50)
    assert_multisampled_matches_reference(
        rz.Scene(cam, two_lights(), 0.1, [textured, vcol, fcol], (1.0, 1.0, 1.0)), 120, 64,
        samples)


@pytest.mark.parametrize("samples", [4, 8])
def test_multisampled_orthographic_depth_is_the_centres(samples):
    """An orthographic camera's depth (the affine z mapped back to the view axis) in the
    multisampled barycentrics and the flat runs: identical to the one-sample frame's,
    within 1e-5 of the reference's, for Phong, Gouraud and flat objects."""
    objs = []
    for k, shading in enumerate(["phong", "gouraud", "flat"]):
        obj = rz.Object(trimesh.creation.icosphere(2, 0.8), shading=shading)
        obj.transform[:3, 3] = (k * 1.8 - 1.8, 0.3 * k, -0.7 * k)
        objs.append(obj)
    cam = rz.Camera.orthographic((0.5, 2, 6), (0, 0, 0), height=3.5, near=1.0, far=12.0)
    scene = rz.Scene(cam, two_lights(), 0.1, objs, (0.2, 0.3, 0.4))
    fast = assert_multisampled_matches_reference(scene, 72, 48, samples)
    ref = reference.render(scene, 72, 48, outputs=ALL, samples=samples)
    covered = fast.object_id >= 0
    assert covered.sum() > 1000 and len(np.unique(fast.object_id[covered])) == 3
    np.testing.assert_allclose(fast.depth[covered], ref.depth[covered], rtol=1e-5)


def test_multisampled_clipped_geometry_matches_reference():
    box = rz.Object(trimesh.creation.box((4, 4, 4)), shading="phong", two_sided=True)
    floor = rz.Object(rz.Mesh([(-1e3, -1, 1e3), (1e3, -1, 1e3), (1e3, -1, -1e3), (-1e3, -1, -1e3)],
                              [[0, 1, 2], [0, 2, 3]]), shading="gouraud")
    ball = rz.Object(trimesh.creation.icosphere(2, 0.3), shading="phong")
    ball.transform[:3, 3] = (1.5, -0.6, -1.2)
    cam = rz.Camera.look_at((0.5, 0.1, 0.3), (2, -0.5, -1), fov_y_deg=110, near=0.02, far=3.0)
    assert_multisampled_matches_reference(
        rz.Scene(cam, [rz.PointLight((0, 1.5, 0), 0.9)], 0.1, [floor, box, ball]), 80, 60, 8)


def test_multisampled_teapot_matches_reference():
    obj = rz.Object(trimesh.load(mesh_path("teapot.obj"), force="mesh"), shading="phong",
                    two_sided=True)
    scene = rz.Scene(fit_camera(obj.mesh.vertices), two_lights(), 0.1, [obj])
    assert_multisampled_matches_reference(scene, 96, 96, 4)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(verts=st.lists(st.tuples(finite, finite, st.floats(-6, 1.5, width=32)), min_size=3,
                      max_size=20),
       n_faces=st.integers(1, 16), seed=st.integers(0, 2**31 - 1),
       shading=st.sampled_from(["flat", "gouraud", "phong", "unlit"]),
       samples=st.sampled_from([2, 4, 8, 16]))
def test_multisampled_random_triangle_soups_match_reference(verts, n_faces, seed, shading,
                                                             samples):
    rng = np.random.default_rng(seed)
    faces = rng.integers(0, len(verts), (n_faces, 3))
    obj = rz.Object(rz.Mesh(verts, faces), rz.Material(0.8, 0.4, 12), shading=shading,
                    two_sided=bool(seed % 2))
    cam = rz.Camera.look_at((0, 0, 2), (0, 0, -1), fov_y_deg=70, near=0.1, far=8)
    scene = rz.Scene(cam, two_lights(), 0.1, [obj], (0.5, 0.5, 0.5))
    fast = rz.render(scene, 33, 27, outputs=ALL, samples=samples)
    ref = reference.render(scene, 33, 27, outputs=ALL, samples=samples)
    np.testing.assert_array_equal(fast.object_id, ref.object_id)
    np.testing.assert_array_equal(fast.coverage, ref.coverage)
    assert np.abs(fast.color.astype(int) - ref.color.astype(int)).max() <= 2
    one = rz.render(scene, 33, 27, outputs=ALL)
    for name in ("depth", "normal", "object_id", "face_id"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(one, name))


@pytest.mark.parametrize("samples", [4, 16])
def test_multisampled_bit_identical_across_runs_and_thread_counts(samples):
    scene = rz.default_scene()
    scene.objects.append(rz.Object(trimesh.creation.icosphere(5, 0.3), shading="phong"))
    first = rz.render(scene, 200, 150, outputs=ALL, samples=samples)
    assert rz.render(scene, 200, 150, outputs=ALL, samples=samples) == first
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = rz.render(scene, 200, 150, outputs=ALL, samples=samples)
    finally:
        numba.set_num_threads(before)
    assert single == first


def test_bad_sample_counts_are_refused_everywhere():
    scene = rz.default_scene()
    for bad in (3, 0, 32, "4", 4.0, True, None):
        for call, args in ((rz.render, (scene, 8, 8)), (reference.render, (scene, 8, 8)),
                           (rz.Renderer, (8, 8))):
            with pytest.raises(ValueError, match=r"samples: must be one of 1, 2, 4, 8, 16, "
                                                 r"got " + repr(bad).replace(".", r"\.")):
                call(*args, samples=bad)


def test_renderer_with_samples_equals_one_off_renders():
    scene = rz.default_scene()
    renderer = rz.Renderer(64, 48, samples=8)
    assert renderer.render(scene) == rz.render(scene, 64, 48, samples=8)
    assert renderer.render(scene) != rz.render(scene, 64, 48)


# ----------------------------------------------------------------------------- determinism

def test_bit_identical_across_runs_and_thread_counts():
    scene = rz.default_scene()
    obj = rz.Object(trimesh.creation.icosphere(5, 0.3), shading="phong")   # many tiny pieces
    scene.objects.append(obj)
    first = rz.render(scene, 200, 150)
    assert rz.render(scene, 200, 150) == first
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = rz.render(scene, 200, 150)
    finally:
        numba.set_num_threads(before)
    assert single == first


# ----------------------------------------------------------------------------- watertight

@pytest.mark.parametrize("seed", range(4))
def test_closed_convex_mesh_has_no_cracks(seed):
    # Every pixel centre strictly inside the convex silhouette must be covered.
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(4, 1.0)
    sphere.vertices *= rng.uniform(0.6, 1.4, 3)                       # an ellipsoid
    rot = trimesh.transformations.random_rotation_matrix(rng.random(3))
    obj = rz.Object(sphere, transform=rot, shading="unlit")
    cam = rz.Camera.look_at(rng.normal(size=3) * 2 + (0, 0, 4), (0, 0, 0), fov_y_deg=50)
    W, H = 200, 160
    frame = rz.render(rz.Scene(cam, objects=[obj]), W, H)
    clip = (np.c_[(sphere.vertices @ rot[:3, :3].T), np.ones(len(sphere.vertices))]
            @ cam.view_projection(W, H).T)
    win = np.c_[(clip[:, 0] / clip[:, 3] + 1) * W / 2, (1 - clip[:, 1] / clip[:, 3]) * H / 2]
    hull = win[_hull(win)]
    jj, ii = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    inside = np.ones((H, W), bool)
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        edge = b - a
        dist = (edge[0] * (ii - a[1]) - edge[1] * (jj - a[0])) / np.linalg.norm(edge)
        inside &= dist > 0.75           # at least 3/4 px inside every hull edge
    assert inside.sum() > 1000
    assert np.all(frame.object_id[inside] == 0)


def _hull(points):
    """Indices of the 2D convex hull, counter-clockwise in (x, y) (monotone chain)."""
    order = np.lexsort((points[:, 1], points[:, 0]))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for idx in order:
        while len(lower) >= 2 and cross(points[lower[-2]], points[lower[-1]], points[idx]) <= 0:
            lower.pop()
        lower.append(idx)
    for idx in order[::-1]:
        while len(upper) >= 2 and cross(points[upper[-2]], points[upper[-1]], points[idx]) <= 0:
            upper.pop()
        upper.append(idx)
    return np.array(lower[:-1] + upper[:-1])


# ----------------------------------------------------------------------------- robustness

def test_zero_triangles_render_the_background():
    scene = rz.Scene(rz.Camera.look_at((0, 0, 5)), background=(1.0, 0.5, 0.0),
                     objects=[rz.Object(rz.Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)))])
    for render in (rz.render, reference.render):
        frame = render(scene, 7, 5)
        assert np.all(frame.color == [255, 128, 0])
        assert np.all(frame.object_id == -1) and np.all(frame.depth == 0)
    frame = rz.render(rz.Scene(rz.Camera.look_at((0, 0, 5))), 7, 5)
    assert np.all(frame.face_id == -1)


def test_one_triangle_covering_the_whole_screen():
    scene = screen_scene([[(-50, -50), (300, -50), (-50, 300)]], 100, 100)
    frame = assert_matches_reference(scene, 100, 100)
    assert np.all(frame.object_id == 0)


def test_a_million_subpixel_triangles_tile_exactly():
    # 1000 x 500 quads of 0.5 x 0.5 px (10^6 triangles), offset by a quarter cell so no
    # pixel centre lies on an edge: each centre falls in a known cell and triangle.
    nx, ny, cell, off = 1000, 500, 0.5, 0.125
    xs = np.arange(nx + 1) * cell + off
    ys = np.arange(ny + 1) * cell + off
    gx, gy = np.meshgrid(xs, ys)
    W, H = 501, 251
    from conftest import screen_camera, window_to_world
    verts = window_to_world(np.c_[gx.ravel(), gy.ravel()], W, H)
    idx = np.arange((ny + 1) * (nx + 1)).reshape(ny + 1, nx + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.empty((2 * nx * ny, 3), np.int64)
    faces[0::2] = np.c_[a, b, c]                 # upper-right half of each cell
    faces[1::2] = np.c_[a, c, d]                 # lower-left half
    obj = rz.Object(rz.Mesh(verts, faces, normals=np.tile([0, 0, 1.0], (len(verts), 1))),
                    shading="unlit")
    frame = rz.render(rz.Scene(screen_camera(W, H), objects=[obj]), W, H,
                      outputs=("face_id",))
    jj, ii = np.meshgrid(np.arange(W), np.arange(H))
    cx, cy = jj + 0.5 - off, ii + 0.5 - off        # centre relative to the grid origin
    inside = (cx < nx * cell) & (cy < ny * cell)
    col, row = (cx // cell).astype(int), (cy // cell).astype(int)
    fx, fy = cx / cell - col, cy / cell - row
    want = 2 * (row * nx + col) + (fy > fx)      # below the diagonal a-c: second triangle
    np.testing.assert_array_equal(frame.face_id[inside], want[inside])
    assert np.all(frame.face_id[~inside] == -1)


def test_degenerate_triangles_draw_nothing():
    verts = [(0, 0, 0), (1, 1, 0), (2, 2, 0), (0, 0, 0)]
    obj = rz.Object(rz.Mesh(verts, [[0, 1, 2], [0, 3, 3], [1, 1, 1]],
                            normals=[(0, 0, 1)] * 4))
    frame = assert_matches_reference(rz.Scene(rz.Camera.look_at((0, 0, 5)), objects=[obj]), 32, 32)
    assert np.all(frame.object_id == -1)


def test_camera_inside_a_closed_mesh():
    obj = rz.Object(trimesh.creation.icosphere(3, 2.0), shading="phong", two_sided=True)
    cam = rz.Camera.look_at((0.2, 0.1, 0.3), (1, 0, -1), fov_y_deg=90, near=0.01)
    frame = assert_matches_reference(rz.Scene(cam, [rz.PointLight((0, 0, 0), 1.0)], 0.1, [obj]),
                                     48, 48)
    assert np.all(frame.object_id == 0)


def test_16384_square_with_a_small_mesh():
    obj = rz.Object(trimesh.creation.icosphere(2, 1.0), shading="flat")
    scene = rz.Scene(rz.Camera.look_at((0, 0, 4), fov_y_deg=40), [rz.PointLight((2, 2, 4))],
                     objects=[obj])
    frame = rz.render(scene, 16384, 16384, outputs=("object_id",))
    assert frame.depth is None and frame.normal is None
    assert frame.color.shape == (16384, 16384, 3)
    covered = frame.object_id == 0
    # the unit sphere at distance 4 with fov 40: apparent radius asin(1/4) -> in pixels
    r = np.tan(np.arcsin(0.25)) / np.tan(np.radians(20)) * 8192
    area = covered.sum()
    assert 0.97 * np.pi * r * r < area < np.pi * r * r
    del frame


def test_too_large_image_is_refused():
    with pytest.raises(ValueError, match="width: must be between 1 and 16384, got 16385"):
        rz.render(rz.default_scene(), 16385, 10)


def test_packed_scene_renders_many_views():
    """One packing and one workspace, several cameras: each view agrees with the reference
    renderer's for that camera (not with another fast render, which would share a bug)."""
    from rasterizer.pipeline import Workspace
    scene = rz.default_scene()
    packed, ws = pack_scene(scene), Workspace()
    seen = []
    for eye in [(0, 2, 5), (3, 1, 3), (-4, 3, 1)]:
        cam = rz.Camera.look_at(eye, (0, 0.5, 0), fov_y_deg=40)
        fast = render_packed(packed, cam, 64, 48, workspace=ws)
        ref = reference.render(rz.Scene(cam, scene.lights, scene.ambient, scene.objects,
                                        scene.background), 64, 48)
        np.testing.assert_array_equal(fast.object_id, ref.object_id)
        np.testing.assert_array_equal(fast.face_id, ref.face_id)
        assert np.abs(fast.color.astype(int) - ref.color.astype(int)).max() <= 2
        assert all(not np.array_equal(fast.face_id, other) for other in seen)
        seen.append(fast.face_id)


def test_workspace_scratch_views_follow_the_buffer_they_are_asked_of():
    # The same request gets the same view; another shape or dtype under the name, or a
    # larger size (the buffer regrown), a fresh view of the buffer as it now is.
    from rasterizer.pipeline import Workspace
    ws = Workspace()
    a = ws.get("x", (4, 3), np.float32)
    assert ws.get("x", (4, 3), np.float32) is a
    b = ws.get("x", (12,), np.float32)
    assert b.shape == (12,) and np.shares_memory(a, b)
    big = ws.get("x", (100, 3), np.float32)                  # regrown: new memory
    assert big.shape == (100, 3) and not np.shares_memory(a, big)
    small = ws.get("x", (4, 3), np.float32)
    assert small is not a and np.shares_memory(small, big)
    assert ws.get("x", (4, 3), np.float64).dtype == np.float64
    aligned = ws.get("y", (5,), np.int64, align=64)
    assert aligned.ctypes.data % 64 == 0 and ws.get("y", (5,), np.int64, align=64) is aligned


def test_a_workspace_reuses_only_the_memory_of_frames_nothing_refers_to():
    # A Frame the caller holds, or any view of one, keeps its memory; once every reference
    # is gone a later render of the same workspace writes into that memory again.
    from rasterizer.pipeline import Workspace
    scene = rz.default_scene()
    packed, ws = pack_scene(scene), Workspace()
    want = render_packed(packed, scene.camera, 64, 48)          # a workspace of its own
    names = ("color", "depth", "normal", "object_id", "face_id")
    first = render_packed(packed, scene.camera, 64, 48, workspace=ws)
    second = render_packed(packed, scene.camera, 64, 48, workspace=ws)
    assert not any(np.shares_memory(getattr(first, a), getattr(second, b))
                   for a in names for b in names)
    row = first.depth[10]                   # a view outlives its frame
    address = second.color.ctypes.data
    del first
    third = render_packed(packed, scene.camera, 64, 48, workspace=ws)
    assert not any(np.shares_memory(row, getattr(f, k)) for f in (second, third)
                   for k in names)
    np.testing.assert_array_equal(row, want.depth[10])
    assert second == want and third == want
    del second, row
    fourth = render_packed(packed, scene.camera, 64, 48, workspace=ws)
    assert fourth.color.ctypes.data == address      # the second frame's memory, again
    assert fourth == want and third == want
    assert not any(np.shares_memory(getattr(third, k), getattr(fourth, k)) for k in names)


def test_timing_the_passes_leaves_the_frame_unchanged():
    # With timings, stage 5 also runs stopping after the raster and the shade pass; the
    # frame is the one a plain render gives, and each pass gets its share.
    scene = rz.default_scene()
    packed = pack_scene(scene)
    timings = {}
    timed = render_packed(packed, scene.camera, 96, 64, timings=timings)
    assert timed == rz.render(scene, 96, 64)
    assert {"vertex", "clip", "setup", "binning", "tiles", "raster", "shade",
            "write-out"} <= set(timings)
    assert timings["raster"] > 0 and timings["tiles"] > 0
    assert timings["pieces"] > 0 and timings["tile_pieces"].sum() >= timings["pieces"]


def test_a_render_leaves_the_parallel_chunk_size_as_it_was():
    import numba
    scene = rz.Scene(rz.Camera.look_at((0, 1, 4)), [rz.PointLight((2, 3, 4))], objects=[
        rz.Object(rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]]), shading=shading)
        for shading in ("flat", "phong")])
    numba.set_parallel_chunksize(0)
    rz.render(scene, 32, 24)
    assert numba.get_parallel_chunksize() == 0
