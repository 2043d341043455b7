"""The dual-criterion confidence-gated tracker (paper section 3.3).

Anchor keypoints V_t0 are sampled in the EE mask and tracked with the point tracker. At every
frame t the anchors still reliably tracked form V_t, and two signals are watched:

    retention  s_t  = |V_t| / |V_t0|  in [0, 1]
    drop      ds_t  = s_t - s_{t-1}

- gradual drift (s_t < tau): re-anchor: fresh keypoints from the most recent reliable mask
  (the previous frame's), tracked on from there;
- abrupt collapse (ds_t < -delta): re-ground: segment the EE anew in frame t (the stand-in for
  asking the vision-language model) and anchor fresh keypoints in that mask;
- otherwise the EE mask at t is propagated from the reliable keypoints (a point-prompted
  segmentation, the stand-in for SAM 2 with point prompts).
A frame whose predecessor ended with an empty EE mask is re-grounded too: there is no reliable
mask left to re-anchor from.

With the gate disabled (the ablation), the first anchors are tracked to the end and the mask
is always propagated from whichever of them survive; nothing is ever re-anchored or re-grounded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gem4d_lite.aids.config import GateConfig, SegmentationConfig, TrackerConfig
from gem4d_lite.aids.point_tracker import track_points
from gem4d_lite.aids.segmentation import ee_mask, prompted_mask


@dataclass
class GateEvent:
    frame: int
    kind: str  # "re-anchor" | "re-ground" | "lost"
    retention: float
    drop: float
    detail: str = ""


@dataclass
class GatedTrack:
    """Per-frame EE masks (F, H, W) bool, the signals s_t and ds_t (F,), keypoints and events."""

    masks: np.ndarray
    retention: np.ndarray  # s_t as measured, before the gate acts on it
    drop: np.ndarray  # ds_t = s_t - (retention of the anchors in use at t-1, after any intervention)
    keypoints: list[np.ndarray]  # per frame: (K_t, 2) reliable keypoint pixels
    events: list[GateEvent] = field(default_factory=list)


def sample_keypoints(mask: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Up to `count` pixels (K, 2) in (u, v) drawn without replacement from a mask."""
    v, u = np.nonzero(mask)
    if len(u) == 0:
        return np.zeros((0, 2))
    pick = rng.choice(len(u), size=min(count, len(u)), replace=False)
    return np.stack([u[pick], v[pick]], -1).astype(np.float64)


class _Anchors:
    """Keypoints anchored at one frame and their tracks to the end of the clip."""

    def __init__(self, frames, start: int, points: np.ndarray, tracker: TrackerConfig):
        self.start, self.count = start, len(points)
        if self.count:
            queries = np.concatenate([np.full((self.count, 1), float(start)), points], 1)
            result = track_points(frames, queries, tracker)
            self.tracks = result.tracks
            self.reliable = result.reliable(tracker.reliable_confidence)  # V_t: visible and confident
            self.reliable[start] = True
            # V_t is a subset of V_t0: once lost, an anchor stays lost
            self.reliable[start:] = np.logical_and.accumulate(self.reliable[start:], axis=0)

    def retention(self, t: int) -> float:
        return float(self.reliable[t].sum()) / self.count if self.count else 0.0

    def points(self, t: int) -> np.ndarray:
        return self.tracks[t][self.reliable[t]] if self.count else np.zeros((0, 2))


def track_ee(frames: np.ndarray, first_mask: np.ndarray, gate: GateConfig = GateConfig(),
             tracker: TrackerConfig = TrackerConfig(), segmentation: SegmentationConfig = SegmentationConfig(),
             rng: np.random.Generator | None = None) -> GatedTrack:
    """Propagate the EE mask of frame 0 through the clip with the dual-criterion gate."""
    rng = rng or np.random.default_rng(0)
    F, H, W = frames.shape[:3]
    masks = np.zeros((F, H, W), dtype=bool)
    masks[0] = first_mask
    retention, drop = np.ones(F), np.zeros(F)
    anchors = _Anchors(frames, 0, sample_keypoints(first_mask, gate.max_keypoints, rng), tracker)
    keypoints = [anchors.points(0)]
    events: list[GateEvent] = []
    in_use = 1.0  # retention of the anchors in use after the previous frame's intervention
    for t in range(1, F):
        retention[t] = anchors.retention(t)
        drop[t] = retention[t] - in_use
        in_use = retention[t]
        # a collapse usually also sinks s_t below tau: the drop test comes first, since re-anchoring
        # from the last mask cannot repair a frame whose content changed
        lost_before = not masks[t - 1].any()  # nothing left to re-anchor from: ask the grounding again
        if gate.enabled and (drop[t] < -gate.delta or lost_before):
            masks[t] = ee_mask(frames[t], segmentation)
            why = "EE lost in the previous frame, " if lost_before and drop[t] >= -gate.delta else ""
            events.append(GateEvent(t, "re-ground", retention[t], drop[t], f"{why}{int(masks[t].sum())} mask pixels"))
            anchors = _Anchors(frames, t, sample_keypoints(masks[t], gate.max_keypoints, rng), tracker)
            in_use = anchors.retention(t)
        elif gate.enabled and retention[t] < gate.tau:
            last_reliable = _latest_nonempty(masks, t)
            anchors = _Anchors(frames, last_reliable, sample_keypoints(masks[last_reliable], gate.max_keypoints, rng),
                               tracker)
            events.append(GateEvent(t, "re-anchor", retention[t], drop[t], f"from frame {last_reliable}"))
            masks[t] = prompted_mask(frames[t], anchors.points(t), segmentation)
            in_use = anchors.retention(t)
        else:
            masks[t] = prompted_mask(frames[t], anchors.points(t), segmentation)
        if not masks[t].any():
            events.append(GateEvent(t, "lost", retention[t], drop[t], "empty EE mask"))
        keypoints.append(anchors.points(t))
    return GatedTrack(masks, retention, drop, keypoints, events)


def _latest_nonempty(masks: np.ndarray, t: int) -> int:
    for k in range(t - 1, -1, -1):
        if masks[k].any():
            return k
    return 0
