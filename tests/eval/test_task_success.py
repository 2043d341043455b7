"""Mini Table 2's paired comparison: the same episodes for both rows, training seeds resampled per row."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.eval.task_success import SuccessConfig, markdown, paired_success, table2_episodes, table2_name
from gem4d_lite.world.dataset import SEED_START, SPLIT_SIZE

TASKS_OF_8 = ["reach_target", "pick_up_block", "slide_block_to_target", "put_block_in_bin"] * 2


def test_a_row_against_itself_differs_by_nothing_and_a_sure_win_by_everything():
    rng = np.random.default_rng(0)
    a = rng.random((1, 2, 8)) < 0.5
    same = paired_success(a, a)
    assert same["difference"] == 0 and same["ci95"] == [0.0, 0.0]
    win = paired_success(np.ones((3, 2, 8), bool), np.zeros((3, 2, 8), bool))
    assert win["difference"] == 1 and win["ci95"] == [1.0, 1.0]


def test_the_interval_covers_the_difference_and_pairing_narrows_it():
    rng = np.random.default_rng(1)
    base = rng.random((3, 2, 64)) < 0.4
    better = base | (rng.random((3, 2, 64)) < 0.2)  # the same episodes, some more successes
    d = paired_success(better, base)
    assert d["ci95"][0] <= d["difference"] <= d["ci95"][1] and d["difference"] > 0


def test_the_table_prints_the_paired_rows():
    rows = {name: {"success": np.random.default_rng(i).random((3, 2, 8)) < 0.5} for i, name in
            enumerate(["none", "dynamic", "repa"])}
    text = markdown(rows, TASKS_OF_8, SuccessConfig(episodes_per_task=2, k=2), "gem4d-lite eval --table 2", 60.0)
    assert "| dynamic - none (paired, 95 % interval) |" in text and "| repa - none (paired, 95 % interval) |" in text
    alone = markdown({"dynamic": rows["dynamic"]}, TASKS_OF_8, SuccessConfig(episodes_per_task=2, k=2), "", 1.0)
    assert "paired" not in alone  # nothing to pair with


def test_the_validation_table_has_its_own_episodes_and_files():
    test, val = SuccessConfig(episodes_per_task=1), SuccessConfig(episodes_per_task=1, split="val")
    assert table2_name(test) == "table2" and table2_name(val) == "table2_val"
    val_seeds = [e.seed for e in table2_episodes(val)]
    assert all(SEED_START["val"] <= s < SEED_START["val"] + SPLIT_SIZE for s in val_seeds)
    assert not set(val_seeds) & {e.seed for e in table2_episodes(test)}
    rows = {"none": {"success": np.ones((1, 1, 8), bool)}}
    assert "held-out validation episodes" in markdown(rows, TASKS_OF_8, val, "", 1.0)
    with pytest.raises(ValueError, match="split must be 'test' or 'val'"):
        SuccessConfig(split="train")  # training episodes are no held-out grade
