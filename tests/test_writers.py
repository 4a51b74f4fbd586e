"""Output files: naming, encodings of each buffer, atomic replacement."""

import imageio.v3 as iio
import numpy as np
import pytest

import rasterizer as rz
from rasterizer.writers import atomic_file, write_frame, write_gif

ALL = ("color", "depth", "normal", "object_id", "face_id")


@pytest.fixture(scope="module")
def frame():
    return rz.render(rz.default_scene(), 80, 60)


def test_every_buffer_as_png_and_npy(tmp_path, frame):
    written = write_frame(frame, tmp_path / "f.png", ALL)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["f.png"] + [f"f_{n}.{e}" for n in ALL[1:] for e in ("png", "npy")])
    assert len(written) == 9
    np.testing.assert_array_equal(iio.imread(tmp_path / "f.png"), frame.color)
    depth16 = iio.imread(tmp_path / "f_depth.png")
    assert depth16.dtype == np.uint16
    np.testing.assert_array_equal(depth16, np.round(frame.depth.astype(float) * 1000))
    np.testing.assert_array_equal(np.load(tmp_path / "f_depth.npy"), frame.depth)
    ids = iio.imread(tmp_path / "f_object_id.png")
    np.testing.assert_array_equal(ids.astype(int) - 1, frame.object_id)
    np.testing.assert_array_equal(np.load(tmp_path / "f_face_id.npy"), frame.face_id)
    normal8 = iio.imread(tmp_path / "f_normal.png")
    covered = frame.object_id >= 0
    np.testing.assert_allclose(normal8[covered] / 127.5 - 1, frame.normal[covered], atol=0.005)
    assert np.all(normal8[~covered] == 0)


def test_npz_holds_every_requested_buffer(tmp_path, frame):
    write_frame(frame, tmp_path / "f.npz", ("color", "depth", "face_id"))
    data = np.load(tmp_path / "f.npz")
    assert sorted(data.files) == ["color", "depth", "face_id"]
    np.testing.assert_array_equal(data["face_id"], frame.face_id)


def test_unsupported_extension(tmp_path, frame):
    with pytest.raises(ValueError, match=r"output: unsupported extension '.bmpx'"):
        write_frame(frame, tmp_path / "f.bmpx")
    assert not list(tmp_path.iterdir())


def test_gif(tmp_path, frame):
    # (Pillow merges identical consecutive frames, adding up their durations.)
    other = rz.Frame(255 - frame.color)
    write_gif([frame, other, frame], tmp_path / "a.gif", fps=10)
    frames = iio.imread(tmp_path / "a.gif")
    assert frames.shape[:3] == (3, 60, 80)
    assert np.abs(frames[1, ..., :3].astype(int) - other.color).mean() < 8   # 256-colour palette


def test_failed_write_leaves_nothing_and_keeps_an_existing_file(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_file(target) as fh:
            fh.write(b"half of the new cont")
            raise RuntimeError("disk on fire")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.bin"]
