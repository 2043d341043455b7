"""eval/motion_by_part.py (`gem4d-lite eval --motion`): an --extra row is one checkpoint or the seeds of one model,
a seed cell is the median over clips then mean ± sd over seeds, and bad arguments are one error line."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite import cli
from gem4d_lite.eval.motion_by_part import motion_models, parse_extra, seed_median_cell


def test_an_extra_row_takes_one_stem_or_several_seeds(tmp_path):
    for name in ("a_s0", "a_s1"):
        (tmp_path / f"{name}.json").write_text("{}")
    assert parse_extra(f"one={tmp_path / 'a_s0'}") == ("one", [tmp_path / "a_s0"])
    assert parse_extra(f"a (2 seeds)={tmp_path / 'a_s0'},{tmp_path / 'a_s1'}") == (
        "a (2 seeds)", [tmp_path / "a_s0", tmp_path / "a_s1"])


@pytest.mark.parametrize("extra", ["no-stem", "name=", "=stem", "name=missing_s0"])
def test_a_malformed_or_missing_extra_is_refused(tmp_path, extra, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match="NAME=STEM"):
        parse_extra(extra)


def test_the_rows_are_the_shipped_seeds_then_the_extras(tmp_path):
    for seed in (0, 2):
        (tmp_path / f"world_none_s{seed}.safetensors").write_bytes(b"")
    (tmp_path / "x.json").write_text("{}")
    models = motion_models(["none"], [f"x={tmp_path / 'x'}"], tmp_path)
    assert models == {"none (2 seeds)": [tmp_path / "world_none_s0", tmp_path / "world_none_s2"], "x": [tmp_path / "x"]}


def test_a_seed_cell_is_the_median_over_clips_then_the_mean_over_seeds():
    values = np.array([[1.0, 2.0, 9.0], [3.0, 4.0, np.nan]])
    assert seed_median_cell(values) == "2.75 ± 1.06"  # medians 2 and 3.5
    assert seed_median_cell(np.full((2, 3), np.nan)) == "-"


def test_bad_motion_arguments_are_one_error_line(tmp_path, capsys):
    assert cli.main(["eval", "--motion", "--clips", "0", "--out", str(tmp_path / "r"), "--cache", str(tmp_path)]) == 2
    assert "argument --clips" in capsys.readouterr().err
    assert cli.main(["eval", "--motion", "--extra", "bad", "--out", str(tmp_path / "r"), "--cache", str(tmp_path)]) == 2
    assert "NAME=STEM" in capsys.readouterr().err
    assert cli.main(["eval", "--motion", "--tasks-only", "--out", str(tmp_path / "r"), "--cache", str(tmp_path)]) == 2


def test_the_last_frame_table_reads_the_truth_as_exact_and_zero_motion_as_reaching_nothing(episodes_by_task):
    from gem4d_lite.eval.motion_by_part import last_frame_summaries, last_frame_table
    from gem4d_lite.eval.motion_grades import grade_motion

    episodes = list(episodes_by_task.values())
    truth = grade_motion(np.stack([e.rgb for e in episodes]), episodes)
    summaries = {"true video": last_frame_summaries([truth], truth),
                 "zero motion": last_frame_summaries([grade_motion(None, episodes)], truth),
                 "two seeds": last_frame_summaries([truth, truth], truth)}
    lines = last_frame_table(summaries)
    header, rows = lines[0], {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in lines[2:]}
    assert header.endswith("gripper final error (px): " + " / ".join(sorted(episodes_by_task)) + " |")
    assert float(rows["true video"][0]) < 1.0 and rows["true video"][2:4] == ["0%", "0%"]  # on the truth: exact
    assert rows["zero motion"][4].startswith("100%")  # standing still reaches no object
    assert float(rows["zero motion"][0]) > 5.0  # and leaves the gripper where it started
    assert rows["two seeds"][0].endswith("± 0.0")  # identical seeds: mean ± 0 over seeds
    assert len(rows["true video"][-1].split(" / ")) == len(episodes_by_task)
