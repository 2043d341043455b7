"""rerun recording: every documented entity is in the file, one row per frame, with the episode's values,
and the logged camera (pinhole + pose) projects the 3D tracks onto the logged 2D tracks."""

from collections import defaultdict

import numpy as np
import pytest
from rerun.chunk import RrdReader

from gem4d_lite.geometry.camera import project, transform_points
from gem4d_lite.viz.plots import frame_point_cloud
from gem4d_lite.viz.rerun_log import ENTITY_PATHS, RERUN_PIXEL_OFFSET, log_episode
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import WorldConfig, make_episode
from gem4d_lite.world.robot_description import ARM_JOINTS

F = 5


@pytest.fixture(scope="module")
def episode():
    return make_episode("reach_target", 0, WorldConfig(num_frames=F))


def read_rrd(path) -> dict[tuple[str, str], dict]:
    """(entity path without the leading '/', component) -> {frame (None if static): arrow value of that row}."""
    out: dict[tuple[str, str], dict] = defaultdict(dict)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        frames = batch.column("frame").to_pylist() if "frame" in batch.schema.names else [None] * batch.num_rows
        for name in batch.schema.names:
            if ":" not in name:  # row ids and time columns
                continue
            column = batch.column(name)
            for row, frame in enumerate(frames):
                out[(entity, name)][frame] = column[row]
    return out


def rows(value, width: int) -> np.ndarray:
    """One logged batch of fixed-size vectors (e.g. Points2D:positions) as an (N, width) array."""
    return np.asarray(value.values.flatten().to_numpy(zero_copy_only=False)).reshape(-1, width)


def blob(value) -> np.ndarray:
    """The raw bytes (uint8) of one logged image buffer."""
    return value.values.flatten().to_numpy(zero_copy_only=False)


@pytest.fixture(scope="module")
def recording(episode, tmp_path_factory):
    path = log_episode(episode, tmp_path_factory.mktemp("rrd") / "episode.rrd")
    return read_rrd(path)


def test_every_documented_entity_is_logged(recording):
    entities = {entity for entity, _ in recording}
    expected = {p for name, p in ENTITY_PATHS.items() if name not in ("arm", "joints")}
    expected |= {f"world/arm/{link}" for link in default_arm().link_meshes}
    expected |= {f"plots/joints/{joint}" for joint in ARM_JOINTS}
    assert expected <= entities, sorted(expected - entities)


@pytest.mark.parametrize("entity, component", [
    ("rgb", "Image:buffer"), ("depth", "DepthImage:buffer"), ("instance", "SegmentationImage:buffer"),
    ("camera", "Transform3D:translation"), ("tracks_2d", "Points2D:positions"), ("points", "Points3D:positions"),
    ("tracks_3d", "Points3D:positions"), ("trails", "LineStrips3D:strips"), ("ee", "Transform3D:translation"),
    ("ee_trajectory", "LineStrips3D:strips"), ("gripper", "Scalars:scalars"),
])
def test_one_row_per_frame(recording, entity, component):
    assert sorted(recording[(ENTITY_PATHS[entity], component)]) == list(range(F))


def test_images_are_the_episode_frames(recording, episode):
    for f in range(F):
        rgb = blob(recording[(ENTITY_PATHS["rgb"], "Image:buffer")][f])
        depth = blob(recording[(ENTITY_PATHS["depth"], "DepthImage:buffer")][f])
        np.testing.assert_array_equal(rgb, episode.rgb[f].ravel())
        np.testing.assert_array_equal(depth.view(np.float32), episode.depth[f].ravel())


def test_2d_tracks_are_the_visible_tracks(recording, episode):
    for f in range(F):
        uv = rows(recording[(ENTITY_PATHS["tracks_2d"], "Points2D:positions")][f], 2)
        assert len(uv) == episode.visible[f].sum() > 0
        np.testing.assert_allclose(uv, episode.tracks[f, episode.visible[f]] + RERUN_PIXEL_OFFSET, atol=1e-4)


