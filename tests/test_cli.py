"""The command line: batch semantics, exit codes, progress, outputs, interruption."""

import fcntl
import os
import pty
import signal
import struct
import subprocess
import sys
import termios
import time

import imageio.v3 as iio
import numpy as np
import pytest

import rasterizer as rz
from rasterizer import scenefile
from rasterizer.cli import main

GOOD = """
version = 1
[render]
width = 48
height = 32
[camera]
eye = [0, 1, 4]
[[lights]]
type = "point"
position = [3, 4, 5]
[[objects]]
mesh = "torus"
"""


def cli(*args, cwd=None, **kw):
    return subprocess.run([sys.executable, "-m", "rasterizer", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, **kw)


@pytest.fixture
def scenes(tmp_path):
    (tmp_path / "good.toml").write_text(GOOD)
    (tmp_path / "bad.toml").write_text(GOOD.replace('mesh = "torus"', 'mesh = "torsu"'))
    return tmp_path


def test_render_default_writes_the_default_scene(tmp_path, capsys):
    out = tmp_path / "default.png"
    assert main(["render", "--default", "-o", str(out), "--width", "64", "--height", "48"]) == 0
    np.testing.assert_array_equal(iio.imread(out),      # anti-aliased: 4 samples per pixel
                                  rz.render(rz.default_scene(), 64, 48, samples=4).color)
    assert "1 scene, 1 frames" in capsys.readouterr().out
    assert main(["render", "--default", "-o", str(out), "--width", "64", "--height", "48",
                 "--samples", "1"]) == 0
    np.testing.assert_array_equal(iio.imread(out), rz.render(rz.default_scene(), 64, 48).color)


def test_a_failing_scene_does_not_stop_the_others(scenes, capsys):
    code = main(["render", str(scenes / "bad.toml"), str(scenes / "good.toml"),
                 "--out-dir", str(scenes / "out")])
    assert code == 1
    captured = capsys.readouterr()
    assert "bad.toml: objects[0].mesh: file 'torsu' not found" in captured.err
    assert "2 scenes, 1 frames" in captured.out and "1 failed" in captured.out
    sf = scenefile.load(scenes / "good.toml")
    np.testing.assert_array_equal(iio.imread(scenes / "out" / "good.png"),
                                  rz.render(sf.scene, 48, 32).color)


def test_scene_file_outputs_stay_in_the_scene_files_folder(scenes, capsys, monkeypatch):
    (scenes / "sub").mkdir()
    escaping = scenes / "sub" / "esc.toml"
    escaping.write_text(GOOD.replace("height = 32", 'height = 32\noutput = "../esc.png"'))
    monkeypatch.chdir(scenes)
    assert main(["render", str(escaping), "--quiet"]) == 1
    assert "esc.toml: render.output: '../esc.png' is outside the scene file's folder" \
        in capsys.readouterr().err
    assert not (scenes / "esc.png").exists()
    assert main(["render", str(escaping), "--quiet", "--allow-outside-paths"]) == 0
    assert (scenes / "esc.png").exists()
    assert main(["render", str(escaping), "--quiet", "--out-dir", str(scenes / "o")]) == 0
    assert (scenes / "o" / "esc.png").exists()                  # --out-dir: the name only
    plain = scenes / "sub" / "plain.toml"                       # default: beside the file
    plain.write_text(GOOD)
    assert main(["render", str(plain), "--quiet"]) == 0
    assert (scenes / "sub" / "plain.png").exists() and not (scenes / "plain.png").exists()


def test_the_summary_counts_the_frames_written_before_a_failure(scenes, capsys):
    anim = scenes / "anim.toml"
    anim.write_text(GOOD + "[animation]\nframes = 4\norbit_degrees = 90\n")
    (scenes / "o" / "anim_0002.png").mkdir(parents=True)     # frame 2 cannot be written
    assert main(["render", str(anim), "--out-dir", str(scenes / "o")]) == 1
    captured = capsys.readouterr()
    assert "anim_0002.png: names a folder, not a file" in captured.err
    assert "1 scenes, 2 frames," in captured.out and "1 failed" in captured.out
    assert sorted(p.name for p in (scenes / "o").iterdir()) == \
        ["anim_0000.png", "anim_0001.png", "anim_0002.png"]


def test_exit_codes(scenes):
    assert cli("render", scenes / "good.toml", "-o", scenes / "g.png").returncode == 0
    assert cli("render", scenes / "bad.toml", "-o", scenes / "b.png").returncode == 1
    usage = cli("render")
    assert usage.returncode == 2 and "give SCENE files or --default" in usage.stderr
    both = cli("render", scenes / "good.toml", scenes / "bad.toml", "-o", "x.png")
    assert both.returncode == 2 and "-o/--output needs exactly one SCENE" in both.stderr
    assert cli("render", scenes / "good.toml", "--set", "nonsense").returncode == 2
    assert cli("frobnicate").returncode == 2



_WITH_EXIT_HANDLER = """
import atexit, sys, threading, time
from rasterizer.cli import console_main
atexit.register(print, "exit handler ran")
if sys.argv[1] == "thread":     # a thread still working: shutdown waits for it
    threading.Thread(target=lambda: (time.sleep(0.5), print("thread finished"))).start()
sys.argv = ["rasterizer", *sys.argv[2:]]
console_main()
"""


@pytest.mark.parametrize("thread", [False, True])
def test_the_command_runs_exit_handlers_and_keeps_its_output_and_exit_code(scenes, thread):
    # console_main leaves without interpreter shutdown; what shutdown would do for the user
    # (exit handlers, flushed output, waiting for a working thread) still happens
    proc = subprocess.run([sys.executable, "-c", _WITH_EXIT_HANDLER,
                           "thread" if thread else "-", "validate", scenes / "good.toml",
                           scenes / "bad.toml"], capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stdout.splitlines()
    # (the thread's line may come before or after validate's: only the handler's is last)
    ok = [line for line in lines if line.startswith("ok: ")]
    assert len(ok) == 1 and ok[0].endswith("good.toml (1 objects, 2304 triangles, "
                                           "1 frame(s))"), lines
    assert lines[-1] == "exit handler ran", lines
    assert ("thread finished" in lines) == thread
    assert "torsu" in proc.stderr

def test_overrides_and_outputs_from_the_command_line(scenes):
    proc = cli("render", scenes / "good.toml", "-o", scenes / "o.png", "--width", "20",
               "--height", "10", "--set", "objects[0].shading=flat", "--outputs",
               "color,depth,object_id", "--quiet")
    assert proc.returncode == 0 and proc.stdout == "" and proc.stderr == ""
    assert iio.imread(scenes / "o.png").shape == (10, 20, 3)
    assert np.load(scenes / "o_depth.npy").shape == (10, 20)
    assert (scenes / "o_object_id.png").exists() and not (scenes / "o_normal.png").exists()


def test_samples_and_alpha_from_the_scene_file_and_the_command_line(scenes):
    # render.samples in the file, --samples overriding it; --alpha writes RGBA whose alpha
    # is the coverage, and the coverage buffer on request.
    sf = scenefile.load(scenes / "good.toml")
    (scenes / "four.toml").write_text(GOOD.replace("height = 32", "height = 32\nsamples = 4"))
    assert main(["render", str(scenes / "four.toml"), "-o", str(scenes / "a.png"),
                 "--quiet"]) == 0
    four = rz.render(sf.scene, 48, 32, samples=4, outputs=("coverage",))
    np.testing.assert_array_equal(iio.imread(scenes / "a.png"), four.color)
    assert main(["render", str(scenes / "four.toml"), "-o", str(scenes / "b.png"),
                 "--samples", "16", "--alpha", "--outputs", "color,coverage", "--quiet"]) == 0
    sixteen = rz.render(sf.scene, 48, 32, samples=16, outputs=("coverage",))
    rgba = iio.imread(scenes / "b.png")
    assert rgba.shape == (32, 48, 4)
    np.testing.assert_array_equal(rgba, sixteen.rgba())
    np.testing.assert_array_equal(rgba[:, :, 3], np.floor(sixteen.coverage * 255 + 0.5))
    assert 0 < ((rgba[:, :, 3] > 0) & (rgba[:, :, 3] < 255)).sum()
    np.testing.assert_array_equal(np.load(scenes / "b_coverage.npy"), sixteen.coverage)
    proc = cli("render", scenes / "four.toml", "-o", scenes / "c.png", "--samples", "3")
    assert proc.returncode == 1
    assert "four.toml: render.samples: must be one of 1, 2, 4, 8, 16, got 3" in proc.stderr
    proc = cli("render", scenes / "four.toml", "-o", scenes / "c.jpg", "--alpha")
    assert proc.returncode == 1 and "cannot hold an alpha channel" in proc.stderr
    assert not (scenes / "c.png").exists() and not (scenes / "c.jpg").exists()


def test_progress_is_silent_without_a_terminal_and_shown_on_one(scenes):
    piped = cli("render", scenes / "good.toml", "-o", scenes / "p.png")
    assert piped.returncode == 0 and piped.stderr == ""
    main_fd, sub_fd = pty.openpty()
    fcntl.ioctl(sub_fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    proc = subprocess.Popen([sys.executable, "-m", "rasterizer", "render",
                             str(scenes / "good.toml"), "-o", str(scenes / "t.png")],
                            stdout=subprocess.DEVNULL, stderr=sub_fd)
    os.close(sub_fd)
    chunks = []
    while True:
        try:
            data = os.read(main_fd, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(main_fd)
    assert proc.returncode == 0
    assert b"1/1" in b"".join(chunks) and b"frame" in b"".join(chunks)


def test_info_and_validate(scenes):
    info = cli("info", scenes / "good.toml")
    assert info.returncode == 0
    assert "1 objects, 2304 triangles, 1 lights, 1 frame(s)" in info.stdout
    assert "object 0: torus: 2304 triangles" in info.stdout
    ok = cli("validate", scenes / "good.toml")
    assert ok.returncode == 0 and ok.stdout.startswith("ok: ")
    bad = cli("validate", scenes / "good.toml", scenes / "bad.toml")
    assert bad.returncode == 1 and "file 'torsu' not found" in bad.stderr
    assert not list(scenes.glob("*.png"))          # nothing rendered


def test_animation_numbered_frames_and_gif(scenes):
    anim = GOOD + "[animation]\nframes = 3\norbit_degrees = 90\n"
    (scenes / "anim.toml").write_text(anim)
    assert main(["render", str(scenes / "anim.toml"), "-o", str(scenes / "frame.png"),
                 "--quiet"]) == 0
    assert sorted(p.name for p in scenes.glob("frame_*.png")) == [
        "frame_0000.png", "frame_0001.png", "frame_0002.png"]
    sf = scenefile.load(scenes / "anim.toml")
    np.testing.assert_array_equal(iio.imread(scenes / "frame_0002.png"),
                                  rz.render(sf.scene_at(2), 48, 32).color)
    assert main(["render", str(scenes / "anim.toml"), "-o", str(scenes / "a.gif"),
                 "--quiet"]) == 0
    assert iio.imread(scenes / "a.gif").shape[0] == 3


def _writing_big_npz(scenes, out, size):
    """A CLI process rendering a large .npz, returned once its temporary file exists (a
    large archive takes seconds to compress: the moment to interrupt it)."""
    proc = subprocess.Popen([sys.executable, "-m", "rasterizer", "render",
                             str(scenes / "good.toml"), "-o", str(out / "big.npz"),
                             "--width", str(size), "--height", str(size), "--outputs",
                             "color,depth,normal,object_id,face_id", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out.exists() and any(p.name.startswith(".tmp-") for p in out.iterdir())):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the write never started"
        time.sleep(0.002)
    return proc


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_an_interrupted_render_never_leaves_a_truncated_file(scenes, sig):
    out = scenes / "out"
    proc = _writing_big_npz(scenes, out, 3000)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    left = sorted(p.name for p in out.iterdir())
    assert "big.npz" not in left                      # never a truncated target
    if sig == signal.SIGKILL:                          # nothing can clean up after SIGKILL
        assert all(name.startswith(".tmp-") for name in left)
    else:
        assert proc.returncode == 130 and left == []


@pytest.mark.parametrize("delay", [0.0, 0.001, 0.004])
def test_a_burst_of_signals_still_exits_130_cleanly(scenes, delay):
    # Two SIGTERMs and a SIGINT within a few milliseconds, while the output is written:
    # exit 130, no temporary file, no traceback (the handler unwinds once, then ignores).
    out = scenes / "out"
    proc = _writing_big_npz(scenes, out, 2000)
    for sig in (signal.SIGTERM, signal.SIGTERM, signal.SIGINT):
        proc.send_signal(sig)
        time.sleep(delay)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err.decode()
    assert sorted(p.name for p in out.iterdir()) == []


def test_two_scenes_writing_one_file_are_refused_before_rendering(tmp_path, capsys,
                                                                   monkeypatch):
    # a/scene.toml and b/scene.toml both default to scene.png: with --out-dir they would
    # write one file; two scenes naming the same render.output likewise.
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "scene.toml").write_text(GOOD)
    out = tmp_path / "o"
    code = main(["render", str(tmp_path / "a" / "scene.toml"), str(tmp_path / "b" / "scene.toml"),
                 "--out-dir", str(out), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'b' / 'scene.toml'} and {tmp_path / 'a' / 'scene.toml'} would both " \
           f"write {out / 'scene.png'}" in err
    assert not out.exists()                              # nothing rendered, nothing written
    monkeypatch.chdir(tmp_path / "a")       # relative outputs land beside the scene files
    same = GOOD.replace("height = 32", 'height = 32\noutput = "shared.png"')
    (tmp_path / "a" / "one.toml").write_text(same)
    (tmp_path / "a" / "two.toml").write_text(same)
    assert main(["render", str(tmp_path / "a" / "one.toml"), str(tmp_path / "a" / "two.toml"),
                 "--quiet"]) == 2
    assert "would both write" in capsys.readouterr().err
    assert not (tmp_path / "a" / "shared.png").exists()
    # different outputs in one folder are fine
    (tmp_path / "a" / "two.toml").write_text(GOOD.replace(
        "height = 32", 'height = 32\noutput = "other.png"'))
    assert main(["render", str(tmp_path / "a" / "one.toml"), str(tmp_path / "a" / "two.toml"),
                 "--quiet"]) == 0
    assert (tmp_path / "a" / "shared.png").exists() and (tmp_path / "a" / "other.png").exists()


def test_an_error_caused_by_the_interrupt_is_the_interrupt(scenes, monkeypatch, capsys):
    """A real SIGINT whose KeyboardInterrupt the interrupted code turns into another error
    (zipfile, closing an archive with a half-written member, raises ValueError): exit 130,
    not "1 failed" (it was 1, about once in 20 interrupted runs)."""
    import rasterizer.writers

    def interrupted_write(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)                           # the handler raises in here
        except KeyboardInterrupt:
            raise ValueError("Can't close the ZIP file while there is an open writing "
                             "handle on it") from None
        raise AssertionError("no KeyboardInterrupt")

    monkeypatch.setattr(rasterizer.writers, "write_frame", interrupted_write)
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        assert main(["render", str(scenes / "good.toml"), "-o", str(scenes / "g.png")]) == 130
    finally:                    # main leaves the signals ignored (it exits right after)
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    assert "rasterizer: interrupted" in capsys.readouterr().err
    monkeypatch.undo()
    assert main(["render", str(scenes / "good.toml"), "-o", str(scenes / "g.png"),
                 "--quiet"]) == 0                     # the next run starts afresh
