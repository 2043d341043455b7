"""meshcat scene: the static page carries one point cloud per frame (with the right points), the visible track
segments, one EE triad per frame at world_T_ee, every arm link, and an animation that follows the episode."""

from pathlib import Path

import numpy as np
import pytest

from gem4d_lite.viz import meshcat_scene
from gem4d_lite.viz.meshcat_scene import (ROOT, command_objects, command_transforms, frame_group, geometry_attribute,
                                          scene_commands, track_segments, write_scene_html)
from gem4d_lite.viz.plots import frame_point_cloud
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import WorldConfig, make_episode

F = 5


@pytest.fixture(scope="module")
def episode():
    return make_episode("reach_target", 0, WorldConfig(num_frames=F))


@pytest.fixture(scope="module")
def html(episode, tmp_path_factory):
    path = write_scene_html(episode, tmp_path_factory.mktemp("meshcat") / "scene.html")
    return path.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def commands(html):
    return scene_commands(html)








def full(path: str) -> str:
    return f"/meshcat/{path}"


def test_page_is_standalone_and_carries_the_scene(html, commands):
    viewer_js = Path(meshcat_scene.meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    assert html.lstrip().startswith("<!DOCTYPE html>")
    assert len(html) > viewer_js.stat().st_size + 500_000  # viewer JS plus ~0.5 MB of episode data
    assert "MeshCat.Viewer" in html and "http://" not in html.split("<script>", 2)[2]  # nothing fetched from the web
    assert sum(c["type"] == "set_animation" for c in commands) == 1


def test_one_point_cloud_per_frame_with_the_frames_points(commands, episode):
    objs = command_objects(commands)
    for f in range(F):
        cloud = objs[full(f"{frame_group('points', f)}/cloud")]
        assert cloud["object"]["type"] == "Points"
        points, rgb = frame_point_cloud(episode, f)
        np.testing.assert_allclose(geometry_attribute(cloud, "position"), points, atol=1e-6)
        np.testing.assert_allclose(geometry_attribute(cloud, "color"), rgb / 255.0, atol=1e-6)
    assert not any(full(frame_group("points", F)) in p for p in objs)


def test_track_segments_are_the_visible_steps(commands, episode):
    segments = command_objects(commands)[full(f"{ROOT}/tracks/segments")]
    assert segments["object"]["type"] == "LineSegments"
    ends = geometry_attribute(segments, "position")
    both = episode.visible[:-1] & episode.visible[1:]
    assert len(ends) == 2 * both.sum() > 0
    np.testing.assert_allclose(ends, track_segments(episode)[0], atol=1e-6)
    # the first segment of the first visible step joins that track's points in consecutive frames
    step, track = np.argwhere(both)[0]
    np.testing.assert_allclose(ends[:2], episode.track_points[[step, step + 1], track], atol=1e-6)


def test_one_triad_per_frame_at_the_ee_pose(commands, episode):
    objs, poses = command_objects(commands), command_transforms(commands)
    for f in range(F):
        path = full(frame_group("ee", f))
        assert objs[path]["object"]["type"] == "LineSegments"  # meshcat's triad
        np.testing.assert_allclose(poses[path], episode.world_T_ee[f], atol=1e-9)
    trajectory = geometry_attribute(objs[full(f"{ROOT}/ee/trajectory")], "position")
    np.testing.assert_allclose(trajectory, episode.world_T_ee[:, :3, 3], atol=1e-6)


def test_every_arm_link_is_drawn_gray_or_magenta(commands):
    objs = command_objects(commands)
    arm = default_arm()
    for link, mesh in arm.link_meshes.items():
        obj = objs[full(f"{ROOT}/arm/{link}/mesh")]
        assert len(geometry_attribute(obj, "position")) == len(mesh.vertices)
        color = obj["materials"][0]["color"]
        red, green, blue = color >> 16, (color >> 8) & 255, color & 255
        if link in ("hand", "left_finger_link", "right_finger_link"):
            assert red > 180 and blue > 150 and green < 60, f"{link} is not magenta: {color:06x}"
        else:
            assert abs(red - green) < 20 and abs(green - blue) < 20, f"{link} is not gray: {color:06x}"


def test_animation_shows_each_cloud_in_its_frame_and_moves_the_arm(commands, episode):
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in animation["animations"]}
    for f in range(F):
        keys = clips[full(frame_group("points", f))][".visible"]
        assert [k["time"] for k in keys] == list(range(F))
        assert [k["value"] for k in keys] == [k == f for k in range(F)]
    link_poses = default_arm().link_poses(episode.joints, episode.gripper)
    for link in default_arm().link_meshes:
        keys = clips[full(f"{ROOT}/arm/{link}")][".position"]
        np.testing.assert_allclose([k["value"] for k in keys], link_poses[link][:, :3, 3], atol=1e-9)
    hand = np.array([k["value"] for k in clips[full(f"{ROOT}/arm/hand")][".position"]])
    assert np.linalg.norm(hand[-1] - hand[0]) > 0.02  # the arm really moves over the episode


def test_rebuilding_on_the_shared_visualizer_replaces_the_episode(episode):
    vis = meshcat_scene.shared_visualizer()
    assert meshcat_scene.shared_visualizer() is vis  # one server per process
    short = make_episode("reach_target", 1, WorldConfig(num_frames=3))
    meshcat_scene.episode_scene(short)
    objs = command_objects(scene_commands(vis.static_html()))
    clouds = [p for p in objs if p.startswith(full(f"{ROOT}/points/"))]
    assert len(clouds) == 3  # the 5-frame episode drawn earlier is gone
