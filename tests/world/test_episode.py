"""The Episode data contract (docs/design.md §5 Data contract), determinism and files."""

import numpy as np
import pytest

from gem4d_lite.world.episode import WorldConfig, load_episode, make_episode, save_episode
from gem4d_lite.world.tasks import TASKS


def test_fields_shapes_and_dtypes(episodes_by_task):
    for task, ep in episodes_by_task.items():
        F, H, W = 9, 64, 64
        P = ep.tracks.shape[1]
        assert P == 256
        assert ep.task == task and isinstance(ep.instruction, str)
        assert ep.rgb.shape == (F, H, W, 3) and ep.rgb.dtype == np.uint8
        assert ep.depth.shape == (F, H, W) and ep.depth.dtype == np.float32
        assert np.all(np.isfinite(ep.depth)) and ep.depth.min() > 0.05 and ep.depth.max() < 5.0
        assert ep.instance.shape == (F, H, W) and ep.instance.dtype == np.int16
        assert ep.instance.min() >= 0 and ep.instance.max() < len(ep.instance_names)
        assert ep.K.shape == (3, 3)
        assert ep.world_T_cam.shape == (F, 4, 4) and ep.world_T_ee.shape == (F, 4, 4)
        assert ep.gripper.shape == (F,) and ep.joints.shape == (F, 6)
        assert ep.tracks.shape == (F, P, 2) and ep.tracks.dtype == np.float32
        assert ep.visible.shape == (F, P) and ep.visible.dtype == bool
        assert ep.track_points.shape == (F, P, 3) and ep.track_owner.shape == (P,)
        for name, poses in ep.object_poses.items():
            assert poses.shape == (F, 4, 4), name
            assert name in ep.instance_names
        for role, name in ep.task_objects.items():
            assert name in ep.object_poses, (role, name)


def test_instruction_names_the_objects(episodes_by_task):
    for ep in episodes_by_task.values():
        for name in ep.task_objects.values():
            color, kind = name.split("_")
            assert color in ep.instruction and kind in ep.instruction


def test_every_instance_in_view_is_drawn(episodes_by_task):
    ep = episodes_by_task["pick_up_block"]
    seen = {ep.instance_names[i] for i in np.unique(ep.instance)}
    assert {"table", "gripper", ep.task_objects["block"]} <= seen


def test_same_seed_same_bits_other_seed_differs():
    a, b = make_episode("slide_block_to_target", 11), make_episode("slide_block_to_target", 11)
    for name in ("rgb", "depth", "instance", "world_T_cam", "joints", "tracks", "visible", "track_points"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = make_episode("slide_block_to_target", 12)
    assert not np.array_equal(a.rgb, c.rgb)


def test_save_load_round_trip(tmp_path, episodes_by_task):
    ep = episodes_by_task["put_block_in_bin"]
    back = load_episode(save_episode(ep, tmp_path / "ep.npz"))
    assert back.instruction == ep.instruction and back.instance_names == ep.instance_names
    assert np.array_equal(back.rgb, ep.rgb) and np.array_equal(back.track_owner, ep.track_owner)
    for name in ep.object_poses:
        assert np.array_equal(back.object_poses[name], ep.object_poses[name])


def test_corrupt_episode_file_names_the_file(tmp_path):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="broken.npz"):
        load_episode(bad)


@pytest.mark.parametrize("kwargs, message", [
    ({"width": 7}, "bad resolution"), ({"height": 4096}, "bad resolution"), ({"width": 64.5}, "bad resolution"),
    ({"num_frames": 1}, "num_frames"),
])
def test_bad_config_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        WorldConfig(**kwargs)


def test_unknown_task_lists_the_known_ones():
    with pytest.raises(ValueError, match="known tasks: " + ", ".join(TASKS)):
        make_episode("juggle", 0)


def test_too_few_frames_for_the_task_is_an_error():
    with pytest.raises(ValueError, match="too few"):
        make_episode("put_block_in_bin", 0, WorldConfig(num_frames=4))


def test_other_resolution_and_static_camera():
    from gem4d_lite.world.camera_motion import CameraMotion

    ep = make_episode("reach_target", 5, WorldConfig(width=96, height=48, num_frames=6, num_tracks=32,
                                                     camera=CameraMotion(mode="static")))
    assert ep.rgb.shape == (6, 48, 96, 3)
    assert np.abs(ep.world_T_cam - ep.world_T_cam[:1]).max() == 0.0
