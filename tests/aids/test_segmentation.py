"""Color segmentation and 3D grounding on rendered episodes, against the true instance ids.

Measured on 64 episodes (4 tasks x seeds 0-15, 576 frames) when the thresholds were set:
EE mask IoU median 1.00, min 0.985; acted-on object (block or target) median 1.00, 5th
percentile 0.97, min 0.60 (a block 90% hidden behind the gripper, 10 pixels left); place
object (bin / target disk) median 1.00, 5th percentile 0.99, min 0.79. The bounds below
leave margin for other seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.aids.config import SegmentationConfig
from gem4d_lite.aids.grounding import GroundingError, ground_scene, lift_mask
from gem4d_lite.aids.instruction import COLORS, parse_instruction
from gem4d_lite.aids.segmentation import color_mask, ee_mask, object_mask, prompted_mask
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.tiny_data import sample_path
from gem4d_lite.world.episode import load_episode, make_episode
from gem4d_lite.world.tasks import TASKS

CONFIG = SegmentationConfig()


@pytest.fixture(scope="module")
def episodes(episodes_by_task):
    """Three seeds per task: the shared seed-3 episodes, the shipped test-split samples and seed 1."""
    out = list(episodes_by_task.values())
    out += [load_episode(sample_path(task)) for task in TASKS]
    out += [make_episode(task, 1) for task in TASKS]
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def _object_args(name: str) -> tuple[str | None, str]:
    kind = name.rsplit("_", 1)[-1]
    return (None if kind == "bin" else name.split("_")[0]), kind


def _instance(episode, name: str, frame: int) -> np.ndarray:
    return episode.instance[frame] == episode.instance_names.index(name)


def test_ee_mask_matches_the_gripper_instance(episodes):
    scores = [iou(ee_mask(ep.rgb[f], CONFIG), _instance(ep, "gripper", f)) for ep in episodes for f in range(9)]
    assert np.median(scores) >= 0.98
    assert min(scores) >= 0.8, f"worst EE IoU {min(scores):.3f}"


@pytest.mark.parametrize("role", ["object", "place"])
def test_object_masks_match_their_instances(episodes, role):
    scores = []
    for ep in episodes:
        parsed = parse_instruction(ep.instruction)
        name = parsed.object_name if role == "object" else parsed.place_name
        if name is None:
            continue
        color, kind = _object_args(name)
        for f in range(ep.num_frames):
            truth = _instance(ep, name, f)
            if truth.sum() < CONFIG.min_pixels:  # hidden (e.g. the bin behind the arm, a block in the gripper)
                continue
            scores.append(iou(object_mask(ep.rgb[f], ep.depth[f], ep.K, ep.world_T_cam[f], color, kind, CONFIG), truth))
    assert len(scores) >= (90 if role == "object" else 40)
    assert np.median(scores) >= 0.95
    assert np.percentile(scores, 10) >= 0.85, f"10th percentile IoU {np.percentile(scores, 10):.3f}"


@pytest.fixture(scope="module")
def same_color_episode():
    """slide_block_to_target seed 0: a green block and a green target disk in the same scene."""
    episode = make_episode("slide_block_to_target", 0)
    assert {"green_block", "green_target"} <= set(episode.instance_names)
    return episode


def test_block_and_same_colored_target_are_told_apart(same_color_episode):
    ep = same_color_episode
    block_iou, target_iou, color_iou, leaks = [], [], [], []
    for f in range(ep.num_frames):
        block = object_mask(ep.rgb[f], ep.depth[f], ep.K, ep.world_T_cam[f], "green", "block", CONFIG)
        target = object_mask(ep.rgb[f], ep.depth[f], ep.K, ep.world_T_cam[f], "green", "target", CONFIG)
        true_block, true_target = _instance(ep, "green_block", f), _instance(ep, "green_target", f)
        block_iou.append(iou(block, true_block))
        target_iou.append(iou(target, true_target))
        color_iou.append(iou(color_mask(ep.rgb[f], "green", CONFIG), true_block))
        leaks.append((block & true_target).sum() + (target & true_block).sum())
        assert not (block & target).any()
    assert np.median(block_iou) >= 0.9 and np.median(target_iou) >= 0.9
    assert np.median(color_iou) < 0.6  # color alone cannot tell them apart
    assert sum(leaks) <= 2


def test_absent_color_gives_empty_masks(episodes):
    checked = 0
    for ep in episodes:
        present = {name.split("_")[0] for name in ep.instance_names}
        for color in set(COLORS) - present:
            for f in (0, ep.num_frames - 1):
                assert not color_mask(ep.rgb[f], color, CONFIG).any()
                for kind in ("block", "target"):
                    assert not object_mask(ep.rgb[f], ep.depth[f], ep.K, ep.world_T_cam[f], color, kind, CONFIG).any()
            checked += 1
    assert checked >= 4


def test_no_magenta_no_end_effector():
    gray = np.full((64, 64, 3), 128, dtype=np.uint8)
    assert not ee_mask(gray, CONFIG).any()
    assert not prompted_mask(gray, np.array([[32.0, 32.0]]), CONFIG).any()


def test_prompted_mask_follows_the_seed_points(episodes):
    ep = episodes[0]
    for f in range(ep.num_frames):
        truth = _instance(ep, "gripper", f)
        rows, cols = np.nonzero(truth)
        seeds = np.stack([cols, rows], -1)[:: max(1, len(rows) // 6)].astype(float)
        assert iou(prompted_mask(ep.rgb[f], seeds, CONFIG), ee_mask(ep.rgb[f], CONFIG)) >= 0.95
        far = np.array([[0.0, 0.0]]) if not truth[:8, :8].any() else np.array([[63.0, 63.0]])
        assert not prompted_mask(ep.rgb[f], far, CONFIG).any()
        assert not prompted_mask(ep.rgb[f], np.zeros((0, 2)), CONFIG).any()


def test_bad_input_raises():
    rgb = np.zeros((8, 8, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="unknown color"):
        color_mask(rgb, "purple", CONFIG)
    with pytest.raises(ValueError, match="uint8"):
        color_mask(rgb.astype(np.float32), "red", CONFIG)
    with pytest.raises(ValueError, match="unknown object kind"):
        object_mask(rgb, np.ones((8, 8)), np.eye(3), np.eye(4), "red", "cup", CONFIG)
    with pytest.raises(ValueError, match="same height and width"):
        object_mask(rgb, np.ones((4, 4)), np.eye(3), np.eye(4), "red", "block", CONFIG)


# ----------------------------------------------------------------------------- grounding


def test_lift_mask_matches_depth_to_points(episodes):
    ep = episodes[0]
    mask = _instance(ep, "gripper", 0)
    points = lift_mask(mask, ep.depth[0], ep.K, ep.world_T_cam[0])
    expected = depth_to_points(ep.depth[0], ep.K, ep.world_T_cam[0])[mask]
    np.testing.assert_allclose(points, expected, atol=1e-9)
    depth = ep.depth[0].astype(np.float64).copy()
    depth[mask] = np.nan  # invalid depth is skipped, not lifted
    assert lift_mask(mask, depth, ep.K, ep.world_T_cam[0]).shape == (0, 3)


def test_ground_scene_finds_the_named_objects(episodes):
    for ep in episodes:
        grounding = ground_scene(ep.rgb[0], ep.depth[0], ep.K, ep.world_T_cam[0], ep.instruction, CONFIG)
        assert grounding.ok, grounding.reasons
        assert grounding.require() is grounding
        assert grounding.instruction.task == ep.task
        target_truth = _instance(ep, grounding.target.name, 0)
        assert iou(grounding.target.mask, target_truth) >= 0.8
        assert iou(grounding.ee.mask, _instance(ep, "gripper", 0)) >= 0.8
        assert len(grounding.target.points) == grounding.target.mask.sum()
        assert (grounding.place is None) == (ep.task in ("reach_target", "pick_up_block"))
        if grounding.place is not None:
            assert grounding.place.name == grounding.instruction.place_name
            assert iou(grounding.place.mask, _instance(ep, grounding.place.name, 0)) >= 0.8


def test_ground_scene_reports_what_is_missing(episodes):
    ep = next(e for e in episodes if e.task == "pick_up_block")
    present = {name.split("_")[0] for name in ep.instance_names}
    absent = min(set(COLORS) - present)
    no_ee = ep.rgb[0].copy()
    no_ee[ee_mask(no_ee, CONFIG)] = 128  # paint the gripper gray
    grounding = ground_scene(no_ee, ep.depth[0], ep.K, ep.world_T_cam[0], f"pick up the {absent} block", CONFIG)
    assert not grounding.ok
    assert not grounding.target.found and not grounding.ee.found
    assert grounding.target.reason == f"no {absent} block in view"
    assert grounding.ee.reason == "no end effector found"
    assert grounding.target.centroid is None
    with pytest.raises(GroundingError) as err:
        grounding.require()
    assert err.value.reasons == [f"no {absent} block in view", "no end effector found"]
    with pytest.raises(ValueError, match="cannot parse"):
        ground_scene(ep.rgb[0], ep.depth[0], ep.K, ep.world_T_cam[0], "dance", CONFIG)
