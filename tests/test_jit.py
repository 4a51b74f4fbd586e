"""shading._jit: where compiled kernels are cached (a folder per version of the sources)."""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba
import pytest

from shading import _jit

ROOT = Path(__file__).resolve().parents[1]


def test_kernels_cache_in_a_folder_named_for_the_sources():
    import rasterizer.scheduling
    import rasterizer.tiles
    assert Path(_jit.CACHE_DIR) == Path(os.environ["NUMBA_CACHE_DIR"]) / (
        "kernels-" + _jit.source_digest())
    for kernel in (rasterizer.scheduling._launch, rasterizer.tiles._render_worker):
        assert Path(kernel._cache._cache_path).is_relative_to(_jit.CACHE_DIR)
    # the setting is restored after decorating: other libraries' kernels keep theirs
    assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]


def test_any_edit_to_either_package_changes_the_digest(tmp_path):
    for package in ("rasterizer", "shading"):
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    assert _jit.source_digest(tmp_path) == _jit.source_digest()
    seen = {_jit.source_digest(tmp_path)}
    for name in ("rasterizer/scheduling.py", "shading/batch.py"):
        path = tmp_path / name
        path.write_text(path.read_text() + "\n# edited\n")
        seen.add(_jit.source_digest(tmp_path))
    (tmp_path / "shading" / "new_module.py").write_text("X = 1\n")
    seen.add(_jit.source_digest(tmp_path))
    assert len(seen) == 4


def test_other_versions_folders_unused_for_30_days_are_removed(tmp_path):
    old, recent, other = (tmp_path / "kernels-0123456789abcdef", tmp_path / "kernels-recent",
                          tmp_path / "not-ours")
    for folder in (old, recent, other):
        (folder / "sub").mkdir(parents=True)
        (folder / "sub" / "x.nbi").write_bytes(b"x")
    month = time.time() - 31 * 86400
    for folder in (old, other):
        os.utime(folder, (month, month))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", "from shading import _jit; print(_jit.CACHE_DIR)"],
                         env=env, check=True, capture_output=True, text=True).stdout.strip()
    assert Path(out) == tmp_path / ("kernels-" + _jit.source_digest())
    assert Path(out).is_dir()
    assert not old.exists()
    assert (recent / "sub" / "x.nbi").exists() and (other / "sub" / "x.nbi").exists()


def test_a_kernel_without_a_python_wrapper_refuses_a_python_call_and_works_in_kernels():
    from shading.illumination import specular_power

    @numba.njit
    def power(c, alpha):
        return specular_power(c, alpha)

    assert power(0.5, 3.0) == 0.125
    with pytest.raises(TypeError, match=r"shading\.illumination\.specular_power is called "
                                        r"only from other kernels"):
        specular_power(0.5, 3.0)


_BLAS_PROBE = """
import sys
import rasterizer
import numba, numpy as np
numba.njit(lambda x: x + 1)(1)          # the CPU target's first use
skipped = "scipy.linalg" not in sys.modules
from numba.np import arraymath
deferred = type(arraymath._HAVE_BLAS).__name__
dot = numba.njit(lambda a: np.dot(a, a))(np.arange(3.0))
corr = numba.njit(lambda a, v: np.correlate(a, v))(np.arange(4.0), np.ones(2))
print(skipped, deferred, dot, corr, arraymath._HAVE_BLAS, "scipy.linalg" in sys.modules)
"""


def test_numbas_blas_probe_waits_until_a_kernel_needs_its_answer():
    # Importing rasterizer loads Numba's array library with scipy.linalg hidden (its BLAS
    # probe imports all of scipy.linalg: 0.11-0.16 s of a warm start) and the probe is
    # run when first read: np.dot in a kernel still finds BLAS, and np.correlate (the
    # only reader) runs the probe, which finds BLAS as it would have at import.
    proc = subprocess.run([sys.executable, "-c", _BLAS_PROBE], capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "_DeferredProbe", "5.0", "[1.", "3.", "5.]",
                                   "True", "True"]
