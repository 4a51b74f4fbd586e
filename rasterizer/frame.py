"""The result of a render: colour plus the geometry buffers behind it."""

import os
import warnings

import numpy as np

__all__ = ["Frame", "OUTPUTS", "DEFAULT_OUTPUTS", "ALPHA_EXTENSIONS", "check_outputs"]

#: Buffer names a render can produce, in Frame order.
OUTPUTS = ("color", "depth", "normal", "object_id", "face_id", "coverage")
#: What a render fills unless told otherwise (``coverage`` only when asked for).
DEFAULT_OUTPUTS = OUTPUTS[:5]
#: Image formats that can hold the alpha channel of ``Frame.rgba``.
ALPHA_EXTENSIONS = (".png", ".tif", ".tiff", ".webp")


class Frame:
    """One rendered image and its buffers. Row 0 is the top of the image.

    Attributes
    ----------
    color : (H, W, 3) uint8
    depth : (H, W) float32 or None
        Camera-space distance along the view axis (world units); 0 where no surface.
    normal : (H, W, 3) float32 or None
        World-space unit shading normal; 0 where no surface.
    object_id : (H, W) int32 or None
        Index into ``scene.objects``; -1 where no surface.
    face_id : (H, W) int32 or None
        Face index within that object's mesh; -1 where no surface.
    coverage : (H, W) float32 or None
        Fraction of the pixel's samples covered by any surface (0 or 1 at one sample per
        pixel); for compositing (``rgba``). Not in the default outputs.

    A buffer not asked for with ``outputs=`` is None; ``color`` is always present.
    ``background`` is the (3,) uint8 colour empty samples showed (for ``rgba``).
    """

    __slots__ = OUTPUTS + ("background",)

    def __init__(self, color, depth=None, normal=None, object_id=None, face_id=None,
                 coverage=None, background=None):
        self.color = color
        self.depth = depth
        self.normal = normal
        self.object_id = object_id
        self.face_id = face_id
        self.coverage = coverage
        self.background = None if background is None else np.asarray(background, np.uint8)

    @property
    def shape(self):
        """(height, width)."""
        return self.color.shape[:2]

    def rgba(self):
        """(H, W, 4) uint8 colour with straight (not premultiplied) alpha from ``coverage``:
        alpha = round(255 * coverage), and the background's share taken out of the colour,
        rgb = (c - (1 - a) * background) / a, so compositing over a new background gives
        what rendering over it would (to within rounding). Fully empty pixels are (0, 0,
        0, 0). Needs ``coverage`` among the outputs."""
        cov = self._need("coverage").astype(np.float64)[:, :, None]
        if self.background is None:
            raise ValueError("rgba: the frame does not know its background colour")
        c = self.color / 255.0
        bg = self.background / 255.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rgb = np.where(cov > 0, (c - (1.0 - cov) * bg) / cov, 0.0)
        out = np.empty(self.color.shape[:2] + (4,), np.uint8)
        out[:, :, :3] = np.floor(np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5)
        out[:, :, 3] = np.floor(cov[:, :, 0] * 255.0 + 0.5)
        return out

    def save(self, path, alpha=False):
        """Write the colour image; the format follows the extension (PNG, JPEG, ...).
        ``alpha=True`` writes ``rgba()`` instead (PNG, TIFF or WebP).

        The file is written beside its destination and renamed into place, so an
        interrupted save never leaves a truncated image (see
        ``rasterizer.writers.atomic_file`` for symlinks and special files). A path with no
        extension gets PNG.
        """
        import imageio.v3 as iio

        from rasterizer.writers import atomic_write
        path = os.fspath(path)
        ext = os.path.splitext(path)[1] or ".png"
        image = self.rgba() if alpha else self.color
        if alpha and ext.lower() not in ALPHA_EXTENSIONS:
            raise ValueError(f"{path}: {ext} cannot hold an alpha channel; use "
                             f"{', '.join(ALPHA_EXTENSIONS)}")
        try:
            with warnings.catch_warnings():     # imageio warns before it fails
                warnings.simplefilter("ignore")
                data = iio.imwrite("<bytes>", image, extension=ext)
        except Exception:  # imageio raises KeyError, ValueError, ... for unknown formats
            raise ValueError(f"{path}: cannot write an image with extension {ext!r}; use "
                             ".png, .jpg, .bmp, .tif, .webp") from None
        atomic_write(path, data)

    def _repr_png_(self):
        import imageio.v3 as iio
        return iio.imwrite("<bytes>", self.color, extension=".png")

    def _repr_html_(self):
        return _html([("color", self.color)])

    def depth_image(self):
        """(H, W) uint8: near surfaces bright, far ones dark, no surface black (the covered
        depth range stretched over 255..32)."""
        d = self._need("depth")
        covered = d > 0
        out = np.zeros(d.shape, np.uint8)
        if covered.any():
            lo, hi = float(d[covered].min()), float(d[covered].max())
            t = (d[covered] - lo) / (hi - lo) if hi > lo else np.zeros(int(covered.sum()))
            out[covered] = np.round(255 - 223 * t).astype(np.uint8)
        return out

    def normal_image(self):
        """(H, W, 3) uint8: world normals as colours, (n + 1)/2; no surface black."""
        n = self._need("normal")
        covered = np.any(n != 0, axis=2, keepdims=True)
        return np.where(covered, np.round((n + 1.0) * 127.5), 0).astype(np.uint8)

    def id_image(self, which="object_id"):
        """(H, W, 3) uint8: a distinct colour per object (or face) id; no surface black."""
        ids = self._need(which).astype(np.int64)
        h = (ids * 2654435761) & 0xFFFFFF                   # Knuth's multiplicative hash
        rgb = np.stack([(h >> 16) & 255, (h >> 8) & 255, h & 255], axis=-1)
        rgb = 64 + (rgb * 191) // 255
        rgb[ids < 0] = 0
        return rgb.astype(np.uint8)

    def to_pil(self):
        """The colour image as a PIL.Image (needs Pillow)."""
        from PIL import Image
        return Image.fromarray(self.color)

    def panel(self, *buffers):
        """Side-by-side display of buffers (default: every one rendered) for notebooks:
        an object with ``_repr_html_`` and ``_repr_png_``."""
        names = buffers or tuple(k for k in OUTPUTS if getattr(self, k) is not None)
        images = []
        for name in names:
            if name == "color":
                images.append((name, self.color))
            elif name == "depth":
                images.append((name, self.depth_image()))
            elif name == "normal":
                images.append((name, self.normal_image()))
            elif name in ("object_id", "face_id"):
                images.append((name, self.id_image(name)))
            elif name == "coverage":
                images.append((name, np.round(self._need(name) * 255).astype(np.uint8)))
            else:
                raise ValueError(f"panel: unknown buffer {name!r}; choose from {', '.join(OUTPUTS)}")
        return _Panel(images)

    def _need(self, name):
        data = getattr(self, name)
        if data is None:
            raise ValueError(f"{name}: not rendered (ask for it with outputs=)")
        return data

    def __eq__(self, other):
        if not isinstance(other, Frame):
            return NotImplemented
        return all((a is None and b is None) or (a is not None and b is not None
                                                  and np.array_equal(a, b))
                   for a, b in zip((getattr(self, k) for k in OUTPUTS),
                                   (getattr(other, k) for k in OUTPUTS)))

    def __repr__(self):
        h, w = self.shape
        have = [k for k in OUTPUTS if getattr(self, k) is not None]
        covered = "" if self.object_id is None else f", {int((self.object_id >= 0).sum())} px covered"
        return f"Frame({w}x{h}, outputs={have}{covered})"


