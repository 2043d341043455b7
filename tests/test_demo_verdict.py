"""The demo's verdict names the model's success rate on the test table, so one failure reads as a draw from it."""

from __future__ import annotations

import json

from gem4d_lite.cli import table2_context


def _table(tmp_path):
    rows = {"true video, estimated depth": {"seeds": [0], "per_seed": {"reach_target": [1.0], "all": [0.44]}},
            "dynamic": {"seeds": [0, 1], "per_seed": {"reach_target": [0.0, 0.0625], "all": [0.03125, 0.05]}}}
    path = tmp_path / "table2.json"
    path.write_text(json.dumps({"rows": rows}))
    return path


def test_the_context_gives_the_task_rate_the_overall_rate_and_the_ceiling(tmp_path):
    text = table2_context("dynamic", 1, "reach_target", _table(tmp_path))
    assert "succeeds on 6% of the test table's reach_target rollouts, 5% over all tasks" in text
    assert "same estimated depth: 100%" in text


def test_no_table_or_an_unknown_model_gives_no_context(tmp_path):
    table = _table(tmp_path)
    assert table2_context("dynamic", 7, "reach_target", table) == ""  # a seed the table did not grade
    assert table2_context("huge", 0, "reach_target", table) == ""
    assert table2_context("dynamic", 0, "reach_target", tmp_path / "missing.json") == ""


def test_the_shipped_table_has_a_rate_for_the_default_demo():
    assert "succeeds on" in table2_context("dynamic", 0, "reach_target")
