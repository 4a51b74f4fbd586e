"""Stage 5's raster pass at several samples per pixel, and the depth-only render, against
hand-computed coverage and the reference renderer's depth test."""

import numpy as np
import pytest
import trimesh

import rasterizer as rz
from conftest import screen_camera, screen_scene, window_to_world
from rasterizer import reference
from rasterizer.conventions import SAMPLE_PATTERNS
from rasterizer.limits import SAMPLE_COUNTS
from rasterizer.pack import pack_scene
from rasterizer.pipeline import render_depth


def depth_of(scene, width, height, samples):
    return render_depth(pack_scene(scene), scene.camera.view_projection(width, height),
                        width, height, samples)


@pytest.mark.parametrize("samples", SAMPLE_COUNTS)
def test_a_vertical_edge_through_a_pixel_covers_the_samples_left_of_it(samples):
    # A big triangle whose right edge is the vertical line x = 2.5 + 3/16 (window units):
    # in pixel column 2 (centre x = 2.5) exactly the samples with offset dx < 3/16 are
    # covered (the edge is a right edge: a sample on it is outside); columns 0-1 are full.
    x_edge = 2.5 + 3 / 16
    scene = screen_scene([[(-20, -20), (x_edge, -20), (x_edge, 40)]], 8, 8)
    covered = np.isfinite(depth_of(scene, 8, 8, samples))
    want = sum(1 for dx, _ in SAMPLE_PATTERNS[samples] if dx < 3)
    assert np.all(covered[:, :2].sum(axis=2) == samples)
    assert np.all(covered[:, 2].sum(axis=1) == want)
    assert not covered[:, 3:].any()
    assert 0 < want < samples or samples == 1


@pytest.mark.parametrize("samples", SAMPLE_COUNTS)
def test_two_triangles_sharing_an_edge_cover_each_sample_once(samples):
    # A quad split along a diagonal through sample positions: per sample, exactly one of
    # the two triangles covers it, and together they cover the quad's samples.
    a, b, c, d = (1.25, 1.0), (13.0, 1.5), (12.5, 14.0), (0.5, 12.75)
    first = depth_of(screen_scene([[a, b, c]], 16, 16), 16, 16, samples)
    second = depth_of(screen_scene([[a, c, d]], 16, 16), 16, 16, samples)
    both = depth_of(screen_scene([[a, b, c], [a, c, d]], 16, 16), 16, 16, samples)
    one, two = np.isfinite(first), np.isfinite(second)
    assert not (one & two).any()
    np.testing.assert_array_equal(one | two, np.isfinite(both))
    assert (one | two).sum() > 100 * samples


def test_a_fully_covered_pixel_has_every_sample():
    scene = screen_scene([[(-5, -5), (40, -5), (-5, 40)]], 8, 8)
    for samples in SAMPLE_COUNTS:
        assert np.isfinite(depth_of(scene, 8, 8, samples)).all()


def test_depth_only_equals_the_reference_depth_test():
    # At one sample per pixel the nearest z/w is the reference's, bit for bit (and inf
    # where nothing is drawn), on overlapping, clipped and culled geometry.
    objs = [rz.Object(trimesh.creation.icosphere(3, 1.0), cull="back"),
            rz.Object(trimesh.creation.box((3, 0.2, 3)), transform=np.diag([1, 1, 1.0, 1]))]
    cam = rz.Camera.look_at((0.5, 1.5, 2.2), (0, 0, 0), fov_y_deg=70, near=0.8, far=3.0)
    scene = rz.Scene(cam, objects=objs)
    W, H = 70, 50
    buf = reference._Buffers(W, H)
    view_proj = cam.view_projection(W, H)
    for k, obj in enumerate(objs):
        reference.rasterize_object(obj, k, view_proj, W, H, buf)
    z = depth_of(scene, W, H, 1)[:, :, 0]
    np.testing.assert_array_equal(z, buf.z)
    assert np.isfinite(z).mean() > 0.3 and np.isinf(z).any()


