"""Frame: saving, notebook display, equality."""

import imageio.v3 as iio
import numpy as np

import rasterizer as rz


def small_frame():
    return rz.render(rz.default_scene(), 40, 30)


def test_save_png_round_trips_and_leaves_no_temporary_files(tmp_path):
    frame = small_frame()
    out = tmp_path / "out.png"
    frame.save(out)
    np.testing.assert_array_equal(iio.imread(out), frame.color)
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_save_jpeg_by_extension(tmp_path):
    small_frame().save(tmp_path / "out.jpg")
    assert (tmp_path / "out.jpg").read_bytes()[:2] == b"\xff\xd8"


def test_repr_png_is_a_png_of_the_colour_buffer():
    frame = small_frame()
    data = frame._repr_png_()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(iio.imread(data, extension=".png"), frame.color)


def test_buffers_and_dtypes():
    frame = small_frame()
    assert frame.shape == (30, 40)
    assert frame.color.dtype == np.uint8 and frame.color.shape == (30, 40, 3)
    assert frame.depth.dtype == np.float32 and frame.normal.dtype == np.float32
    assert frame.object_id.dtype == np.int32 and frame.face_id.dtype == np.int32
    empty = frame.object_id < 0
    assert np.all(frame.depth[empty] == 0) and np.all(frame.normal[empty] == 0)
    assert np.all(frame.face_id[empty] == -1)
    lens = np.linalg.norm(frame.normal[~empty], axis=1)
    np.testing.assert_allclose(lens, 1.0, atol=1e-5)


def test_outputs_subset_leaves_other_buffers_none():
    frame = rz.render(rz.default_scene(), 40, 30, outputs="depth")
    assert frame.depth is not None and frame.normal is None and frame.object_id is None
    np.testing.assert_array_equal(frame.color, small_frame().color)
