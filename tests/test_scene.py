"""Scene model: construction from arrays and trimesh, and every documented input error."""

import numpy as np
import pytest
import trimesh

import rasterizer as rz
from conftest import mesh_path

TRI = dict(vertices=[(0, 0, 0), (1, 0, 0), (0, 1, 0)], faces=[[0, 1, 2]])


def test_mesh_from_arrays_defaults_normals_from_trimesh():
    m = rz.Mesh(**TRI)
    assert m.vertices.dtype == np.float32 and m.faces.dtype == np.int32
    np.testing.assert_allclose(m.normals, [[0, 0, 1]] * 3, atol=1e-7)
    assert m.uv is None and m.vertex_colors is None


def test_mesh_from_trimesh_keeps_a_files_own_normals(tmp_path):
    box = trimesh.creation.box()
    tm = trimesh.Trimesh(box.vertices, box.faces, vertex_normals=np.tile([0, 1.0, 0], (8, 1)),
                         process=False)
    np.testing.assert_allclose(rz.Mesh.from_trimesh(tm).normals, np.tile([0, 1, 0], (8, 1)))
    # and without normals, trimesh's area-weighted vertex normals
    plain = trimesh.Trimesh(box.vertices, box.faces, process=False)
    np.testing.assert_allclose(rz.Mesh.from_trimesh(plain).normals, plain.vertex_normals,
                               atol=1e-6)


def test_colours_uint8_and_float():
    m = rz.Mesh(**TRI, vertex_colors=np.array([[255, 0, 0, 255]] * 3, np.uint8),
                face_colors=[[0.5, 0.25, 1.0]])
    np.testing.assert_allclose(m.vertex_colors, [[1, 0, 0]] * 3)
    np.testing.assert_allclose(m.face_colors, [[0.5, 0.25, 1.0]])


def test_textured_mesh_from_shared_head():
    path = mesh_path("african_head/african_head.obj")
    tm = trimesh.load(path, force="mesh")
    tex = rz.Texture(path.parent / "african_head_diffuse.tga")
    obj = rz.Object(tm, rz.Material(texture=tex))
    assert obj.mesh.uv is not None and obj.mesh.uv.shape == (len(obj.mesh.vertices), 2)
    assert obj.material.texture.image.shape == (1024, 1024, 3)


@pytest.mark.parametrize("kwargs,error,message", [
    (dict(vertices=[(0, 0, np.nan), (1, 0, 0), (0, 1, 0)]), ValueError,
     r"Mesh.vertices: must be finite, got nan at index \(0, 2\)"),
    (dict(vertices=[(0, 0, np.inf), (1, 0, 0), (0, 1, 0)]), ValueError,
     "Mesh.vertices: must be finite, got inf"),
    (dict(vertices=[(0, 0), (1, 0), (0, 1)]), ValueError,
     r"Mesh.vertices: must have shape \(N, 3\), got shape \(3, 2\)"),
    (dict(faces=[[0, 1, 3]]), ValueError, "Mesh.faces: index 3 out of range for 3 vertices"),
    (dict(faces=[[0, -1, 2]]), ValueError, "Mesh.faces: index -1 out of range for 3 vertices"),
    (dict(faces=[[0, 1]]), ValueError, r"Mesh.faces: must have shape \(F, 3\), got shape \(1, 2\)"),
    (dict(faces=[[0, 1.5, 2]]), TypeError, "Mesh.faces: must be integers, got dtype float64"),
    (dict(normals=[(0, 0, 1)]), ValueError, r"Mesh.normals: must have shape \(3, 3\)"),
    (dict(uv=[(0, 0)] * 2), ValueError, r"Mesh.uv: must have shape \(3, 2\), got shape \(2, 2\)"),
    (dict(vertex_colors=[(2.0, 0, 0)] * 3), ValueError,
     r"Mesh.vertex_colors: float colours must be in \[0, 1\]"),
])
def test_bad_meshes(kwargs, error, message):
    with pytest.raises(error, match=message):
        rz.Mesh(**{**TRI, **kwargs})


