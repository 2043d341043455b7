"""AIDS end to end on world episodes: the failure statuses for bad input (its evaluation and replay: tests/eval)."""

import numpy as np
import pytest

from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS


@pytest.fixture(scope="module")
def held_out():
    """Two held-out test episodes per task (not used anywhere for tuning)."""
    return {task: [make_episode(task, SEED_START["test"] + 300 + i) for i in range(2)] for task in TASKS}


def _run(ep, rgb=None, instruction=None, world_T_cam0=None):
    return extract_actions(ep.rgb if rgb is None else rgb, ep.depth, ep.K,
                           ep.world_T_cam[0] if world_T_cam0 is None else world_T_cam0,
                           instruction or ep.instruction, ep.joints[0])


def test_absent_color_fails_at_grounding_with_the_reason(held_out):
    ep = held_out["pick_up_block"][0]
    present = {n.split("_")[0] for n in ep.object_poses if n.endswith("_block")}
    absent = next(c for c in ("red", "green", "blue", "yellow") if c not in present)
    result = _run(ep, instruction=f"pick up the {absent} block")
    assert result.status == "failed" and result.stage == "grounding" and absent in result.reason


def test_no_end_effector_in_view_fails_at_grounding(held_out):
    ep = held_out["reach_target"][0]
    rgb = ep.rgb.copy()
    rgb[ep.instance == ep.instance_names.index("gripper")] = (150, 150, 150)
    result = _run(ep, rgb=rgb)
    assert result.status == "failed" and result.stage == "grounding" and "end effector" in result.reason


def test_every_keypoint_lost_is_a_failure_not_a_silent_success(held_out):
    ep = held_out["reach_target"][0]
    rgb = ep.rgb.copy()
    rgb[1:] = 128
    result = _run(ep, rgb=rgb)
    assert result.status == "failed" and "lost" in result.reason


def test_nan_frames(held_out):
    ep = held_out["reach_target"][1]
    rgb = ep.rgb.astype(np.float32) / 255
    rgb[4] = np.nan
    result = _run(ep, rgb=rgb)
    assert any("frame 4 is not finite" in e for e in result.events)
    assert result.status == "ok" and result.recovered.source[4] == "fallback"
    rgb[0] = np.nan
    result = _run(ep, rgb=rgb)
    assert result.status == "failed" and "frame 0" in result.reason


def test_unreachable_grasp_is_reported(held_out):
    ep = held_out["pick_up_block"][1]
    far = ep.world_T_cam[0].copy()
    far[1, 3] -= 1.2  # a wrong calibration puts the whole scene 1.2 m out of reach
    result = _run(ep, world_T_cam0=far)
    assert result.status == "failed" and result.stage in ("IK", "camera motion", "grounding")
    assert result.reason
    if result.stage == "IK":
        assert "unreachable" in result.reason and result.ik.unreachable_frames


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="rgb must be"):
        extract_actions(np.zeros((3, 8, 8)), np.zeros((3, 8, 8)), np.eye(3), np.eye(4), "reach the red target",
                        np.zeros(6))
