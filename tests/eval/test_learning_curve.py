"""Which snapshots a learning curve grades."""

from __future__ import annotations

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
