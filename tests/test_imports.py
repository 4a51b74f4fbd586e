"""Every module imports on its own in a fresh interpreter (the dependencies point one way:
rasterizer uses shading, never the reverse)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(f"{pkg}.{p.stem}" if p.stem != "__init__" else pkg
                 for pkg in ("rasterizer", "shading") for p in (ROOT / pkg).glob("*.py")
                 if p.stem != "__main__")


def test_every_module_is_listed():
    assert "shading" in MODULES and "rasterizer.tile_shade" in MODULES and len(MODULES) > 25


@pytest.mark.parametrize("module", MODULES)
def test_module_imports_alone(module):
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_shading_never_imports_rasterizer():
    code = "import sys, shading, shading.batch, shading.illumination; " \
           "print(sorted(m for m in sys.modules if m.startswith('rasterizer')))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
