"""Batches of scene files: in this process, or on a Dask cluster; resumable, with a manifest.

    records = render_many(["a.toml", "turntable.toml"], client=None)    # in this process
    records = render_many(paths, client=distributed.Client("tcp://host:8786"))

The client (this process) reads and validates every scene file first, packs each scene once
and ships it to the workers once (``Client.scatter(..., broadcast=True)``). Tasks are
(scene, chunk of frames): a still is one task, an animation ``chunk`` frames per task.
Workers render and return encoded files (PNG/NPY/NPZ bytes, exactly what a local run
writes); the client writes each one atomically where a local run would, and appends one
JSON line per file to the manifest: ``{"scene", "frame", "path", "sha256", "seconds",
"worker"}``. Workers need no shared filesystem and no mesh files.

``resume=True`` skips frames whose files exist with the sha256 the manifest recorded. A
task that fails (a bad scene, out of memory on a worker) fails its scene, named like a local
failure; the other scenes finish. A worker that dies mid-task has its tasks rerun elsewhere
by the scheduler (tasks are pure). Outputs are byte-identical to an in-process run.

On a worker, ``rasterizer._dask_worker.WorkerSetup`` (a Dask worker plugin) sets Numba's
thread count and compiles or loads, once per worker process, the kernel variants the
batch's scenes need (by rendering a one-triangle stand-in of each at 8x8).
"""

import copy
import hashlib
import json
import os
import socket
import time

__all__ = ["render_many", "numbered_path", "planned_paths", "collisions", "DEFAULT_CHUNK",
           "missing_extra_message"]

#: Frames per task of an animation: large enough that scheduling and transfer (a few ms per
#: task) vanish next to the rendering, small enough to spread a turntable over workers.
DEFAULT_CHUNK = 12


def missing_extra_message():
    return ("--scheduler and --workers need dask.distributed: pip install "
            "\"rasterizer[distributed]\"")


def numbered_path(path, k):
    """``out/name.png`` -> ``out/name_0007.png`` for frame 7 of an animation."""
    stem, ext = os.path.splitext(path)
    return f"{stem}_{k:04d}{ext}"


def _animated_gif(sf, output):
    """Whether SceneFile ``sf`` is an animation written as one GIF file."""
    return sf.animation is not None and output.lower().endswith(".gif")


def _frame_files(sf, output, k):
    """The files frame k of SceneFile ``sf`` writes (a .gif: the animation's one file)."""
    from rasterizer.writers import frame_paths
    if sf.animation is None or _animated_gif(sf, output):
        return frame_paths(output, sf.outputs)
    return frame_paths(numbered_path(output, k), sf.outputs)


def planned_paths(sf, output):
    """Every file rendering SceneFile ``sf`` to ``output`` writes."""
    if sf.animation is None or _animated_gif(sf, output):
        return _frame_files(sf, output, 0)
    return [p for k in range(sf.frame_count) for p in _frame_files(sf, output, k)]


def collisions(jobs):
    """Error lines for outputs that two scene files of ``jobs`` ((path, sf, output)) would
    both write (never overwrite one scene's output with another's silently)."""
    owner, errors = {}, []
    for path, sf, output in jobs:
        for target in planned_paths(sf, output):
            key = os.path.realpath(target)
            first = owner.setdefault(key, path)
            if first != path:
                errors.append(f"{path} and {first} would both write {target}; give them "
                              "different render.output values (or render them separately)")
                break
    return errors


# ----------------------------------------------------------------------------- the task

def _worker_name():
    """The Dask worker's address (and its thread count applied to Numba), or "local"."""
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"
    plugin = worker.plugins.get("rasterizer-setup")
    if getattr(plugin, "threads", None):
        import numba
        numba.set_num_threads(plugin.threads)
    return worker.address


def _own_packed(packed):
    """A copy of a shared PackedScene whose per-object arrays (what refresh_packed
    rewrites) are this task's own: tasks on one worker share the scattered original."""
    mine = copy.copy(packed)
    for key in ("models", "normal_matrices", "materials", "modes"):
        setattr(mine, key, getattr(packed, key).copy())
    return mine


