"""Shadows: the fast renderer's shadow maps (rasterizer.shadow_pass, shading.shadowing)
against analytic shadows and the reference renderer's exact ray casting."""

import numpy as np
import pytest
import trimesh

import rasterizer as rz
from conftest import RENDERERS, mesh_path, screen_scene
from rasterizer import reference
from rasterizer.pipeline import Workspace, pack_scene, render_packed

W, H = 120, 90


def plane(size=3.0, shading="phong", cells=12):
    """A square on y = 0 facing +y, cells x cells quads (so flat and Gouraud shading vary
    across it)."""
    t = np.linspace(-size, size, cells + 1)
    x, z = np.meshgrid(t, t)
    verts = np.column_stack([x.ravel(), np.zeros(x.size), z.ravel()])
    idx = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.c_[a, c, b], np.c_[a, d, c]])
    return rz.Object(rz.Mesh(verts, faces, normals=np.tile([0, 1.0, 0], (len(verts), 1))),
                     rz.Material(diffuse=0.8, specular=0.0), shading=shading)


def on_plane(occluder, light, shading="phong", camera=None):
    cam = camera or rz.Camera.look_at((0, 4, 4), (0, 0.3, 0), fov_y_deg=45, near=0.5, far=20)
    return rz.Scene(cam, [light], 0.2, [plane(shading=shading), occluder])


def sphere(radius=0.5, height=1.0, shading="phong"):
    obj = rz.Object(trimesh.creation.icosphere(4, radius), shading=shading)
    obj.transform[:3, 3] = (0, height, 0)
    return obj


def without_shadows(scene):
    lights = []
    for light in scene.lights:
        if isinstance(light, rz.DirectionalLight):
            lights.append(rz.DirectionalLight(light.direction, light.intensity))
        elif isinstance(light, rz.SpotLight):
            lights.append(rz.SpotLight(light.position, light.direction, light.intensity,
                                       light.inner_angle, light.outer_angle, light.attenuation))
        else:
            lights.append(rz.PointLight(light.position, light.intensity, light.attenuation))
    return rz.Scene(scene.camera, lights, scene.ambient, scene.objects, scene.background)


def shadow_mask(render, scene):
    """Pixels darker (by more than 2/255) than with the light unshadowed."""
    lit = render(without_shadows(scene), W, H).color.astype(int)
    frame = render(scene, W, H)
    return (lit - frame.color.astype(int)).max(axis=2) > 2, frame


@pytest.mark.parametrize("name", sorted(RENDERERS))
def test_a_sphere_lit_from_above_casts_the_analytic_disk(name):
    render = RENDERERS[name]
    scene = on_plane(sphere(), rz.DirectionalLight((0, -1, 0), 0.8, shadows=True))
    mask, frame = shadow_mask(render, scene)
    # The world point of every plane pixel: its camera ray meets y = 0.
    cam = scene.camera
    inv = np.linalg.inv(cam.view_projection(W, H))
    jj, ii = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    ndc = np.stack([2 * jj / W - 1, 1 - 2 * ii / H, np.full_like(jj, -1), np.ones_like(jj)], -1)
    far = ndc @ inv.T
    far = far[..., :3] / far[..., 3:]
    d = far - cam.eye
    t = -cam.eye[1] / d[..., 1]
    hit = cam.eye + t[..., None] * d
    on = frame.object_id == 0
    disk = on & (hit[..., 0] ** 2 + hit[..., 2] ** 2 < 0.5 ** 2)
    shadow = on & mask
    iou = (disk & shadow).sum() / (disk | shadow).sum()
    assert disk.sum() > 150 and iou >= 0.97, iou


def boundary_band(mask, width=2):
    """Pixels within ``width`` pixels of a change in ``mask``."""
    edge = np.zeros_like(mask)
    edge[:-1] |= mask[:-1] != mask[1:]
    edge[1:] |= mask[:-1] != mask[1:]
    edge[:, :-1] |= mask[:, :-1] != mask[:, 1:]
    edge[:, 1:] |= mask[:, :-1] != mask[:, 1:]
    band = edge.copy()
    for _ in range(width):
        grown = band.copy()
        grown[1:] |= band[:-1]
        grown[:-1] |= band[1:]
        grown[:, 1:] |= band[:, :-1]
        grown[:, :-1] |= band[:, 1:]
        band = grown
    return band