@pytest.mark.parametrize("samples", [1, 4])
def test_depth_only_runs_the_alpha_test_of_masked_objects(samples):
    # A quad whose texture is transparent on a checkerboard of texels, in front of a box:
    # the depth-only pass (render_depth, and a shadow map's) draws the box through the
    # holes, the reference's depth test at every sample, bit for bit.
    rgba = np.ones((6, 6, 4))
    rgba[:, :, 3] = np.indices((6, 6)).sum(axis=0) % 2
    card = rz.Object(rz.Mesh([(-1, -1, 0.5), (1, -1, 0.5), (1, 1, 0.5), (-1, 1, 0.5)],
                             [[0, 1, 2], [0, 2, 3]], uv=[(0, 0), (1, 0), (1, 1), (0, 1)]),
                     rz.Material(texture=rgba, alpha_mode="mask", filter="nearest"))
    objs = [card, rz.Object(trimesh.creation.box((3, 3, 0.2)))]
    cam = rz.Camera.look_at((0.3, 0.2, 3.0), (0, 0, 0), fov_y_deg=50, near=0.5, far=6.0)
    scene = rz.Scene(cam, objects=objs)
    W, H = 60, 44
    buf = reference._Buffers(W, H, samples)
    view_proj = cam.view_projection(W, H)
    for k, obj in enumerate(objs):
        reference.rasterize_object(obj, k, view_proj, W, H, buf)
    z = depth_of(scene, W, H, samples)
    want = buf.z[:, :, None] if samples == 1 else buf.sample_z
    np.testing.assert_array_equal(z, want)
    ids = buf.object_id
    assert (ids == 0).mean() > 0.1 and (ids == 1).mean() > 0.1      # card, box through it


def test_samples_must_be_a_supported_count():
    scene = screen_scene([[(0, 0), (4, 0), (0, 4)]], 8, 8)
    for bad in (3, 0, 32, "4", True):
        with pytest.raises(ValueError, match=r"samples: must be one of 1, 2, 4, 8, 16"):
            depth_of(scene, 8, 8, bad)


def test_screen_helpers_place_pixels_where_expected():
    # The hand-placed geometry above relies on window_to_world mapping window (x, y) to
    # that window position: a tiny triangle around pixel (row 3, col 5)'s centre.
    tri = [(5.3, 3.3), (5.8, 3.5), (5.4, 3.8)]
    z = np.isfinite(depth_of(screen_scene([tri], 8, 8), 8, 8, 1)[:, :, 0])
    assert z.sum() == 1 and z[3, 5]
    assert window_to_world([(4, 4)], 8, 8).shape == (1, 3)
    assert screen_camera(8, 8).near == 0.5


def test_edge_functions_beyond_float64s_exact_range_match_the_reference():
    # The raster and shade passes evaluate edge functions in float64 where every value a
    # piece reaches in a tile is below 2^53 (exact), and in int64 otherwise. A triangle
    # reaching ~9e5 pixels into the guard band has edge functions near 2^56 at the
    # image's pixels (int64 path); a small one in front of it has small ones (float64
    # path). Both, in one tile, at 1 and 4 samples: ids, coverage and depth as the
    # reference's, and the depth-only pass's z/w the reference's bit for bit.
    W = H = 24
    far_out = [(-9e5, -9e5), (9e5, 20.0), (20.0, 9e5)]
    pts = np.vstack([window_to_world([p], W, H, z) for p, z in zip(far_out, (-1, -1.5, -2))])
    small = window_to_world([(3.0, 4.0), (17.5, 6.25), (8.0, 19.0)], W, H, z=-0.9)
    objs = [rz.Object(rz.Mesh(small, [[0, 1, 2]]), rz.Material((0.2, 0.9, 0.4), 0.3, 8),
                      shading="gouraud"),
            rz.Object(rz.Mesh(pts, [[0, 1, 2]]), rz.Material((0.9, 0.5, 0.2), 0.5, 16),
                      shading="phong")]
    scene = rz.Scene(screen_camera(W, H), [rz.PointLight((0.0, 0.0, 1.0), 0.9)], 0.1, objs)
    sub = np.array(far_out) * 256
    (x0, y0), (x1, y1), (x2, y2) = sub
    edge_at_origin = (y1 - y2) * (128 - x1) + (x2 - x1) * (128 - y1)
    assert abs(edge_at_origin) > 2 ** 55
    outputs = ("color", "depth", "object_id", "face_id", "coverage")
    for samples in (1, 4):
        fast = rz.render(scene, W, H, outputs=outputs, samples=samples)
        ref = reference.render(scene, W, H, outputs=outputs, samples=samples)
        np.testing.assert_array_equal(fast.object_id, ref.object_id)
        np.testing.assert_array_equal(fast.coverage, ref.coverage)
        np.testing.assert_allclose(fast.depth, ref.depth, rtol=1e-5, atol=0)
        diff = np.abs(fast.color.astype(int) - ref.color.astype(int)).max()
        assert diff <= 1, f"colour differs by {diff}/255"
        assert set(np.unique(fast.object_id)) == {0, 1}
    buf = reference._Buffers(W, H)
    view_proj = scene.camera.view_projection(W, H)
    for k, obj in enumerate(objs):
        reference.rasterize_object(obj, k, view_proj, W, H, buf)
    np.testing.assert_array_equal(depth_of(scene, W, H, 1)[:, :, 0], buf.z)


