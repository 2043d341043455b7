"""The regrade plan: which graders a ship left to do and why, and running them in order until one fails."""

import json
import shutil
from pathlib import Path

import pytest
import torch

from gem4d_lite import cli
from gem4d_lite.checkpoints import io
from gem4d_lite.checkpoints.io import read_tensors, save_checkpoint
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.studies.regrade_plan import FINISH, REGRADE, Step, guidance_gate, plan, run_plan, why_not_done


@pytest.fixture(autouse=True)
def fresh_read_log(monkeypatch):
    """Each test starts from a process that has read nothing."""
    monkeypatch.setattr(io, "_READ_LOG", {})


def _save(stem, value: float) -> None:
    save_checkpoint(stem, {"w": torch.full((2, 3), value)}, "world_model", {"hidden": 8}, {"steps": 1})


def _graded(path, stems, **fields) -> None:
    """A results file graded on ``stems`` (read now, so that the process's record names them)."""
    for stem in stems:
        read_tensors(stem)
    path.write_text(json.dumps(stamp({"command": "gem4d-lite eval", **fields})))


@pytest.fixture
def shipped(tmp_path):
    folder = tmp_path / "checkpoints"
    _save(folder / "world_none_s0", 1.0)
    return folder


def test_a_result_is_done_only_when_graded_on_the_shipped_models_at_the_shipped_scale(tmp_path, shipped):
    results = tmp_path / "results"
    results.mkdir()
    assert why_not_done(results / "table1.json", shipped) == "not written yet"
    (results / "old.json").write_text(json.dumps({"command": "gem4d-lite eval"}))
    assert why_not_done(results / "old.json", shipped) == "no record of what it was graded on"

    _graded(results / "table1.json", [shipped / "world_none_s0"], config={"guidance": 3.0})
    assert why_not_done(results / "table1.json", shipped, guidance=3.0) == ""
    assert why_not_done(results / "table1.json", shipped, guidance=1.0) == "sampled at w 3; the shipped scale is 1"
    _graded(results / "aids_attribution.json", [shipped / "world_none_s0"], guidance=None, rollouts={"guidance": 3.0})
    assert why_not_done(results / "aids_attribution.json", shipped, guidance=1.0).startswith("sampled at w 3")

    rebuild, other = tmp_path / "rebuild", tmp_path / "other"
    rebuild.mkdir()
    for suffix in (".json", ".safetensors"):  # the files that were shipped: graded before the ship, it counts
        shutil.copy(shipped / f"world_none_s0{suffix}", rebuild)
    _save(other / "world_none_s0", 5.0)
    io._READ_LOG.clear()
    _graded(results / "table3.json", [rebuild / "world_none_s0"])
    assert why_not_done(results / "table3.json", shipped) == ""
    io._READ_LOG.clear()
    _graded(results / "table3.json", [other / "world_none_s0"])
    assert "that are not the shipped ones" in why_not_done(results / "table3.json", shipped)

    _save(shipped / "world_none_s0", 2.0)  # the ship replaces it
    assert why_not_done(results / "table1.json", shipped, guidance=3.0) == "graded on 1 checkpoint(s) since replaced"


def test_a_table_graded_on_only_some_of_its_world_models_is_not_done(tmp_path, shipped):
    _save(shipped / "world_dynamic_s0", 3.0)
    _save(shipped / "world_gf_s0", 4.0)
    results = tmp_path / "results"
    results.mkdir()
    table = Step("table", ("gem4d-lite", "eval"), ("table2",), grades=("none", "gf", "world_none_eqc_s0"))
    assert table.models(shipped) == ["world_none_s0", "world_gf_s0"]  # no shipped eqc model: not asked for
    _graded(results / "table2.json", [shipped / "world_none_s0"])
    assert plan(results, (table,), shipped) == [(table, "table2.json: not graded on world_gf_s0")]
    _graded(results / "table2.json", [shipped / "world_none_s0", shipped / "world_gf_s0"])
    assert plan(results, (table,), shipped) == [(table, "")]


