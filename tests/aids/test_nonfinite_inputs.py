"""AIDS on non-finite or missing depth and intrinsics: flagged frames and failures that name the cause."""

import numpy as np
import pytest

from gem4d_lite.aids.faults import inject_fault
from gem4d_lite.aids.grounding import ground_scene
from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode


@pytest.fixture(scope="module")
def episode():
    """A held-out pick-up episode (64 x 64, 9 frames)."""
    return make_episode("pick_up_block", SEED_START["test"] + 300)


def _run(ep, depth=None, K=None, rgb=None):
    return extract_actions(ep.rgb if rgb is None else rgb, ep.depth if depth is None else depth,
                           ep.K if K is None else K, ep.world_T_cam[0], ep.instruction, ep.joints[0])


def _block_pixels(ep) -> np.ndarray:
    return ep.instance == ep.instance_names.index(ep.task_objects["block"])


def test_an_all_nan_depth_frame_is_flagged_and_treated_as_lost(episode):
    depth = episode.depth.copy()
    depth[3] = np.nan
    result = _run(episode, depth=depth)
    assert "frame 3 is not finite (depth is non-finite everywhere): treated as lost" in result.events
    assert not any(e.startswith(f"frame {t} is not") for t in (0, 1, 2, 4) for e in result.events)
    assert result.status == "ok", result.reason
    assert not result.estimates[3].ok and result.recovered.source[3] == "fallback"


def test_an_all_zero_depth_frame_is_flagged_too(episode):
    depth = episode.depth.copy()
    depth[5] = 0.0
    result = _run(episode, depth=depth)
    assert "frame 5 has no depth (zero or negative everywhere): treated as lost" in result.events


def test_an_all_nan_depth_frame_0_fails_at_input_naming_the_depth(episode):
    depth = episode.depth.copy()
    depth[0] = np.nan
    result = _run(episode, depth=depth)
    assert (result.status, result.stage) == ("failed", "input")
    assert result.reason == "frame 0 is not finite (depth is non-finite everywhere)"


def test_nan_depth_over_the_block_is_named_not_reported_as_out_of_view(episode):
    depth = episode.depth.copy()
    depth[_block_pixels(episode)] = np.nan
    result = _run(episode, depth=depth)
    assert (result.status, result.stage) == ("failed", "grounding")
    label = episode.task_objects["block"].replace("_", " ")
    assert result.reason == f"depth is non-finite over the {label} in 9 of 9 frames (frames 0-8)"
    assert "in view" not in result.reason


def test_nan_depth_over_the_block_in_some_frames_counts_them(episode):
    depth = episode.depth.copy()
    block = _block_pixels(episode)
    for t in (0, 1, 2, 6):
        depth[t][block[t]] = np.nan
    result = _run(episode, depth=depth)
    assert result.stage == "grounding"
    assert result.reason.endswith("in 4 of 9 frames (frames 0-2, 6)")


def test_zero_depth_over_the_block_is_named(episode):
    depth = episode.depth.copy()
    depth[_block_pixels(episode)] = 0.0
    result = _run(episode, depth=depth)
    assert result.stage == "grounding" and result.reason.startswith("depth is zero or negative over the")


def test_ground_scene_names_missing_depth(episode):
    depth = episode.depth[0].copy()
    block = _block_pixels(episode)[0]
    depth[block] = np.nan
    grounding = ground_scene(episode.rgb[0], depth, episode.K, episode.world_T_cam[0], episode.instruction)
    assert not grounding.target.found
    assert grounding.target.depthless >= block.sum() * 0.8
    assert grounding.target.reason.startswith("depth is non-finite or missing over all")


@pytest.mark.parametrize("entry, value, fragment", [((0, 0), np.nan, "K are not finite (1 of 9"),
                                                     ((1, 2), np.inf, "K are not finite (1 of 9"),
                                                     ((1, 1), 0.0, "non-positive focal lengths")])
def test_bad_intrinsics_fail_at_input(episode, entry, value, fragment):
    K = episode.K.copy()
    K[entry] = value
    result = _run(episode, K=K)
    assert (result.status, result.stage) == ("failed", "input") and fragment in result.reason


def test_extract_actions_leaves_the_callers_arrays_alone(episode):
    rgb = episode.rgb.astype(np.float32) / 255
    rgb[0] = np.nan
    depth = episode.depth.copy()
    depth[2] = np.nan
    before_rgb, before_depth = rgb.copy(), depth.copy()
    _run(episode, depth=depth, rgb=rgb)
    np.testing.assert_array_equal(rgb, before_rgb)
    np.testing.assert_array_equal(depth, before_depth)
    clean = episode.rgb.copy()
    _run(episode, depth=depth, rgb=clean)
    np.testing.assert_array_equal(clean, episode.rgb)


@pytest.mark.parametrize("strength", [np.nan, np.inf, -1.0])
def test_fault_strength_must_be_finite_and_non_negative(episode, strength):
    with pytest.raises(ValueError, match="strength must be a finite number >= 0"):
        inject_fault(episode.rgb, episode.depth, "blur", strength)


# what tests above check, as docs/bad_inputs.md's "## AIDS ..." section words it
DOC_FRAGMENTS = [
    "frame t is not finite (depth is non-finite everywhere): treated as lost",
    "frame t has no depth (zero or negative everywhere): treated as lost",
    "frame 0 is not finite (depth is non-finite everywhere)",
    "depth is non-finite over the red block in N of F frames (frames 0-2, 6)",
    "depth is zero or negative over the red block in frame 0",
    "the intrinsics K are not finite (n of 9 entries are NaN or inf)",
    "the intrinsics K have non-positive focal lengths",
    "strength must be a finite number >= 0",
]


def test_the_doc_describes_what_these_tests_check():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "bad_inputs.md").read_text()
    section = doc[doc.index("## AIDS on non-finite or missing depth and intrinsics"):]
    missing = [f for f in DOC_FRAGMENTS if f not in section]
    assert not missing, missing
