"""AIDS views: the rerun recording holds the gate signals, kappa, events, trajectories and the replayed arm with
the result's values; the meshcat page carries the candidate grippers, the colored triads and the arm animation;
the matplotlib figures draw the data they claim; `extract_with` returns numbers consistent with its report, and
its thresholds and faults really change what the gate and the fallback do; every view draws the thresholds the
result was extracted with (`result.config`) and the grasp candidates the pipeline sampled."""

from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.grasp import FINGERTIP_BEYOND_EE
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.viz import aids_views
from gem4d_lite.viz.aids_views import (
    ACCEPTED_COLOR,
    AIDS_ENTITY_PATHS,
    FALLBACK_COLOR,
    MAX_CANDIDATES,
    ROOT,
    extract_with,
    gripper_wireframe,
    lift_keypoints,
)
from gem4d_lite.viz.meshcat_scene import (command_objects, command_transforms, geometry_attribute, scene_commands,
                                          shared_visualizer)
from gem4d_lite.viz.rerun_log import RERUN_PIXEL_OFFSET
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.robot_description import ArmDimensions


@pytest.fixture(scope="module")
def episode():
    """A held-out pick (it has grasp candidates), as in notebook 03."""
    return make_episode("pick_up_block", SEED_START["test"] + 501)


@pytest.fixture(scope="module")
def clean(episode):
    return extract_with(episode)


@pytest.fixture(scope="module")
def tight(episode):
    """eps_t = 2 cm: the EE moves ~5 cm per frame, so correct low-kappa poses are rejected: fallback frames exist.

    kappa* and the floor are moved off their defaults (without changing any decision: every clean kappa lies
    between them) so that the views must take the drawn thresholds from `result.config`."""
    out = extract_with(episode, eps_t=0.02, kappa_star=0.95, kappa_floor=0.45)
    assert out["fallback_frames"], "expected the 2 cm jump threshold to reject some poses"
    assert out["result"].config is out["config"]
    assert (out["config"].pose.kappa_star, out["config"].pose.kappa_floor) != (AIDSConfig().pose.kappa_star,
                                                                              AIDSConfig().pose.kappa_floor)
    return out


@pytest.fixture(scope="module")
def collapsed(episode):
    return extract_with(episode, fault="collapse")


# ----------------------------------------------------------------------------- extract_with


def test_extract_with_numbers_agree_with_its_report(clean, episode):
    report, result = clean["report"], clean["result"]
    assert clean["status"] == result.status == "ok" and clean["success"] == report.success
    assert clean["median_translation_error_m"] == pytest.approx(np.nanmedian(report.translation_error))
    assert clean["median_rotation_error_deg"] == pytest.approx(np.degrees(np.nanmedian(report.rotation_error)))
    assert clean["median_translation_error_m"] < 0.01  # a clean clip: millimeters
    assert clean["reground_frames"] == [e.frame for e in result.gate.events if e.kind == "re-ground"]
    assert clean["reanchor_frames"] == [e.frame for e in result.gate.events if e.kind == "re-anchor"]
    assert clean["fallback_frames"] == [t for t, s in enumerate(result.recovered.source) if s != "registration"]
    assert clean["events"] == result.events and clean["num_frames"] == episode.num_frames
    registered = [t for t in range(1, episode.num_frames) if result.estimates[t].ok]
    expected = [t for t in registered if 0.5 <= result.kappa[t] < 0.9]
    assert clean["checked_frames"] == expected
    assert clean["floor_frames"] == [t for t in registered if result.kappa[t] < 0.5] == []  # clean fits score ~0.86
    assert result.config is clean["config"] and result.config.pose.kappa_floor == 0.5
    assert "success: True" in aids_views.describe(clean)


