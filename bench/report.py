"""Run a chosen subset of the benchmarks and write a report people would rather look at:
a Markdown table of ratios and PNG plots (matplotlib: ``pip install ".[bench]"``).

    python -m bench.report                       # every family, default sizes
    python -m bench.report --only triangles,pixels --rounds 5 --out docs/bench
    python -m bench.report --large               # adds 5.2M triangles

Peers are timed interleaved (ours, llvmpipe, ours, ...) so that machine noise hits both
alike; each number is a median over ``--rounds`` steady-state frames. llvmpipe is skipped
(with a note) when moderngl/EGL is unavailable.
"""

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

from bench.scenarios import FAMILIES, scenarios
from bench.stages import STAGES, stage_times
from rasterizer.pipeline import Workspace, pack_scene, render_packed


def _median_time(fn, rounds):
    samples = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples)


def run(families, rounds, large, with_llvmpipe=True):
    """[(scenario, ours seconds, llvmpipe seconds or None, stages dict)]"""
    gl_class = None
    if with_llvmpipe:
        os.environ.setdefault("LP_NUM_THREADS", "2")
        from bench.llvmpipe import LlvmpipeRenderer, available
        ok, why = available()
        gl_class = LlvmpipeRenderer if ok else None
        if not ok:
            print(f"note: llvmpipe skipped: {why}")
    rows = []
    for case in scenarios(families, large):
        packed, ws = pack_scene(case.scene), Workspace()

        def ours():
            render_packed(packed, case.scene.camera, case.width, case.height, ("color",),
                          workspace=ws)
        ours()
        gl = gl_class(case.scene, case.width, case.height) if gl_class and case.gl_ok else None
        if gl is not None:
            gl.render()
        t_ours, t_gl = [], []
        for _ in range(rounds):                 # interleaved
            t_ours.append(_median_time(ours, 1))
            if gl is not None:
                t_gl.append(_median_time(gl.render, 1))
        if gl is not None:
            gl.release()
        stages = stage_times(case.scene, case.width, case.height, rounds=3)
        rows.append((case, statistics.median(t_ours),
                     statistics.median(t_gl) if t_gl else None, stages))
        print(f"{case.group}: ours {rows[-1][1] * 1e3:.1f} ms"
              + (f", llvmpipe {rows[-1][2] * 1e3:.1f} ms" if t_gl else ""), flush=True)
    return rows


def markdown(rows, command):
    lines = [f"Measured with `{command}` on {platform.machine()} "
             f"({os.cpu_count()} cores), medians, steady state.", "",
             "| scene | ours ms | llvmpipe ms | ours/llvmpipe | "
             + " | ".join(f"{s} ms" for s in STAGES) + " |",
             "| --- | --- | --- | --- | " + " | ".join("---" for _ in STAGES) + " |"]
    for case, ours, gl, stages in rows:
        lines.append(f"| {case.group} | {ours * 1e3:.1f} | "
                     + (f"{gl * 1e3:.1f} | {ours / gl:.2f}" if gl else "- | -") + " | "
                     + " | ".join(f"{stages[s] * 1e3:.1f}" for s in STAGES) + " |")
    return "\n".join(lines) + "\n"


def plots(rows, out):
    """time vs triangles, time vs pixels (log-log), per-stage stacked bars."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print('note: no plots: matplotlib is not installed (pip install ".[bench]")')
        return []
    written = []
    for family, xlabel, name in (("triangles", "triangles", "time_vs_triangles.png"),
                                 ("pixels", "pixels", "time_vs_pixels.png")):
        data = [r for r in rows if r[0].family == family]
        if not data:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.6), dpi=100)
        xs = [r[0].axis for r in data]
        ax.loglog(xs, [r[1] * 1e3 for r in data], "o-", label="ours")
        if all(r[2] for r in data):
            ax.loglog(xs, [r[2] * 1e3 for r in data], "s--", label="llvmpipe")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("ms per frame")
        ax.set_title(data[0][0].group.split(" ")[0] + f": time vs {xlabel}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / name)
        plt.close(fig)
        written.append(out / name)
    data = [r for r in rows if r[0].family in ("meshes", "shading", "lights")]
    if data:
        fig, ax = plt.subplots(figsize=(7, 0.3 * len(data) + 1.2), dpi=100)
        left = [0.0] * len(data)
        for stage in STAGES:
            vals = [r[3][stage] * 1e3 for r in data]
            ax.barh([r[0].group for r in data], vals, left=left, label=stage)
            left = [a + b for a, b in zip(left, vals)]
        ax.set_xlabel("ms per frame (ours, by stage)")
        ax.invert_yaxis()
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "stages.png")
        plt.close(fig)
        written.append(out / "stages.png")
    return written


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m bench.report", description=__doc__.split("\n")[0])
    parser.add_argument("--only", default=",".join(FAMILIES),
                        help=f"comma-separated families: {', '.join(FAMILIES)}")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--large", action="store_true", help="include the 5.2M-triangle case")
    parser.add_argument("--no-llvmpipe", action="store_true")
    parser.add_argument("--out", default="bench/results", help="folder for report.md and plots")
    args = parser.parse_args(argv)
    families = [f.strip() for f in args.only.split(",") if f.strip()]
    unknown = set(families) - set(FAMILIES)
    if unknown:
        parser.error(f"--only: unknown families {sorted(unknown)}; choose from {FAMILIES}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = run(families, args.rounds, args.large, not args.no_llvmpipe)
    command = "python -m bench.report " + " ".join(argv if argv is not None else os.sys.argv[1:])
    text = markdown(rows, command.strip())
    images = plots(rows, out)
    text += "".join(f"\n![{p.stem}]({p.name})\n" for p in images)
    (out / "report.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
