"""docs/notebooks/: one rendered page per notebook, built from the current notebooks/NAME.py, small, and recorded
with its full-mode run time (each notebook must run in under 3 minutes on 2 free cores: the recorded time is scaled
by the load average during the build, since the build machine's cores are shared).

Rebuild the stale pages with ``python -m gem4d_lite.notebook_html``.
"""

import pytest

from gem4d_lite import notebook_html

NAMES = notebook_html.names()
FULL_MODE_LIMIT_S = 180


@pytest.mark.parametrize("name", NAMES)
def test_page_is_current_small_and_fast(name):
    index = notebook_html.read_index()
    assert not notebook_html.stale(name, index), (f"docs/notebooks/{name}.html is missing or older than "
                                                  f"notebooks/{name}.py: run python -m gem4d_lite.notebook_html {name}")
    size = (notebook_html.DOCS / f"{name}.html").stat().st_size
    assert size <= notebook_html.MAX_BYTES, f"{name}.html weighs {size / 1e6:.2f} MB"
    assert notebook_html.unshared_seconds(index[name]) <= FULL_MODE_LIMIT_S, index[name]


def test_unshared_seconds_scales_by_the_load():
    assert notebook_html.unshared_seconds({"full_mode_seconds": 300, "load_average": 6.0, "cpu_count": 2}) == 100
    assert notebook_html.unshared_seconds({"full_mode_seconds": 300, "load_average": 1.0, "cpu_count": 2}) == 300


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