def test_extract_with_applies_the_thresholds(episode, clean):
    cfg = extract_with(episode, tau=0.2, delta=1.0, kappa_star=0.0, eps_t=0.1, eps_R=0.5)
    assert (cfg["config"].gate.tau, cfg["config"].gate.delta) == (0.2, 1.0)
    assert (cfg["config"].pose.kappa_star, cfg["config"].pose.eps_t, cfg["config"].pose.eps_R) == (0.0, 0.1, 0.5)
    assert cfg["reground_frames"] == []  # ds_t >= -1 always: delta = 1 switches re-grounding off
    assert cfg["checked_frames"] == [] and cfg["fallback_frames"] == []  # kappa >= 0: nothing is checked
    result = cfg["result"]
    assert all(e.retention < 0.2 for e in result.gate.events if e.kind == "re-anchor")
    assert clean["reground_frames"], "the default gate re-grounds on this clip"


def test_a_collapse_changes_the_events_at_the_fake_frame(clean, collapsed):
    fake = int(np.nonzero(collapsed["clip"].source_frame < 0)[0][0])
    assert collapsed["events"] != clean["events"]
    assert fake in collapsed["reground_frames"]  # the collapse drops s_t: the gate re-grounds there
    # s_t is kept as measured, before the gate acted: the event carries the stored value
    event = next(e for e in collapsed["gate_events"] if e.frame == fake)
    assert event.retention == collapsed["result"].gate.retention[fake] < clean["result"].gate.retention[fake]
    assert collapsed["result"].kappa[fake] < clean["result"].kappa[fake] - 0.2  # the fake frame registers badly
    # every frame is scored: the fake against the frame it was faked from (aids.faults: truth_frame)
    assert collapsed["clip"].truth_frame[fake] == fake and np.isfinite(collapsed["report"].translation_error).all()


def test_the_kappa_floor_rejects_a_fit_the_jump_test_lets_through(episode):
    """Fault seed 1 puts the fake frame (frame 4) where its registration scores ~0.31 but lands within
    eps_t = 0.3 m and eps_R = 1 rad of the previous pose, so only the floor rejects it (the seed comes from a scan
    of fault seeds on the current camera; on others the fake pose also fails the jump test)."""
    floored = extract_with(episode, fault="collapse", fault_seed=1)
    fake = int(np.nonzero(floored["clip"].source_frame < 0)[0][0])
    result = floored["result"]
    assert result.kappa[fake] < 0.5
    assert floored["floor_frames"] == [fake] and fake in floored["fallback_frames"]
    assert fake not in floored["checked_frames"]  # rejected before any jump is measured
    assert "floor" in result.recovered.reasons[fake]
    no_floor = extract_with(episode, fault="collapse", fault_seed=1, kappa_floor=0.0)
    assert no_floor["config"].pose.kappa_floor == 0.0 and no_floor["floor_frames"] == []
    assert no_floor["result"].kappa[fake] == pytest.approx(result.kappa[fake])  # the same registration
    assert fake in no_floor["checked_frames"] and fake not in no_floor["fallback_frames"]


def test_extract_with_rejects_unknown_variants_and_drops_frames(episode):
    with pytest.raises(ValueError, match="variant"):
        extract_with(episode, variant="no brain")
    dropped = extract_with(episode, fault="drop", variant="no fallback")
    assert dropped["num_frames"] == episode.num_frames - 1 == len(dropped["result"].gate.retention)
    assert dropped["checked_frames"] == []  # the fallback is off: no temporal check


def test_temporal_check_frames_follows_kappa_star_and_the_floor(clean, episode):
    result = clean["result"]
    assert aids_views.temporal_check_frames(result) == clean["checked_frames"]  # thresholds of result.config
    assert aids_views.temporal_check_frames(result, 0.0) == []
    assert aids_views.temporal_check_frames(result, 1.01) == list(range(1, episode.num_frames))
    assert aids_views.temporal_check_frames(result, 1.01, fallback=False) == []
    floor = float(np.median(result.kappa[1:]))  # half the frames fall below this floor
    below = aids_views.floor_rejected_frames(result, kappa_floor=floor)
    assert below == [t for t in range(1, episode.num_frames) if result.kappa[t] < floor] != []
    assert sorted(below + aids_views.temporal_check_frames(result, 1.01, kappa_floor=floor)) == \
        list(range(1, episode.num_frames))
    assert aids_views.floor_rejected_frames(result, fallback=False, kappa_floor=floor) == []


