"""Writing frames to files, atomically: every file is written to a temporary name in its
target folder and renamed into place, so an interrupted run never leaves a truncated file
(symlinks are written through, special files and hard-linked files in place: see
:func:`atomic_file`).

File naming for ``write_frame(frame, "out/name.png", outputs)``:

    color      out/name.png  (or .jpg/.jpeg: the extension picks the format)
    depth      out/name_depth.png   16-bit, millimetres (world units x 1000), 0 = no surface
               out/name_depth.npy   float32, world units along the view axis
    normal     out/name_normal.png  8-bit RGB, (n + 1) / 2
               out/name_normal.npy  float32 unit vectors
    object_id  out/name_object_id.png  16-bit, id + 1 (0 = no surface)
               out/name_object_id.npy  int32, -1 = no surface
    face_id    out/name_face_id.png / .npy  likewise
    coverage   out/name_coverage.png  8-bit, round(255 * fraction of samples covered)
               out/name_coverage.npy  float32

``alpha=True`` writes the colour image as RGBA (``Frame.rgba``: alpha = coverage).

``out/name.npz`` instead writes every requested buffer into one NumPy archive.
"""

import contextlib
import errno
import os
import signal
import stat
import struct
import sys
import tempfile
import threading
import traceback

import numpy as np

from rasterizer.frame import ALPHA_EXTENSIONS

__all__ = ["write_frame", "encode_frame", "write_gif", "frame_paths", "atomic_file", "atomic_write",
           "defer_interrupt"]

_COLOR_EXTENSIONS = (".png", ".jpg", ".jpeg")


class _Deferral:
    """The main thread's sections that a signal handler must not cut (``_signals_deferred``):
    how many are open, and whether a handler asked to interrupt meanwhile."""
    depth = 0
    pending = False


def defer_interrupt():
    """For a signal handler that raises (the CLI's): True if the main thread is inside a
    section that creates or removes a temporary file; the handler then returns, and the
    section raises KeyboardInterrupt when it ends."""
    if _Deferral.depth:
        _Deferral.pending = True
        return True
    return False


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM until the block ends: the steps that create or remove a
    temporary file must not be cut in half by a handler that raises. Blocking them in this
    thread is not enough in a process with other threads (a Dask client's, OpenMP's): the
    kernel hands the signal to one of those, and CPython runs the Python handler in the
    main thread at once; so a handler asks ``defer_interrupt`` first (a temporary file was
    left behind by a Ctrl-C that landed between its creation and its name being kept).
    Only the main thread runs Python signal handlers; elsewhere this is a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    _Deferral.depth += 1
    try:
        yield
    finally:
        _Deferral.depth -= 1
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if not _Deferral.depth and _Deferral.pending:
            _Deferral.pending = False
            raise KeyboardInterrupt


_UMASK_LOCK = threading.Lock()


