"""The one Numba configuration every kernel in the project is compiled with.

``cache=True`` keeps compiled kernels on disk between processes; ``nogil=True`` lets
several Python threads render at once; ``error_model="numpy"`` makes float division by
zero give inf/nan instead of raising (kernels assume validated input, so no checks are
paid for). ``fastmath`` stays off: the fast renderer must reproduce the reference
renderer's coverage and depth tests bit for bit, which needs IEEE evaluation order.

Where the compiled kernels go: ``CACHE_DIR``, a folder named for a digest of every source
file of ``rasterizer`` and ``shading``, under ``NUMBA_CACHE_DIR`` when it is set, else
under the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``, then
``rasterizer/``). Numba checks only the kernel's own file for changes, while a kernel's
cached code contains every kernel it calls: after an edit (a ``git pull`` into an editable
install) a kernel in an unchanged file kept the old code of its callees, which read the
new data layouts wrongly (a heap corruption, seen while developing the tile scheduler).
A new digest is a fresh cache; folders of other digests unused for 30 days are removed.
"""

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

# GNU OpenMP (Numba's "omp" threading layer here) keeps its worker threads spinning
# after each parallel region before they sleep; a frame launches about ten regions with
# Python in between. Spinning too long starved the working thread on a busy machine when
# issue #15 was filed (300,000 spins, libgomp's default: a 1080p teapot frame 14 -> 88 ms,
# on the 2-core Intel Xeon this project then ran on; not reproduced on its AMD EPYC);
# sleeping too soon makes every region of a frame wait for its worker to be woken, which
# on a busy machine means preempting the other process: with 10,000 spins the 1080p teapot
# took 2.05-2.59x its quiet time with one CPU-bound process beside it, with 100,000 spins
# 1.32-1.47x (300,000: 1.32-1.38x; kernel 6.18, 2026-12-14, four alternating runs each),
# quiet frames unchanged and 100 views at 256x256 131-135 ms vs 137-157 ms
# (bench/test_scaling.py "busy machine", bench/test_workloads.py). Sleeping at once
# (OMP_WAIT_POLICY=PASSIVE) costs a futex wake-up per region. Read when OpenMP starts,
# i.e. at the first parallel kernel, so setting it here is in time unless another library
# loaded OpenMP first; a user's own setting wins.
if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = "100000"

import numba  # noqa: E402
from numba.core.registry import CPUDispatcher  # noqa: E402

__all__ = ["kernel", "entry_kernel", "parallel_kernel", "inline_kernel", "CACHE_DIR",
           "source_digest", "defer_numba_blas_probe"]

_OPTIONS = dict(cache=True, nogil=True, error_model="numpy", fastmath=False)
_PACKAGES = ("rasterizer", "shading")
_PREFIX = "kernels-"
_UNUSED_DAYS = 30


def source_digest(root=Path(__file__).resolve().parents[1]):
    """Hex digest (16 characters) of the contents of every ``.py`` file of the packages
    ``rasterizer`` and ``shading`` under ``root``."""
    h = hashlib.blake2b(digest_size=8)
    for package in _PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def _cache_dir():
    base = (Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR
            else Path(os.environ.get("XDG_CACHE_HOME")
                      or os.path.join(os.path.expanduser("~"), ".cache")) / "rasterizer")
    here = base / (_PREFIX + source_digest())
    try:
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)                                  # in use: not pruned by others
        old = time.time() - _UNUSED_DAYS * 86400
        for other in base.glob(_PREFIX + "*"):
            if other != here and other.is_dir() and other.stat().st_mtime < old:
                shutil.rmtree(other, ignore_errors=True)
    except OSError:         # read-only: Numba then falls back to its other locations
        pass
    return str(here)


#: Where this version of the sources keeps its compiled kernels.
CACHE_DIR = _cache_dir()


class _FromKernelsOnly(CPUDispatcher):
    """A ``kernel``: compiled without the wrapper through which Python calls a compiled
    function (Numba otherwise generates and compiles one for every compiled version,
    unboxing every argument: ~2 s of a cold start, for functions only other kernels
    call). Called from Python, it raises TypeError instead of jumping to the missing
    wrapper."""

    def __call__(self, *args, **kwargs):
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is called "
                        "only from other kernels (it has no Python wrapper); call it from a "
                        "numba.njit function")


