"""Which snapshots a learning curve grades."""

from __future__ import annotations

import json

import pytest

from gem4d_lite.eval.learning_curve import snapshot_stems


def test_snapshots_are_picked_by_step_in_step_order(tmp_path):
    folder = tmp_path / "snapshots"
    folder.mkdir()
    for step in (500, 1000, 1500, 2000, 10000):
        (folder / f"step_{step:06d}.json").write_text("{}")
    (folder / "step_002500.safetensors").write_bytes(b"")  # a weights file without its header is not a snapshot
    assert [s.name for s in snapshot_stems(tmp_path)] == [f"step_{n:06d}" for n in (500, 1000, 1500, 2000, 10000)]
    assert [s.name for s in snapshot_stems(tmp_path, every=1000)] == ["step_001000", "step_002000", "step_010000"]
    assert snapshot_stems(tmp_path / "missing") == []
    with pytest.raises(ValueError, match="positive"):
        snapshot_stems(tmp_path, every=0)


def _rows(steps, psnr):
    return [{"step": s, "psnr": p, "tracking": 0.1 * p, "tracking_moving": 0.01 * p} for s, p in zip(steps, psnr)]


def test_runs_group_by_variant_and_the_table_pairs_seeds(tmp_path):
    from gem4d_lite import cli
    from gem4d_lite.eval.learning_curve import by_variant, difference_table

    curves = {"world_none_s0": _rows([1000, 2000], [20.0, 21.0]), "world_none_s1": _rows([1000, 2000], [20.5, 21.5]),
              "world_dynamic_s0": _rows([1000, 2000], [20.2, 22.0]), "world_dynamic_s1": _rows([1000, 2000], [20.1, 21.0])}
    groups = by_variant(curves)
    assert set(groups) == {"none", "dynamic"} and len(groups["none"]) == 2
    table = difference_table(curves)
    assert "| 2000 | psnr | 21.25 ± 0.35 | 21.50 ± 0.71 | +0.25 | 1 of 2 |" in table
    assert difference_table({"world_none_s0": curves["world_none_s0"]}) == ""  # no pair, no table
    (tmp_path / "learning_curves.json").write_text(json.dumps({"val_clips": 2, "curves": curves}))
    assert cli.main(["eval", "--learning-curves", "--tables-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "learning_curves.md").read_text() == table
