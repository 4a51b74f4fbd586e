"""Scene files: TOML (or JSON) descriptions of a scene, its render settings and animation.

The format is declared once, in ``SPEC`` below; the same declaration validates files,
produces the JSON Schema (``rasterizer/scene.schema.json``) and backs the key reference
in ``docs/scene-files.md``. Every error names the file, the key path and the problem::

    scenes/x.toml: objects[2].material.shininess: must be >= 0, got -3

Relative paths (meshes, textures) resolve against the scene file's folder, then each
folder of the ``RASTERIZER_MESH_PATH`` environment variable (``os.pathsep``-separated).
"""

import copy
import difflib
import json
import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from rasterizer.camera import Camera
from rasterizer.frame import OUTPUTS
from rasterizer.limits import (BUILD_BYTES_PER_TRIANGLE, MAX_PRIMITIVE_TRIANGLES,
                               OUTPUT_ENCODINGS, SAMPLE_COUNTS, InsufficientMemoryError,
                               check_memory)
from rasterizer.scene import Mesh, Object, Scene, _load_trimesh, world_vertices
from shading.lights import DirectionalLight, PointLight, SpotLight
from shading.materials import (ALPHA_MODES, CULL_MODES, ILLUMINATION_MODELS, MAX_ANISOTROPY,
                               SHADING_MODES, Material)
from shading.textures import COLOR_SPACES, FILTERS, WRAPS, Texture

__all__ = ["SceneFileError", "SceneFile", "load", "read", "parse", "apply_override", "schema",
           "reference_markdown", "PRIMITIVES", "SPEC"]


class SceneFileError(ValueError):
    """A scene file that cannot be used; the message starts with ``file: key.path:``."""


# ----------------------------------------------------------------------------- the format
# A field is (kind, default, description, options). Kinds: "integer", "number", "boolean",
# "string", "rgb" (number or [r, g, b]), "vec3", "matrix4", "choice", "strings",
# "scale" (number or [x, y, z]), "table", "tables" (array of tables). REQUIRED marks a
# field without default.

REQUIRED = object()


def F(kind, default, doc, **options):
    return {"kind": kind, "default": default, "doc": doc, **options}


PRIMITIVES = {
    "sphere": {"radius": F("number", 1.0, "radius", minimum=0, exclusive=True),
               "segments": F("integer", 64, "segments around the axis", minimum=3,
                             maximum=4096),
               "rings": F("integer", 32, "rings from pole to pole", minimum=2, maximum=4096)},
    "icosphere": {"radius": F("number", 1.0, "radius", minimum=0, exclusive=True),
                  "subdivisions": F("integer", 3, "subdivisions of the icosahedron",
                                    minimum=0, maximum=6)},
    "torus": {"major_radius": F("number", 1.0, "radius of the ring", minimum=0, exclusive=True),
              "minor_radius": F("number", 0.3, "radius of the tube", minimum=0, exclusive=True),
              "major_sections": F("integer", 48, "sections around the ring", minimum=3,
                                  maximum=4096),
              "minor_sections": F("integer", 24, "sections around the tube", minimum=3,
                                  maximum=4096)},
    "box": {"extents": F("vec3", [1.0, 1.0, 1.0], "edge lengths along x, y, z",
                         minimum=0, exclusive=True)},
    "plane": {"size": F("number", 2.0, "edge length (a square in the XZ plane facing +Y)",
                        minimum=0, exclusive=True)},
    "cylinder": {"radius": F("number", 0.5, "radius", minimum=0, exclusive=True),
                 "height": F("number", 1.0, "height along z", minimum=0, exclusive=True),
                 "sections": F("integer", 32, "sections around the axis", minimum=3,
                               maximum=4096)},
}

MATERIAL = {
    "diffuse": F("rgb", 0.8, "kd, per channel"),
    "specular": F("rgb", 0.0, "ks, per channel"),
    "shininess": F("number", 32.0, "Phong exponent alpha", minimum=0, maximum=100000),
    "ambient": F("rgb", None, "ka (default: diffuse)"),
    "texture": F("string", None, "image file multiplying kd and ka (needs UVs); RGBA keeps "
                                 "its alpha"),
    "texture_color_space": F("choice", "linear", "the texture's RGB encoding (\"srgb\": "
                             "decoded to linear before filtering)", choices=list(COLOR_SPACES)),
    "filter": F("choice", "trilinear", "texture filtering", choices=list(FILTERS)),
    "max_anisotropy": F("integer", 16, "most taps of the anisotropic filter", minimum=1,
                        maximum=MAX_ANISOTROPY),
    "wrap": F("choice", "repeat", "texture wrap mode outside [0, 1] (both axes)",
              choices=list(WRAPS)),
    "wrap_s": F("choice", None, "wrap mode along u (default: wrap)", choices=list(WRAPS)),
    "wrap_t": F("choice", None, "wrap mode along v (default: wrap)", choices=list(WRAPS)),
    "alpha_mode": F("choice", "opaque", "\"mask\": no surface where the texture's alpha < "
                    "alpha_cutoff", choices=list(ALPHA_MODES)),
    "alpha_cutoff": F("number", 0.5, "alpha threshold of alpha_mode = \"mask\"", minimum=0,
                      maximum=1),
    "normal_texture": F("string", None, "tangent-space normal map image (Phong shading; "
                                        "needs UVs)"),
    "normal_scale": F("number", 1.0, "scale of the normal map's x and y", minimum=-1000,
                      maximum=1000),
}

