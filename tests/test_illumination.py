"""The illumination model against hand computation, on both renderers."""

import numpy as np
import pytest
import trimesh

import rasterizer as rz
from shading.illumination import illuminate, pack_material
from shading.lights import pack_lights


def sphere_scene(light, shading="phong", illumination="phong", material=None, ambient=0.1,
                 subdivisions=5):
    sphere = rz.Object(trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0),
                       material or rz.Material(diffuse=1.0), shading=shading,
                       illumination=illumination)
    cam = rz.Camera.look_at((0, 0, 4), (0, 0, 0), fov_y_deg=40)
    return rz.Scene(cam, lights=[light], ambient=ambient, objects=[sphere])


def sphere_hit(cam, width, height, i, j):
    """World point and unit normal where the ray through pixel (i, j) hits the unit sphere."""
    inv_vp = np.linalg.inv(cam.view_projection(width, height))
    p = inv_vp @ np.array([2 * (j + 0.5) / width - 1, 1 - 2 * (i + 0.5) / height, -1.0, 1.0])
    d = p[:3] / p[3] - cam.eye
    d /= np.linalg.norm(d)
    b = np.dot(cam.eye, d)
    t = -b - np.sqrt(b * b - (np.dot(cam.eye, cam.eye) - 1.0))
    hit = cam.eye + t * d
    return hit, hit / np.linalg.norm(hit)


def hand(p, n, eye, light_pos, Il, Ia, kd, ks, alpha, model):
    """The README formula, one light, written out once more by hand."""
    s = light_pos - p
    s /= np.linalg.norm(s)
    v = eye - p
    v /= np.linalg.norm(v)
    sn = s @ n
    diffuse = kd * Il * max(0.0, sn)
    if sn <= 0:
        spec = 0.0
    elif model == "phong":
        r = 2 * sn * n - s
        spec = max(0.0, r @ v) ** alpha
    else:
        h = (s + v) / np.linalg.norm(s + v)
        spec = max(0.0, n @ h) ** alpha
    return min(1.0, kd * Ia + diffuse + ks * Il * spec)


def test_lecture_diffuse_sphere_kd1_il09_ia01(render):
    # Light from the camera's side: the centre pixel's normal faces it -> 0.1 + 0.9 = 1.
    scene = sphere_scene(rz.DirectionalLight((0, 0, -1), 0.9))
    frame = render(scene, 65, 65)
    assert tuple(frame.color[32, 32]) == (255, 255, 255)
    # Light from +x: the left half faces away and gets only ambient, round(25.5) = 26.
    scene = sphere_scene(rz.DirectionalLight((-1, 0, 0), 0.9))
    frame = render(scene, 65, 65)
    assert tuple(frame.color[32, 20]) == (26, 26, 26)
    assert tuple(frame.color[0, 0]) == (0, 0, 0)            # background


@pytest.mark.parametrize("alpha", [1, 5, 25, 125])
@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_specular_exponents_on_a_plane(render, alpha, model):
    # Plane z = 0 facing a camera at (0, 0, 2); a point light at (0.3, 0, 1). Per-pixel
    # shading on a plane has an exact normal, so every pixel matches the hand formula.
    kd, ks, Il, Ia = 0.45, 0.5, 1.0, 0.1
    light = np.array([0.3, 0.0, 1.0])
    plane = rz.Object(rz.Mesh([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)],
                              [[0, 1, 2], [0, 2, 3]]),
                      rz.Material(diffuse=kd, specular=ks, shininess=alpha),
                      shading="phong", illumination=model)
    cam = rz.Camera.look_at((0, 0, 2), (0, 0, 0), fov_y_deg=60)
    W = H = 41
    frame = render(rz.Scene(cam, [rz.PointLight(light, Il)], Ia, [plane]), W, H)
    inv_vp = np.linalg.inv(cam.view_projection(W, H))
    n = np.array([0.0, 0.0, 1.0])
    peak = 0
    for i in range(0, H, 4):
        for j in range(0, W, 4):
            q = inv_vp @ np.array([2 * (j + 0.5) / W - 1, 1 - 2 * (i + 0.5) / H, -1.0, 1.0])
            d = q[:3] / q[3] - cam.eye
            p = cam.eye + d * (-cam.eye[2] / d[2])
            want = round(255 * hand(p, n, cam.eye, light, Il, Ia, kd, ks, alpha, model))
            got = int(frame.color[i, j, 0])
            assert abs(got - want) <= 1, f"pixel {(i, j)}: got {got}, want {want}"
            peak = max(peak, got)
    # The highlight: for Phong the mirror point of light and eye, x = 0.3 * 2/3 = 0.2.
    assert peak >= round(255 * (0.1 * kd + kd * 0.9 + ks * 0.9)) - 5


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong", "unlit"])
@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_every_shading_mode_on_a_sphere(render, shading, model):
    mat = rz.Material(diffuse=(0.8, 0.5, 0.2), specular=0.4, shininess=20, ambient=0.3)
    light_pos = np.array([3.0, 2.0, 4.0])
    scene = sphere_scene(rz.PointLight(light_pos, (1.0, 0.9, 0.8)), shading, model, mat,
                         subdivisions=2 if shading == "flat" else 5)
    W = H = 65
    frame = render(scene, W, H)
    cam = scene.camera
    Il = np.array([1.0, 0.9, 0.8])

    def formula(p, n):     # with ka != kd: A = ka*Ia + kd*Il*max(0, s.n)
        s = (light_pos - p) / np.linalg.norm(light_pos - p)
        v = (cam.eye - p) / np.linalg.norm(cam.eye - p)
        sn = s @ n
        if model == "phong":
            c = (2 * sn * n - s) @ v
        else:
            c = n @ ((s + v) / np.linalg.norm(s + v))
        spec = max(0.0, c) ** 20 if sn > 0 else 0.0
        I = 0.3 * 0.1 + mat.diffuse * Il * max(0.0, sn) + 0.4 * Il * spec
        return np.round(255 * np.clip(I, 0, 1))

    pixels = [(32, 32), (20, 40), (44, 26), (30, 18)]
    mesh = scene.objects[0].mesh
    for i, j in pixels:
        assert frame.object_id[i, j] == 0
        got = frame.color[i, j].astype(float)
        if shading == "unlit":
            np.testing.assert_array_equal(got, np.round(255 * mat.diffuse))
        elif shading == "flat":
            tri = mesh.vertices[mesh.faces[frame.face_id[i, j]]].astype(float)
            n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
            n /= np.linalg.norm(n)
            np.testing.assert_allclose(got, formula(tri.mean(axis=0), n), atol=1)
            np.testing.assert_allclose(frame.normal[i, j], n, atol=1e-5)
        else:
            # Smooth modes on a fine sphere approach the analytic sphere's shading.
            p, n = sphere_hit(cam, W, H, i, j)
            np.testing.assert_allclose(got, formula(p, n), atol=3 if shading == "phong" else 6)
            np.testing.assert_allclose(frame.normal[i, j], n, atol=2e-3)


