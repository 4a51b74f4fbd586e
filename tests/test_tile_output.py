"""Write-out pass: the streaming row copies and fills (whole 64-byte lines with
non-temporal stores, the partial lines at the ends with plain ones), at every alignment
and length, and a frame whose width puts every tile row off the line grid."""
import numba
import numpy as np
import pytest

import trimesh

import rasterizer as rz
from rasterizer import reference
from rasterizer.pipeline import pack_scene, render_packed
from rasterizer.tile_output import _copy_row, _fill_row, stream_fence


@numba.njit
def _copy(dst, d0, src, s0, n):
    _copy_row(dst, d0, src, s0, n)
    stream_fence()


@numba.njit
def _fill(dst, d0, value, n):
    _fill_row(dst, d0, value, n)
    stream_fence()


def _aligned(n, dtype):
    """A zeroed (n,) array whose first element starts a 64-byte line."""
    raw = np.zeros(n * np.dtype(dtype).itemsize + 64, np.uint8)
    skip = -raw.ctypes.data % 64
    return raw[skip:skip + n * np.dtype(dtype).itemsize].view(dtype)


@pytest.mark.parametrize("dtype", [np.uint8, np.int32, np.float32])
def test_copy_row_writes_exactly_the_span_at_every_offset_and_length(dtype):
    size = 400
    src = (np.arange(size) % 251 + 1).astype(dtype)
    for d0 in range(0, 70, 3):
        for s0 in (0, 1, 5):
            for n in (0, 1, 15, 16, 17, 63, 64, 65, 130, 192):
                dst = _aligned(size + 80, dtype)
                _copy(dst, d0, src, s0, n)
                want = np.zeros(size + 80, dtype)
                want[d0:d0 + n] = src[s0:s0 + n]
                np.testing.assert_array_equal(dst, want, err_msg=f"d0={d0} s0={s0} n={n}")


@pytest.mark.parametrize("dtype,value", [(np.float32, 0.5), (np.int32, -1)])
def test_fill_row_writes_exactly_the_span(dtype, value):
    for d0 in range(0, 40):
        for n in (0, 1, 16, 17, 48, 100):
            dst = _aligned(200, dtype)
            _fill(dst, d0, dtype(value), n)
            want = np.zeros(200, dtype)
            want[d0:d0 + n] = value
            np.testing.assert_array_equal(dst, want, err_msg=f"d0={d0} n={n}")


@pytest.mark.parametrize("width", [67, 130, 193])
def test_widths_off_the_line_grid_match_the_reference(width):
    """A width that is no multiple of 16 pixels starts every image row (and so every
    tile row) at a different offset within a cache line: each output still equals the
    reference renderer's (ids exactly, colour within 1/255, depth to float32 rounding)."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    obj = rz.Object(rz.Mesh(sphere.vertices, sphere.faces), rz.Material(), shading="phong")
    camera = rz.Camera.look_at((0.3, 0.4, 2.6), (0, 0, 0), fov_y_deg=50.0)
    scene = rz.Scene(camera, [rz.PointLight((4, 5, 6), (1.0, 0.8, 0.6))], 0.1, [obj],
                     (0.2, 0.3, 0.4))
    height = 71
    outputs = ("color", "depth", "normal", "object_id", "face_id")
    ours = render_packed(pack_scene(scene), scene.camera, width, height, outputs)
    ref = reference.render(scene, width, height, outputs=outputs)
    assert np.count_nonzero(ref.object_id >= 0) > width * height // 5
    np.testing.assert_array_equal(ours.object_id, ref.object_id)
    np.testing.assert_array_equal(ours.face_id, ref.face_id)
    assert np.abs(ours.color.astype(int) - ref.color.astype(int)).max() <= 1
    np.testing.assert_allclose(ours.depth, ref.depth, rtol=1e-5, atol=0)
    np.testing.assert_allclose(ours.normal, ref.normal, atol=1e-4)
