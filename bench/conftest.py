"""Benchmark fixtures, and a closing table of ratios measured in the same run.

Run: ``pytest bench/ --benchmark-only`` (add ``--benchmark-save=NAME`` to keep the JSON).
Every benchmark registers its median under (group, peer); the summary divides peers of the
same group: ours/llvmpipe below 1 means we are faster.
"""

import os
import statistics
import time

import pytest

_RESULTS = {}   # group -> {peer: median seconds}
_NOTES = []     # free-form lines for the summary (compile time, memory)


@pytest.fixture
def note():
    """note(line): add a line to the closing summary."""
    return _NOTES.append


def pytest_addoption(parser):
    parser.addoption("--bench-large", action="store_true", default=False,
                     help="also run the largest cases (5.2M triangles)")


@pytest.fixture
def timed(benchmark):
    """timed(group, peer, fn, rounds) runs fn steady-state and records its median."""

    def run(group, peer, fn, rounds=7, warm=True):
        if warm:
            fn()                               # steady state: compiled, caches hot
        benchmark.group = group
        benchmark.extra_info["peer"] = peer
        result = benchmark.pedantic(fn, rounds=rounds, iterations=1, warmup_rounds=0)
        _RESULTS.setdefault(group, {})[peer] = benchmark.stats.stats.median
        return result

    return run


@pytest.fixture
def interleaved(benchmark):
    """interleaved(group, {peer: fn}, rounds, block): every peer once (or ``block`` times)
    per round, in turn, so all see the same machine load (peers timed one after the other
    drift apart by 1.5x on this shared host); records each peer's median."""

    def run(group, fns, rounds=15, block=1):
        # block > 1: each peer renders ``block`` frames in turn and the first of them is
        # not timed (a peer's idle threads spin for a while after its frames, OpenMP's
        # workers for milliseconds: they would slow the next peer's first frame)
        for fn in fns.values():
            fn()                                # steady state
        times = {peer: [] for peer in fns}

        def one_round():
            for peer, fn in fns.items():
                for k in range(block):
                    start = time.perf_counter()
                    fn()
                    if k or block == 1:
                        times[peer].append(time.perf_counter() - start)

        benchmark.group = group
        benchmark.pedantic(one_round, rounds=rounds, iterations=1, warmup_rounds=0)
        for peer, seconds in times.items():
            _RESULTS.setdefault(group, {})[peer] = statistics.median(seconds)

    return run


@pytest.fixture(scope="session")
def llvmpipe():
    """The llvmpipe peer class, or a skip when moderngl/EGL is unavailable."""
    os.environ.setdefault("LP_NUM_THREADS", "2")
    from bench.llvmpipe import LlvmpipeRenderer, available
    ok, why = available()
    if not ok:
        pytest.skip(f"llvmpipe peer unavailable: {why}")
    return LlvmpipeRenderer


def _ms(seconds):
    return "-" if seconds is None else f"{seconds * 1e3:.1f}"


def _ratio(a, b):
    return "-" if a is None or b is None else f"{a / b:.2f}"


def _against(group, peers, base, others):
    """"group: base X ms, other Y ms (Y/X x), ..." for an interleaved group."""
    g = peers.get
    return f"{group}: {base} {_ms(g(base))} ms, " + ", ".join(
        f"{peer} {_ms(g(peer))} ms ({_ratio(g(peer), g(base))}x)" for peer in others)