@pytest.mark.parametrize("kwargs,error,message", [
    (dict(shading="toon"), ValueError,
     "Object.shading: must be one of 'unlit', 'flat', 'gouraud', 'phong', got 'toon'"),
    (dict(illumination="cook-torrance"), ValueError,
     "Object.illumination: must be one of 'phong', 'blinn-phong', got 'cook-torrance'"),
    (dict(cull="front"), ValueError, "Object.cull: must be one of 'none', 'back', got 'front'"),
    (dict(two_sided="yes"), TypeError, "Object.two_sided: must be True or False, got 'yes'"),
    (dict(transform=np.zeros((4, 4))), ValueError, "Object.transform: must be invertible"),
    (dict(transform=np.eye(3)), ValueError, r"Object.transform: must have shape \(4, 4\)"),
    (dict(material="red"), TypeError, "Object.material: must be a Material, got str"),
    (dict(material=rz.Material(texture=np.zeros((2, 2, 3)))), ValueError,
     "Object.material.texture: the mesh has no UV coordinates"),
])
def test_bad_objects(kwargs, error, message):
    with pytest.raises(error, match=message):
        rz.Object(rz.Mesh(**TRI), **kwargs)


@pytest.mark.parametrize("kwargs,error,message", [
    (dict(shininess=-3), ValueError, "Material.shininess: must be >= 0, got -3"),
    (dict(diffuse=(1, -0.5, 0)), ValueError, r"Material.diffuse: every channel must be >= 0"),
    (dict(specular=(1, 1)), ValueError, r"Material.specular: must have shape \(3\)"),
    (dict(ambient=np.nan), ValueError, "Material.ambient: must be finite"),
    (dict(texture=np.zeros((4, 4, 2))), ValueError, r"Material.texture: must have shape \(H, W, 3\)"),
    (dict(texture=np.full((2, 2, 3), 1.5)), ValueError, r"Material.texture: float images must be"),
    (dict(texture="no/such/file.png"), ValueError, "Material.texture: file not found: 'no/such/file.png'"),
])
def test_bad_materials(kwargs, error, message):
    with pytest.raises(error, match=message):
        rz.Material(**kwargs)


def test_bad_lights_and_scenes():
    with pytest.raises(ValueError, match="DirectionalLight.direction: must be non-zero"):
        rz.DirectionalLight((0, 0, 0))
    with pytest.raises(ValueError, match="PointLight.intensity: every channel must be >= 0"):
        rz.PointLight((0, 0, 0), -1)
    with pytest.raises(TypeError, match="Scene.camera: must be a Camera, got NoneType"):
        rz.Scene(None)
    cam = rz.Camera.look_at((0, 0, 5))
    with pytest.raises(TypeError, match=r"Scene.lights\[1\]: must be a PointLight, "):
        rz.Scene(cam, lights=[rz.PointLight((0, 0, 1)), "sun"])
    with pytest.raises(TypeError, match=r"Scene.objects\[0\]: must be an Object, got Mesh"):
        rz.Scene(cam, objects=[rz.Mesh(**TRI)])
    with pytest.raises(ValueError, match=r"Scene.background: every channel must be <= 1"):
        rz.Scene(cam, background=(0, 0, 255))


@pytest.mark.parametrize("size,error,message", [
    ((0, 10), ValueError, "width: must be between 1 and 16384, got 0"),
    ((10, -3), ValueError, "height: must be between 1 and 16384, got -3"),
    ((10, 20000), ValueError, "height: must be between 1 and 16384, got 20000"),
    ((10.5, 10), TypeError, "width: must be an integer, got 10.5"),
])
def test_bad_image_sizes(render, size, error, message):
    with pytest.raises(error, match=message):
        render(rz.default_scene(), *size)


def test_bad_outputs_and_scene_type(render):
    with pytest.raises(ValueError, match="outputs: unknown output 'albedo'"):
        render(rz.default_scene(), 8, 8, outputs=("depth", "albedo"))
    with pytest.raises(TypeError, match=r"(scene: must be a Scene|x: expected a Scene).*int"):
        render(42, 8, 8)


def test_missing_and_broken_mesh_files(tmp_path):
    with pytest.raises(ValueError, match="nothing.obj: mesh file not found"):
        rz.Mesh.load(tmp_path / "nothing.obj")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nend_header\n\x00")
    with pytest.raises(ValueError, match="bad.ply: "):
        rz.Mesh.load(bad)


# ----------------------------------------------------------------------------- arrays changed after construction

