"""Fault injection changes what it says and nothing else."""

import numpy as np
import pytest

from gem4d_lite.aids.faults import FAULTS, inject_fault


@pytest.fixture(scope="module")
def clip(episodes_by_task):
    ep = episodes_by_task["pick_up_block"]
    return ep.rgb, ep.depth, ep.instance == ep.instance_names.index("gripper")


@pytest.mark.parametrize("fault", FAULTS)
def test_frame_zero_is_never_touched(clip, fault):
    rgb, depth, masks = clip
    out = inject_fault(rgb, depth, fault, rng=np.random.default_rng(1), ee_masks=masks)
    assert np.array_equal(out.rgb[0], rgb[0]) and np.array_equal(out.depth[0], depth[0])
    assert len(out.rgb) == len(out.depth) == len(out.source_frame)


def test_each_fault_does_what_it_says(clip):
    rgb, depth, masks = clip
    rng = lambda: np.random.default_rng(3)  # noqa: E731
    assert np.array_equal(inject_fault(rgb, depth, "none").rgb, rgb)
    blur = inject_fault(rgb, depth, "blur", rng=rng())
    assert np.array_equal(blur.depth, depth) and np.abs(blur.rgb[1:].astype(int) - rgb[1:]).mean() > 2
    drop = inject_fault(rgb, depth, "drop", rng=rng())
    assert len(drop.rgb) == len(rgb) - 1 and len(set(drop.source_frame)) == len(rgb) - 1
    dup = inject_fault(rgb, depth, "duplicate", rng=rng())
    t = int(np.nonzero(dup.source_frame != np.arange(len(rgb)))[0][0])
    assert np.array_equal(dup.rgb[t], rgb[t - 1])
    collapse = inject_fault(rgb, depth, "collapse", rng=rng())
    t = int(np.nonzero(collapse.source_frame < 0)[0][0])
    assert np.abs(collapse.rgb[t].astype(int) - rgb[t]).mean() > 20
    others = [k for k in range(len(rgb)) if k != t]
    assert np.array_equal(collapse.rgb[others], rgb[others])
    occ = inject_fault(rgb, depth, "occlusion", rng=rng(), ee_masks=masks)
    changed = np.any(occ.rgb != rgb, axis=-1)
    hidden = (changed & masks).sum() / masks[changed.any(axis=(1, 2))].sum()
    assert 0.2 < hidden < 0.9  # part of the gripper, not all of it


def test_unknown_fault_is_refused(clip):
    with pytest.raises(ValueError, match="unknown fault"):
        inject_fault(clip[0], clip[1], "glitter")


@pytest.mark.parametrize("fault", FAULTS)
def test_every_frame_carries_a_true_pose(episodes_by_task, fault):
    """A frame is scored against the original frame it shows; a fake (collapse) against the frame it was faked
    from, so no frame is left without a truth."""
    ep = episodes_by_task["pick_up_block"]
    masks = ep.instance == ep.instance_names.index("gripper")
    out = inject_fault(ep.rgb, ep.depth, fault, rng=np.random.default_rng(3), ee_masks=masks, world_T_ee=ep.world_T_ee)
    assert out.truth_frame.shape == out.source_frame.shape and (out.truth_frame >= 0).all()
    shown = out.source_frame >= 0
    np.testing.assert_array_equal(out.truth_frame[shown], out.source_frame[shown])
    np.testing.assert_array_equal(out.world_T_ee, ep.world_T_ee[out.truth_frame])
    if fault == "collapse":
        t = int(np.nonzero(~shown)[0][0])
        assert out.truth_frame[t] == t  # faked from its own frame's patches, at its own time
        np.testing.assert_array_equal(out.world_T_ee[t], ep.world_T_ee[t])
    else:
        assert shown.all()
    assert inject_fault(ep.rgb, ep.depth, fault, rng=np.random.default_rng(3), ee_masks=masks).world_T_ee is None
    with pytest.raises(ValueError, match="world_T_ee"):
        inject_fault(ep.rgb, ep.depth, fault, world_T_ee=ep.world_T_ee[:2])
