"""The library API: render() on whatever the user has, framing, default lights, trimesh
interop, Renderer, and rendering from several threads and processes."""

import concurrent.futures
import multiprocessing
import warnings

import numpy as np
import pytest
import trimesh
from PIL import Image

import rasterizer as rz
from conftest import mesh_path
from rasterizer.api import as_scene
from rasterizer.interop import material_from_trimesh


def quad(uv=True):
    tm = trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                         process=False)
    if uv:
        quadrants = np.array([[[255, 0, 0], [0, 255, 0]],
                              [[0, 0, 255], [255, 255, 255]]], np.uint8)
        img = Image.fromarray(quadrants.repeat(8, axis=0).repeat(8, axis=1))   # 16 x 16
        tm.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]], image=img)
    return tm


FRONT = rz.Camera.look_at((0, 0, 3), fov_y_deg=60)


# ----------------------------------------------------------------------------- inputs

def test_every_accepted_input_type(tmp_path):
    torus = trimesh.creation.torus(1.0, 0.3)
    box = trimesh.creation.box()
    tscene = trimesh.Scene([torus])
    path = tmp_path / "torus.ply"
    torus.export(path)
    toml = tmp_path / "s.toml"
    toml.write_text('version = 1\n[camera]\neye = [0, 1, 4]\n[[objects]]\nmesh = "torus.ply"\n')
    inputs = {"trimesh": torus, "trimesh.Scene": tscene, "list": [torus, box],
              "mesh path": path, "scene path": toml, "Mesh": rz.Mesh.from_trimesh(torus),
              "Object": rz.Object(torus), "Scene": rz.default_scene()}
    for name, x in inputs.items():
        frame = rz.render(x, 80, 60)
        assert isinstance(frame, rz.Frame) and frame.shape == (60, 80), name
        assert (frame.object_id >= 0).sum() > 200, name
    assert set(np.unique(rz.render([torus, box], 80, 60).object_id)) == {-1, 0, 1}


def test_bad_inputs():
    with pytest.raises(TypeError, match="x: expected a Scene, trimesh.Trimesh"):
        rz.render(42)
    with pytest.raises(TypeError, match=r"x\[1\]: a list may hold meshes and objects, got str"):
        rz.render([trimesh.creation.box(), "box.obj"])
    with pytest.raises(ValueError, match="nothing.glb: file not found"):
        rz.render("nothing.glb")
    with pytest.raises(ValueError, match="width: must be between 1 and 16384, got 0"):
        rz.render(trimesh.creation.box(), 0, 10)


@pytest.mark.parametrize("size", [(120, 80), (80, 120), (64, 64)])
def test_auto_framing_keeps_the_whole_object_inside_with_a_margin(size):
    w, h = size
    for tm in (trimesh.creation.box((4, 1, 1)), trimesh.creation.torus(3.0, 0.5),
               trimesh.creation.cylinder(0.2, 5.0)):
        tm.apply_translation([10, -3, 2])
        covered = rz.render(tm, w, h).object_id >= 0
        rows, cols = np.nonzero(covered)
        assert max(np.ptp(rows) / h, np.ptp(cols) / w) > 0.5     # fills the image, roughly
        assert not covered[:2].any() and not covered[-2:].any()
        assert not covered[:, :2].any() and not covered[:, -2:].any()


def test_default_lights_light_every_visible_face():
    # An inside-out sphere (like the original bun_zipper.ply) and an ordinary one: the
    # headlight at the eye lights every face the camera sees, whatever its winding.
    for flip in (False, True):
        tm = trimesh.creation.icosphere(2)
        if flip:
            tm.faces = tm.faces[:, ::-1]
            tm = trimesh.Trimesh(tm.vertices, tm.faces)
        frame = rz.render(tm, 160, 160)
        covered = frame.object_id >= 0
        ambient_only = round(255 * 0.8 * 0.15)
        lum = frame.color.max(axis=2)
        assert (lum[covered] > ambient_only + 3).mean() > 0.99
        for f in np.unique(frame.face_id[covered]):
            assert lum[frame.face_id == f].max() > ambient_only + 3, f"face {f} unlit"


def test_options_override_modes_background_and_camera():
    tm = trimesh.creation.icosphere(1)
    flat = rz.render(tm, 64, 64, shading="flat", camera=FRONT, background=(0, 0, 1))
    assert tuple(flat.color[0, 0]) == (0, 0, 255)
    colours = {tuple(c) for c in flat.color[flat.object_id == 0]}
    assert len(colours) <= len(np.unique(flat.face_id[flat.object_id == 0])) + 2
    scene = rz.default_scene()
    assert rz.render(scene, 64, 48) == rz.render(scene, 64, 48, outputs=rz.DEFAULT_OUTPUTS)
    assert rz.DEFAULT_OUTPUTS == tuple(k for k in rz.OUTPUTS if k != "coverage")
    assert all(o.shading == "unlit" for o in as_scene(scene, 64, 48, shading="unlit").objects)
    assert all(o.shading != "unlit" for o in scene.objects)          # not mutated


