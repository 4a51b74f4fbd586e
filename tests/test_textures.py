"""Textures: sampling conventions, wrap modes, mipmaps, level of detail from exact
derivatives, filters, alpha masks, normal maps, sRGB; fast against reference."""

import numba
import numpy as np
import pytest

import rasterizer as rz
from rasterizer import reference
from rasterizer.pack import pack_scene
from rasterizer.pipeline import render as fast_render
from shading import textures
from shading.normal_maps import compute_tangents
from shading.textures import Texture, build_mipmaps, sample_bilinear, srgb_to_linear

from conftest import mesh_path

IMAGE = np.array([[[1.0, 0, 0], [0, 1.0, 0]],        # top row: red, green
                  [[0, 0, 1.0], [1.0, 1.0, 1.0]]])   # bottom row: blue, white


def kernel_sample(image, u, v):
    flat = np.c_[image.reshape(-1, 3), np.ones(image.shape[0] * image.shape[1])]
    return np.array(sample_bilinear(flat.astype(np.float32), 0, image.shape[1],
                                    image.shape[0], u, v))


@pytest.mark.parametrize("uv,expect", [
    ((0.25, 0.25), [0, 0, 1]),         # bottom-left texel centre: blue
    ((0.75, 0.75), [0, 1, 0]),         # top-right: green
    ((0.25, 0.75), [1, 0, 0]),         # top-left: red
    ((0.5, 0.25), [0.5, 0.5, 1.0]),    # halfway between blue and white
    ((1.25, -0.75), [0, 0, 1]),        # repeat wrapping
    ((0.0, 0.25), [0.5, 0.5, 1.0]),    # u = 0 is halfway between the last and first texel
])
def test_sampling_conventions(uv, expect):
    np.testing.assert_allclose(kernel_sample(IMAGE, *uv), expect, atol=1e-6)
    levels = [np.c_[IMAGE.reshape(-1, 3), np.ones(4)].reshape(2, 2, 4)]
    got = reference.sample_texture(levels, np.array([uv]), np.zeros((1, 4)),
                                   rz.Material(filter="bilinear"))
    np.testing.assert_allclose(got[0, :3], expect, atol=1e-6)


def test_uint8_grey_and_rgba_images():
    t = Texture(np.full((3, 4), 255, np.uint8))
    assert t.image.shape == (3, 4, 3) and t.image.dtype == np.float32 and t.image.max() == 1.0
    assert not t.has_alpha and t.alpha.shape == (3, 4)
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[0, 0, 3] = 255
    rgba_t = Texture(rgba)
    assert rgba_t.image.shape == (2, 2, 3) and rgba_t.has_alpha
    assert rgba_t.alpha.tolist() == [[1.0, 0.0], [0.0, 0.0]]
    with pytest.raises(TypeError, match="Texture.image: integer images must be uint8"):
        Texture(np.zeros((2, 2, 3), np.uint16))


def test_texture_from_file(tmp_path):
    import imageio.v3 as iio
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3) * 10
    iio.imwrite(tmp_path / "t.png", img)
    t = Texture(tmp_path / "t.png")
    np.testing.assert_allclose(t.image * 255, img, atol=1e-4)
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="Texture.image: cannot read"):
        Texture(tmp_path / "broken.png")


# ----------------------------------------------------------------------------- mipmaps

def test_mip_sizes_and_box_filter_odd_and_non_square():
    img = np.arange(5 * 3, dtype=np.float64).reshape(3, 5, 1)      # 5 wide, 3 high
    levels = build_mipmaps(img)
    assert [lv.shape[:2] for lv in levels] == [(3, 5), (1, 2), (1, 1)]
    # rows: 3 -> 1 (the mean of all three); columns: 5 -> 2, footprints [0, 2.5), [2.5, 5)
    col_means = img[:, :, 0].mean(axis=0)
    a = col_means
    np.testing.assert_allclose(levels[1][0, :, 0], [(a[0] + a[1] + 0.5 * a[2]) / 2.5,
                                                    (0.5 * a[2] + a[3] + a[4]) / 2.5])
    np.testing.assert_allclose(levels[2][0, 0, 0], img.mean())    # the box filter keeps the mean
    even = np.arange(16.0).reshape(4, 4, 1)
    np.testing.assert_array_equal(build_mipmaps(even)[1][:, :, 0], [[2.5, 4.5], [10.5, 12.5]])


