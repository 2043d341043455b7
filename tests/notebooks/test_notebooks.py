"""Every notebook in notebooks/ runs headless from top to bottom (in quick mode) and is committed clean.

The kernel is "python3": jupyter_client replaces the spec's bare `python` with the interpreter
that runs the tests, so the notebooks see this environment's gem4d_lite (checked below).

The client waits on the kernel in one-second slices (``notebook_html.SlicedPollClient``: a cell after
an ipywidgets ``interactive`` now and then waited its whole cell timeout). A run cannot hang: each cell has CELL_TIMEOUT_S, the whole notebook NOTEBOOK_LIMIT_S (an alarm in
this process), and GEM4D_LITE_HEADLESS=1 tells the notebooks that no front end will show widgets
(the rerun viewer is not embedded; see gem4d_lite.viz.rerun_embed). The executed notebook must
stay under EXECUTED_LIMIT_BYTES. The exercises' stubs are blank here, so each check cell prints
"not solved yet"; tests/exercises runs every check on the model answers and on wrong ones.
"""

import os
import signal
import sys
from contextlib import contextmanager
from pathlib import Path

import nbformat
import pytest

from gem4d_lite.notebook_html import SlicedPollClient

NOTEBOOK_DIR = Path(__file__).resolve().parents[2] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 120  # per cell
NOTEBOOK_LIMIT_S = 480  # per notebook, quick mode, on 2 shared cores
EXECUTED_LIMIT_BYTES = 5_000_000


@contextmanager
def time_limit(seconds: int, what: str):
    def fail(signum, frame):
        raise TimeoutError(f"{what} ran past {seconds} s")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def execute(nb: nbformat.NotebookNode, limit_s: int = NOTEBOOK_LIMIT_S) -> nbformat.NotebookNode:
    os.environ["GEM4D_LITE_QUICK"] = "1"  # the kernel inherits the environment
    os.environ["GEM4D_LITE_HEADLESS"] = "1"
    client = SlicedPollClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3", iopub_timeout=10,
                            resources={"metadata": {"path": str(NOTEBOOK_DIR)}})
    with time_limit(limit_s, "the notebook"):
        return client.execute()


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks found in {NOTEBOOK_DIR}"


def test_kernel_runs_this_interpreter():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "import os, sys, gem4d_lite\nprint(sys.prefix)\nprint(os.environ['GEM4D_LITE_QUICK'])")])
    out = execute(nb).cells[0].outputs[0]["text"].split()
    assert Path(out[0]).resolve() == Path(sys.prefix).resolve()
    assert out[1] == "1"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_without_errors(path):
    nb = nbformat.read(path, as_version=4)
    execute(nb)  # raises CellExecutionError naming the cell on the first error
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{path.name}: {errors[0]['ename']}: {errors[0]['evalue']}"
    size = len(nbformat.writes(nb).encode())
    assert size < EXECUTED_LIMIT_BYTES, f"{path.name}: the executed notebook is {size / 1e6:.1f} MB"
    verdicts = [o["text"] for c in nb.cells if c.cell_type == "code" and "attempt(" in c.source for o in c.outputs
                if o.output_type == "stream" and o["name"] == "stdout"]  # attempt() prints its verdict to stdout
    others = [text for text in verdicts if "not solved yet" not in text]
    assert verdicts and not others, f"{path.name}: a blank stub should read 'not solved yet', got {others}"


@pytest.mark.slow
def test_a_notebook_past_its_limit_is_stopped():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import time\ntime.sleep(60)")])
    with pytest.raises(TimeoutError):
        execute(nb, limit_s=4)  # past the kernel's start, well before the cell's end


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.outputs or c.execution_count is not None)]
    assert not dirty, f"{path.name}: cells {dirty} have outputs or execution counts; clear them before committing"


def test_the_client_waits_in_slices_and_keeps_the_overall_timeout():
    import asyncio
    import time
    from queue import Empty

    from gem4d_lite.notebook_html import sliced_get_msg

    waits = []

    def fake(answer_after: int):
        async def get_msg(timeout=None):
            waits.append(timeout)
            await asyncio.sleep(timeout)
            if len(waits) > answer_after:
                return "reply"
            raise Empty

        return get_msg

    assert asyncio.run(sliced_get_msg(fake(2), slice_s=0.01)(timeout=5.0)) == "reply"
    assert len(waits) == 3 and max(waits) <= 0.01  # a reply is read at the end of the slice it came in
    waits.clear()
    start = time.monotonic()
    with pytest.raises(Empty):
        asyncio.run(sliced_get_msg(fake(10**6), slice_s=0.01)(timeout=0.05))
    assert 0.05 <= time.monotonic() - start < 1.0 and len(waits) >= 5
    waits.clear()
    assert asyncio.run(sliced_get_msg(fake(3), slice_s=0.01)(timeout=None)) == "reply"  # no timeout: wait on
