"""An interactive viewer for Jupyter: sliders for azimuth, elevation and distance,
dropdowns for shading and illumination, redrawn by the fast renderer.

Needs ipywidgets (``pip install "rasterizer[notebook]"``).
"""

import math

import numpy as np

from rasterizer.api import VIEW_DIRECTION, as_scene
from rasterizer.camera import Camera
from rasterizer.renderer import Renderer

__all__ = ["view"]

_AS_IS = "(as in the scene)"


def view(x, width=480, height=360, samples=4, **options):
    """An ipywidgets viewer of ``x`` (anything ``rasterizer.render`` accepts), drawn with
    ``samples`` samples per pixel (anti-aliased by default).

    Returns the widget (display it, or make it a cell's last expression).
    """
    try:
        import ipywidgets as widgets
    except ImportError:
        raise ImportError('rasterizer.notebook.view needs ipywidgets: '
                          'pip install "rasterizer[notebook]"') from None
    renderer = Renderer(width, height, outputs=("color",), samples=samples)
    base = as_scene(x, width, height, **options)
    centre, radius = base.bounding_sphere()
    d = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
    start = base.camera
    dist0 = float(np.linalg.norm(start.eye - centre)) or radius * 3
    azimuth = widgets.FloatSlider(value=math.degrees(math.atan2(d[0], d[2])), min=-180,
                                  max=180, step=1, description="azimuth")
    elevation = widgets.FloatSlider(value=math.degrees(math.asin(d[1])), min=-89, max=89,
                                    step=1, description="elevation")
    distance = widgets.FloatSlider(value=dist0, min=dist0 * 0.3, max=dist0 * 4,
                                   step=dist0 / 100, description="distance")
    shading = widgets.Dropdown(options=[_AS_IS, "flat", "gouraud", "phong", "unlit"],
                               description="shading")
    illumination = widgets.Dropdown(options=[_AS_IS, "phong", "blinn-phong"],
                                    description="specular")
    image = widgets.Image(format="png", width=width, height=height)

    def camera():
        az, el = math.radians(azimuth.value), math.radians(elevation.value)
        offset = np.array([math.sin(az) * math.cos(el), math.sin(el),
                           math.cos(az) * math.cos(el)]) * distance.value
        return Camera.look_at(centre + offset, centre, (0, 1, 0), start.fov_y_deg or 40.0,
                              max(distance.value - radius * 1.5, distance.value * 1e-3) * 0.5,
                              distance.value + radius * 3)

    def redraw(_=None):
        extra = dict(options)
        if shading.value != _AS_IS:
            extra["shading"] = shading.value
        if illumination.value != _AS_IS:
            extra["illumination"] = illumination.value
        image.value = renderer.render(x, camera=camera(), **extra)._repr_png_()

    for w in (azimuth, elevation, distance, shading, illumination):
        w.observe(redraw, names="value")
    redraw()
    box = widgets.VBox([image, widgets.HBox([azimuth, elevation, distance]),
                        widgets.HBox([shading, illumination])])
    box.redraw, box.camera = redraw, camera
    return box
