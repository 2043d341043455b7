"""Which object the gripper goes for: the instructed one on the true frames, a distractor where a rollout
puts the gripper over it, none where the gripper stands still."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.eval.part_motion import true_centroids
from gem4d_lite.eval.target_choice import (APPROACH_FRAMES, NONE, approach_frame, candidates, choice_of,
                                           instructed_object, went_for)
from gem4d_lite.eval.motion_grades import grade_motion, summarize
from gem4d_lite.world.assets import FIXED_COLORS
from gem4d_lite.world.episode import make_episode

LIFT_AMONG_BLOCKS_SEED = 4  # a lift with two other blocks in the scene


@pytest.fixture(scope="module")
def lift():
    return make_episode("pick_up_block", LIFT_AMONG_BLOCKS_SEED)


def test_the_true_frames_go_for_the_instructed_object_in_every_task(episodes_by_task):
    for episode in episodes_by_task.values():
        assert went_for(episode.rgb, episode) == instructed_object(episode), episode.task
        assert choice_of(episode.rgb, episode) == "instructed"


def test_the_approach_is_the_grasp_of_a_lift_and_the_last_frame_of_a_reach(episodes_by_task, lift):
    assert choice_of(lift.rgb, lift) == "instructed"
    reach = episodes_by_task["reach_target"]
    assert approach_frame(reach) == len(reach.rgb) - 1
    frame = approach_frame(lift)
    gripper = true_centroids(lift.instance, lift.instance_names.index("gripper"))
    block = true_centroids(lift.instance[:1], lift.instance_names.index(instructed_object(lift)))[0]
    assert 0 < frame < len(lift.rgb) - 1  # the lift goes on after the grasp
    assert np.linalg.norm(gripper[frame] - block) < 8.0


def test_the_candidates_are_the_objects_of_the_instructed_kind(episodes_by_task):
    for episode in episodes_by_task.values():
        kind = "target" if episode.task == "reach_target" else "block"
        assert instructed_object(episode) in candidates(episode)
        assert all(name.endswith(f"_{kind}") for name in candidates(episode))


def test_a_gripper_painted_over_another_block_goes_for_it(lift):
    distractors = [n for n in candidates(lift) if n != instructed_object(lift)]
    assert distractors, "the lift episode of the fixture should have another block"
    name = distractors[0]
    u, v = np.round(true_centroids(lift.instance[:1], lift.instance_names.index(name))[0]).astype(int)
    frames = lift.rgb.copy()
    frame = approach_frame(lift)
    magenta = np.round(np.array(FIXED_COLORS["gripper"]) * 255).astype(np.uint8)
    for f in range(frame - APPROACH_FRAMES + 1, frame + 1):  # larger than the true gripper
        frames[f, max(v - 6, 0):v + 6, max(u - 6, 0):u + 6] = magenta
    assert went_for(frames, lift) == name
    assert choice_of(frames, lift) == "other object"


def test_a_gripper_that_stands_still_reaches_no_object(lift):
    still = np.repeat(lift.rgb[:1], len(lift.rgb), axis=0)
    assert went_for(still, lift) == NONE


def test_the_lever_grades_count_the_choices(episodes_by_task):
    episodes = list(episodes_by_task.values())
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    on_truth, on_still = summarize(truth, truth), summarize(grade_motion(None, episodes), truth)
    assert on_truth["all"]["other_object"] == 0.0 and on_truth["all"]["reached_none"] == 0.0
    assert on_still["all"]["reached_none"] == 1.0  # zero motion reaches nothing