OBJECT = {
    "mesh": F("string", REQUIRED, "mesh file path, or a primitive: " + ", ".join(PRIMITIVES)),
    "params": F("table", None, "primitive parameters (see the primitives table)", fields=None),
    "name": F("string", None, "label shown by `rasterizer info`"),
    "translate": F("vec3", [0.0, 0.0, 0.0], "translation (applied last)"),
    "rotate": F("vec3", [0.0, 0.0, 0.0], "rotation in degrees about x, then y, then z"),
    "scale": F("scale", 1.0, "uniform or per-axis scale (applied first)", minimum=0,
               exclusive=True),
    "matrix": F("matrix4", None, "4x4 model matrix, rows first (instead of translate, "
                                 "rotate, scale)"),
    "shading": F("choice", "phong", "shading mode", choices=list(SHADING_MODES)),
    "illumination": F("choice", "phong", "specular model", choices=list(ILLUMINATION_MODELS)),
    "two_sided": F("boolean", False, "flip normals toward the viewer before lighting"),
    "cull": F("choice", "none", "skip triangles seen from behind", choices=list(CULL_MODES)),
    "material": F("table", None, "surface reflectance", fields=MATERIAL),
    "spin": F("table", None, "rotation over an animation", fields={
        "axis": F("vec3", [0.0, 1.0, 0.0], "axis through the object's origin"),
        "degrees": F("number", 360.0, "total rotation over all frames")}),
}

LIGHT = {
    "type": F("choice", REQUIRED, "light kind", choices=["point", "directional", "spot"]),
    "position": F("vec3", None, "world position (point and spot lights)"),
    "direction": F("vec3", None, "direction the light travels (directional and spot lights)"),
    "intensity": F("rgb", 1.0, "Il, scalar or RGB"),
    "attenuation": F("vec3", None, "[kc, kl, kq]: intensity / (kc + kl*d + kq*d^2) at "
                                   "distance d (point and spot lights; default [1, 0, 0])"),
    "inner_angle": F("number", None, "spot lights: full strength within this many degrees "
                                     "of the axis (default 0)", minimum=0, maximum=90),
    "outer_angle": F("number", None, "spot lights: no light beyond this many degrees of "
                                     "the axis (default 45)", minimum=0, maximum=90),
    "shadows": F("boolean", False, "cast shadows from this light"),
    "shadow_resolution": F("integer", None, "shadow map size in texels (default 2048; "
                                            "1024 per cube face for point lights)",
                           minimum=16, maximum=16384),
    "pcf_radius": F("integer", 1, "shadow filter radius in texels ((2r+1)^2 taps)",
                    minimum=0, maximum=8),
}

SPEC = {
    "version": F("integer", REQUIRED, "format version; must be 1", minimum=1, maximum=1),
    "render": F("table", None, "image settings", fields={
        "width": F("integer", 800, "image width in pixels", minimum=1, maximum=16384),
        "height": F("integer", 600, "image height in pixels", minimum=1, maximum=16384),
        "background": F("rgb", 0.0, "colour where no surface is visible", maximum=1),
        "output": F("string", None, "output file, relative to the scene file's folder and "
                    "inside it (default: the scene file's name with .png); .png/.jpg "
                    "colour, .npz all buffers, .gif animation"),
        "outputs": F("strings", ["color"], "buffers to write: " + ", ".join(OUTPUTS),
                     choices=list(OUTPUTS)),
        "samples": F("choice", 1, "samples per pixel (multisampling anti-aliasing)",
                     choices=list(SAMPLE_COUNTS)),
        "alpha": F("boolean", False, "write colour as RGBA, alpha = coverage (a .png output)"),
        "output_encoding": F("choice", "linear", "colour bytes as they are, or sRGB-encoded",
                             choices=list(OUTPUT_ENCODINGS)),
    }),
    "camera": F("table", REQUIRED, "the viewpoint", fields={
        "eye": F("vec3", None, "camera position (required unless frame = \"all\")"),
        "target": F("vec3", [0.0, 0.0, 0.0], "point looked at"),
        "up": F("vec3", [0.0, 1.0, 0.0], "up direction"),
        "fov_y": F("number", 45.0, "vertical field of view in degrees", minimum=0,
                   exclusive=True, maximum=179),
        "fx": F("number", None, "focal length in pixels (intrinsics; with fy, cx, cy)"),
        "fy": F("number", None, "focal length in pixels"),
        "cx": F("number", None, "principal point, OpenCV convention"),
        "cy": F("number", None, "principal point, from the top row"),
        "near": F("number", None, "near plane (default 0.01, or fitted with frame = \"all\")",
                  minimum=0, exclusive=True),
        "far": F("number", None, "far plane (default 1000, or fitted)", minimum=0,
                 exclusive=True),
        "projection": F("choice", "perspective", "perspective, or orthographic (parallel; "
                                                 "give camera.height)",
                        choices=["perspective", "orthographic"]),
        "height": F("number", None, "orthographic: world units the image spans vertically",
                    minimum=0, exclusive=True),
        "frame": F("choice", "none", "\"all\": place the camera so every object is in view, "
                                     "looking along eye -> target", choices=["none", "all"]),
    }),
    "ambient": F("rgb", 0.1, "ambient intensity Ia"),
    "lights": F("tables", [], "light sources", fields=LIGHT),
    "objects": F("tables", [], "meshes in the scene, drawn in this order", fields=OBJECT),
    "animation": F("table", None, "render several frames", fields={
        "frames": F("integer", REQUIRED, "number of frames", minimum=1, maximum=100000),
        "orbit_degrees": F("number", 0.0, "camera orbit about orbit_axis through the target, "
                                          "over all frames"),
        "orbit_axis": F("vec3", [0.0, 1.0, 0.0], "axis of the camera orbit"),
        "elevation": F("number", 0.0, "extra elevation of the camera in degrees, raised "
                                      "linearly over the frames"),
        "fps": F("number", 24.0, "frame rate of a .gif output", minimum=0, exclusive=True),
    }),
}