def test_the_plan_stops_after_the_sweep_until_its_choice_is_the_shipped_scale(tmp_path, shipped):
    results = tmp_path / "results"
    results.mkdir()
    sweep = REGRADE[0]
    later = Step("table 1", ("gem4d-lite", "eval", "--table", "1", "--out", "{results}"), ("table1",))
    ran = []

    def runner(argv):  # stands in for the graders: the sweep picks w 2
        ran.append(argv)
        if "--guidance-sweep" in argv:
            _graded(results / "guidance_choice.json", [shipped / "world_none_s0"], chosen=2.0)
        else:
            _graded(results / "table1.json", [shipped / "world_none_s0"], config={"guidance": 2.0})
        return 0

    said = []
    assert run_plan(results, (sweep, later), (), runner, guidance=1.0, shipped=shipped, say=said.append) == 3
    assert len(ran) == 1 and ran[0][:3] == ["gem4d-lite", "eval", "--guidance-sweep"]
    assert str(results) in ran[0]  # {results} filled in
    assert "SHIPPED_GUIDANCE = 2" in said[-1] and guidance_gate(results, 1.0, shipped) == said[-1]

    finish = (Step("figure", ("python", "scripts/make_rollout_figure.py")),)
    assert run_plan(results, (sweep, later), finish, runner, guidance=2.0, shipped=shipped, say=said.append) == 0
    assert [a[:4] for a in ran[1:]] == [["gem4d-lite", "eval", "--table", "1"],
                                        ["python", "scripts/make_rollout_figure.py"]]
    assert all(not why for _, why in plan(results, (sweep, later), shipped, 2.0))

    ran.clear()  # all done: a second run only redraws
    assert run_plan(results, (sweep, later), finish, runner, guidance=2.0, shipped=shipped, say=said.append) == 0
    assert ran == [["python", "scripts/make_rollout_figure.py"]]


def test_a_failing_step_stops_the_plan_with_its_exit_status(tmp_path, shipped):
    results = tmp_path / "results"
    results.mkdir()
    steps = (Step("a", ("gem4d-lite", "eval"), ("table1",)), Step("b", ("gem4d-lite", "eval"), ("table3",)))
    ran = []
    said = []
    assert run_plan(results, steps, FINISH, lambda argv: ran.append(argv) or 5, shipped=shipped, say=said.append) == 5
    assert len(ran) == 1 and "a: failed with exit status 5" in said[-1]


def test_the_plan_names_real_commands_and_results():
    parser = cli.build_parser()
    for step in (*REGRADE, *FINISH):
        argv = step.command(Path("results"))
        if argv[0] == "gem4d-lite":
            parser.parse_args(argv[1:])  # a typo'd flag would exit 2
    assert {name for step in REGRADE for name in step.results} >= {"guidance_choice", "motion_by_part", "table1",
                                                                    "table2", "table3", "learning_curves"}
    table2 = next(step for step in REGRADE if step.results == ("table2",))
    assert "--add" in table2.argv  # rows graded beside the rebuild's training are kept
    folder = checkpoint_dir()
    shipped = {p.stem for p in folder.glob("world_*.safetensors")}
    assert {"world_gf_s0", "world_tesseract_s0", "world_none_s2"} <= set(table2.models(folder))
    table1 = next(step for step in REGRADE if step.results == ("table1",))
    assert "world_none_eqc_s0" in table1.models(folder) and set(table1.models(folder)) < shipped  # no dep, static


def test_dry_run_lists_every_grader(tmp_path, capsys):
    results = tmp_path / "results"
    results.mkdir()
    assert cli.main(["regrade", "--dry-run", "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert all(f"to do  {step.name}" in out for step in REGRADE)
    assert f"{len(REGRADE)} of {len(REGRADE)} graders left" in out