# ----------------------------------------------------------------------------- interop

def test_texture_visuals_become_a_texture():
    frame = rz.render(quad(), 64, 64, camera=FRONT, shading="unlit", lights=[])
    # unlit: T * kd, kd = 1 (trimesh's default diffuse is read as "not given", so the
    # texture shows as it is). UV (0, 0) is the bottom-left corner: the blue quadrant.
    assert tuple(frame.color[41, 22]) == (0, 0, 255)
    assert tuple(frame.color[22, 22]) == (255, 0, 0)
    assert tuple(frame.color[22, 41]) == (0, 255, 0)
    assert tuple(frame.color[41, 41]) == (255, 255, 255)


def test_color_visuals_become_vertex_and_face_colours():
    tm = quad(uv=False)
    tm.visual = trimesh.visual.ColorVisuals(tm, vertex_colors=[[255, 0, 0, 255]] * 4)
    frame = rz.render(tm, 32, 32, camera=FRONT, shading="unlit")
    assert tuple(frame.color[16, 16]) == (204, 0, 0)            # T * kd, kd = 0.8
    tm = quad(uv=False)
    tm.visual = trimesh.visual.ColorVisuals(tm, face_colors=[[0, 255, 0, 255], [0, 0, 255, 255]])
    frame = rz.render(tm, 32, 32, camera=FRONT, shading="unlit")
    assert tuple(frame.color[20, 12]) == (0, 204, 0)          # face 0, below the diagonal
    assert tuple(frame.color[12, 12]) == (0, 0, 204)          # face 1, above it


def test_obj_without_mtl_gets_our_defaults_not_trimesh_placeholders(tmp_path):
    path = tmp_path / "q.obj"
    path.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nf 1/1 2/2 3/3\n")
    tm = trimesh.load(path, force="mesh")
    m, _ = material_from_trimesh(tm.visual)
    assert m.texture is None and m.shininess == 32.0
    np.testing.assert_array_equal(m.diffuse, [0.8] * 3)
    np.testing.assert_array_equal(m.specular, [0.0] * 3)


def test_simple_material_maps_to_kd_ka_ks_shininess():
    mat = trimesh.visual.material.SimpleMaterial(diffuse=[255, 128, 0, 255],
                                                 ambient=[51, 51, 51, 255],
                                                 specular=[128, 128, 128, 255], glossiness=12.0)
    tm = quad(uv=False)
    tm.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]], material=mat)
    m, two_sided = material_from_trimesh(tm.visual)
    np.testing.assert_allclose(m.diffuse, [1.0, 128 / 255, 0])
    np.testing.assert_allclose(m.ambient, [0.2] * 3)
    np.testing.assert_allclose(m.specular, [128 / 255] * 3)
    assert m.shininess == 12.0 and two_sided is None and m.texture is None


def test_glb_round_trip_with_pbr_material(tmp_path):
    tm = quad()
    tm.visual.material = tm.visual.material.to_pbr()
    tm.visual.material.doubleSided = True
    tm.visual.material.baseColorFactor = [255, 255, 255, 255]
    tscene = trimesh.Scene()
    tscene.add_geometry(tm, node_name="left", transform=trimesh.transformations.translation_matrix([-1.2, 0, 0]))
    tscene.add_geometry(tm, node_name="right", transform=trimesh.transformations.translation_matrix([1.2, 0, 0]))
    path = tmp_path / "quads.glb"
    tscene.export(path)
    loaded = trimesh.load(path)
    objects = as_scene(loaded, 64, 64).objects
    assert len(objects) == 2 and all(o.two_sided for o in objects)
    assert all(o.material.texture is not None for o in objects)
    np.testing.assert_allclose(sorted(o.transform[0, 3] for o in objects), [-1.2, 1.2])
    cam = rz.Camera.look_at((0, 0, 5), fov_y_deg=50)
    from_file = rz.render(path, 96, 64, camera=cam, shading="unlit")
    direct = rz.render(tscene, 96, 64, camera=cam, shading="unlit")
    np.testing.assert_array_equal(from_file.object_id, direct.object_id)
    assert np.abs(from_file.color.astype(int) - direct.color.astype(int)).max() <= 1