def check_outputs(outputs):
    """Validate an ``outputs=`` argument: a subset of OUTPUTS (colour is always made)."""
    if isinstance(outputs, str):
        outputs = [s.strip() for s in outputs.split(",") if s.strip()]
    try:
        outputs = tuple(outputs)
    except TypeError:
        raise TypeError(f"outputs: must be a sequence of names, got {outputs!r}") from None
    for name in outputs:
        if name not in OUTPUTS:
            raise ValueError(f"outputs: unknown output {name!r}; choose from {', '.join(OUTPUTS)}")
    return frozenset(outputs) | {"color"}


def _png_b64(image):
    import base64

    import imageio.v3 as iio
    return base64.b64encode(iio.imwrite("<bytes>", image, extension=".png")).decode("ascii")


def _html(images):
    cells = "".join(
        f'<figure style="display:inline-block;margin:0 4px">'
        f'<img src="data:image/png;base64,{_png_b64(img)}"/>'
        f'<figcaption style="text-align:center">{name}</figcaption></figure>'
        for name, img in images)
    return f"<div>{cells}</div>"


class _Panel:
    """Buffers side by side (from ``Frame.panel``)."""

    def __init__(self, images):
        self.images = images

    def _repr_html_(self):
        return _html(self.images)

    def _repr_png_(self):
        import imageio.v3 as iio
        rgb = [np.repeat(im[:, :, None], 3, axis=2) if im.ndim == 2 else im
               for _, im in self.images]
        return iio.imwrite("<bytes>", np.concatenate(rgb, axis=1), extension=".png")
