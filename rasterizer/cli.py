"""Command line: render scene files in batches, inspect and validate them.

    rasterizer render SCENE... [-o OUT | --out-dir DIR] [--width W --height H]
                      [--set key.path=value ...] [--outputs color,depth,...] [--quiet]
                      [--allow-outside-paths]
    rasterizer render --default [-o default.png]
    rasterizer info SCENE
    rasterizer validate SCENE...
    rasterizer warmup [--quiet]

A scene file's ``render.output`` is relative to the scene file's folder and may not leave
it (``--allow-outside-paths`` lifts that; ``-o`` and ``--out-dir`` are the user's own
choice and always apply).

Exit codes: 0 success, 1 if any scene failed, 2 for usage errors, 130 when interrupted
(Ctrl-C or SIGTERM). A failing scene does not stop the others. Outputs are written
atomically (see ``rasterizer.writers``).
"""

import argparse
import atexit
import logging
import os
import signal
import sys
import threading
import time

from rasterizer.batch import collisions, numbered_path

__all__ = ["main", "console_main"]


def _parser():
    parser = argparse.ArgumentParser(prog="rasterizer",
                                     description="Fast CPU rasterizer: render scene files.")
    sub = parser.add_subparsers(dest="command", required=True)

    render = sub.add_parser("render", help="render scene files (or the built-in default scene)")
    render.add_argument("scenes", nargs="*", metavar="SCENE", help="TOML or JSON scene files")
    render.add_argument("--default", action="store_true",
                        help="render the built-in default scene (primitives only)")
    where = render.add_mutually_exclusive_group()
    where.add_argument("-o", "--output", help="output file (one scene only); the extension "
                                              "picks the format: .png .jpg .npz .gif")
    where.add_argument("--out-dir", help="folder for every scene's output")
    render.add_argument("--width", type=int, help="override render.width")
    render.add_argument("--height", type=int, help="override render.height")
    render.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override any key, e.g. objects[0].shading=flat (repeatable)")
    render.add_argument("--outputs", help="comma-separated buffers: color,depth,normal,"
                                          "object_id,face_id,coverage")
    render.add_argument("--samples", type=int, metavar="N",
                        help="samples per pixel, 1 2 4 8 or 16 (override render.samples; "
                             "--default uses 4)")
    render.add_argument("--alpha", action="store_true",
                        help="write colour as RGBA with alpha = coverage (render.alpha)")
    render.add_argument("--reference", action="store_true",
                        help="use the slow reference renderer instead of the fast one")
    render.add_argument("--allow-outside-paths", action="store_true",
                        help="let a scene file's render.output leave the scene file's folder")
    render.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    farm = render.add_argument_group("batches (rasterizer.batch)")
    cluster = farm.add_mutually_exclusive_group()
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="run on an existing Dask cluster (tcp://HOST:PORT)")
    cluster.add_argument("--workers", type=int, metavar="N",
                         help="start a local Dask cluster of N worker processes")
    farm.add_argument("--threads-per-worker", type=int, metavar="T",
                      help="Numba threads per local worker (default: cores / N)")
    farm.add_argument("--chunk", type=int, metavar="K",
                      help="frames of an animation per task (default 12)")
    farm.add_argument("--resume", action="store_true",
                      help="skip frames whose outputs exist and match the manifest")
    farm.add_argument("--manifest", metavar="FILE",
                      help="JSON-lines record of every output (default: "
                           "rasterizer-manifest.jsonl beside the outputs)")

    info = sub.add_parser("info", help="print what a scene contains, without rendering")
    info.add_argument("scene", metavar="SCENE")
    info.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")

    validate = sub.add_parser("validate", help="check scene files without rendering")
    validate.add_argument("scenes", nargs="+", metavar="SCENE")

    warm = sub.add_parser("warmup", help="compile every kernel variant into the disk cache "
                                         "and write the modules' bytecode (for Docker "
                                         "images and CI)")
    warm.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    return parser


def _overrides(args):
    sets = list(args.set)
    for key in ("width", "height"):
        value = getattr(args, key, None)
        if value is not None:
            sets.append(f"render.{key}={value}")
    if getattr(args, "outputs", None):
        names = ", ".join(f'"{s.strip()}"' for s in args.outputs.split(",") if s.strip())
        sets.append(f"render.outputs=[{names}]")
    if getattr(args, "samples", None) is not None:
        sets.append(f"render.samples={args.samples}")
    if getattr(args, "alpha", False):
        sets.append("render.alpha=true")
    return sets


