"""One self-contained HTML file of a replay (meshcat's static page), and reading one back."""

from __future__ import annotations

import base64
import contextlib
import io
import os
import re
import subprocess
import tempfile

from dnpr.files import atomic_write
from dnpr.viewer.frames import animation_frames
from dnpr.viewer.scene import draw_scene, close, start_visualizer
from dnpr.viewer.sources import drawn_box_size, check_until, scene_model, resolve_source, warn_no_plan


def html(source, plan=None, fps: int = 60, until: float | None = None, true_object=None) -> str:
    """The replay of ``source`` (as ``replay`` takes it) as one self-contained HTML page."""
    plan, outcome = resolve_source(source, plan)  # validate before starting a server
    warn_no_plan(plan, true_object)
    return _html(plan, outcome, fps, until, drawn_box_size(plan, true_object))


def _html(plan, outcome, fps, until=None, box_size=None):
    model = scene_model(plan)
    animation_frames(plan, outcome, fps, model)  # bad fps or until: raise before starting a server
    check_until(until)
    with contextlib.redirect_stdout(io.StringIO()):  # a private server: no URL to print
        vis = start_visualizer()
    try:
        draw_scene(vis, plan, outcome, fps, True, True, until, box_size)
        page = vis.static_html()
    finally:
        close(vis)
    if (until is None or until * fps >= 1) and "set_animation" not in _decoded_types(page):
        raise RuntimeError("meshcat returned a page without the replay's animation")
    return page


def save_html(source, path: str, plan=None, fps: int = 60, until: float | None = None,
              true_object=None) -> str:
    """Write the replay of ``source`` (as ``replay`` takes it) to ONE self-contained HTML file.

    The file carries meshcat's viewer (three.js inline), the scene and the animation; it
    opens in a browser from disk with no server and no network. ``fps``, ``until``,
    ``true_object``: as for ``replay``. Written atomically (a temp
    file beside ``path``, then a rename): on any error nothing is written, and an existing
    file is only ever replaced by a complete one. Returns the absolute path.
    """
    plan, outcome = resolve_source(source, plan)
    warn_no_plan(plan, true_object)
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no directory {folder} to write {os.path.basename(path)} into")
    page = _html(plan, outcome, fps, until, drawn_box_size(plan, true_object))

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(page)

    return atomic_write(path, write)


_BLOB = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def page_commands(page: str) -> list[dict]:
    """The meshcat commands (base64 msgpack blobs) embedded in a static page, decoded."""
    import umsgpack

    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in _BLOB.findall(page)]


def _decoded_types(page: str) -> set[str]:
    return {c.get("type", "") for c in page_commands(page)}


def embedded_commands(path: str) -> list[dict]:
    """The meshcat commands (decoded dicts) embedded in a saved replay HTML file."""
    with open(path, encoding="utf-8") as f:
        return page_commands(f.read())


def screenshot(html_path: str, png: str, chromium: str = "chromium", budget_ms: int | None = None,
               timeout_ms: int | None = None) -> subprocess.CompletedProcess:
    """A PNG of a saved replay page, by headless Chromium: software WebGL (SwiftShader),
    every network request refused. ``budget_ms``: after that much virtual time (an animated
    page, played that far); ``timeout_ms``: after that much real time (a still: a page
    without a running animation lets headless virtual time hang, measured, while it
    renders in real time). Returns Chromium's completed process (its stderr says why when
    no PNG was written)."""
    wait = f"--virtual-time-budget={budget_ms}" if timeout_ms is None else f"--timeout={timeout_ms}"
    with tempfile.TemporaryDirectory() as profile:
        cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
               f"--user-data-dir={profile}", f"--screenshot={os.path.abspath(png)}",
               "--window-size=800,600", wait, "file://" + os.path.abspath(html_path)]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120)