LIGHTS = {
    "directional": rz.DirectionalLight((0.4, -1, 0.25), 0.8, shadows=True),
    "spot": rz.SpotLight((0.6, 3.0, 0.5), (-0.2, -1, -0.15), 0.9, 20, 45, shadows=True),
    "point": rz.PointLight((0.8, 2.5, 0.4), 0.9, shadows=True),
}
OCCLUDERS = {
    "sphere": lambda shading: sphere(shading=shading),
    "box": lambda shading: rz.Object(trimesh.creation.box((0.8, 0.8, 0.8)), shading=shading,
                                     transform=[[1, 0, 0, 0], [0, 1, 0, 0.4], [0, 0, 1, 0],
                                                [0, 0, 0, 1]]),
    "torus": lambda shading: rz.Object(trimesh.creation.torus(0.6, 0.2), shading=shading,
                                       transform=[[1, 0, 0, 0], [0, 0, -1, 0.9], [0, 1, 0, 0],
                                                  [0, 0, 0, 1]]),
}


def classify_like_the_reference(scene, shadowed):
    """Shadowed or lit: the same on >= 99% of covered pixels, every disagreement within 2
    pixels of a shadow boundary of the reference, which shadows over ``shadowed`` pixels."""
    ref, ref_frame = shadow_mask(reference.render, scene)
    fast, _ = shadow_mask(rz.render, scene)
    covered = ref_frame.object_id >= 0
    differ = (ref != fast) & covered
    assert ref.sum() > shadowed
    assert differ.sum() <= 0.01 * covered.sum(), differ.sum()
    assert not (differ & ~boundary_band(ref)).any()


@pytest.mark.parametrize("light", sorted(LIGHTS))
@pytest.mark.parametrize("occluder,shading", [("sphere", "phong"), ("box", "flat"),
                                              ("torus", "gouraud")])
def test_fast_shadows_classify_like_the_reference(light, occluder, shading):
    classify_like_the_reference(on_plane(OCCLUDERS[occluder](shading), LIGHTS[light], shading),
                                shadowed=50)


def test_shared_mesh_on_a_plane_classifies_like_the_reference():
    bunny = trimesh.load(mesh_path("bunny.obj"), force="mesh")
    bunny.apply_translation(-bunny.bounds.mean(axis=0))
    bunny.apply_scale(1.2 / bunny.extents.max())
    bunny.apply_translation((0, -bunny.bounds[0, 1], 0))
    classify_like_the_reference(on_plane(rz.Object(bunny, shading="phong"),
                                         LIGHTS["directional"]), shadowed=50)


