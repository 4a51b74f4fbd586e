"""The result of a render: colour plus the geometry buffers behind it."""

import os

import numpy as np

__all__ = ["Frame", "OUTPUTS", "check_outputs"]

#: Buffer names a render can produce, in Frame order.
OUTPUTS = ("color", "depth", "normal", "object_id", "face_id")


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

    A buffer not asked for with ``outputs=`` is None; ``color`` is always present.
    """

    __slots__ = OUTPUTS

    def __init__(self, color, depth=None, normal=None, object_id=None, face_id=None):
        self.color = color
        self.depth = depth
        self.normal = normal
        self.object_id = object_id
        self.face_id = face_id

    @property
    def shape(self):
        """(height, width)."""
        return self.color.shape[:2]

    def save(self, path):
        """Write the colour image; the format follows the extension (PNG, JPEG, ...).

        The file is written beside its destination and renamed into place, so an
        interrupted save never leaves a truncated image.
        """
        import imageio.v3 as iio

        from rasterizer.writers import atomic_write
        path = os.fspath(path)
        ext = os.path.splitext(path)[1] or ".png"
        atomic_write(path, iio.imwrite("<bytes>", self.color, extension=ext))

    def _repr_png_(self):
        import imageio.v3 as iio
        return iio.imwrite("<bytes>", self.color, extension=".png")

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
