"""Where cold compile time goes: every kernel Numba compiles for one render, nested as
Numba compiles them (callees indented under their callers), seconds inclusive.

    NUMBA_CACHE_DIR=$(mktemp -d) python -m bench.compile_times

Uses Numba's ``numba:compile`` events; run with an empty cache, or nothing compiles.
(``NUMBA_CHROME_TRACE=trace.json`` gives the per-pass detail.)
"""

import time

from numba.core import event


class _Listener(event.Listener):
    def __init__(self):
        self.stack, self.rows = [], []

    def on_start(self, ev):
        self.stack.append((ev.data["dispatcher"].py_func.__qualname__, time.perf_counter()))

    def on_end(self, ev):
        name, start = self.stack.pop()
        self.rows.append((len(self.stack), name, time.perf_counter() - start))


def main():
    import rasterizer
    listener = _Listener()
    event.register("numba:compile", listener)
    start = time.perf_counter()
    rasterizer.render(rasterizer.default_scene(), 160, 120)
    total = time.perf_counter() - start
    for depth, name, seconds in listener.rows:
        if not name.startswith("ol_"):          # numba's own overloads (min, max, empty)
            print(f"{'  ' * depth}{name:32s} {seconds:6.2f}")
    print(f"first render of the default scene: {total:.2f} s")


if __name__ == "__main__":
    main()
