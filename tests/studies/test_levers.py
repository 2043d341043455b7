"""The lever study's grading: the true video is its own ceiling, zero motion its floor, and the table reads them."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.eval.motion_grades import (MotionGrades, final_miss, grade_motion, grounding_slope, paired_progress,
                                          summarize)
from gem4d_lite.studies.levers import GUIDANCE, LEVERS, keep_earlier_levers, lever_name, levers_markdown


@pytest.fixture(scope="module")
def episodes(episodes_by_task):
    return list(episodes_by_task.values())


def test_true_frames_reach_the_ceiling_and_zero_motion_stays_at_the_floor(episodes):
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    still = grade_motion(None, episodes)
    on_truth, on_still = summarize(truth, truth), summarize(still, truth)
    assert on_truth["all"]["gripper_of_ceiling"] == pytest.approx(1.0)
    assert on_truth["all"]["gripper_final_error_px"] < 1.5  # the colour follower on the true frames
    assert on_still["all"]["gripper_progress"] == 0.0 and on_still["all"]["gripper_wrong_way"] == 0.0
    assert on_still["all"]["gripper_final_error_px"] > 3.0  # the gripper does travel in every task
    assert "object_progress" not in on_truth["reach_target"]  # a reach moves no block
    assert set(on_truth) == {"all", *(e.task for e in episodes)}


def test_a_video_whose_block_vanishes_counts_as_lost(episodes):
    frames = np.stack([e.rgb for e in episodes]).copy()
    frames[:, -1] = frames[:, 0, :1, :1]  # the last frame is one flat colour: nothing to follow
    grades = grade_motion(frames, episodes)
    summary = summarize(grades, grade_motion(np.stack([e.rgb for e in episodes]), episodes))
    assert summary["all"]["object_lost"] == 1.0
    assert np.isnan(grades.final_error_px).all()


def test_the_markdown_names_every_row_and_the_compute(episodes):
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    result = {"summaries": {"true video": summarize(truth, truth), "zero motion": summarize(grade_motion(None, episodes),
                                                                                         truth)},
              "step_costs_s": {"reference": 0.25, "width 224": 0.5, "8x8-pixel tokens": 1.4}, "steps": {"width 224": 1500},
              "episodes": len(episodes), "instruction_dropout": 0.1, "budget_steps": 3000,
              "commands": [{"command": "gem4d-lite levers", "minutes": 1.0}]}
    text = levers_markdown(result)
    assert "| true video | 1.00 | 1.00 |" in text and "| zero motion | 0.00 | 0.00 |" in text
    assert "width 224 500 ms (1500 steps)" in text and "`gem4d-lite levers` (1.0 min)" in text
    assert "8x8-pixel tokens" not in text  # a lever that was not run is not listed
    final = text.split("final-frame error")[1].split("\n\n")[1].splitlines()  # the per-task final error table
    by_row = {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in final[2:]}
    assert final[0] == "| row | " + " | ".join(sorted(e.task for e in episodes)) + " |"
    assert all(float(cell.rstrip(" |")) < 1.5 for cell in by_row["true video"])  # the truth ends where it should
    assert all(float(cell.rstrip(" |")) > 3.0 for cell in by_row["zero motion"])


def test_the_final_miss_splits_into_short_of_the_end_and_to_the_side():
    truth = np.array([[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]])  # 20 px to the right
    assert final_miss(truth, truth) == (0.0, 0.0)
    assert final_miss(np.array([[10.0, 10.0], [0, 0], [25.0, 13.0]]), truth) == pytest.approx((5.0, 3.0))
    assert final_miss(np.array([[10.0, 10.0], [0, 0], [34.0, 6.0]]), truth) == pytest.approx((-4.0, 4.0))  # past
    assert np.isnan(final_miss(np.array([[10.0, 10.0], [0, 0], [np.nan, np.nan]]), truth)).all()  # lost
    assert np.isnan(final_miss(truth, np.repeat(truth[:1], 3, axis=0))).all()  # no path to follow


def test_zero_motion_stops_a_whole_path_short_and_the_table_splits_the_miss(episodes):
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    still = grade_motion(None, episodes)
    has = np.isfinite(still.short_px[:, 0])
    assert has.any() and np.allclose(still.short_px[has, 0], still.final_error_px[has, 0])  # all of it along
    assert np.allclose(still.across_px[has, 0], 0.0, atol=1e-9)
    result = {"summaries": {"true video": summarize(truth, truth), "zero motion": summarize(still, truth)},
              "step_costs_s": {"reference": 0.25}, "steps": {}, "episodes": len(episodes),
              "instruction_dropout": 0.1, "budget_steps": 3000, "commands": []}
    table = levers_markdown(result).split("along its true path")[1].split("\n\n")[1].splitlines()
    assert table[0] == "| row | all | " + " | ".join(sorted(e.task for e in episodes)) + " |"
    assert table[3].startswith("| zero motion | ") and "/ 0.0 |" in table[3]


def test_the_grounding_slope_is_one_where_ends_follow_the_scene_and_zero_where_they_do_not():
    true_end = np.array([[10.0, 40.0], [30.0, 20.0], [50.0, 44.0], [20.0, 10.0]])
    assert grounding_slope(true_end, true_end) == pytest.approx(1.0)
    assert grounding_slope(np.repeat([[31.0, 29.0]], 4, axis=0), true_end) == pytest.approx(0.0)  # the usual place
    halfway = true_end.mean(0) + 0.5 * (true_end - true_end.mean(0)) + 7.0  # an offset does not count, a pull does
    assert grounding_slope(halfway, true_end) == pytest.approx(0.5)
    lost = true_end.copy()
    lost[0] = np.nan
    assert grounding_slope(lost, true_end) == pytest.approx(1.0)  # a lost clip is left out
    assert np.isnan(grounding_slope(true_end[:2], true_end[:2]))  # too few clips
    groups = np.array(["a", "a", "a", "b"])  # b's one clip is too few and left out; a is centered on its own mean
    assert grounding_slope(true_end + np.array([[0, 0]] * 3 + [[50, 50]]), true_end, groups) == pytest.approx(1.0)


def test_grades_keep_the_ends_and_the_summary_their_slope(episodes):
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    has = np.isfinite(truth.true_end_px[:, 0]).all(1)
    assert np.abs(truth.end_px[has, 0] - truth.true_end_px[has, 0]).max() < 3.0  # the follower on the true frames
    assert grounding_slope(truth.end_px[:, 0], truth.true_end_px[:, 0]) > 0.9
    n = 6  # one task, six clips: the gripper always ends at the same place
    true_end = np.stack([np.linspace(10, 50, n), np.linspace(30, 20, n)], 1)[:, None].repeat(2, 1)
    nan = np.full((n, 2), np.nan)
    grades = MotionGrades(np.full((n, 2), 0.5), nan, nan, nan, np.full((n, 2, 2), 30.0), true_end,
                          np.zeros((n, 2), bool), np.array(["instructed"] * n), np.array(["slide"] * n))
    summary = summarize(grades, grades)
    assert summary["slide"]["gripper_grounding"] == pytest.approx(0.0)
    assert summary["all"]["object_grounding"] == pytest.approx(0.0)


def test_lever_names_are_checkpoint_stems_and_the_guidance_sweep_includes_off():
    assert lever_name("8x8-pixel tokens") == "lever_8x8_pixel_tokens"
    assert len({lever_name(t) for t in LEVERS}) == len(LEVERS)
    assert any(g.scale == 1.0 for g in GUIDANCE.values())


def test_every_lever_is_a_valid_none_config_plus_loop_settings():
    from gem4d_lite.models.world_model_config import WorldModelConfig
    from gem4d_lite.studies.lever_list import LOOP_FIELDS, base_settings

    for title, change in LEVERS.items():
        config = WorldModelConfig(variant="none", **{**base_settings(),
                                                     **{k: v for k, v in change.items() if k not in LOOP_FIELDS}})
        assert all(getattr(config, k) == v for k, v in change.items() if k not in LOOP_FIELDS), title


def test_step_costs_are_one_measurement_per_architecture(monkeypatch):
    from gem4d_lite.studies import levers
    from gem4d_lite.studies.levers import step_costs

    calls = []

    def fake_seconds(objective, batch, steps):  # a cost that depends on the model's size only
        calls.append(objective.config.hidden)
        return objective.config.hidden / objective.config.patch ** 2

    monkeypatch.setattr(levers, "cpu_step_seconds", fake_seconds)
    costs = step_costs(list(LEVERS), rounds=2, steps=1)
    assert costs["recipe + dropout"] == costs["weight on every moving part"] == costs["reference"] == 160 / 16
    assert costs["width 224"] == 224 / 16 and costs["8x8-pixel tokens"] == 160 / 4
    assert len(calls) == 2 * 5  # five architectures (the instruction tokens' runs share one), two rounds


def test_a_new_architecture_is_measured_beside_the_base_step_and_kept_in_the_earlier_unit(monkeypatch):
    from gem4d_lite.studies import levers

    measured = {"reference": 0.25, "instruction tokens in attention": 0.30}  # this host: 1.2x the base step
    monkeypatch.setattr(levers, "step_costs", lambda titles, **_: {t: measured[t] for t in ["reference", *titles]})
    costs = levers.missing_step_costs(["block weight 5", "instruction tokens in attention"],
                                      {"reference": 0.5, "block weight 5": 0.5})
    assert costs == {"reference": 0.5, "block weight 5": 0.5, "instruction tokens in attention": pytest.approx(0.6)}
    assert levers.missing_step_costs(["instruction tokens in attention"], {}) == measured


def test_without_the_caches_copy_the_costs_come_from_the_earlier_result_then_the_validation_one(tmp_path):
    import json

    from gem4d_lite.studies.levers import sized_by

    assert sized_by(tmp_path, None) == {}
    (tmp_path / "levers.json").write_text(json.dumps({"step_costs_s": {"reference": 0.5}}))
    assert sized_by(tmp_path, None) == {"reference": 0.5}  # a first --split train run: the validation run's unit
    assert sized_by(tmp_path, {"step_costs_s": {"reference": 0.4}}) == {"reference": 0.4}


def test_a_second_run_keeps_the_rows_of_levers_it_does_not_rerun():
    earlier = {"steps": {"3000-step none s0 (no dropout)": 3000, "recipe + dropout": 3000, "width 224": 1824},
               "summaries": {"recipe + dropout, w 1": {"all": {"x": 1}}, "width 224, w 1": {"all": {"x": 2}},
                             "3000-step none s0 (no dropout), w 1": {"all": {"x": 0}}},
               "commands": [{"command": "gem4d-lite levers --only 'recipe + dropout'", "minutes": 5.6}]}
    summaries = {"3000-step none s0 (no dropout), w 1": {"all": {"x": 9}}, "width 224, w 1": {"all": {"x": 3}}}
    steps_of = {"3000-step none s0 (no dropout)": 3000, "width 224": 1824}
    commands = keep_earlier_levers(earlier, ["width 224"], summaries, steps_of)
    assert summaries["recipe + dropout, w 1"] == {"all": {"x": 1}}  # kept from the earlier run
    assert summaries["width 224, w 1"] == {"all": {"x": 3}}  # rerun: this run's grade, not the earlier one
    assert summaries["3000-step none s0 (no dropout), w 1"] == {"all": {"x": 9}}  # regraded every run
    assert steps_of["recipe + dropout"] == 3000 and commands == earlier["commands"]
    assert keep_earlier_levers(earlier, ["recipe + dropout", "width 224"], {}, {}) == []


def test_a_lever_costs_the_step_of_a_costed_architecture_and_a_new_architecture_is_measured():
    from gem4d_lite.studies.levers import known_architecture_costs

    costs = known_architecture_costs({"reference": 0.5, "width 224": 0.8, "instruction tokens in attention": 0.6},
                                     ["block weight 5", "3x the compute, EMA 0.999", "8x8-pixel tokens",
                                      "instruction tokens, 3x the compute, EMA 0.999"])
    assert costs["block weight 5"] == costs["3x the compute, EMA 0.999"] == 0.5 and costs["width 224"] == 0.8
    assert costs["instruction tokens, 3x the compute, EMA 0.999"] == 0.6  # the 1x lever's model
    assert "8x8-pixel tokens" not in costs  # its step is another model's: it must be measured


def test_train_levers_sizes_each_run_by_its_compute_and_passes_its_loop_settings(monkeypatch, tmp_path):
    from gem4d_lite.studies import levers

    runs = {}
    monkeypatch.setattr(levers, "ensure_data", lambda *a, **k: None)
    monkeypatch.setattr(levers, "link_checkpoints", lambda *a, **k: None)
    monkeypatch.setattr(levers, "train_world_model", lambda cache, out, variant, **kw: runs.setdefault(kw["name"], kw))
    data = "instruction tokens, 3x the compute, EMA 0.999, 4x the data"
    titles = ["width 224", "block weight 5", "3x the compute, EMA 0.999", data]
    costs = {"reference": 0.5, "width 224": 1.0, "block weight 5": 0.5, "3x the compute, EMA 0.999": 0.5, data: 0.6}
    levers.train_levers(tmp_path, tmp_path, titles, 3000, costs, progress=False, device="cuda")
    assert {kw["device"] for kw in runs.values()} == {"cuda"}  # the steps stay those the CPU costs set
    longer = runs[lever_name("3x the compute, EMA 0.999")]
    assert longer["steps"] == 9000 and longer["ema_decay"] == 0.999 and "compute" not in longer
    assert runs[lever_name("width 224")]["steps"] == 1500 and runs[lever_name("width 224")]["hidden"] == 224
    weight = runs[lever_name("block weight 5")]
    assert weight["object_weight"] == 5.0 and weight["ema_decay"] == levers.BASE_EMA_DECAY and weight["steps"] == 3000
    assert "train_episodes" not in weight  # the recipe's episodes
    more = runs[lever_name(data)]
    assert more["train_episodes"] == 4 * 1536 and more["steps"] == 7500 and "data" not in more


def test_a_lever_run_is_the_base_recipe_after_the_shipped_recipe_has_moved_on(monkeypatch, tmp_path):
    from gem4d_lite.studies import lever_list, levers

    runs = {}
    monkeypatch.setattr(lever_list, "WORLD_SETTINGS", {"instruction_tokens": True, "instruction_dropout": 0.1})
    monkeypatch.setattr(levers, "ensure_data", lambda *a, **k: None)
    monkeypatch.setattr(levers, "link_checkpoints", lambda *a, **k: None)
    monkeypatch.setattr(levers, "train_world_model", lambda cache, out, variant, **kw: runs.setdefault(kw["name"], kw))
    levers.train_levers(tmp_path, tmp_path, ["block weight 5", "instruction tokens in attention"], 3000,
                        {"reference": 0.5, "block weight 5": 0.5, "instruction tokens in attention": 0.6}, progress=False)
    levers.train_reference(tmp_path, tmp_path, 3000, progress=False)
    weight, tokens = runs[lever_name("block weight 5")], runs[lever_name("instruction tokens in attention")]
    reference = runs[levers.REFERENCE_NAME]
    assert weight["instruction_tokens"] is False and weight["instruction_dropout"] == levers.INSTRUCTION_DROPOUT
    assert tokens["instruction_tokens"] is True  # the lever's own change wins over the base
    assert reference["instruction_tokens"] is False and reference["instruction_dropout"] == 0.0
    assert reference["steps"] == 3000 and reference["ema_decay"] == levers.BASE_EMA_DECAY and reference["seed"] == 0


def test_earlier_rows_are_kept_only_when_the_reference_weights_are_the_same(tmp_path):
    import json

    from gem4d_lite.studies.levers import _earlier_result

    (tmp_path / "levers.json").write_text(json.dumps({"episodes": 64, "budget_steps": 3000, "reference_sha256": "a1",
                                                      "commands": []}))
    path = tmp_path / "levers.json"
    assert _earlier_result(path, 64, 3000, False, "a1")["reference_sha256"] == "a1"
    assert _earlier_result(path, 64, 3000, False, "b2") is None  # a retrained reference: every lever regraded
    assert _earlier_result(path, 32, 3000, False, "a1") is None
    assert _earlier_result(tmp_path / "levers_train.json", 64, 3000, False, "a1") is None  # none on that split yet


def test_the_markdown_names_a_longer_lever_and_the_sampler_rows(episodes):
    from gem4d_lite.studies.levers import SAMPLER_TITLE

    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    result = {"summaries": {"true video": summarize(truth, truth)},
              "step_costs_s": {"reference": 0.5, "3x the compute, EMA 0.999": 0.5},
              "steps": {"3x the compute, EMA 0.999": 9000, SAMPLER_TITLE: 3000},
              "episodes": len(episodes), "instruction_dropout": 0.1, "budget_steps": 3000,
              "commands": [{"command": "gem4d-lite levers", "minutes": 1.0}]}
    text = levers_markdown(result)
    assert "3x the compute, EMA 0.999 500 ms (9000 steps); 3x the compute, EMA 0.999 at 3 times that" in text
    assert "sampled with 10 and 40 Heun steps instead of 20" in text


def test_levers_list_names_every_lever_and_the_sampler_sweep(capsys):
    from gem4d_lite import cli
    from gem4d_lite.studies.levers import SAMPLER_TITLE, TEMPERATURE_TITLE

    assert cli.main(["levers", "--list"]) == 0
    out = capsys.readouterr().out
    assert all(f"{title}: " in out for title in LEVERS) and f"{SAMPLER_TITLE}: " in out and "(10, 40)" in out
    assert f"{TEMPERATURE_TITLE}: " in out and "(0.5, 0.0)" in out


def test_a_row_belongs_to_the_longest_title_it_starts_with():
    from gem4d_lite.studies.levers import REFERENCE_TITLE, TEMPERATURE_TITLE, row_title

    assert row_title("instruction tokens in attention, w 2") == "instruction tokens in attention"
    assert row_title("instruction tokens in attention, seed 1, w 2") == "instruction tokens in attention, seed 1"
    assert row_title(f"{TEMPERATURE_TITLE}, 0.5, w 2") == TEMPERATURE_TITLE
    assert row_title(f"{REFERENCE_TITLE}, w 1") == REFERENCE_TITLE and row_title("zero motion (floor)") is None
    earlier = {"steps": {"instruction tokens in attention": 2651, "instruction tokens in attention, seed 1": 2651},
               "summaries": {"instruction tokens in attention, w 1": {"all": {"x": 0}},
                             "instruction tokens in attention, seed 1, w 1": {"all": {"x": 1}}},
               "commands": []}
    summaries = {"instruction tokens in attention, seed 1, w 1": {"all": {"x": 2}}}  # this run's regrade
    keep_earlier_levers(earlier, ["instruction tokens in attention, seed 1"], summaries, {})
    assert summaries == {"instruction tokens in attention, seed 1, w 1": {"all": {"x": 2}},
                         "instruction tokens in attention, w 1": {"all": {"x": 0}}}


def test_paired_progress_sees_a_shift_of_every_clip_and_nothing_against_itself():
    rng = np.random.default_rng(0)
    base = rng.normal(0.6, 0.3, (64, 2))
    base[::4, 1] = np.nan  # reach clips: no block
    shifted = base + [0.1, -0.05]
    same = paired_progress(base, base)
    assert same["gripper"]["difference"] == 0.0 and same["gripper"]["ci95"] == [0.0, 0.0]
    moved = paired_progress(shifted, base)
    assert moved["gripper"]["difference"] == pytest.approx(0.1) and moved["gripper"]["ci95"][0] > 0
    assert moved["object"]["difference"] == pytest.approx(-0.05) and moved["object"]["ci95"][1] < 0
    assert moved["object"]["clips"] == 48
    noisy = paired_progress(base + rng.normal(0.0, 0.3, (64, 2)), base)  # no shift, only noise: 0 stays inside
    assert noisy["gripper"]["ci95"][0] < 0 < noisy["gripper"]["ci95"][1]
    with pytest.raises(ValueError, match="same clips"):
        paired_progress(base[:10], base)
    lost = paired_progress(np.full((4, 2), np.nan), base[:4])  # nothing graded in both rows: no difference
    assert lost["gripper"]["clips"] == 0 and np.isnan(lost["gripper"]["difference"])


def test_kept_rows_bring_their_per_clip_progress_and_the_table_prints_the_pairs():
    earlier = {"steps": {"block weight 5": 3000}, "commands": [],
               "summaries": {"block weight 5, w 1": {"all": {}}},
               "per_clip_progress": {"block weight 5, w 1": [[0.5, None], [0.7, 0.2]]}}
    per_clip, per_clip_error = {}, {}
    keep_earlier_levers(earlier, ["width 224"], {}, {}, per_clip, per_clip_error)
    assert per_clip == {"block weight 5, w 1": [[0.5, None], [0.7, 0.2]]}
    assert per_clip_error == {}  # graded before per-clip errors were recorded
    earlier["per_clip_final_error_px"] = {"block weight 5, w 1": [[6.0, None], [8.0, 3.0]]}
    keep_earlier_levers(earlier, ["width 224"], {}, {}, per_clip, per_clip_error)
    assert per_clip_error == earlier["per_clip_final_error_px"]
    pairs = {name: paired_progress(np.array([[0.5, np.nan], [0.7, 0.2]]), np.array([[0.4, 0.1], [0.5, 0.1]]))
             for name in ("block weight 5, w 1", "width 224, w 1")}
    errors = {"block weight 5, w 1": paired_progress(np.array([[6.0, np.nan], [8.0, 3.0]]), np.array([[9.0, 4.0],
                                                                                                     [10.0, 4.0]]))}
    from gem4d_lite.studies.lever_tables import paired_markdown

    text = "\n".join(paired_markdown(pairs, errors))
    assert "| block weight 5, w 1 | +0.15 [+0.10, +0.20] | +0.10 [+0.10, +0.10] | -2.5 [-3.0, -2.0] |" in text
    assert "| width 224, w 1 | +0.15 [+0.10, +0.20] | +0.10 [+0.10, +0.10] | - |" in text  # no per-clip errors
    assert paired_markdown({}) == []


def test_pair_prints_one_row_minus_another_clip_by_clip(tmp_path, capsys):
    import json

    from gem4d_lite import cli

    base = np.random.default_rng(0).uniform(0.2, 0.8, (16, 2))
    result = {"summaries": {"a, w 2": {}, "b, w 2": {}, "old, w 1": {}},
              "per_clip_progress": {"a, w 2": (base + 0.1).tolist(), "b, w 2": base.tolist(), "old, w 1": []},
              "per_clip_final_error_px": {"a, w 2": (10 * base - 2).tolist(), "b, w 2": (10 * base).tolist()}}
    (tmp_path / "levers.json").write_text(json.dumps(result))
    assert cli.main(["levers", "--pair", "a, w 2", "b, w 2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "gripper progress: +0.10 [+0.10, +0.10] (16 clips)" in out
    assert "gripper final_error_px: -2.0 [-2.0, -2.0] (16 clips)" in out
    assert cli.main(["levers", "--pair", "old, w 1", "b, w 2", "--out", str(tmp_path)]) == 2  # no per-clip errors
    assert "rerun its lever" in capsys.readouterr().err
    assert cli.main(["levers", "--pair", "c, w 2", "b, w 2", "--out", str(tmp_path)]) == 2
    assert "no row 'c, w 2'" in capsys.readouterr().err
    (tmp_path / "levers_train.json").write_text(json.dumps(result))  # --split train reads the training grades
    assert cli.main(["levers", "--pair", "a, w 2", "b, w 2", "--split", "train", "--out", str(tmp_path)]) == 0
    (tmp_path / "levers_train.json").unlink()
    assert cli.main(["levers", "--pair", "a, w 2", "b, w 2", "--split", "train", "--out", str(tmp_path)]) == 2
