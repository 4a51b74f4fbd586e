"""Shared fixtures. Numba's on-disk cache does not notice edits in other modules, so every
test session compiles into a fresh temporary cache folder."""

import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="rasterizer-numba-cache-")
os.environ["NUMBA_CACHE_DIR"] = _CACHE

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import rasterizer  # noqa: E402
from rasterizer import reference  # noqa: E402

MESH_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "meshes"

#: Python source for a script run in a fresh process: ``compiled`` lists the qualified name
#: of every function Numba compiles from then on (not those it loads from the cache).
RECORD_COMPILES = """
import numba.core.event as ev
compiled = []
class Listener(ev.Listener):
    def on_start(self, event):
        compiled.append(event.data["dispatcher"].py_func.__qualname__)
    def on_end(self, event):
        pass
ev.register("numba:compile", Listener())
"""

#: Both renderers, for tests of the conventions that each must obey.
RENDERERS = {"reference": reference.render, "fast": rasterizer.render}


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture(params=sorted(RENDERERS))
def render(request):
    """Each renderer in turn: render(scene, width, height, outputs=...) -> Frame."""
    return RENDERERS[request.param]


def mesh_path(name):
    """Path of a mesh in ../shared/meshes, skipping the test when the folder is absent."""
    path = MESH_DIR / name
    if not path.exists():
        pytest.skip(f"shared mesh {name} not available ({MESH_DIR} absent)")
    return path


def screen_camera(width, height):
    """A camera for which world (x, y, -1) lands at window ((x + 1) W/2, (1 - y) H/2):
    hand-placed screen-space geometry for rasterization-rule tests."""
    return rasterizer.Camera.from_intrinsics(width / 2, height / 2, width / 2 - 0.5,
                                             height / 2 - 0.5, near=0.5, far=10.0)


def window_to_world(points, width, height, z=-1.0):
    """Window coordinates (x right, y down, pixels) -> world points on the plane at ``z``."""
    p = np.asarray(points, np.float64)
    d = -z
    return np.column_stack([(p[:, 0] / (width / 2) - 1) * d, (1 - p[:, 1] / (height / 2)) * d,
                            np.full(len(p), z)])


def screen_scene(triangles, width, height, shading="unlit", **object_kw):
    """One object per entry of ``triangles`` ((n, 3, 2) window coordinates), unlit white."""
    objects = []
    for tri in np.asarray(triangles, np.float64).reshape(-1, 3, 2):
        objects.append(rasterizer.Object(
            rasterizer.Mesh(window_to_world(tri, width, height), [[0, 1, 2]]),
            rasterizer.Material(diffuse=1.0), shading=shading, **object_kw))
    return rasterizer.Scene(screen_camera(width, height), objects=objects)