def render_task(sf, packed, output, frames, use_reference=False):
    """Render frames ``frames`` of SceneFile ``sf``; returns one (frame, files, seconds,
    worker) per frame, ``files`` a list of (path, bytes) as :func:`encode_frame` gives
    (for a .gif, the colour frame as PNG bytes, assembled by the client)."""
    from rasterizer import reference
    from rasterizer.pack import pack_scene, refresh_packed
    from rasterizer.pipeline import Workspace, render_packed
    from rasterizer.writers import encode_frame
    worker = _worker_name()
    wanted, samples, out = sf.render_outputs, sf.samples, []
    packed, ws = _own_packed(packed), Workspace()
    for k in frames:
        start = time.perf_counter()
        scene = sf.scene if sf.animation is None else sf.scene_at(k)
        if use_reference:
            frame = reference.render(scene, sf.width, sf.height, outputs=wanted,
                                     samples=samples, output_encoding=sf.output_encoding)
        else:               # the shipped packing (a still's is its scene's as it is)
            if sf.animation is not None and not refresh_packed(packed, scene):
                packed = pack_scene(scene)
            frame = render_packed(packed, scene.camera, sf.width, sf.height, wanted,
                                  workspace=ws, samples=samples,
                                  output_encoding=sf.output_encoding)
        if _animated_gif(sf, output):
            files = encode_frame(frame, numbered_path(output, k) + ".png")
        else:
            path = output if sf.animation is None else numbered_path(output, k)
            files = encode_frame(frame, path, sf.outputs, sf.alpha)
        out.append((k, files, time.perf_counter() - start, worker))
    return out


# ----------------------------------------------------------------------------- workers

def _stand_in(scene):
    """A one-triangle copy of ``scene`` with the same shading paths (modes, colours,
    texture, lights with shadows): rendering it compiles the variants the scene needs."""
    import numpy as np

    from rasterizer.scene import Mesh, Object, Scene
    from shading.materials import Material
    from shading.textures import Texture
    objects = []
    for obj in scene.objects:
        m = obj.mesh
        mesh = Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [[0, 1, 2]],
                    uv=None if m.uv is None else [(0, 0), (1, 0), (0, 1)],
                    vertex_colors=None if m.vertex_colors is None else np.ones((3, 3)),
                    face_colors=None if m.face_colors is None else np.ones((1, 3)))
        mat = obj.material
        texture = None if mat.texture is None else Texture(np.ones((2, 2, 3)))
        objects.append(Object(mesh, Material(mat.diffuse, mat.specular, mat.shininess,
                                             mat.ambient, texture), None, obj.shading,
                              obj.illumination, obj.two_sided, obj.cull))
    lights = []
    for light in scene.lights:
        light = copy.copy(light)
        if light.shadows:
            light.shadow_resolution = 16
        lights.append(light)
    return Scene(scene.camera, lights, scene.ambient, objects, scene.background)


def local_cluster(workers, threads_per_worker=None):
    """A ``distributed.LocalCluster`` of ``workers`` processes (spawned, not forked: the
    OpenMP runtime is not fork-safe) with one task at a time each and
    ``threads_per_worker`` Numba threads (default: cores / workers; never more threads
    than cores in all)."""
    from distributed import LocalCluster
    cores = os.cpu_count() or 1
    if threads_per_worker is None:
        threads_per_worker = max(1, cores // workers)
    if workers * threads_per_worker > cores:
        raise ValueError(f"--workers {workers} x --threads-per-worker {threads_per_worker} "
                         f"is more threads than this machine's {cores} cores")
    env = {"NUMBA_NUM_THREADS": str(threads_per_worker), "OMP_WAIT_POLICY": "PASSIVE"}
    if os.environ.get("NUMBA_CACHE_DIR"):
        env["NUMBA_CACHE_DIR"] = os.environ["NUMBA_CACHE_DIR"]
    import dask
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=":0", env=env), threads_per_worker


# ----------------------------------------------------------------------------- the client

