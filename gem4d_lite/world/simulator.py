"""Kinematic simulator of the toy world: joints are set, objects follow simple contact rules.

One `step(joint_target, gripper_target)` moves the arm linearly in joint space from the
current configuration to the target over `substeps` sub-steps (the same interpolation when
an episode is generated and when its actions are replayed), and at every sub-step:
- grasp: a block centered between the closing fingers stops them at its width and is then
  carried rigidly with the end effector; opening the gripper releases it, and a released
  block drops straight down onto what lies below (the bin floor or the table);
- push: a closed, empty gripper is a disc of radius `PUSHER_RADIUS` around the EE point;
  a block it overlaps (in height and in the plane; blocks count as discs of radius half
  their side here) slides along the pusher's direction of motion until the two discs just
  touch, as behind a flat pusher face, so a straight push keeps the block on its line;
- nothing else collides (fingers pass through the table, blocks through each other):
  the scripted expert keeps clear of those cases and the limits are documented, not hidden.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from gem4d_lite.geometry.se3 import invert_pose, make_pose, rotation_z
from gem4d_lite.world import assets
from gem4d_lite.world.arm import ToyArm
from gem4d_lite.world.scene import Layout

PUSHER_RADIUS = 0.014
GRASP_TOLERANCE_XZ = (0.018, 0.022)  # |x|, |z| of the block center in the EE frame for a grasp
FINGER_SLACK = 0.005  # a block may stick out this far past a finger when a closing sub-step starts
RELEASE_MARGIN = 0.004  # the gripper must open this far beyond the held block's width to release it
PUSH_CLOSED_BELOW = 0.02  # openings below this make the gripper a pusher


@dataclass
class SimState:
    """The full state after a step: joints (6,), opening (m), EE pose, object poses, grasp."""

    joints: np.ndarray
    gripper: float
    world_T_ee: np.ndarray
    object_poses: dict[str, np.ndarray]
    held: str | None = None
    ee_T_held: np.ndarray | None = None
    events: list[str] = field(default_factory=list)


def _block_extent_along(axis_world: np.ndarray, block_pose: np.ndarray) -> float:
    """Width (m) of an upright block measured along a horizontal world axis."""
    local = block_pose[:3, :3].T @ axis_world
    return assets.BLOCK_SIZE * (abs(local[0]) + abs(local[1]) + abs(local[2]))


class Simulator:
    """Steps the arm through joint targets and moves objects by the contact rules above."""

    def __init__(self, layout: Layout, arm: ToyArm, substeps: int = 8):
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.layout = layout
        self.arm = arm
        self.substeps = substeps
        self.kinds = {o.name: o.kind for o in layout.objects}
        self.state: SimState | None = None

    def reset(self, joints: np.ndarray, gripper: float) -> SimState:
        joints = np.asarray(joints, dtype=np.float64)
        if joints.shape != (6,) or not np.all(np.isfinite(joints)):
            raise ValueError(f"joints must be 6 finite values, got {joints}")
        poses = {o.name: o.pose.copy() for o in self.layout.objects}
        self.state = SimState(joints, float(gripper), self.arm.ee_pose(joints), poses)
        return self.snapshot()

    def snapshot(self) -> SimState:
        return copy.deepcopy(self.state)

    def step(self, joint_target: np.ndarray, gripper_target: float) -> SimState:
        """Advance one frame; returns a copy of the state at its end."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        joint_target = np.asarray(joint_target, dtype=np.float64)
        if joint_target.shape != (6,) or not np.all(np.isfinite(joint_target)):
            raise ValueError(f"joint target must be 6 finite values, got {joint_target}")
        if not np.isfinite(gripper_target):
            raise ValueError(f"gripper target must be finite, got {gripper_target}")
        s = self.state
        fractions = np.arange(1, self.substeps + 1) / self.substeps
        path = s.joints + fractions[:, None] * (joint_target - s.joints)
        openings = s.gripper + fractions * (float(gripper_target) - s.gripper)
        ee_poses = self.arm.ee_pose(path)
        for joints, opening, ee in zip(path, openings, ee_poses):
            motion_xy = ee[:2, 3] - s.world_T_ee[:2, 3]
            s.joints, s.world_T_ee = joints, ee
            self._gripper_substep(opening)
            if s.held is not None:
                s.object_poses[s.held] = ee @ s.ee_T_held
            elif s.gripper < PUSH_CLOSED_BELOW:
                self._push(ee, motion_xy)
        return self.snapshot()

    # ------------------------------------------------------------------ contact rules
    def _gripper_substep(self, desired: float) -> None:
        s = self.state
        desired = float(np.clip(desired, 0.0, self.arm.max_opening))
        if s.held is not None:
            width = _block_extent_along(s.world_T_ee[:3, 1], s.object_poses[s.held])
            if desired > width + RELEASE_MARGIN:
                self._release()
                s.gripper = desired
            else:
                s.gripper = width
            return
        if desired < s.gripper:
            for name, pose in s.object_poses.items():
                if self.kinds[name] != "block":
                    continue
                center = pose @ np.array([0, 0, assets.BLOCK_SIZE / 2, 1.0])
                local = invert_pose(s.world_T_ee) @ center
                width = _block_extent_along(s.world_T_ee[:3, 1], pose)
                # the block lies between the fingers as they close (they push it to the center)
                between = (abs(local[0]) < GRASP_TOLERANCE_XZ[0] and abs(local[2]) < GRASP_TOLERANCE_XZ[1]
                           and abs(local[1]) + width / 2 <= s.gripper / 2 + FINGER_SLACK)
                if between and desired <= width + 1e-6:
                    s.gripper = width
                    s.held = name
                    s.ee_T_held = invert_pose(s.world_T_ee) @ pose
                    s.events.append(f"grasp {name}")
                    return
        s.gripper = desired

    def _release(self) -> None:
        s = self.state
        name = s.held
        pose = s.object_poses[name]
        yaw = np.arctan2(pose[1, 0], pose[0, 0])
        xy = pose[:2, 3]
        s.object_poses[name] = make_pose(rotation_z(yaw), [xy[0], xy[1], self._support_height(name, xy)])
        s.held, s.ee_T_held = None, None
        s.events.append(f"release {name}")

    def _support_height(self, name: str, xy: np.ndarray) -> float:
        """Height of the bin floor under xy if xy lies inside a bin, else the table (0)."""
        for other, pose in self.state.object_poses.items():
            if other != name and self.kinds[other] == "bin":
                local = invert_pose(pose) @ np.array([xy[0], xy[1], 0.0, 1.0])
                if max(abs(local[0]), abs(local[1])) < assets.BIN_INNER / 2:
                    return assets.support_height("bin")
        return 0.0

    def _push(self, ee: np.ndarray, motion_xy: np.ndarray) -> None:
        s = self.state
        speed = np.linalg.norm(motion_xy)
        if speed < 1e-12:
            return
        direction = motion_xy / speed
        tip_z = ee[2, 3] - 0.01
        reach = PUSHER_RADIUS + assets.BLOCK_SIZE / 2
        for name, pose in s.object_poses.items():
            if self.kinds[name] != "block":
                continue
            bottom = pose[2, 3]
            if tip_z > bottom + assets.BLOCK_SIZE or tip_z + 0.06 < bottom:
                continue
            offset = pose[:2, 3] - ee[:2, 3]
            if np.linalg.norm(offset) >= reach:
                continue
            # slide the block along the pusher's motion until the discs just touch
            along = float(direction @ offset)
            shift = -along + np.sqrt(along**2 - offset @ offset + reach**2)
            pose = pose.copy()
            pose[:2, 3] += shift * direction
            s.object_poses[name] = pose
