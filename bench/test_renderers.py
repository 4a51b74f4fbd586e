"""Ours against Mesa llvmpipe and the reference renderer, same scenes, same run.

Both peers steady state: compiled, mesh packed/uploaded, scratch memory reused; timed work
is one full frame into new images, compared like for like:
- colour only: ours renders colour; llvmpipe does clear + draw + glReadPixels of colour;
- all outputs (what ``rasterizer.render`` and ``Renderer`` give by default): ours fills all
  five buffers; llvmpipe draws colour, world normal, object id, face id and view depth into
  five render targets and reads all five back.
The budget for the extra outputs is colour-only + 1.5 x "numpy-fill" (NumPy allocating
and filling the four extra buffers); ``test_extra_outputs`` times ours colour-only, ours
with all outputs and numpy-fill interleaved, frame by frame, for its verdict.
"""

import numpy as np
import pytest

import rasterizer as rz
from bench.scenes import (MESHES, checker_plane_scene, load_mesh, mesh_scene, textured_head,
                          textured_filter_scene, textured_scene)
from rasterizer import reference
from rasterizer.pipeline import Workspace, pack_scene, render_packed

RESOLUTIONS = [(512, 512), (1920, 1080)]
MODES = ["flat", "gouraud", "phong"]


def _llvmpipe_or_none(request):
    """The llvmpipe peer class, or None where it is unavailable (ours is timed anyway)."""
    try:
        return request.getfixturevalue("llvmpipe")
    except pytest.skip.Exception:
        return None


def _mesh_or_skip(name, subdivisions=0):
    mesh = load_mesh(name, subdivisions)
    if mesh is None:
        pytest.skip(f"../shared/meshes/{name}.obj not available")
    return mesh


ALL = ("color", "depth", "normal", "object_id", "face_id")


def _ours(scene, width, height, outputs=("color",), samples=1):
    """Steady state as a long-lived renderer sees it: packed once, scratch reused."""
    packed = pack_scene(scene)
    workspace = Workspace()
    return lambda: render_packed(packed, scene.camera, width, height, outputs=outputs,
                                 workspace=workspace, samples=samples)


def _numpy_fill(width, height):
    """What NumPy takes to allocate and fill the four buffers besides colour."""
    def fill():
        np.empty((height, width), np.float32).fill(0.0)
        np.empty((height, width, 3), np.float32).fill(0.0)
        np.empty((height, width), np.int32).fill(-1)
        np.empty((height, width), np.int32).fill(-1)
    return fill


