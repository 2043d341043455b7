"""From the recovered EE trajectory to action waypoints: symmetry unwrapping, grasp insertion,
gripper commands and smoothing.

- The parallel gripper looks the same after a half turn about its approach axis, so per frame
  the registration may return either of two equivalent rotations; `unwrap_symmetry` picks, frame
  by frame, the one closest to the previous frame (no needless wrist flips).
- Grasp insertion (pick / put): the frame whose EE is closest to the target is the reference;
  the chosen grasp G replaces it as [pre-grasp above G, G open, G closed], so the fingers close
  while the hand is still at G. A put's release frame is doubled the same way (arrive, then open).
- Gripper commands: reach = open; slide = closed after the first frame (the closed fingers push);
  pick = closed from the grasp on; put = closed from the grasp until the later frame whose EE is
  closest (in the plane) to the place target, open from there. These follow from the task and the
  trajectory geometry; the gripper opening itself is hard to read at 64x64 pixels.
- Smoothing: every segment between two waypoints is subdivided by pose interpolation
  (straight-line translation + slerp), so the joint-space replay stays close to the Cartesian path;
  the gripper command of a waypoint starts when the waypoint is reached, not on the way to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.config import TrajectoryConfig
from gem4d_lite.geometry.se3 import geodesic_distance, interpolate_pose, rotation_z

OPEN, CLOSED = 0.08, 0.0  # gripper commands, meters: fully open releases a block held even at a slant


@dataclass
class Waypoints:
    world_T_ee: np.ndarray  # (W, 4, 4)
    gripper: np.ndarray  # (W,) commanded opening, meters
    labels: list[str]  # per waypoint: "frame 3", "pre-grasp", "grasp", "grasp (close)", ...


def half_turn(pose: np.ndarray) -> np.ndarray:
    """The equivalent gripper pose rotated by pi about its own approach (z) axis."""
    flipped = pose.copy()
    flipped[:3, :3] = pose[:3, :3] @ rotation_z(np.pi)
    return flipped


def closer_of_symmetric(pose: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """pose or its half turn, whichever rotation is closer to the reference's."""
    flipped = half_turn(pose)
    d0 = geodesic_distance(pose[:3, :3], reference[:3, :3])
    d1 = geodesic_distance(flipped[:3, :3], reference[:3, :3])
    return pose if d0 <= d1 else flipped