def _render_scene_file(sf, output, use_reference, progress, written):
    """Render every frame of a SceneFile and write it; ``written(n)`` counts frames as
    their files land (so a scene that fails half-way still reports what it wrote)."""
    import rasterizer
    from rasterizer import reference
    from rasterizer.pack import refresh_packed
    from rasterizer.pipeline import Workspace, pack_scene, render_packed
    from rasterizer.writers import write_frame, write_gif
    outputs, wanted, samples = sf.outputs, sf.render_outputs, sf.samples
    encoding = sf.output_encoding
    render = reference.render if use_reference else rasterizer.render
    if sf.animation is None:
        write_frame(render(sf.scene, sf.width, sf.height, outputs=wanted, samples=samples,
                           output_encoding=encoding), output, outputs, sf.alpha)
        progress.update(1)
        written(1)
        return
    gif = output.lower().endswith(".gif")
    if gif and set(outputs) - {"color"}:
        raise ValueError(f"render.outputs: a .gif holds colour only, got {outputs}")
    # Packed once; between frames only the camera and the model matrices change.
    packed = pack_scene(sf.scene)
    workspace = Workspace()

    def frames():
        nonlocal packed
        for k in range(sf.frame_count):
            scene = sf.scene_at(k)
            if use_reference:
                frame = render(scene, sf.width, sf.height, outputs=wanted, samples=samples,
                               output_encoding=encoding)
            else:
                if not refresh_packed(packed, scene):   # same meshes: only matrices move
                    packed = pack_scene(scene)
                frame = render_packed(packed, scene.camera, sf.width, sf.height, wanted,
                                      workspace=workspace, samples=samples,
                                      output_encoding=encoding)
            yield frame
            progress.update(1)

    if gif:         # streamed: one frame in memory at a time, the file renamed at the end
        write_gif(frames(), output, sf.animation["fps"])
        written(sf.frame_count)
    else:
        for k, frame in enumerate(frames()):
            write_frame(frame, numbered_path(output, k), outputs, sf.alpha)
            written(1)


def _cmd_render(args, parser):
    import rasterizer
    from rasterizer import reference, scenefile
    from rasterizer.writers import write_frame
    if not args.scenes and not args.default:
        parser.error("render: give SCENE files or --default")
    if args.default and args.scenes:
        parser.error("render: --default takes no SCENE files")
    if args.output and len(args.scenes) > 1:
        parser.error("render: -o/--output needs exactly one SCENE; use --out-dir for several")
    for s in args.set:
        if "=" not in s:
            parser.error(f"--set {s!r}: expected key.path=value")
    quiet = args.quiet
    start = time.perf_counter()
    failures = n_frames = 0

    if args.default:
        width, height = args.width or 800, args.height or 600
        output = args.output or os.path.join(args.out_dir or ".", "default.png")
        outputs = [s.strip() for s in (args.outputs or "color").split(",") if s.strip()]
        samples = 4 if args.samples is None else args.samples
        try:
            render = reference.render if args.reference else rasterizer.render
            frame = render(rasterizer.default_scene(), width, height, samples=samples,
                           outputs=outputs + (["coverage"] if args.alpha else []))
            write_frame(frame, output, outputs, args.alpha)
            n_frames = 1
        except (ValueError, TypeError, OSError) as exc:
            _failure_or_interrupt(exc)
            print(f"rasterizer: error: {exc}", file=sys.stderr)
            failures = 1
        if not quiet:
            print(f"wrote {output} ({width}x{height}); 1 scene, {n_frames} frames, "
                  f"{time.perf_counter() - start:.2f} s, {failures} failed")
        return 1 if failures else 0

    if args.scheduler or args.workers is not None or args.resume or args.manifest \
            or args.chunk is not None:
        return _cmd_render_batch(args, parser, start)

    loaded = []
    for path in args.scenes:
        try:
            outside = args.allow_outside_paths or bool(args.output or args.out_dir)
            loaded.append((path, scenefile.load(path, _overrides(args),
                                                allow_outside_paths=outside)))
        except (ValueError, TypeError, OSError) as exc:
            _failure_or_interrupt(exc)
            print(f"rasterizer: error: {exc}", file=sys.stderr)
            failures += 1
    jobs = []
    for path, sf in loaded:
        output = args.output or sf.output
        if args.out_dir:
            output = os.path.join(args.out_dir, os.path.basename(output))
        jobs.append((path, sf, output))
    clashes = collisions(jobs)
    if clashes:
        for line in clashes:
            print(f"rasterizer: error: {line}", file=sys.stderr)
        return 2
    total = sum(sf.frame_count for _, sf in loaded)
    from tqdm import tqdm
    count = [0]

    def written(n):
        count[0] += n

    with tqdm(total=total, unit="frame", file=sys.stderr,
              disable=quiet or not sys.stderr.isatty()) as progress:
        for path, sf, output in jobs:
            try:
                _render_scene_file(sf, output, args.reference, progress, written)
            except (ValueError, TypeError, OSError) as exc:
                _failure_or_interrupt(exc)
                print(f"rasterizer: error: {path}: {exc}", file=sys.stderr)
                failures += 1
    n_frames = count[0]
    if not quiet:
        print(f"{len(args.scenes)} scenes, {n_frames} frames, "
              f"{time.perf_counter() - start:.2f} s, {failures} failed")
    return 1 if failures else 0