@pytest.mark.parametrize("shape", [(7, 5), (1, 9), (64, 33), (6, 6)])
def test_mipmaps_match_the_reference_construction(shape):
    rng = np.random.default_rng(len(shape) + shape[0])
    img = rng.random(shape + (4,))
    ours, theirs = build_mipmaps(img), reference.mip_levels(img)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_mipmaps_built_once_per_texture():
    tex = Texture(np.random.default_rng(0).random((16, 8, 3)))
    scene = _quad_scene(rz.Material(texture=tex))
    first = tex.mipmaps()
    pack_scene(scene)
    renderer = rz.Renderer(8, 8)
    renderer.render(scene)
    renderer.render(scene)
    assert tex.mipmaps() is first
    tex.image = tex.image.copy()            # a new image: rebuilt
    assert tex.mipmaps() is not first
    assert tex.mipmaps("srgb") is not tex.mipmaps()


# ----------------------------------------------------------------------------- helpers

def _quad(size=1.0, uv_scale=1.0, uv_offset=0.0):
    """A square in the z = 0 plane facing +z, UV (0, 0) at its bottom-left."""
    v = np.array([[-size, -size, 0], [size, -size, 0], [size, size, 0], [-size, size, 0]])
    uv = (np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * uv_scale + uv_offset)
    return rz.Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 0, 1.0], (4, 1)), uv=uv)


def _quad_scene(material, shading="unlit", mesh=None, lights=(), extra=()):
    camera = rz.Camera.orthographic((0, 0, 5), (0, 0, 0), (0, 1, 0), height=2.0, near=1,
                                    far=10)
    objects = [rz.Object(mesh or _quad(), material, shading=shading), *extra]
    return rz.Scene(camera, list(lights), 0.0, objects, background=(0, 0, 0))


def _both(scene, w, h, **kw):
    return fast_render(scene, w, h, **kw), reference.render(scene, w, h, **kw)


# ----------------------------------------------------------------------------- LOD, wraps

def _stripes():
    """64 x 64: columns white, black, black, black, ... (level 1: 0.5, 0, 0.5, 0, ...;
    level 2: 0.25 everywhere)."""
    img = np.zeros((64, 64, 3))
    img[:, np.arange(64) % 4 == 0] = 1.0
    return Texture(img)


