"""Packing scenes into arrays, and refreshing a packed scene in place (rasterizer.pack)."""

import gc

import numpy as np

import rasterizer as rz
from rasterizer.pack import pack_scene, refresh_packed
from rasterizer.pipeline import render_packed

QUAD_V = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
QUAD_F = [[0, 1, 2], [0, 2, 3]]
QUAD_UV = [(0, 0), (1, 0), (1, 1), (0, 1)]


def quad(texture=None):
    mesh = rz.Mesh(QUAD_V, QUAD_F, uv=QUAD_UV)
    return rz.Object(mesh, rz.Material(0.8, texture=texture), shading="unlit")


def scene(*objects):
    return rz.Scene(rz.Camera.look_at((0, 0, 3)), [], 1.0, list(objects))


def test_a_new_mesh_is_never_taken_for_the_packed_one():
    """refresh_packed compared id()s: once the packed mesh was freed, a new Mesh at the
    same address passed for it. The packed scene now holds what it packed."""
    packed = pack_scene(scene(quad()))
    gc.collect()
    for _ in range(50):             # CPython hands a freed block straight back out
        other = rz.Object(rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]]))
        assert not refresh_packed(packed, scene(other))


def test_new_arrays_and_swapped_textures_need_a_repack():
    obj = quad(rz.Texture(np.zeros((2, 2, 3), np.uint8)))
    packed = pack_scene(scene(obj))
    assert refresh_packed(packed, scene(obj))
    obj.mesh.faces = obj.mesh.faces[::-1].copy()                # a new array, same Mesh
    assert not refresh_packed(packed, scene(obj))
    packed = pack_scene(scene(obj))
    obj.material.texture = rz.Texture(np.full((2, 2, 3), 255, np.uint8))   # swapped
    assert not refresh_packed(packed, scene(obj))


def test_a_refused_refresh_changes_nothing():
    a, b = quad(), quad()
    packed = pack_scene(scene(a, b))
    before = {k: v.copy() for k, v in vars(packed).items() if isinstance(v, np.ndarray)}
    moved = rz.Object(a.mesh, a.material, np.diag([2.0, 2, 2, 1]))
    textured = rz.Object(b.mesh, rz.Material(texture=rz.Texture(np.zeros((2, 2, 3), np.uint8))))
    assert not refresh_packed(packed, scene(moved, textured))   # object 1 gained a texture
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(packed, key), value, err_msg=key)


def test_an_accepted_refresh_renders_like_a_fresh_pack():
    obj = quad()
    packed = pack_scene(scene(obj))
    moved = scene(rz.Object(obj.mesh, rz.Material((0.2, 0.9, 0.4)), np.diag([0.5, 0.5, 1, 1]),
                            shading="unlit"))
    assert refresh_packed(packed, moved)
    cam = moved.camera
    np.testing.assert_array_equal(render_packed(packed, cam, 32, 32).color,
                                  render_packed(pack_scene(moved), cam, 32, 32).color)


def test_a_refresh_after_a_render_takes_the_new_modes():
    """What a packed scene's objects use (flat, Gouraud, ...) is kept between frames with
    the modes it came from: a refresh that rewrites the modes in place must not render
    with the old ones (flat needs the faces lit in setup, which phong skips)."""
    mesh = quad().mesh

    def lit(shading):
        obj = rz.Object(mesh, rz.Material((0.2, 0.9, 0.4), specular=0.5), shading=shading)
        return rz.Scene(rz.Camera.look_at((0, 0, 3)), [rz.PointLight((0.5, 0.5, 1.0))], 0.1,
                        [obj])
    packed = pack_scene(lit("phong"))
    cam = lit("phong").camera
    images = {"phong": render_packed(packed, cam, 32, 32).color}
    for shading in ("flat", "gouraud", "unlit", "phong"):
        assert refresh_packed(packed, lit(shading))
        images[shading] = render_packed(packed, cam, 32, 32).color
        np.testing.assert_array_equal(images[shading],
                                      render_packed(pack_scene(lit(shading)), cam, 32, 32).color)
    assert len({image.tobytes() for image in images.values()}) == 4     # all four differ


def test_a_renderer_shows_a_swapped_texture():
    black, white = (rz.Texture(np.full((2, 2, 3), v, np.uint8)) for v in (0, 255))
    obj = quad(black)
    s = scene(obj)
    renderer = rz.Renderer(16, 16, outputs=())
    assert renderer.render(s).color[8, 8].tolist() == [0, 0, 0]
    obj.material.texture = white
    assert renderer.render(s).color[8, 8].tolist() == [204, 204, 204]      # 0.8 * 255


def test_constant_objects_are_flat_or_unlit_without_colour_sources():
    """The shade pass writes these objects' pixels from one colour per piece: flat ones
    unless a light has shadow maps, unlit ones unless the normal is wanted, neither
    with vertex colours or a texture."""
    mesh = rz.Mesh(QUAD_V, QUAD_F, uv=QUAD_UV)
    coloured = rz.Mesh(QUAD_V, QUAD_F, vertex_colors=np.ones((4, 3)))
    texture = rz.Texture(np.zeros((2, 2, 3), np.uint8))
    objects = [rz.Object(mesh, shading="flat"), rz.Object(mesh, shading="unlit"),
               rz.Object(mesh, shading="phong"), rz.Object(mesh, shading="gouraud"),
               rz.Object(coloured, shading="flat"),
               rz.Object(mesh, rz.Material(texture=texture), shading="unlit")]
    packed = pack_scene(scene(*objects))
    assert packed.constant_objects(False, False).tolist() == [1, 1, 0, 0, 0, 0]
    assert packed.constant_objects(True, False).tolist() == [1, 0, 0, 0, 0, 0]
    assert packed.constant_objects(False, True).tolist() == [0, 1, 0, 0, 0, 0]
    assert packed.constant_objects(True, True).shape == (0,)        # none
    assert pack_scene(scene(objects[2])).constant_objects(False, False).shape == (0,)


def test_a_mask_that_cannot_cut_is_packed_as_opaque():
    """An alpha mask is packed as one (its pieces take the masked raster path) only when
    some texel's alpha is below the cutoff: a lookup is a weighted mean of texels, so
    one whose every alpha passes draws the same pixels as the opaque material, without
    the per-entry alpha test."""
    rgba = np.ones((4, 4, 4))
    rgba[:, :, 3] = 0.75                            # (exact in float32)
    tex = rz.Texture(rgba)
    for cutoff, masked in ((0.5, False), (0.75, True), (0.9, True)):
        obj = quad(tex)
        obj.material = rz.Material(0.8, texture=tex, alpha_mode="mask", alpha_cutoff=cutoff)
        packed = pack_scene(scene(obj))
        assert packed.has_alpha_masks == masked, cutoff
        frame = render_packed(packed, scene(obj).camera, 24, 16)
        assert (frame.object_id >= 0).any() == (cutoff <= 0.75), cutoff
    opaque = quad(tex)
    cut = quad(tex)
    cut.material = rz.Material(0.8, texture=tex, alpha_mode="mask", alpha_cutoff=0.5)
    assert (render_packed(pack_scene(scene(cut)), scene(cut).camera, 24, 16)
            == render_packed(pack_scene(scene(opaque)), scene(opaque).camera, 24, 16))
    # a new alpha array is looked at again
    tex.alpha = np.where(np.eye(4, dtype=bool), np.float32(0.0), tex.alpha)
    assert pack_scene(scene(cut)).has_alpha_masks
