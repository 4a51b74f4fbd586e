"""A fast CPU triangle rasterizer: Numba tile rasterization, Phong/Blinn-Phong shading.

Typical use::

    import rasterizer as rz
    scene = rz.default_scene()
    frame = rz.render(scene, 640, 480)      # or a trimesh, a list of meshes, a file path
    frame.save("out.png")
    rz.render(scene, 640, 480, samples=4)   # anti-aliased (4x multisampling)

``rasterizer.reference.render`` is the slow, plainly written oracle with the same
signature and output; ``rasterizer.warmup()`` compiles every kernel variant ahead of time.
"""

from rasterizer.api import render
from rasterizer.camera import Camera, opencv_to_opengl_pose, opengl_to_opencv_pose
from rasterizer.frame import DEFAULT_OUTPUTS, OUTPUTS, Frame
from rasterizer.renderer import Renderer
from rasterizer.scene import Mesh, Object, Scene, default_scene
from rasterizer.warmup import warmup
from shading.lights import DirectionalLight, PointLight, SpotLight
from shading.materials import Material
from shading.textures import Texture

__all__ = [
    "render", "Renderer", "Camera", "Scene", "Object", "Mesh", "Material", "Texture", "PointLight",
    "DirectionalLight", "SpotLight", "Frame", "OUTPUTS", "DEFAULT_OUTPUTS", "default_scene", "opencv_to_opengl_pose",
    "opengl_to_opencv_pose", "reference", "warmup",
]

__version__ = "0.1.0"


def __getattr__(name):
    # ``rasterizer.reference`` (the oracle) is imported on first use: its ~850 lines
    # were ~15 ms of every import where bytecode is not written.
    if name == "reference":
        import importlib
        return importlib.import_module("rasterizer.reference")
    raise AttributeError(f"module 'rasterizer' has no attribute {name!r}")
