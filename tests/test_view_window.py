"""fibertab view's window under a virtual display: real X input events (XTest) drive the controls.

The test starts its own ``xvfb-run``; a child process opens the viewer's window there, moves the
pointer and presses keys and buttons through the X server's XTest extension (libXtst, through
ctypes), lets glfw deliver them, and checks the viewer's state and its frames after each."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent(r'''
    import ctypes, ctypes.util, json, sys, time
    import numpy as np
    from fibertab.figures import render as rd
    from fibertab.figures.bumpmap import fibrous_map
    from fibertab.loaders.table import from_tabulated
    from fibertab.view import scene as sc
    from fibertab.view.app import App

    x11 = ctypes.CDLL(ctypes.util.find_library("X11"))
    xtst = ctypes.CDLL(ctypes.util.find_library("Xtst"))
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XStringToKeysym.restype = ctypes.c_ulong
    x11.XStringToKeysym.argtypes = [ctypes.c_char_p]
    x11.XKeysymToKeycode.restype = ctypes.c_ubyte
    x11.XKeysymToKeycode.argtypes = [ctypes.c_void_p, ctypes.c_ulong]
    x11.XFlush.argtypes = [ctypes.c_void_p]
    for f in (xtst.XTestFakeKeyEvent, xtst.XTestFakeButtonEvent):
        f.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_ulong]
    xtst.XTestFakeMotionEvent.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_ulong]
    dpy = x11.XOpenDisplay(None)
    assert dpy, "no X display"

    tabs = {m: from_tabulated(t) for m, t in rd.export_tables(20.0, resolution=8, heights=3).items()}
    app = App(sc.ViewSettings(width=200, height=150, mode="hast2006", lod="table"), sc.torus_mesh(96, 48), tabs,
              fibrous_map(size=(32, 32)), position=(0, 0))

    def frames(n=3):
        for _ in range(n):
            app.step()
            time.sleep(0.02)

    def key(name):
        code = x11.XKeysymToKeycode(dpy, x11.XStringToKeysym(name.encode()))
        xtst.XTestFakeKeyEvent(dpy, code, 1, 0); xtst.XTestFakeKeyEvent(dpy, code, 0, 0); x11.XFlush(dpy)
        frames()

    def move(x, y):
        xtst.XTestFakeMotionEvent(dpy, -1, x, y, 0); x11.XFlush(dpy); frames(2)

    def drag(button, x0, y0, x1, y1):
        move(x0, y0)
        xtst.XTestFakeButtonEvent(dpy, button, 1, 0); x11.XFlush(dpy); frames(2)
        for k in range(1, 5):
            move(x0 + (x1 - x0) * k // 4, y0 + (y1 - y0) * k // 4)
        xtst.XTestFakeButtonEvent(dpy, button, 0, 0); x11.XFlush(dpy); frames()

    def wheel(button, times):
        for _ in range(times):
            xtst.XTestFakeButtonEvent(dpy, button, 1, 0); xtst.XTestFakeButtonEvent(dpy, button, 0, 0)
        x11.XFlush(dpy); frames()

    out = {}
    def snap(name):
        s = app.settings
        img = app.screen().astype(float)
        out[name] = {"mode": s.mode, "split": s.split, "lod": s.lod, "distance": s.camera.distance,
                     "azimuth": s.camera.azimuth, "light": list(s.lights[0]), "title_ms": app.frame_ms,
                     "lit": float((np.abs(img - img[-1, -1]).sum(axis=2) > 10).mean()), "mean": float(img.mean()),
                     "hud": float((img[4:22, 4:60].min(axis=2) > 200).mean())}
        np.save(sys.argv[1] + f"/{name}.npy", img)

    move(100, 75)   # the pointer in the window: it has the keyboard focus (no window manager)
    frames(5); snap("start")
    key("1"); snap("banks")
    key("s"); snap("split")
    key("s"); key("s"); key("s"); snap("unsplit")
    key("3"); drag(3, 100, 75, 160, 75); snap("light")
    drag(1, 100, 75, 130, 75); snap("orbit")
    wheel(5, 6); snap("zoom_out")
    key("l"); snap("lod")
    key("Escape")
    out["closed"] = not app.step()
    app.close()
    json.dump(out, open(sys.argv[1] + "/state.json", "w"))
''')


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run (Xvfb) is not installed")
def test_window_controls_under_xvfb(tmp_path) -> None:
    import ctypes.util

    pytest.importorskip("glfw")
    if ctypes.util.find_library("Xtst") is None:
        pytest.skip("libXtst (the XTest extension's client library) is not installed")
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "cli"), os.environ.get("PYTHONPATH", "")]))
    env.pop("DISPLAY", None)
    proc = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, str(script), str(tmp_path)],
                          env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    st = json.loads((tmp_path / "state.json").read_text())
    import numpy as np

    img = {k: np.load(tmp_path / f"{k}.npy") for k in st if k != "closed"}
    assert st["start"]["mode"] == "hast2006" and 0.2 < st["start"]["lit"] < 0.9  # the torus on the background
    # key 1: Banks' fast method; the picture changes
    assert st["banks"]["mode"] == "banks1994"
    assert np.abs(img["banks"] - img["start"]).max() > 20
    # S: the next mode on the right half only
    assert st["split"]["split"] == "poulin1990"
    left, right = slice(0, 95), slice(105, 200)
    below_hud = slice(30, 150)  # the frame time's digits change from frame to frame
    assert np.abs(img["split"][below_hud, left] - img["banks"][below_hud, left]).max() == 0
    assert np.abs(img["split"][below_hud, right] - img["banks"][below_hud, right]).max() > 20
    assert st["unsplit"]["split"] is None
    # right drag moves light 1 (to the right, in view space), and the shading follows
    assert st["light"]["light"][0] > st["start"]["light"][0] + 0.3
    assert np.abs(img["light"] - img["start"]).max() > 20
    # left drag orbits; the wheel (button 5: down) zooms out, so the torus covers less of the frame
    assert st["orbit"]["azimuth"] < st["light"]["azimuth"] - 5.0  # dragged right: the camera turns
    assert np.abs(img["orbit"][30:] - img["light"][30:]).max() > 20
    assert st["zoom_out"]["distance"] > 1.5 * st["orbit"]["distance"]
    assert st["zoom_out"]["lit"] < 0.8 * st["orbit"]["lit"]
    assert st["lod"]["lod"] == "auto"
    assert st["start"]["title_ms"] > 0.0
    assert st["start"]["hud"] > 0.05  # the frame time's white digits in the top-left corner
    assert st["closed"]