@pytest.mark.parametrize("size,expect", [
    (64, [255, 0, 0, 0]),       # one texel per pixel: level 0, texel centres
    (32, [128, 0, 128, 0]),     # two: level 1, its texel centres (0.5 -> 128)
    (16, [64, 64, 64, 64]),     # four: level 2 (0.25 -> 64)
])
def test_level_of_detail_from_exact_derivatives(size, expect):
    scene = _quad_scene(rz.Material(diffuse=1.0, texture=_stripes()))
    for frame in _both(scene, size, size, outputs=()):
        assert frame.color[size // 2, :4, 0].tolist() == expect
        assert np.all(frame.color[:, :, 0] == frame.color[:1, :, 0])     # every row alike


def test_bilinear_ignores_the_mip_levels():
    scene = _quad_scene(rz.Material(diffuse=1.0, texture=_stripes(), filter="bilinear"))
    for frame in _both(scene, 16, 16, outputs=()):
        # level 0 halfway between columns 4k + 1 and 4k + 2: both black
        assert frame.color[8, :4, 0].tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("wrap,expect", [
    ("repeat", "RGRGRG"), ("clamp", "RRRGGG"), ("mirror", "GRRGGR"),
    (("mirror", "repeat"), "GRRGGR"),
])
def test_wrap_modes(wrap, expect):
    tex = Texture(np.array([[[1.0, 0, 0], [0, 1.0, 0]]]))           # red | green
    quad = _quad(uv_scale=3.0, uv_offset=-1.0)                          # u from -1 to 2
    scene = _quad_scene(rz.Material(diffuse=1.0, texture=tex, filter="nearest", wrap=wrap),
                        mesh=quad)
    for frame in _both(scene, 12, 12, outputs=()):
        row = frame.color[6, 1::2]                                      # one pixel per half unit
        assert "".join("R" if p[0] else "G" for p in row) == expect


@numba.njit
def _log2_of(q):
    out = np.empty_like(q)
    for i in range(q.size):
        out[i] = textures._log2(q[i])
    return out


def test_log2_without_a_library_call_is_within_a_few_ulps():
    q = np.concatenate([np.exp2(np.random.default_rng(0).uniform(-1000, 1000, 100000)),
                        1.0 + np.random.default_rng(1).uniform(-1e-6, 1e-6, 1000),
                        [1.0, 2.0, 0.5, 3.0, 2.0 ** 0.5, np.nextafter(2.0 ** 0.5, 2.0),
                         np.finfo(float).max, np.finfo(float).tiny]])
    got, want = _log2_of(q), np.log2(q)
    assert np.all(np.abs(got - want) <= 4 * np.spacing(np.maximum(np.abs(want), 1.0)))
    assert _log2_of(np.array([np.inf]))[0] == 1024.0
    assert _log2_of(np.array([5e-324]))[0] < -1022         # subnormal: only the sign counts


@numba.njit
def _wraps_of(i, n, mode, pow2):
    out = np.empty((i.size, 4), np.int64)
    for k in range(i.size):
        out[k, 0], out[k, 1] = textures._wrap_pair(i[k], n, mode)
        out[k, 2], out[k, 3] = textures._wrap_lanes(i[k], n, mode, pow2)
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 5, 6, 7, 8, 64, 1000, 1024, 16384])
def test_branch_free_wrap_matches_the_wrap_pair(n):
    i = np.r_[np.arange(-5 * n - 3, 5 * n + 3), np.random.default_rng(n).integers(
        -2 ** 40, 2 ** 40, 20000)].astype(np.int64)
    for mode in textures.WRAPS.values():
        out = _wraps_of(i, n, mode, n & (n - 1) == 0)
        assert np.array_equal(out[:, :2], out[:, 2:]), mode
    # beyond exactness (|i| >= 2^52 / n) still an index of the level
    huge = np.array([-2 ** 63, 2 ** 63 - 1, -2 ** 62 - 7, 2 ** 60 + 12345], np.int64)
    for mode in textures.WRAPS.values():
        out = _wraps_of(huge, n, mode, n & (n - 1) == 0)
        assert np.all((out[:, 2:] >= 0) & (out[:, 2:] < n)), mode


@pytest.mark.parametrize("filt", ["nearest", "bilinear", "trilinear"])
@pytest.mark.parametrize("wrap", ["repeat", "clamp", "mirror", ("mirror", "clamp")])
@pytest.mark.parametrize("shape", [(6, 5), (16, 16), (3, 32)])
def test_filters_and_wraps_match_the_reference_on_odd_sizes(filt, wrap, shape):
    """The vectorised nearest/bilinear/trilinear paths on sizes that are not powers of two
    (the float modulo), non-square ones (levels of 1 texel on one side), every wrap mode, with
    UVs from -2 to 3 in perspective (every level of detail)."""
    img = np.random.default_rng(sum(shape)).random((*shape, 3))
    v = np.array([[-50, 0, 0], [50, 0, 0], [50, 0, -100], [-50, 0, -100]], float)
    uv = np.array([[-2, -2], [3, -2], [3, 3], [-2, 3]], float)
    mesh = rz.Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 1.0, 0], (4, 1)), uv=uv)
    camera = rz.Camera.look_at((0, 3.0, 2), (0, 0.0, -10), (0, 1, 0), fov_y_deg=50, near=0.1,
                               far=200)
    mat = rz.Material(diffuse=1.0, texture=Texture(img), filter=filt, wrap=wrap)
    scene = rz.Scene(camera, [], 0.0, [rz.Object(mesh, mat, shading="unlit")])
    fast, ref = _both(scene, 64, 48)
    assert np.array_equal(fast.object_id, ref.object_id)
    assert (fast.object_id >= 0).sum() > 1500
    diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max(axis=2)
    assert diff.max() <= 1


