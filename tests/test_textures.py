"""Texture sampling: UV orientation, bilinear filtering, repeat wrapping."""

import numpy as np
import pytest

from rasterizer.reference import sample_texture
from shading.textures import Texture, sample_bilinear

IMAGE = np.array([[[1.0, 0, 0], [0, 1.0, 0]],        # top row: red, green
                  [[0, 0, 1.0], [1.0, 1.0, 1.0]]])   # bottom row: blue, white


def kernel_sample(image, u, v):
    flat = image.reshape(-1, 3).astype(np.float32)
    return np.array(sample_bilinear(flat, 0, image.shape[1], image.shape[0], u, v))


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
    np.testing.assert_allclose(sample_texture(IMAGE, np.array([uv])), [expect], atol=1e-6)


def test_uint8_grey_and_rgba_images():
    t = Texture(np.full((3, 4), 255, np.uint8))
    assert t.image.shape == (3, 4, 3) and t.image.dtype == np.float32 and t.image.max() == 1.0
    rgba = Texture(np.zeros((2, 2, 4), np.uint8))
    assert rgba.image.shape == (2, 2, 3)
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
