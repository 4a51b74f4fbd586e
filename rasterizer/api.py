"""The one call that does the obvious thing: ``render(x)`` for whatever ``x`` the user has.

``x`` may be a Scene, a ``trimesh.Trimesh``, a ``trimesh.Scene``, a Mesh or Object, a list
of those, or a path to a mesh file or a scene file (``.toml``/``.json``). With no camera
it frames the content (a 3/4 view from the front right and above, as close as leaves a
10% margin, near and far fitted); with no lights it adds a rig that lights every visible face.
"""

import os

from rasterizer.camera import Camera
from rasterizer.frame import DEFAULT_OUTPUTS
from rasterizer.scene import Mesh, Object, Scene, world_vertices
from shading.lights import DirectionalLight, PointLight, SpotLight

__all__ = ["render", "as_scene", "default_lights", "VIEW_DIRECTION"]

#: Where the automatic camera looks from (toward the content's centre).
VIEW_DIRECTION = (1.0, 0.7, 1.3)


def default_lights(camera):
    """A headlight at the eye (so every face the camera sees is lit, ``s.n = v.n > 0``)
    and a white key light from above."""
    down = -camera.pose[:3, 1] * 0.8 + -camera.pose[:3, 2] * 0.4 + camera.pose[:3, 0] * 0.3
    return [PointLight(camera.eye, 0.6), DirectionalLight(down, 0.35)]


#: Mesh formats that are text only (a binary file named so gets a clear error, not trimesh's
#: "No module named 'charset_normalizer'").
_TEXT_FORMATS = (".obj", ".off")


def _looks_binary(path):
    with open(path, "rb") as fh:
        return b"\0" in fh.read(8192)


def _objects_of(x, options):
    """Objects for anything render() accepts except Scene and paths."""
    import trimesh
    from rasterizer.interop import object_from_trimesh, objects_from_trimesh_scene
    obj_opts = {k: options[k] for k in ("shading", "illumination") if options.get(k)}
    if isinstance(x, Object):
        return [x]
    if isinstance(x, Mesh):
        return [Object(x, two_sided=True, **obj_opts)]
    if isinstance(x, trimesh.Trimesh):
        return [object_from_trimesh(x, **{"two_sided": True, **obj_opts})]
    if isinstance(x, trimesh.Scene):
        return objects_from_trimesh_scene(x, **{"two_sided": True, **obj_opts})
    if isinstance(x, (list, tuple)):
        out = []
        for i, item in enumerate(x):
            if isinstance(item, (list, tuple, Scene, str, os.PathLike)):
                raise TypeError(f"x[{i}]: a list may hold meshes and objects, "
                                f"got {type(item).__name__}")
            out += _objects_of(item, options)
        return out
    raise TypeError("x: expected a Scene, trimesh.Trimesh, trimesh.Scene, Mesh, Object, a "
                    f"list of those, or a file path; got {type(x).__name__}")


def _with_modes(obj, shading, illumination):
    if not shading and not illumination:
        return obj
    return Object(obj.mesh, obj.material, obj.transform, shading or obj.shading,
                  illumination or obj.illumination, obj.two_sided, obj.cull, obj.name)


def as_scene(x, width, height, camera=None, lights=None, shading=None, illumination=None,
             background=None, ambient=None):
    """The Scene that ``render(x, ...)`` renders (see the module docstring)."""
    own_camera = None
    if camera is not None and not isinstance(camera, Camera):
        raise TypeError(f"camera: must be a Camera, got {type(camera).__name__} {camera!r}")
    if lights is not None:
        if isinstance(lights, (PointLight, DirectionalLight, SpotLight)) \
                or not hasattr(lights, "__iter__"):
            raise TypeError(f"lights: must be a list of lights, got {type(lights).__name__} "
                            "(wrap a single light in a list)")
        lights = list(lights)
    if isinstance(x, (str, os.PathLike)):
        path = os.fspath(x)
        if os.path.isdir(path):
            raise ValueError(f"{path}: is a directory, not a mesh or scene file")
        if path.lower().endswith((".toml", ".json")):
            from rasterizer import scenefile
            x = scenefile.load(path).scene
        else:
            from rasterizer.interop import load_trimesh
            if not os.path.isfile(path):
                raise ValueError(f"{path}: file not found")
            if path.lower().endswith(_TEXT_FORMATS) and _looks_binary(path):
                raise ValueError(f"{path}: is not a text {os.path.splitext(path)[1]} file "
                                 "(it holds binary data)")
            try:
                x = load_trimesh(path)
            except Exception as exc:   # trimesh raises many exception types
                raise ValueError(f"{path}: cannot load: {exc}") from None
    if isinstance(x, Scene):
        objects = [_with_modes(o, shading, illumination) for o in x.objects]
        own_camera, own_lights = x.camera, x.lights
        ambient = x.ambient if ambient is None else ambient
        background = x.background if background is None else background
    else:
        import trimesh
        from rasterizer.interop import camera_from_trimesh_scene
        if isinstance(x, trimesh.Scene):
            own_camera = camera_from_trimesh_scene(x)
        objects = _objects_of(x, {"shading": shading, "illumination": illumination})
        own_lights = []
    if camera is None:
        camera = own_camera
    if camera is None:
        camera = Camera.fit(world_vertices(objects), width, height, VIEW_DIRECTION)
    if lights is None:
        lights = own_lights or default_lights(camera)
    return Scene(camera, lights, 0.15 if ambient is None else ambient, objects,
                 (1.0, 1.0, 1.0) if background is None else background)


def render(x, width=640, height=480, *, outputs=DEFAULT_OUTPUTS, samples=1, camera=None,
           lights=None, shading=None, illumination=None, background=None, ambient=None,
           output_encoding="linear"):
    """Render ``x`` with the fast renderer and return a :class:`~rasterizer.Frame`.

    Parameters
    ----------
    x : Scene, trimesh.Trimesh, trimesh.Scene, Mesh, Object, list of those, or path
        A path ending in ``.toml``/``.json`` is a scene file; any other path is loaded by
        trimesh.
    width, height : int
        Image size in pixels, 1..16384.
    outputs : sequence of str
        Buffers to fill besides colour (default: ``DEFAULT_OUTPUTS``, every buffer but
        ``coverage``).
    samples : {1, 2, 4, 8, 16}
        Samples per pixel: anti-aliased edges (multisampling); depth, normal and ids stay
        those of the pixel centre.
    camera : Camera, optional
        Default: the scene's or trimesh.Scene's own, else one that frames the content.
    lights : list of lights, optional
        Default: the scene's own, else :func:`default_lights` for the camera.
    shading, illumination : str, optional
        Override every object's mode ("flat", "gouraud", "phong", "unlit";
        "phong", "blinn-phong").
    background : float or (3,), optional
        Default: the scene's, else white. ``ambient`` likewise (else 0.15).
    output_encoding : {"linear", "srgb"}
        Colour bytes as computed, or sRGB-encoded (with sRGB textures, for display).

    Meshes given as such (not inside a Scene) are drawn two-sided, so meshes wound
    inside-out still render lit.
    """
    from rasterizer.limits import as_image_size
    from rasterizer.pipeline import render as render_scene
    width, height = as_image_size(width, height)
    if isinstance(x, Scene) and camera is None and lights is None and shading is None \
            and illumination is None and background is None and ambient is None:
        return render_scene(x, width, height, outputs, samples, output_encoding)
    return render_scene(as_scene(x, width, height, camera, lights, shading, illumination,
                                 background, ambient), width, height, outputs, samples,
                        output_encoding)