def pytest_terminal_summary(terminalreporter):
    """One row per scene: colour only and all outputs side by side, ratios of medians
    measured in the same run; for the extra outputs' interleaved runs, "budget" is
    colour-only + 1.5 x numpy-fill (the extra buffers may cost no more than their memory
    traffic)."""
    rows, msaa, extra = [], [], []
    for group, peers in sorted(_RESULTS.items()):
        if group.startswith("shadows "):
            g = peers.get
            _NOTES.append(f"{group}: frame {_ms(g('frame'))} ms; directional 2048 map "
                          f"{_ms(g('directional 2048'))} ms "
                          f"({_ratio(g('directional 2048'), g('frame'))} of the frame); "
                          f"point light 6x1024 {_ms(g('point 6x1024'))} ms "
                          f"({_ratio(g('point 6x1024'), g('frame'))})")
            continue
        if group.startswith("textures "):
            _NOTES.append(_against(group, peers, "bilinear", ("trilinear", "anisotropic")))
            continue
        if group.startswith("shadow map "):
            _NOTES.append(_against(group, peers, "opaque", ("alpha mask",)))
            continue
        if group.startswith("colour sources "):
            _NOTES.append(_against(group, peers, "plain", ("textured", "vertex colours")))
            continue
        if group.startswith("mipmaps "):
            _NOTES.append(f"{group} construction (once per texture): "
                          f"{_ms(peers.get('ours'))} ms")
            continue
        if group.startswith("extra outputs "):
            c, a, fill = peers.get("colour"), peers.get("all"), peers.get("numpy-fill")
            budget = c + 1.5 * fill
            extra.append(f"| {group[14:]} | {_ms(c)} | {_ms(a)} | {_ms(fill)} | "
                         f"{_ms(budget)} {'yes' if a <= budget else 'no'} | {_ratio(a, c)} |")
            continue
        if group.startswith("msaa "):
            g = peers.get
            msaa.append(f"| {group[5:]} | {_ms(g('ours 1x'))} | {_ms(g('ours 4x'))} | "
                        f"{_ratio(g('ours 4x'), g('ours 1x'))} | {_ms(g('ours 16x'))} | "
                        f"{_ratio(g('ours 16x'), g('ours 1x'))} | "
                        f"{_ratio(g('llvmpipe 4x'), g('llvmpipe 1x'))} | "
                        f"{_ms(g('ours colour 4x'))} | {_ms(g('llvmpipe 4x'))} | "
                        f"{_ratio(g('ours colour 4x'), g('llvmpipe 4x'))} |")
            continue
        if group.endswith(" all") or peers.get("ours") is None:
            continue
        ours, gl, ref = peers.get("ours"), peers.get("llvmpipe"), peers.get("reference")
        every = _RESULTS.get(group + " all", {})
        ours_all, gl_all = every.get("ours"), every.get("llvmpipe")
        rows.append(f"| {group} | {_ms(ours)} | {_ms(gl)} | {_ratio(ours, gl)} | "
                    f"{_ms(ours_all)} | {_ms(gl_all)} | {_ratio(ours_all, gl_all)} | "
                    + (f"{ref / ours:.0f}" if ref else "-") + " |")
    tr = terminalreporter
    if _NOTES:
        tr.write_sep("=", "one-off measurements")
        for line in _NOTES:
            tr.write_line(line)
    if rows:
        tr.write_sep("=", "ratios (medians, same run)")
        tr.write_line("| scene | ours ms | llvmpipe ms | ours/llvmpipe | ours all ms | "
                      "llvmpipe all ms | all: ours/llvmpipe | reference/ours |")
        tr.write_line("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for row in rows:
            tr.write_line(row)
    if extra:
        tr.write_sep("=", "extra outputs, interleaved (medians)")
        met = sum(r.count(" yes |") for r in extra)
        tr.write_line("| scene | colour ms | all ms | numpy-fill ms | budget ms, met | "
                      f"all/colour |   ({met} of {len(extra)} within budget)")
        tr.write_line("| --- | --- | --- | --- | --- | --- |")
        for row in extra:
            tr.write_line(row)
    if msaa:
        tr.write_sep("=", "multisampling (medians, same run)")
        tr.write_line("| scene | ours 1x all ms | 4x ms | 4x/1x | 16x ms | 16x/1x | "
                      "llvmpipe 4x/1x | ours colour 4x ms | llvmpipe 4x ms | "
                      "colour 4x: ours/llvmpipe |")
        tr.write_line("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for row in msaa:
            tr.write_line(row)
