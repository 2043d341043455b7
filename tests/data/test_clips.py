"""The per-clip arrays of an episode: the motion masks and the gripper's pixels agree with its instance ids."""

import numpy as np
import pytest

from gem4d_lite.data.clips import clip_arrays, clips_from_episodes, stack_clips


def test_masks_split_the_moving_pixels_into_objects_arm_and_gripper(episodes_by_task):
    episode = episodes_by_task["pick_up_block"]
    arrays = clip_arrays(episode)
    names = list(episode.instance_names)
    gripper = episode.instance == names.index("gripper")
    arm = episode.instance == names.index("arm")
    assert np.array_equal(arrays["gripper"], gripper) and gripper.any(axis=(1, 2)).all()  # seen in every frame
    assert not (arrays["moved_objects"] & (gripper | arm)).any()
    assert arrays["moved_objects"].any()  # the picked block
    assert np.array_equal(arrays["moving"], arrays["moved_objects"] | gripper | arm)  # the arm moves in a pick


def test_clips_stack_the_gripper_mask_of_every_episode(episodes_by_task):
    episodes = [episodes_by_task[task] for task in sorted(episodes_by_task)]
    clips = clips_from_episodes(episodes)
    assert clips.gripper.shape == clips.moving.shape and clips.gripper.dtype == bool
    assert all(np.array_equal(clips.gripper[i], clip_arrays(e)["gripper"]) for i, e in enumerate(episodes))


def test_clips_read_one_episode_at_a_time_are_the_stack_of_every_episodes_arrays(episodes_by_task):
    episodes = [episodes_by_task[task] for task in sorted(episodes_by_task)]  # instructions of different lengths
    clips = stack_clips(iter(episodes), len(episodes))
    per_clip = [clip_arrays(e) for e in episodes]
    for name in per_clip[0]:
        expected = np.stack([c[name] for c in per_clip])
        assert getattr(clips, name).dtype == expected.dtype and np.array_equal(getattr(clips, name), expected), name
    assert len({len(s) for s in clips.instructions}) > 1  # the widest one sets the width, none is cut
    assert list(clips.instructions) == [e.instruction for e in episodes]
    with pytest.raises(ValueError, match="asked for 5 episodes and got 4"):
        stack_clips(iter(episodes), 5)
    with pytest.raises(ValueError, match="at least one"):
        stack_clips(iter(episodes), 0)