def _jit(kernels_only=False, **options):
    """``numba.njit(**options)``, with the cache located in ``CACHE_DIR`` (Numba chooses
    a function's cache folder when it is decorated, from ``numba.config.CACHE_DIR``; the
    setting is restored at once, so other libraries' kernels keep theirs). With
    ``kernels_only``, without a Python wrapper (``_FromKernelsOnly``)."""
    if kernels_only:
        options = dict(options, no_cpython_wrapper=True, no_cfunc_wrapper=True)
    decorate = numba.njit(**options)

    def decorator(fn):
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = CACHE_DIR
        try:
            dispatcher = decorate(fn)
        finally:
            numba.config.CACHE_DIR = saved
        if kernels_only:        # (a subclass adding only __call__: the same object layout)
            dispatcher.__class__ = _FromKernelsOnly
        return dispatcher
    return decorator


#: Decorator for serial kernels called only from other kernels (or by address,
#: ``shading._calls``): no Python wrapper is compiled for them.
kernel = _jit(kernels_only=True, **_OPTIONS)

#: Decorator for serial kernels that Python calls (the same options, with the wrapper).
entry_kernel = _jit(**_OPTIONS)

#: Decorator for per-pixel helpers with many array arguments (the same options, inlined
#: into the caller at Numba IR level): an out-of-line call would pay a reference-count
#: increment and decrement per array per call, which costs more than the shading itself.
#: Inlined, a helper with loops and several exits still pays them at every call (Numba's
#: refcount pruning leaves those pairs; ``inspect_llvm`` shows the NRT_incref calls): the
#: code run per piece or per run of pixels is written out in its loop instead
#: (``rasterizer.tile_raster._raster_centres``, ``tile_shade._constant_runs_1x``).
#: Helpers of scalars only are plain ``kernel``s: LLVM inlines them just the same, while
#: Numba's IR inlining copies the callee's whole variable scope once per block, at each
#: call site, again inside every inlined caller (three inlined bilinear lookups with two
#: inlined wrap helpers each took 2.6 of the 4.4 s that compiling a texture lookup took;
#: with the wrap helpers as kernels, 1.9 s in all, the same frames).
inline_kernel = _jit(inline="always", **_OPTIONS)

#: Decorator for kernels with a ``numba.prange`` loop (the same options, plus threads),
#: called from Python.
parallel_kernel = _jit(parallel=True, **_OPTIONS)


def defer_numba_blas_probe():
    """Load Numba's ``numba.np.arraymath`` (its CPU target loads it before the first
    kernel is compiled or loaded from the cache) with ``scipy.linalg`` hidden, and put
    off the BLAS probe it runs on import (importing ``scipy.linalg.cython_blas``, i.e. all
    of ``scipy.linalg``: 0.11-0.16 s of a ~0.9 s warm start to the first frame) until the
    probe's answer is read. Numba reads it once, when a kernel compiles ``np.correlate`` or
    ``np.convolve`` (BLAS inner products or a loop); no kernel here does, so in a
    process of ours the probe never runs, and a user's kernel gets the answer it would
    have got (``_DeferredProbe``). Nothing is done when ``scipy.linalg`` or Numba's array
    library is loaded already. Called once, when ``shading._jit`` is imported."""
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None          # (None: "import scipy.linalg" fails)
    try:
        from numba.np import arraymath
    finally:
        if sys.modules.get("scipy.linalg", 0) is None:
            del sys.modules["scipy.linalg"]
    if isinstance(getattr(arraymath, "_HAVE_BLAS", None), bool) and callable(
            getattr(arraymath, "_check_blas", None)):
        arraymath._HAVE_BLAS = _DeferredProbe(arraymath)


class _DeferredProbe:
    """Stands in for ``numba.np.arraymath._HAVE_BLAS`` (the flag its BLAS probe set when
    it was imported with ``scipy.linalg`` hidden, False): read as a truth value, it runs
    Numba's own probe (``_check_blas``), puts the answer in its place and gives it."""

    def __init__(self, module):
        self._module = module

    def __bool__(self):
        found = bool(self._module._check_blas())
        self._module._HAVE_BLAS = found
        return found


defer_numba_blas_probe()
