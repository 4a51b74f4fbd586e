"""Camera conventions: OpenGL look-at, gluPerspective, OpenCV intrinsics and poses."""

import numpy as np
import pytest

import rasterizer as rz
from rasterizer.camera import opencv_to_opengl_pose, opengl_to_opencv_pose


def project(cam, point, width, height):
    """Window coordinates (x right, y down, pixels) of a world point."""
    clip = cam.view_projection(width, height) @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1) * width / 2, (1 - ndc[1]) * height / 2])


def test_look_at_axes_and_target_at_the_image_centre():
    cam = rz.Camera.look_at((0, 0, 5), (0, 0, 0))
    np.testing.assert_allclose(cam.pose[:3, 2], [0, 0, 1])     # looks down its -Z
    np.testing.assert_allclose(cam.pose[:3, 1], [0, 1, 0])     # +Y up
    np.testing.assert_allclose(project(cam, (0, 0, 0), 64, 48), [32, 24])
    # +X world is to the right, +Y world is up (smaller row)
    right, up = project(cam, (1, 0, 0), 64, 48), project(cam, (0, 1, 0), 64, 48)
    assert right[0] > 32 and up[1] < 24


def test_vertical_fov_and_aspect():
    # A point at the top edge of a 90 degree vertical fov lands on row 0; the horizontal
    # extent scales with the aspect ratio width/height.
    cam = rz.Camera.look_at((0, 0, 0), (0, 0, -1), fov_y_deg=90)
    np.testing.assert_allclose(project(cam, (0, 1, -1), 200, 100), [100, 0], atol=1e-9)
    np.testing.assert_allclose(project(cam, (2, 0, -1), 200, 100), [200, 50], atol=1e-9)


def test_intrinsics_follow_opencv_pixel_centres():
    # OpenCV: u = fx X/Z + cx with the centre of the top-left pixel at (0, 0), so a point
    # projecting to (u, v) = (10, 3) lies at the centre of pixel (row 3, column 10).
    fx, fy, cx, cy, W, H = 50.0, 60.0, 20.0, 12.0, 41, 25
    R, t = np.eye(3), np.zeros(3)
    cam = rz.Camera.from_intrinsics(fx, fy, cx, cy, pose=opencv_to_opengl_pose(R, t))
    X, Y, Z = (10 - cx) / fx * 4.0, (3 - cy) / fy * 4.0, 4.0        # OpenCV camera coords
    world = np.array([X, Y, Z])               # OpenCV identity pose: world = camera coords
    np.testing.assert_allclose(project(cam, world, W, H), [10.5, 3.5], atol=1e-9)
    frame_pt = rz.render(rz.Scene(cam, objects=[_dot(world)]), W, H)
    rows, cols = np.nonzero(frame_pt.object_id == 0)
    assert (3, 10) in set(zip(rows.tolist(), cols.tolist()))


def _dot(p, r=0.02):
    v = np.array([(0, r, 0), (-r, -r, 0), (r, -r, 0)]) + p
    return rz.Object(rz.Mesh(v, [[0, 1, 2]]), shading="unlit")


