"""Scene files: parsing, every error kind, overrides, path resolution, schema and docs."""

import copy
import json
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rasterizer as rz
from conftest import MESH_DIR
from rasterizer import scenefile
from rasterizer.scenefile import SceneFileError

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "scenes").glob("*.toml"))

BASE = """
version = 1
[render]
width = 64
height = 48
[camera]
eye = [0, 1, 4]
[[lights]]
type = "point"
position = [3, 4, 5]
[[objects]]
mesh = "icosphere"
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def load_text(tmp_path, text, name="s.toml", overrides=()):
    return scenefile.load(write(tmp_path, text, name), overrides)


def error_of(tmp_path, text, name="s.toml", overrides=()):
    with pytest.raises(SceneFileError) as info:
        load_text(tmp_path, text, name, overrides)
    return str(info.value)


# ----------------------------------------------------------------------------- parsing

def test_minimal_scene_builds_with_defaults(tmp_path):
    sf = load_text(tmp_path, BASE)
    assert (sf.width, sf.height, sf.outputs, sf.output) == (64, 48, ["color"], str(tmp_path / "s.png"))
    obj = sf.scene.objects[0]
    assert obj.shading == "phong" and obj.cull == "none" and not obj.two_sided
    np.testing.assert_allclose(obj.material.diffuse, [0.8] * 3)
    np.testing.assert_allclose(sf.scene.ambient, [0.1] * 3)
    np.testing.assert_allclose(sf.scene.camera.eye, [0, 1, 4])
    assert sf.frame_count == 1


def test_spot_lights_and_attenuation(tmp_path):
    doc = BASE.replace('type = "point"\nposition = [3, 4, 5]',
                       'type = "spot"\nposition = [3, 4, 5]\ndirection = [-3, -4, -5]\n'
                       'inner_angle = 5\nouter_angle = 25\nattenuation = [1, 0.1, 0.01]')
    assert doc != BASE
    light = load_text(tmp_path, doc).scene.lights[0]
    assert isinstance(light, rz.SpotLight)
    assert (light.inner_angle, light.outer_angle) == (5.0, 25.0)
    np.testing.assert_array_equal(light.attenuation, [1, 0.1, 0.01])
    np.testing.assert_allclose(light.direction, -np.array([3, 4, 5]) / np.sqrt(50))


def test_orthographic_camera(tmp_path):
    sf = load_text(tmp_path, BASE.replace("eye = [0, 1, 4]",
                                          'eye = [0, 1, 4]\nprojection = "orthographic"\n'
                                          "height = 2.5"))
    cam = sf.scene.camera
    assert cam.is_orthographic and cam.height == 2.5
    np.testing.assert_allclose(cam.eye, [0, 1, 4])


def test_transform_order_is_translate_rotate_scale(tmp_path):
    sf = load_text(tmp_path, BASE + 'translate = [1, 2, 3]\nrotate = [0, 90, 0]\nscale = 2\n')
    m = sf.scene.objects[0].transform
    # the point (1, 0, 0): scaled to (2, 0, 0), turned 90 deg about y to (0, 0, -2), moved
    np.testing.assert_allclose(m @ [1, 0, 0, 1], [1, 2, 1, 1], atol=1e-12)


def test_json_scene_is_accepted(tmp_path):
    data = {"version": 1, "camera": {"eye": [0, 0, 3]},
            "objects": [{"mesh": "box", "params": {"extents": [1, 2, 3]}}]}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    sf = scenefile.load(path)
    np.testing.assert_allclose(np.ptp(sf.scene.objects[0].mesh.vertices, axis=0), [1, 2, 3])


def test_intrinsics_camera(tmp_path):
    sf = load_text(tmp_path, BASE.replace("eye = [0, 1, 4]",
                                          "eye = [0, 0, 4]\nfx = 50\nfy = 50\ncx = 31.5\ncy = 23.5"))
    assert sf.scene.camera.intrinsics == (50.0, 50.0, 31.5, 23.5)


def test_frame_all_fits_every_object_in_view(tmp_path):
    text = BASE.replace("eye = [0, 1, 4]", 'eye = [0, 0, 1]\nframe = "all"') + \
        'translate = [30, 0, 0]\n[[objects]]\nmesh = "box"\ntranslate = [-30, 5, 0]\n'
    sf = load_text(tmp_path, text)
    frame = rz.render(sf.scene, sf.width, sf.height)
    assert set(np.unique(frame.object_id)) == {-1, 0, 1}
    assert not np.any(frame.object_id[[0, -1], :] >= 0)          # a margin all round
    assert not np.any(frame.object_id[:, [0, -1]] >= 0)


# ----------------------------------------------------------------------------- errors

@pytest.mark.parametrize("edit,message", [
    (("[[objects]]\nmesh", "[[objects]]\nmaterail = {}\nmesh"),
     "s.toml: objects[0].materail: unknown key; did you mean 'material'?"),
    (('mesh = "icosphere"', 'mesh = "icosphere"\n[objects.material]\nshininess = -3'),
     "s.toml: objects[0].material.shininess: must be >= 0, got -3"),
    (("width = 64", 'width = "wide"'), "s.toml: render.width: must be an integer, got 'wide'"),
    (("width = 64", "width = 0"), "s.toml: render.width: must be >= 1, got 0"),
    (("version = 1", "version = 2"), "s.toml: version: must be <= 1, got 2"),
    (("version = 1", ""), "s.toml: version: required key is missing"),
    (('mesh = "icosphere"', 'mesh = "icosphere"\nshading = "phog"'),
     "s.toml: objects[0].shading: must be one of 'unlit', 'flat', 'gouraud', 'phong', "
     "got 'phog'; did you mean 'phong'?"),
    (('position = [3, 4, 5]', 'position = [3, 4]'),
     r"s.toml: lights[0].position: must be a list of 3 numbers, got [3, 4]"),
    (('position = [3, 4, 5]', 'direction = [0, -1, 0]'),
     "s.toml: lights[0].position: required for a point light"),
    (("eye = [0, 1, 4]", "target = [0, 0, 0]"),
     's.toml: camera.eye: required unless frame = "all"'),
    (("eye = [0, 1, 4]", "eye = [0, 0, 0]"), "s.toml: camera: Camera.target: must differ from eye"),
    (("eye = [0, 1, 4]", "eye = [0, 1, 4]\nfx = 10"),
     "s.toml: camera.fy: intrinsics need all of fx, fy, cx, cy"),
    (('mesh = "icosphere"', 'mesh = "icosphere"\nscale = 2\nmatrix = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]'),
     "s.toml: objects[0].matrix: give either matrix or translate/rotate/scale, not both"),
    (('mesh = "icosphere"', 'mesh = "icosphere"\nparams = { subdivisions = 40 }'),
     "s.toml: objects[0].params.subdivisions: must be <= 6, got 40"),
    (('mesh = "icosphere"', 'mesh = "icosphere"\nparams = { radius = 1, segments = 3 }'),
     "s.toml: objects[0].params.segments: unknown key"),
    (("width = 64", "width = 64\nbackground = [0, 0, 2]"),
     r"s.toml: render.background: every channel must be <= 1, got [0.0, 0.0, 2.0]"),
    (("width = 64", 'width = 64\noutputs = ["color", "albedo"]'),
     "s.toml: render.outputs[1]: must be one of 'color', 'depth'"),
    (('position = [3, 4, 5]', 'position = [3, 4, 5]\nattenuation = [1, -0.5, 0]'),
     r"s.toml: lights[0].attenuation: must be >= 0 and not all 0, got [1.0, -0.5, 0.0]"),
    (('position = [3, 4, 5]', 'position = [3, 4, 5]\ninner_angle = 10'),
     "s.toml: lights[0].inner_angle: not used by a point light"),
    (('type = "point"\nposition = [3, 4, 5]',
      'type = "spot"\nposition = [3, 4, 5]\ndirection = [0, -1, 0]\ninner_angle = 40\n'
      'outer_angle = 30'),
     "s.toml: lights[0].inner_angle: must be <= outer_angle (30), got 40"),
    (('type = "point"\nposition = [3, 4, 5]', 'type = "spot"\nposition = [3, 4, 5]'),
     "s.toml: lights[0].direction: required for a spot light"),
    (("eye = [0, 1, 4]", 'eye = [0, 1, 4]\nprojection = "orthographic"'),
     "s.toml: camera.height: required for an orthographic camera"),
    (("eye = [0, 1, 4]", "eye = [0, 1, 4]\nheight = 3"),
     's.toml: camera.height: only for camera.projection = "orthographic"'),
    (("width = 64", "width = 64\nsamples = 3"),
     "s.toml: render.samples: must be one of 1, 2, 4, 8, 16, got 3"),
    (("width = 64", 'width = 64\nsamples = "4"'),
     "s.toml: render.samples: must be one of 1, 2, 4, 8, 16, got '4'"),
    (("width = 64", "width = 64\nsamples = 4.0"),
     "s.toml: render.samples: must be one of 1, 2, 4, 8, 16, got 4.0"),
    (("width = 64", "width = 64\nsamples = true"),
     "s.toml: render.samples: must be one of 1, 2, 4, 8, 16, got True"),
    (("width = 64", 'width = 64\nalpha = true\noutput = "x.jpg"'),
     "s.toml: render.alpha: needs a .png output"),
])
def test_each_error_names_file_key_and_problem(tmp_path, edit, message):
    old, new = edit
    assert old in BASE
    assert message in error_of(tmp_path, BASE.replace(old, new, 1))


def test_toml_syntax_error_reports_line_and_column(tmp_path):
    msg = error_of(tmp_path, "version = 1\n[camera]\neye = [0, 1 2]\n")
    assert msg.endswith("s.toml: TOML syntax error: Unclosed array (at line 3, column 13)")


def test_json_syntax_error_reports_line_and_column(tmp_path):
    path = tmp_path / "s.json"
    path.write_text('{\n  "version": 1,\n  "camera": {"eye": [0, 0, 3],}\n}')
    with pytest.raises(SceneFileError, match=r"s.json: JSON syntax error: .*\(at line 3, column \d+\)"):
        scenefile.load(path)


def test_missing_mesh_lists_where_it_looked(tmp_path, monkeypatch):
    extra = tmp_path / "library"
    extra.mkdir()
    monkeypatch.setenv("RASTERIZER_MESH_PATH", str(extra))
    msg = error_of(tmp_path, BASE.replace('mesh = "icosphere"', 'mesh = "nothing.obj"'))
    assert "s.toml: objects[0].mesh: file 'nothing.obj' not found; looked in: " in msg
    assert str(tmp_path / "nothing.obj") in msg and str(extra / "nothing.obj") in msg


def test_missing_scene_file():
    with pytest.raises(SceneFileError, match="no/such.toml: file not found"):
        scenefile.load("no/such.toml")


# ----------------------------------------------------------------------------- paths

def test_relative_paths_resolve_beside_the_file_then_on_the_mesh_path(tmp_path, monkeypatch):
    import trimesh
    (tmp_path / "sub").mkdir()
    lib = tmp_path / "lib"
    lib.mkdir()
    trimesh.creation.box().export(lib / "cube.obj")
    text = BASE.replace('mesh = "icosphere"', 'mesh = "cube.obj"')
    with pytest.raises(SceneFileError, match="cube.obj' not found"):
        load_text(tmp_path / "sub", text)
    monkeypatch.setenv("RASTERIZER_MESH_PATH", f"{tmp_path / 'nowhere'}{__import__('os').pathsep}{lib}")
    assert load_text(tmp_path / "sub", text).scene.objects[0].mesh.triangle_count == 12
    # beside the scene file wins over the mesh path
    trimesh.creation.icosphere(1).export(tmp_path / "sub" / "cube.obj")
    assert load_text(tmp_path / "sub", text).scene.objects[0].mesh.triangle_count == 80


# ----------------------------------------------------------------------------- overrides

def test_overrides_set_any_key_including_array_elements(tmp_path):
    sf = load_text(tmp_path, BASE, overrides=[
        "render.width=100", "objects[0].shading=flat", "objects[0].material.diffuse=[1, 0, 0]",
        "lights[0].intensity=0.5", 'render.output="x/y.png"', "camera.fov_y=30.5"])
    assert sf.width == 100 and sf.output == str(tmp_path / "x" / "y.png")
    assert sf.scene.objects[0].shading == "flat"
    np.testing.assert_allclose(sf.scene.objects[0].material.diffuse, [1, 0, 0])
    np.testing.assert_allclose(sf.scene.lights[0].intensity, [0.5] * 3)
    assert sf.scene.camera.fov_y_deg == 30.5


def test_bad_overrides(tmp_path):
    assert "--set objects[3].shading: no element [3]" in error_of(
        tmp_path, BASE, overrides=["objects[3].shading=flat"])
    assert "render.width: must be >= 1, got -5" in error_of(
        tmp_path, BASE, overrides=["render.width=-5"])
    with pytest.raises(SceneFileError, match="expected key.path=value"):
        load_text(tmp_path, BASE, overrides=["render.width"])


# ----------------------------------------------------------------------------- animation

def test_animation_frame_k_is_the_orbit_camera_k(tmp_path):
    text = BASE + '[objects.spin]\naxis = [0, 0, 1]\ndegrees = 90\n' + \
        "[animation]\nframes = 4\norbit_degrees = 180\n"
    sf = load_text(tmp_path, text)
    assert sf.frame_count == 4
    cam2 = sf.camera_at(2)
    # half way: 90 degrees about +y through the target (0, 0, 0): (0, 1, 4) -> (4, 1, 0)
    np.testing.assert_allclose(cam2.eye, [4, 1, 0], atol=1e-9)
    # and half of the 90 degree spin about z
    np.testing.assert_allclose(sf.transforms_at(2)[0][:3, :3] @ [1, 0, 0],
                               [np.sqrt(0.5), np.sqrt(0.5), 0], atol=1e-9)
    direct = rz.render(rz.Scene(cam2, sf.scene.lights, sf.scene.ambient,
                                [rz.Object(sf.scene.objects[0].mesh,
                                           sf.scene.objects[0].material,
                                           sf.transforms_at(2)[0])],
                                sf.scene.background), 64, 48)
    assert rz.render(sf.scene_at(2), 64, 48) == direct


# ----------------------------------------------------------------------------- schema, docs

def test_committed_schema_and_reference_are_current():
    assert json.loads((ROOT / "rasterizer" / "scene.schema.json").read_text()) == scenefile.schema()
    assert scenefile.reference_markdown() in (ROOT / "docs" / "scene-files.md").read_text()


def _schema_validator():
    import jsonschema
    return jsonschema.Draft202012Validator(scenefile.schema())


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_schema_validates_every_example_scene(path):
    errors = [e.message for e in _schema_validator().iter_errors(scenefile.read(path))]
    assert errors == []


def test_schema_takes_the_forms_the_loader_takes_and_its_bounds():
    v = _schema_validator()
    base = {"version": 1, "camera": {"eye": [0, 1, 4]}, "objects": [{"mesh": "box"}]}
    good = [{"render": {"outputs": "color, depth,normal"}},       # a comma-separated string
            {"lights": {"type": "point", "position": [1, 2, 3]}},  # one table, not an array
            {"objects": {"mesh": "box"}}, {"render": {"background": 1}}]
    bad = [{"render": {"background": 1.5}},                        # loader: <= 1
           {"render": {"outputs": "color,depht"}}, {"render": {"outputs": "colordepth"}},
           {"objects": [{"mesh": "box", "params": {}, "scale": 0}]},
           {"render": {"width": 0}}, {"lights": [{"type": "sun"}]}]
    for extra in good:
        assert v.is_valid({**base, **extra}), extra
        scenefile.parse({**base, **extra}, preview=True)
    for extra in bad:
        assert not v.is_valid({**base, **extra}), extra
        with pytest.raises(SceneFileError):
            scenefile.parse({**base, **extra}, preview=True)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_every_example_scene_loads_and_renders(path, monkeypatch):
    text = path.read_text()
    if ".obj" in text:
        if not MESH_DIR.exists():
            pytest.skip(f"{path.name} needs ../shared/meshes ({MESH_DIR} absent)")
        monkeypatch.setenv("RASTERIZER_MESH_PATH", str(MESH_DIR))
    sf = scenefile.load(path, ["render.width=96", "render.height=64"])
    for k in range(0, sf.frame_count, max(1, sf.frame_count // 3)):
        frame = rz.render(sf.scene_at(k), 96, 64)
        covered = frame.object_id >= 0
        assert covered.any() and not covered.all(), f"{path.name} frame {k}"
        assert len(np.unique(frame.color[covered].reshape(-1, 3), axis=0)) > 5


# ----------------------------------------------------------------------------- fuzz

keys = st.sampled_from(["version", "render", "camera", "objects", "lights", "ambient", "mesh",
                        "eye", "width", "height", "material", "shininess", "type", "params",
                        "radius", "subdivisions", "animation", "frames", "spin", "matrix",
                        "scale", "outputs", "position", "direction", "fx", "frame", "x"])
leaves = (st.integers(-5, 5) | st.floats(allow_nan=True) | st.booleans()
          | st.sampled_from(["icosphere", "box", "point", "directional", "all", "phong", "x.obj"])
          | st.text(max_size=5))
values = st.recursive(leaves, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(keys, inner, max_size=5), max_leaves=25)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.dictionaries(keys, values, max_size=6), version=st.booleans())
def test_fuzz_documents_raise_only_scene_file_errors(doc, version, tmp_path_factory):
    if version:
        doc["version"] = 1
    try:
        scenefile.parse(doc, "fuzz.toml", tmp_path_factory.getbasetemp())
    except SceneFileError as exc:
        assert str(exc).startswith("fuzz.toml: ")


_PATHS = [("render", "width"), ("render", "background"), ("render", "outputs"),
          ("render", "samples"), ("render", "alpha"), ("camera", "eye"), ("camera", "fov_y"),
          ("camera", "frame"), ("ambient",), ("lights",), ("lights", 0), ("lights", 0, "intensity"),
          ("lights", 0, "type"), ("objects",), ("objects", 0, "material", "diffuse"),
          ("objects", 0, "scale"), ("objects", 0, "translate"), ("objects", 0, "shading"),
          ("objects", 0, "material", "shininess"), ("version",)]
_VALUES = (st.integers(-3, 70) | st.floats(-2, 100, allow_nan=False) | st.booleans()
           | st.sampled_from(["color", "color, depth", "depht", "all", "phong", "point", "",
                              "flat"])
           | st.lists(st.floats(-1, 3, allow_nan=False) | st.integers(0, 2), max_size=4)
           | st.sampled_from([{"type": "point", "position": [1, 2, 3]}, {"mesh": "box"},
                              {"type": "directional", "direction": [0, -1, 0]}, {}]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(_PATHS), value=_VALUES)
def test_fuzz_what_the_loader_accepts_the_schema_accepts(path, value):
    """One field of a valid document replaced by a random value: whatever the loader
    accepts, the real JSON Schema validator accepts (the loader also checks what a schema
    cannot: per light kind keys, files, camera geometry)."""
    doc = {"version": 1, "render": {"width": 32, "height": 24}, "camera": {"eye": [0, 1, 4]},
           "lights": [{"type": "point", "position": [3, 4, 5]}],
           "objects": [{"mesh": "icosphere", "material": {}}]}
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        scenefile.parse(copy.deepcopy(doc), "fuzz.toml", preview=True)
    except SceneFileError:
        return
    errors = [e.message for e in _schema_validator().iter_errors(doc)]
    assert errors == [], (path, value)


@settings(max_examples=200, deadline=None)
@given(text=st.text(alphabet=st.sampled_from(list('[]{}=".,\n 0123456789abcdeflmnorstuvwxy_')),
                    max_size=80))
def test_fuzz_text_raises_only_scene_file_errors(text, tmp_path_factory):
    path = tmp_path_factory.getbasetemp() / "fuzz.toml"
    path.write_text(text)
    try:
        scenefile.load(path)
    except SceneFileError as exc:
        assert str(exc).startswith(str(path))


# ----------------------------------------------------------------------------- primitive budget

HUGE = BASE.replace('mesh = "icosphere"', 'mesh = "sphere"\nparams = { segments = 4096, rings = 4096 }')


def test_a_primitive_beyond_the_triangle_budget_is_refused_before_it_is_built(tmp_path):
    # Was: 67M triangles built, 19.9 GB, for info and validate as much as for render.
    message = error_of(tmp_path, HUGE)
    assert message.endswith("s.toml: objects[0].params: sphere of 33546240 triangles, more "
                            "than the 4200000 one primitive may have; lower its resolution")
    with pytest.raises(SceneFileError, match="sphere of 33546240 triangles"):
        scenefile.load(tmp_path / "s.toml", preview=True)


def test_primitive_counts_come_from_parameters_and_match_the_built_meshes(tmp_path):
    cases = {"sphere": "{ segments = 7, rings = 5 }", "torus": "{ major_sections = 5, "
             "minor_sections = 9 }", "cylinder": "{ sections = 11 }",
             "icosphere": "{ subdivisions = 2 }", "box": "{}", "plane": "{}"}
    for kind, params in cases.items():
        sf = load_text(tmp_path, BASE.replace('mesh = "icosphere"',
                                              f'mesh = "{kind}"\nparams = {params}'))
        assert sf.triangle_counts == [sf.scene.objects[0].mesh.triangle_count], kind
    assert sf.triangle_counts == [2]


def test_sphere_segments_go_around_the_axis_and_rings_from_pole_to_pole(tmp_path):
    sf = load_text(tmp_path, BASE.replace('mesh = "icosphere"',
                                          'mesh = "sphere"\nparams = { segments = 12, rings = 6 }'))
    v = sf.scene.objects[0].mesh.vertices.astype(np.float64)
    assert len(np.unique(np.round(v[:, 2], 5))) == 7                 # 6 bands: 7 latitudes
    ring = v[np.abs(v[:, 2]) < 1e-6]                                 # the equator
    angles = np.unique(np.round(np.degrees(np.arctan2(ring[:, 1], ring[:, 0])) % 360, 3))
    np.testing.assert_allclose(angles, np.arange(0, 360, 30), atol=1e-3)
    assert sf.triangle_counts == [2 * 12 * 5]


def test_preview_validates_and_counts_without_building_at_full_resolution(tmp_path):
    text = BASE.replace('mesh = "icosphere"', 'mesh = "sphere"\nparams = { segments = 1024, '
                        'rings = 512 }\n[[objects]]\nmesh = "sphere"\nparams = { segments = '
                        '1024, rings = 512 }\ntranslate = [3, 0, 0]')
    preview = scenefile.load(write(tmp_path, text), preview=True)
    assert preview.triangle_counts == [2 * 1024 * 511] * 2 and preview.reduced
    assert preview.scene.objects[0].mesh.triangle_count == 2 * 64 * 31      # the preview
    full = scenefile.load(tmp_path / "s.toml")
    assert full.triangle_counts == preview.triangle_counts and not full.reduced
    assert full.scene.objects[0].mesh.triangle_count == 2 * 1024 * 511
    # Identical primitives of one file share one mesh (the transforms differ).
    assert full.scene.objects[0].mesh is full.scene.objects[1].mesh
    # A bad value elsewhere is still found in preview mode.
    with pytest.raises(SceneFileError, match=r"s\.toml: render\.width"):
        scenefile.load(write(tmp_path, text.replace("width = 64", "width = 0")), preview=True)


# ----------------------------------------------------------------------------- output paths

@pytest.mark.parametrize("output", ["../../x.png", "/tmp/x.png", "a/../../x.png"])
def test_an_output_outside_the_scene_files_folder_is_refused(tmp_path, output):
    # Was written wherever the user could write (an untrusted scene file's choice).
    (tmp_path / "scenes").mkdir()
    text = BASE.replace("height = 48", f'height = 48\noutput = "{output}"')
    path = write(tmp_path / "scenes", text)
    with pytest.raises(SceneFileError, match=r"s\.toml: render\.output: '.*x\.png' is outside "
                       r"the scene file's folder .*; pass --allow-outside-paths"):
        scenefile.load(path)
    allowed = scenefile.load(path, allow_outside_paths=True)
    assert allowed.output == os.path.normpath(os.path.join(tmp_path / "scenes", output))


def test_outputs_resolve_beside_the_scene_file_not_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "scenes").mkdir()
    monkeypatch.chdir(tmp_path)
    text = BASE.replace("height = 48", 'height = 48\noutput = "renders/a/../out.png"')
    sf = scenefile.load(write(tmp_path / "scenes", text))
    assert sf.output == str(tmp_path / "scenes" / "renders" / "out.png")


# ----------------------------------------------------------------------------- textures

def test_texture_settings_and_output_encoding(tmp_path):
    import imageio.v3 as iio
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[..., 3] = 255
    iio.imwrite(tmp_path / "leaf.png", rgba)
    iio.imwrite(tmp_path / "bumps.png", np.full((4, 4, 3), (128, 128, 255), np.uint8))
    quad = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n" \
        "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"
    (tmp_path / "quad.obj").write_text(quad)
    sf = load_text(tmp_path, BASE.replace('mesh = "icosphere"', 'mesh = "quad.obj"') + """
