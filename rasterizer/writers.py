"""Writing frames to files, atomically: every file is written to a temporary name in its
target folder and renamed into place, so an interrupted run never leaves a truncated file.

File naming for ``write_frame(frame, "out/name.png", outputs)``:

    color      out/name.png  (or .jpg/.jpeg: the extension picks the format)
    depth      out/name_depth.png   16-bit, millimetres (world units x 1000), 0 = no surface
               out/name_depth.npy   float32, world units along the view axis
    normal     out/name_normal.png  8-bit RGB, (n + 1) / 2
               out/name_normal.npy  float32 unit vectors
    object_id  out/name_object_id.png  16-bit, id + 1 (0 = no surface)
               out/name_object_id.npy  int32, -1 = no surface
    face_id    out/name_face_id.png / .npy  likewise

``out/name.npz`` instead writes every requested buffer into one NumPy archive.
"""

import contextlib
import os
import signal
import tempfile
import threading

import numpy as np

__all__ = ["write_frame", "write_gif", "atomic_file", "atomic_write"]

_COLOR_EXTENSIONS = (".png", ".jpg", ".jpeg")


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM until the block ends (then they are delivered): the steps
    that create or remove a temporary file must not be cut in half by a handler that
    raises. Only the main thread runs Python signal handlers; elsewhere this is a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def atomic_file(path):
    """A binary file handle that becomes ``path`` only when the block completes: it is a
    temporary file in the same folder, renamed into place (or deleted on any exception,
    KeyboardInterrupt included, however many signals arrive). An uncatchable kill can
    leave a hidden ``.tmp-*`` file, never a truncated ``path``."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = None
    try:
        with _signals_deferred():       # a signal lands after ``tmp`` is known, or before
            fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1],
                                       dir=folder)
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            with _signals_deferred():
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
        raise


def atomic_write(path, data):
    """Write bytes to ``path`` atomically (see :func:`atomic_file`)."""
    with atomic_file(path) as fh:
        fh.write(data)


def _png(image):
    import imageio.v3 as iio
    return iio.imwrite("<bytes>", image, extension=".png")


def write_frame(frame, path, outputs=("color",)):
    """Write the requested buffers of a Frame (see the module docstring for names).

    Returns the list of paths written.
    """
    import imageio.v3 as iio
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    ext = ext.lower()
    if ext == ".npz":
        arrays = {name: getattr(frame, name) for name in outputs
                  if getattr(frame, name) is not None}
        arrays["color"] = frame.color
        with atomic_file(path) as fh:
            np.savez_compressed(fh, **arrays)
        return [path]
    if ext not in _COLOR_EXTENSIONS:
        raise ValueError(f"output: unsupported extension {ext!r} for {path!r}; use .png, "
                         ".jpg, .npz (or .gif for an animation)")
    atomic_write(path, iio.imwrite("<bytes>", frame.color, extension=ext))
    written = [path]
    for name in ("depth", "normal", "object_id", "face_id"):
        if name not in outputs:
            continue
        data = getattr(frame, name)
        if data is None:
            raise ValueError(f"outputs: {name} was not rendered")
        if name == "depth":
            image = np.clip(np.round(data.astype(np.float64) * 1000.0), 0, 65535).astype(np.uint16)
        elif name == "normal":
            covered = np.any(data != 0, axis=2, keepdims=True)
            image = np.where(covered, np.round((data + 1.0) * 127.5), 0).astype(np.uint8)
        else:
            image = np.clip(data.astype(np.int64) + 1, 0, 65535).astype(np.uint16)
        atomic_write(f"{stem}_{name}.png", _png(image))
        with atomic_file(f"{stem}_{name}.npy") as fh:
            np.save(fh, data)
        written += [f"{stem}_{name}.png", f"{stem}_{name}.npy"]
    return written


def write_gif(frames, path, fps=24.0):
    """Write colour images as an animated GIF (imageio's pillow plugin), atomically."""
    import imageio.v3 as iio
    data = iio.imwrite("<bytes>", np.stack([f.color for f in frames]), extension=".gif",
                       duration=1000.0 / fps, loop=0)
    atomic_write(path, data)
    return [os.fspath(path)]