def test_arrays_changed_after_construction_are_checked_before_rendering():
    # Mesh arrays are public and writable: an index out of range assigned later used to
    # crash the process (SIGSEGV) or read garbage; every render checks what it reads.
    import re
    cam = rz.Camera.look_at((0, 0, 3))
    mesh = rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    mesh.faces[0, 0] = 10 ** 6
    for render in (rz.render, rz.reference.render):
        with pytest.raises(ValueError, match=re.escape(
                "scene.objects[0].mesh.faces: index 1000000 out of range for 3 vertices")):
            render(rz.Scene(cam, objects=[rz.Object(mesh)]), 16, 16)
    mesh = rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    mesh.normals = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match=re.escape(
            "scene.objects[0].mesh.normals: must be a float (3, 3) array, got float32 (2, 3)")):
        rz.render(rz.Scene(cam, objects=[rz.Object(mesh)]), 16, 16)
    mesh = rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]], uv=np.zeros((3, 2)))
    mesh.uv = np.zeros((1, 2), np.float32)
    with pytest.raises(ValueError, match=r"mesh\.uv: must be a float \(3, 2\) array"):
        rz.render(rz.Scene(cam, objects=[rz.Object(mesh)]), 16, 16)
    mesh.uv = np.zeros((3, 2), np.float32)
    mesh.faces = np.array([[0.0, 1.0, 2.0]])
    with pytest.raises(TypeError, match=r"mesh\.faces: must be an integer \(F, 3\) array"):
        rz.render(rz.Scene(cam, objects=[rz.Object(mesh)]), 16, 16)


def test_limits_that_keep_the_arithmetic_exact():
    with pytest.raises(ValueError, match=r"Material\.shininess: must be <= 100000, got 9.22337e\+18"):
        rz.Material(shininess=2.0 ** 63)
    with pytest.raises(ValueError, match=r"Mesh\.uv: coordinates must be within \+-1e\+06"):
        rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]], uv=[(0, 0), (1e300, 0), (0, 1)])


def test_reference_is_exported():
    assert rz.reference.render is not None and "reference" in rz.__all__


def test_closed_orientation_tells_solids_from_sheets_and_follows_the_arrays():
    """+1 for a closed, outward-wound surface (also split at seams: vertices at one
    position count as one), -1 wound inward, 0 with a hole or a duplicated face;
    recomputed when the arrays change in place."""
    box = trimesh.creation.box()
    assert rz.Mesh(box.vertices, box.faces).closed_orientation() == 1
    assert rz.Mesh(box.vertices, box.faces[:, ::-1]).closed_orientation() == -1
    assert rz.Mesh(box.vertices, box.faces[1:]).closed_orientation() == 0
    assert rz.Mesh(box.vertices, np.vstack([box.faces, box.faces[:1]])).closed_orientation() == 0
    split = box.copy()
    split.unmerge_vertices()                     # a face's own corners: shared positions
    assert len(split.vertices) == 36
    assert rz.Mesh(split.vertices, split.faces).closed_orientation() == 1
    assert rz.Mesh(split.vertices, split.faces[1:]).closed_orientation() == 0
    assert rz.Mesh(split.vertices, split.faces[:, ::-1]).closed_orientation() == -1
    moved = split.vertices.copy()
    moved[0] += 1e-3                             # one corner off its neighbours': a crack
    assert rz.Mesh(moved, split.faces).closed_orientation() == 0
    mesh = rz.Mesh(box.vertices, box.faces)
    assert mesh.closed_orientation() == 1
    mesh.faces[:] = mesh.faces[:, ::-1]          # in place
    assert mesh.closed_orientation() == -1
    mesh.vertices[:] *= -1.0                     # a point reflection turns it outward again
    assert mesh.closed_orientation() == 1


def test_the_stored_default_meshes_are_what_trimesh_builds():
    """The built-in scene's meshes come from a file (no trimesh import); they must be
    exactly what trimesh.creation makes of ``DEFAULT_PRIMITIVES``, and the scene's Mesh
    objects exactly what ``Mesh.from_trimesh`` makes of them. Vertices and faces bit for
    bit; normals to the last bits: trimesh sums face normals with NumPy, whose vectorised
    loops add in an order set by the CPU's vector width (the file was written on an
    AVX-512 machine; an AVX2 one differs in the last bit of one normal in eight)."""
    import trimesh.creation as tc
    from rasterizer.scene import DEFAULT_PRIMITIVES, default_meshes
    stored = default_meshes()
    assert list(stored) == ["floor", "sphere", "torus", "cube"]
    scene = rz.default_scene()
    for obj, (name, (function, keywords)) in zip(scene.objects, DEFAULT_PRIMITIVES.items()):
        tm = getattr(tc, function)(**keywords)
        vertices, faces, normals = stored[name]
        np.testing.assert_array_equal(vertices, tm.vertices)
        np.testing.assert_array_equal(faces, tm.faces)
        np.testing.assert_allclose(normals, tm.vertex_normals, rtol=0, atol=1e-15)
        want = rz.Mesh.from_trimesh(tm)
        for field in ("vertices", "faces"):
            np.testing.assert_array_equal(getattr(obj.mesh, field), getattr(want, field))
        np.testing.assert_allclose(obj.mesh.normals, want.normals, rtol=0,
                                   atol=np.finfo(obj.mesh.normals.dtype).eps)
