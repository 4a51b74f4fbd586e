"""Size limits and the early memory check (rasterizer.limits)."""

import subprocess
import sys
import textwrap

import pytest

from rasterizer import limits


def test_available_memory_is_what_the_machine_reports():
    have = limits.available_memory()
    with open("/proc/meminfo") as fh:
        total = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("MemTotal:"))
    assert 0 < have <= total


def test_the_error_is_a_memory_error_and_a_value_error():
    with pytest.raises(limits.InsufficientMemoryError) as info:
        limits.check_memory(1 << 62, "render of 3 triangles at 16x16")
    assert isinstance(info.value, MemoryError) and isinstance(info.value, ValueError)
    assert str(info.value).startswith("render of 3 triangles at 16x16: needs about "
                                      "4611686018.4 GB, only ")
    limits.check_memory(1, "anything")                         # fits: no error


# A real limit, not a patched function: the child process caps its own address space
# (RLIMIT_AS) at 2 GB above what it already uses, then asks for more than that.
_CHILD = textwrap.dedent("""
    import resource, sys
    import numpy as np
    import rasterizer as rz
    from rasterizer import limits, reference, scenefile
    mesh = rz.Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]])
    size = next(int(l.split()[1]) * 1024 for l in open("/proc/self/status")
                if l.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (size + (2 << 30), resource.RLIM_INFINITY))
    for name, call in [("fast", lambda: rz.render(mesh, 16384, 16384)),
                       ("reference", lambda: reference.render(rz.Scene(
                           rz.Camera.look_at((0, 0, 3)), objects=[rz.Object(mesh)]),
                           16384, 16384, samples=16)),
                       ("scene file", lambda: scenefile.load(sys.argv[1]))]:
        try:
            call()
            print(name, "rendered")
        except limits.InsufficientMemoryError as exc:
            print(name, "refused:", exc)
    print("small", rz.render(mesh, 64, 64).color.shape)
    # a workspace that passed the check for a small render checks a larger one again
    from rasterizer.pipeline import Workspace, pack_scene, render_packed
    scene = rz.Scene(rz.Camera.look_at((0, 0, 3)), objects=[rz.Object(mesh)])
    packed, ws = pack_scene(scene), Workspace()
    render_packed(packed, scene.camera, 64, 64, workspace=ws)
    try:
        render_packed(packed, scene.camera, 16384, 16384, workspace=ws)
        print("workspace rendered")
    except limits.InsufficientMemoryError as exc:
        print("workspace refused:", exc)
""")


def test_a_render_needing_more_memory_than_the_process_can_get_fails_early(tmp_path):
    scene = tmp_path / "many.toml"
    spheres = "".join(f'[[objects]]\nmesh = "sphere"\nparams = {{ segments = 2048, rings = '
                      f'{1000 + k} }}\n' for k in range(3))
    scene.write_text('version = 1\n[camera]\neye = [0, 0, 5]\n' + spheres)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(scene)], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("fast refused: render of 1 triangles at 16384x16384: needs "
                               "about 10.7 GB, only ")
    assert lines[1].startswith("reference refused: reference render of 1 triangles at "
                               "16384x16384: needs about ")
    assert lines[2].startswith("scene file refused: ") and "many.toml: building its " \
        "primitives (12288000 triangles): needs about 4.9 GB" in lines[2]
    assert lines[3] == "small (64, 64, 3)"
    assert lines[4].startswith("workspace refused: render of 1 triangles at 16384x16384: ")


def test_a_pixels_raster_entries_are_padded_to_whole_groups_of_four():
    # 1 entry at one sample per pixel; else S samples and the centre, rounded up so that
    # no group of four entries the raster pass tests reaches into the next pixel's
    assert [limits.entry_stride(s + (s > 1)) for s in limits.SAMPLE_COUNTS] == [1, 4, 8, 12, 20]
    assert all(limits.entry_stride(n) % limits.ROW_PAD == 0 for n in range(2, 40))
    assert all(0 <= limits.entry_stride(n) - n < limits.ROW_PAD for n in range(1, 40))