def unwrap_symmetry(world_T_ee: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """(F, 4, 4) poses with each rotation chosen among its two equivalents closest to the previous one."""
    out = world_T_ee.copy()
    previous = start if start is not None else out[0]
    for t in range(len(out)):
        out[t] = closer_of_symmetric(out[t], previous)
        previous = out[t]
    return out


def closest_frame(world_T_ee: np.ndarray, point: np.ndarray, after: int = 0, planar: bool = False,
                  tie: float = 0.0) -> int:
    """Index (>= after) of the frame whose EE origin is closest to a world point (3,).

    With `tie` > 0 (meters), the earliest frame within `tie` of the closest distance wins.
    """
    if not 0 <= after < len(world_T_ee):
        raise ValueError(f"no frame at or after {after} in a trajectory of {len(world_T_ee)} frames")
    dims = slice(0, 2) if planar else slice(0, 3)
    dist = np.linalg.norm(world_T_ee[after:, :3, 3][:, dims] - point[dims], axis=1)
    return after + int(np.nonzero(dist <= dist.min() + tie)[0][0])


def insert_reach(world_T_ee: np.ndarray, target: np.ndarray, height: float, radius: float) -> tuple[np.ndarray, int]:
    """Reach insertion (the reach's analogue of grasp insertion): (poses (F, 4, 4), frame replaced or -1).

    The last frame whose EE lies within `radius` m of the grounded target (3,) in the plane (the
    hand's final approach: a reach ends on the target) is moved to `height` m straight above the
    target's center, its rotation kept: the video's EE height is the least reliable coordinate on
    estimated depth, the target's xy from its fitted shape the most reliable. A trajectory that
    never comes within `radius` is left as the video shows it.
    """
    out = world_T_ee.copy()
    near = np.nonzero(np.linalg.norm(out[:, :2, 3] - np.asarray(target)[:2], axis=1) <= radius)[0]
    near = near[near > 0]  # frame 0 is where the robot starts
    if not len(near):
        return out, -1
    k = int(near[-1])
    out[k, :3, 3] = [target[0], target[1], height]
    return out, k


def insert_push(world_T_ee: np.ndarray, height: float, below: float) -> tuple[np.ndarray, np.ndarray]:
    """Push insertion (slide): (poses (F, 4, 4), frames moved (K,)): every frame after the first whose EE is
    lower than `below` m is moved to `height` m (the push height), its xy and rotation kept.

    The push phase is the part of the video where the hand is down at the block; on estimated depth
    its height comes out 2-4 cm high (validation episodes), enough for the fingers to pass over
    the block's top. A video whose EE never comes below `below` is left as it is.
    """
    out = world_T_ee.copy()
    low = np.nonzero(out[:, 2, 3] < below)[0]
    low = low[low > 0]
    out[low, 2, 3] = height
    return out, low


def build_waypoints(task: str, world_T_ee: np.ndarray, grasp: np.ndarray | None = None,
                    grasp_frame: int | None = None, place_point: np.ndarray | None = None,
                    config: TrajectoryConfig = TrajectoryConfig()) -> Waypoints:
    """Action waypoints for a task from the recovered per-frame EE poses (F, 4, 4)."""
    F = len(world_T_ee)
    labels = [f"frame {t}" for t in range(F)]
    if task in ("pick_up_block", "put_block_in_bin"):
        if grasp is None or grasp_frame is None:
            raise ValueError(f"{task} needs a grasp pose and its frame")
        pre = grasp.copy()
        pre[:3, 3] -= config.pregrasp_height * grasp[:3, 2]
        poses = [*world_T_ee[:grasp_frame], pre, grasp, grasp, *world_T_ee[grasp_frame + 1:]]
        labels = [*labels[:grasp_frame], "pre-grasp", "grasp", "grasp (close)", *labels[grasp_frame + 1:]]
        closed_from = grasp_frame + 2
        gripper = np.where(np.arange(len(poses)) >= closed_from, CLOSED, OPEN)
        if task == "put_block_in_bin":
            if place_point is None:
                raise ValueError("put_block_in_bin needs the place point (the bin)")
            stacked = np.stack(poses)
            if closed_from + 1 >= len(stacked):
                raise ValueError("the gripper reaches the block only in the last frame: no frame is left to "
                                 "carry it to the bin")
            release = closest_frame(stacked, place_point, after=closed_from + 1, planar=True, tie=config.release_tie)
            # arrive above the place closed, then open in place
            poses.insert(release + 1, poses[release])
            labels.insert(release + 1, labels[release] + " (release)")
            gripper = np.concatenate([gripper[:release + 1], np.full(len(poses) - release - 1, OPEN)])
        return Waypoints(np.stack(poses), gripper.astype(float), labels)
    if task == "slide_block_to_target":
        gripper = np.full(F, CLOSED)
        gripper[0] = OPEN
        return Waypoints(world_T_ee.copy(), gripper, labels)
    if task == "reach_target":
        return Waypoints(world_T_ee.copy(), np.full(F, OPEN), labels)
    raise ValueError(f"unknown task {task!r}")


def smooth(waypoints: Waypoints, subdivisions: int = TrajectoryConfig.smoothing_subdivisions) -> Waypoints:
    """Insert `subdivisions - 1` interpolated poses (lerp + slerp) inside every segment."""
    if subdivisions < 1:
        raise ValueError(f"subdivisions must be >= 1, got {subdivisions}")
    poses, gripper, labels = [waypoints.world_T_ee[0]], [waypoints.gripper[0]], [waypoints.labels[0]]
    for i in range(1, len(waypoints.world_T_ee)):
        a, b = waypoints.world_T_ee[i - 1], waypoints.world_T_ee[i]
        for k in range(1, subdivisions + 1):
            s = k / subdivisions
            poses.append(interpolate_pose(a, b, s))
            # the gripper command changes only when the waypoint itself is reached
            gripper.append(waypoints.gripper[i] if k == subdivisions else waypoints.gripper[i - 1])
            labels.append(waypoints.labels[i] if k == subdivisions else f"{waypoints.labels[i]} ({k}/{subdivisions})")
    return Waypoints(np.stack(poses), np.array(gripper), labels)