def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(path):
    """{output path: record} of a manifest (the last record of a path wins)."""
    records = {}
    try:
        with open(path) as fh:
            for line in fh:
                line = line.strip()
                if line:
                    try:
                        rec = json.loads(line)
                        records[rec["path"]] = rec
                    except (ValueError, KeyError, TypeError):
                        continue            # a line cut by a crash: ignored
    except FileNotFoundError:
        pass
    return records


class _Manifest:
    """Appends one JSON line per output; each line goes out in one write() on an
    O_APPEND descriptor, so lines never interleave or tear."""

    def __init__(self, path):
        self.path = path
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)

    def add(self, record):
        os.write(self.fd, (json.dumps(record, sort_keys=True) + "\n").encode())

    def close(self):
        os.close(self.fd)


def _done(sf, output, k, previous):
    """Whether frame k's files all exist with the sha256 the manifest recorded."""
    files = _frame_files(sf, output, k)
    for path in files:
        rec = previous.get(os.path.abspath(path))
        if rec is None or not os.path.isfile(path) or _sha256(path) != rec["sha256"]:
            return False
    return True


def default_manifest(jobs):
    """``rasterizer-manifest.jsonl`` in the folder of the first job's output."""
    first = jobs[0][2] if jobs else "."
    return os.path.join(os.path.dirname(os.path.abspath(first)), "rasterizer-manifest.jsonl")


