"""Command line: ``rasterizer render --default -o out.png``.

Only the built-in default scene for now; scene files come with the scene-file format.
Exit codes: 0 success, 1 render failure, 2 usage error.
"""

import argparse
import sys
import time

__all__ = ["main"]


def _parser():
    parser = argparse.ArgumentParser(prog="rasterizer", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    render = sub.add_parser("render", help="render a scene to an image")
    render.add_argument("--default", action="store_true", required=True,
                        help="render the built-in default scene (primitives only)")
    render.add_argument("-o", "--output", default="default.png",
                        help="output image; format from the extension (default: default.png)")
    render.add_argument("--width", type=int, default=800)
    render.add_argument("--height", type=int, default=600)
    render.add_argument("--reference", action="store_true",
                        help="use the slow reference renderer instead of the fast one")
    render.add_argument("--quiet", action="store_true", help="print nothing on success")
    return parser


def main(argv=None):
    args = _parser().parse_args(argv)
    import rasterizer
    from rasterizer import reference
    start = time.perf_counter()
    try:
        scene = rasterizer.default_scene()
        render = reference.render if args.reference else rasterizer.render
        frame = render(scene, args.width, args.height)
        frame.save(args.output)
    except (ValueError, TypeError, OSError) as exc:
        print(f"rasterizer: error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"wrote {args.output} ({args.width}x{args.height}, "
              f"{scene.triangle_count} triangles, {time.perf_counter() - start:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
