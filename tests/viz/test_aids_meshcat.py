"""AIDS in meshcat (viz/aids_meshcat.py): the page carries the candidate grippers, the colored triads, the lifted
keypoints and the arm animation, with the grasp candidates the pipeline sampled."""

import numpy as np
import pytest

from gem4d_lite.eval.aids_readout import best_ranked, grasp_candidates
from gem4d_lite.viz.aids_meshcat import ROOT, write_aids_html
from gem4d_lite.viz.aids_views import ACCEPTED_COLOR, FALLBACK_COLOR, MAX_CANDIDATES, gripper_wireframe, lift_keypoints
from gem4d_lite.viz.meshcat_scene import (command_objects, command_transforms, geometry_attribute, scene_commands,
                                          shared_visualizer)
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.robot_description import ArmDimensions


def full(path: str) -> str:
    return f"/meshcat/{path}"


@pytest.fixture(scope="module")
def page(episode, tight, replay_states, tmp_path_factory):
    path = write_aids_html(episode, tight["result"], tmp_path_factory.mktemp("meshcat") / "aids.html",
                                      replay_states=replay_states)
    yield scene_commands(path.read_text(encoding="utf-8"))
    shared_visualizer()[ROOT].delete()  # leave the shared visualizer as other tests expect it


def test_page_has_the_candidate_grippers_and_the_chosen_one(page, tight):
    objs, poses = command_objects(page), command_transforms(page)
    result = tight["result"]
    candidates = grasp_candidates(result)
    assert candidates is result.grasp_candidates and len(candidates) == result.num_grasp_candidates  # the pipeline's
    ranked = best_ranked(candidates, result, limit=MAX_CANDIDATES)
    assert ranked[0] == result.grasp.index  # the chosen grasp is the best-ranked candidate
    drawn = sorted(p for p in objs if p.startswith(full(f"{ROOT}/grasps/candidate_")))
    assert len(drawn) == len(ranked) == min(MAX_CANDIDATES, len(candidates)) > 0
    for rank, i in enumerate(ranked):
        wire = geometry_attribute(objs[full(f"{ROOT}/grasps/candidate_{rank:02d}")], "position")
        np.testing.assert_allclose(wire, gripper_wireframe(candidates.poses[i], candidates.widths[i]), atol=1e-6)
    grasp = result.grasp
    for part in ("left_finger", "right_finger", "palm"):
        assert objs[full(f"{ROOT}/grasps/chosen/{part}")]["geometries"][0]["type"] == "BoxGeometry"
    # the two fingers sit on either side of the chosen grasp center, along its closing (y) axis
    left, right = (poses[full(f"{ROOT}/grasps/chosen/{p}")][:3, 3] for p in ("left_finger", "right_finger"))
    np.testing.assert_allclose(np.linalg.norm(left - right), grasp.width + ArmDimensions().finger_thickness, atol=1e-9)
    np.testing.assert_allclose(abs((right - left) @ grasp.pose[:3, 1]), np.linalg.norm(right - left), atol=1e-9)


def test_page_has_one_triad_per_frame_in_the_source_color(page, tight, episode):
    objs, poses = command_objects(page), command_transforms(page)
    result = tight["result"]
    sources = result.recovered.source
    assert "fallback" in sources and "registration" in sources
    for t in range(episode.num_frames):
        path = full(f"{ROOT}/trajectory/frame_{t:03d}")
        np.testing.assert_allclose(poses[path], result.trajectory[t], atol=1e-9)
        colors = geometry_attribute(objs[path], "color")
        expected = np.array(FALLBACK_COLOR if sources[t] != "registration" else ACCEPTED_COLOR)
        np.testing.assert_allclose(colors[-1], expected, atol=1e-6)  # the approach axis: the full color
    path_points = geometry_attribute(objs[full(f"{ROOT}/trajectory/path")], "position")
    np.testing.assert_allclose(path_points, result.trajectory[:, :3, 3], atol=1e-6)


def test_page_has_the_lifted_keypoints(page, tight, episode):
    objs = command_objects(page)
    result = tight["result"]
    for t, uv in enumerate(result.gate.keypoints):
        expected = lift_keypoints(uv, episode.depth[t], episode.K, result.world_T_cam[t])
        path = full(f"{ROOT}/ee_keypoints/frame_{t:03d}")
        if len(expected):
            np.testing.assert_allclose(geometry_attribute(objs[path], "position"), expected, atol=1e-5)
        else:
            assert path not in objs


def test_page_animates_the_arm_replaying_the_actions(page, replay_states):
    (animation,) = [c for c in page if c["type"] == "set_animation"]
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in animation["animations"]}
    arm = default_arm()
    poses = arm.link_poses(np.stack([s.joints for s in replay_states]), np.array([s.gripper for s in replay_states]))
    for link in arm.link_meshes:
        keys = clips[full(f"{ROOT}/arm/{link}")][".position"]
        assert [k["time"] for k in keys] == list(range(len(replay_states)))
        np.testing.assert_allclose([k["value"] for k in keys], poses[link][:, :3, 3], atol=1e-9)
    block = [p for p in clips if p.startswith(full(f"{ROOT}/objects/"))]
    assert block, "the blocks move with the replay"
    held = replay_states[-1].held
    lifted = np.array([k["value"] for k in clips[full(f"{ROOT}/objects/{held}")][".position"]])
    assert lifted[-1][2] - lifted[0][2] > 0.05  # the picked block goes up in the replay
