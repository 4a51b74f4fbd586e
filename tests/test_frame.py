"""Frame: saving, notebook display, equality."""

import imageio.v3 as iio
import numpy as np
import pytest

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


def test_rgba_takes_the_background_out_of_partly_covered_pixels(tmp_path):
    # A half-covered pixel of a white surface over a (0.2, 0.4, 0.6) background: its
    # colour is the mix; rgba gives the surface colour with alpha 1/2, so compositing it
    # over the same background gives the colour back (within rounding).
    color = np.array([[[153, 178, 204], [51, 102, 153], [255, 255, 255]]], np.uint8)
    coverage = np.array([[0.5, 0.0, 1.0]], np.float32)
    frame = rz.Frame(color, coverage=coverage, background=(51, 102, 153))
    rgba = frame.rgba()
    np.testing.assert_array_equal(rgba[0, 0], [255, 254, 255, 128])
    np.testing.assert_array_equal(rgba[0, 1], [0, 0, 0, 0])
    np.testing.assert_array_equal(rgba[0, 2], [255, 255, 255, 255])
    a = rgba[..., 3:] / 255.0
    back = rgba[..., :3] * a + np.array([51, 102, 153]) * (1 - a)
    assert np.abs(back - color).max() <= 1.0
    frame.save(tmp_path / "a.png", alpha=True)
    np.testing.assert_array_equal(iio.imread(tmp_path / "a.png"), rgba)
    with pytest.raises(ValueError, match="cannot hold an alpha channel"):
        frame.save(tmp_path / "a.jpg", alpha=True)
    with pytest.raises(ValueError, match="coverage: not rendered"):
        rz.Frame(color).rgba()
    assert not (tmp_path / "a.jpg").exists()
