"""shading._calls: kernels called by address, with and without a return value; the
types recorded at call sites; what a wrong return type does."""

import numba
import numpy as np
import pytest
from numba import types

from shading._calls import (address_caller, by_argument_types, call_site_types,
                            kernel_address, mismatched_calls, row_type)


@numba.njit(nogil=True)
def _span(a, lo, hi):
    """The sum of a[lo:hi] and its count."""
    total = 0.0
    for i in range(lo, hi):
        total += a[i]
    return total, hi - lo


@numba.njit(nogil=True)
def _fill(out, value):
    out[:] = value


_call_span = address_caller(_span, returns=types.Tuple((types.float64, types.int64)))
_call_fill = address_caller(_fill)


@numba.njit(nogil=True)
def _caller(span_at, fill_at, a, out):
    s, n = _call_span(span_at, (a, np.int64(2), np.int64(5)))
    _call_fill(fill_at, (out, s * n))
    return s


def test_a_kernel_called_by_address_returns_its_value_and_writes_its_outputs():
    a, out = np.arange(10.0), np.zeros(4)
    span_at = kernel_address(_span, (types.float64[::1], types.int64, types.int64))
    fill_at = kernel_address(_fill, (types.float64[::1], types.float64))
    assert _caller(span_at, fill_at, a, out) == 2.0 + 3.0 + 4.0
    assert out.tolist() == [27.0] * 4
    # the same types: the same address; the call sites' types were recorded
    assert kernel_address(_span, (types.float64[::1], types.int64, types.int64)) == span_at
    assert call_site_types(_span) == {(types.float64[::1], types.int64, types.int64)}
    assert call_site_types(_fill) == {(types.float64[::1], types.float64)}
    assert not [m for m in mismatched_calls() if m[0] in ("_span", "_fill")]


def test_an_address_for_types_no_call_site_passes_is_reported():
    kernel_address(_fill, (types.int64[::1], types.int64))
    assert ("_fill", str((types.int64[::1], types.int64))) in mismatched_calls()


@numba.njit(nogil=True)
def _half(x):
    return x / 2


_call_half = address_caller(_half, returns=types.int64)


def test_a_return_type_other_than_the_callers_is_a_type_error():
    with pytest.raises(TypeError, match=r"_half compiled for .* returns float64, but its "
                                        r"address_caller expects int64"):
        kernel_address(_half, (types.int64,))


def test_row_type_is_the_type_of_a_row_in_a_kernel():
    @numba.njit
    def first_row(a):
        return a[0]

    for a in (np.zeros((3, 4)), np.zeros((3, 4))[:, ::2], np.asfortranarray(np.zeros((3, 4))),
              np.zeros((2, 3, 4), np.int32)):
        first_row(a)
        sig = first_row.overloads[(numba.typeof(a),)].signature
        assert row_type(numba.typeof(a)) == sig.return_type


def test_by_argument_types_builds_once_per_types_and_extra():
    built = []

    def build():
        built.append(1)
        return len(built)

    owner = object()
    assert by_argument_types(owner, (np.zeros(3), 1), build) == 1
    assert by_argument_types(owner, (np.ones(5), 7), build) == 1       # same types
    assert by_argument_types(owner, (np.ones(5, np.int32), 7), build) == 2
    assert by_argument_types(owner, (np.ones(5), 7), build, extra=True) == 3
    assert len(built) == 3
