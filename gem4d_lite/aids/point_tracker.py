"""The CoTracker3 stand-in: pyramidal Lucas-Kanade with a forward-backward check.

`track_points(frames, queries)` takes CoTracker's inputs (a clip and queries [t, u, v]: a frame
index and a pixel) and returns CoTracker's three outputs per frame and point: a position, a
visibility flag and a confidence in [0, 1].

How it works (OpenCV's `calcOpticalFlowPyrLK`):

1. Every frame is converted to gray (or kept RGB with `config.color`) and upscaled by
   `config.upsample` (64 x 64 is small for an LK window); positions are mapped with pixel centers
   kept at integers, `u_up = s (u + 0.5) - 0.5`, and mapped back the same way.
2. From each query's frame the tracker walks forward to the last frame and backward to frame 0,
   one frame at a time. Each step runs LK from the point's *anchor* (its last reliable frame and
   position) to the next frame, then LK back from the result to the anchor frame.
3. The step is accepted (the point is visible there) when both LK calls report status 1, the
   forward-backward error |back - anchor| is below `config.forward_backward_px` (pixels of the
   original frame) and the new position lies inside the image. An accepted step that is also
   confident (confidence > 0.5, see below) moves the anchor, so a well-tracked point is chained
   frame to frame; a visible but doubtful match is reported and not built upon.
4. After a loss, the point is "invisible" and its reported position is held at the anchor (its
   last reliable position). The anchor stays put, so in each later frame the tracker tries to
   re-acquire the point by matching the anchor frame's patch directly into that frame; when the
   forward-backward check passes again, the point is visible again and tracking continues from
   there. A point hidden by the arm for a few frames therefore comes back, and one corrupted frame
   costs about that frame only (a noise frame: ~90 % lost there, none confident, most back after).

Confidence: `exp(-0.5 (fb / forward_backward_px)^2) * exp(-photometric / photometric_scale)`,
with fb the forward-backward error and `photometric` LK's mean absolute gray-level difference
between the anchor patch and the tracked patch; 1 at the query, 0 where the point is lost.
Every visible point has fb below the threshold, so its first factor exceeds exp(-0.5) = 0.61; the
second factor flags matches that are geometrically consistent but look different (lighting,
partial occlusion). Suggested use, as with CoTracker: `reliable = visible & (confidence > 0.5)`
(`PointTracks.reliable()`).

Degenerate frames: a constant frame has no texture, so every point is lost there (and
re-acquired after it); float frames, NaN frames or a wrong shape raise ValueError.

What it cannot do (`gem4d-lite bench --tracker`, 32 held-out episodes): table and object points
(< 2 px of motion per frame) reach delta_avg ~0.8 against the exact tracks, but the arm and the
gripper move 5 px per frame (median; up to ~25 px) in a 9-frame episode, beyond what LK follows
reliably: gripper points score ~0.06, arm points ~0.38. LK also refuses flat, textureless
windows (the aperture problem of paper Eq. 1): those whose gradient matrix has a smallest
eigenvalue below `config.min_eigenvalue` are lost.

Speed: two LK calls per frame step and anchor frame, so the cost grows slowly with the number of
points: a 9-frame 64 x 64 clip with ~130 points takes ~15-25 ms on a busy 2-core CPU (gray;
`config.color` ~2.5x).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gem4d_lite.aids.config import TrackerConfig


@dataclass(frozen=True)
class PointTracks:
    """Tracker output for F frames and N query points (CoTracker's three outputs).

    tracks: (F, N, 2) float32 pixels (u, v); where a point is lost, its last reliable position.
    visible: (F, N) bool, True where the point was tracked and passed the forward-backward check.
    confidence: (F, N) float32 in [0, 1]; 0 where not visible, 1 at each point's query frame.
    """

    tracks: np.ndarray
    visible: np.ndarray
    confidence: np.ndarray

    @property
    def num_frames(self) -> int:
        return self.tracks.shape[0]

    @property
    def num_points(self) -> int:
        return self.tracks.shape[1]

    def reliable(self, min_confidence: float = TrackerConfig.reliable_confidence) -> np.ndarray:
        """(F, N) bool: visible and confident (CoTracker practice: visibility * confidence > cut)."""
        return self.visible & (self.confidence > min_confidence)


def track_points(frames: np.ndarray, queries: np.ndarray, config: TrackerConfig = TrackerConfig()) -> PointTracks:
    """Track query points through a clip with pyramidal LK and a forward-backward check.

    Args:
        frames: (F, H, W, 3) uint8 RGB clip.
        queries: (N, 3) [t, u, v]: t an integer frame index, (u, v) the pixel in frame t
            (u = column, v = row, pixel centers at integers), inside the image.
        config: LK window, pyramid levels, forward-backward threshold, upsampling.
    Returns:
        PointTracks with (F, N) entries; see the module docstring for the loss/re-acquire rule.
    Raises:
        ValueError: wrong shapes or dtype, NaN / inf frames, queries outside the clip.
    """
    _check_config(config)
    frames = _check_frames(frames)
    F, H, W = frames.shape[:3]
    query_frame, query_uv = _check_queries(queries, F, H, W)
    N = len(query_frame)
    tracks = np.zeros((F, N, 2), np.float32)
    visible = np.zeros((F, N), bool)
    confidence = np.zeros((F, N), np.float32)
    if N == 0:
        return PointTracks(tracks, visible, confidence)

    s = config.upsample
    images = [_prepare(frame, s, config.color) for frame in frames]
    points = np.arange(N)
    tracks[query_frame, points] = query_uv
    visible[query_frame, points] = True
    confidence[query_frame, points] = 1.0
    for direction in (+1, -1):
        anchor_frame = query_frame.copy()
        anchor_uv = query_uv.astype(np.float32).copy()
        targets = range(1, F) if direction > 0 else range(F - 2, -1, -1)
        for target in targets:
            active = np.flatnonzero(direction * (target - query_frame) > 0)
            for a in np.unique(anchor_frame[active]):
                idx = active[anchor_frame[active] == a]
                uv, ok, conf = _lk_step(images[a], images[target], anchor_uv[idx], (W, H), config)
                tracks[target, idx] = np.where(ok[:, None], uv, anchor_uv[idx])
                visible[target, idx] = ok
                confidence[target, idx] = conf
                moved = ok & (conf > config.reliable_confidence)  # only a confident match becomes the anchor
                anchor_frame[idx[moved]] = target
                anchor_uv[idx[moved]] = uv[moved]
    return PointTracks(tracks, visible, confidence)


# ---------------------------------------------------------------------------------------------
# one LK step


def _lk_step(
    source: np.ndarray, target: np.ndarray, uv: np.ndarray, size: tuple[int, int], config: TrackerConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LK from `source` to `target` and back, for points uv (n, 2) in original pixels.

    Returns the tracked positions (n, 2) float32 in original pixels, the accepted flags (n,) bool
    and the confidences (n,) float32 (0 where not accepted).
    """
    s = config.upsample
    lk = dict(
        winSize=(config.window, config.window),
        maxLevel=config.pyramid_levels - 1,  # OpenCV counts levels above the base image
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
        minEigThreshold=config.min_eigenvalue,
    )
    start = _to_upscaled(uv, s).reshape(-1, 1, 2)
    ahead, status, photometric = cv2.calcOpticalFlowPyrLK(source, target, start, None, **lk)
    back, status_back, _ = cv2.calcOpticalFlowPyrLK(target, source, ahead, None, **lk)
    new_uv = _from_upscaled(ahead.reshape(-1, 2), s)
    fb_error = np.linalg.norm(back.reshape(-1, 2) - start.reshape(-1, 2), axis=1) / s  # original pixels
    W, H = size
    inside = (new_uv[:, 0] >= -0.5) & (new_uv[:, 0] <= W - 0.5) & (new_uv[:, 1] >= -0.5) & (new_uv[:, 1] <= H - 0.5)
    ok = (status.ravel() == 1) & (status_back.ravel() == 1) & (fb_error < config.forward_backward_px) & inside
    ok &= np.isfinite(new_uv).all(axis=1)
    conf = np.zeros(len(uv), np.float32)
    fb_term = np.exp(-0.5 * (fb_error[ok] / config.forward_backward_px) ** 2)
    photo_term = np.exp(-np.maximum(photometric.ravel()[ok], 0.0) / config.photometric_scale)
    conf[ok] = fb_term * photo_term
    return new_uv.astype(np.float32), ok, conf


def _prepare(frame: np.ndarray, s: int, color: bool) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (s H, s W) uint8 gray, or (s H, s W, 3) RGB when `color`.

    Bilinear upscaling with OpenCV's half-pixel centers, matching `_to_upscaled`.
    """
    image = np.ascontiguousarray(frame) if color else cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
    if s == 1:
        return image
    return cv2.resize(image, None, fx=s, fy=s, interpolation=cv2.INTER_LINEAR)


def _to_upscaled(uv: np.ndarray, s: int) -> np.ndarray:
    return (s * (uv + 0.5) - 0.5).astype(np.float32)


def _from_upscaled(uv: np.ndarray, s: int) -> np.ndarray:
    return (uv + 0.5) / s - 0.5


# ---------------------------------------------------------------------------------------------
# input checks


def _check_config(config: TrackerConfig) -> None:
    if not (isinstance(config.window, (int, np.integer)) and config.window >= 3 and config.window % 2 == 1):
        raise ValueError(f"TrackerConfig.window must be an odd integer >= 3, got {config.window!r}")
    if not (isinstance(config.upsample, (int, np.integer)) and config.upsample >= 1):
        raise ValueError(f"TrackerConfig.upsample must be an integer >= 1, got {config.upsample!r}")
    if not config.pyramid_levels >= 1:
        raise ValueError(f"TrackerConfig.pyramid_levels must be >= 1, got {config.pyramid_levels!r}")
    if not (config.forward_backward_px > 0 and config.photometric_scale > 0):
        raise ValueError("TrackerConfig.forward_backward_px and photometric_scale must be positive")


def _check_frames(frames: np.ndarray) -> np.ndarray:
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must have shape (F, H, W, 3), got {frames.shape}")
    F, H, W = frames.shape[:3]
    if F < 1 or H < 2 or W < 2:
        raise ValueError(f"frames must hold at least one frame of at least 2 x 2 pixels, got {frames.shape}")
    if frames.dtype != np.uint8:
        if np.issubdtype(frames.dtype, np.floating):
            bad = np.flatnonzero(~np.isfinite(frames).reshape(F, -1).all(axis=1))
            if bad.size:
                raise ValueError(f"frames {bad[:8].tolist()} contain NaN or inf values")
        raise ValueError(f"frames must be uint8 RGB in [0, 255], got dtype {frames.dtype} "
                         "(convert, e.g. np.clip(x, 0, 255).round().astype(np.uint8))")
    return np.ascontiguousarray(frames)


def _check_queries(queries: np.ndarray, F: int, H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """-> query frames (N,) int64 and query pixels (N, 2) float64."""
    queries = np.asarray(queries, dtype=np.float64)
    if queries.ndim != 2 or queries.shape[1] != 3:
        raise ValueError(f"queries must have shape (N, 3) [t, u, v], got {queries.shape}")
    if not np.isfinite(queries).all():
        bad = np.flatnonzero(~np.isfinite(queries).all(axis=1))
        raise ValueError(f"queries rows {bad[:8].tolist()} are not finite")
    t = np.round(queries[:, 0])
    if np.abs(queries[:, 0] - t).max(initial=0.0) > 1e-6:
        raise ValueError("query frame indices t must be integers")
    if (t < 0).any() or (t > F - 1).any():
        raise ValueError(f"query frames must lie in [0, {F - 1}], got range [{t.min():g}, {t.max():g}]")
    u, v = queries[:, 1], queries[:, 2]
    outside = (u < -0.5) | (u > W - 0.5) | (v < -0.5) | (v > H - 0.5)
    if outside.any():
        raise ValueError(f"queries rows {np.flatnonzero(outside)[:8].tolist()} lie outside the "
                         f"{W} x {H} image (u in [-0.5, {W - 0.5}], v in [-0.5, {H - 0.5}])")
    return t.astype(np.int64), queries[:, 1:3]
