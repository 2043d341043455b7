"""The geometry-kinematics pose fallback (paper section 3.3).

Per frame the registration gives a pose with a confidence kappa_t. When kappa_t < kappa*,
the pose is checked against the pose recovered for the previous frame and rejected if

    ||T_t - T_{t-1}|| > eps_t   or   d_geo(R_t, R_{t-1}) > eps_R.

A lite addition: a fit with kappa below `kappa_floor` (it explains too few of the observed points,
as on a collapsed frame) is rejected whatever the jump, since at 9 frames per task eps_t must be
large (the EE moves up to 0.26 m between frames) and would let such a frame through.

A rejected (or missing) pose is recovered from geometry and time instead of the registration:
- translation: the 3D centroid of the EE-mask pixels lifted with depth, plus the offset between
  that centroid and the EE origin seen at the nearest accepted frame (the centroid of the visible
  gripper surface is not the grasp center); with no mask pixels, or when a single rejected frame's
  point lies more than `centroid_tolerance` from the linear interpolation between its accepted
  neighbors (a mask found in a corrupted frame can sit anywhere), the interpolation itself;
- rotation: slerp between the nearest accepted rotations before and after (or the one that exists).

The temporal check runs causally: a rejected frame's provisional pose (its centroid translation,
the last accepted rotation) is the reference for the next frame, so one bad frame does not make
every later, correct pose look like a jump. The final fill then uses accepted frames on both sides.
Rotations must be symmetry-unwrapped first (the gripper's half turn about its approach axis is the
same pose): `aids.trajectory.unwrap_symmetry`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.config import PoseConfig
from gem4d_lite.geometry.se3 import geodesic_distance, make_pose, slerp


@dataclass
class FramePose:
    """The pose estimate of one frame before the fallback decides."""

    world_T_ee: np.ndarray | None  # (4, 4), None when nothing was registered
    kappa: float
    mask_centroid: np.ndarray | None  # (3,) world centroid of the lifted EE mask, None when empty


@dataclass
class RecoveredTrajectory:
    world_T_ee: np.ndarray  # (F, 4, 4)
    accepted: np.ndarray  # (F,) bool: the registration's pose was kept
    source: list[str]  # per frame: "registration" | "fallback" | "held"
    reasons: list[str]  # per frame: why a pose was rejected ("" when accepted)


def _gate(estimate: FramePose, previous: np.ndarray | None, config: PoseConfig) -> str:
    """'' when the estimate is accepted, else the reason it is rejected."""
    if estimate.world_T_ee is None:
        return "no registration"
    if previous is not None and estimate.kappa < config.kappa_floor:
        return f"kappa {estimate.kappa:.2f} < floor {config.kappa_floor}"
    if estimate.kappa >= config.kappa_star or previous is None:
        return ""
    jump_t = float(np.linalg.norm(estimate.world_T_ee[:3, 3] - previous[:3, 3]))
    jump_R = float(geodesic_distance(estimate.world_T_ee[:3, :3], previous[:3, :3]))
    if jump_t > config.eps_t:
        return f"kappa {estimate.kappa:.2f} < {config.kappa_star} and translation jump {jump_t:.3f} m > {config.eps_t}"
    if jump_R > config.eps_R:
        return f"kappa {estimate.kappa:.2f} < {config.kappa_star} and rotation jump {jump_R:.2f} rad > {config.eps_R}"
    return ""


def recover_trajectory(estimates: list[FramePose], config: PoseConfig) -> RecoveredTrajectory:
    """Accept or reject each frame's pose, then fill the rejected ones (see the module docstring).

    Frame 0 must carry an accepted pose (the initial registration). With `config.fallback` off
    (the ablation) every registered pose is used as is and a missing one repeats the previous pose.
    """
    F = len(estimates)
    if estimates[0].world_T_ee is None:
        raise ValueError("frame 0 has no EE pose: the initial registration failed")
    accepted = np.zeros(F, dtype=bool)
    reasons = [""] * F
    previous = None  # the pose recovered at t-1, the reference of the temporal check
    last_accepted = None
    for t, est in enumerate(estimates):
        if config.fallback:
            reason = _gate(est, previous, config)
        else:
            reason = "" if est.world_T_ee is not None else "no registration"
        reasons[t], accepted[t] = reason, reason == ""
        if accepted[t]:
            previous = last_accepted = est.world_T_ee
        elif last_accepted is not None:  # provisional (causal) recovery: centroid + offset, last rotation
            provisional = _fill(t, int(np.nonzero(accepted[:t])[0][-1]), None, estimates)
            if np.linalg.norm(provisional[:3, 3] - last_accepted[:3, 3]) > config.eps_t:
                provisional = last_accepted  # the mask itself jumped: a corrupted frame, not a motion
            previous = provisional
    poses = np.zeros((F, 4, 4))
    source = ["registration"] * F
    if not config.fallback:
        for t in range(F):
            poses[t] = estimates[t].world_T_ee if accepted[t] else poses[t - 1]
            source[t] = "registration" if accepted[t] else "held"
        return RecoveredTrajectory(poses, accepted, source, reasons)
    good = np.nonzero(accepted)[0]
    for t in range(F):
        if accepted[t]:
            poses[t] = estimates[t].world_T_ee
            continue
        before, after = good[good < t], good[good > t]
        a = before[-1] if len(before) else None
        b = after[0] if len(after) else None
        poses[t] = _fill(t, a, b, estimates, config.centroid_tolerance)
        source[t] = "fallback"
    return RecoveredTrajectory(poses, accepted, source, reasons)


def _fill(t: int, a: int | None, b: int | None, estimates: list[FramePose],
          centroid_tolerance: float = np.inf) -> np.ndarray:
    """Pose of rejected frame t from the accepted frames a < t < b (either may be None)."""
    Ra = estimates[a].world_T_ee[:3, :3] if a is not None else None
    Rb = estimates[b].world_T_ee[:3, :3] if b is not None else None
    if Ra is not None and Rb is not None:
        s = (t - a) / (b - a)
        rotation = slerp(Ra, Rb, s)
    else:
        rotation = Ra if Ra is not None else Rb
    nearest = a if b is None or (a is not None and t - a <= b - t) else b
    near = estimates[nearest]
    interpolated = None  # a kinematic prediction, only trusted across a short gap
    if a is not None and b is not None and b - a <= 2:
        s = (t - a) / (b - a)
        interpolated = (1 - s) * estimates[a].world_T_ee[:3, 3] + s * estimates[b].world_T_ee[:3, 3]
    centroid = estimates[t].mask_centroid
    if interpolated is not None:
        translation = interpolated
    elif a is not None and b is not None:
        s = (t - a) / (b - a)
        translation = (1 - s) * estimates[a].world_T_ee[:3, 3] + s * estimates[b].world_T_ee[:3, 3]
    else:
        translation = near.world_T_ee[:3, 3]
    if centroid is not None and near.mask_centroid is not None:
        from_mask = centroid + (near.world_T_ee[:3, 3] - near.mask_centroid)
        # a mask from a corrupted frame can sit anywhere: trust it only near the kinematic interpolation
        if interpolated is None or np.linalg.norm(from_mask - interpolated) <= centroid_tolerance:
            translation = from_mask
    return make_pose(rotation, translation)
