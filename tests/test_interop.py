"""trimesh conversions: MTL materials as exporters write them."""

import numpy as np
import pytest

import rasterizer as rz
from rasterizer import reference

OBJ = """mtllib label.mtl
v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
usemtl label
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
"""


def _label(tmp_path, ns):
    import imageio.v3 as iio
    image = np.zeros((8, 8, 3), np.uint8)
    image[:4] = (200, 30, 30)                   # top half red, bottom half blue: asymmetric
    image[4:] = (30, 30, 200)
    iio.imwrite(tmp_path / "label.png", image)
    (tmp_path / "label.mtl").write_text(
        f"newmtl label\nKa 0 0 0\nKd 1 1 1\nKs 1 1 1\nNs {ns}\nmap_Kd label.png\n")
    (tmp_path / "label.obj").write_text(OBJ)
    return tmp_path / "label.obj"


def test_ns_0_means_no_highlight_and_the_label_stays_visible(tmp_path):
    # MeshLab writes Ks 1 1 1, Ns 0 for "no highlight" (pyrender's fuze.obj): with alpha 0
    # the specular term would be ks on every lit pixel and the model a white blob.
    path = _label(tmp_path, 0)
    cam = rz.Camera.look_at((0, 0, 3), (0, 0, 0), fov_y_deg=40)
    frame = rz.render(str(path), 64, 64, camera=cam, lights=[rz.PointLight((0, 0, 3), 1.0)],
                      ambient=0.0)
    top, bottom = frame.color[20, 32].astype(int), frame.color[44, 32].astype(int)
    assert top[0] > 150 and top[2] < 60, top            # red, not saturated white
    assert bottom[2] > 150 and bottom[0] < 60, bottom   # blue
    covered = frame.object_id >= 0
    assert covered.sum() > 2000
    assert not np.any(np.all(frame.color[covered] == 255, axis=1))


def test_a_real_exponent_is_kept(tmp_path):
    from rasterizer.interop import load_trimesh, object_from_trimesh
    obj = object_from_trimesh(load_trimesh(str(_label(tmp_path, 50))))
    assert obj.material.shininess == 50 and obj.material.specular.tolist() == [1, 1, 1]
    zero = object_from_trimesh(load_trimesh(str(_label(tmp_path, 0))))
    assert zero.material.specular.tolist() == [0, 0, 0]


def test_a_file_with_no_triangles_is_named(tmp_path):
    # a text file renamed .obj, and an OBJ whose only face uses a NaN vertex (trimesh
    # drops it): both used to render background without a word
    text = tmp_path / "notes.obj"
    text.write_text("these are my notes, not a mesh\n")
    with pytest.warns(UserWarning, match=r"notes\.obj: contains no triangles"):
        frame = rz.render(str(text), 16, 16)
    assert np.all(frame.object_id == -1)
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.warns(UserWarning, match=r"nan\.obj: contains no triangles"):
        rz.render(str(nan), 16, 16)


# ----------------------------------------------------------------------------- one conversion

def _coloured_obj(tmp_path):
    """An OBJ+MTL with a diffuse colour, a highlight and no texture."""
    (tmp_path / "c.mtl").write_text("newmtl c\nKd 0.2 0.4 0.9\nKs 0.5 0.5 0.5\nNs 40\n")
    (tmp_path / "c.obj").write_text(OBJ.replace("label.mtl", "c.mtl").replace("usemtl label",
                                                                            "usemtl c"))
    return tmp_path / "c.obj"


def _double_sided_glb(tmp_path):
    import trimesh
    tm = trimesh.load(_label(tmp_path, 40), force="mesh")
    tm.visual.material = tm.visual.material.to_pbr()
    tm.visual.material.doubleSided = True
    tm.visual.material.baseColorFactor = [255, 128, 0, 255]
    tm.export(tmp_path / "d.glb")
    return tmp_path / "d.glb"


def _scene_file(tmp_path, mesh, extra=""):
    path = tmp_path / "s.toml"
    path.write_text(f'version = 1\n[camera]\neye = [0, 0, 3]\n[[objects]]\nmesh = "{mesh.name}"\n'
                    + extra)
    return path


def test_scene_files_keep_a_mesh_files_material_colours(tmp_path):
    # Was: only the texture survived; Kd, Ks and Ns were replaced by the defaults.
    from rasterizer import scenefile
    path = _coloured_obj(tmp_path)
    obj = scenefile.load(_scene_file(tmp_path, path)).scene.objects[0]
    np.testing.assert_allclose(obj.material.diffuse, [0.2, 0.4, 0.9], atol=0.5 / 255)  # uint8
    np.testing.assert_allclose(obj.material.specular, [0.5] * 3, atol=0.5 / 255)
    assert obj.material.shininess == 40
    # Keys the scene file gives override the file's one by one.
    obj = scenefile.load(_scene_file(tmp_path, path, "[objects.material]\ndiffuse = 0.7\n")
                         ).scene.objects[0]
    np.testing.assert_allclose(obj.material.diffuse, [0.7] * 3)
    np.testing.assert_allclose(obj.material.specular, [0.5] * 3, atol=0.5 / 255)


