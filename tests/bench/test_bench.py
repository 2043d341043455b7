"""The benchmark's parts run and return sensible measurements (no timing is asserted)."""

import json

import numpy as np
import pytest

from gem4d_lite.bench.aids_speed import aids_seconds
from gem4d_lite.bench.suite import Row, as_json, format_table, notebook_seconds, suite_outcome, world_model_rows
from gem4d_lite.bench.world_model import measure_world_model


@pytest.mark.slow
def test_world_model_measurements_are_positive_and_sampling_ignores_the_branch():
    speed = measure_world_model(steps=1, batch=2, sample_clips=2, sample_steps=2, repeats=1)
    assert speed.bit_identical
    assert min(speed.step_none_s, speed.step_dynamic_s, speed.step_fine_tokens_s, speed.sample_with_branch_s,
               speed.sample_without_branch_s) > 0
    assert speed.fine_tokens_per_frame == 64  # 8 x 8 tokens of 8 x 8 pixels instead of 4 x 4 of 16 x 16
    assert speed.video_flops_per_step > 1e6 and speed.mm_flops_per_s > 1e6
    assert speed.geometry_params > 0 and speed.video_params > speed.geometry_params


def test_aids_stage_split_covers_every_stage_of_the_pipeline():
    totals, stages = aids_seconds(episodes_per_task=1)
    assert len(totals) == 4 and np.all(totals > 0)
    assert {"grounding", "IK"} <= set(stages)
    assert sum(stages.values()) <= totals.mean() * 1.001  # the stages are parts of the whole


def test_notebook_times_are_read_from_junit_xml(tmp_path):
    xml = tmp_path / "junit.xml"
    xml.write_text('<testsuites><testsuite name="pytest">'
                   '<testcase classname="tests.notebooks" name="test_notebook_runs_without_errors[01_world.ipynb]" time="12.5"/>'
                   '<testcase classname="tests.notebooks" name="test_there_are_notebooks" time="0.01"/>'
                   '<testcase classname="tests.notebooks" name="test_notebook_runs_without_errors[04_loop.ipynb]" time="30"/>'
                   '</testsuite></testsuites>')
    assert notebook_seconds(xml) == {"01_world.ipynb": 12.5, "04_loop.ipynb": 30.0}


def test_suite_outcome_counts_failures_and_errors(tmp_path):
    xml = tmp_path / "junit.xml"
    xml.write_text('<testsuites><testsuite name="pytest" tests="10" failures="1" errors="1" skipped="2"/></testsuites>')
    assert suite_outcome(xml) == "6 passed, 2 failed, 2 skipped"
    xml.write_text('<testsuites><testsuite name="pytest" tests="5" failures="0" errors="0" skipped="0"/></testsuites>')
    assert suite_outcome(xml) == "5 passed"


def test_table_prints_ratios_and_json_round_trips():
    rows = [Row("training step dynamic", 150.0, "ms", 120.0, "step none, ms", "<= 1.25")]
    text = format_table(rows)
    assert "1.25" in text and "training step dynamic" in text and "cores" in text.splitlines()[0]
    data = json.loads(json.dumps(as_json(rows)))
    assert data["rows"][0]["ratio"] == 1.25


def test_world_model_rows_name_their_references():
    rows = world_model_rows(steps=1, batch=2, sample_clips=2, sample_steps=2, repeats=1)
    assert [r.goal for r in rows] == [">= 0.5", "<= 1.25", "1.00", "(cost of finer tokens)"]
    assert all(r.value > 0 and r.reference > 0 for r in rows)


@pytest.mark.slow
def test_the_sizes_the_world_models_may_need_cost_more_flops_than_the_shipped_one():
    from gem4d_lite.bench.host import has_native_bf16
    from gem4d_lite.bench.world_model import measure_sizes

    sizes = {s.name: s for s in measure_sizes(steps=1, batch=2)}
    assert list(sizes) == ["shipped", "2x width", "8x8-pixel tokens"]
    shipped = sizes["shipped"].flops_per_step
    assert all(s.step_s > 0 and s.flops_per_s > 0 for s in sizes.values())
    # twice the width: about 4x the matmul FLOPs; 4x the tokens: about 4x (the embedders do not grow)
    assert 3.0 < sizes["2x width"].flops_per_step / shipped < 4.5
    assert sizes["8x8-pixel tokens"].flops_per_step / shipped > 3.5
    # the bf16 step is measured exactly where the CPU multiplies bf16 natively
    assert all((s.bf16_step_s is not None) == has_native_bf16() for s in sizes.values())
    assert all(s.bf16_step_s is None or s.bf16_step_s > 0 for s in sizes.values())


def test_the_machine_line_names_the_cpu_and_its_simd_level():
    from gem4d_lite.bench.host import cpu_model, simd_level
    from gem4d_lite.bench.suite import machine_line

    line = machine_line()
    assert cpu_model() in line and all(flag in line for flag in simd_level())
