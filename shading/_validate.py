"""Checks shared by every validating constructor.

Each function takes the value and the name of the field it came from (for example
``"Material.shininess"``) and returns a normalised copy, or raises ``TypeError`` /
``ValueError`` whose message names that field and the bad value. Kernels never check
anything: whatever reaches them has passed through here.
"""

import numbers

import numpy as np

__all__ = [
    "as_rgb", "as_finite_array", "as_scalar", "as_choice", "as_bool", "as_vec3",
    "as_matrix4", "as_model_matrix", "as_point", "MAX_COORDINATE",
]

#: Largest magnitude of any world or model coordinate (vertices, the camera, lights, the
#: principal point): float64 positions interpolated from vertices this far out keep about
#: 1e-4 world units of precision, so both renderers agree to 1/255 up to here (tested at
#: the limit in tests/test_pipeline.py). Beyond it the arithmetic, not the scene, decides.
MAX_COORDINATE = 1e12


def _short(value):
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_scalar(value, name, *, minimum=None, maximum=None, strict_minimum=False):
    """A finite real number as float, optionally bounded."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: must be a number, got {_short(value)}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value}")
    if minimum is not None:
        if strict_minimum and value <= minimum:
            raise ValueError(f"{name}: must be > {minimum:g}, got {value:g}")
        if not strict_minimum and value < minimum:
            raise ValueError(f"{name}: must be >= {minimum:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name}: must be <= {maximum:g}, got {value:g}")
    return value


def as_finite_array(value, name, shape, dtype=np.float64):
    """An array of the given shape (``-1`` for any length) with only finite values."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: must be numeric array-like, got {_short(value)}") from None
    if arr.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: must have shape {want}, got shape {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name}: must be finite, got {arr[tuple(bad)]} at index {tuple(int(b) for b in bad)}")
    return arr


def as_vec3(value, name):
    """A finite 3-vector as float64."""
    return as_finite_array(value, name, (3,))


def as_point(value, name):
    """A finite 3-vector within +-MAX_COORDINATE, as float64."""
    p = as_finite_array(value, name, (3,))
    if np.abs(p).max() > MAX_COORDINATE:
        raise ValueError(f"{name}: coordinates must be within +-{MAX_COORDINATE:g}, "
                         f"got {p.tolist()}")
    return p


def as_rgb(value, name, *, minimum=0.0, maximum=None):
    """A scalar (grey) or an RGB triple of non-negative reals, as float64 (3,)."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = [value] * 3
    rgb = as_finite_array(value, name, (3,))
    if minimum is not None and np.any(rgb < minimum):
        raise ValueError(f"{name}: every channel must be >= {minimum:g}, got {rgb.tolist()}")
    if maximum is not None and np.any(rgb > maximum):
        raise ValueError(f"{name}: every channel must be <= {maximum:g}, got {rgb.tolist()}")
    return rgb


def as_choice(value, name, choices):
    """One of a fixed set of strings."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(
            f"{name}: must be one of {', '.join(map(repr, choices))}, got {_short(value)}")
    return value


def as_bool(value, name):
    """A real bool (not 0/1, not a string)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: must be True or False, got {_short(value)}")
    return bool(value)


def as_matrix4(value, name):
    """A finite, invertible 4x4 affine or projective matrix as float64."""
    m = as_finite_array(value, name, (4, 4))
    with np.errstate(all="ignore"):         # 1e300 entries overflow det: not singular
        det = np.linalg.det(m)
    if not abs(det) >= 1e-300:
        raise ValueError(f"{name}: must be invertible, got a singular matrix")
    return m.copy()


def as_model_matrix(value, name):
    """A model-to-world matrix: finite, affine-invertible, entries within +-MAX_COORDINATE
    and scaling by at least 1/MAX_COORDINATE along every axis (its normal matrix, the
    inverse of the linear part, stays within the same bound)."""
    m = as_matrix4(value, name)
    if np.abs(m).max() > MAX_COORDINATE:
        raise ValueError(f"{name}: entries must be within +-{MAX_COORDINATE:g}, got "
                         f"{np.abs(m).max():g}")
    with np.errstate(all="ignore"):
        try:
            inv = np.linalg.inv(m[:3, :3])
        except np.linalg.LinAlgError:
            inv = np.full((3, 3), np.inf)
    if not np.all(np.isfinite(inv)) or np.abs(inv).max() > MAX_COORDINATE:
        raise ValueError(f"{name}: its linear part must be invertible and scale by at least "
                         f"{1 / MAX_COORDINATE:g} along every axis")
    return m