def render_many(scene_paths, client=None, overrides=(), output=None, out_dir=None,
                allow_outside_paths=False, chunk=DEFAULT_CHUNK, resume=False, manifest=None,
                use_reference=False, progress=None, on_error=None, numba_threads=None,
                own_cluster=False):
    """Render scene files, on ``client`` (a ``distributed.Client``) or in this process
    (None). Returns the manifest records written, in the order their files landed.

    Parameters
    ----------
    scene_paths : list of str
    overrides : list of "key.path=value" applied to every scene file
    output, out_dir : as the CLI's ``-o`` (one scene only) and ``--out-dir``
    chunk : int
        Frames per task of an animation.
    resume : bool
        Skip frames whose files exist and match the manifest.
    manifest : str, optional
        JSON-lines manifest (default ``rasterizer-manifest.jsonl`` beside the outputs).
    progress : callable(n), optional
        Called with the number of frames just completed.
    on_error : callable(scene_path, exception), optional
        Called for a scene that fails (loading, rendering or writing); default: raise.
    numba_threads : int, optional
        Numba threads per worker (default: the worker host's cores / its workers).
    own_cluster : bool
        ``client``'s cluster was made for this batch (the CLI's ``--workers``): its
        workers do not log a lost scheduler connection (the teardown after Ctrl-C).

    Raises
    ------
    SceneFileError, ValueError, OSError
        The first failure when ``on_error`` is None.
    """
    from rasterizer import scenefile
    from rasterizer.pack import pack_scene
    from rasterizer.writers import atomic_write, write_gif
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk: must be a positive integer, got {chunk!r}")
    if output is not None and len(scene_paths) != 1:
        raise ValueError("output: needs exactly one scene; use out_dir for several")

    def fail(path, exc):
        if on_error is None:
            raise exc
        on_error(path, exc)

    jobs = []
    outside = allow_outside_paths or bool(output or out_dir)
    for path in scene_paths:
        try:
            sf = scenefile.load(path, overrides, allow_outside_paths=outside)
        except (ValueError, TypeError, OSError) as exc:
            fail(path, exc)
            continue
        target = output or sf.output
        if out_dir:
            target = os.path.join(out_dir, os.path.basename(target))
        if _animated_gif(sf, target) and set(sf.outputs) - {"color"}:
            fail(path, ValueError(f"render.outputs: a .gif holds colour only, got {sf.outputs}"))
            continue
        jobs.append((path, sf, target))
    clashes = collisions(jobs)
    if clashes:
        raise ValueError("; ".join(clashes))
    manifest = manifest or default_manifest(jobs)
    previous = read_manifest(manifest) if resume else {}       # keyed by absolute path
    log = _Manifest(manifest)
    records, futures, gifs = [], [], {}
    try:
        # Tasks: (job index, frames); frames already done are skipped.
        tasks = []
        for j, (path, sf, target) in enumerate(jobs):
            todo = list(range(sf.frame_count))
            if resume:
                if _animated_gif(sf, target):
                    todo = [] if _done(sf, target, 0, previous) else todo
                else:
                    todo = [k for k in todo if not _done(sf, target, k, previous)]
            step = chunk if sf.animation is not None else 1
            tasks += [(j, todo[i:i + step]) for i in range(0, len(todo), step)]
        packed = {}
        for j in sorted({j for j, _ in tasks}):
            try:
                packed[j] = pack_scene(jobs[j][1].scene)
            except (ValueError, TypeError) as exc:
                fail(jobs[j][0], exc)
        tasks = [t for t in tasks if t[0] in packed]
        failed = set()

        def land(j, results):
            path, sf, target = jobs[j]
            for k, files, seconds, worker in results:
                if _animated_gif(sf, target):       # assembled once every frame is here
                    gifs.setdefault(j, {})[k] = files[0][1]
                    if len(gifs[j]) == sf.frame_count:
                        import imageio.v3 as iio
                        frames = gifs.pop(j)
                        write_gif((iio.imread(frames[i]) for i in sorted(frames)), target,
                                  sf.animation["fps"])
                        record(path, 0, target, _sha256(target), seconds, worker)
                        if progress:
                            progress(len(frames))
                    continue
                for file_path, data in files:
                    atomic_write(file_path, data)
                    record(path, k, file_path, hashlib.sha256(data).hexdigest(), seconds,
                           worker)
                if progress:
                    progress(1)

        def record(path, k, file_path, sha256, seconds, worker):
            rec = {"scene": os.path.abspath(path), "frame": k,
                   "path": os.path.abspath(file_path), "sha256": sha256,
                   "seconds": round(seconds, 6), "worker": worker}
            log.add(rec)
            records.append(rec)

        if client is None:
            for j, frames in tasks:
                if j in failed:
                    continue
                path, sf, target = jobs[j]
                try:
                    land(j, render_task(sf, packed[j], target, frames, use_reference))
                except (ValueError, TypeError, OSError) as exc:
                    failed.add(j)
                    fail(path, exc)
            return records
        from distributed import as_completed

        from rasterizer._dask_worker import WorkerSetup
        stand_ins = [(_stand_in(jobs[j][1].scene), jobs[j][1].render_outputs,
                      jobs[j][1].samples) for j in packed]
        per_host = {}                       # workers per host, to share each host's cores
        for address in client.scheduler_info()["workers"]:
            host = address.rsplit(":", 1)[0]
            per_host[host] = per_host.get(host, 0) + 1
        client.register_plugin(WorkerSetup(stand_ins, numba_threads, per_host, own_cluster),
                               name=WorkerSetup.name)
        shipped = {j: client.scatter([jobs[j][1], packed[j]], broadcast=True) for j in packed}
        owner = {}
        for n, (j, frames) in enumerate(tasks):
            sf_future, packed_future = shipped[j]
            fut = client.submit(render_task, sf_future, packed_future, jobs[j][2], frames,
                                use_reference, key=f"rasterizer-render-{j}-{n}", pure=False)
            owner[fut.key] = j
            futures.append(fut)
        for fut in as_completed(futures):
            j = owner[fut.key]
            if j in failed:
                continue
            if fut.status != "finished":
                exc = fut.exception()
                failed.add(j)
                client.cancel([f for f in futures if owner[f.key] == j and not f.done()])
                fail(jobs[j][0], exc if isinstance(exc, (ValueError, TypeError, OSError))
                     else RuntimeError(f"{type(exc).__name__}: {exc}"))
                continue
            try:
                land(j, fut.result())
            except (ValueError, TypeError, OSError) as exc:
                failed.add(j)
                fail(jobs[j][0], exc)
        return records
    except BaseException:
        if futures and client is not None:
            client.cancel(futures)
        raise
    finally:
        log.close()