[objects.material]
texture = "leaf.png"
texture_color_space = "srgb"
filter = "anisotropic"
max_anisotropy = 8
wrap = "clamp"
wrap_t = "mirror"
alpha_mode = "mask"
alpha_cutoff = 0.25
normal_texture = "bumps.png"
normal_scale = 2.0
""", overrides=["render.output_encoding=srgb"])
    mat = sf.scene.objects[0].material
    assert (mat.filter, mat.max_anisotropy, mat.wrap) == ("anisotropic", 8, ("clamp", "mirror"))
    assert (mat.alpha_mode, mat.alpha_cutoff, mat.normal_scale) == ("mask", 0.25, 2.0)
    assert mat.texture_color_space == "srgb" and mat.texture.has_alpha is False
    assert mat.normal_texture.image.shape == (4, 4, 3)
    assert sf.output_encoding == "srgb"
    defaults = load_text(tmp_path, BASE).scene.objects[0].material
    assert (defaults.filter, defaults.wrap, defaults.alpha_mode) == \
        ("trilinear", ("repeat", "repeat"), "opaque")


@pytest.mark.parametrize("override,message", [
    ("objects[0].material.filter=cubic", "objects[0].material.filter: must be one of "
                                         "'nearest', 'bilinear', 'trilinear', 'anisotropic'"),
    ("objects[0].material.wrap_s=border", "objects[0].material.wrap_s: must be one of"),
    ("objects[0].material.max_anisotropy=17", "objects[0].material.max_anisotropy: must be "
                                              "<= 16, got 17"),
    ("objects[0].material.alpha_cutoff=-1", "objects[0].material.alpha_cutoff: must be >= 0"),
    ("objects[0].material.normal_texture=nothere.png", "objects[0].material.normal_texture"),
    ("render.output_encoding=gamma", "render.output_encoding: must be one of 'linear', 'srgb'"),
])
def test_bad_texture_settings_name_the_key(tmp_path, override, message):
    assert message in error_of(tmp_path, BASE, overrides=[override])