def test_a_trimesh_scene_camera_is_used():
    tscene = trimesh.Scene([trimesh.creation.box()])
    tscene.set_camera(angles=(0, 0, 0), distance=6, center=(0, 0, 0), fov=(50, 50))
    scene = as_scene(tscene, 64, 64)
    np.testing.assert_allclose(scene.camera.pose, tscene.camera_transform)
    assert scene.camera.fov_y_deg == 50


def test_missing_texture_warns_and_renders_the_material_colour(tmp_path):
    obj = tmp_path / "q.obj"
    obj.write_text("mtllib q.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                   "usemtl m\nf 1/1 2/2 3/3\n")
    (tmp_path / "q.mtl").write_text("newmtl m\nKd 0.2 0.4 0.9\nmap_Kd missing.png\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frame = rz.render(obj, 32, 32, camera=FRONT, shading="unlit")
    assert any("missing.png" in str(w.message) for w in caught)
    covered = frame.object_id >= 0
    assert covered.any()
    np.testing.assert_allclose(frame.color[covered][0], np.round(np.array([0.2, 0.4, 0.9]) * 255),
                               atol=1)


def test_texture_without_uvs_is_an_error_or_warning():
    with pytest.raises(ValueError, match="the mesh has no UV coordinates"):
        rz.Object(rz.Mesh.from_trimesh(quad(uv=False)), rz.Material(texture=np.ones((2, 2, 3))))
    with pytest.raises(ValueError, match="Object.material.normal_texture: the mesh has no UV "
                                         "coordinates"):
        rz.Object(rz.Mesh.from_trimesh(quad(uv=False)),
                  rz.Material(normal_texture=np.ones((2, 2, 3))))
    tm = quad()
    tm.visual.uv = None
    with pytest.warns(UserWarning, match="has a texture image but no UV coordinates"):
        material_from_trimesh(tm.visual)


def _bilinear(image, u, v):
    """The documented sampler, written out: UV (0, 0) bottom-left, texel centres at
    ((c + 0.5)/W, 1 - (r + 0.5)/H), repeat wrapping."""
    h, w = image.shape[:2]
    x, y = u * w - 0.5, (1.0 - v) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    at = lambda r, c: image[r % h, c % w]                            # noqa: E731
    return ((1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1))
            + fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)))


def test_shared_textured_head_samples_the_texel_its_ray_hits():
    """The textured head through trimesh, checked pixel by pixel against an independent
    computation: the pixel centre's ray hits face_id's triangle at some barycentrics, whose
    UV the documented sampler reads (a flipped or swapped UV fails this; "many colours"
    did not)."""
    tm = trimesh.load(mesh_path("african_head/african_head.obj"), force="mesh")
    tex = rz.Texture(mesh_path("african_head/african_head_diffuse.tga"))
    obj = rz.Object(tm, rz.Material(1.0, texture=tex, filter="bilinear"), shading="unlit")
    cam = rz.Camera.look_at((0.6, 0.3, 2.6), (0, 0, 0), fov_y_deg=40)
    W = H = 128
    frame = rz.render([obj], W, H, camera=cam, outputs=("object_id", "face_id"))
    rows, cols = np.nonzero(frame.object_id >= 0)
    assert len(rows) > 0.2 * W * H
    pick = np.random.default_rng(1).choice(len(rows), 400, replace=False)
    rows, cols = rows[pick], cols[pick]
    # The ray through each pixel centre, from the inverse view-projection.
    ndc = np.stack([(cols + 0.5) / W * 2 - 1, 1 - (rows + 0.5) / H * 2], axis=1)
    inv = np.linalg.inv(cam.view_projection(W, H))
    far = np.c_[ndc, np.ones(len(ndc)), np.ones(len(ndc))] @ inv.T
    far = far[:, :3] / far[:, 3:]
    d = far - cam.eye
    mesh = obj.mesh
    tri = mesh.vertices.astype(np.float64)[mesh.faces[frame.face_id[rows, cols]]]
    e1, e2, s = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], cam.eye - tri[:, 0]
    p, q = np.cross(d, e2), np.cross(s, e1)                         # Moller-Trumbore
    det = np.einsum("ij,ij->i", e1, p)
    b1, b2 = np.einsum("ij,ij->i", s, p) / det, np.einsum("ij,ij->i", d, q) / det
    # (inside, up to the 1/256 pixel snapping of small triangles)
    assert (b1 > -3e-3).all() and (b2 > -3e-3).all() and (b1 + b2 < 1 + 3e-3).all()
    uv = mesh.uv.astype(np.float64)[mesh.faces[frame.face_id[rows, cols]]]
    u = (1 - b1 - b2) * uv[:, 0, 0] + b1 * uv[:, 1, 0] + b2 * uv[:, 2, 0]
    v = (1 - b1 - b2) * uv[:, 0, 1] + b1 * uv[:, 1, 1] + b2 * uv[:, 2, 1]
    expect = np.round(_bilinear(tex.image.astype(np.float64), u, v) * 255)
    diff = np.abs(frame.color[rows, cols].astype(int) - expect).max(axis=1)
    assert np.mean(diff <= 2) > 0.99, np.percentile(diff, [50, 99, 100])