def checker_card(alpha_mode="mask", height=1.2, size=1.0, cells=4):
    """A horizontal square card at ``height``, centred over (0, 0), UV (0, 0) at its
    (-x, -z) corner; its texture white, alpha a checkerboard of ``cells`` x ``cells``
    texels (texel (0, 0), top left, opaque)."""
    h = size / 2
    v = np.array([[-h, height, -h], [h, height, -h], [h, height, h], [-h, height, h]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    mesh = rz.Mesh(v, [[0, 2, 1], [0, 3, 2]], normals=np.tile([0, 1.0, 0], (4, 1)), uv=uv)
    rgba = np.ones((cells, cells, 4))
    rgba[:, :, 3] = (np.indices((cells, cells)).sum(axis=0) + 1) % 2
    return rz.Object(mesh, rz.Material(diffuse=0.8, texture=rgba, alpha_mode=alpha_mode))


def plane_points(scene, width, height):
    """The world point (H, W, 3) where each pixel's camera ray meets y = 0."""
    inv = np.linalg.inv(scene.camera.view_projection(width, height))
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    ndc = np.stack([2 * jj / width - 1, 1 - 2 * ii / height, np.full_like(jj, -1),
                    np.ones_like(jj)], -1)
    far = ndc @ inv.T
    d = far[..., :3] / far[..., 3:] - scene.camera.eye
    return scene.camera.eye + (-scene.camera.eye[1] / d[..., 1])[..., None] * d


@pytest.mark.parametrize("name", sorted(RENDERERS))
def test_an_alpha_masked_card_casts_its_cut_out_shadow(name):
    # Light along (1, -1, 0): a plane point (x, 0, z) sees the light through the card at
    # (x - 1.2, 1.2, z); shadowed exactly where that lies on an opaque checker cell
    # (alpha 1, the cutoff 0.5), lit through the transparent ones.
    width, height = 240, 180
    light = rz.DirectionalLight((1, -1, 0), 0.8, shadows=True)
    masked = on_plane(checker_card(), light)
    p = plane_points(masked, width, height)
    qx, qz = p[..., 0] - 1.2, p[..., 2]
    on_card = (np.abs(qx) < 0.5) & (np.abs(qz) < 0.5)
    column, row = np.floor((qx + 0.5) * 4), np.floor((1.0 - (qz + 0.5)) * 4)
    opaque = on_card & ((column + row) % 2 == 0)
    frame_lit = RENDERERS[name](without_shadows(masked), width, height)
    frame = RENDERERS[name](masked, width, height)
    shadow = (frame_lit.color.astype(int) - frame.color.astype(int)).max(axis=2) > 2
    on_plane_px = frame.object_id == 0
    expected, got = opaque & on_plane_px, shadow & on_plane_px
    # (the shadow map's filtering and bias move edges by a pixel; the ray cast does not)
    assert expected.sum() > 500
    assert not ((expected != got) & ~boundary_band(expected, 1)).any()
    assert (expected != got).sum() <= (0.0 if name == "reference" else 0.15) * expected.sum()
    # the same card opaque casts the whole square (the mask is what cut it)
    solid = on_plane(checker_card("opaque"), light)
    whole = ((RENDERERS[name](without_shadows(solid), width, height).color.astype(int)
              - RENDERERS[name](solid, width, height).color.astype(int)).max(axis=2) > 2)
    full = on_card & on_plane_px
    assert not ((whole != full) & on_plane_px & ~boundary_band(full, 1)).any()


def test_fast_cut_out_shadows_classify_like_the_reference():
    # A point light, so that the card's shadow is magnified and the map's texels meet
    # the texture at an angle: as test_fast_shadows_classify_like_the_reference.
    classify_like_the_reference(on_plane(checker_card(height=1.0, size=1.4, cells=6),
                                         rz.PointLight((0.3, 2.6, 0.2), 0.9, shadows=True)),
                                shadowed=100)


@pytest.mark.parametrize("elevation", [5, 15, 45, 90])
def test_no_acne_on_an_unoccluded_plane_down_to_grazing_light(elevation):
    # Nothing occludes the plane: V = 1 on every pixel, so the image is exactly the one
    # without shadows, for light from 5 degrees above the horizon to straight down.
    a = np.radians(elevation)
    lights = [rz.DirectionalLight((np.cos(a), -np.sin(a), 0.3), 0.9, shadows=True),
              rz.SpotLight((-4 * np.cos(a), 4 * np.sin(a) + 0.01, 0), (np.cos(a), -np.sin(a), 0),
                           0.9, 30, 60, shadows=True),
              rz.PointLight((-3 * np.cos(a), 3 * np.sin(a) + 0.01, 0.5), 0.9, shadows=True)]
    cam = rz.Camera.look_at((0, 3, 5), (0, 0, 0), fov_y_deg=50)
    for light in lights:
        scene = rz.Scene(cam, [light], 0.1, [plane(shading="phong")])
        assert rz.render(scene, W, H) == rz.render(without_shadows(scene), W, H), light


def test_no_peter_panning_at_the_foot_of_a_box():
    # A box standing on the plane, light from the side: the plane's shadow starts at the
    # box's foot. Every plane pixel next to the box (within 2 px) on the shadow side that
    # the reference shadows is shadowed by the fast renderer too.
    box = OCCLUDERS["box"]("flat")
    scene = on_plane(box, rz.DirectionalLight((1, -0.6, 0.0), 0.9, shadows=True), "flat",
                     camera=rz.Camera.look_at((0.5, 2.5, 3.5), (0.5, 0.2, 0), fov_y_deg=45))
    ref, frame = shadow_mask(reference.render, scene)
    fast, _ = shadow_mask(rz.render, scene)
    box_px = frame.object_id == 1
    near_box = np.zeros_like(box_px)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            near_box |= np.roll(np.roll(box_px, dy, 0), dx, 1)
    contact = near_box & (frame.object_id == 0) & ref
    assert contact.sum() > 10
    assert fast[contact].mean() >= 0.95


def test_shadow_maps_are_reused_while_nothing_moves(monkeypatch):
    import rasterizer.shadow_pass as sp
    builds = []
    real = sp.build_shadow_maps
    monkeypatch.setattr(sp, "build_shadow_maps", lambda *a, **k: builds.append(1) or real(*a, **k))
    scene = on_plane(sphere(), rz.DirectionalLight((0.3, -1, 0.2), 0.8, shadows=True))
    renderer = rz.Renderer(64, 48)
    first = renderer.render(scene)
    for eye in [(3, 2, 3), (-3, 2, 3), (0, 4, 4)]:           # a camera orbit
        renderer.render(scene, camera=rz.Camera.look_at(eye, (0, 0.3, 0)))
    assert len(builds) == 1
    assert renderer.render(scene) == first
    scene.objects[1].transform[:3, 3] = (0.3, 1.0, 0)        # geometry moved
    moved = renderer.render(scene)
    scene.lights = [rz.DirectionalLight((-0.3, -1, 0.2), 0.8, shadows=True)]   # light moved
    renderer.render(scene)
    assert len(builds) == 3 and moved != first


def test_packed_renders_equal_one_off_renders_with_shadows():
    scene = on_plane(sphere(), LIGHTS["spot"])
    packed, ws = pack_scene(scene), Workspace()
    assert render_packed(packed, scene.camera, W, H, workspace=ws) == rz.render(scene, W, H)
    many = rz.render(scene, W, H, samples=4)                  # multisampled, shadowed
    assert (many.color != rz.render(scene, W, H).color).any()


def test_maps_rebuilt_in_the_workspace_equal_fresh_ones():
    """All maps of a frame live in one workspace array, rebuilt in place when a light
    moves: two shadowed lights (a point light's six faces after a 256^2 directional map),
    moved and resized, render as a fresh Workspace renders them."""
    def lights(x, res):
        return [rz.DirectionalLight((x, -1, 0.2), 0.5, shadows=True, shadow_resolution=res),
                rz.PointLight((-x, 3, 1), 0.6, shadows=True, shadow_resolution=64)]
    scene = on_plane(sphere(), lights(0.3, 256)[0])
    ws, frames = Workspace(), []
    for x, res in ((0.3, 256), (-0.4, 256), (0.5, 128), (0.2, 512)):
        scene.lights = lights(x, res)
        packed = pack_scene(scene)
        frames.append(render_packed(packed, scene.camera, W, H, workspace=ws))
        fresh = render_packed(pack_scene(scene), scene.camera, W, H, workspace=Workspace())
        assert frames[-1] == fresh
    assert len({f.color.tobytes() for f in frames}) == 4       # the shadows did move


@pytest.mark.parametrize("winding", ["open", "outward", "inward", "split"])
@pytest.mark.parametrize("ortho", [True, False])
def test_a_map_is_the_linear_depth_of_the_reference_depth_test(ortho, winding):
    """A shadow map's depth-only raster (``tile_raster.raster_depth_tile``) draws what
    the full raster pass draws: at every texel the nearest z/w of the reference's depth
    test of every face, as linear depth (float32), inf where nothing; overlapping,
    clipped geometry and a map whose edge (150) is not a whole number of tiles. Closed
    meshes, wound either way or split at seams (every face its own corners), draw their
    front faces alone (``shadow_modes``) and the map is the same; open ones (a face
    removed) draw both sides."""
    from rasterizer.pipeline import _shadow_map
    from rasterizer.shadow_pass import shadow_modes
    from shading.materials import MODE_CULL
    meshes = [trimesh.creation.icosphere(3, 1.0), trimesh.creation.box((3, 0.2, 3))]
    if winding == "split":
        for m in meshes:
            m.unmerge_vertices()
    meshes = [rz.Mesh(m.vertices, m.faces[1:] if winding == "open"
                      else m.faces[:, ::-1] if winding == "inward" else m.faces)
              for m in meshes]
    objs = [rz.Object(m, cull="back") for m in meshes]      # culling is the map's choice
    near, far, size = 0.8, 3.0, 150
    if ortho:
        cam = rz.Camera.orthographic((0.5, 1.5, 2.2), (0, 0, 0), height=3.0, near=near,
                                     far=far)
    else:
        cam = rz.Camera.look_at((0.5, 1.5, 2.2), (0, 0, 0), fov_y_deg=70, near=near, far=far)
    scene = rz.Scene(cam, objects=objs)
    view_proj = cam.view_projection(size, size)
    buf = reference._Buffers(size, size)
    for k, mesh in enumerate(meshes):
        reference.rasterize_object(rz.Object(mesh), k, view_proj, size, size, buf)
    z = buf.z
    with np.errstate(invalid="ignore"):
        linear = (((far - near) * z + far + near) / 2 if ortho
                  else 2 * near * far / (far + near - z * (far - near)))
    want = np.where(np.isinf(z), np.inf, linear).astype(np.float32).ravel()
    ws, packed = Workspace(), pack_scene(scene)
    world = np.vstack([m.vertices for m in meshes])
    modes = shadow_modes(packed, world, rz.DirectionalLight((0, -1, 0)), near)
    assert list(modes[:, MODE_CULL]) == 2 * [{"open": 0, "outward": 1, "inward": 2,
                                               "split": 1}[winding]]
    out = np.full(size * size, -1.0, np.float32)
    r0, c0, r1, c1 = _shadow_map(packed, view_proj, size, ortho, near, far, ws, out, modes)
    # written: the tiles spanned by those with pieces; nothing drawn outside
    drawn = np.argwhere(np.isfinite(want.reshape(size, size)))
    assert (r0, c0) == tuple(drawn.min(axis=0) // 64 * 64)
    assert (r1, c1) == tuple(np.minimum(size, (drawn.max(axis=0) // 64 + 1) * 64))
    inside = np.zeros((size, size), bool)
    inside[r0:r1, c0:c1] = True
    inside = inside.ravel()
    np.testing.assert_array_equal(out[inside], want[inside])
    assert np.all(out[~inside] == -1.0) and np.all(np.isinf(want[~inside]))
    assert np.isfinite(out).mean() > 0.3 and np.isinf(out).any()
    again = np.full(size * size, -1.0, np.float32)       # the workspace reused, both sides
    _shadow_map(pack_scene(scene), view_proj, size, ortho, near, far, ws, again)
    np.testing.assert_array_equal(again[inside], want[inside])


def test_a_maps_wide_pieces_start_their_rows_at_a_left_edge_through_texel_centres():
    """The depth-only raster tests a piece wider than 16 texels per row only from the
    first to the last column its edges may cover (``tile_raster._cover_span``). Two
    quads sharing the vertical edge x = 20.5 (the centres of column 20), each split into
    two wide triangles: the column belongs to the right quad's piece whose rows start
    exactly there (an integer bound, which rounding must not lose). The map is the
    reference depth test's linear depth at every texel."""
    from rasterizer.pipeline import _shadow_map
    size = 64
    scene = screen_scene([[(0.5, 2.5), (20.5, 2.5), (20.5, 50.5)],
                          [(20.5, 2.5), (60.25, 2.5), (60.25, 50.5)],
                          [(20.5, 50.5), (20.5, 2.5), (60.25, 50.5)],
                          [(0.5, 2.5), (20.5, 50.5), (0.5, 50.5)]], size, size)
    cam = scene.camera
    near, far = cam.near, cam.far
    view_proj = cam.view_projection(size, size)
    buf = reference._Buffers(size, size)
    for k, obj in enumerate(scene.objects):
        reference.rasterize_object(obj, k, view_proj, size, size, buf)
    with np.errstate(invalid="ignore"):
        linear = 2 * near * far / (far + near - buf.z * (far - near))
    want = np.where(np.isinf(buf.z), np.inf, linear).astype(np.float32)
    out = np.full(size * size, -1.0, np.float32)
    _shadow_map(pack_scene(scene), view_proj, size, False, near, far, Workspace(), out)
    np.testing.assert_array_equal(out.reshape(size, size), want)
    assert (buf.object_id[3:50, 20] == 2).all() and np.isfinite(want[3:50, 19:22]).all()


def test_a_map_writes_only_the_tiles_around_what_it_draws():
    """A small sphere in a corner of a 512^2 map: only the tiles spanned by the tiles it
    touches are written (the rest keep what was there), and within them the map is the
    reference's depth test; lookups outside that rectangle are lit (``visibility``)."""
    from rasterizer.pipeline import _shadow_map
    from shading.lights import DIRECTIONAL
    from shading.shadowing import MAP_WIDTH, visibility
    sphere = rz.Mesh(trimesh.creation.icosphere(2, 0.25).vertices + (-1.5, 0.0, -1.5),
                     trimesh.creation.icosphere(2, 0.25).faces)
    near, far, size = 1.0, 9.0, 512
    cam = rz.Camera.orthographic((0, 5, 0), (0, 0, 0), up=(0, 0, -1), height=4.0, near=near,
                                 far=far)
    scene = rz.Scene(cam, objects=[rz.Object(sphere)])
    view_proj = cam.view_projection(size, size)
    buf = reference._Buffers(size, size)
    reference.rasterize_object(rz.Object(sphere), 0, view_proj, size, size, buf)
    want = np.where(np.isinf(buf.z), np.inf, ((far - near) * buf.z + far + near) / 2)
    out = np.full((size, size), -1.0, np.float32)
    r0, c0, r1, c1 = _shadow_map(pack_scene(scene), view_proj, size, True, near, far,
                                 Workspace(), out.reshape(-1))
    assert (r0, c0, r1, c1) == (0, 0, 128, 128)
    np.testing.assert_array_equal(out[:128, :128], want[:128, :128].astype(np.float32))
    assert np.all(np.isinf(want[128:])) and np.all(np.isinf(want[:, 128:]))
    assert np.all(out[128:] == -1.0) and np.all(out[:, 128:] == -1.0)     # not written
    row = np.zeros((1, MAP_WIDTH))
    row[0, :16] = view_proj.reshape(-1)
    row[0, 16], row[0, 18], row[0, 19], row[0, 20] = size, 1.0, near, far
    row[0, 21], row[0, 22] = 4.0 / size, 1
    row[0, 23:27] = r0, c0, r1, c1
    depth = out.reshape(-1)
    # a point under the sphere is shadowed; one far from it (outside the rectangle, over
    # texels holding -1, "nearer" than anything) is lit
    for (x, z), v in (((-1.5, -1.5), 0.0), ((1.0, 1.0), 1.0)):
        assert visibility(row, depth, 0, DIRECTIONAL, 0.0, 0.0, 0.0, x, -0.5, z,
                          0.0, 1.0, 0.0, 0.0, 1.0, 0.0) == v

def test_closed_meshes_draw_their_front_faces_unless_the_light_may_see_inside():
    """``shadow_pass.shadow_modes``: a closed mesh culls the faces its transform and
    winding make back faces on screen (outward: back; mirrored or inward: front), an
    open mesh or a projective transform culls nothing, whatever the object's own
    culling; a point or spot light within the map's near distance of a closed mesh's
    bounding box culls nothing of it."""
    from rasterizer.pipeline import _transform
    from rasterizer.shadow_pass import shadow_modes
    from shading.materials import CULL_FRONT, MODE_CULL
    sphere = trimesh.creation.icosphere(2, 1.0)
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    projective = np.eye(4)
    projective[3, 2] = 0.1
    objs = [rz.Object(sphere), rz.Object(sphere, transform=mirror),
            rz.Object(rz.Mesh(sphere.vertices, sphere.faces[:, ::-1])),
            rz.Object(trimesh.Trimesh(sphere.vertices, sphere.faces[3:], process=False),
                      cull="back"),
            rz.Object(sphere, transform=projective, cull="back")]
    scene = rz.Scene(rz.Camera.look_at((0, 0, 5), (0, 0, 0)), objects=objs)
    packed = pack_scene(scene)
    world = _transform(packed, scene.camera.view_projection(8, 8), 8, 8, Workspace())[0]

    def codes(light, reach=0.1):
        return list(shadow_modes(packed, world, light, reach)[:, MODE_CULL])
    assert codes(rz.DirectionalLight((0, -1, 0))) == [1, CULL_FRONT, CULL_FRONT, 0, 0]
    assert codes(rz.PointLight((0, 3, 0))) == [1, CULL_FRONT, CULL_FRONT, 0, 0]
    assert codes(rz.PointLight((0, 1.05, 0))) == [0, 0, 0, 0, 0]     # within reach
    assert codes(rz.PointLight((0, 1.05, 0)), reach=0.01) == [1, CULL_FRONT, CULL_FRONT, 0, 0]
    assert codes(rz.SpotLight((0.2, 0, 0), (0, -1, 0))) == [0, 0, 0, 0, 0]    # inside
    # the near plane of a cube face reaches sqrt(3) near away (its corners): a light
    # 1.5 near from the box might see a cut-open mesh, one 2 near away cannot
    from rasterizer.shadow_pass import _near_reach
    reach = _near_reach(False, 0.1, 2.0 / 1024, 1024)
    assert reach == pytest.approx(0.1 * 3 ** 0.5)
    assert codes(rz.PointLight((0, 1.15, 0)), reach) == [0, 0, 0, 0, 0]
    assert codes(rz.PointLight((0, 1.2 + 1e-9, 0)), reach) == [1, CULL_FRONT, CULL_FRONT, 0, 0]
    assert _near_reach(True, 0.1, 0.01, 1024) == 0.0
    assert list(packed.modes[:, MODE_CULL]) == [0, 0, 0, 1, 1]    # the frame's own culling
