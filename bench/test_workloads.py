"""Workloads users have: many small views of one scene (dataset generation, turntables).

Ours: one ``Renderer`` orbiting the mesh (packed once, scratch reused, default light rig
following the camera). llvmpipe: one context, mesh uploaded once, a new view matrix per
frame, clear + draw + read back each frame.
"""

import pytest

import rasterizer as rz
from bench.scenes import load_mesh, mesh_scene
from rasterizer.scenefile import axis_rotation

N_VIEWS = 100
SIZE = 256


def _orbit_cameras(camera, centre, n):
    cams = []
    for k in range(n):
        rot = axis_rotation((0, 1, 0), 360.0 * k / n)[:3, :3]
        cams.append(rz.Camera.look_at(centre + rot @ (camera.eye - centre), centre,
                                      fov_y_deg=camera.fov_y_deg, near=camera.near,
                                      far=camera.far))
    return cams


@pytest.mark.parametrize("peer", ["ours", "llvmpipe"])
def test_100_views_of_the_teapot(timed, request, peer):
    mesh = load_mesh("teapot")
    if mesh is None:
        pytest.skip("../shared/meshes/teapot.obj not available")
    scene = mesh_scene(mesh, "phong", SIZE, SIZE)
    centre, _ = scene.bounding_sphere()
    cams = _orbit_cameras(scene.camera, centre, N_VIEWS)
    group = f"teapot phong {SIZE}x{SIZE}, {N_VIEWS} views"
    if peer == "ours":
        renderer = rz.Renderer(SIZE, SIZE, outputs=("color",))

        def run():
            for cam in cams:
                renderer.render(scene, camera=cam)
        timed(group, peer, run, rounds=5)
    else:
        gl = request.getfixturevalue("llvmpipe")(scene, SIZE, SIZE)

        def run():
            for cam in cams:
                gl.set_camera(cam)
                gl.render()
        try:
            timed(group, peer, run, rounds=5)
        finally:
            gl.release()
