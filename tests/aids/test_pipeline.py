"""AIDS end to end on world episodes, and the failure statuses for bad input."""

import numpy as np
import pytest

from gem4d_lite.aids.evaluate import run_on_episode
from gem4d_lite.aids.pipeline import extract_actions, replay_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS, TaskSpec


@pytest.fixture(scope="module")
def held_out():
    """Two held-out test episodes per task (not used anywhere for tuning)."""
    return {task: [make_episode(task, SEED_START["test"] + 300 + i) for i in range(2)] for task in TASKS}


def test_aids_on_true_videos_succeeds_and_tracks_the_ee(held_out):
    successes, errors = [], []
    for task, episodes in held_out.items():
        for ep in episodes:
            report = run_on_episode(ep)
            successes.append(report.success)
            errors.append(np.nanmedian(report.translation_error))
            assert report.status == "ok", (task, report.reason)
    assert np.mean(successes) >= 0.75  # 8 episodes; the full measurement is in results/aids_table.md
    assert np.median(errors) < 0.01  # meters


def test_replay_of_extracted_actions_moves_the_named_block(held_out):
    ep = held_out["pick_up_block"][0]
    report = run_on_episode(ep, keep_result=True)
    spec = TaskSpec(ep.task, ep.instruction, ep.task_objects)
    ok, states = replay_actions(report.result, ep.layout(), spec, ep.joints[0], ep.gripper[0])
    assert ok == report.success
    assert states[-1].held in (ep.task_objects["block"], None)
    # a different block was not disturbed
    others = [n for n in ep.object_poses if n != ep.task_objects["block"] and n.endswith("_block")]
    for name in others:
        assert np.allclose(states[-1].object_poses[name], ep.object_poses[name][0])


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


def test_estimator_depth_source_uses_the_given_depth_function():
    from gem4d_lite.aids.config import AIDSConfig
    from gem4d_lite.aids.evaluate import run_on_episode
    from gem4d_lite.tiny_data import sample_path
    from gem4d_lite.world.episode import load_episode

    episode = load_episode(sample_path("reach_target"))
    config = AIDSConfig(depth_source="estimator")
    with pytest.raises(ValueError, match="depth_fn"):
        run_on_episode(episode, config)
    with pytest.raises(ValueError, match="shape"):
        run_on_episode(episode, config, depth_fn=lambda frames: np.ones((2, 2)))
    seen = []

    def true_depth(frames):
        seen.append(frames.shape)
        return episode.depth

    # fed the true depth through the estimator path, AIDS gives the same report as depth_source="true"
    via_fn = run_on_episode(episode, config, depth_fn=true_depth)
    direct = run_on_episode(episode, AIDSConfig())
    assert seen == [episode.rgb.shape]
    assert via_fn.success == direct.success
    np.testing.assert_allclose(via_fn.translation_error, direct.translation_error)


def test_shipped_depth_estimator_drives_aids():
    from gem4d_lite.aids.config import AIDSConfig
    from gem4d_lite.aids.evaluate import run_on_episode
    from gem4d_lite.checkpoints.loaders import depth_function
    from gem4d_lite.metrics.depth import depth_metrics
    from gem4d_lite.tiny_data import sample_path
    from gem4d_lite.world.episode import load_episode

    episode = load_episode(sample_path("pick_up_block"))
    estimate = depth_function()
    depth = estimate(episode.rgb)
    assert depth.shape == episode.depth.shape and depth.dtype == np.float32
    assert depth_metrics(depth[0], episode.depth[0])["abs_rel"] < 0.03  # held-out AbsRel is 0.012
    report = run_on_episode(episode, AIDSConfig(depth_source="estimator"), depth_fn=estimate)
    # measured on the 4 sample episodes with the shipped estimator (AbsRel 0.010-0.013 on their frame 0):
    # reach and slide succeed; pick up (this one) and put in bin fail at the grasp, the block's cloud
    # looking wider than the open jaws (edge pixels smeared along the viewing rays).
    # Whatever the outcome, a failed extraction must say why, never fail silently.
    if report.status != "ok":
        assert report.reason
    assert np.isfinite(report.translation_error).any()  # the EE was located in the frames it saw
