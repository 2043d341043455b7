"""`gem4d-lite demo` writes what the README says it writes, with the world model and the rollout faked.

The rollout is replaced by the held-out episode's own frames (slightly marked, so that the true and
the generated frames differ) or by a broken video; AIDS, the recordings and the report are real.
"""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gem4d_lite import cli
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.eval.closed_loop import ClosedLoopRun
from gem4d_lite.viz.aids_rerun import AIDS_ENTITY_PATHS, TRUE_RGB


def _fake_models(monkeypatch, make_generated):
    import gem4d_lite.eval.closed_loop as closed_loop_module
    import gem4d_lite.checkpoints.loaders as loaders

    config = SimpleNamespace(tokenizer=lambda: None, instruction_dropout=0.1)  # as if trained for guidance
    monkeypatch.setattr(loaders, "load_world_model", lambda stem: (None, config, {}))
    monkeypatch.setattr(loaders, "load_vae", lambda: None)
    monkeypatch.setattr(loaders, "depth_function", lambda: None)

    def closed_loop(episode, video, vae, tokenizer, depth_fn, noise_seed=0, guidance=None):
        generated = make_generated(episode.rgb)
        seen = replace(episode, rgb=generated)
        report = run_on_episode(seen, keep_result=True)  # true depth: the fake has no estimator
        return ClosedLoopRun(episode, generated, episode.depth, report,
                             {"psnr_db": float("inf"), "tracking_delta_avg": 1.0, "tracking_delta_avg_moving": 1.0},
                             {"rollout": 0.0})

    monkeypatch.setattr(closed_loop_module, "closed_loop", closed_loop)


def _rows(path) -> dict[str, list]:
    """entity -> [(frame or replay_step, {component: value})] of the recording."""
    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        timeline = next((n for n in ("frame", "replay_step") if n in batch.schema.names), None)
        for row in range(batch.num_rows):
            values = {n: batch.column(n)[row] for n in batch.schema.names if ":" in n and batch.column(n)[row].is_valid}
            time = batch.column(timeline)[row].as_py() if timeline else None
            out.setdefault(chunk.entity_path.lstrip("/"), []).append((time, values))
    return out


def _images(rows, entity) -> dict[int, np.ndarray]:
    return {t: v["Image:buffer"].values.flatten().to_numpy(zero_copy_only=False) for t, v in rows[entity]
            if "Image:buffer" in v}


def _strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def _marked(rgb: np.ndarray) -> np.ndarray:
    generated = rgb.copy()
    generated[1:, 0, 0] = 0  # one pixel per frame: AIDS does not notice, the recording must
    return generated


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo's outputs with a near-perfect fake rollout."""
    monkeypatch = pytest.MonkeyPatch()
    _fake_models(monkeypatch, _marked)
    out = tmp_path_factory.mktemp("demo") / "demo_out"
    try:
        code = cli.main(["demo", "--task", "pick_up_block", "--variant", "none", "--out", str(out), "--no-progress"])
    finally:
        monkeypatch.undo()
    return code, out


def test_demo_writes_the_four_outputs_and_nothing_else(demo):
    code, out = demo
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["recording.rrd", "report.json", "rollout.npz", "scene.html"]


def test_demo_recording_holds_the_true_and_the_generated_frames(demo):
    _, out = demo
    rollout = np.load(out / "rollout.npz")
    rows = _rows(out / "recording.rrd")
    truth, seen = _images(rows, TRUE_RGB), _images(rows, AIDS_ENTITY_PATHS["rgb"])
    F = len(rollout["true_rgb"])
    assert sorted(truth) == sorted(seen) == list(range(F))
    for f in range(F):
        np.testing.assert_array_equal(truth[f], rollout["true_rgb"][f].ravel())
        np.testing.assert_array_equal(seen[f], rollout["generated_rgb"][f].ravel())
    assert not np.array_equal(truth[1], seen[1])


def test_demo_recording_holds_the_actions(demo):
    _, out = demo
    rows = _rows(out / "recording.rrd")
    report = _strict_json((out / "report.json").read_text())
    assert report["aids_status"] == "ok", report["aids_reason"]
    joints = {t: v["Scalars:scalars"].values.to_numpy() for t, v in rows[AIDS_ENTITY_PATHS["actions_joints"]]
              if "Scalars:scalars" in v}
    gripper = {t: v["Scalars:scalars"].values.to_numpy()[0] for t, v in rows[AIDS_ENTITY_PATHS["actions_gripper"]]
               if "Scalars:scalars" in v}
    assert len(joints) == len(gripper) > 0 and min(joints) == 1  # action k at replay_step k + 1
    assert all(len(j) == 6 for j in joints.values())


def test_demo_report_is_strict_json_with_reasons_for_missing_numbers(demo):
    _, out = demo
    report = _strict_json((out / "report.json").read_text())
    assert report["rollout"]["psnr_db"] is None and report["rollout"]["psnr_db_null_reason"] == "was inf"
    assert report["seed"] >= 2_900_000 and report["variant"] == "none"


def test_demo_report_names_why_the_ee_error_is_missing(tmp_path, capsys, monkeypatch):
    def broken(rgb):
        generated = rgb.copy()
        generated[1:] = 128  # the gripper vanishes after frame 0
        return generated

    _fake_models(monkeypatch, broken)
    out = tmp_path / "demo_out"
    assert cli.main(["demo", "--task", "reach_target", "--variant", "none", "--out", str(out), "--no-progress"]) == 0
    report = _strict_json((out / "report.json").read_text())
    assert report["aids_status"] == "failed"
    assert report["median_ee_translation_error_m"] is None
    why = report["median_ee_translation_error_m_null_reason"]
    assert why == "AIDS recovered no EE pose to compare with the expert's"
    assert "n/a (no EE pose recovered)" in capsys.readouterr().out
