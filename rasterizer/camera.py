"""Cameras: where the eye is and how the world projects onto the image.

Internally everything is OpenGL: the camera looks down its -Z axis with +X right and +Y up;
the view matrix is gluLookAt's and the projection gluPerspective's (vertical field of view,
aspect = width/height). OpenCV-convention calibrations (+Z forward, +Y down, world-to-camera
``R, t``, principal point with the centre of the top-left pixel at (0, 0)) convert with
:func:`opencv_to_opengl_pose` / :func:`opengl_to_opencv_pose` and
:meth:`Camera.from_intrinsics`.
"""

import math

import numpy as np

from shading._validate import MAX_COORDINATE, as_finite_array, as_matrix4, as_point, as_scalar, as_vec3

#: Validated camera ranges: inside them the projection and clipping arithmetic (float64)
#: stays exact enough that both renderers agree to 1/255 (tested at the limits):
#: the projection's scale factors (cot(fov/2), 2 fx / width, 2 / height) stay below ~1e12.
MAX_FAR = 1e30
MIN_FOV_DEG = 1e-6
MAX_FOCAL = 1e12
MIN_HEIGHT = 1e-6

__all__ = ["Camera", "opencv_to_opengl_pose", "opengl_to_opencv_pose"]

# OpenCV camera axes (x right, y down, z forward) -> OpenGL camera axes (x right, y up, z back).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def opencv_to_opengl_pose(R, t):
    """Convert an OpenCV world-to-camera rotation and translation to an OpenGL pose.

    Parameters
    ----------
    R : (3, 3) array_like
        World-to-camera rotation (OpenCV: x_cam = R @ x_world + t).
    t : (3,) array_like
        World-to-camera translation.

    Returns
    -------
    pose : (4, 4) float64
        Camera-to-world matrix of the same camera in the OpenGL convention (-Z forward, +Y up).
    """
    R = as_finite_array(R, "R", (3, 3))
    t = as_vec3(t, "t")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("R: must be a rotation matrix (orthonormal, det +1)")
    cv_cam_to_world = np.eye(4)
    cv_cam_to_world[:3, :3] = R.T
    cv_cam_to_world[:3, 3] = -R.T @ t
    return cv_cam_to_world @ _CV_TO_GL


def opengl_to_opencv_pose(pose):
    """Inverse of :func:`opencv_to_opengl_pose`: OpenGL camera-to-world -> OpenCV (R, t)."""
    pose = as_matrix4(pose, "pose")
    cv_cam_to_world = pose @ _CV_TO_GL
    R = cv_cam_to_world[:3, :3].T
    t = -R @ cv_cam_to_world[:3, 3]
    return R, t


def _cross(a, b):
    """np.cross of two 3-vectors, term by term as NumPy computes it (the same values),
    without its axis handling: 50 us -> 2 us, and a shadow-mapped light builds a camera
    per map."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _allclose(a, b, atol=1e-8, rtol=1e-5):
    """np.allclose for finite arrays (its formula), without np.isclose's overhead."""
    return bool(np.all(np.abs(a - b) <= atol + rtol * np.abs(b)))


