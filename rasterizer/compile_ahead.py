"""Cold start on two cores: a helper process compiles stage 5 while this one compiles
stages 1-4.

Numba compiles one function at a time per process, so a first render with an empty cache
used one core for ~20 s. When a render's stage 5 is compiled neither in this process nor
on disk (``start``; a marker file per set of argument types in ``CACHE_DIR/ahead/``):

1. The pipeline makes stage 5's arguments without running a kernel (a dry run of the
   packing); their Numba types go to a helper process (``_helper``) on its stdin.
2. The helper builds values of those types (``stand_in``), asks ``tiles.render_calls``
   for ``HELPER_KERNELS`` only, compiling them into a cache folder of its own, and
   reports each on its stdout.
3. This process compiles stages 1-4, then asks for stage 5's kernels in the same order;
   before each of the helper's, it waits for the report and copies the helper's new cache
   entries into its own cache (``merge_cache``): Numba then loads them.

Nothing depends on the helper: when it fails, is slower than ``WAIT_SECONDS`` or cannot
start, this process compiles what is missing. An entry loaded was compiled from the same
sources by the same Numba for the same CPU (Numba's cache key says so). Only this process
writes its cache folder (Numba's index is an unlocked read-modify-write: the helper writes
its own), and it copies under Numba's compiler lock. Off with
``RASTERIZER_COMPILE_AHEAD=0``, with one core, a read-only cache, on Windows, and within
``serial`` (``rasterizer.warmup``, which splits its variants between two processes
instead; Dask workers that share their host).
"""

import contextlib
import hashlib
import inspect
import os
import pickle
import select
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numba
import numpy as np
from numba import types
from numba.core.caching import IndexDataCacheFile, _CacheLocator
from numba.core.compiler_lock import global_compiler_lock
from numba.core.dispatcher import Dispatcher
from numba.np.numpy_support import as_dtype

from shading._jit import CACHE_DIR

__all__ = ["ColdStart", "start", "serial", "may_help", "stand_in", "merge_cache",
           "child_environment",
           "HELPER_KERNELS", "ENVIRONMENT", "WAIT_SECONDS"]

#: Set to "0" to compile everything in the rendering process.
ENVIRONMENT = "RASTERIZER_COMPILE_AHEAD"
#: Stage 5's kernels the helper compiles (qualified names; the rendering process compiles
#: the others, after stages 1-4): the shade pass, ~12 s of the ~28 s a first render of the
#: built-in scene compiled for in one process. The raster pass and the render worker are
#: this process's: with stages 1-4 launched as workers (no ``prange`` of their own) this
#: process had its kernels compiled at ~11 s and waited ~4.5 s for the helper's raster
#: and shade passes (``render --default``'s first render, 160x120, 4 samples: 17.6 s
#: with the raster pass in the helper, 15.0-15.3 s here).
HELPER_KERNELS = frozenset({"_gather_samples", "_barycentrics_ms", "_add_batch", "shade_tile"})
#: How long this process waits for one report of the helper before compiling itself.
WAIT_SECONDS = 300.0
_END = "end"

_LOCK = threading.Lock()
_SEEN = set()       # the variants (see ``start``) this process has looked at
_SERIAL = []        # one entry per ``serial`` section open


@contextlib.contextmanager
def serial():
    """Within: no helper process (for callers that compile on every core already:
    ``rasterizer.warmup``, a Dask worker sharing its host)."""
    with _LOCK:
        _SERIAL.append(None)
    try:
        yield
    finally:
        with _LOCK:
            _SERIAL.pop()


def start(variant, probe):
    """A ``ColdStart`` for a render whose stage 5 is not compiled yet, else None.

    Parameters
    ----------
    variant : hashable
        What decides the types of the frame's stage-5 arguments (cheap to compute): each
        variant is looked at once per process, so a steady stream of frames pays a set
        lookup.
    probe : callable
        ``probe()`` -> ``tiles.render_arguments`` of the frame (or ones of the same types).
    """
    with _LOCK:
        if variant in _SEEN:
            return None
        _SEEN.add(variant)
    from rasterizer.tiles import render_calls_built, render_features
    args = probe()
    if render_calls_built(args):
        return None
    arg_types = tuple(numba.typeof(a) for a in args)
    features = render_features(args)
    digest = hashlib.blake2b(repr((arg_types, features)).encode(), digest_size=12)
    marker = Path(CACHE_DIR) / "ahead" / digest.hexdigest()
    if marker.exists():
        return None
    return ColdStart(arg_types, features, marker, may_help())