def test_fault_table_summary_says_what_the_table_holds():
    def cell(rate):
        return {"episodes": 4, "success_rate": rate}
    table = {"full": {"none": cell(1.0), "collapse": cell(0.75)},
             "no gate": {"none": cell(0.25), "collapse": cell(0.0)},
             "no fallback": {"none": cell(1.0), "collapse": cell(0.5)}}
    text = aids_views.fault_table_summary(table)
    assert "'no gate' vs 'full': none 25% vs 100%, collapse 0% vs 75%" in text
    assert "already loses 75% on clean clips" in text
    assert ("'no fallback' vs 'full': none 100% vs 100%, collapse 50% vs 75%; on clean clips it does as well, "
            "so its deficits (collapse) come with the faults") in text
    assert "one episode moves a rate by 25%" in text
    table["no fallback"]["collapse"] = cell(0.75)
    assert "does as well as 'full' in every column" in aids_views.fault_table_summary(table)


# ----------------------------------------------------------------------------- geometry helpers


def test_gripper_wireframe_is_the_gripper_at_the_grasp():
    fingers = ArmDimensions()
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach straight down
    pose[:3, 3] = [0.1, -0.05, 0.03]
    ends = gripper_wireframe(pose, 0.04).reshape(4, 2, 3)
    left, right, palm, stub = ends
    # fingers: parallel to the approach axis, one finger thickness wider than the contacts, tips past the center
    np.testing.assert_allclose(np.linalg.norm(left[0] - right[0]), 0.04 + fingers.finger_thickness)
    np.testing.assert_allclose(left[1] - left[0], fingers.finger_length * pose[:3, 2], atol=1e-12)
    np.testing.assert_allclose((left[1] + right[1]) / 2, pose[:3, 3] + FINGERTIP_BEYOND_EE * pose[:3, 2], atol=1e-12)
    np.testing.assert_allclose(palm, [left[0], right[0]])
    assert stub[1][2] > stub[0][2]  # the wrist goes up, away from the table, for a top-down grasp


def test_lift_keypoints_matches_the_depth_back_projection(episode):
    rng = np.random.default_rng(0)
    uv = rng.integers(0, 64, size=(20, 2)).astype(float)
    lifted = lift_keypoints(uv, episode.depth[3], episode.K, episode.world_T_cam[3])
    grid = depth_to_points(episode.depth[3], episode.K, episode.world_T_cam[3])
    np.testing.assert_allclose(lifted, grid[uv[:, 1].astype(int), uv[:, 0].astype(int)], atol=1e-9)


# ----------------------------------------------------------------------------- rerun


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
def replay_states(episode, clean):
    from gem4d_lite.aids.pipeline import replay_actions
    from gem4d_lite.world.tasks import TaskSpec

    spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
    _, states = replay_actions(clean["result"], episode.layout(), spec, episode.joints[0], episode.gripper[0],
                               substeps=episode.config["substeps"])
    return states


