"""eval/aids_depth.py (`gem4d-lite aids-depth`): the episodes it grades, what it prints, and its argument checks."""

from gem4d_lite import cli
from gem4d_lite.eval.aids_depth import BEFORE_ISSUE_23, diagnosis_episodes, summary_lines
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.tasks import TASKS


def test_validation_episodes_per_task_and_the_method_before_issue_23():
    episodes = diagnosis_episodes("val", 1)
    assert [e.task for e in episodes] == list(TASKS) and {e.seed for e in episodes} == {SEED_START["val"]}
    assert not BEFORE_ISSUE_23.shape.enabled and not BEFORE_ISSUE_23.pose.anchor_start
    assert BEFORE_ISSUE_23.depth_source == "estimator"


def test_the_summary_names_successes_stages_tasks_and_reasons():
    result = {"estimator": "x/depth_estimator", "episodes": 4, "successes": 3, "abs_rel": 0.01234,
              "failures_by_stage": {"grasp": 1}, "success_by_task": {"reach_target": 1.0, "pick_up_block": 0.5},
              "outcomes": [{"reason": ""}, {"reason": "grasp: no antipodal grasp found"}]}
    lines = summary_lines(result)
    assert lines[0] == "x/depth_estimator: 3/4 succeed, AbsRel 0.0123, failures by stage {'grasp': 1}"
    assert lines[1] == "    by task: reach_target 100%, pick_up_block 50%"
    assert lines[2] == "    1 x no antipodal grasp found"
    assert summary_lines(result, "given")[0].startswith("given: 3/4")


def test_bad_arguments_are_one_error_line(tmp_path, capsys):
    assert cli.main(["aids-depth", "--per-task", "0"]) == 2
    assert cli.main(["aids-depth", "--estimators", str(tmp_path / "missing")]) == 2
    assert "argument --estimators" in capsys.readouterr().err
