"""Many views of the same content: a Renderer keeps the packed scene and scratch buffers
between calls (dataset generation, turntables, interactive viewers)."""

import threading

from rasterizer.limits import as_image_size, check_encoding, check_samples
from rasterizer.api import as_scene, default_lights
from rasterizer.camera import Camera
from rasterizer.frame import DEFAULT_OUTPUTS, check_outputs
from rasterizer.pack import pack_scene, refresh_packed
from rasterizer.pipeline import Workspace, render_packed
from rasterizer.scene import Scene

__all__ = ["Renderer"]


class Renderer:
    """Render views of one scene (or mesh) at a fixed size, reusing work between calls.

    ``renderer.render(x, camera=...)`` gives the same Frame as
    ``rasterizer.render(x, width, height, camera=..., outputs=..., samples=...)`` with
    the Renderer's outputs and samples per pixel. The content ``x`` is converted and
    packed once and kept while the same object is passed again; a Scene's transforms,
    materials and lights are re-read on every call (its meshes are assumed unchanged).
    Calls on one Renderer are serialised by a lock; use one Renderer per thread to render
    in parallel.
    """

    def __init__(self, width, height, outputs=DEFAULT_OUTPUTS, samples=1,
                 output_encoding="linear"):
        self.width, self.height = as_image_size(width, height)
        self.outputs = check_outputs(outputs)
        self.samples = check_samples(samples)
        self.output_encoding = check_encoding(output_encoding)
        self._lock = threading.Lock()
        self._workspace = Workspace()
        self._source = self._options = self._scene = self._packed = None

    def _prepare(self, x, options):
        if x is not self._source or options != self._options:
            self._scene = as_scene(x, self.width, self.height, **options)
            self._auto_lights = options.get("lights") is None and not (
                isinstance(x, Scene) and x.lights)
            self._packed = pack_scene(self._scene)
            self._source, self._options = x, options
        elif isinstance(x, Scene):
            self._scene = as_scene(x, self.width, self.height, **options)
            if not refresh_packed(self._packed, self._scene):
                self._packed = pack_scene(self._scene)
        return self._scene

    def render(self, x, camera=None, **options):
        """Render ``x`` (anything ``rasterizer.render`` takes) from ``camera``.

        ``options``: lights, shading, illumination, background, ambient, as for
        ``rasterizer.render``.
        """
        if camera is not None and not isinstance(camera, Camera):
            raise TypeError(f"camera: must be a Camera, got {type(camera).__name__}")
        with self._lock:
            scene = self._prepare(x, options)
            camera = camera or scene.camera
            if self._auto_lights:
                refreshed = Scene(camera, default_lights(camera), scene.ambient, scene.objects,
                                  scene.background)
                if not refresh_packed(self._packed, refreshed):
                    self._packed = pack_scene(refreshed)
            return render_packed(self._packed, camera, self.width, self.height, self.outputs,
                                 workspace=self._workspace, samples=self.samples,
                                 output_encoding=self.output_encoding)

    def orbit(self, x, n=36, degrees=360.0, axis=(0.0, 1.0, 0.0), camera=None, **options):
        """Yield ``n`` Frames with the camera turned ``k * degrees / n`` about ``axis``
        through the centre of the content (k = 0 .. n-1)."""
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"n: must be a positive integer, got {n!r}")
        with self._lock:
            scene = self._prepare(x, options)
        from rasterizer.scenefile import axis_rotation     # (not at import: ~900 lines)
        start = camera or scene.camera
        centre, _ = scene.bounding_sphere()
        up = start.pose[:3, 1]
        for k in range(n):
            rot = axis_rotation(axis, degrees * k / n)[:3, :3]
            eye = centre + rot @ (start.eye - centre)
            cam = Camera.look_at(eye, centre, rot @ up, start.fov_y_deg or 45.0, start.near,
                                 start.far)
            if start.intrinsics is not None:
                cam = Camera.from_intrinsics(*start.intrinsics, pose=cam.pose, near=start.near,
                                             far=start.far)
            elif start.is_orthographic:
                cam = Camera(cam.pose, near=start.near, far=start.far, height=start.height)
            yield self.render(x, camera=cam, **options)