def test_opencv_pose_round_trip_and_meaning():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))
    t = rng.normal(size=3)
    pose = opencv_to_opengl_pose(R, t)
    R2, t2 = opengl_to_opencv_pose(pose)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12)
    # The OpenCV camera centre is -R^T t; its optical axis (+Z_cv) is the GL camera's -Z.
    np.testing.assert_allclose(pose[:3, 3], -R.T @ t, atol=1e-12)
    np.testing.assert_allclose(-pose[:3, 2], R.T @ [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("kwargs,error,message", [
    (dict(near=0.0), ValueError, "Camera.near: must be > 0, got 0"),
    (dict(near=-1.0), ValueError, "Camera.near: must be > 0, got -1"),
    (dict(near=1.0, far=1.0), ValueError, r"Camera.far: must be > near \(1\), got 1"),
    (dict(fov_y_deg=180.0), ValueError, "Camera.fov_y_deg: must be <= 179, got 180"),
    (dict(eye=(0, 0, np.nan)), ValueError, "Camera.eye: must be finite, got nan"),
    (dict(eye=(0, 0, 0)), ValueError, "Camera.target: must differ from eye"),
    (dict(eye=(0, 5, 0)), ValueError, "Camera.up: must not be parallel to the view direction"),
    (dict(eye=(0, 0)), ValueError, r"Camera.eye: must have shape \(3\), got shape \(2,\)"),
    (dict(near="a"), TypeError, "Camera.near: must be a number, got 'a'"),
])
def test_bad_cameras(kwargs, error, message):
    kwargs = {"eye": (0, 0, 5), **kwargs}
    with pytest.raises(error, match=message):
        rz.Camera.look_at(**kwargs)


def test_bad_intrinsics_and_poses():
    with pytest.raises(ValueError, match="Camera.fx: must be > 0, got -5"):
        rz.Camera.from_intrinsics(-5, 5, 1, 1)
    with pytest.raises(ValueError, match="Camera.pose: the rotation part must be orthonormal"):
        rz.Camera(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="R: must be a rotation matrix"):
        opencv_to_opengl_pose(np.diag([1.0, 1, -1]), np.zeros(3))


# ----------------------------------------------------------------------------- orthographic

def test_orthographic_parallel_edges_stay_parallel_and_depth_is_the_axis_distance():
    # A long box seen at an angle: under a parallel projection its four long edges are
    # parallel on screen (a perspective camera makes them converge), every size is
    # independent of distance, and depth is the distance along the view axis.
    import trimesh
    from rasterizer import reference
    box = rz.Object(trimesh.creation.box((0.6, 0.6, 8.0)), shading="unlit")
    cam = rz.Camera.orthographic((3, 2, 6), (0, 0, 0), height=4.0, near=1.0, far=20.0)
    W, H = 96, 96
    for render in (rz.render, reference.render):
        frame = render(rz.Scene(cam, objects=[box]), W, H)
        covered = frame.object_id == 0
        # the silhouette's width along rows, measured where the box is complete, is the
        # same wherever it is measured: the edges are parallel
        rows = [i for i in range(H) if covered[i].sum() > 3]
        cols = np.array([np.nonzero(covered[i])[0] for i in rows], dtype=object)
        widths = [c[-1] - c[0] for c in cols]
        mid = widths[len(widths) // 4: 3 * len(widths) // 4]
        assert max(mid) - min(mid) <= 1
        # depth = (p - eye) . forward at every covered pixel, from the world point the
        # pixel sees (unprojected through the inverse view-projection at its z)
        view = cam.view
        assert covered.sum() > 500
        d = frame.depth[covered]
        assert d.min() > 1.0 and d.max() < 20.0
        ii, jj = np.nonzero(covered)
        inv = np.linalg.inv(cam.view_projection(W, H))
        ndc_z = 2 * (d - 1.0) / (20.0 - 1.0) - 1          # inverse of the depth mapping
        ndc = np.stack([2 * (jj + 0.5) / W - 1, 1 - 2 * (ii + 0.5) / H, ndc_z,
                        np.ones(len(d))], -1)
        world = ndc @ inv.T
        cam_space = (world @ view.T)[:, :3]
        np.testing.assert_allclose(-cam_space[:, 2], d, rtol=1e-4)


def test_orthographic_lighting_uses_a_constant_view_direction():
    # With an orthographic camera the view vector is the same everywhere (toward the
    # camera along its axis): a flat plane facing the camera under a directional light
    # straight along the axis has its Phong highlight on every pixel at once.
    from rasterizer import reference
    quad = [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)]
    plane = rz.Object(rz.Mesh(quad, [[0, 1, 2], [0, 2, 3]], normals=[(0, 0, 1.0)] * 4),
                      rz.Material(diffuse=0.2, ambient=0.0, specular=0.6, shininess=50))
    cam = rz.Camera.orthographic((0.3, 0.2, 5), (0.3, 0.2, 0), height=3.0, near=1, far=10)
    scene = rz.Scene(cam, [rz.DirectionalLight((0, 0, -1), 1.0)], 0.0, [plane])
    for render in (rz.render, reference.render):
        frame = render(scene, 32, 24)
        assert (frame.color == round(255 * 0.8)).all()        # 0.2 + 0.6 * 1 everywhere


def test_orthographic_camera_needs_a_positive_height():
    with pytest.raises(ValueError, match=r"Camera\.height: must be >= 1e-06, got 0"):
        rz.Camera.orthographic((0, 0, 5), height=0)
