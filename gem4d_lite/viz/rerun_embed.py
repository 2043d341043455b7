"""Show a rerun recording in a notebook without megabytes of widget state and without blocking headless.

`show_recording(path)` always prints how to open the ``.rrd`` with the rerun viewer. With a live front
end it also embeds the notebook viewer, pointed at the recording by URL: a small local HTTP server
(a daemon thread of the kernel, bound to 127.0.0.1) serves the recording's folder, and rerun-notebook's
own assets are served locally too (``RERUN_NOTEBOOK_ASSET=serve-local``), so the widget's saved state
holds two URLs instead of the inlined 23 MB viewer and nothing is fetched from outside. It never waits
for the front end (no ``block_until_ready``). Headless runs (``GEM4D_LITE_HEADLESS=1``, which the tests
and the docs builder set) embed nothing.
"""

from __future__ import annotations

import functools
import http.server
import os
import threading
from pathlib import Path

from IPython.display import display


def headless() -> bool:
    """True when no front end will display widgets (GEM4D_LITE_HEADLESS=1)."""
    return os.environ.get("GEM4D_LITE_HEADLESS", "0") == "1"


class _CORSHandler(http.server.SimpleHTTPRequestHandler):
    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, *args) -> None:  # keep the notebook's output clean
        pass


@functools.lru_cache(maxsize=None)
def serve_folder(folder: str) -> int:
    """Serve ``folder`` on 127.0.0.1 from a daemon thread (once per folder); returns the port."""
    handler = functools.partial(_CORSHandler, directory=folder)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return int(server.server_address[1])


def show_recording(path: Path, width: int = 900, height: int = 520):
    """Print how to open ``path`` (an .rrd); with a front end, return a viewer widget that loads it by URL.

    Returns the rerun_notebook.Viewer (display it as a cell's last value) or None (headless, or
    rerun-notebook missing).
    """
    path = Path(path).resolve()
    print(f"rerun recording: {path} ({path.stat().st_size / 1e6:.1f} MB); open it with: rerun {path}")
    if headless():
        print("(headless run: the notebook viewer is not embedded)")
        return None
    os.environ["RERUN_NOTEBOOK_ASSET"] = "serve-local"  # read when rerun_notebook is first imported
    try:
        import rerun_notebook  # imported here: importing it starts its asset server
    except ImportError:
        print("rerun-notebook is not installed: open the file with the rerun viewer instead")
        return None
    port = serve_folder(str(path.parent))
    return rerun_notebook.Viewer(width=width, height=height, url=f"http://127.0.0.1:{port}/{path.name}")


def show_scene(vis, path: Path):
    """A meshcat Visualizer: write it as a standalone page at ``path`` and, with a front end, embed it.

    Headless (GEM4D_LITE_HEADLESS=1) the page is only written and its path printed: an embedded
    scene carries the whole viewer (about 2 MB), more than a rendered notebook may weigh.
    Returns the page's path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(vis.static_html(), encoding="utf-8")
    print(f"meshcat scene: {path.resolve()} ({path.stat().st_size / 1e6:.1f} MB); open it in a browser")
    if headless():
        print("(headless run: the scene is not embedded)")
    else:
        display(vis.render_static())
    return path
