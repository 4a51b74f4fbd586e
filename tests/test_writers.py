"""Output files: naming, encodings of each buffer, atomic replacement."""

import contextlib
import errno
import os
import stat
import threading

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
    other = rz.Frame(255 - frame.color)
    write_gif([frame, other, frame], tmp_path / "a.gif", fps=10)
    frames = iio.imread(tmp_path / "a.gif")
    assert frames.shape[:3] == (3, 60, 80)
    for got, want in zip(frames, (frame, other, frame)):    # 256-colour palette per frame
        assert np.abs(got[..., :3].astype(int) - want.color).mean() < 8
    from PIL import Image
    with Image.open(tmp_path / "a.gif") as im:
        assert (im.n_frames, im.info["loop"], im.info["duration"]) == (3, 0, 100)


def test_gif_streams_frames_one_at_a_time(tmp_path):
    """A generator of 40 640x480 frames (36 MB as an array) is written holding about one
    frame: peak traced memory below 4 frames' worth (the old writer stacked them all)."""
    import tracemalloc

    def frames():
        for k in range(40):
            img = np.zeros((480, 640, 3), np.uint8)
            img[..., 0] = 6 * k
            img[100:200, 10 * k:10 * k + 100] = (255, 255, 0)    # a moving square
            yield img

    tracemalloc.start()
    try:
        write_gif(frames(), tmp_path / "a.gif", fps=25)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 * 480 * 640 * 3
    got = iio.imread(tmp_path / "a.gif")[..., :3]
    want = np.stack(list(frames()))
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)         # few colours: the palette is exact


def test_gif_refuses_mixed_sizes_and_leaves_no_file(tmp_path, frame):
    small = rz.Frame(frame.color[:30, :40])
    with pytest.raises(ValueError, match=r"a\.gif: frame 1 is 40x30, the first was 80x60"):
        write_gif([frame, small], tmp_path / "a.gif")
    assert not list(tmp_path.iterdir())


def test_failed_write_leaves_nothing_and_keeps_an_existing_file(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_file(target) as fh:
            fh.write(b"half of the new cont")
            raise RuntimeError("disk on fire")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.bin"]


# ----------------------------------------------------------------------------- real files

def test_a_symlink_is_written_through_and_kept(tmp_path, frame):
    target = tmp_path / "real.png"
    target.write_bytes(b"old")
    link = tmp_path / "link.png"
    link.symlink_to(target)
    frame.save(link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    np.testing.assert_array_equal(iio.imread(target), frame.color)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.png", "real.png"]


def test_a_hard_linked_file_is_updated_under_every_name(tmp_path, frame):
    first = tmp_path / "a.png"
    first.write_bytes(b"old")
    second = tmp_path / "b.png"
    os.link(first, second)
    frame.save(first)
    assert os.stat(first).st_nlink == 2 and os.path.samefile(first, second)
    np.testing.assert_array_equal(iio.imread(second), frame.color)


def test_a_fifo_is_written_into_not_replaced(tmp_path, frame):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    frame.save(fifo)
    reader.join(timeout=30)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    np.testing.assert_array_equal(iio.imread(got[0], extension=".png"), frame.color)


def test_new_files_get_the_umask_mode_and_existing_ones_keep_theirs(tmp_path, frame):
    old = os.umask(0o027)
    try:
        frame.save(tmp_path / "new.png")
        write_frame(frame, tmp_path / "n.png", ("color", "depth"))
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "new.png").st_mode) == 0o640
    assert stat.S_IMODE(os.stat(tmp_path / "n_depth.npy").st_mode) == 0o640
    kept = tmp_path / "kept.png"
    kept.write_bytes(b"old")
    os.chmod(kept, 0o664)
    frame.save(kept)
    assert stat.S_IMODE(os.stat(kept).st_mode) == 0o664


