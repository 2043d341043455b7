"""The closed loop on a held-out episode: rollout -> estimated depth -> AIDS -> replay, and `gem4d-lite demo`."""

import json

import numpy as np
import pytest
import torch

from gem4d_lite import cli
from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.checkpoints.loaders import depth_function, load_vae, load_world_model, world_model_stem
from gem4d_lite.eval.closed_loop import closed_loop
from gem4d_lite.viz.closed_loop_views import summary_rows

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def world_model():
    video, config, _ = load_world_model(world_model_stem("none", 0))
    return video, load_vae(), config.tokenizer()


def test_aids_sees_the_rollout_and_estimated_depth_while_the_truth_grades_it(episodes_by_task, world_model):
    episode = episodes_by_task["reach_target"]
    video, vae, tokenizer = world_model
    calls = []
    estimator = depth_function()

    def depth_fn(frames):
        calls.append(frames.copy())
        return estimator(frames)

    run = closed_loop(episode, video, vae, tokenizer, depth_fn, noise_seed=3, steps=4)
    assert np.array_equal(run.generated[0], episode.rgb[0])  # the rollout starts from the true I_0
    assert not np.array_equal(run.generated[1:], episode.rgb[1:])  # and the rest is generated
    assert len(calls) == 1 and np.array_equal(calls[0], run.generated)  # depth of the generated frames only
    assert run.depth.shape == episode.depth.shape and (run.depth > 0).all()
    summary = run.summary()
    assert summary["task"] == "reach_target" and isinstance(summary["success"], bool)
    assert summary["rollout"]["psnr_db"] > 10 and 0 <= summary["rollout"]["tracking_delta_avg"] <= 1
    assert len(run.report.translation_error) == episode.num_frames  # graded against the expert's EE path
    table = summary_rows({"none": run})
    assert table.count("\n") == 3 and "| none |" in table and ("success" in table or "failure" in table)
    again = closed_loop(episode, video, vae, tokenizer, estimator, noise_seed=3, steps=4)
    assert np.array_equal(again.generated, run.generated)  # same noise seed, same rollout


def test_a_guided_closed_loop_rolls_out_with_that_guidance(episodes_by_task, world_model):
    from gem4d_lite.data.clips import clips_from_episodes
    from gem4d_lite.eval.competence import generate_clips_4d
    from gem4d_lite.models.world_model import Guidance

    episode = episodes_by_task["reach_target"]
    video, vae, tokenizer = world_model
    guided = closed_loop(episode, video, vae, tokenizer, depth_function(), noise_seed=3, steps=4,
                         guidance=Guidance(2.0))
    plain = closed_loop(episode, video, vae, tokenizer, depth_function(), noise_seed=3, steps=4)
    expected, _ = generate_clips_4d(video, vae, tokenizer, clips_from_episodes([episode]), steps=4, noise_seeds=[3],
                                    guidance=Guidance(2.0))
    assert np.array_equal(guided.generated, expected[0]) and not np.array_equal(guided.generated, plain.generated)


def test_closed_loop_refuses_true_depth(episodes_by_task, world_model):
    video, vae, tokenizer = world_model
    with pytest.raises(ValueError, match="no true depth"):
        closed_loop(episodes_by_task["reach_target"], video, vae, tokenizer, depth_function(),
                    aids_config=AIDSConfig(depth_source="true"))


@pytest.mark.slow
def test_demo_writes_the_recording_the_scene_and_the_report(tmp_path, capsys):
    assert cli.main(["demo", "--task", "pick_up_block", "--variant", "none", "--out", str(tmp_path),
                     "--no-progress"]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["task"] == "pick_up_block" and report["variant"] == "none" and report["seed"] >= 2_000_000
    assert (tmp_path / "recording.rrd").stat().st_size > 50_000 and (tmp_path / "scene.html").stat().st_size > 50_000
    arrays = np.load(tmp_path / "rollout.npz")
    assert arrays["generated_rgb"].shape == arrays["true_rgb"].shape
    assert np.array_equal(arrays["generated_rgb"][0], arrays["true_rgb"][0])
    out = capsys.readouterr().out
    assert "replayed in the simulator: " + ("SUCCESS" if report["success"] else "FAILURE") in out


@pytest.mark.slow
def test_table2_counts_successes_per_task_with_the_true_video_rows(tmp_path):
    from gem4d_lite.eval.task_success import SuccessConfig, kept_rows, run_table2, table2_episodes
    from gem4d_lite.world.tasks import TASKS

    result = run_table2(tmp_path, SuccessConfig(episodes_per_task=1, k=2, steps=2), variants=("none",),
                        progress=False, max_seeds=1)
    rows = result["rows"]
    assert list(rows) == ["true video, true depth", "true video, estimated depth", "none"]
    assert np.array(rows["none"]["success"]).shape == (1, 2, len(TASKS))  # seeds x k x episodes
    for row in rows.values():
        assert set(row["per_seed"]) == {*TASKS, "all"}
        assert all(0.0 <= rate <= 1.0 for rates in row["per_seed"].values() for rate in rates)
    ceiling = rows["true video, true depth"]["per_seed"]["all"][0]
    assert ceiling >= 0.75  # AIDS on true frames with true depth (aids-eval: 100 % on 100 test episodes)
    assert "| none | 1 x 2 |" in (tmp_path / "table2.md").read_text()
    from gem4d_lite.checkpoints.io import read_header
    from gem4d_lite.checkpoints.loaders import checkpoint_dir
    from gem4d_lite.checkpoints.provenance import record_key

    graded_on = json.loads((tmp_path / "table2.json").read_text())["graded_on"]
    for stem in (checkpoint_dir() / n for n in ("world_none_s0", "vae", "depth_estimator")):
        assert graded_on[record_key(stem)] == read_header(stem)["weights_sha256"]
    again = run_table2(tmp_path, SuccessConfig(episodes_per_task=1, k=2, steps=2), variants=("none",),
                       progress=False, max_seeds=1, keep=True)  # every row holds: nothing is rolled out again
    assert again["kept_rows"] == sorted(rows) and again["rows"] == rows and again["seconds"] >= result["seconds"]
    assert json.loads((tmp_path / "table2.json").read_text())["graded_on"].items() >= graded_on.items()  # carried on
    episodes = table2_episodes(SuccessConfig(episodes_per_task=1))
    hashes = {name: row["checkpoints"] for name, row in rows.items()}
    assert sorted(kept_rows(tmp_path / "table2.json", SuccessConfig(episodes_per_task=1, k=2, steps=2), episodes,
                            hashes)) == sorted(rows)
    other_k = SuccessConfig(episodes_per_task=1, k=1, steps=2)
    assert kept_rows(tmp_path / "table2.json", other_k, episodes, hashes) == {}  # another k: no row holds
    retrained = {**hashes, "none": ["another model"]}  # a changed checkpoint: its row alone is redone
    assert sorted(kept_rows(tmp_path / "table2.json", SuccessConfig(episodes_per_task=1, k=2, steps=2), episodes,
                            retrained)) == sorted(set(rows) - {"none"})
