"""docs/notebooks/: one rendered page per notebook, built from the current notebooks/NAME.py, and small.

The build records each notebook's full-mode run time and the load average during it in docs/notebooks/index.json;
that is a record (the goal is 3 minutes on 2 idle cores), not a test: timings do not belong in assertions.

Rebuild the stale pages with ``python -m gem4d_lite.notebook_html``.
"""

import pytest

from gem4d_lite import notebook_html

NAMES = notebook_html.names()


@pytest.mark.parametrize("name", NAMES)
def test_page_is_current_small_and_fast(name):
    index = notebook_html.read_index()
    assert not notebook_html.stale(name, index), (f"docs/notebooks/{name}.html is missing or older than "
                                                  f"notebooks/{name}.py: run python -m gem4d_lite.notebook_html {name}")
    size = (notebook_html.DOCS / f"{name}.html").stat().st_size
    assert size <= notebook_html.MAX_BYTES, f"{name}.html weighs {size / 1e6:.2f} MB"
    assert index[name]["full_mode_seconds"] > 0  # the build recorded its run


def test_a_changed_source_makes_its_page_stale(tmp_path, monkeypatch):
    (tmp_path / "nb").mkdir()
    (tmp_path / "docs").mkdir()
    source = tmp_path / "nb" / "x.py"
    source.write_text("# %%\nprint(1)\n")
    monkeypatch.setattr(notebook_html, "NOTEBOOKS", tmp_path / "nb")
    monkeypatch.setattr(notebook_html, "DOCS", tmp_path / "docs")
    (tmp_path / "docs" / "x.html").write_text("<html></html>")
    index = {"x": {"source_sha256": notebook_html.source_hash("x")}}
    assert not notebook_html.stale("x", index)
    source.write_text("# %%\nprint(2)\n")
    assert notebook_html.stale("x", index)
    assert notebook_html.stale("y", index)


def test_the_builder_refuses_an_unknown_notebook_or_option_in_one_line(capsys):
    from gem4d_lite.notebook_html import main

    assert main(["no_such_notebook"]) == 2
    assert main(["--fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("notebook_html: error: unknown") for line in err)
    assert main(["--help"]) == 0 and "NAME" in capsys.readouterr().out