def _cmd_render_batch(args, parser, start):
    """``render`` through :func:`rasterizer.batch.render_many`: on a Dask cluster
    (``--scheduler``/``--workers``), or in this process with a manifest (``--resume``,
    ``--manifest``)."""
    from rasterizer import batch
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers: must be at least 1, got {args.workers}")
    if args.threads_per_worker is not None and args.workers is None:
        parser.error("--threads-per-worker: only with --workers")
    if args.threads_per_worker is not None and args.threads_per_worker < 1:
        parser.error(f"--threads-per-worker: must be at least 1, got {args.threads_per_worker}")
    if args.chunk is not None and args.chunk < 1:
        parser.error(f"--chunk: must be at least 1, got {args.chunk}")
    client = cluster = None
    threads = None
    failures, count = [], [0]

    def on_error(path, exc):
        _failure_or_interrupt(exc)
        text = str(exc)
        print(f"rasterizer: error: {text if text.startswith(str(path)) else f'{path}: {text}'}",
              file=sys.stderr)
        failures.append(path)

    from tqdm import tqdm
    try:
        if args.scheduler or args.workers is not None:
            # Dask's INFO lines (workers starting, closing) are not the CLI's output.
            logging.getLogger("distributed").setLevel(logging.WARNING)
            try:
                import distributed
            except ImportError:
                print(f"rasterizer: error: {batch.missing_extra_message()}", file=sys.stderr)
                return 2
            if args.workers is not None:
                try:
                    cluster, threads = batch.local_cluster(args.workers, args.threads_per_worker)
                except ValueError as exc:
                    parser.error(str(exc))
                client = distributed.Client(cluster)
            else:
                client = distributed.Client(args.scheduler, timeout="20s")
        with tqdm(unit="frame", file=sys.stderr,
                  disable=args.quiet or not sys.stderr.isatty()) as bar:
            def progress(n):
                count[0] += n
                bar.update(n)
            try:
                batch.render_many(args.scenes, client, _overrides(args), args.output,
                                  args.out_dir, args.allow_outside_paths,
                                  args.chunk or batch.DEFAULT_CHUNK, args.resume,
                                  args.manifest, args.reference, progress, on_error, threads,
                                  own_cluster=cluster is not None)
            except ValueError as exc:       # outputs that two scenes would both write
                _failure_or_interrupt(exc)
                print(f"rasterizer: error: {exc}", file=sys.stderr)
                return 2
    finally:                            # (interrupted: ``_terminate`` silenced Dask's logs)
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    if not args.quiet:
        print(f"{len(args.scenes)} scenes, {count[0]} frames, "
              f"{time.perf_counter() - start:.2f} s, {len(failures)} failed")
    return 1 if failures else 0


def _cmd_info(args):
    from rasterizer import scenefile
    try:
        sf = scenefile.load(args.scene, args.set, preview=True)
    except (ValueError, TypeError, OSError) as exc:
        _failure_or_interrupt(exc)
        print(f"rasterizer: error: {exc}", file=sys.stderr)
        return 1
    s = sf.scene
    cam = s.camera
    print(f"{args.scene}: {len(s.objects)} objects, {sum(sf.triangle_counts)} triangles, "
          f"{len(s.lights)} lights, {sf.frame_count} frame(s)")
    print(f"  render: {sf.width}x{sf.height} -> {sf.output} ({', '.join(sf.outputs)})")
    lens = (f"orthographic, height {cam.height:g}" if cam.is_orthographic
            else f"fov_y {cam.fov_y_deg:g} deg" if cam.intrinsics is None
            else "fx {:g} fy {:g} cx {:g} cy {:g}".format(*cam.intrinsics))
    framed = (" (framed to fit lower-resolution previews of the primitives)"
              if sf.reduced and sf.data["camera"]["frame"] == "all" else "")
    print(f"  camera: eye {_fmt(cam.eye)} looking along {_fmt(-cam.pose[:3, 2])}, {lens}, "
          f"near {cam.near:g}, far {cam.far:g}{framed}")
    for i, light in enumerate(s.lights):
        print(f"  light {i}: {light!r}")
    print(f"  ambient: {_fmt(s.ambient)}")
    for i, (obj, raw, count) in enumerate(zip(s.objects, sf.data["objects"],
                                              sf.triangle_counts)):
        label = obj.name or raw["mesh"]
        vertices = "" if raw["mesh"] in scenefile.PRIMITIVES else \
            f"{len(obj.mesh.vertices)} vertices, "
        print(f"  object {i}: {label}: {count} triangles, {vertices}"
              f"{obj.shading}/{obj.illumination}"
              f"{', textured' if obj.material.texture is not None else ''}"
              f"{', two-sided' if obj.two_sided else ''}"
              f"{', cull back' if obj.cull == 'back' else ''}")
    return 0