def _checker_plane(filter, stripes=False):
    """A 1-texel checkerboard (8 x 8, repeated 40 times; or stripes along v) on a ground
    plane seen at a grazing angle."""
    pattern = np.indices((8, 8))[1] % 2 if stripes else np.indices((8, 8)).sum(axis=0) % 2
    img = pattern[:, :, None] * np.ones((1, 1, 3))
    v = np.array([[-50, 0, 0], [50, 0, 0], [50, 0, -100], [-50, 0, -100]], float)
    uv = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
    mesh = rz.Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 1.0, 0], (4, 1)), uv=uv)
    camera = rz.Camera.look_at((0, 1.0, 2), (0, 0.6, -10), (0, 1, 0), fov_y_deg=40, near=0.1,
                               far=200)
    mat = rz.Material(diffuse=1.0, texture=Texture(img), filter=filter)
    return rz.Scene(camera, [], 0.0, [rz.Object(mesh, mat, shading="unlit")])


def test_checkerboard_far_rows_converge_to_the_mean_with_trilinear():
    stats = {}
    for filt in ("bilinear", "trilinear"):
        frame = fast_render(_checker_plane(filt), 160, 120, outputs=("object_id",))
        rows = np.nonzero((frame.object_id >= 0).any(axis=1))[0][:10]   # the far rows
        far = frame.color[rows][:, :, 0][frame.object_id[rows] >= 0] / 255.0
        stats[filt] = (far.mean(), far.std())
    mean, std = stats["trilinear"]
    assert abs(mean - 0.5) < 0.02 and std < 0.02
    assert stats["bilinear"][1] > 0.12          # aliased: texels land on pixels at random


def test_filters_match_the_reference_on_the_plane():
    for filt in ("nearest", "bilinear", "trilinear", "anisotropic"):
        fast, ref = _both(_checker_plane(filt), 80, 60)
        assert np.array_equal(fast.object_id, ref.object_id)
        diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max(axis=2)
        assert (diff <= 1).mean() >= 0.9999, filt


def test_anisotropic_keeps_the_stripes_trilinear_blurs():
    """Stripes along the view direction: the footprint is long along v (where the
    texture is constant) and narrow along u, so trilinear (sized by the long axis) blurs
    them to grey where anisotropic filtering keeps them."""
    contrast = {}
    for filt in ("trilinear", "anisotropic"):
        frame = fast_render(_checker_plane(filt, stripes=True), 160, 120, outputs=("object_id",))
        rows = np.nonzero((frame.object_id >= 0).any(axis=1))[0][5:15]
        band = frame.color[rows][:, :, 0][frame.object_id[rows] >= 0] / 255.0
        contrast[filt] = band.std()
    assert contrast["trilinear"] < 0.03 and contrast["anisotropic"] > 0.15


# ----------------------------------------------------------------------------- masks

def _checker_alpha(n=8):
    rgba = np.ones((n, n, 4))
    rgba[:, :, 3] = np.indices((n, n)).sum(axis=0) % 2 == 0     # opaque where row+col even
    return Texture(rgba)


@pytest.mark.parametrize("samples", [1, 4])
def test_alpha_mask_leaves_exactly_the_opaque_squares(samples):
    mat = rz.Material(diffuse=1.0, texture=_checker_alpha(), alpha_mode="mask")
    behind = rz.Object(rz.Mesh(np.array([[-2, -2, -1], [2, -2, -1], [2, 2, -1], [-2, 2, -1.0]]),
                               [[0, 1, 2], [0, 2, 3]]), rz.Material(diffuse=0.5),
                       shading="unlit")
    scene = _quad_scene(mat, extra=[behind])
    opaque = np.kron(np.indices((8, 8)).sum(axis=0) % 2 == 0, np.ones((8, 8), bool))
    for frame in _both(scene, 64, 64, samples=samples, outputs=("object_id", "depth")):
        assert np.array_equal(frame.object_id, np.where(opaque, 0, 1))
        np.testing.assert_allclose(frame.depth, np.where(opaque, 5.0, 6.0), rtol=1e-6)
        assert np.all(frame.color[~opaque] == 128) and np.all(frame.color[opaque] == 255)
    alone = _quad_scene(mat)
    for frame in _both(alone, 64, 64, samples=samples, outputs=("coverage",)):
        assert np.array_equal(frame.coverage, opaque.astype(np.float32))


