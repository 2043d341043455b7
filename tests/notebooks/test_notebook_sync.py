"""Each notebook's paired py:percent script is its source of truth, and the .ipynb beside it matches it.

Edit ``notebooks/NAME.py``, then run ``jupytext --sync notebooks/NAME.py`` (or ``jupytext --to ipynb
notebooks/NAME.py``) to rewrite the .ipynb; this test fails when the two disagree on any cell.
"""

from pathlib import Path

import jupytext
import nbformat
import pytest

NOTEBOOK_DIR = Path(__file__).resolve().parents[2] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def cells(nb: nbformat.NotebookNode) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


def test_every_notebook_has_a_script_and_every_script_a_notebook():
    scripts = {p.stem for p in NOTEBOOK_DIR.glob("*.py")}
    notebooks = {p.stem for p in NOTEBOOKS}
    assert notebooks and scripts == notebooks, f"unpaired: {sorted(scripts ^ notebooks)}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_matches_its_script(path):
    script = jupytext.read(path.with_suffix(".py"))
    notebook = nbformat.read(path, as_version=4)
    assert script.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    mine, theirs = cells(script), cells(notebook)
    first = next((i for i, (a, b) in enumerate(zip(mine, theirs)) if a != b), min(len(mine), len(theirs)))
    assert mine == theirs, (f"{path.name} differs from {path.with_suffix('.py').name} from cell {first} on; "
                            f"run: jupytext --sync {path.with_suffix('.py')}")


def test_a_changed_script_is_detected(tmp_path):
    """The comparison above sees an edited cell (so the test is not vacuous)."""
    path = NOTEBOOKS[0]
    script = jupytext.read(path.with_suffix(".py"))
    script.cells[-1].source += "\n# edited"
    assert cells(script) != cells(nbformat.read(path, as_version=4))
