"""The interactive viewer and the example notebook."""

import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import rasterizer as rz
from conftest import MESH_DIR

ROOT = Path(__file__).resolve().parents[1]


def test_viewer_renders_and_follows_its_controls():
    from rasterizer.notebook import view
    box = view(trimesh.creation.torus(1.0, 0.3), width=120, height=90)
    image, sliders, dropdowns = box.children
    first = image.value
    assert first[:8] == b"\x89PNG\r\n\x1a\n"
    azimuth, elevation, distance = sliders.children
    azimuth.value = azimuth.value + 60                 # observers re-render
    assert image.value != first
    shading, _ = dropdowns.children
    shading.value = "flat"
    import imageio.v3 as iio
    flat = iio.imread(image.value)
    expect = rz.render(trimesh.creation.torus(1.0, 0.3), 120, 90, camera=box.camera(),
                       shading="flat", samples=4)          # the viewer anti-aliases
    np.testing.assert_array_equal(flat[..., :3], expect.color)


def test_viewer_without_ipywidgets_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ipywidgets", None)
    from rasterizer.notebook import view
    with pytest.raises(ImportError, match=r'pip install "rasterizer\[notebook\]"'):
        view(trimesh.creation.box())


def test_tour_notebook_runs_top_to_bottom(monkeypatch):
    import nbclient
    import nbformat
    if MESH_DIR.exists():
        monkeypatch.setenv("RASTERIZER_MESH_PATH", str(MESH_DIR))
    else:
        monkeypatch.delenv("RASTERIZER_MESH_PATH", raising=False)   # primitives stand in
    nb = nbformat.read(ROOT / "examples" / "tour.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(ROOT / "examples")}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 7