@pytest.fixture(scope="module")
def rrd(episode, tight, replay_states, tmp_path_factory):
    """No config given: the thresholds drawn must be the result's own (`tight` moved kappa* and the floor)."""
    path = aids_views.log_aids(episode, tight["result"], tmp_path_factory.mktemp("rrd") / "aids.rrd",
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


# ----------------------------------------------------------------------------- meshcat








def full(path: str) -> str:
    return f"/meshcat/{path}"


@pytest.fixture(scope="module")
def page(episode, tight, replay_states, tmp_path_factory):
    path = aids_views.write_aids_html(episode, tight["result"], tmp_path_factory.mktemp("meshcat") / "aids.html",
                                      replay_states=replay_states)
    yield scene_commands(path.read_text(encoding="utf-8"))
    shared_visualizer()[ROOT].delete()  # leave the shared visualizer as other tests expect it


def test_page_has_the_candidate_grippers_and_the_chosen_one(page, tight):
    objs, poses = command_objects(page), command_transforms(page)
    result = tight["result"]
    candidates = aids_views.grasp_candidates(result)
    assert candidates is result.grasp_candidates and len(candidates) == result.num_grasp_candidates  # the pipeline's
    ranked = aids_views.best_ranked(candidates, result)
    assert ranked[0] == result.grasp.index  # the chosen grasp is the best-ranked candidate
    drawn = sorted(p for p in objs if p.startswith(full(f"{ROOT}/grasps/candidate_")))
    assert len(drawn) == len(ranked) == min(MAX_CANDIDATES, len(candidates)) > 0
    for rank, i in enumerate(ranked):
        wire = geometry_attribute(objs[full(f"{ROOT}/grasps/candidate_{rank:02d}")], "position")
        np.testing.assert_allclose(wire, gripper_wireframe(candidates.poses[i], candidates.widths[i]), atol=1e-6)
    grasp = result.grasp
    for part in ("left_finger", "right_finger", "palm"):
        assert objs[full(f"{ROOT}/grasps/chosen/{part}")]["geometries"][0]["type"] == "BoxGeometry"
    # the two fingers sit on either side of the chosen grasp center, along its closing (y) axis
    left, right = (poses[full(f"{ROOT}/grasps/chosen/{p}")][:3, 3] for p in ("left_finger", "right_finger"))
    np.testing.assert_allclose(np.linalg.norm(left - right), grasp.width + ArmDimensions().finger_thickness, atol=1e-9)
    np.testing.assert_allclose(abs((right - left) @ grasp.pose[:3, 1]), np.linalg.norm(right - left), atol=1e-9)


def test_page_has_one_triad_per_frame_in_the_source_color(page, tight, episode):
    objs, poses = command_objects(page), command_transforms(page)
    result = tight["result"]
    sources = result.recovered.source
    assert "fallback" in sources and "registration" in sources
    for t in range(episode.num_frames):
        path = full(f"{ROOT}/trajectory/frame_{t:03d}")
        np.testing.assert_allclose(poses[path], result.trajectory[t], atol=1e-9)
        colors = geometry_attribute(objs[path], "color")
        expected = np.array(FALLBACK_COLOR if sources[t] != "registration" else ACCEPTED_COLOR)
        np.testing.assert_allclose(colors[-1], expected, atol=1e-6)  # the approach axis: the full color
    path_points = geometry_attribute(objs[full(f"{ROOT}/trajectory/path")], "position")
    np.testing.assert_allclose(path_points, result.trajectory[:, :3, 3], atol=1e-6)


def test_page_has_the_lifted_keypoints(page, tight, episode):
    objs = command_objects(page)
    result = tight["result"]
    for t, uv in enumerate(result.gate.keypoints):
        expected = lift_keypoints(uv, episode.depth[t], episode.K, result.world_T_cam[t])
        path = full(f"{ROOT}/ee_keypoints/frame_{t:03d}")
        if len(expected):
            np.testing.assert_allclose(geometry_attribute(objs[path], "position"), expected, atol=1e-5)
        else:
            assert path not in objs


def test_page_animates_the_arm_replaying_the_actions(page, replay_states):
    (animation,) = [c for c in page if c["type"] == "set_animation"]
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in animation["animations"]}
    arm = default_arm()
    poses = arm.link_poses(np.stack([s.joints for s in replay_states]), np.array([s.gripper for s in replay_states]))
    for link in arm.link_meshes:
        keys = clips[full(f"{ROOT}/arm/{link}")][".position"]
        assert [k["time"] for k in keys] == list(range(len(replay_states)))
        np.testing.assert_allclose([k["value"] for k in keys], poses[link][:, :3, 3], atol=1e-9)
    block = [p for p in clips if p.startswith(full(f"{ROOT}/objects/"))]
    assert block, "the blocks move with the replay"
    held = replay_states[-1].held
    lifted = np.array([k["value"] for k in clips[full(f"{ROOT}/objects/{held}")][".position"]])
    assert lifted[-1][2] - lifted[0][2] > 0.05  # the picked block goes up in the replay