class Camera:
    """A perspective camera (:meth:`look_at`, :meth:`from_intrinsics`) or an orthographic
    one (:meth:`orthographic`).

    Attributes
    ----------
    pose : (4, 4) float64
        Camera-to-world matrix (OpenGL axes).
    view : (4, 4) float64
        World-to-camera matrix, the inverse of ``pose``.
    near, far : float
        Clipping distances along the view axis, world units, ``0 < near < far``.
    height : float or None
        Orthographic cameras: the world extent spanned by the image vertically.
    """

    __slots__ = ("pose", "view", "near", "far", "fov_y_deg", "intrinsics", "height")

    def __init__(self, pose, near=0.01, far=1000.0, fov_y_deg=45.0, intrinsics=None,
                 height=None):
        self.pose = as_matrix4(pose, "Camera.pose")
        if not _allclose(self.pose[3], np.array([0.0, 0.0, 0.0, 1.0])):
            raise ValueError(f"Camera.pose: last row must be [0, 0, 0, 1], got {self.pose[3].tolist()}")
        rot = self.pose[:3, :3]
        if not _allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise ValueError("Camera.pose: the rotation part must be orthonormal (no scale or shear)")
        if np.abs(self.pose[:3, 3]).max() > MAX_COORDINATE:
            raise ValueError(f"Camera.eye: coordinates must be within +-{MAX_COORDINATE:g}, "
                             f"got {self.pose[:3, 3].tolist()}")
        self.view = np.linalg.inv(self.pose)
        self.near = as_scalar(near, "Camera.near", minimum=0.0, strict_minimum=True)
        self.far = as_scalar(far, "Camera.far", maximum=MAX_FAR)
        if self.far <= self.near:
            raise ValueError(f"Camera.far: must be > near ({self.near:g}), got {self.far:g}")
        if intrinsics is None:
            self.fov_y_deg = as_scalar(fov_y_deg, "Camera.fov_y_deg", minimum=MIN_FOV_DEG,
                                       maximum=179.0)
        else:
            self.fov_y_deg = None
            fx, fy = (as_scalar(v, f"Camera.{n}", maximum=MAX_FOCAL)
                      for v, n in zip(intrinsics[:2], ("fx", "fy")))
            cx, cy = (as_scalar(v, f"Camera.{n}", minimum=-MAX_COORDINATE,
                                maximum=MAX_COORDINATE)
                      for v, n in zip(intrinsics[2:], ("cx", "cy")))
            for name, v in (("fx", fx), ("fy", fy)):
                if v <= 0:
                    raise ValueError(f"Camera.{name}: must be > 0, got {v:g}")
            intrinsics = (fx, fy, cx, cy)
        self.intrinsics = intrinsics
        if height is not None:
            height = as_scalar(height, "Camera.height", minimum=MIN_HEIGHT,
                               maximum=2 * MAX_COORDINATE)
            self.fov_y_deg = None
        self.height = height

    @classmethod
    def orthographic(cls, eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), height=2.0,
                     near=0.01, far=1000.0):
        """An orthographic camera at ``eye`` looking at ``target``: parallel projection
        along the view axis, ``height`` world units spanned vertically (the width follows
        the image's aspect). Depth is still the distance along the view axis."""
        persp = cls.look_at(eye, target, up, near=near, far=far)
        return cls(persp.pose, near=near, far=far, height=height)

    @property
    def is_orthographic(self):
        return self.height is not None

    @property
    def view_point(self):
        """(4,) float64 homogeneous point the view vectors aim at: (eye, 1), or for an
        orthographic camera the direction toward it at infinity, (backward axis, 0).
        The unit view vector at p is ``normalize(view_point[:3] - p * view_point[3])``."""
        point = np.empty(4)
        if self.height is None:
            point[:3], point[3] = self.eye, 1.0
        else:
            point[:3], point[3] = self.pose[:3, 2], 0.0
        return point

    def depth_map(self):
        """(a, b): depth along the view axis = a * z/w + b for an orthographic camera;
        None for a perspective one (depth is clip w)."""
        if self.height is None:
            return None
        n, f = self.near, self.far
        return (f - n) * 0.5, (f + n) * 0.5

    @classmethod
    def look_at(cls, eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y_deg=45.0,
                near=0.01, far=1000.0):
        """A camera at ``eye`` looking at ``target`` (gluLookAt), vertical fov in degrees."""
        eye = as_point(eye, "Camera.eye")
        target = as_point(target, "Camera.target")
        up = as_vec3(up, "Camera.up")
        forward = target - eye
        dist = np.linalg.norm(forward)
        if dist == 0.0:
            raise ValueError(f"Camera.target: must differ from eye, both are {eye.tolist()}")
        forward = forward / dist
        side = _cross(forward, up)
        if np.linalg.norm(side) < 1e-9 * max(1.0, np.linalg.norm(up)):
            raise ValueError(f"Camera.up: must not be parallel to the view direction, "
                             f"got up={up.tolist()}")
        side /= np.linalg.norm(side)
        true_up = _cross(side, forward)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = side, true_up, -forward, eye
        return cls(pose, near=near, far=far, fov_y_deg=fov_y_deg)

    @classmethod
    def from_intrinsics(cls, fx, fy, cx, cy, pose=None, near=0.01, far=1000.0):
        """A camera from pinhole intrinsics in pixels (OpenCV convention).

        ``cx, cy`` are measured from the centre of the top-left pixel, so a centred principal
        point of a W x H image is ``((W - 1)/2, (H - 1)/2)``; ``cy`` counts down from the top
        row. ``pose`` is the 4x4 camera-to-world matrix in the OpenGL convention (use
        :func:`opencv_to_opengl_pose` for an OpenCV ``R, t``); identity by default.
        """
        pose = np.eye(4) if pose is None else pose
        return cls(pose, near=near, far=far, intrinsics=(fx, fy, cx, cy))

    @classmethod
    def fit(cls, points, width, height, direction=(1.0, 0.7, 1.3), up=(0.0, 1.0, 0.0),
            fov_y_deg=40.0, margin=1.1):
        """A camera looking along ``-direction`` at the centre of the points' bounding box,
        as close as it can be with every point inside the ``width`` x ``height`` image
        (``margin`` 1.1: 10% to spare), and near/far planes around the points.

        Parameters
        ----------
        points : (N, 3) array_like
            World-space points to frame (for example every vertex of a scene).
        """
        pts = as_finite_array(points, "Camera.points", (-1, 3))
        if len(pts) == 0:
            pts = np.zeros((1, 3))
        d = as_vec3(direction, "Camera.direction")
        if np.linalg.norm(d) == 0:
            raise ValueError("Camera.direction: must be non-zero")
        d = d / np.linalg.norm(d)
        up = as_vec3(up, "Camera.up")
        if np.linalg.norm(_cross(d, up)) < 1e-6 * max(np.linalg.norm(up), 1e-300):
            up = np.array([0.0, 0.0, -1.0]) if abs(d[1]) > 0.5 else np.array([0.0, 1.0, 0.0])
        centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
        side = _cross(-d, up)
        side /= np.linalg.norm(side)
        true_up = _cross(side, -d)
        rel = pts - centre
        x, y, z = rel @ side, rel @ true_up, rel @ d          # z > 0: toward the camera
        ty = math.tan(math.radians(fov_y_deg) / 2)
        tx = ty * width / height
        size = max(float(np.abs(rel).max()), 1e-9)
        dist = float(max(np.max(z + margin * np.abs(x) / tx), np.max(z + margin * np.abs(y) / ty),
                         z.max() + size * 0.05))
        nearest, farthest = dist - float(z.max()), dist - float(z.min())
        return cls.look_at(centre + d * dist, centre, true_up, fov_y_deg,
                           near=max(nearest * 0.5, farthest * 1e-4), far=farthest * 1.5 + size)

    @property
    def eye(self):
        """(3,) float64 world-space position of the camera."""
        return self.pose[:3, 3].copy()

    def projection(self, width, height):
        """(4, 4) float64 OpenGL projection matrix for a ``width`` x ``height`` image."""
        n, f = self.near, self.far
        P = np.zeros((4, 4))
        if self.height is not None:         # glOrtho
            P[0, 0] = 2.0 / (self.height * width / height)
            P[1, 1] = 2.0 / self.height
            P[2, 2] = -2.0 / (f - n)
            P[2, 3] = -(f + n) / (f - n)
            P[3, 3] = 1.0
            return P
        if self.intrinsics is None:
            t = 1.0 / math.tan(math.radians(self.fov_y_deg) / 2.0)
            P[0, 0] = t * height / width
            P[1, 1] = t
        else:
            fx, fy, cx, cy = self.intrinsics
            # Window x = fx*X/Z + cx + 0.5 (pixel centres at +0.5), likewise y from the top.
            P[0, 0] = 2.0 * fx / width
            P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / width
            P[1, 1] = 2.0 * fy / height
            P[1, 2] = 2.0 * (cy + 0.5) / height - 1.0
        P[2, 2] = (f + n) / (n - f)
        P[2, 3] = 2.0 * f * n / (n - f)
        P[3, 2] = -1.0
        return P

    def view_projection(self, width, height):
        """(4, 4) float64 ``projection @ view``: world to clip space."""
        return self.projection(width, height) @ self.view

    def __repr__(self):
        kind = (f"height={self.height:g} (orthographic)" if self.height is not None
                else f"fov_y_deg={self.fov_y_deg:g}" if self.intrinsics is None
                else "fx={:g}, fy={:g}, cx={:g}, cy={:g}".format(*self.intrinsics))
        return f"Camera(eye={self.eye.tolist()}, {kind}, near={self.near:g}, far={self.far:g})"