# Ours and llvmpipe interleaved, five frames each in turn (timed one test after the other,
# a peer's median swung 1.8x between two runs of the same case on this shared host); the
# first frame of each five is not timed: idle worker threads spin for a while after a
# frame (ours, OpenMP's, for milliseconds) and would slow the other peer's next one.
@pytest.mark.parametrize("outputs", ["color", "all"])
@pytest.mark.parametrize("size", RESOLUTIONS, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", MESHES)
def test_mesh(interleaved, request, name, mode, size, outputs):
    width, height = size
    scene = mesh_scene(_mesh_or_skip(name), mode, width, height)
    group = f"{name} {mode} {width}x{height}" + (" all" if outputs == "all" else "")
    fns = {"ours": _ours(scene, width, height, ALL if outputs == "all" else ("color",))}
    peer = _llvmpipe_or_none(request)
    gls = [] if peer is None else [peer(scene, width, height, outputs)]
    try:
        if gls:
            fns["llvmpipe"] = gls[0].render
        interleaved(group, fns, rounds=6, block=5)
    finally:
        for gl in gls:
            gl.release()


# The extra outputs' budget, interleaved frame by frame (ours colour-only, ours with all
# outputs, NumPy filling the four extra buffers): timed one test after the other the three
# drift apart on this shared host by more than the budget's margin.
@pytest.mark.parametrize("size", RESOLUTIONS, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", MESHES)
def test_extra_outputs(interleaved, name, mode, size):
    width, height = size
    scene = mesh_scene(_mesh_or_skip(name), mode, width, height)
    interleaved(f"extra outputs {name} {mode} {width}x{height}", {
        "colour": _ours(scene, width, height, ("color",)),
        "all": _ours(scene, width, height, ALL),
        "numpy-fill": _numpy_fill(width, height)}, rounds=21)


# Multisampling: ours at 1, 4 and 16 samples with the default outputs (the cost ratios
# the MSAA issue bounds), ours colour-only at 4x against llvmpipe's 4x MSAA (a multisampled
# framebuffer resolved by a blit, then read back; llvmpipe supports at most 4 samples).
# Ours at 1, 4 and 16 samples (default outputs; colour only at 4) and llvmpipe at 1 and 4,
# interleaved as test_mesh: four frames each in turn, the first of each four untimed (one
# after the other, the 4x/1x ratio of one case read 1.47 and 3.04 within an hour).
@pytest.mark.parametrize("name", ["bunny", "teapot", "dragon"])
def test_multisampling(interleaved, request, name):
    width, height = 1920, 1080
    scene = mesh_scene(_mesh_or_skip(name), "phong", width, height)
    fns = {f"ours {s}x": _ours(scene, width, height, ALL, s) for s in (1, 4, 16)}
    fns["ours colour 4x"] = _ours(scene, width, height, ("color",), 4)
    peer = _llvmpipe_or_none(request)
    gls = [] if peer is None else [peer(scene, width, height, samples=s) for s in (1, 4)]
    try:
        for s, gl in zip((1, 4), gls):
            fns[f"llvmpipe {s}x"] = gl.render
        interleaved(f"msaa {name} phong {width}x{height}", fns, rounds=4, block=4)
    finally:
        for gl in gls:
            gl.release()


# Texture filters against bilinear (the bounds: trilinear at most 1.5x, anisotropic
# 16x at most 3x), default outputs, on the textured head and the receding checkerboard
# plane at 1920x1080; the three filters interleaved frame by frame.
@pytest.mark.parametrize("name", ["head", "checker plane"])
def test_texture_filters(interleaved, name):
    width, height = 1920, 1080
    fns = {}
    for peer in ("bilinear", "trilinear", "anisotropic"):
        if name == "head":
            scene = textured_filter_scene(peer, width, height)
            if scene is None:
                pytest.skip("../shared/meshes/african_head not available")
        else:
            scene = checker_plane_scene(peer, width, height)
        fns[peer] = _ours(scene, width, height, ALL)
    interleaved(f"textures {name} phong {width}x{height}", fns, rounds=15)


# Textured and vertex-coloured against plain Phong at the same coverage (issue #10's
# bound: at most 1.3x): the head at 1920x1080, default outputs, one mesh (its normals and
# UVs) drawn plain, with its diffuse map (the default trilinear filter) and with vertex
# colours; interleaved frame by frame.
def test_colour_sources_against_plain(interleaved):
    width, height = 1920, 1080
    textured = textured_scene(width, height)
    if textured is None:
        pytest.skip("../shared/meshes/african_head not available")
    mesh = textured.objects[0].mesh
    coloured = rz.Mesh(mesh.vertices, mesh.faces, normals=mesh.normals, uv=mesh.uv,
                       vertex_colors=np.random.default_rng(1).random((len(mesh.vertices), 3)))
    plain_material = rz.Material(diffuse=1.0, specular=0.3, shininess=20)
    fns = {}
    for peer, m, material in (("plain", mesh, plain_material),
                              ("textured", mesh, textured.objects[0].material),
                              ("vertex colours", coloured, plain_material)):
        scene = rz.Scene(textured.camera, textured.lights, textured.ambient,
                         [rz.Object(m, material, shading="phong")],
                         background=textured.background)
        fns[peer] = _ours(scene, width, height, ALL)
    interleaved(f"colour sources head phong {width}x{height}", fns, rounds=25)


# One alpha-masked object's shadow map against the same object opaque: the textured head
# with a checkerboard of cut-outs (64-texel squares) in its texture's alpha, one
# directional light's 2048x2048 map (the maps alone, interleaved round by round).
def test_shadow_pass_alpha_mask(interleaved):
    from rasterizer import shadow_pass
    from rasterizer.pipeline import _shadow_map, _transform
    from shading.lights import DirectionalLight
    scene = textured_scene(1920, 1080)
    if scene is None:
        pytest.skip("../shared/meshes/african_head not available")
    obj, light = scene.objects[0], DirectionalLight((0.3, -1, 0.2), shadows=True)
    image = obj.material.texture.image
    cut = rz.Texture(np.dstack([image, (np.indices(image.shape[:2]).sum(axis=0) // 64) % 2]))
    fns = {}
    for peer, material in (("opaque", rz.Material(texture=cut)),
                           ("alpha mask", rz.Material(texture=cut, alpha_mode="mask"))):
        one = rz.Scene(scene.camera, scene.lights, scene.ambient,
                       [rz.Object(obj.mesh, material, shading="phong")])
        packed, ws = pack_scene(one), Workspace()
        world = _transform(packed, one.camera.view_projection(1920, 1080), 1920, 1080,
                           ws)[0].copy()
        fns[peer] = (lambda p=packed, w=world, s=ws:
                     shadow_pass.build_shadow_maps(p, [light], w, _shadow_map, s))
    interleaved("shadow map head directional 2048", fns, rounds=9)


def test_mipmap_construction(timed, note):
    """Once per texture (kept on the Texture): the head's 1024x1024 map, RGB + alpha."""
    head = textured_head()
    if head is None:
        pytest.skip("../shared/meshes/african_head not available")
    texture = head[1]

    def build():
        texture._mipmaps.clear()
        return texture.mipmaps("srgb")

    timed("mipmaps 1024x1024", "ours", build, rounds=7)


# Shadow passes against the frame they shadow: the bunny at 1920x1080, Phong, default
# outputs, no shadows; one directional light's 2048x2048 map; a point light's six
# 1024x1024 cube faces (the maps alone, as a moving light or moving geometry costs).
# (interleaved round by round: timed one after the other they drift apart by 1.3x here).
def test_shadow_pass(interleaved):
    from rasterizer import shadow_pass
    from rasterizer.pipeline import _shadow_map, _transform
    from shading.lights import DirectionalLight, PointLight
    scene = mesh_scene(_mesh_or_skip("bunny"), "phong", 1920, 1080)
    packed, ws = pack_scene(scene), Workspace()
    world = _transform(packed, scene.camera.view_projection(1920, 1080), 1920, 1080, ws)[0]
    world = world.copy()

    def maps(light):
        return lambda: shadow_pass.build_shadow_maps(packed, [light], world, _shadow_map, ws)
    interleaved("shadows bunny phong 1920x1080", {
        "frame": _ours(scene, 1920, 1080, ALL),
        "directional 2048": maps(DirectionalLight((0.3, -1, 0.2), shadows=True)),
        "point 6x1024": maps(PointLight(scene.camera.eye + (0.0, 1.0, 0.0), shadows=True)),
    }, rounds=15)


@pytest.mark.parametrize("peer", ["ours", "llvmpipe"])
def test_dragon_1_6m_at_4k(timed, request, peer):
    mesh = _mesh_or_skip("dragon", subdivisions=2)        # 100k -> 1.6M triangles
    scene = mesh_scene(mesh, "phong", 3840, 2160)
    group = "dragon-1.6M phong 3840x2160"
    if peer == "ours":
        timed(group, peer, _ours(scene, 3840, 2160), rounds=3)
    else:
        gl = request.getfixturevalue("llvmpipe")(scene, 3840, 2160)
        try:
            timed(group, peer, gl.render, rounds=3)
        finally:
            gl.release()


@pytest.mark.parametrize("peer", ["ours", "reference"])
def test_bunny_against_reference(timed, peer):
    scene = mesh_scene(_mesh_or_skip("bunny"), "phong", 512, 512)
    group = "bunny phong 512x512"
    if peer == "ours":
        timed(group, peer, _ours(scene, 512, 512), rounds=9)
    else:
        timed(group, peer, lambda: reference.render(scene, 512, 512, outputs=()), rounds=1,
              warm=False)
