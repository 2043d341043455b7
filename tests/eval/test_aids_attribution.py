"""The attribution table's swaps change what they claim to, and nothing else."""

import json

import numpy as np
import pytest

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.pipeline import GivenStages
from gem4d_lite.eval.aids_attribution import ROWS, run_attribution, swaps, true_gripper, true_object_stages
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.world.episode import make_episode


@pytest.fixture(scope="module")
def pick():
    return make_episode("pick_up_block", 21)


def test_true_depth_swap_equals_aids_run_with_true_depth(pick):
    swap = swaps(pick)[ROWS[1]]
    swapped = run_on_episode(pick, swap.config, depth_fn=lambda f: np.zeros_like(pick.depth), given=swap.given)
    plain = run_on_episode(pick, AIDSConfig(depth_source="true", camera_source="estimated"))
    assert swap.config.depth_source == "true" and swap.config.camera_source == "estimated"
    np.testing.assert_array_equal(swapped.translation_error, plain.translation_error)
    assert swapped.success == plain.success


def test_camera_swap_hands_aids_the_true_camera(pick):
    swap = swaps(pick)[ROWS[2]]
    report = run_on_episode(pick, swap.config, depth_fn=lambda f: pick.depth, given=swap.given, keep_result=True)
    np.testing.assert_allclose(report.result.world_T_cam, pick.world_T_cam)


def test_ee_object_and_gripper_swaps_replace_exactly_their_stage(pick):
    objects = true_object_stages(pick)
    given = GivenStages(world_T_ee=pick.world_T_ee, grasp=objects.grasp, object_center=objects.object_center,
                        gripper=true_gripper(pick))
    report = run_on_episode(pick, AIDSConfig(), given=given, keep_result=True)
    result = report.result
    assert np.nanmax(report.translation_error) < 1e-9  # the trajectory is the truth
    np.testing.assert_allclose(result.grasp.pose, objects.grasp)
    labels = result.waypoints.labels
    grasp_waypoint = result.waypoints.world_T_ee[labels.index("grasp")]
    np.testing.assert_allclose(grasp_waypoint, objects.grasp)
    for i, label in enumerate(labels):
        if label.startswith("frame ") and "(" not in label and i > 0:
            assert result.waypoints.gripper[i] == given.gripper[int(label.split()[1])]
    assert report.success


def test_object_swap_is_empty_where_the_task_uses_no_object_pose():
    reach = make_episode("reach_target", 22)
    assert true_object_stages(reach) == GivenStages()


def test_attribution_rows_on_true_depth_agree(pick):
    """With the true depth as the 'estimate', the first row and the true-depth row are the same run."""
    result = run_attribution([pick], lambda frames: pick.depth, progress=False)
    outcome = result["outcomes"][0]
    assert outcome[ROWS[0]] == outcome[ROWS[1]]
    assert outcome[ROWS[-1]]  # everything true: the expert's own grasp and trajectory succeed
    assert set(result["rows"]) == set(ROWS)
    assert 0.0 <= result["ee_pose"]["all"]["registration_accepted_share"] <= 1.0


def test_cli_rejects_bad_attribution_arguments(capsys):
    from gem4d_lite.cli import main

    assert main(["aids-attribution", "--episodes", "0", "--out", "unused_out"]) == 2
    assert "--episodes" in capsys.readouterr().err
    assert main(["aids-attribution", "--split", "train"]) == 2
    assert main(["aids-attribution", "--guidance", "nan", "--out", "unused_out"]) == 2
    assert main(["aids-attribution", "--checkpoints", "no_such_folder", "--out", "unused_out"]) == 2
    assert "--checkpoints" in capsys.readouterr().err


def test_cli_samples_the_rollouts_from_its_folder_at_its_guidance(tmp_path, monkeypatch):
    import gem4d_lite.checkpoints.loaders as loaders
    import gem4d_lite.eval.aids_attribution as attribution
    from gem4d_lite.cli import main

    asked = {}
    monkeypatch.setattr(loaders, "depth_function", lambda: "depth")
    monkeypatch.setattr(attribution, "attribution_episodes", lambda split, count: [])
    monkeypatch.setattr(attribution, "run_attribution", lambda episodes, depth_fn: {"rows": {}})
    monkeypatch.setattr(attribution, "markdown", lambda result, split, count, command, seconds: command + "\n")
    monkeypatch.setattr(attribution, "rollout_markdown", lambda rollouts, count: "")
    monkeypatch.setattr(attribution, "rollout_attribution",
                        lambda episodes, stem, depth_fn, guidance: asked.update(stem=stem, guidance=guidance) or {})
    (tmp_path / "rebuild").mkdir()
    assert main(["aids-attribution", "--rollout-episodes", "1", "--checkpoints", str(tmp_path / "rebuild"),
                 "--guidance", "5", "--out", str(tmp_path / "out")]) == 0
    assert asked == {"stem": tmp_path / "rebuild" / "world_dynamic_s0", "guidance": 5.0}
    written = json.loads((tmp_path / "out" / "aids_attribution.json").read_text())
    assert written["command"].endswith(f"--guidance 5.0 --checkpoints {tmp_path / 'rebuild'}")


def test_rollout_attribution_reports_the_ee_pose_of_aids_on_the_rollout(pick):
    from gem4d_lite.checkpoints.loaders import checkpoint_dir, depth_function
    from gem4d_lite.eval.aids_attribution import rollout_attribution, rollout_markdown

    result = rollout_attribution([pick], checkpoint_dir() / "world_none_s0", depth_function(), steps=2,
                                 progress=False)
    stats = result["ee_pose"]
    assert set(stats) == {"pick_up_block", "all"} and stats["all"] == stats["pick_up_block"]
    assert stats["all"]["frames"] == len(pick.rgb)  # every frame of the rollout is scored against the truth
    assert 0.0 <= stats["all"]["registration_accepted_share_after_frame0"] <= 1.0
    assert stats["all"]["median_translation_error_m"] > 0
    text = rollout_markdown(result, per_task=1)
    assert "EE pose of AIDS on the rollouts" in text and f"| pick_up_block | {len(pick.rgb)} |" in text
