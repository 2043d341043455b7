"""AIDS evaluated on world episodes (eval.aids_evaluate): success and pose errors against the truth, the
estimator's depth through depth_fn, and a faked frame scored against the frame it was faked from."""

import numpy as np
import pytest

from gem4d_lite.aids.faults import inject_fault
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS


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


def test_estimator_depth_source_uses_the_given_depth_function():
    from gem4d_lite.aids.config import AIDSConfig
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


def test_a_fake_frame_is_scored_against_its_source(episodes_by_task):
    """run_on_episode measures every frame, the collapsed one against the pose of the frame it was faked from."""
    ep = episodes_by_task["pick_up_block"]
    report = run_on_episode(ep, fault="collapse", fault_seed=3, keep_result=True)
    assert np.isfinite(report.translation_error).all() and np.isfinite(report.rotation_error).all()
    clip = inject_fault(ep.rgb, ep.depth, "collapse", rng=np.random.default_rng(3),
                        ee_masks=ep.instance == ep.instance_names.index("gripper"))
    t = int(np.nonzero(clip.source_frame < 0)[0][0])
    expected = np.linalg.norm(report.result.trajectory[t][:3, 3] - ep.world_T_ee[t][:3, 3])
    assert report.translation_error[t] == pytest.approx(expected)
