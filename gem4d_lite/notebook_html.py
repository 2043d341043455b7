"""Rendered copies of the notebooks: docs/notebooks/NAME.html, executed in full mode, rebuilt only when stale.

``python -m gem4d_lite.notebook_html [NAME ...]`` executes each notebook's source of truth
(notebooks/NAME.py, the jupytext pair of NAME.ipynb) headless in full mode (GEM4D_LITE_QUICK=0,
GEM4D_LITE_HEADLESS=1), converts it to HTML with nbconvert (re-encoding its PNGs as palettes only
when the page would exceed MAX_BYTES) and writes docs/notebooks/NAME.html,
with the sha256 of the .py, the run time, the slowest cells and the machine's load average during
the run in docs/notebooks/index.json (a record of the build, taken on whatever cores it had). A notebook whose .py
hash matches its entry there is skipped (``--force`` rebuilds it anyway). Each page must stay under
MAX_BYTES.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import sys
import time
from datetime import datetime
from pathlib import Path
from queue import Empty

import jupytext
import nbconvert
from nbclient import NotebookClient
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
DOCS = ROOT / "docs" / "notebooks"
INDEX = DOCS / "index.json"
MAX_BYTES = 2_000_000
CELL_TIMEOUT_S = 300
POLL_SLICE_S = 1.0


def sliced_get_msg(get_msg, slice_s: float = POLL_SLICE_S):
    """A channel's ``get_msg(timeout)`` that waits in slices of at most ``slice_s`` seconds.

    Under load, a cell that follows an ipywidgets ``interactive`` (an Output widget) now and then
    waited exactly its whole cell timeout before the kernel's reply came (120 s of notebook 01's
    132 s in the test suite; nbclient issue 312 reports the same stall). The reply is read as
    soon as a slice ends, so a missed wake-up costs at most one slice; the overall timeout is kept.
    """
    async def get(timeout: float | None = None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = slice_s if deadline is None else max(0.0, min(slice_s, deadline - time.monotonic()))
            try:
                return await get_msg(timeout=wait)
            except Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    raise

    return get


class SlicedPollClient(NotebookClient):
    """nbclient's NotebookClient whose shell and IOPub channels wait in slices (:func:`sliced_get_msg`)."""

    async def async_start_new_kernel_client(self):
        kc = await super().async_start_new_kernel_client()
        for channel in (kc.shell_channel, kc.iopub_channel):
            channel.get_msg = sliced_get_msg(channel.get_msg)
        return kc


def shrink_images(nb) -> int:
    """Re-encode every PNG output as a 256-colour palette PNG where that is smaller (the pages only); bytes saved."""
    saved = 0
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "image/png" not in data:
                continue
            raw = base64.b64decode(data["image/png"])
            image = Image.open(io.BytesIO(raw)).convert("RGB")
            buffer = io.BytesIO()
            image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(buffer, format="PNG", optimize=True)
            if buffer.tell() < len(raw):
                saved += len(raw) - buffer.tell()
                data["image/png"] = base64.b64encode(buffer.getvalue()).decode()
    return saved


def cell_seconds(nb) -> list[tuple[int, float]]:
    """(cell index, seconds) of every executed code cell, from nbclient's timing metadata."""
    out = []
    for i, cell in enumerate(nb.cells):
        timing = cell.get("metadata", {}).get("execution", {})
        if "iopub.execute_input" in timing and "shell.execute_reply" in timing:
            start, end = (datetime.fromisoformat(timing[k].replace("Z", "+00:00"))
                          for k in ("iopub.execute_input", "shell.execute_reply"))
            out.append((i, (end - start).total_seconds()))
    return out


def source_hash(name: str) -> str:
    """sha256 of notebooks/NAME.py (the notebook's source of truth)."""
    return hashlib.sha256((NOTEBOOKS / f"{name}.py").read_bytes()).hexdigest()


def names() -> list[str]:
    return sorted(p.stem for p in NOTEBOOKS.glob("*.py"))


def read_index() -> dict:
    return json.loads(INDEX.read_text()) if INDEX.exists() else {}


def stale(name: str, index: dict | None = None) -> bool:
    """True when docs/notebooks/NAME.html is missing or was built from another notebooks/NAME.py."""
    index = read_index() if index is None else index
    entry = index.get(name)
    return entry is None or entry.get("source_sha256") != source_hash(name) or not (DOCS / f"{name}.html").exists()


def render(name: str) -> tuple[str, float, list]:
    """Execute notebooks/NAME.py in full mode, headless; return (html, seconds, the 3 slowest (cell, seconds))."""
    nb = jupytext.read(NOTEBOOKS / f"{name}.py")
    env = {"GEM4D_LITE_QUICK": "0", "GEM4D_LITE_HEADLESS": "1"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        start = time.perf_counter()
        SlicedPollClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                       resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
        seconds = time.perf_counter() - start
    finally:
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    slowest = sorted(cell_seconds(nb), key=lambda x: -x[1])[:3]
    html, _ = nbconvert.HTMLExporter().from_notebook_node(nb)
    if len(html.encode()) > MAX_BYTES:  # palettes band colour scales a little: only where the page needs it
        shrink_images(nb)
        html, _ = nbconvert.HTMLExporter().from_notebook_node(nb)
    return html, seconds, slowest


def build(selected: list[str] | None = None, force: bool = False) -> dict:
    """Rebuild the stale (or, with ``force``, all) selected pages; returns the updated index."""
    DOCS.mkdir(parents=True, exist_ok=True)
    index = read_index()
    for name in selected or names():
        if not force and not stale(name, index):
            print(f"{name}: up to date")
            continue
        load_before = os.getloadavg()[0]
        digest = source_hash(name)  # before the run: an edit made meanwhile leaves the page stale
        html, seconds, slowest = render(name)
        load = max(load_before, os.getloadavg()[1])  # the 5-minute average covers most of a run
        size = len(html.encode())
        if size > MAX_BYTES:
            raise RuntimeError(f"{name}: the rendered page is {size / 1e6:.2f} MB, over {MAX_BYTES / 1e6:.0f} MB")
        (DOCS / f"{name}.html").write_text(html)
        index[name] = {"source_sha256": digest, "full_mode_seconds": round(seconds, 1),
                       "bytes": size, "slowest_cells": [[i, round(t, 1)] for i, t in slowest],
                       "load_average": round(load, 2), "cpu_count": os.cpu_count()}
        INDEX.write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
        print(f"{name}: executed in {seconds:.0f} s (full mode), {size / 1e6:.2f} MB")
    return index


def main(argv: list[str]) -> int:
    """The command line: ``[--force] [NAME ...]``; an unknown name or option is one line on stderr and exit 2."""
    if "-h" in argv or "--help" in argv:
        print(__doc__.split("\n\n")[1])
        return 0
    options = [a for a in argv if a.startswith("-")]
    selected = [a for a in argv if not a.startswith("-")]
    unknown = [a for a in options if a != "--force"] + [a for a in selected if a not in names()]
    if unknown:
        print(f"notebook_html: error: unknown {unknown}; notebooks: {names()}, option: --force", file=sys.stderr)
        return 2
    build(selected or None, force="--force" in options)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
