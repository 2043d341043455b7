"""A result's record of the checkpoints it was graded on, and the stale verdict once one of them is replaced."""

import json

import pytest
import torch

from gem4d_lite import cli
from gem4d_lite.checkpoints import io
from gem4d_lite.checkpoints.io import read_header, read_tensors, save_checkpoint
from gem4d_lite.checkpoints.provenance import GRADED_ON, graded_on, record_key, result_status, stamp


@pytest.fixture(autouse=True)
def fresh_read_log(monkeypatch):
    """Each test starts from a process that has read nothing (other tests read, and then damage, checkpoints)."""
    monkeypatch.setattr(io, "_READ_LOG", {})


def _save(stem, value: float) -> None:
    save_checkpoint(stem, {"w": torch.full((2, 3), value)}, "world_model", {"hidden": 8}, {"steps": 1})


def _write_result(path) -> None:
    path.write_text(json.dumps(stamp({"command": "gem4d-lite eval --table 1"})))


def test_every_read_is_recorded_with_the_sha256_its_header_holds(tmp_path):
    stem = tmp_path / "world_none_s0"
    _save(stem, 1.0)
    assert record_key(stem) not in graded_on()  # saved, not yet read
    read_tensors(stem)
    assert graded_on()[record_key(stem)] == read_header(stem)["weights_sha256"]


def test_a_result_goes_stale_when_a_checkpoint_it_read_is_replaced(tmp_path, capsys):
    stem, other = tmp_path / "ckpt" / "world_none_s0", tmp_path / "ckpt" / "world_dynamic_s0"
    results = tmp_path / "results"
    results.mkdir()
    _save(stem, 1.0)
    _save(other, 2.0)
    read_tensors(stem)
    read_tensors(other)
    _write_result(results / "table1.json")
    (results / "old.json").write_text(json.dumps({"command": "gem4d-lite eval --table 3"}))
    (results / "torn.json").write_text('{"command": ')
    assert result_status(results / "table1.json").state == "current"
    assert result_status(results / "old.json").state == "no record"
    assert result_status(results / "torn.json").state == "unreadable"

    _save(stem, 3.0)  # retrained: other weights under the same name
    status = result_status(results / "table1.json")
    assert status.state == "stale" and status.changed == [record_key(stem)]
    assert cli.main(["results-status", "--results", str(results)]) == 0
    assert cli.main(["results-status", "--results", str(results), "--check"]) == 1
    out = capsys.readouterr().out
    assert "table1.json  stale: graded on 1 checkpoint(s) since replaced" in out
    assert "made by: gem4d-lite eval --table 1" in out
    assert "0 current, 1 stale, 1 without a record" in out and "1 not JSON" in out

    other.with_suffix(".json").unlink()  # gone (a cache this clone lacks): listed, not judged
    status = result_status(results / "table1.json")
    assert status.absent == [record_key(other)] and status.state == "stale"


def test_a_result_that_keeps_earlier_rows_carries_their_record_on_or_has_none(tmp_path):
    earlier = {GRADED_ON: {"tiny_data/checkpoints/world_gone": "abc"}}
    assert stamp({}, earlier)[GRADED_ON]["tiny_data/checkpoints/world_gone"] == "abc"
    assert GRADED_ON not in stamp({GRADED_ON: {}}, {"rows": {}})  # kept rows of unknown provenance: no record
