"""The scripted expert: task keyframes -> per-frame EE poses -> IK -> a joint trajectory.

Keyframe times are snapped to frames; between two keyframes the EE pose is interpolated
(straight line in translation, slerp in rotation) and the opening linearly. All frames are
solved in one batched pytorch-kinematics call from a few elbow-up seeds, and each frame
keeps the converged solution closest to the previous frame's, so the arm does not jump
between IK branches. A layout the expert cannot plan raises `PlanningError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.geometry.se3 import interpolate_pose
from gem4d_lite.world.arm import ToyArm
from gem4d_lite.world.tasks import Keyframe

# Elbow-up configurations that start the IK (the first one is the home posture).
IK_SEEDS = np.array([
    [0.0, -1.5, 1.9, 0.0, 1.17, 0.0],
    [0.0, -0.9, 2.2, 0.0, 0.3, 0.0],
    [0.4, -0.5, 1.1, 0.0, 1.0, 0.4],
    [-0.4, -0.5, 1.1, 0.0, 1.0, -0.4],
])
MAX_JOINT_STEP = 1.4  # rad per frame; a larger jump means an IK branch switch


class PlanningError(RuntimeError):
    """The expert found no feasible joint trajectory for this layout."""


@dataclass
class ExpertPlan:
    world_T_ee: np.ndarray  # (F, 4, 4) EE goals per frame
    joints: np.ndarray  # (F, 6) joint targets per frame
    gripper: np.ndarray  # (F,) commanded opening per frame, meters
    key_frames: np.ndarray  # (K,) frame index of each keyframe


def keyframe_indices(keyframes: list[Keyframe], num_frames: int) -> np.ndarray:
    """Frame index of each keyframe: the nearest frame, pushed apart so that they strictly increase.

    Raises ValueError when there are fewer frames than keyframes.
    """
    if num_frames < len(keyframes):
        raise ValueError(f"{num_frames} frames are too few for {len(keyframes)} keyframes; "
                         f"use num_frames >= {len(keyframes)}")
    idx = np.floor(np.array([k.time for k in keyframes]) * (num_frames - 1) + 0.5).astype(int)
    for i in range(1, len(idx)):  # forward: at least one frame after the previous keyframe
        idx[i] = max(idx[i], idx[i - 1] + 1)
    idx[-1] = min(idx[-1], num_frames - 1)
    for i in range(len(idx) - 2, -1, -1):  # backward: at least one frame before the next one
        idx[i] = min(idx[i], idx[i + 1] - 1)
    return idx


def interpolate_keyframes(keyframes: list[Keyframe], num_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame EE poses (F, 4, 4) and openings (F,) from keyframes; also the keyframe indices."""
    idx = keyframe_indices(keyframes, num_frames)
    poses = np.zeros((num_frames, 4, 4))
    opening = np.zeros(num_frames)
    for a, b, ka, kb in zip(keyframes[:-1], keyframes[1:], idx[:-1], idx[1:]):
        s = (np.arange(ka, kb + 1) - ka) / (kb - ka)
        poses[ka:kb + 1] = interpolate_pose(a.world_T_ee, b.world_T_ee, s)
        opening[ka:kb + 1] = a.opening + s * (b.opening - a.opening)
    return poses, opening, idx


def plan(keyframes: list[Keyframe], num_frames: int, arm: ToyArm) -> ExpertPlan:
    """Solve IK for every frame and pick a continuous branch; raises PlanningError."""
    goals, opening, idx = interpolate_keyframes(keyframes, num_frames)
    path = arm.solve_ik_path(goals, IK_SEEDS)
    if not path.all_converged:
        f = int(np.argmin(path.converged))
        raise PlanningError(f"IK did not converge for frame {f} (pos err {path.err_pos[f]:.4f} m)")
    if path.max_step[1:].max(initial=0.0) > MAX_JOINT_STEP:
        f = int(np.argmax(path.max_step[1:])) + 1
        raise PlanningError(f"joint jump of {path.max_step[f]:.2f} rad at frame {f}")
    return ExpertPlan(goals, path.joints, opening, idx)
