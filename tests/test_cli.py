"""The command line (so far: the built-in default scene)."""

import subprocess
import sys

import imageio.v3 as iio
import numpy as np

import rasterizer as rz
from rasterizer.cli import main


def test_render_default_writes_the_default_scene(tmp_path, capsys):
    out = tmp_path / "default.png"
    assert main(["render", "--default", "-o", str(out), "--width", "64", "--height", "48"]) == 0
    np.testing.assert_array_equal(iio.imread(out), rz.render(rz.default_scene(), 64, 48).color)
    assert "wrote" in capsys.readouterr().out


def test_usage_errors_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rasterizer", "render"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert "--default" in proc.stderr


def test_render_errors_exit_1(tmp_path, capsys):
    assert main(["render", "--default", "-o", str(tmp_path / "x.png"), "--width", "0"]) == 1
    assert "width: must be between 1 and 16384, got 0" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