@pytest.mark.parametrize("make", [_coloured_obj, _double_sided_glb], ids=["obj+mtl", "glb"])
def test_the_three_ways_in_agree(tmp_path, make):
    """Object(trimesh), interop.object_from_trimesh and a scene file convert a mesh file
    the same way: material, texture and (glTF doubleSided) two-sidedness."""
    import trimesh

    from rasterizer import scenefile
    from rasterizer.interop import object_from_trimesh
    path = make(tmp_path)
    tm = trimesh.load(path, force="mesh")
    ways = [rz.Object(tm), object_from_trimesh(tm),
            scenefile.load(_scene_file(tmp_path, path)).scene.objects[0]]
    first = ways[0]
    for way in ways[1:]:
        assert way.two_sided == first.two_sided
        for key in ("diffuse", "specular", "ambient"):
            np.testing.assert_allclose(getattr(way.material, key), getattr(first.material, key))
        assert way.material.shininess == first.material.shininess
        assert (way.material.texture is None) == (first.material.texture is None)
        if first.material.texture is not None:
            np.testing.assert_array_equal(way.material.texture.image, first.material.texture.image)
    if make is _double_sided_glb:
        assert first.two_sided is True                      # doubleSided, in all three
        np.testing.assert_allclose(first.material.diffuse, [1.0, 128 / 255, 0.0])
        # The scene file's own two_sided wins over the file's.
        own = scenefile.load(_scene_file(tmp_path, path, "two_sided = false\n"))
        assert own.scene.objects[0].two_sided is False


# ----------------------------------------------------------------------------- glTF textures

def _leaf_glb(tmp_path, sampler=None, alpha_factor=None):
    """A glTF quad with an RGBA base colour texture (its top-left quarter transparent),
    alphaMode MASK, a normal map (scale 0.5) and, if given, a sampler and a
    baseColorFactor of alpha ``alpha_factor`` patched into the JSON (trimesh writes no
    sampler and reads none)."""
    import json
    import struct

    import trimesh
    from PIL import Image
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[..., 0], rgba[..., 3] = 200, 255
    rgba[:2, :2, 3] = 0
    normal = np.full((4, 4, 3), (128, 128, 255), np.uint8)
    mat = trimesh.visual.material.PBRMaterial(
        name="leaf", baseColorTexture=Image.fromarray(rgba, "RGBA"),
        normalTexture=Image.fromarray(normal), alphaMode="MASK", alphaCutoff=0.3)
    tm = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False,
                         visual=trimesh.visual.TextureVisuals(uv=uv, material=mat))
    data = tm.export(file_type="glb")
    length, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + length])
    doc["materials"][0]["normalTexture"]["scale"] = 0.5
    if alpha_factor is not None:
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1, 1, 1, alpha_factor]
    if sampler is not None:
        doc["samplers"] = [sampler]
        for tex in doc["textures"]:
            tex["sampler"] = 0
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    out = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + len(rest))
    out += struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    path = tmp_path / "leaf.glb"
    path.write_bytes(out)
    return path


def test_gltf_alpha_mask_normal_map_srgb_and_sampler(tmp_path):
    from rasterizer.interop import load_trimesh, object_from_trimesh
    path = _leaf_glb(tmp_path, {"wrapS": 33071, "wrapT": 33648, "magFilter": 9728,
                                "minFilter": 9728})
    mat = object_from_trimesh(load_trimesh(str(path), force="mesh")).material
    assert mat.alpha_mode == "mask" and mat.alpha_cutoff == pytest.approx(0.3)
    assert mat.texture_color_space == "srgb"
    assert mat.texture.has_alpha and mat.texture.alpha[0, 0] == 0.0
    assert mat.wrap == ("clamp", "mirror") and mat.filter == "nearest"
    assert mat.normal_texture is not None and mat.normal_scale == 0.5
    # rendered: the transparent quarter is not there (its pixels show the background)
    cam = rz.Camera.orthographic((0, 0, 3), (0, 0, 0), (0, 1, 0), height=2.0)
    frame = rz.render(str(path), 16, 16, camera=cam, outputs=("object_id",))
    assert np.all(frame.object_id[:8, :8] == -1) and np.all(frame.object_id[8:, :] == 0)
    assert np.all(frame.object_id[:8, 8:] == 0)


@pytest.mark.parametrize("factor,visible", [(0.6, True), (0.2, False)])
def test_gltf_mask_alpha_is_the_texels_times_the_base_colour_factors(tmp_path, factor,
                                                                       visible):
    # glTF 2.0: alpha = baseColorFactor[3] * texel alpha, tested against alphaCutoff (0.3)
    from rasterizer.interop import load_trimesh, object_from_trimesh
    path = _leaf_glb(tmp_path, {"magFilter": 9728, "minFilter": 9728}, alpha_factor=factor)
    obj = object_from_trimesh(load_trimesh(str(path), force="mesh"))
    assert obj.material.texture.alpha.max() == pytest.approx(factor, abs=1 / 255)
    cam = rz.Camera.orthographic((0, 0, 3), (0, 0, 0), (0, 1, 0), height=2.0)
    scene = rz.Scene(cam, [rz.DirectionalLight((0, 0, -1))], 0.2, [obj])
    for render in (rz.render, reference.render):
        ids = render(scene, 16, 16).object_id
        assert np.all(ids[:8, :8] == -1)
        assert np.all(ids[8:, :] == (0 if visible else -1)) and np.all(ids[:8, 8:] == ids[8, 8])


def test_gltf_without_sampler_keeps_the_defaults(tmp_path):
    from rasterizer.interop import load_trimesh, object_from_trimesh
    mat = object_from_trimesh(load_trimesh(str(_leaf_glb(tmp_path)), force="mesh")).material
    assert mat.wrap == ("repeat", "repeat") and mat.filter == "trilinear"