def test_wide_pieces_cover_what_the_reference_covers_with_edges_on_pixel_centres():
    # Pieces wider than 16 pixels are tested per row only from the first to the last
    # column their edges may cover (``tile_raster._cover_span``, from rounded
    # reciprocals), in the colour render and the depth-only one. A fan of triangles
    # around (32.5, 30.5), its spokes through pixel centres (vertical, horizontal and
    # diagonal edges, and steep and shallow ones), with a horizontal edge on a row of
    # centres: each pixel of the fan is covered exactly once, and the ids, depth and the
    # depth-only z/w are the reference's.
    W, H = 64, 60
    c = (32.5, 30.5)
    rim = [(2.5, 0.5), (32.5, 0.5), (62.5, 0.5), (62.5, 17.5), (62.5, 30.5), (63.0, 59.5),
           (40.5, 59.5), (32.5, 59.5), (4.5, 59.5), (2.5, 41.5), (2.5, 30.5), (2.5, 9.25)]
    triangles = [(c, rim[k], rim[(k + 1) % len(rim)]) for k in range(len(rim))]
    for tri in triangles:           # counter-clockwise on screen, as the fill rule needs
        (ax, ay), (bx, by), (cx, cy) = tri
        assert (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0
    scene = screen_scene(triangles, W, H)
    outputs = ("depth", "object_id")
    fast = rz.render(scene, W, H, outputs=outputs)
    ref = reference.render(scene, W, H, outputs=outputs)
    np.testing.assert_array_equal(fast.object_id, ref.object_id)
    np.testing.assert_array_equal(fast.depth, ref.depth)
    # one piece per pixel: each triangle alone covers what it covers in the fan
    alone = [rz.render(screen_scene([tri], W, H), W, H, outputs=("object_id",)).object_id >= 0
             for tri in triangles]
    assert np.array_equal(sum(a.astype(int) for a in alone), (fast.object_id >= 0).astype(int))
    assert (fast.object_id >= 0).sum() > 0.8 * W * H
    assert len(np.unique(fast.object_id[fast.object_id >= 0])) == len(triangles)
    buf = reference._Buffers(W, H)
    for k, obj in enumerate(scene.objects):
        reference.rasterize_object(obj, k, scene.camera.view_projection(W, H), W, H, buf)
    np.testing.assert_array_equal(depth_of(scene, W, H, 1)[:, :, 0], buf.z)
    np.testing.assert_array_equal(np.isfinite(buf.z), fast.object_id >= 0)


def test_a_wide_piece_starts_its_rows_at_a_left_edge_through_pixel_centres():
    # Two pieces wider than 16 pixels sharing the vertical edge x = 20.5 (the centres of
    # column 20): the top-left rule gives the column to the piece on its right, whose
    # rows then start exactly at the edge (``_cover_span``'s bound is an integer there,
    # the case rounding must not lose). Colour and depth-only: column 20 is drawn by
    # that piece (object 2), as the reference draws it.
    W, H = 64, 56
    left = [(0.5, 2.5), (20.5, 2.5), (20.5, 50.5)]
    right = [(20.5, 2.5), (60.25, 2.5), (60.25, 50.5)]
    scene = screen_scene([left, right, [(20.5, 50.5), (20.5, 2.5), (60.25, 50.5)],
                          [(0.5, 2.5), (20.5, 50.5), (0.5, 50.5)]], W, H, cull="none")
    fast = rz.render(scene, W, H, outputs=("object_id",))
    ref = reference.render(scene, W, H, outputs=("object_id",))
    np.testing.assert_array_equal(fast.object_id, ref.object_id)
    ids = fast.object_id
    assert (ids[3:50, 20] == 2).all()
    assert np.isin(ids[3:50, 19], [0, 3]).all()
    buf = reference._Buffers(W, H)
    for k, obj in enumerate(scene.objects):
        reference.rasterize_object(obj, k, scene.camera.view_projection(W, H), W, H, buf)
    z = depth_of(scene, W, H, 1)[:, :, 0]
    np.testing.assert_array_equal(z, buf.z)
    assert np.isfinite(z[3:50, 19:22]).all()