def test_bad_targets_are_named(tmp_path, frame):
    with pytest.raises(ValueError) as info:
        frame.save(tmp_path / "x.xyz")
    assert str(info.value) == (f"{tmp_path / 'x.xyz'}: cannot write an image with extension "
                               "'.xyz'; use .png, .jpg, .bmp, .tif, .webp")   # no "KeyError: None"
    (tmp_path / "dir").mkdir()
    with pytest.raises(IsADirectoryError, match="dir: names a folder, not a file"):
        frame.save(tmp_path / "dir")
    # A folder-like name that does not exist yet: the target is named, not a temporary file.
    with pytest.raises(IsADirectoryError) as info:
        frame.save(f"{tmp_path}/some/dir/")
    assert str(info.value) == f"[Errno 21] {tmp_path}/some/dir/: names a folder, not a file"
    assert not (tmp_path / "some").exists()
    blocker = tmp_path / "file.png"
    blocker.write_bytes(b"")
    with pytest.raises(OSError, match=r"file\.png/f\.png: cannot create its folder"):
        frame.save(blocker / "f.png")               # its "folder" is a regular file


def test_a_full_disk_names_the_file(tmp_path, frame):
    """/dev/full answers every write with ENOSPC, as a full disk does; it is a device, so
    it is written in place (and stays a device)."""
    with pytest.raises(OSError) as info:
        frame.save("/dev/full")
    assert info.value.errno == errno.ENOSPC
    assert str(info.value) == "[Errno 28] /dev/full: cannot write: No space left on device"
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    # Through a symlink in a real folder: the link's target is named, nothing is left over.
    (tmp_path / "link.png").symlink_to("/dev/full")
    with pytest.raises(OSError, match=r"/dev/full: cannot write: No space left"):
        write_frame(frame, tmp_path / "link.png", ("color", "depth"))
    assert [p.name for p in tmp_path.iterdir()] == ["link.png"]


def test_an_interrupt_inside_the_archive_leaves_no_file_and_no_late_error(tmp_path, frame,
                                                                          monkeypatch):
    """A signal landing where numpy has opened its ZipFile but not yet entered its
    try/finally: the interrupt propagates, no file is left, and the abandoned ZipFile does
    not raise later (its __del__ used to seek the closed temporary file)."""
    import gc
    import sys
    import zipfile
    opened = zipfile.ZipFile.__init__

    def interrupted(self, *args, **kwargs):
        opened(self, *args, **kwargs)
        raise KeyboardInterrupt
    monkeypatch.setattr(zipfile.ZipFile, "__init__", interrupted)
    late = []
    monkeypatch.setattr(sys, "unraisablehook", late.append)
    with pytest.raises(KeyboardInterrupt):
        write_frame(frame, tmp_path / "big.npz", ("color", "depth"))
    gc.collect()
    assert late == []
    assert list(tmp_path.iterdir()) == []


def test_a_signal_another_thread_receives_waits_for_the_temporary_file_step(tmp_path):
    """A process-directed signal can go to any thread (a Dask client's, OpenMP's); CPython
    then runs the handler in the main thread at once, whatever the main thread blocked.
    A handler that asks ``defer_interrupt`` (the CLI's) lets the step that creates or
    removes a temporary file finish, and the step raises when it ends."""
    import signal

    from rasterizer import writers

    def handler(signum, frame):
        if not writers.defer_interrupt():
            raise KeyboardInterrupt

    def sender(go, sent):
        """A thread started before the step (so SIGINT is not blocked in it) that
        receives the signal itself."""
        go.wait()
        signal.pthread_kill(threading.get_ident(), signal.SIGINT)
        sent.set()

    old = signal.signal(signal.SIGINT, handler)
    try:
        for deferred in (True, False):
            go, sent, steps = threading.Event(), threading.Event(), []
            thread = threading.Thread(target=sender, args=(go, sent))
            thread.start()
            with pytest.raises(KeyboardInterrupt):
                with writers._signals_deferred() if deferred else contextlib.nullcontext():
                    go.set()
                    sent.wait()
                    for _ in range(10000):      # the handler runs in here
                        steps.append(1)
                    steps.append("done")
            thread.join()
            # deferred: the step completed, then the interrupt; else it was cut short
            assert ("done" in steps) == deferred
        assert not writers.defer_interrupt()    # outside a step: the handler raises
    finally:
        signal.signal(signal.SIGINT, old)
