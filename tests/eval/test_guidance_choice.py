"""The guidance sweep: the closed loop on validation episodes at each scale, paired with w = 1, and the choice."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from gem4d_lite import cli
from gem4d_lite.checkpoints import io
from gem4d_lite.checkpoints.io import save_checkpoint
from gem4d_lite.checkpoints.links import link_checkpoints
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.eval.guidance_choice import ALL, chosen_scale, pair_sweeps, pairs_markdown, sweep_stems
from gem4d_lite.models.world_model_config import WorldModelConfig


def _world_models(folder, dropout: float = 0.1) -> None:
    """An untrained, guidable world model per variant (none, dynamic) beside links to the shipped VAE and depth."""
    folder.mkdir(exist_ok=True)
    for variant in ("none", "dynamic"):
        config = WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), instruction_dropout=dropout)
        save_checkpoint(folder / f"world_{variant}_s0", config.build_video().state_dict(), "world_model",
                        asdict(config), {})
    link_checkpoints(checkpoint_dir(), folder, ("vae", "depth_estimator"))


def test_the_choice_is_the_most_successful_scale_and_the_smaller_on_a_tie():
    few, many = np.zeros((1, 1, 8), bool), np.ones((1, 1, 8), bool)
    assert chosen_scale({1.0: few, 2.0: many, 3.0: many}) == 2.0
    assert chosen_scale({1.0: few, 1.5: few}) == 1.0


def test_a_sweep_is_refused_before_any_work(tmp_path):
    _world_models(tmp_path / "plain", dropout=0.0)
    assert set(sweep_stems(tmp_path / "plain", [1.0], ("none",))) == {"none"}  # unguided: any model
    with pytest.raises(ValueError, match="instruction dropout"):
        sweep_stems(tmp_path / "plain", [1.0, 2.0], ("none",))
    with pytest.raises(ValueError, match="distinct"):
        sweep_stems(tmp_path / "plain", [1.0, 1.0], ("none",))
    with pytest.raises(FileNotFoundError, match="no world models for"):
        sweep_stems(tmp_path / "plain", [1.0], ("repa",))


@pytest.mark.slow
def test_the_sweep_pairs_every_scale_with_unguided_rollouts_of_the_same_episodes(tmp_path, capsys):
    _world_models(tmp_path / "ckpt")
    code = cli.main(["eval", "--guidance-sweep", "1", "2", "--checkpoints", str(tmp_path / "ckpt"), "--episodes", "4",
                     "--k", "1", "--steps", "2", "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 0
    result = json.loads((tmp_path / "out" / "guidance_choice.json").read_text())
    assert [(r["scale"], r["row"]) for r in result["rows"]] == [
        (1.0, "none"), (1.0, "dynamic"), (1.0, ALL), (2.0, "none"), (2.0, "dynamic"), (2.0, ALL)]
    assert all(e["seed"] >= 1_000_000 and e["seed"] < 2_000_000 for e in result["episodes"])  # validation seeds
    pooled = {r["scale"]: np.array(r["success"]) for r in result["rows"] if r["row"] == ALL}
    assert pooled[1.0].shape == (2, 1, 4) and result["chosen"] == chosen_scale(pooled)
    assert all((r["vs_unguided"] is None) == (r["scale"] == 1.0) for r in result["rows"])
    assert "world_none_s0" in " ".join(result["graded_on"]) and "| 2 | **all variants** | 2 x 1 |" in result["markdown"]
    assert f"chosen w = {result['chosen']:g}" in capsys.readouterr().out


@pytest.mark.slow
def test_add_keeps_the_earlier_scales_and_chooses_among_all(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "_READ_LOG", {})  # what other tests in this process read is no part of the record
    _world_models(tmp_path / "ckpt")
    base = ["eval", "--checkpoints", str(tmp_path / "ckpt"), "--variants", "none", "--episodes", "4", "--k", "1",
            "--steps", "2", "--out", str(tmp_path / "out"), "--no-progress"]  # one variant: the other test pairs both
    assert cli.main([*base, "--guidance-sweep", "1"]) == 0
    first = json.loads((tmp_path / "out" / "guidance_choice.json").read_text())
    assert cli.main([*base, "--guidance-sweep", "2", "--add"]) == 0
    both = json.loads((tmp_path / "out" / "guidance_choice.json").read_text())
    assert both["scales"] == [1.0, 2.0] and len(both["commands"]) == 2
    assert [r for r in both["rows"] if r["scale"] == 1.0] == first["rows"]  # kept as they were
    pooled = {r["scale"]: np.array(r["success"]) for r in both["rows"] if r["row"] == ALL}
    assert both["chosen"] == chosen_scale(pooled)
    assert all(r["vs_unguided"] is not None for r in both["rows"] if r["scale"] == 2.0)  # paired with the kept w 1
    assert both["graded_on"] == first["graded_on"]

    assert cli.main([*base[:-3], "--steps", "3", "--out", str(tmp_path / "out"), "--guidance-sweep", "4", "--add",
                     "--no-progress"]) == 2  # other settings: refused before any work


def _sweep(variants, success, chosen, episodes=4):
    """A sweep's result as `sweep_guidance` writes it: success[(w, row)] = (S, K, N) bools."""
    config = {"episodes_per_task": 1, "k": 1, "steps": 20, "seed": 0, "guidance": chosen, "split": "val"}
    rows = [{"scale": w, "row": row, "success": np.asarray(value).tolist()} for (w, row), value in success.items()]
    return {"config": config, "variants": variants, "chosen": chosen, "rows": rows,
            "episodes": [{"task": "reach_target", "seed": s} for s in range(episodes)]}


def test_two_sweeps_pair_clip_by_clip_per_shared_variant_and_at_their_chosen_scales():
    ones, zeros, half = np.ones((1, 1, 4), bool), np.zeros((3, 1, 4), bool), np.array([[[1, 1, 0, 0]]], bool)
    a = _sweep(["none"], {(1.0, "none"): ones, (2.0, "none"): half, (2.0, ALL): half}, chosen=1.0)
    b = _sweep(["none", "dynamic"], {(1.0, "none"): zeros, (2.0, "none"): zeros, (2.0, ALL): zeros}, chosen=2.0)
    pairs = pair_sweeps(a, b)
    scales = [(p["scale_a"], p["scale_b"], p["row"]) for p in pairs]  # no pooled row: b pools other variants
    assert scales == [(1.0, 1.0, "none"), (2.0, 2.0, "none"), (1.0, 2.0, "none")]
    assert pairs[0]["difference"] == 1.0 and pairs[0]["ci95"] == [1.0, 1.0]  # every episode won, whatever the draw
    assert pairs[1]["difference"] == 0.5 and pairs[1]["ci95"][0] < 0.5 < pairs[1]["ci95"][1]
    assert "| 1 / 2 (chosen) | none | 100% | 0% | +100.0 points [+100.0, +100.0] |" in pairs_markdown(pairs, "a", "b")
    with pytest.raises(ValueError, match="other episodes"):
        pair_sweeps(a, _sweep(["none"], {(1.0, "none"): zeros[..., :3]}, chosen=1.0, episodes=3))