# ----------------------------------------------------------------------------- validation

def _fail(source, path, message):
    raise SceneFileError(f"{source}: {path}: {message}" if path else f"{source}: {message}")


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(v, source, path, field):
    if not _is_number(v):
        _fail(source, path, f"must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        _fail(source, path, f"must be finite, got {v}")
    lo, hi = field.get("minimum"), field.get("maximum")
    if lo is not None:
        if field.get("exclusive") and v <= lo:
            _fail(source, path, f"must be > {lo:g}, got {v:g}")
        if not field.get("exclusive") and v < lo:
            _fail(source, path, f"must be >= {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        _fail(source, path, f"must be <= {hi:g}, got {v:g}")
    return v


def _vector(v, n, source, path, field):
    if not isinstance(v, list) or len(v) != n:
        _fail(source, path, f"must be a list of {n} numbers, got {v!r}")
    return [_number(x, source, f"{path}[{i}]", field) for i, x in enumerate(v)]


def _value(v, field, source, path):
    kind = field["kind"]
    if kind == "integer":
        if not isinstance(v, int) or isinstance(v, bool):
            _fail(source, path, f"must be an integer, got {v!r}")
        _number(v, source, path, field)
        return v
    if kind == "number":
        return _number(v, source, path, field)
    if kind == "boolean":
        if not isinstance(v, bool):
            _fail(source, path, f"must be true or false, got {v!r}")
        return v
    if kind == "string":
        if not isinstance(v, str):
            _fail(source, path, f"must be a string, got {v!r}")
        return v
    if kind == "choice":
        # Type-exact: true is not 1, 4.0 and "4" are not 4.
        if not any(v == c and type(v) is type(c) for c in field["choices"]):
            close = difflib.get_close_matches(str(v), list(map(str, field["choices"])), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            _fail(source, path, f"must be one of {', '.join(map(repr, field['choices']))}, "
                                f"got {v!r}{hint}")
        return v
    if kind == "strings":
        if isinstance(v, str):
            v = [s.strip() for s in v.split(",") if s.strip()]
        if not isinstance(v, list):
            _fail(source, path, f"must be a list of names, got {v!r}")
        for i, s in enumerate(v):
            _value(s, {"kind": "choice", "choices": field["choices"]}, source, f"{path}[{i}]")
        return v
    if kind == "rgb":
        if _is_number(v):
            v = [v] * 3
        rgb = _vector(v, 3, source, path, {})
        if any(c < 0 for c in rgb):
            _fail(source, path, f"every channel must be >= 0, got {rgb}")
        if field.get("maximum") is not None and any(c > field["maximum"] for c in rgb):
            _fail(source, path, f"every channel must be <= {field['maximum']:g}, got {rgb}")
        return rgb
    if kind == "vec3":
        return _vector(v, 3, source, path, field)
    if kind == "scale":
        if _is_number(v):
            return [_number(v, source, path, field)] * 3
        return _vector(v, 3, source, path, field)
    if kind == "matrix4":
        if not isinstance(v, list) or len(v) != 4:
            _fail(source, path, f"must be 4 rows of 4 numbers, got {v!r}")
        return [_vector(row, 4, source, f"{path}[{i}]", {}) for i, row in enumerate(v)]
    if kind == "table":
        return _table(v, field["fields"], source, path)
    if kind == "tables":
        if isinstance(v, dict):
            v = [v]
        if not isinstance(v, list):
            _fail(source, path, f"must be an array of tables, got {v!r}")
        return [_table(item, field["fields"], source, f"{path}[{i}]") for i, item in enumerate(v)]
    raise AssertionError(kind)


def _table(data, fields, source, path):
    """Validate a table against its fields: unknown keys are errors, defaults filled in."""
    if not isinstance(data, dict):
        _fail(source, path, f"must be a table, got {data!r}")
    if fields is None:                  # free-form (primitive params: checked later)
        return dict(data)
    out = {}
    for key, v in data.items():
        sub = f"{path}.{key}" if path else key
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            _fail(source, sub, f"unknown key{hint}")
        out[key] = _value(v, fields[key], source, sub)
    for key, field in fields.items():
        if key not in out:
            if field["default"] is REQUIRED:
                _fail(source, f"{path}.{key}" if path else key, "required key is missing")
            default = field["default"]
            if field["kind"] == "table" and default is None and field.get("fields") \
                    and not any(f["default"] is REQUIRED for f in field["fields"].values()):
                default = {}
            if field["kind"] == "table" and isinstance(default, dict):
                default = _table(default, field["fields"], source,
                                 f"{path}.{key}" if path else key)
            elif default is not None:       # normalise (e.g. a scalar rgb -> 3 channels)
                default = _value(copy.deepcopy(default), field, source, key)
            out[key] = copy.deepcopy(default)
    if fields is OBJECT or fields is MATERIAL:
        out["_given"] = set(data)       # to tell an explicit value from the defaults
    return out


# ----------------------------------------------------------------------------- building

def _resolve(name, base_dir, source, path):
    """Find a file: as given if absolute, else beside the scene file, then in each folder
    of RASTERIZER_MESH_PATH. The error lists every place looked."""
    p = Path(name).expanduser()
    if p.is_absolute():
        candidates = [p]
    else:
        folders = [Path(base_dir)] + [Path(d) for d in
                                      os.environ.get("RASTERIZER_MESH_PATH", "").split(os.pathsep) if d]
        candidates = [folder / p for folder in folders]
    for c in candidates:
        if c.is_file():
            return c
    _fail(source, path, f"file {name!r} not found; looked in: "
                        + ", ".join(str(c) for c in candidates))


def primitive_triangles(kind, p):
    """How many triangles primitive ``kind`` with (validated) parameters ``p`` has, from
    the parameters alone (nothing is built)."""
    if kind == "sphere":
        return 2 * p["segments"] * (p["rings"] - 1)     # pole bands: one triangle per quad
    if kind == "icosphere":
        return 20 * 4 ** p["subdivisions"]
    if kind == "torus":
        return 2 * p["major_sections"] * p["minor_sections"]
    if kind == "cylinder":
        return 4 * p["sections"]
    return {"box": 12, "plane": 2}[kind]


#: What ``info`` and ``validate`` build instead of a large primitive (everything else is
#: validated as for a render; counts come from :func:`primitive_triangles`).
_PREVIEW = {"segments": 64, "rings": 32, "major_sections": 48, "minor_sections": 24,
            "sections": 64}


def _primitive_params(kind, params, source, path):
    """Validated parameters of a primitive and its triangle count; refused (from the
    parameters, before anything is built) beyond ``MAX_PRIMITIVE_TRIANGLES``."""
    p = _table(params or {}, PRIMITIVES[kind], source, f"{path}.params")
    count = primitive_triangles(kind, p)
    if count > MAX_PRIMITIVE_TRIANGLES:
        _fail(source, f"{path}.params", f"{kind} of {count} triangles, more than the "
              f"{MAX_PRIMITIVE_TRIANGLES} one primitive may have; lower its resolution")
    return p, count


def _primitive_key(kind, p):
    return kind, tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                              for k, v in p.items()))


def _primitive(kind, params, source, path, built, preview):
    """(Mesh, triangle count) of a primitive. Identical primitives of one file share one
    Mesh (``built``); ``preview`` builds at most ``_PREVIEW``'s resolution."""
    p, count = _primitive_params(kind, params, source, path)
    if preview:
        p = {k: min(v, _PREVIEW[k]) if k in _PREVIEW else v for k, v in p.items()}
    key = _primitive_key(kind, p)
    if key not in built:
        try:
            built[key] = _make_primitive(kind, p)
        except (ValueError, TypeError) as exc:
            _fail(source, f"{path}.params", str(exc))
    return built[key], count


def _check_build_memory(objects, source):
    """Before building anything: the distinct primitives of a file must fit in memory."""
    counts = {}
    for i, obj in enumerate(objects):
        if obj["mesh"] in PRIMITIVES:
            p, count = _primitive_params(obj["mesh"], obj["params"], source, f"objects[{i}]")
            counts[_primitive_key(obj["mesh"], p)] = count
    total = sum(counts.values())
    try:
        check_memory(total * BUILD_BYTES_PER_TRIANGLE,
                     f"{source}: building its primitives ({total} triangles)")
    except InsufficientMemoryError as exc:
        raise InsufficientMemoryError(str(exc)) from None


def _make_primitive(kind, p):
    import trimesh.creation as tc
    if kind == "sphere":
        # ``rings`` bands from pole to pole, ``segments`` sections around the z axis
        # (trimesh's uv_sphere rounds both up to even numbers and swaps their meaning).
        theta = np.linspace(0.0, np.pi, num=p["rings"] + 1)
        profile = np.column_stack((np.sin(theta), -np.cos(theta))) * p["radius"]
        tm = tc.revolve(profile, sections=p["segments"])
    elif kind == "icosphere":
        tm = tc.icosphere(subdivisions=p["subdivisions"], radius=p["radius"])
    elif kind == "torus":
        tm = tc.torus(p["major_radius"], p["minor_radius"], p["major_sections"],
                      p["minor_sections"])
    elif kind == "box":
        tm = tc.box(extents=p["extents"])
    elif kind == "plane":
        h = p["size"] / 2
        return Mesh([(-h, 0, h), (h, 0, h), (h, 0, -h), (-h, 0, -h)], [[0, 1, 2], [0, 2, 3]],
                    normals=[(0, 1, 0)] * 4, uv=[(0, 0), (1, 0), (1, 1), (0, 1)])
    else:
        tm = tc.cylinder(radius=p["radius"], height=p["height"], sections=p["sections"])
    return Mesh.from_trimesh(tm)


def rotation_xyz(degrees):
    """4x4 rotation: about x, then y, then z (angles in degrees)."""
    ax, ay, az = np.radians(degrees)
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    return m


def axis_rotation(axis, degrees):
    """4x4 rotation by ``degrees`` about a unit ``axis`` through the origin (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    t = np.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)
    return m


def _transform(obj, source, path):
    if obj["matrix"] is not None:
        if any(k in obj["_given"] for k in ("translate", "rotate", "scale")):
            _fail(source, f"{path}.matrix", "give either matrix or translate/rotate/scale, not both")
        m = np.array(obj["matrix"], float)
        if abs(np.linalg.det(m)) < 1e-300:
            _fail(source, f"{path}.matrix", "must be invertible")
        return m
    t = np.eye(4)
    t[:3, 3] = obj["translate"]
    return t @ rotation_xyz(obj["rotate"]) @ np.diag(obj["scale"] + [1.0])


def _build_object(obj, index, base_dir, source, built, preview):
    """(Object, its triangle count)."""
    path = f"objects[{index}]"
    mesh_name = obj["mesh"]
    file_material, file_two_sided = {}, None
    if mesh_name in PRIMITIVES:
        mesh, count = _primitive(mesh_name, obj["params"], source, path, built, preview)
    else:
        if obj["params"]:
            _fail(source, f"{path}.params", f"only primitives take params; {mesh_name!r} is a file")
        file = _resolve(mesh_name, base_dir, source, f"{path}.mesh")
        try:
            from rasterizer.interop import from_trimesh
            mesh, file_material, file_two_sided = from_trimesh(_load_trimesh(file), str(file))
        except (ValueError, TypeError) as exc:
            _fail(source, f"{path}.mesh", str(exc))
        count = mesh.triangle_count
    m = obj["material"]
    # A mesh file's own material (OBJ+MTL colours and texture, glTF base colour and
    # doubleSided) is the default; each key the scene file gives overrides it.
    keys = dict(file_material)
    keys.update({k: m[k] for k in ("diffuse", "specular", "shininess", "ambient", "filter",
                                   "max_anisotropy", "alpha_mode", "alpha_cutoff",
                                   "normal_scale", "texture_color_space")
                 if k in m["_given"] or k not in keys})
    if any(k in m["_given"] for k in ("wrap", "wrap_s", "wrap_t")) or "wrap" not in keys:
        file_wrap = keys.get("wrap", (m["wrap"], m["wrap"]))
        base = (m["wrap"], m["wrap"]) if "wrap" in m["_given"] else file_wrap
        keys["wrap"] = (m["wrap_s"] or base[0], m["wrap_t"] or base[1])
    two_sided = obj["two_sided"] if "two_sided" in obj["_given"] or file_two_sided is None \
        else file_two_sided
    try:
        for key in ("texture", "normal_texture"):
            if m[key] is not None:
                keys[key] = Texture(_resolve(m[key], base_dir, source,
                                             f"{path}.material.{key}"))
        return Object(mesh, Material(**keys), _transform(obj, source, path), obj["shading"],
                      obj["illumination"], two_sided, obj["cull"], obj["name"]), count
    except (ValueError, TypeError) as exc:
        if isinstance(exc, SceneFileError):
            raise
        _fail(source, path, str(exc))


#: Which optional keys each light kind takes.
_LIGHT_KEYS = {"point": ("position", "attenuation"),
               "directional": ("direction",),
               "spot": ("position", "direction", "attenuation", "inner_angle", "outer_angle")}
_REQUIRED_LIGHT_KEYS = {"point": ("position",), "directional": ("direction",),
                        "spot": ("position", "direction")}


def _build_light(light, index, source):
    path = f"lights[{index}]"
    kind = light["type"]
    for key in _REQUIRED_LIGHT_KEYS[kind]:
        if light[key] is None:
            _fail(source, f"{path}.{key}", f"required for a {kind} light")
    for key in ("position", "direction", "attenuation", "inner_angle", "outer_angle"):
        if light[key] is not None and key not in _LIGHT_KEYS[kind]:
            _fail(source, f"{path}.{key}", f"not used by a {kind} light")
    extra = {k: light[k] for k in ("attenuation", "inner_angle", "outer_angle",
                                   "shadow_resolution") if light[k] is not None}
    extra["shadows"], extra["pcf_radius"] = light["shadows"], light["pcf_radius"]
    try:
        if kind == "point":
            return PointLight(light["position"], light["intensity"], **extra)
        if kind == "spot":
            return SpotLight(light["position"], light["direction"], light["intensity"], **extra)
        return DirectionalLight(light["direction"], light["intensity"], **extra)
    except ValueError as exc:
        msg = str(exc)
        for key in ("attenuation", "inner_angle", "outer_angle", "direction"):
            if f".{key}:" in msg:           # "SpotLight.inner_angle: ..." -> that key's path
                _fail(source, f"{path}.{key}", msg.split(": ", 1)[1])
        _fail(source, path, msg)


def _build_camera(cam, objects, width, height, source):
    intr = [cam[k] for k in ("fx", "fy", "cx", "cy")]
    if any(v is not None for v in intr) and not all(v is not None for v in intr):
        missing = [k for k, v in zip(("fx", "fy", "cx", "cy"), intr) if v is None]
        _fail(source, f"camera.{missing[0]}", "intrinsics need all of fx, fy, cx, cy")
    near, far = cam["near"], cam["far"]
    eye, target = cam["eye"], np.array(cam["target"], float)
    if cam["frame"] == "all":
        direction = (np.array(eye, float) - target) if eye is not None else (1.0, 0.7, 1.3)
        if np.linalg.norm(direction) == 0:
            _fail(source, "camera.eye", "must differ from camera.target")
        fov = cam["fov_y"] if intr[1] is None else math.degrees(2 * math.atan(height / 2 / intr[1]))
        pts = world_vertices(objects)
        fitted = Camera.fit(pts, width, height, direction, cam["up"], fov)
        target = (pts.min(0) + pts.max(0)) / 2 if len(pts) else np.zeros(3)
        eye = fitted.eye
        near = near if near is not None else fitted.near
        far = far if far is not None else fitted.far
    elif eye is None:
        _fail(source, "camera.eye", "required unless frame = \"all\"")
    near = 0.01 if near is None else near
    far = 1000.0 if far is None else far
    ortho = cam["projection"] == "orthographic"
    if ortho and cam["height"] is None:
        _fail(source, "camera.height", "required for an orthographic camera")
    if not ortho and cam["height"] is not None:
        _fail(source, "camera.height", "only for camera.projection = \"orthographic\"")
    if ortho and intr[0] is not None:
        _fail(source, "camera.fx", "intrinsics are for perspective cameras")
    try:
        if ortho:
            return Camera.orthographic(eye, target, cam["up"], cam["height"], near, far), target
        look = Camera.look_at(eye, target, cam["up"], cam["fov_y"], near, far)
        if intr[0] is not None:
            return Camera.from_intrinsics(*intr, pose=look.pose, near=near, far=far), target
        return look, target
    except ValueError as exc:
        _fail(source, "camera", str(exc))


def _output_path(raw, base_dir, source, allow_outside):
    """``render.output`` resolved against the scene file's folder; a path that leaves it
    (absolute, or ``..`` past it) is refused: a scene file from elsewhere must not write
    wherever the user can write."""
    base = os.path.abspath(base_dir)
    path = os.path.normpath(os.path.join(base, raw))
    if not allow_outside and os.path.commonpath([base, path]) != base:
        _fail(source, "render.output", f"{raw!r} is outside the scene file's folder "
              f"({base}); pass --allow-outside-paths (scenefile.load(..., "
              "allow_outside_paths=True)) to write there, or use -o/--out-dir")
    return path


class SceneFile:
    """A validated scene file: the Scene, render settings, and animation (if any).

    Attributes
    ----------
    source : str
        The file name used in error messages.
    scene : Scene
        The scene of frame 0.
    width, height : int
    output : str
        Output path: ``render.output`` relative to the scene file's folder, which it may
        not leave (no absolute path, no ``..`` out of it) unless ``allow_outside_paths``.
    outputs : list of str
        Buffers to write (``render_outputs`` are those to render).
    samples : int
        Samples per pixel.
    alpha : bool
        Colour is written as RGBA with alpha = coverage.
    output_encoding : str
        "linear" or "srgb" (``rasterizer.render``'s ``output_encoding``).
    animation : dict or None
    data : dict
        The validated document, defaults filled in.
    triangle_counts : list of int
        Triangles of each object (of a primitive: from its parameters).
    preview : bool
        Primitives were built at a preview resolution (``load(..., preview=True)``, for
        ``info`` and ``validate``): everything is validated and counted, but ``scene``
        is not the one a render uses (and neither is a camera framed to fit it).
    """

    def __init__(self, data, source, base_dir, preview=False, allow_outside_paths=False):
        self.data = data
        self.preview = preview
        self.source = source
        r = data["render"]
        self.width, self.height = r["width"], r["height"]
        self.outputs = r["outputs"] or ["color"]
        self.samples = r["samples"]
        self.alpha = r["alpha"]
        self.output_encoding = r["output_encoding"]
        stem = Path(source).stem if source and source != "<scene>" else "scene"
        self.output = _output_path(r["output"] or f"{stem}.png", base_dir, source,
                                   allow_outside_paths)
        if self.alpha and not self.output.lower().endswith(".png"):
            _fail(source, "render.alpha", "needs a .png output (the image with an alpha "
                  f"channel), got render.output = {self.output!r}")
        self.animation = data["animation"]
        built = {}
        if not preview:
            _check_build_memory(data["objects"], source)
        objects, self.triangle_counts = [], []
        for i, o in enumerate(data["objects"]):
            obj, count = _build_object(o, i, base_dir, source, built, preview)
            objects.append(obj)
            self.triangle_counts.append(count)
        #: Whether some primitive was built below its resolution (``preview``).
        self.reduced = any(c != o.mesh.triangle_count
                           for c, o in zip(self.triangle_counts, objects))
        lights = [_build_light(light, i, source) for i, light in enumerate(data["lights"])]
        camera, self._target = _build_camera(data["camera"], objects, self.width, self.height,
                                             source)
        self.scene = Scene(camera, lights, data["ambient"], objects, r["background"])
        self._base_transforms = [o.transform.copy() for o in objects]

    @property
    def render_outputs(self):
        """The buffers to render: ``outputs``, and coverage for ``alpha``."""
        return list(self.outputs) + (["coverage"] if self.alpha else [])

    @property
    def frame_count(self):
        return 1 if self.animation is None else self.animation["frames"]

    def camera_at(self, k):
        """The camera of frame k: orbited ``k/frames`` of the way about the target."""
        cam = self.scene.camera
        if self.animation is None:
            return cam
        a = self.animation
        frac = k / a["frames"]
        target = np.asarray(self._target, float)
        orbit = axis_rotation(a["orbit_axis"], a["orbit_degrees"] * frac)
        # raise the eye about the camera's own x axis, then orbit
        lift = axis_rotation(cam.pose[:3, 0], -a["elevation"] * frac)
        eye = target + orbit[:3, :3] @ lift[:3, :3] @ (cam.pose[:3, 3] - target)
        up = orbit[:3, :3] @ np.array(self.data["camera"]["up"], float)
        if cam.is_orthographic:
            return Camera.orthographic(eye, target, up, cam.height, cam.near, cam.far)
        look = Camera.look_at(eye, target, up, cam.fov_y_deg or 45.0, cam.near, cam.far)
        if cam.intrinsics is not None:
            return Camera.from_intrinsics(*cam.intrinsics, pose=look.pose, near=cam.near,
                                          far=cam.far)
        return look

    def transforms_at(self, k):
        """Model matrices of frame k (objects with ``spin`` rotate about their origin)."""
        out = []
        for base, obj in zip(self._base_transforms, self.data["objects"]):
            spin = obj["spin"]
            if self.animation is None or "spin" not in obj["_given"]:
                out.append(base)
                continue
            rot = axis_rotation(spin["axis"], spin["degrees"] * k / self.animation["frames"])
            out.append(base @ rot)
        return out

    def scene_at(self, k):
        """The Scene of frame k (camera and object transforms moved; meshes shared)."""
        if self.animation is None:
            return self.scene
        objects = []
        for obj, m in zip(self.scene.objects, self.transforms_at(k)):
            objects.append(Object(obj.mesh, obj.material, m, obj.shading, obj.illumination,
                                  obj.two_sided, obj.cull, obj.name))
        s = self.scene
        return Scene(self.camera_at(k), s.lights, s.ambient, objects, s.background)


def parse(data, source="<scene>", base_dir=".", preview=False, allow_outside_paths=False):
    """Validate a decoded document (dict) and build a :class:`SceneFile` (outputs resolve
    against ``base_dir``)."""
    return SceneFile(_table(data, SPEC, source, ""), source, base_dir, preview,
                     allow_outside_paths)


def read(path):
    """Decode a TOML or JSON scene file into a dict (syntax errors name line and column)."""
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneFileError(f"{source}: file not found") from None
    except OSError as exc:
        raise SceneFileError(f"{source}: cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneFileError(f"{source}: not UTF-8 text") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneFileError(f"{source}: JSON syntax error: {exc.msg} "
                                 f"(at line {exc.lineno}, column {exc.colno})") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneFileError(f"{source}: TOML syntax error: {exc}") from None
    if not isinstance(data, dict):
        raise SceneFileError(f"{source}: the document must be a table")
    return data


def apply_override(data, assignment, source="<scene>"):
    """Apply one ``key.path=value`` override (value in TOML syntax, or a bare string) to a
    decoded document in place. Array elements: ``objects[1].shading=flat``."""
    if "=" not in assignment:
        raise SceneFileError(f"--set {assignment!r}: expected key.path=value")
    key, text = assignment.split("=", 1)
    key = key.strip()
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    parts = []
    for part in key.split("."):
        name, _, rest = part.partition("[")
        if not name:
            raise SceneFileError(f"--set {assignment!r}: bad key path {key!r}")
        parts.append(name)
        while rest:
            idx, _, rest = rest.partition("]")
            if not idx.isdigit():
                raise SceneFileError(f"--set {assignment!r}: bad index in {key!r}")
            parts.append(int(idx))
            rest = rest.lstrip("[")
    node = data
    for here, nxt in zip(parts[:-1], parts[1:]):
        if isinstance(here, int):
            if not isinstance(node, list) or here >= len(node):
                raise SceneFileError(f"{source}: --set {key}: no element [{here}]")
            node = node[here]
        else:
            if not isinstance(node, dict):
                raise SceneFileError(f"{source}: --set {key}: {here!r} is not inside a table")
            node = node.setdefault(here, [] if isinstance(nxt, int) else {})
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SceneFileError(f"{source}: --set {key}: no element [{last}]")
    elif not isinstance(node, dict):
        raise SceneFileError(f"{source}: --set {key}: not a table")
    node[last] = value
    return data


def load(path, overrides=(), preview=False, allow_outside_paths=False):
    """Read, override and validate a scene file -> :class:`SceneFile`. ``preview``
    builds primitives at a low resolution (see ``SceneFile.preview``): what ``info`` and
    ``validate`` use, so a file of huge primitives is checked without building them.
    ``allow_outside_paths`` lets ``render.output`` leave the scene file's folder."""
    data = read(path)
    for assignment in overrides:
        apply_override(data, assignment, str(path))
    return parse(data, str(path), Path(path).resolve().parent, preview, allow_outside_paths)


# ----------------------------------------------------------------------------- JSON Schema

def _bounded(field):
    """JSON Schema bounds of a number field (as ``_number`` enforces them)."""
    s = {"type": "number"}
    if field.get("minimum") is not None:
        s["exclusiveMinimum" if field.get("exclusive") else "minimum"] = field["minimum"]
    if field.get("maximum") is not None:
        s["maximum"] = field["maximum"]
    return s


def _names_pattern(choices):
    """A comma-separated string of the choices (how ``strings`` fields may be written,
    as on the command line): names separated by commas, blanks and empty items ignored."""
    names = "(?:" + "|".join(map(re.escape, choices)) + ")"
    return rf"^[\s,]*(?:{names}(?:\s*,[\s,]*{names})*)?[\s,]*$"


def _schema_of(field, defs, name):
    """The JSON Schema of field ``name`` (array-of-table schemas go to ``defs``, once): exactly the forms ``_value`` accepts (JSON Schema
    cannot tell 4.0 from 4, which the loader refuses where it wants an integer)."""
    kind = field["kind"]
    if kind == "integer":
        s = {**_bounded(field), "type": "integer"}
    elif kind == "number":
        s = _bounded(field)
    elif kind == "boolean":
        s = {"type": "boolean"}
    elif kind == "string":
        s = {"type": "string"}
    elif kind == "choice":
        s = {"enum": field["choices"]}
    elif kind == "strings":
        s = {"oneOf": [{"type": "array", "items": {"enum": field["choices"]}},
                       {"type": "string", "pattern": _names_pattern(field["choices"])}]}
    elif kind == "rgb":
        channel = _bounded({"minimum": 0, "maximum": field.get("maximum")})
        s = {"oneOf": [channel, {"type": "array", "items": channel, "minItems": 3,
                                 "maxItems": 3}]}
    elif kind in ("vec3", "scale"):
        number = _bounded(field)
        vec = {"type": "array", "items": number, "minItems": 3, "maxItems": 3}
        s = {"oneOf": [number, vec]} if kind == "scale" else vec
    elif kind == "matrix4":
        row = {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}
        s = {"type": "array", "items": row, "minItems": 4, "maxItems": 4}
    elif kind == "table":
        s = _schema_table(field["fields"], defs) if field["fields"] else {"type": "object"}
    else:                                       # tables: an array, or a single table
        defs[name] = _schema_table(field["fields"], defs)
        table = {"$ref": f"#/$defs/{name}"}
        s = {"oneOf": [{"type": "array", "items": table}, table]}
    s["description"] = field["doc"]
    if field["default"] is not REQUIRED and field["default"] is not None:
        s["default"] = field["default"]
    return s


def _schema_table(fields, defs):
    return {"type": "object", "additionalProperties": False,
            "properties": {k: _schema_of(f, defs, k) for k, f in fields.items()},
            "required": [k for k, f in fields.items() if f["default"] is REQUIRED]}


def schema():
    """The JSON Schema (draft 2020-12) of scene files, as a dict."""
    defs = {}
    s = _schema_table(SPEC, defs)
    s.update({"$schema": "https://json-schema.org/draft/2020-12/schema", "$defs": defs,
                "title": "rasterizer scene file, version 1"})
    return s


def _default_text(field):
    d = field["default"]
    if d is REQUIRED:
        return "required"
    if d is None or d == {} or d == []:
        return "-"
    return f"`{json.dumps(d)}`"


def reference_markdown():
    """The key reference (Markdown tables) of scene files, generated from SPEC."""
    lines = ["| key | type | default | meaning |", "| --- | --- | --- | --- |"]

    def walk(fields, prefix):
        for key, field in fields.items():
            name = f"{prefix}{key}"
            kind = field["kind"]
            if kind == "choice":
                kind = " \\| ".join(json.dumps(c) for c in field["choices"])
            elif kind == "tables":
                kind = "array of tables"
            lines.append(f"| `{name}` | {kind} | {_default_text(field)} | {field['doc']} |")
            if field["kind"] in ("table", "tables") and field.get("fields"):
                walk(field["fields"], f"{name}[]." if field["kind"] == "tables" else f"{name}.")

    walk(SPEC, "")
    lines += ["", "Primitives (`mesh = \"<name>\"`, parameters in `params`; at most "
              f"{MAX_PRIMITIVE_TRIANGLES:,} triangles each, counted from the parameters "
              "before anything is built: a sphere has 2 x segments x (rings - 1), a torus "
              "2 x major x minor sections, a cylinder 4 x sections, an icosphere 20 x "
              "4^subdivisions; identical primitives in one file share one mesh; `info` and "
              "`validate` count them without building them at full resolution):", "",
              "| primitive | parameter | default | meaning |", "| --- | --- | --- | --- |"]
    for prim, fields in PRIMITIVES.items():
        for key, field in fields.items():
            lines.append(f"| `{prim}` | `{key}` | {_default_text(field)} | {field['doc']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    import sys
    if sys.argv[1:] == ["--markdown"]:
        print(reference_markdown(), end="")
    else:
        print(json.dumps(schema(), indent=2))