def test_3d_points_tracks_trails_and_ee_trajectory(recording, episode):
    P = episode.tracks.shape[1]
    for f in range(F):
        cloud = rows(recording[(ENTITY_PATHS["points"], "Points3D:positions")][f], 3)
        np.testing.assert_allclose(cloud, frame_point_cloud(episode, f)[0], atol=1e-5)
        tracks = rows(recording[(ENTITY_PATHS["tracks_3d"], "Points3D:positions")][f], 3)
        np.testing.assert_allclose(tracks, episode.track_points[f], atol=1e-6)
        trails = recording[(ENTITY_PATHS["trails"], "LineStrips3D:strips")][f].values  # P strips
        assert len(trails) == P
        assert all(len(strip) == f + 1 for strip in trails.to_pylist())
        ee_path = recording[(ENTITY_PATHS["ee_trajectory"], "LineStrips3D:strips")][f].values.to_pylist()
        np.testing.assert_allclose(np.array(ee_path[0]), episode.world_T_ee[: f + 1, :3, 3], atol=1e-6)


def test_poses_and_scalars_match_the_episode(recording, episode):
    for f in range(F):
        for entity, poses in (("camera", episode.world_T_cam), ("ee", episode.world_T_ee)):
            t = rows(recording[(ENTITY_PATHS[entity], "Transform3D:translation")][f], 3)[0]
            R = rows(recording[(ENTITY_PATHS[entity], "Transform3D:mat3x3")][f], 9)[0].reshape(3, 3, order="F")
            np.testing.assert_allclose(t, poses[f, :3, 3], atol=1e-6)
            np.testing.assert_allclose(R, poses[f, :3, :3], atol=1e-6)
        gripper = recording[(ENTITY_PATHS["gripper"], "Scalars:scalars")][f].values.to_numpy()
        np.testing.assert_allclose(gripper, [episode.gripper[f]])
        for j, joint in enumerate(ARM_JOINTS):
            angle = recording[(f"plots/joints/{joint}", "Scalars:scalars")][f].values.to_numpy()
            np.testing.assert_allclose(angle, [episode.joints[f, j]])


def test_logged_camera_projects_3d_tracks_onto_2d_tracks(recording, episode):
    """What the viewer does with the logged data: pinhole(K) o inverse(world_T_cam) maps world/tracks to the image."""
    K = rows(recording[(ENTITY_PATHS["pinhole"], "Pinhole:image_from_camera")][None], 9)[0].reshape(3, 3, order="F")
    xyz = recording[(ENTITY_PATHS["pinhole"], "Pinhole:camera_xyz")][None].as_py()
    assert xyz == [[3, 2, 5]]  # rerun's ViewDir codes: Right, Down, Forward (OpenCV)
    for f in range(F):
        t = rows(recording[(ENTITY_PATHS["camera"], "Transform3D:translation")][f], 3)[0]
        R = rows(recording[(ENTITY_PATHS["camera"], "Transform3D:mat3x3")][f], 9)[0].reshape(3, 3, order="F")
        world_T_cam = np.eye(4)
        world_T_cam[:3, :3], world_T_cam[:3, 3] = R, t
        points = rows(recording[(ENTITY_PATHS["tracks_3d"], "Points3D:positions")][f], 3).astype(np.float64)
        uv, _ = project(transform_points(np.linalg.inv(world_T_cam), points), K)
        uv_2d = rows(recording[(ENTITY_PATHS["tracks_2d"], "Points2D:positions")][f], 2)
        np.testing.assert_allclose(uv[episode.visible[f]], uv_2d, atol=1e-3)


def test_logging_twice_in_one_process_gives_two_complete_files(episode, tmp_path):
    first = log_episode(episode, tmp_path / "a.rrd", recording_name="first")
    second = log_episode(episode, tmp_path / "sub" / "b.rrd", recording_name="second")
    for path, app in ((first, "first"), (second, "second")):
        (store,) = RrdReader(path).recordings()
        assert store.application_id == app
        frames = read_rrd(path)[(ENTITY_PATHS["rgb"], "Image:buffer")]
        assert sorted(frames) == list(range(F))
