"""A notebook written from Python: collect markdown and code cells, write them without outputs.

The build_notebook_*.py scripts use it so that each notebook has one source of truth (the script)
and is committed clean.
"""

from __future__ import annotations

from pathlib import Path

import nbformat


class NotebookCells:
    """``md(text)`` / ``code(text)`` append cells; ``write(path)`` writes the validated notebook."""

    def __init__(self) -> None:
        self.cells: list[tuple[str, str]] = []

    def md(self, text: str) -> None:
        self.cells.append(("markdown", text.strip("\n")))

    def code(self, text: str) -> None:
        self.cells.append(("code", text.strip("\n")))

    def build(self) -> nbformat.NotebookNode:
        cells = []
        for i, (kind, text) in enumerate(self.cells):
            cell = nbformat.v4.new_markdown_cell(text) if kind == "markdown" else nbformat.v4.new_code_cell(text)
            cell["id"] = f"cell-{i:02d}"
            cells.append(cell)
        nb = nbformat.v4.new_notebook(cells=cells)
        nb.metadata = {"kernelspec": {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"},
                       "language_info": {"name": "python"}}
        nbformat.validate(nb)
        return nb

    def write(self, path: Path) -> None:
        path.write_text(nbformat.writes(self.build()) + "\n")
        print(f"wrote {path} ({len(self.cells)} cells)")
