"""Where a frame's time goes, kernel by kernel, with Linux ``perf`` (Numba's compiled code
has no symbols perf can read, so this maps the sampled addresses to the kernels itself).

    python -m bench.profile_kernels run bunny phong 1920x1080 all 1 300 --out /tmp/prof &&
    perf record -o /tmp/prof/perf.data python -m bench.profile_kernels run bunny phong \\
        1920x1080 all 1 300 --out /tmp/prof
    perf report -i /tmp/prof/perf.data --no-children --sort sym > /tmp/prof/report.txt
    python -m bench.profile_kernels report /tmp/prof [--relative raster_tile#0]

``run`` renders a scene (a mesh of ../shared/meshes, or ``head`` for the textured head,
Phong, whose shading argument is its texture filter, ``phong`` for the default, or
``plain`` for the same mesh without its texture; ``color`` or ``all`` outputs; samples; frames) in a loop after a warm-up, and writes each
compiled kernel's address (``addresses.json``) and machine code (``<kernel>.bin``, for
``objdump -D -b binary -mi386:x86-64 --start-address=0x...``) to ``--out``. Addresses
change between processes, so run it under perf and read the files that run wrote (the
first command only compiles). ``report`` sums the samples per kernel, with the hottest
64-byte blocks of each (offsets into its ``.bin``); ``--relative KERNEL`` adds each share
over that kernel's, which the machine's swings between two runs cancel out of (compare two
trees by a kernel both leave alone: wall times on the shared machine swing 1.5x within
minutes, these ratios by about 5%).
"""

import argparse
import bisect
import collections
import ctypes
import json
import re
import sys
import time
from pathlib import Path

_KERNEL_MODULES = ("rasterizer.tile_shade", "rasterizer.tiles", "rasterizer.tile_raster",
                   "rasterizer.tile_output", "rasterizer.triangle_setup", "rasterizer.binning",
                   "rasterizer.vertex_stage", "rasterizer.scheduling", "shading.batch",
                   "shading.textures")


#: Bytes of machine code read and attributed from each kernel's start: the textured
#: ``shade_tile`` is over 64 KiB (at 64 KiB a quarter of its samples went to "other").
_SPAN = 0x40000


def _mapped_bytes(address):
    """How many bytes from ``address`` to the end of its mapping (at most ``_SPAN``)."""
    for line in open("/proc/self/maps"):
        lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
        if lo <= address < hi:
            return min(_SPAN, hi - address)
    return 0


def run(mesh, shading, size, outputs, samples, frames, out):
    import importlib

    from bench.scenes import load_mesh, mesh_scene, textured_scene
    from rasterizer.frame import DEFAULT_OUTPUTS
    from rasterizer.pipeline import Workspace, pack_scene, render_packed
    width, height = (int(x) for x in size.split("x"))
    if mesh == "head":
        scene = textured_scene(width, height)
        material = scene.objects[0].material
        if shading == "plain":
            material.texture = None
        elif shading != "phong":
            material.filter = shading
    else:
        scene = mesh_scene(load_mesh(mesh), shading, width, height)
    wanted = ("color",) if outputs == "color" else DEFAULT_OUTPUTS
    packed, ws = pack_scene(scene), Workspace()

    def frame():
        render_packed(packed, scene.camera, width, height, wanted, workspace=ws,
                      samples=samples)
    for _ in range(5):
        frame()
    out.mkdir(parents=True, exist_ok=True)
    addresses = {}
    for name in _KERNEL_MODULES:
        for attr, dispatcher in vars(importlib.import_module(name)).items():
            for i, compiled in enumerate(getattr(dispatcher, "overloads", {}).values()):
                address = compiled.library.get_pointer_to_function(
                    compiled.fndesc.llvm_func_name)
                if address:
                    key = f"{attr}#{i}"
                    addresses[key] = address
                    (out / f"{key}.bin").write_bytes(
                        ctypes.string_at(address, _mapped_bytes(address)))
    (out / "addresses.json").write_text(json.dumps(addresses))
    start = time.perf_counter()
    for _ in range(frames):
        frame()
    print(f"{(time.perf_counter() - start) / frames * 1e3:.2f} ms/frame", file=sys.stderr)


def report(folder, top=18, relative=None):
    """Print each kernel's share of the samples, and its hottest 64-byte blocks; with
    ``relative`` (a kernel, e.g. ``raster_tile#0``), also each share divided by that
    kernel's: a ratio that the machine's swings between runs cancel out of, for comparing
    two trees when the kernel named does not change between them."""
    addresses = json.loads((folder / "addresses.json").read_text())
    starts = sorted((a, k) for k, a in addresses.items())
    keys = [a for a, _ in starts]
    total, hot = collections.Counter(), collections.defaultdict(collections.Counter)
    for line in open(folder / "report.txt"):
        m = re.match(r"\s*([\d.]+)%\s+\[\.\]\s+(\S+)", line)
        if not m:
            continue
        share, symbol = float(m.group(1)), m.group(2)
        if symbol.startswith("0x"):
            address = int(symbol, 16)
            i = bisect.bisect_right(keys, address) - 1
            if i >= 0 and address - keys[i] < _SPAN:
                name = starts[i][1]
                total[name] += share
                hot[name][(address - keys[i]) // 64 * 64] += share
                continue
            symbol = "(other compiled code)"
        total[symbol] += share
    base = total.get(relative) if relative else None
    if relative and not base:
        raise SystemExit(f"--relative: no samples in {relative!r}")
    for name, share in total.most_common(top):
        blocks = ", ".join(f"{hex(o)} {s:.1f}%" for o, s in hot[name].most_common(4))
        ratio = f"{share / base:6.3f}x  " if base else ""
        print(f"{share:6.2f}%  {ratio}{name:36s} {blocks}")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m bench.profile_kernels")
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    for name in ("mesh", "shading", "size", "outputs"):
        r.add_argument(name)
    r.add_argument("samples", type=int)
    r.add_argument("frames", type=int)
    r.add_argument("--out", type=Path, default=Path("/tmp/profile_kernels"))
    p = sub.add_parser("report")
    p.add_argument("folder", type=Path)
    p.add_argument("--relative", metavar="KERNEL",
                   help="also print each share over this kernel's (e.g. raster_tile#0)")
    args = parser.parse_args(argv)
    if args.command == "run":
        run(args.mesh, args.shading, args.size, args.outputs, args.samples, args.frames,
            args.out)
    else:
        report(args.folder, relative=args.relative)


if __name__ == "__main__":
    main()