def test_gouraud_equals_vertex_lighting_at_a_vertex():
    # A UV sphere's pole faces the camera and projects onto the centre of pixel (32, 32)
    # of a 65 x 65 image: the Gouraud colour there is exactly the pole's vertex colour.
    sphere = trimesh.creation.uv_sphere(radius=1.0, count=[32, 32])
    mat = rz.Material(diffuse=0.6, specular=0.5, shininess=10)
    obj = rz.Object(sphere, mat, shading="gouraud")
    pole = int(np.argmax(sphere.vertices[:, 2]))
    light = np.array([1.0, 1.0, 3.0])
    cam = rz.Camera.look_at((0, 0, 4), (0, 0, 0), fov_y_deg=40)
    for render in (rz.render, rz.reference.render):
        frame = render(rz.Scene(cam, [rz.PointLight(light, 0.8)], 0.2, [obj]), 65, 65)
        want = round(255 * hand(sphere.vertices[pole], obj.mesh.normals[pole].astype(float),
                                cam.eye, light, 0.8, 0.2, 0.6, 0.5, 10, "phong"))
        assert abs(int(frame.color[32, 32, 0]) - want) <= 1


def test_two_sided_lights_the_inside():
    # Looking into an open hemisphere-like bowl from above: without two_sided the inner
    # faces' normals point away from the viewer and get only ambient.
    plane = rz.Mesh([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [[0, 2, 1], [0, 3, 2]],
                    normals=[(0, 0, -1)] * 4)
    cam = rz.Camera.look_at((0, 0, 3), (0, 0, 0))
    light = rz.DirectionalLight((0, 0, -1), 0.7)
    for render in (rz.render, rz.reference.render):
        one = render(rz.Scene(cam, [light], 0.1, [rz.Object(plane, rz.Material(1.0))]), 9, 9)
        two = render(rz.Scene(cam, [light], 0.1,
                              [rz.Object(plane, rz.Material(1.0), two_sided=True)]), 9, 9)
        assert tuple(one.color[4, 4]) == (26, 26, 26)
        assert tuple(two.color[4, 4]) == (204, 204, 204)
        np.testing.assert_allclose(two.normal[4, 4], [0, 0, 1], atol=1e-6)


def test_illuminate_kernel_by_hand():
    # The kernel function itself, called from Python, against the formula.
    mat = rz.Material(diffuse=(0.5, 0.6, 0.7), specular=0.3, shininess=8, ambient=0.2)
    lights = [rz.PointLight((0, 2, 2), (1.0, 0.5, 0.25)), rz.DirectionalLight((1, 0, 0), 0.4)]
    packed = pack_lights(lights)
    p, n, eye = np.array([0.0, 0, 0]), np.array([0.0, 0, 1]), np.array([0.0, 0, 5, 1.0])
    for model_name, code in (("phong", 0), ("blinn-phong", 1)):
        a_r, a_g, a_b, s_r, s_g, s_b = illuminate(*p, *n, *eye, packed,
                                                  np.array([0.1, 0.1, 0.1]),
                                                  pack_material(mat)[None, :], 0, code)
        s = np.array([0, 2, 2]) / np.sqrt(8)
        v = np.array([0, 0, 1.0])
        if model_name == "phong":
            spec = max(0, (2 * (s @ n) * n - s) @ v) ** 8
        else:
            spec = (n @ ((s + v) / np.linalg.norm(s + v))) ** 8
        # the directional light travels along +x: s = (-1, 0, 0), s.n = 0 -> no light
        want_a = 0.2 * 0.1 + mat.diffuse * np.array([1.0, 0.5, 0.25]) * (s @ n)
        want_s = 0.3 * np.array([1.0, 0.5, 0.25]) * spec
        np.testing.assert_allclose([a_r, a_g, a_b], want_a, rtol=1e-12)
        np.testing.assert_allclose([s_r, s_g, s_b], want_s, rtol=1e-12)


# ----------------------------------------------------------------------------- falloff

def wall_scene(light, width, shading="phong"):
    """A white diffuse wall at z = -1 filling the view of a camera at the origin looking
    down -z (pixel column j sees x = (j + 0.5) / (width / 2) - 1 on the row y = 0 of an odd
    height)."""
    from conftest import screen_camera, window_to_world
    quad = window_to_world([(-50, -50), (50 + width, -50), (50 + width, 50 + width),
                            (-50, 50 + width)], width, width)
    wall = rz.Object(rz.Mesh(quad, [[0, 2, 1], [0, 3, 2]], normals=[(0, 0, 1.0)] * 4),
                     rz.Material(diffuse=1.0, ambient=0.0, specular=0.0), shading=shading)
    return rz.Scene(screen_camera(width, width), [light], 0.0, [wall])


def test_point_light_attenuation_by_hand(render):
    # The wall point in front of the camera is 0.5 from the light, lit head-on:
    # 1 / (1 + 2*0.5 + 4*0.25) = 1/3 of kd*Il -> round(255/3) = 85. Off-centre, the pixel
    # seeing (x, 0, -1): d = sqrt(0.25 + x^2), s.n = 0.5 / d.
    light = rz.PointLight((0, 0, -0.5), 1.0, attenuation=(1, 2, 4))
    frame = render(wall_scene(light, 21), 21, 21)
    assert tuple(frame.color[10, 10]) == (85, 85, 85)
    for j in (3, 14, 20):
        x = (j + 0.5) / 10.5 - 1
        d = np.hypot(0.5, x)
        want = (0.5 / d) / (1 + 2 * d + 4 * d * d)
        assert abs(int(frame.color[10, j, 0]) - 255 * want) <= 0.51, j


def test_spot_light_cone_by_hand(render):
    # A spot at the origin shining down -z, inner 10 and outer 30 degrees: the wall pixel
    # seeing (x, 0, -1) is off the axis by atan(|x|); inside the inner cone it gets s.n =
    # 1/sqrt(1 + x^2), outside the outer cone nothing, between the smoothstep of the cosine.
    light = rz.SpotLight((0, 0, 0), (0, 0, -1), 1.0, inner_angle=10, outer_angle=30)
    frame = render(wall_scene(light, 41), 41, 41)
    ci, co = np.cos(np.radians(10)), np.cos(np.radians(30))
    seen = set()
    for j in range(41):
        x = (j + 0.5) / 20.5 - 1
        c = 1 / np.sqrt(1 + x * x)
        t = np.clip((c - co) / (ci - co), 0, 1)
        want = c * t * t * (3 - 2 * t)
        assert abs(int(frame.color[20, j, 0]) - 255 * want) <= 0.51, j
        seen.add("inside" if t == 1 else "outside" if t == 0 else "between")
    assert seen == {"inside", "outside", "between"}


@pytest.mark.parametrize("bad,message", [
    (lambda: rz.PointLight((0, 0, 0), attenuation=(1, -1, 0)),
     r"PointLight.attenuation: must be >= 0 and not all 0, got \[1.0, -1.0, 0.0\]"),
    (lambda: rz.PointLight((0, 0, 0), attenuation=(0, 0, 0)), "not all 0"),
    (lambda: rz.SpotLight((0, 0, 0), (0, 0, -1), inner_angle=40, outer_angle=30),
     r"SpotLight.inner_angle: must be <= outer_angle \(30\), got 40"),
    (lambda: rz.SpotLight((0, 0, 0), (0, 0, -1), outer_angle=90),
     "SpotLight.outer_angle: must be < 90 degrees, got 90"),
    (lambda: rz.SpotLight((0, 0, 0), (0, 0, 0)), r"SpotLight.direction: must be non-zero"),
    (lambda: rz.DirectionalLight((0, 0, -1), shadow_resolution=8),
     r"DirectionalLight.shadow_resolution: must be an integer in 16..16384, got 8"),
    (lambda: rz.SpotLight((0, 0, 0), (0, 0, -1), shadow_resolution=20000),
     "16..16384, got 20000"),
])
def test_bad_light_parameters_name_the_field(bad, message):
    with pytest.raises(ValueError, match=message):
        bad()
