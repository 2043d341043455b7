"""AIDS in rerun (viz/aids_rerun.py): the recording holds the gate signals, kappa, events, trajectories and the
replayed arm with the result's values, and the thresholds the result was extracted with (`result.config`)."""

from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gem4d_lite.viz.aids_rerun import AIDS_ENTITY_PATHS, log_aids
from gem4d_lite.viz.aids_views import ACCEPTED_COLOR, FALLBACK_COLOR
from gem4d_lite.viz.rerun_log import RERUN_PIXEL_OFFSET
from gem4d_lite.world.arm import default_arm


def read_rows(path) -> dict[tuple[str, str], list[tuple[dict, object]]]:
    """(entity without the leading '/', component) -> [(times of the row, arrow value)], every row kept."""
    out: dict[tuple[str, str], list] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        timelines = [n for n in ("frame", "replay_step") if n in batch.schema.names]
        times = [{n: batch.column(n)[row].as_py() for n in timelines} for row in range(batch.num_rows)]
        for name in batch.schema.names:
            if ":" not in name:
                continue
            column = batch.column(name)
            for row in range(batch.num_rows):
                if column[row].is_valid:
                    out[(entity, name)].append((times[row], column[row]))
    return out


def per_frame(rows, entity, component) -> dict[int, object]:
    return {times["frame"]: value for times, value in rows[(entity, component)] if "frame" in times}


def scalars(rows, key) -> dict[int, float]:
    return {f: v.values.to_numpy()[0] for f, v in per_frame(rows, AIDS_ENTITY_PATHS[key], "Scalars:scalars").items()}


@pytest.fixture(scope="module")
def rrd(episode, tight, replay_states, tmp_path_factory):
    """No config given: the thresholds drawn must be the result's own (`tight` moved kappa* and the floor)."""
    path = log_aids(episode, tight["result"], tmp_path_factory.mktemp("rrd") / "aids.rrd",
                               tight["report"], replay_states=replay_states)
    return read_rows(path)


def test_recording_has_every_entity(rrd):
    entities = {entity for entity, _ in rrd}
    expected = {p for key, p in AIDS_ENTITY_PATHS.items() if key not in ("arm", "marker")}
    expected |= {f"{AIDS_ENTITY_PATHS['arm']}/{link}" for link in default_arm().link_meshes}
    expected.add(f"{AIDS_ENTITY_PATHS['marker']}/re-ground")
    assert expected <= entities, sorted(expected - entities)


def test_gate_series_are_the_results_and_thresholds_are_constant(rrd, tight, episode):
    gate, F = tight["result"].gate, episode.num_frames
    retention, drop = scalars(rrd, "retention"), scalars(rrd, "drop")
    assert sorted(retention) == list(range(F))
    np.testing.assert_array_equal([retention[f] for f in range(F)], gate.retention)
    np.testing.assert_array_equal([drop[f] for f in range(F)], gate.drop)
    assert set(scalars(rrd, "tau").values()) == {tight["config"].gate.tau}
    assert set(scalars(rrd, "minus_delta").values()) == {-tight["config"].gate.delta}
    kappa = scalars(rrd, "kappa")
    np.testing.assert_allclose([kappa[f] for f in range(F)], tight["result"].kappa)
    assert set(scalars(rrd, "kappa_star").values()) == {tight["config"].pose.kappa_star}
    assert set(scalars(rrd, "kappa_floor").values()) == {tight["config"].pose.kappa_floor}
    markers = per_frame(rrd, f"{AIDS_ENTITY_PATHS['marker']}/re-ground", "Scalars:scalars")
    regrounds = {e.frame: e.retention for e in gate.events if e.kind == "re-ground"}
    assert sorted(markers) == sorted(regrounds)
    for f, value in markers.items():
        assert value.values.to_numpy()[0] == pytest.approx(regrounds[f]) == gate.retention[f]  # s_t as measured


def test_events_are_logged_at_their_frames(rrd, tight):
    logged = [(times["frame"], text) for times, value in rrd[(AIDS_ENTITY_PATHS["events"], "TextLog:text")]
              for text in value.as_py()]
    assert sorted(text for _, text in logged) == sorted(tight["events"])
    for frame, text in logged:
        assert text.startswith(f"frame {frame}:")
    assert any("pose rejected" in text for _, text in logged)


def test_keypoints_masks_and_errors_match_the_result(rrd, tight, episode):
    result, report = tight["result"], tight["report"]
    uv = per_frame(rrd, AIDS_ENTITY_PATHS["keypoints_2d"], "Points2D:positions")
    masks = per_frame(rrd, AIDS_ENTITY_PATHS["ee_mask"], "SegmentationImage:buffer")
    errors = scalars(rrd, "translation_error")
    for f in range(episode.num_frames):
        got = np.asarray(uv[f].values.flatten().to_numpy(zero_copy_only=False)).reshape(-1, 2)
        np.testing.assert_allclose(got, np.asarray(result.gate.keypoints[f]).reshape(-1, 2) + RERUN_PIXEL_OFFSET,
                                   atol=1e-4)
        mask = masks[f].values.flatten().to_numpy(zero_copy_only=False)
        np.testing.assert_array_equal(mask, result.gate.masks[f].ravel().astype(np.uint8))
        assert errors[f] == pytest.approx(1000 * report.translation_error[f])


def test_trajectories_are_colored_by_source(rrd, tight, episode):
    positions = rrd[(AIDS_ENTITY_PATHS["poses"], "Points3D:positions")][0][1]
    colors = rrd[(AIDS_ENTITY_PATHS["poses"], "Points3D:colors")][0][1].values.to_numpy()
    rgba = np.stack([(colors >> s) & 255 for s in (24, 16, 8)], -1)  # packed 0xRRGGBBAA
    np.testing.assert_allclose(np.asarray(positions.values.flatten().to_numpy()).reshape(-1, 3),
                               tight["result"].trajectory[:, :3, 3], atol=1e-6)
    for t, source in enumerate(tight["result"].recovered.source):
        expected = FALLBACK_COLOR if source != "registration" else ACCEPTED_COLOR
        np.testing.assert_allclose(rgba[t], np.round(np.array(expected) * 255), atol=1)
    truth = rrd[(AIDS_ENTITY_PATHS["truth_trajectory"], "LineStrips3D:strips")][0][1].values.to_pylist()[0]
    np.testing.assert_allclose(truth, episode.world_T_ee[:, :3, 3], atol=1e-6)


def test_replayed_arm_is_on_its_own_timeline(rrd, replay_states):
    arm = default_arm()
    poses = arm.link_poses(np.stack([s.joints for s in replay_states]), np.array([s.gripper for s in replay_states]))
    rows = rrd[(f"{AIDS_ENTITY_PATHS['arm']}/hand", "Transform3D:translation")]
    assert all("frame" not in times for times, _ in rows)
    steps = {times["replay_step"]: value for times, value in rows}
    assert sorted(steps) == list(range(len(replay_states)))
    for k, value in steps.items():
        np.testing.assert_allclose(value.values.flatten().to_numpy().reshape(-1, 3)[0], poses["hand"][k, :3, 3], atol=1e-6)
