"""What an AIDS result says beyond its fields (eval/aids_readout.py): the frames of the temporal check and of
the kappa floor follow the thresholds, and a failed result has no grasp candidates, with the reason."""

import numpy as np
import pytest

from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.eval.aids_readout import floor_rejected_frames, grasp_candidates, temporal_check_frames


def test_temporal_check_frames_follows_kappa_star_and_the_floor(clean, episode):
    result = clean["result"]
    assert temporal_check_frames(result) == clean["checked_frames"]  # thresholds of result.config
    assert temporal_check_frames(result, 0.0) == []
    assert temporal_check_frames(result, 1.01) == list(range(1, episode.num_frames))
    assert temporal_check_frames(result, 1.01, fallback=False) == []
    floor = float(np.median(result.kappa[1:]))  # half the frames fall below this floor
    below = floor_rejected_frames(result, kappa_floor=floor)
    assert below == [t for t in range(1, episode.num_frames) if result.kappa[t] < floor] != []
    assert sorted(below + temporal_check_frames(result, 1.01, kappa_floor=floor)) == \
        list(range(1, episode.num_frames))
    assert floor_rejected_frames(result, fallback=False, kappa_floor=floor) == []


def test_a_failed_result_has_no_grasp_candidates_and_says_why(episode):
    failed = extract_actions(episode.rgb, episode.depth, episode.K, episode.world_T_cam[0], "pick up the purple block",
                             episode.joints[0])
    none = grasp_candidates(failed)
    assert none.is_empty and "failed at grounding" in none.message
