"""The tracker-free part follower: colored squares with known paths, and the true episodes."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.eval.part_motion import closest_approach_px, follow_part, part_errors, path_progress, true_centroids
from gem4d_lite.tiny_data import sample_path
from gem4d_lite.world.assets import FIXED_COLORS, PALETTE
from gem4d_lite.world.episode import load_episode

GRAY = (120, 120, 120)


def _frames(squares: list[list[tuple[tuple[float, float, float], int, int]]]) -> np.ndarray:
    """One 32 x 32 gray frame per list of (color in [0, 1], u, v) 3 x 3 squares centered at (u, v)."""
    frames = np.full((len(squares), 32, 32, 3), GRAY, np.uint8)
    for f, items in enumerate(squares):
        for color, u, v in items:
            frames[f, v - 1 : v + 2, u - 1 : u + 2] = np.round(np.array(color) * 255)
    return frames


def test_the_gripper_is_followed_wherever_it_jumps():
    path = [(5, 5), (10, 6), (28, 20), (4, 28)]  # a 24 px jump between frames 1 and 2
    frames = _frames([[(FIXED_COLORS["gripper"], u, v)] for u, v in path])
    followed = follow_part(frames, "gripper", np.array(path[0], float), max_jump_px=None)
    assert np.allclose(followed, path)


def test_a_block_is_the_nearest_component_of_its_color_and_is_lost_when_it_jumps_too_far():
    red = PALETTE["red"]
    # a red target disk sits still at (25, 25) while the red block moves 2 px per frame from (5, 5)
    frames = _frames([[(red, 5 + 2 * f, 5), (red, 25, 25)] for f in range(4)])
    followed = follow_part(frames, "red", np.array([5.0, 5.0]), max_jump_px=6)
    assert np.allclose(followed, [(5 + 2 * f, 5) for f in range(4)])
    far = _frames([[(red, 5, 5)], [(red, 25, 25)], [(red, 25, 25)]])
    lost = follow_part(far, "red", np.array([5.0, 5.0]), max_jump_px=6)
    assert np.isnan(lost[1:]).all()  # the only red component is 28 px away: lost, search stays at (5, 5)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=r"\(F, H, W, 3\)"):
        follow_part(np.zeros((4, 32, 32)), "red", np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        follow_part(np.zeros((2, 32, 32, 3), np.uint8), "red", np.array([np.nan, 1.0]))


def test_on_true_frames_the_follower_matches_the_instance_masks_and_beats_zero_motion():
    episode = load_episode(sample_path("put_block_in_bin"))
    on_truth, floor = part_errors(episode.rgb, episode), part_errors(None, episode)
    assert set(on_truth) == {"gripper", "object"}
    for part in on_truth:
        assert on_truth[part]["found"] == 1.0
        assert on_truth[part]["error_px"] < 0.5  # the color mask and the instance mask agree
        assert floor[part]["error_px"] > 3.0  # both move in this task: standing still is wrong
    gripper = true_centroids(episode.instance, episode.instance_names.index("gripper"))
    assert floor["gripper"]["error_px"] == pytest.approx(np.linalg.norm(gripper[1:] - gripper[0], axis=-1).mean())
    for part in on_truth:  # the true video arrives, zero motion stands still
        assert on_truth[part]["progress"] == pytest.approx(1.0, abs=0.05)
        assert floor[part]["progress"] == 0.0


def test_path_progress_projects_on_the_true_path():
    truth = np.array([[10.0, 10.0], [14.0, 10.0], [20.0, 10.0]])  # 10 px to the right
    assert path_progress(np.array([[10.0, 10], [11, 10], [15.0, 13.0]]), truth) == pytest.approx(0.5)
    assert path_progress(np.array([[10.0, 10], [9, 10], [5.0, 10.0]]), truth) == pytest.approx(-0.5)
    assert np.isnan(path_progress(np.array([[10.0, 10], [11, 10], [np.nan, np.nan]]), truth))  # lost at the end
    assert np.isnan(path_progress(truth, np.array([[10.0, 10], [10.5, 10], [11.0, 10.0]])))  # under 2 px: no path


def test_the_true_gripper_reaches_the_block_and_a_still_video_does_not():
    for task in ("pick_up_block", "slide_block_to_target"):
        episode = load_episode(sample_path(task))
        names = episode.instance_names
        gripper = true_centroids(episode.instance, names.index("gripper"))
        block = true_centroids(episode.instance, names.index(episode.task_objects["block"]))
        start = float(np.linalg.norm(gripper[0] - block[0]))
        assert closest_approach_px(episode.rgb, episode) < 8.0 < start  # the expert comes in contact
        assert closest_approach_px(None, episode) == pytest.approx(start)  # zero motion: frame 0's distance
        still = np.repeat(episode.rgb[:1], len(episode.rgb), axis=0)
        assert closest_approach_px(still, episode) == pytest.approx(start, abs=0.5)
    reach = load_episode(sample_path("reach_target"))
    assert np.isnan(closest_approach_px(reach.rgb, reach))  # a reach moves no block
