"""Inverse kinematics of an EE trajectory: world_T_ee per frame -> joint positions per frame.

The last step of AIDS (paper section 3.3: "Inverse kinematics then converts the smoothed
trajectory into an executable action sequence"). Built on `ToyArm.solve_ik_path`
(pytorch-kinematics PseudoInverseIK, batched, within the joint limits), which keeps per frame
the converged solution closest to the previous frame's, so the arm stays on one IK branch.

Frames that do not converge from the elbow-up seeds are retried with more starts: the
solutions of the neighboring frames and random configurations within the joint limits
(from a seeded generator, so results are reproducible). A frame that still fails is
unreachable: it keeps its least-error configuration and is REPORTED in
`JointTrajectory.unreachable_frames`, never hidden and never raised, so that a caller can
decide (the replay will then miss that pose by `err_pos` meters).
Errors are re-measured by forward kinematics on the returned joints (meters, radians).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gem4d_lite.aids.config import IKConfig
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.world.arm import ToyArm, default_arm, single_torch_thread
from gem4d_lite.world.expert import IK_SEEDS

@dataclass
class JointTrajectory:
    """Joint positions (T, 6) rad for T EE goals, with per-frame convergence and residuals."""

    joints: np.ndarray  # (T, 6) radians, inside the arm's joint limits
    converged: np.ndarray  # (T,) bool
    err_pos: np.ndarray  # (T,) m, ||t_fk - t_goal||
    err_rot: np.ndarray  # (T,) rad, d_geo(R_fk, R_goal)
    unreachable_frames: list[int] = field(default_factory=list)  # frames that did not converge
    max_step: np.ndarray | None = None  # (T,) largest joint change from the previous frame, rad

    @property
    def all_converged(self) -> bool:
        return not self.unreachable_frames


def _fk_errors(arm: ToyArm, joints: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    reached = arm.ee_pose(joints)
    err_pos = np.linalg.norm(reached[:, :3, 3] - goals[:, :3, 3], axis=1)
    return err_pos, geodesic_distance(reached[:, :3, :3], goals[:, :3, :3])


def _random_configurations(arm: ToyArm, count: int, rng: np.random.Generator) -> np.ndarray:
    low, high = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    return low + rng.random((count, 6)) * (high - low)


def _retry(arm: ToyArm, goals: np.ndarray, seeds: np.ndarray, previous: np.ndarray,
           config: IKConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One batched IK call for goals (N, 4, 4) from seeds (M, 6).

    Per goal: the converged solution closest to previous[i] (N, 6), else the least-error one.
    Returns joints (N, 6), converged (N,), error score (N,) = err_pos + 0.1 err_rot.
    """
    ik = arm.solve_ik_all(goals, seeds, pos_tolerance=config.pos_tolerance, rot_tolerance=config.rot_tolerance)
    score = ik.err_pos + 0.1 * ik.err_rot  # (N, M)
    distance = np.linalg.norm(ik.joints - previous[:, None], axis=-1)
    pick = np.where(ik.converged.any(1), np.where(ik.converged, distance, np.inf).argmin(1), score.argmin(1))
    rows = np.arange(len(goals))
    return ik.joints[rows, pick], ik.converged[rows, pick], score[rows, pick]


def trajectory_to_joints(world_T_ee: np.ndarray, arm: ToyArm | None = None, start_joints: np.ndarray | None = None,
                         config: IKConfig = IKConfig(), seed: int = 0) -> JointTrajectory:
    """Joint positions for an EE trajectory world_T_ee (T, 4, 4) (meters), continuing from start_joints (6,).

    First pass: `ToyArm.solve_ik_path` from the elbow-up IK_SEEDS (and start_joints). Then up to
    `config.retries` rounds for the frames that failed, each from the neighbors' solutions plus
    `config.random_seeds` random configurations within the joint limits (generator seeded by `seed`).
    Unreachable frames are listed in `unreachable_frames`; they hold their least-error solution.
    """
    arm = arm or default_arm()
    goals = np.asarray(world_T_ee, dtype=np.float64)
    if goals.ndim != 3 or goals.shape[1:] != (4, 4) or len(goals) == 0:
        raise ValueError(f"world_T_ee must be (T, 4, 4) with T >= 1, got shape {goals.shape}")
    if not np.all(np.isfinite(goals)):
        bad = sorted(set(np.nonzero(~np.isfinite(goals))[0].tolist()))
        raise ValueError(f"world_T_ee has non-finite values at frames {bad}")
    seeds = IK_SEEDS
    start = None
    if start_joints is not None:
        start = np.asarray(start_joints, dtype=np.float64)
        if start.shape != (6,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start_joints must be 6 finite values, got shape {start.shape}")
        seeds = np.concatenate([start[None], IK_SEEDS])
    with single_torch_thread():
        return _solve(arm, goals, seeds, start, config, seed)


def _solve(arm: ToyArm, goals: np.ndarray, seeds: np.ndarray, start: np.ndarray | None, config: IKConfig,
           seed: int) -> JointTrajectory:
    """The body of `trajectory_to_joints` on validated input."""
    path = arm.solve_ik_path(goals, seeds, start=start, pos_tolerance=config.pos_tolerance,
                             rot_tolerance=config.rot_tolerance)
    joints, converged = path.joints.copy(), path.converged.copy()
    score = path.err_pos + 0.1 * path.err_rot  # least-error bookkeeping for frames that keep failing
    rng = np.random.default_rng(seed)
    for _ in range(config.retries):
        failed = np.nonzero(~converged)[0]
        if len(failed) == 0:
            break
        neighbors = [joints[g] for f in failed for g in (f - 1, f + 1) if 0 <= g < len(goals) and converged[g]]
        randoms = _random_configurations(arm, config.random_seeds, rng)
        tries = np.concatenate([np.reshape(neighbors, (-1, 6)), seeds, randoms])
        previous = np.stack([joints[f - 1] if f > 0 else seeds[0] for f in failed])
        q, ok, err = _retry(arm, goals[failed], tries, previous, config)
        better = ok | (err < score[failed])
        joints[failed[better]], converged[failed[better]], score[failed[better]] = q[better], ok[better], err[better]
    joints = np.clip(joints, arm.joint_limits[:, 0], arm.joint_limits[:, 1])
    err_pos, err_rot = _fk_errors(arm, joints, goals)
    converged = (err_pos < config.pos_tolerance) & (err_rot < config.rot_tolerance)
    previous = np.concatenate([[start if start is not None else joints[0]], joints[:-1]])
    max_step = np.abs(joints - previous).max(1)
    return JointTrajectory(joints, converged, err_pos, err_rot, np.nonzero(~converged)[0].tolist(), max_step)
