"""The instruction-swap test: another object of the instructed kind named, the color word only; each rollout sorted
by where its gripper went, against its own instruction and the other one of the pair."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model
from gem4d_lite.data.vocabulary import world_tokenizer
from gem4d_lite.eval.instruction_swap import (ANOTHER, NAMED, OTHER_NAMED, color_of, sort_rollout, swap_summary,
                                              swapped_instruction)
from gem4d_lite.eval.part_motion import true_centroids
from gem4d_lite.eval.target_choice import APPROACH_FRAMES, NONE, approach_frame, candidates, instructed_object
from gem4d_lite.studies.instruction_swap import instruction_swaps, swap_markdown, swap_model
from gem4d_lite.world.assets import FIXED_COLORS
from gem4d_lite.world.episode import make_episode

LIFT_AMONG_BLOCKS_SEED = 4  # a lift with two other blocks in the scene (as tests/eval/test_target_choice.py)


@pytest.fixture(scope="module")
def lift():
    return make_episode("pick_up_block", LIFT_AMONG_BLOCKS_SEED)


def test_the_swap_names_another_object_of_the_kind_by_its_color_only(lift):
    text, other = swapped_instruction(lift)
    instructed = instructed_object(lift)
    assert other in candidates(lift) and other != instructed
    assert text == lift.instruction.replace(color_of(instructed), color_of(other))
    assert text != lift.instruction and len(text.split()) == len(lift.instruction.split())
    world_tokenizer().encode([text])  # every word is one the models know
    assert swapped_instruction(lift) == (text, other)  # fixed per episode


def test_a_slide_swaps_its_block_and_keeps_its_target():
    for seed in range(40):
        slide = make_episode("slide_block_to_target", seed)
        swap = swapped_instruction(slide)
        if swap is not None:
            break
    else:
        pytest.fail("no slide among 40 seeds has a second block")
    text, other = swap
    assert other.endswith("_block")
    target = f"the {color_of(slide.task_objects['target'])} target"
    assert target in text and target in slide.instruction
    assert f"the {color_of(other)} block" in text


def test_a_scene_with_one_object_of_the_kind_has_no_swap(episodes_by_task):
    lonely = [e for e in episodes_by_task.values() if len(candidates(e)) == 1]
    assert lonely, "the fixture should hold a scene with one object of the instructed kind"
    assert all(swapped_instruction(e) is None for e in lonely)


def test_the_true_clip_follows_its_own_instruction_and_not_the_swap(lift):
    _, other = swapped_instruction(lift)
    instructed = instructed_object(lift)
    assert sort_rollout(lift.rgb, lift, named=instructed, other_named=other) == NAMED
    assert sort_rollout(lift.rgb, lift, named=other, other_named=instructed) == OTHER_NAMED  # the same object
    still = np.repeat(lift.rgb[:1], len(lift.rgb), axis=0)
    assert sort_rollout(still, lift, named=other, other_named=instructed) == NONE


def test_a_gripper_painted_over_the_swapped_block_follows_the_swap(lift):
    _, other = swapped_instruction(lift)
    third = [n for n in candidates(lift) if n not in (other, instructed_object(lift))]
    u, v = np.round(true_centroids(lift.instance[:1], lift.instance_names.index(other))[0]).astype(int)
    frames = lift.rgb.copy()
    frame = approach_frame(lift)
    magenta = np.round(np.array(FIXED_COLORS["gripper"]) * 255).astype(np.uint8)
    for f in range(frame - APPROACH_FRAMES + 1, frame + 1):
        frames[f, max(v - 6, 0):v + 6, max(u - 6, 0):u + 6] = magenta
    assert sort_rollout(frames, lift, named=other, other_named=instructed_object(lift)) == NAMED
    if third:
        assert sort_rollout(frames, lift, named=third[0], other_named=instructed_object(lift)) == ANOTHER


def test_the_summary_counts_sorts_and_pairs():
    original = [NAMED, NAMED, NAMED, NONE]
    swapped = [NAMED, OTHER_NAMED, ANOTHER, NONE]
    tasks = ["reach_target", "reach_target", "pick_up_block", "pick_up_block"]
    s = swap_summary(original, swapped, tasks)
    assert s["all"]["clips"] == 4
    assert s["all"]["original"] == {NAMED: 0.75, OTHER_NAMED: 0.0, ANOTHER: 0.0, NONE: 0.25}
    assert s["all"]["swapped"] == {NAMED: 0.25, OTHER_NAMED: 0.25, ANOTHER: 0.25, NONE: 0.25}
    assert s["all"]["both named"] == 0.25 and s["all"]["same object"] == 0.25
    assert s["reach_target"]["both named"] == 0.5 and s["reach_target"]["same object"] == 0.5
    assert s["pick_up_block"]["clips"] == 2 and s["pick_up_block"]["same object"] == 0.0


def test_a_shipped_model_runs_the_test(lift):
    checkpoints = checkpoint_dir()
    vae = load_vae(checkpoints / "vae")
    episodes = [lift, make_episode("put_block_in_bin", 0)]
    one = swap_model(checkpoints / "world_none_s0", episodes, vae, steps=2, progress=False)
    chosen = [e for e in episodes if swapped_instruction(e) is not None]
    _, config, _ = load_world_model(checkpoints / "world_none_s0")
    assert one["seeds"] == [e.seed for e in chosen] and config.instruction_dropout > 0 and one["guidance"] == "w 2"
    assert len(one["original"]) == len(one["swapped"]) == one["summary"]["all"]["clips"] == len(chosen)
    assert set(one["original"] + one["swapped"]) <= {NAMED, OTHER_NAMED, ANOTHER, NONE}
    table = swap_markdown({"none s0": one}, episodes=2, commands=[{"command": "gem4d-lite levers x"}])
    assert "**none s0** (w 2)" in table and table.rstrip().endswith("`gem4d-lite levers x`.")


def test_a_rerun_keeps_the_other_models_of_the_same_episodes(tmp_path, monkeypatch):
    import gem4d_lite.studies.instruction_swap as study

    fake = {"guidance": "w 2", "seeds": [1], "original": [NAMED], "swapped": [OTHER_NAMED],
            "summary": swap_summary([NAMED], [OTHER_NAMED], ["reach_target"])}
    monkeypatch.setattr(study, "swap_model", lambda stem, episodes, vae, progress=True: dict(fake))
    monkeypatch.setattr(study, "build_dataset", lambda *a, **k: None)
    monkeypatch.setattr(study, "open_dataset", lambda cache, split: [None] * 3)
    instruction_swaps({"a": "stem_a"}, 3, tmp_path, tmp_path, command="first")
    instruction_swaps({"b": "stem_b"}, 3, tmp_path, tmp_path, command="second")
    result = json.loads((tmp_path / "instruction_swap.json").read_text())
    assert list(result["models"]) == ["a", "b"]
    assert [c["command"] for c in result["commands"]] == ["first", "second"]
    instruction_swaps({"c": "stem_c"}, 2, tmp_path, tmp_path)  # other episodes: the earlier models are dropped
    assert list(json.loads((tmp_path / "instruction_swap.json").read_text())["models"]) == ["c"]