def may_help():
    """Whether a helper process may compile: not turned off (``ENVIRONMENT``, ``serial``,
    Windows), two cores or more, and a writable cache folder."""
    if _SERIAL or os.environ.get(ENVIRONMENT, "1") == "0" or sys.platform == "win32":
        return False                    # (Windows: select() cannot wait on a pipe)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:                      # (not Linux)
        cores = os.cpu_count() or 1
    return cores >= 2 and os.access(CACHE_DIR, os.W_OK)


class ColdStart:
    """The helper process of one cold render (``start``); ``hook`` is
    ``shading._calls.kernel_address``'s hook, ``finish`` waits for the helper's last
    report, ``close`` ends it (and, if the render succeeded, marks the types compiled)."""

    def __init__(self, arg_types, features, marker, spawn=True):
        self._marker = marker
        self._proc = None
        self._dir = None
        self._reported = set()
        self._buffer = b""
        self._waited = False
        if spawn:
            self._spawn(arg_types, features)

    @property
    def helping(self):
        """Whether a helper process is running."""
        return self._proc is not None

    def _spawn(self, arg_types, features):
        self._dir = tempfile.mkdtemp(prefix="rasterizer-compile-ahead-")
        env = child_environment(self._dir)
        try:
            message = pickle.dumps((arg_types, features))
            self._proc = subprocess.Popen(
                [sys.executable, "-c", "from rasterizer.compile_ahead import _helper; "
                 "_helper()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, env=env)
            self._proc.stdin.write(message)
            self._proc.stdin.flush()
        except (OSError, pickle.PicklingError, AttributeError, TypeError):
            self._stop()

    def hook(self, kernel, arg_types, compile):
        """Before this process compiles one of the helper's kernels: wait for the helper
        to report it, copy its cache entries here; then compile (now: load)."""
        name = kernel.py_func.__qualname__
        if (self._proc is not None and name in HELPER_KERNELS
                and not _in_disk_cache(kernel, arg_types)):
            self._waited = True
            self._wait(name)
            self._merge()
        return compile()

    def finish(self):
        """If this process waited for the helper: wait for its last report (the packing
        of the worker's arguments) and copy its cache entries. End the helper."""
        if self._proc is not None and self._waited:
            self._wait(_END)
            self._merge()
        self._stop()

    def close(self, succeeded):
        """End the helper; if the render ``succeeded``, mark its types compiled."""
        self._stop()
        if succeeded:
            try:
                self._marker.parent.mkdir(exist_ok=True)
                self._marker.touch()
            except OSError:
                pass

    def _wait(self, name):
        """Read the helper's reports until ``name`` (or the end, or ``WAIT_SECONDS``)."""
        deadline = time.monotonic() + WAIT_SECONDS
        out = self._proc.stdout.fileno()
        while name not in self._reported and _END not in self._reported:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([out], [], [], left)[0]:
                self._stop()                    # too slow: compile here
                return
            chunk = os.read(out, 4096)
            if not chunk:                       # it ended (or failed)
                self._reported.add(_END)
                return
            *lines, self._buffer = (self._buffer + chunk).split(b"\n")
            self._reported.update(line.decode() for line in lines)

    def _merge(self):
        if self._dir is not None:
            merge_cache(self._dir)

    def _stop(self):
        proc, self._proc = self._proc, None
        if proc is not None:
            if _END not in self._reported:      # still compiling: not needed any more
                proc.kill()
            try:
                proc.stdin.close()              # (when done, it waits for this)
            except OSError:
                pass
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.stdout.close()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


def _in_disk_cache(kernel, arg_types):
    """Whether Numba's disk cache of this process has ``kernel`` for ``arg_types``."""
    cache = getattr(kernel, "_cache", None)
    try:
        key = cache._index_key(tuple(arg_types), kernel.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:           # (no disk cache, or another Numba's internals)
        return False


def _dispatchers():
    """Every compiled function of the ``rasterizer`` and ``shading`` modules loaded."""
    seen = {}
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] in ("rasterizer", "shading"):
            for value in list(vars(module).values()):
                if isinstance(value, Dispatcher):
                    seen[id(value)] = value
    return seen.values()


def child_environment(numba_cache_dir):
    """The environment for a process that compiles for this one (what it compiles is
    copied in later by ``merge_cache``): this one's, with ``NUMBA_CACHE_DIR`` its own
    folder, this checkout first on ``PYTHONPATH``, and no helper of its own."""
    root = str(Path(__file__).resolve().parents[1])
    path = os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    return dict(os.environ, NUMBA_CACHE_DIR=numba_cache_dir, PYTHONPATH=path,
                **{ENVIRONMENT: "0"})


def merge_cache(numba_cache_dir):
    """Copy the entries that another process compiled with ``NUMBA_CACHE_DIR`` set to
    ``numba_cache_dir`` (``child_environment``), for the same sources, and that this
    process's disk cache lacks, into it, under Numba's compiler lock. Returns the number
    of entries copied."""
    root = os.path.join(numba_cache_dir, os.path.basename(CACHE_DIR))
    copied = 0
    with global_compiler_lock:
        for dispatcher in _dispatchers():
            ours = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
            if not isinstance(ours, IndexDataCacheFile):
                continue
            try:
                source = inspect.getfile(dispatcher.py_func)
                theirs = IndexDataCacheFile(
                    os.path.join(root, _CacheLocator.get_suitable_cache_subpath(source)),
                    ours._index_name[:-len(".nbi")], ours._source_stamp)
                copied += _copy_entries(theirs, ours)
            except (OSError, pickle.UnpicklingError, EOFError, ValueError):
                continue            # (written as we read, or not at all: compiled here)
    return copied


def _copy_entries(theirs, ours):
    """Copy the data files of ``theirs``'s index entries that ``ours`` lacks, then save
    ``ours``'s index (data before index, as Numba does: a reader never finds an entry
    without its data)."""
    entries = theirs._load_index()
    index = ours._load_index()
    new = [key for key in entries if key not in index]
    if not new:
        return 0
    used = set(index.values())
    number = 1
    for key in new:
        data = Path(theirs._data_path(entries[key])).read_bytes()
        while ours._data_name(number) in used:
            number += 1
        name = ours._data_name(number)
        used.add(name)
        with ours._open_for_write(ours._data_path(name)) as f:
            f.write(data)
        index[key] = name
    ours._save_index(index)
    return len(new)


def stand_in(numba_type):
    """A value whose ``numba.typeof`` is ``numba_type`` (None, booleans, numbers, arrays,
    tuples and NamedTuples of them); TypeError if there is none."""
    t = numba_type
    if isinstance(t, types.NoneType):
        value = None
    elif isinstance(t, types.Boolean):
        value = True
    elif isinstance(t, (types.Integer, types.Float)):
        value = as_dtype(t).type(0)
    elif isinstance(t, types.Array):
        dtype, ndim = as_dtype(t.dtype), t.ndim
        if t.layout == "A":                     # strided: every other element
            value = np.zeros((2,) * (ndim - 1) + (4,), dtype)[..., ::2]
        else:
            value = np.zeros((2,) * ndim, dtype, order=t.layout)
        if not t.mutable:
            value.setflags(write=False)
    elif isinstance(t, types.BaseNamedTuple):
        value = t.instance_class(*(stand_in(m) for m in t.types))
    elif isinstance(t, types.BaseTuple):
        value = tuple(stand_in(m) for m in t.types)
    else:
        value = NotImplemented
    if value is NotImplemented or numba.typeof(value) != t:
        raise TypeError(f"no stand-in value for the Numba type {t}")
    return value


def _helper():
    """The helper process: compile ``HELPER_KERNELS`` for the types on standard input."""
    from rasterizer.scheduling import pack_args
    from rasterizer.tiles import render_calls, render_groups
    arg_types, features = pickle.load(sys.stdin.buffer)
    args = tuple(stand_in(t) for t in arg_types)

    def report(name):
        sys.stdout.write(name + "\n")
        sys.stdout.flush()

    def hook(kernel, kernel_types, compile):
        name = kernel.py_func.__qualname__
        if name not in HELPER_KERNELS:
            return 0
        address = compile()
        report(name)
        return address

    address, calls = render_calls(args, *features, hook=hook)
    for group in render_groups(args, calls):
        pack_args(group)
    report(_END)
    sys.stdin.buffer.read()         # until the rendering process has copied the cache
    shutil.rmtree(os.environ["NUMBA_CACHE_DIR"], ignore_errors=True)   # (if it died)
    # Without the interpreter's shutdown: its garbage collections and the teardown of
    # Numba's compiled code took ~0.35 s, which the rendering process waited for.
    os._exit(0)

