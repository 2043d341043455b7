"""The world-speed and tracker-quality reports of ``gem4d-lite bench --world / --tracker`` (no timing is asserted)."""

import numpy as np

from gem4d_lite.bench import tracker_quality, world_speed
from gem4d_lite.world.episode import make_episode


def test_point_groups():
    assert tracker_quality.point_group("link/hand") == "gripper"
    assert tracker_quality.point_group("link/left_finger_link") == "gripper"
    assert tracker_quality.point_group("link/upper_arm") == "arm"
    assert tracker_quality.point_group("table") == "table"
    assert tracker_quality.point_group("red_block") == "objects"


def test_one_episode_scores_the_tracker_above_nothing_and_the_floor_in_range():
    run = tracker_quality.evaluate_episode(make_episode("reach_target", 3), tracker_quality.VARIANTS["default"])
    for metrics in (run["tracker"], run["floor"]):
        assert 0.0 <= metrics["delta_avg"] <= 1.0
    assert run["points"] > 0 and run["ms"] > 0
    assert {"table", "table_floor"} <= set(run["groups"])


def test_the_tracker_report_has_a_row_per_task_and_the_group_table(monkeypatch):
    monkeypatch.setattr(tracker_quality, "make_episode", lambda task, seed: make_episode(task, 3))
    lines = "\n".join(tracker_quality.tracker_quality_lines(episodes=1)).splitlines()
    assert lines[0].startswith("TAP-Vid 'first' query mode, 1 episodes per task")
    rows = [line.split()[0] for line in lines if line.split() and line.split()[1:2] == ["default"]]
    assert rows == ["reach_target", "pick_up_block", "slide_block_to_target", "put_block_in_bin", "all"] + [
        "reach_target", "pick_up_block", "slide_block_to_target", "put_block_in_bin"]
    assert any(line.startswith("delta_avg by what the points lie on") for line in lines)


def test_the_world_report_prints_each_measurement(monkeypatch):
    monkeypatch.setattr(world_speed, "render_fps", lambda: (100.0, 400.0))
    monkeypatch.setattr(world_speed, "make_episode", lambda task, seed: None)
    monkeypatch.setattr(world_speed, "build_dataset", lambda *args, **kwargs: None)
    lines = list(world_speed.world_speed_lines(episodes=4, workers=1))
    assert "cores" in lines[0]
    assert "renderer / bare = 4.00x the cost" in lines[1]
    assert lines[2].startswith("make_episode:") and lines[-1].startswith("dataset of 4 episodes with 1 workers")
    assert np.isfinite(float(lines[-1].split(":")[1].split()[0]))