# ----------------------------------------------------------------------------- matplotlib


def _line_data(ax) -> list[np.ndarray]:
    return [np.asarray(line.get_ydata(), dtype=float) for line in ax.lines]


def test_gate_plot_draws_the_signals_thresholds_and_events(clean):
    result, config = clean["result"], clean["config"]
    fig = aids_views.gate_plot(result)  # the thresholds of result.config
    top, bottom = fig.axes[:2]
    assert any(len(y) == len(result.gate.retention) and np.allclose(y, result.gate.retention) for y in _line_data(top))
    assert any(len(y) == len(result.gate.drop) and np.allclose(y, result.gate.drop) for y in _line_data(bottom))
    assert any(np.allclose(y, config.gate.tau) for y in _line_data(top))
    assert any(np.allclose(y, -config.gate.delta) for y in _line_data(bottom))
    vertical = [line for line in bottom.lines if np.ptp(np.asarray(line.get_xdata(), dtype=float)) == 0
                and len(line.get_xdata()) == 2]
    assert sorted(line.get_xdata()[0] for line in vertical) == sorted(e.frame for e in result.gate.events)
    crosses = [line for line in top.lines if line.get_marker() == "x"]
    assert sorted((line.get_xdata()[0], line.get_ydata()[0]) for line in crosses) == \
        sorted((e.frame, result.gate.retention[e.frame]) for e in result.gate.events)  # the events sit on s_t


def test_gate_plot_refuses_a_result_without_a_gate(episode):
    from gem4d_lite.aids.pipeline import extract_actions

    failed = extract_actions(episode.rgb, episode.depth, episode.K, episode.world_T_cam[0], "pick up the purple block",
                             episode.joints[0])
    assert failed.gate is None
    with pytest.raises(ValueError, match="no gated track"):
        aids_views.gate_plot(failed)
    none = aids_views.grasp_candidates(failed)
    assert none.is_empty and "failed at grounding" in none.message


def test_pose_error_plot_shades_the_fallback_frames(tight):
    fig = aids_views.pose_error_plot(tight["report"])
    top = fig.axes[0]
    t_err = 1000 * tight["report"].translation_error
    assert any(np.allclose(y, t_err, equal_nan=True) for y in _line_data(top))
    assert len(top.patches) == len(tight["fallback_frames"])
    kappa_lines = _line_data(fig.axes[2])
    assert any(np.allclose(y, tight["result"].kappa) for y in kappa_lines)
    pose = tight["config"].pose  # kappa* and the floor of result.config, drawn as constants
    assert any(np.allclose(y, pose.kappa_star) for y in kappa_lines)
    assert any(np.allclose(y, pose.kappa_floor) for y in kappa_lines)
    given = aids_views.pose_error_plot(tight["report"], kappa_star=0.8)
    assert any(np.allclose(y, 0.8) for y in _line_data(given.axes[2]))


def test_fault_gallery_has_a_row_per_fault_with_the_faulty_frames(episode):
    faults = ["none", "drop", "collapse"]
    fig = aids_views.fault_gallery(episode, faults)
    F = episode.num_frames
    axes = np.array(fig.axes).reshape(len(faults), F)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == faults
    assert not axes[1, -1].axison and axes[1, -2].axison  # a dropped frame leaves the row one short
    titles = [ax.get_title() for ax in axes[2]]
    fake = aids_views.faulty_clip(episode, "collapse").source_frame
    assert [t.endswith("fake") for t in titles] == list(fake < 0)
    np.testing.assert_array_equal(axes[0, 3].images[0].get_array(), episode.rgb[3])


def test_other_figures_draw(episode, clean):
    """Smoke test: the grounding, mask-strip and grasp figures build on a real result."""
    result = clean["result"]
    assert len(aids_views.grounding_plot(episode.rgb[0], result).axes) == 1 + len(result.grounding.objects())
    assert len(aids_views.mask_strip(episode, result).axes) == episode.num_frames
    assert len(aids_views.grasp_plot(result).axes) == 2
