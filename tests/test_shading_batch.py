"""shading.batch: the batched (vectorised) illumination gives exactly the values of the
per-point functions it mirrors, for every branch of the model."""

import numba
import numpy as np
import pytest

from shading import batch
from shading.illumination import face_toward, illuminate, pack_material
from shading.lights import DirectionalLight, PointLight, SpotLight, pack_lights
from shading.materials import ILLUMINATION_MODELS, Material
from shading.shadowing import MAP_WIDTH


# Kernels without a Python wrapper (shading._jit.kernel), called from njit shims.
@numba.njit
def _illuminate_batch(n, o, lights, ambient, materials, code, w, maps, depth):
    batch.illuminate_batch(n, o, lights, ambient, materials, code, w, maps, depth, 0)


@numba.njit
def _face_toward(px, py, pz, nx, ny, nz, ex, ey, ez, ew):
    return face_toward(px, py, pz, nx, ny, nz, ex, ey, ez, ew)


def view_vectors(p, eye):
    """Unit vectors to the eye, normalised the way illuminate does it."""
    v = eye[:3] - p
    return v * (1.0 / np.sqrt((v * v).sum(axis=1)))[:, None]


def scratch_with(p, nrm, v):
    w = np.full(batch.SCRATCH_ROWS * batch.BATCH, np.nan)
    n = len(p)
    for rows, values in (((batch.PX, batch.PY, batch.PZ), p),
                         ((batch.NX, batch.NY, batch.NZ), nrm),
                         ((batch.VX, batch.VY, batch.VZ), v)):
        for r, col in zip(rows, values.T):
            w[int(r):int(r) + n] = col
    return w


@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
@pytest.mark.parametrize("shininess", [32.0, 7.5, 0.0, 1.0])
def test_illuminate_batch_equals_illuminate_bit_for_bit(model, shininess):
    rng = np.random.default_rng(int(shininess * 10) + len(model))
    eye = np.array([0.3, 0.5, 6.0, 1.0])          # homogeneous view point
    n = 61
    p = rng.normal(size=(n, 3))
    p[5] = (1.0, 2.0, 3.0)                       # exactly at the point light: skipped
    nrm = rng.normal(size=(n, 3))                # some face away from the lights
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    v = view_vectors(p, eye)
    lights = pack_lights([PointLight((1.0, 2.0, 3.0), (0.9, 0.7, 0.5)),
                          DirectionalLight((-0.3, -1.0, -0.2), 0.6),
                          PointLight((-4.0, 1.0, 2.0), 0.3, attenuation=(1.0, 0.2, 0.05)),
                          SpotLight((0.5, 4.0, 1.0), (0.0, -1.0, -0.3), 0.8, 20.0, 50.0)])
    ambient = np.array([0.1, 0.2, 0.05])
    materials = np.stack([pack_material(Material(diffuse=0.2)),
                          pack_material(Material(diffuse=(0.8, 0.6, 0.4), ambient=(0.5, 0.4, 0.3),
                                                 specular=(0.7, 0.5, 0.2),
                                                 shininess=shininess))])
    code = ILLUMINATION_MODELS[model]
    w = scratch_with(p, nrm, v)
    _illuminate_batch(n, 1, lights, ambient, materials, code, w, np.zeros((0, MAP_WIDTH)),
                      np.zeros(1, np.float32))
    got = np.stack([w[int(r):int(r) + n] for r in (batch.AR, batch.AG, batch.AB,
                                                    batch.SR, batch.SG, batch.SB)], axis=1)
    want = np.array([illuminate(*p[k], *nrm[k], *eye, lights, ambient, materials, 1, code)
                     for k in range(n)])
    np.testing.assert_array_equal(got, want)
    assert (want[:, 3:] > 0).any() and (want[:, 3:] == 0).any()   # both branches taken


@pytest.mark.parametrize("two_sided", [False, True])
def test_interpolate_surface_matches_plain_arithmetic(two_sided):
    rng = np.random.default_rng(3)
    world = rng.normal(size=(3, 3)).astype(np.float32)
    normal = rng.normal(size=(3, 3)).astype(np.float32)
    normal[2] = 0.0                              # a zero normal stays zero
    faces = np.array([[0, 1, 2]], np.int32)
    eye = np.array([0.0, 0.0, 5.0, 1.0])
    n, first = 20, 7
    bary = rng.dirichlet((1, 1, 1), size=n)
    bary[0] = (0.0, 0.0, 1.0)
    w = np.full(batch.SCRATCH_ROWS * batch.BATCH, np.nan)
    for r, col in zip((batch.B0, batch.B1, batch.B2), bary.T):
        w[int(r) + first:int(r) + first + n] = col
    batch.interpolate_surface(np.uint64(0), first, n, faces, world, normal, two_sided, eye, w)
    rows = lambda *rs: np.stack([w[int(r) + first:int(r) + first + n] for r in rs], axis=1)
    w64, n64 = world.astype(np.float64), normal.astype(np.float64)
    for k, (b0, b1, b2) in enumerate(bary):
        pt = [b0 * w64[0, c] + b1 * w64[1, c] + b2 * w64[2, c] for c in range(3)]
        nv = [b0 * n64[0, c] + b1 * n64[1, c] + b2 * n64[2, c] for c in range(3)]
        length2 = nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]
        if length2 > 0:
            inv = 1.0 / np.sqrt(length2)
            nv = [x * inv for x in nv]
        if two_sided:
            nv = list(_face_toward(*pt, *nv, *eye))
        view = [eye[c] - pt[c] for c in range(3)]
        inv = 1.0 / np.sqrt(sum(x * x for x in view))
        assert rows(batch.PX, batch.PY, batch.PZ)[k].tolist() == pt
        assert rows(batch.NX, batch.NY, batch.NZ)[k].tolist() == nv
        assert rows(batch.VX, batch.VY, batch.VZ)[k].tolist() == [x * inv for x in view]
    # Rows outside first .. first + n - 1 are untouched.
    assert np.isnan(w[int(batch.PX):int(batch.PX) + first]).all()