def _umask():
    """The process's umask (read without changing it where Linux allows)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    with _UMASK_LOCK:                   # elsewhere: set and restore it, under a lock
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_file(path):
    """A binary file handle whose content becomes ``path`` when the block completes.

    A regular file (new, or existing with one name) is written to a temporary file in the
    same folder and renamed into place, so it is never seen half-written: on any exception,
    KeyboardInterrupt included, however many signals arrive, the temporary file is deleted
    (an uncatchable kill can leave a hidden ``.tmp-*`` file, never a truncated ``path``).
    The result has the mode ``open(path, "w")`` would give: an existing file keeps its
    mode, a new one gets 0666 less the umask. A symlink is written through to its target
    (the link stays). What a rename would destroy is written in place instead: a device,
    FIFO or socket, and a file with several hard links (every name sees the new content;
    this one case cannot be atomic).
    """
    path = os.fspath(path)
    if path.endswith(("/", os.sep)) or os.path.isdir(path):
        raise IsADirectoryError(errno.EISDIR, f"{path}: names a folder, not a file")
    path = os.path.realpath(path) if os.path.islink(path) else path
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):     # new (or its folder cannot exist)
        st = None
    if st is not None and (not stat.S_ISREG(st.st_mode) or st.st_nlink > 1):
        try:
            with open(path, "wb") as fh:
                yield fh
        except OSError as exc:
            raise _named(exc, path) from None
        return
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise type(exc)(exc.errno, f"{path}: cannot create its folder: {exc.strerror}") from None
    mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask()
    tmp = None
    try:
        with _signals_deferred():       # a signal lands after ``tmp`` is known, or before
            try:
                fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1],
                                           dir=folder)
            except OSError as exc:
                raise type(exc)(exc.errno, f"{path}: cannot write: {exc.strerror}") from None
        with os.fdopen(fd, "wb") as fh:
            yield fh
            os.fchmod(fh.fileno(), mode)
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            with _signals_deferred():
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno is not None and path not in str(exc):
            raise _named(exc, path) from None       # a full disk: name the target
        raise


def _named(exc, path):
    """The same OSError, its message naming the file the user asked for (not a
    temporary name, or none: a full disk's ENOSPC names nothing)."""
    if path in str(exc):
        return exc
    return type(exc)(exc.errno, f"{path}: cannot write: {exc.strerror}")


def atomic_write(path, data):
    """Write bytes to ``path`` atomically (see :func:`atomic_file`)."""
    with atomic_file(path) as fh:
        fh.write(data)


def _png(image):
    import imageio.v3 as iio
    return iio.imwrite("<bytes>", image, extension=".png")


#: Buffers written beside the colour image, each as ``stem_name.png`` and ``stem_name.npy``.
_EXTRA_BUFFERS = ("depth", "normal", "object_id", "face_id", "coverage")


def _buffer_files(stem, name):
    return f"{stem}_{name}.png", f"{stem}_{name}.npy"


def frame_paths(path, outputs=("color",)):
    """The files :func:`write_frame` writes for ``path`` and ``outputs``, in order."""
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    if ext.lower() in (".npz", ".gif"):
        return [path]
    return [path] + [f for name in _EXTRA_BUFFERS if name in outputs
                     for f in _buffer_files(stem, name)]


def _frame_payloads(frame, path, outputs, alpha):
    """(path, payload) for every file of :func:`write_frame`, in ``frame_paths`` order: a
    payload is encoded bytes (PNG/JPEG), an array (for ``np.save``) or a dict of arrays
    (for ``np.savez_compressed``), so large buffers can be streamed to their file."""
    import imageio.v3 as iio
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    ext = ext.lower()
    if ext == ".npz":
        arrays = {name: getattr(frame, name) for name in outputs
                  if getattr(frame, name) is not None}
        arrays["color"] = frame.rgba() if alpha else frame.color
        return [(path, arrays)]
    if ext not in _COLOR_EXTENSIONS:
        raise ValueError(f"output: unsupported extension {ext!r} for {path!r}; use .png, "
                         ".jpg, .npz (or .gif for an animation)")
    if alpha and ext not in ALPHA_EXTENSIONS:
        raise ValueError(f"output: {path!r} cannot hold an alpha channel; use "
                         f"{', '.join(ALPHA_EXTENSIONS)}")
    files = [(path, iio.imwrite("<bytes>", frame.rgba() if alpha else frame.color,
                                extension=ext))]
    for name in _EXTRA_BUFFERS:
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
        elif name == "coverage":
            image = np.floor(data.astype(np.float64) * 255.0 + 0.5).astype(np.uint8)
        else:
            image = np.clip(data.astype(np.int64) + 1, 0, 65535).astype(np.uint16)
        png, npy = _buffer_files(stem, name)
        files += [(png, _png(image)), (npy, data)]
    return files


def _write_payload(fh, payload):
    if isinstance(payload, bytes):
        fh.write(payload)
    elif isinstance(payload, dict):
        try:
            np.savez_compressed(fh, **payload)
        except BaseException as exc:
            _drop_frames(exc)
            raise
    else:
        np.save(fh, payload)


def _drop_frames(exc):
    """Free what the frames of an interrupted write hold, now, while the file is open.

    A signal can land inside ``np.savez_compressed`` where no ``finally`` closes its
    ZipFile (while it is being opened, say). The exception's frames keep it alive until the
    interrupt is handled; by then the temporary file is closed, and the ZipFile's
    ``__del__`` printed a traceback ("seek of closed file") under the clean exit 130.
    Freed here it closes into the still-open temporary file, which is deleted anyway;
    anything its ``__del__`` raises is about that discarded file. The frames of every
    exception in the chain are cleared: zipfile can replace the interrupt by its own
    error (closing a half-written member), whose context then holds the interrupted
    frames (seen once in a burst of signals)."""
    import gc
    hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: None
    try:
        chain, seen = [exc], set()
        while chain:
            e = chain.pop()
            if e is not None and id(e) not in seen:
                seen.add(id(e))
                traceback.clear_frames(e.__traceback__)
                chain += [e.__context__, e.__cause__]
        gc.collect()
    finally:
        sys.unraisablehook = hook


def encode_frame(frame, path, outputs=("color",), alpha=False):
    """The files :func:`write_frame` writes, encoded in memory: a list of (path, bytes) in
    ``frame_paths(path, outputs)`` order (what a remote worker sends back)."""
    import io
    files = []
    for target, payload in _frame_payloads(frame, path, outputs, alpha):
        buf = io.BytesIO()
        _write_payload(buf, payload)
        files.append((target, buf.getvalue()))
    return files


def write_frame(frame, path, outputs=("color",), alpha=False):
    """Write the requested buffers of a Frame (see the module docstring for names);
    ``alpha`` writes the colour as RGBA (needs the frame's coverage).

    Returns the list of paths written (``frame_paths(path, outputs)``).
    """
    written = []
    for target, payload in _frame_payloads(frame, path, outputs, alpha):
        with atomic_file(target) as fh:         # arrays streamed, not copied to bytes
            _write_payload(fh, payload)
        written.append(target)
    return written


def write_gif(frames, path, fps=24.0):
    """Write colour images (Frames or (H, W, 3) uint8 arrays, any iterable: a generator is
    consumed one frame at a time) as a looping animated GIF, atomically.

    Streamed: only the frame being encoded is in memory. imageio's and Pillow's animated
    writers keep every frame until the file is closed (1,000 frames at 1080p: gigabytes),
    so each frame is encoded by Pillow as a one-frame GIF (adaptive 256-colour palette, LZW)
    and its image block is appended with its palette as a local colour table; the
    container around the blocks is GIF89a's (https://www.w3.org/Graphics/GIF/spec-gif89a.txt,
    sections 18-26).
    """
    path = os.fspath(path)
    delay = max(1, round(100.0 / fps))                  # hundredths of a second
    count = 0
    with atomic_file(path) as fh:
        for frame in frames:
            rgb = np.ascontiguousarray(frame.color if hasattr(frame, "color") else frame,
                                       dtype=np.uint8)
            block, size = _gif_image_block(rgb)
            if count == 0:
                shape = size
                fh.write(b"GIF89a" + struct.pack("<HHBBB", *size, 0, 0, 0))
                fh.write(b"\x21\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", 0) + b"\x00")
            elif size != shape:
                raise ValueError(f"{path}: frame {count} is {size[0]}x{size[1]}, the first "
                                 f"was {shape[0]}x{shape[1]}")
            # Graphic control extension: no disposal, the delay, no transparency.
            fh.write(b"\x21\xf9\x04\x00" + struct.pack("<H", delay) + b"\x00\x00")
            fh.write(block)
            count += 1
        if count == 0:
            raise ValueError(f"{path}: an animated GIF needs at least one frame")
        fh.write(b"\x3b")
    return [path]


def _gif_image_block(rgb):
    """Pillow's one-frame GIF of ``rgb`` cut down to its image block (descriptor, colour
    table as a local one, LZW data) and the (width, height) of the screen."""
    import io

    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").quantize(256).save(buf, format="GIF")
    data = buf.getvalue()
    width, height, packed = struct.unpack_from("<HHB", data, 6)
    at = 13
    table = b""
    if packed & 0x80:                                   # global colour table
        table_bits = packed & 0x07
        table = data[at:at + 3 * (2 << table_bits)]
        at += len(table)
    while data[at] == 0x21:                             # extensions: skip them
        at += 2
        while data[at]:
            at += data[at] + 1
        at += 1
    if data[at] != 0x2C:
        raise RuntimeError("Pillow wrote a GIF without an image descriptor")
    descriptor = bytearray(data[at:at + 10])
    at += 10
    if not descriptor[9] & 0x80 and table:              # global table -> local table
        descriptor[9] |= 0x80 | table_bits
        descriptor += table
    start = at
    at += 1                                             # LZW minimum code size
    while data[at]:
        at += data[at] + 1
    return bytes(descriptor) + data[start:at + 1], (width, height)
