"""Dataset cache: disjoint splits, deterministic builds, reuse and mismatch errors."""

import numpy as np
import pytest

from gem4d_lite.world.dataset import build_dataset, episode_ids, open_dataset
from gem4d_lite.world.episode import WorldConfig
from gem4d_lite.world.tasks import TASKS


def test_splits_have_disjoint_seeds_and_rotate_tasks():
    train = episode_ids("train", 5000)
    test = episode_ids("test", 5000)
    assert not {s for _, s in train} & {s for _, s in test}
    assert [t for t, _ in train[:8]] == list(TASKS) * 2


def test_bad_split_and_task_are_refused():
    with pytest.raises(ValueError, match="unknown split"):
        episode_ids("training", 3)
    with pytest.raises(ValueError, match="unknown task"):
        episode_ids("train", 3, tasks=("fly",))


def test_build_twice_gives_the_same_bits_and_reuses_files(tmp_path):
    config = WorldConfig(num_frames=8, num_tracks=32, width=32, height=32)
    a = build_dataset("val", 4, tmp_path / "a", config, progress=False)
    b = build_dataset("val", 4, tmp_path / "b", config, progress=False, workers=2)
    for i in range(4):
        ea, eb = a[i], b[i]
        assert ea.task == TASKS[i] and ea.seed == 1_000_000 + i
        for name in ("rgb", "depth", "tracks", "visible", "joints"):
            assert np.array_equal(getattr(ea, name), getattr(eb, name))
    mtime = a.files[0].stat().st_mtime_ns
    again = build_dataset("val", 4, tmp_path / "a", config, progress=False)
    assert again.files[0].stat().st_mtime_ns == mtime
    assert len(open_dataset(tmp_path / "a", "val")) == 4
    with pytest.raises(ValueError, match="another world config"):
        build_dataset("val", 4, tmp_path / "a", WorldConfig(num_frames=6, width=32, height=32), progress=False)


def test_a_smaller_request_does_not_shrink_the_cache(tmp_path):
    config = WorldConfig(num_frames=6, num_tracks=8, width=32, height=32)
    build_dataset("val", 3, tmp_path, config, progress=False)
    small = build_dataset("val", 1, tmp_path, config, progress=False)
    assert len(small) == 1  # what was asked for
    assert len(open_dataset(tmp_path, "val")) == 3  # and the cache still lists every episode it holds