# ----------------------------------------------------------------------------- Renderer

def test_renderer_frames_equal_one_off_renders():
    teapot = trimesh.creation.torus(1.0, 0.4)
    renderer = rz.Renderer(96, 72)
    cams = [rz.Camera.look_at(e, fov_y_deg=45) for e in [(0, 1, 4), (3, 2, 2), (-2, -1, 3)]]
    for cam in cams:
        assert renderer.render(teapot, camera=cam) == rz.render(teapot, 96, 72, camera=cam)
    scene = rz.default_scene()
    for cam in cams:
        assert renderer.render(scene, camera=cam) == rz.render(scene, 96, 72, camera=cam)
    scene.objects[1].material.diffuse[:] = (0.1, 0.9, 0.1)        # edits are picked up
    scene.lights[0].position[:] = (-3, 5, 4)
    assert renderer.render(scene) == rz.render(scene, 96, 72)


def test_orbit_turns_the_camera_about_the_axis_through_the_centre():
    """Marked points (small cubes) seen from each orbit step land where the camera turned
    by k * 90 degrees about +y through the content's centre projects them (a wrong axis,
    direction or centre moves them; "the frames differ" did not notice)."""
    markers = [(0.8, 0.1, 0.0), (-0.3, 0.5, 0.4), (0.1, -0.4, -0.6)]
    objects = [rz.Object(trimesh.creation.box((0.06,) * 3,
                                              transform=trimesh.transformations.translation_matrix(m)),
                         shading="unlit") for m in markers]
    W, H = 160, 120
    start = rz.Camera.look_at((0.5, 1.0, 4.0), (0, 0, 0), fov_y_deg=50)
    scene = rz.Scene(start, [], 1.0, objects)
    centre, _ = scene.bounding_sphere()
    frames = list(rz.Renderer(W, H).orbit(scene, n=4, degrees=360.0))
    assert len(frames) == 4
    for k, frame in enumerate(frames):
        a = np.radians(90.0 * k)
        rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        cam = rz.Camera.look_at(centre + rot @ (start.eye - centre), centre, rot @ start.pose[:3, 1],
                                fov_y_deg=50, near=start.near, far=start.far)
        for index, m in enumerate(markers):
            clip = cam.view_projection(W, H) @ np.append(m, 1.0)
            x, y = (clip[0] / clip[3] + 1) / 2 * W, (1 - clip[1] / clip[3]) / 2 * H
            rows, cols = np.nonzero(frame.object_id == index)
            assert len(rows), (k, index)
            assert abs(cols.mean() + 0.5 - x) < 1.0 and abs(rows.mean() + 0.5 - y) < 1.0, (k, index)


# ----------------------------------------------------------------------------- concurrency

def _render_default(width):
    return rz.render(rz.default_scene(), width, 60).color


def test_rendering_from_several_threads():
    widths = [80, 96, 112, 128, 80, 96]
    expected = [_render_default(w) for w in widths]
    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        got = list(pool.map(_render_default, widths))
    for a, b in zip(got, expected):
        np.testing.assert_array_equal(a, b)


def test_rendering_from_worker_processes():
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        got = list(pool.map(_render_default, [80, 96]))
    np.testing.assert_array_equal(got[1], _render_default(96))


def test_wrong_arguments_name_themselves(tmp_path):
    mesh = rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    with pytest.raises(TypeError, match=r"camera: must be a Camera, got str 'front'"):
        rz.render(mesh, 8, 8, camera="front")
    with pytest.raises(TypeError, match=r"lights: must be a list of lights, got PointLight"):
        rz.render(mesh, 8, 8, lights=rz.PointLight((0, 0, 3)))
    with pytest.raises(ValueError, match=r"is a directory, not a mesh or scene file"):
        rz.render(str(tmp_path), 8, 8)
    binary = tmp_path / "model.obj"
    binary.write_bytes(b"\x00\x01\x02binary\x00" * 100)
    with pytest.raises(ValueError, match=r"model\.obj: is not a text \.obj file"):
        rz.render(str(binary), 8, 8)
    frame = rz.render(mesh, 8, 8, lights=(rz.PointLight((0, 0, 3)),))   # any sequence works
    assert frame.color.shape == (8, 8, 3)
