"""studies/rebuilds.py (`gem4d-lite rebuild`): a named recipe change, and the steps of its equal-compute `none`."""

from __future__ import annotations

import json

import pytest

from gem4d_lite.studies import rebuilds
from gem4d_lite.studies.rebuilds import REBUILDS, Rebuild, equal_compute_ratio, equal_compute_steps, train_rebuild
from gem4d_lite.studies.recipes import EQUAL_COMPUTE_NAME, episode_count


def test_the_cost_ratio_is_measured_on_the_recipes_own_none_and_dynamic_steps():
    costs = equal_compute_ratio(REBUILDS["instruction-tokens-3x"], rounds=1, steps=1)
    assert costs["none"] > 0 and costs["dynamic"] > 0
    assert costs["ratio"] == pytest.approx(costs["dynamic"] / costs["none"])


def test_the_equal_compute_steps_are_measured_once_and_kept(tmp_path, monkeypatch):
    recipe = Rebuild(steps=1000)
    monkeypatch.setattr(rebuilds, "equal_compute_ratio", lambda r: {"none": 0.5, "dynamic": 0.6, "ratio": 1.2})
    assert equal_compute_steps(recipe, tmp_path) == 1200
    assert json.loads((tmp_path / "step_costs.json").read_text())["ratio"] == 1.2
    monkeypatch.setattr(rebuilds, "equal_compute_ratio", lambda r: {"none": 0.5, "dynamic": 0.7, "ratio": 1.4})
    assert equal_compute_steps(recipe, tmp_path) == 1200  # a resumed run keeps its step count
    (tmp_path / "step_costs.json").write_text(json.dumps({"ratio": 0.9}))
    assert equal_compute_steps(recipe, tmp_path) == 1000  # never fewer steps than the variants


def test_only_a_rebuild_that_trains_the_equal_compute_model_measures_its_steps(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(rebuilds, "rebuild_all", lambda cache, out, **kwargs: calls.append(kwargs) or {})
    monkeypatch.setattr(rebuilds, "equal_compute_steps", lambda recipe, folder: 9001)
    folder = tmp_path / "r"
    train_rebuild(tmp_path, "instruction-tokens-3x", only=["world_none_s0"], folder=folder, checkpoints=tmp_path)
    train_rebuild(tmp_path, "instruction-tokens-3x", only=[EQUAL_COMPUTE_NAME], folder=folder, checkpoints=tmp_path)
    assert [c["equal_compute"] for c in calls] == [None, 9001]
    assert calls[1]["world_settings"] == REBUILDS["instruction-tokens-3x"].settings
    assert calls[1]["world_steps"] == REBUILDS["instruction-tokens-3x"].steps
    with pytest.raises(ValueError, match="unknown rebuild"):
        train_rebuild(tmp_path, "no-such-recipe")


def test_a_rebuild_on_more_data_trains_every_world_model_on_that_multiple_of_the_recipes_episodes(tmp_path,
                                                                                                    monkeypatch):
    calls = []
    monkeypatch.setattr(rebuilds, "rebuild_all", lambda cache, out, **kwargs: calls.append(kwargs) or {})
    recipe = REBUILDS["instruction-tokens-8x-4x-data"]
    train_rebuild(tmp_path, "instruction-tokens-8x-4x-data", only=["world_none_s0"], folder=tmp_path / "r",
                  checkpoints=tmp_path)
    train_rebuild(tmp_path, "instruction-tokens-8x-4x-data", only=["world_none_s0"], folder=tmp_path / "q",
                  checkpoints=tmp_path, quick=True)
    full, quick = (c["world_settings"] for c in calls)
    assert full == {**recipe.settings, "train_episodes": 4 * episode_count("train")}
    assert quick["train_episodes"] == 4 * episode_count("train", quick=True)  # a smoke run builds no 6144 episodes
    assert "train_episodes" not in REBUILDS["instruction-tokens-3x"].world_settings()