def test_alpha_mask_ids_match_the_reference_in_perspective():
    mat = rz.Material(diffuse=1.0, texture=_checker_alpha(16), alpha_mode="mask",
                      alpha_cutoff=0.3)
    scene = _quad_scene(mat)
    scene.camera = rz.Camera.look_at((1.2, 0.7, 2.5), (0, 0, 0), (0, 1, 0), fov_y_deg=50)
    for samples in (1, 4):
        fast, ref = _both(scene, 96, 72, samples=samples,
                          outputs=("object_id", "face_id", "coverage"))
        assert np.array_equal(fast.object_id, ref.object_id)
        assert np.array_equal(fast.face_id, ref.face_id)
        np.testing.assert_array_equal(fast.coverage, ref.coverage)
        assert 0.2 < (fast.object_id == 0).mean() < 0.6        # the holes are there


# ----------------------------------------------------------------------------- normal maps

def _height_normals(n):
    """Texel normals of the height field h(u, v) = 0.05 sin(2 pi u) over a quad 2 wide
    (u = (x + 1) / 2): n = normalize(-dh/dx, 0, 1)."""
    u = (np.arange(n) + 0.5) / n
    slope = 0.05 * 2 * np.pi * np.cos(2 * np.pi * u) / 2.0         # dh/dx
    normal = np.stack([-slope, np.zeros(n), np.ones(n)], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal, u


def test_normal_map_lights_like_the_analytic_normals():
    normal, u = _height_normals(256)
    img = np.tile(((normal + 1) / 2)[None], (256, 1, 1))
    mat = rz.Material(diffuse=1.0, normal_texture=Texture(img), filter="bilinear")
    light = rz.DirectionalLight(np.array([-0.6, 0.0, -0.8]), 1.0)
    scene = _quad_scene(mat, shading="phong", lights=[light])
    w = 64
    for frame in _both(scene, w, w, outputs=("normal",)):
        px_u = (np.arange(w) + 0.5) / w
        n = np.stack([np.interp(px_u, u, normal[:, 0]), np.zeros(w), np.interp(px_u, u, normal[:, 2])], 1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        expect = np.clip(n @ np.array([0.6, 0.0, 0.8]), 0, 1)
        np.testing.assert_allclose(frame.color[w // 2, :, 0] / 255.0, expect, atol=2.5 / 255)
        np.testing.assert_allclose(frame.normal[w // 2], n, atol=2e-3)
    flat = fast_render(_quad_scene(rz.Material(diffuse=1.0), shading="phong", lights=[light]),
                       w, w, outputs=())
    assert np.all(flat.color[w // 2, :, 0] == 204)               # 0.8: without the map


def test_normal_map_on_a_rotated_mirrored_object_matches_the_reference():
    normal, _ = _height_normals(32)
    img = np.tile(((normal + 1) / 2)[None], (32, 1, 1))
    mat = rz.Material(diffuse=(0.9, 0.6, 0.3), specular=0.4, shininess=20,
                      normal_texture=Texture(img), normal_scale=3.0)
    transform = np.diag([-1.0, 1.0, 1.0, 1.0])                     # mirrored: handedness flips
    transform[:3, :3] = transform[:3, :3] @ np.array([[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]])
    obj = rz.Object(_quad(), mat, transform, shading="phong", two_sided=True)
    camera = rz.Camera.look_at((0.5, 0.3, 3), (0, 0, 0), (0, 1, 0), fov_y_deg=45)
    scene = rz.Scene(camera, [rz.PointLight((1, 2, 3), 1.0)], 0.1, [obj])
    fast, ref = _both(scene, 64, 48)
    assert np.array_equal(fast.object_id, ref.object_id)
    assert np.abs(fast.color.astype(int) - ref.color.astype(int)).max() <= 1
    np.testing.assert_allclose(fast.normal, ref.normal, atol=1e-4)


def test_tangents_follow_u_and_record_handedness():
    q = _quad()
    t = compute_tangents(q.vertices, q.faces, q.normals, q.uv)
    np.testing.assert_allclose(t, np.tile([1, 0, 0, 1.0], (4, 1)), atol=1e-6)
    flipped = compute_tangents(q.vertices, q.faces, q.normals, q.uv * [-1, 1])
    np.testing.assert_allclose(flipped, np.tile([-1, 0, 0, -1.0], (4, 1)), atol=1e-6)


# ----------------------------------------------------------------------------- colour spaces

def test_srgb_round_trip():
    tex = np.full((4, 4, 3), 128, np.uint8)
    mat = rz.Material(diffuse=1.0, texture=Texture(tex), texture_color_space="srgb")
    scene = _quad_scene(mat)
    for encoding, expect in (("srgb", 128), ("linear", round(255 * srgb_to_linear(128 / 255)))):
        for samples in (1, 4):
            for frame in _both(scene, 8, 8, samples=samples, output_encoding=encoding):
                assert np.all(frame.color == expect), (encoding, samples)
    assert round(255 * srgb_to_linear(128 / 255)) == 55


def test_srgb_output_keeps_the_background_byte():
    scene = _quad_scene(rz.Material(diffuse=1.0))
    scene.objects[0].transform = np.diag([0.5, 0.5, 1.0, 1.0])
    scene.background = np.array([0.2, 0.4, 0.6])
    for samples in (1, 4):
        for frame in _both(scene, 16, 16, samples=samples, output_encoding="srgb"):
            assert frame.color[0, 0].tolist() == [51, 102, 153]
            assert frame.color[8, 8].tolist() == [255, 255, 255]


# ----------------------------------------------------------------------------- validation

@pytest.mark.parametrize("kw,message", [
    (dict(filter="cubic"), "Material.filter: must be one of 'nearest', 'bilinear', "
                           "'trilinear', 'anisotropic', got 'cubic'"),
    (dict(wrap="border"), r"Material.wrap\[0\]: must be one of 'repeat', 'clamp', 'mirror'"),
    (dict(wrap=("repeat",)), "Material.wrap: must be one of"),
    (dict(max_anisotropy=0), "Material.max_anisotropy: must be an integer 1..16, got 0"),
    (dict(max_anisotropy=32), "Material.max_anisotropy: must be an integer 1..16, got 32"),
    (dict(alpha_mode="blend"), "Material.alpha_mode: must be one of 'opaque', 'mask', "
                               "got 'blend'"),
    (dict(alpha_cutoff=1.5), "Material.alpha_cutoff: must be <= 1, got 1.5"),
    (dict(texture_color_space="rec709"), "Material.texture_color_space: must be one of"),
    (dict(normal_texture=np.zeros((2, 2, 2))), r"Material.normal_texture: must have shape"),
])
def test_bad_texture_settings(kw, message):
    with pytest.raises(ValueError, match=message):
        rz.Material(**kw)


def test_bad_output_encoding():
    scene = _quad_scene(rz.Material())
    for call in (lambda: fast_render(scene, 4, 4, output_encoding="gamma"),
                 lambda: reference.render(scene, 4, 4, output_encoding="gamma"),
                 lambda: rz.Renderer(4, 4, output_encoding=None)):
        with pytest.raises(ValueError, match="output_encoding: must be one of 'linear', "
                                             "'srgb', got"):
            call()


# ----------------------------------------------------------------------------- real mesh

def test_textured_head_matches_the_reference_with_every_filter():
    path = mesh_path("african_head/african_head.obj")
    mesh = rz.Mesh.load(path)
    tex = Texture(path.parent / "african_head_diffuse.tga")
    camera = rz.Camera.look_at((0.8, 0.3, 2.6), (0, 0, 0), (0, 1, 0), fov_y_deg=40)
    for filt in ("trilinear", "anisotropic"):
        for samples in (1, 4):
            scene = rz.Scene(camera, [rz.DirectionalLight((-0.3, -0.2, -1), 1.0)], 0.1,
                             [rz.Object(mesh, rz.Material(texture=tex, filter=filt,
                                                          texture_color_space="srgb"))])
            fast, ref = _both(scene, 120, 90, samples=samples, output_encoding="srgb")
            assert np.array_equal(fast.object_id, ref.object_id)
            assert np.array_equal(fast.face_id, ref.face_id)
            diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max(axis=2)
            assert (diff <= 1).mean() >= 0.9999, (filt, samples)