def _fmt(v):
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


def _cmd_validate(args):
    from rasterizer import scenefile
    failures = 0
    for path in args.scenes:
        try:
            sf = scenefile.load(path, preview=True)
            print(f"ok: {path} ({len(sf.scene.objects)} objects, "
                  f"{sum(sf.triangle_counts)} triangles, {sf.frame_count} frame(s))")
        except (ValueError, TypeError, OSError) as exc:
            _failure_or_interrupt(exc)
            print(f"rasterizer: error: {exc}", file=sys.stderr)
            failures += 1
    return 1 if failures else 0


def _cmd_warmup(args):
    import numba

    from rasterizer.warmup import warmup
    from rasterizer.compile_ahead import may_help
    start = time.perf_counter()
    processes = 2 if may_help() else 1
    seconds = warmup(progress=not args.quiet and sys.stderr.isatty(), processes=processes)
    if not args.quiet:
        for name, s in seconds.items():
            print(f"  {name}: {s:.1f} s")
        print(f"compiled {len(seconds)} variants in {time.perf_counter() - start:.1f} s "
              f"({processes} process{'es' if processes > 1 else ''}; cache: "
              f"{numba.config.CACHE_DIR or 'beside the package sources'})")
    return 0


def _terminate(signum, frame):
    """SIGINT/SIGTERM: unwind once through the atomic writers (they delete their temporary
    files); any further signal is ignored, so a burst of them still ends in exit 130."""
    # A Python no-op, not SIG_IGN: CPython raises "Signal 15 ignored due to race
    # condition" for a signal already pending when its handler becomes SIG_IGN.
    signal.signal(signal.SIGINT, _ignore)
    signal.signal(signal.SIGTERM, _ignore)
    _INTERRUPTED.set()
    # Now, not when the interrupt reaches ``_cmd_render``'s clean-up: Dask's client
    # schedules a cancel on its event-loop thread as the interrupt passes its ``sync``
    # wait, and that cancel (distributed 2026.11) can fail with a NameError that tornado
    # logs with a traceback before the clean-up runs.
    _silence_teardown_logs()
    # inside a writer's step that must not be cut, the writer raises when it is done
    # (not imported yet: no such step; a handler must not import)
    writers = sys.modules.get("rasterizer.writers")
    if writers is None or not writers.defer_interrupt():
        raise KeyboardInterrupt


#: Set by the first SIGINT/SIGTERM. The KeyboardInterrupt it raises can be replaced on
#: its way out by an error of the code it interrupted (zipfile closing an archive with a
#: half-written member raises ValueError): such an error is then the interrupt, not a
#: failed scene (exit 130, not 1).
_INTERRUPTED = threading.Event()


def _failure_or_interrupt(exc):
    """Re-raise as KeyboardInterrupt when ``exc`` happened because of a signal."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt from exc


def _ignore(signum, frame):
    pass


def _silence_teardown_logs():
    """Interrupted: what Dask, tornado and asyncio log while the batch is torn down
    mid-task is noise, not the CLI's output."""
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    _INTERRUPTED.clear()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
        signal.signal(signal.SIGINT, _terminate)
    try:
        if args.command == "render":
            code = _cmd_render(args, parser)
        elif args.command == "info":
            code = _cmd_info(args)
        elif args.command == "warmup":
            code = _cmd_warmup(args)
        else:
            code = _cmd_validate(args)
        if _INTERRUPTED.is_set():       # a signal after the last write: still an interrupt
            raise KeyboardInterrupt
        return code
    except KeyboardInterrupt:
        print("rasterizer: interrupted", file=sys.stderr)
        return 130


def console_main():
    """The ``rasterizer`` command. It leaves without interpreter shutdown once everything
    is written: after an interrupt, because shutdown restores the default signal handlers
    and one more signal of a burst would then end the process by that signal instead of
    exit 130; otherwise because shutdown's garbage collections and teardown of Numba's
    loaded kernels cost ~0.15 s of a ~0.8 s warm ``render --default``. The exit handlers
    (``atexit``: logging, Dask clients, multiprocessing children, temporary folders) still
    run, and a process with another thread still working shuts down normally."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if code == 130:
        os._exit(130)
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)   # CPython's
    if run_exit_handlers is None or threading.active_count() > 1:
        sys.exit(code)
    run_exit_handlers()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    console_main()
