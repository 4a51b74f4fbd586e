"""The one Numba configuration every kernel in the project is compiled with.

``cache=True`` keeps compiled kernels on disk between processes; ``nogil=True`` lets
several Python threads render at once; ``error_model="numpy"`` makes float division by
zero give inf/nan instead of raising (kernels assume validated input, so no checks are
paid for). ``fastmath`` stays off: the fast renderer must reproduce the reference
renderer's coverage and depth tests bit for bit, which needs IEEE evaluation order.
"""

import os

# GNU OpenMP (Numba's "omp" threading layer here) keeps its worker threads spinning for
# a while after each parallel region. A frame launches about ten regions, and on a machine
# with one other busy process the spinning threads took the core from the thread with
# the work: a 1080p teapot frame went from 14 to 88 ms. Sleeping at once costs tens of
# microseconds per region on an idle machine (bench/test_scaling.py, "busy machine").
# Read when OpenMP starts, i.e. at the first parallel kernel, so setting it here is in
# time unless another library loaded OpenMP first; a user's own setting wins.
if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"

import numba  # noqa: E402

__all__ = ["kernel", "parallel_kernel", "inline_kernel"]

_OPTIONS = dict(cache=True, nogil=True, error_model="numpy", fastmath=False)

#: Decorator for serial kernels and for helpers called from other kernels.
kernel = numba.njit(**_OPTIONS)

#: Decorator for per-pixel helpers with many array arguments (the same options, inlined
#: into the caller at Numba IR level): an out-of-line call would pay a reference-count
#: increment and decrement per array per call, which costs more than the shading itself.
inline_kernel = numba.njit(inline="always", **_OPTIONS)

#: Decorator for kernels with a ``numba.prange`` loop (the same options, plus threads).
parallel_kernel = numba.njit(parallel=True, **_OPTIONS)
