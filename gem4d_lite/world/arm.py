"""The toy arm at run time: forward kinematics of every link, the link meshes, and IK.

Kinematics come from pytorch-kinematics on the URDF in tiny_data/robot (float64 throughout,
so points carried by the links satisfy Eq. 1 to float precision). Joint vectors hold the six
arm joints in `ARM_JOINTS` order (radians); the gripper opening is a separate scalar in meters.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh

from gem4d_lite.paths import robot_dir
from gem4d_lite.world.robot_description import ARM_JOINTS, FINGER_JOINTS, urdf_text

GRIPPER_LINKS = ("hand", "left_finger_link", "right_finger_link")


@dataclass
class IKPath:
    """A joint path (T, 6) through per-frame goals, staying on one IK branch where it can."""

    joints: np.ndarray
    converged: np.ndarray  # (T,) bool: the goal of this frame was reached within tolerance
    err_pos: np.ndarray  # (T,) meters
    err_rot: np.ndarray  # (T,) radians
    max_step: np.ndarray  # (T,) largest joint change from the previous frame, radians

    @property
    def all_converged(self) -> bool:
        return bool(self.converged.all())


@dataclass
class IKResult:
    """Joint solutions (N, 6) with per-goal convergence and residuals (m, rad)."""

    joints: np.ndarray
    converged: np.ndarray
    err_pos: np.ndarray
    err_rot: np.ndarray


@contextmanager
def single_torch_thread():
    """Run torch on one intra-op thread inside the block (restored after).

    IK batches are tiny (tens of goals x a few seeds): with torch's default thread pool on a busy
    2-core laptop the threads wait on each other; one solve took ~1.2 s instead of ~0.1 s.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _visual_mesh(visual) -> trimesh.Trimesh | None:
    if visual.geom_type == "box":
        mesh = trimesh.creation.box(extents=visual.geom_param)
    elif visual.geom_type == "cylinder":
        radius, length = visual.geom_param
        mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=16)
    elif visual.geom_type is None:
        return None
    else:
        raise ValueError(f"unsupported URDF visual geometry {visual.geom_type!r}")
    mesh.apply_transform(visual.offset.get_matrix()[0].double().numpy())
    return mesh


class ToyArm:
    """Kinematic model of the toy arm loaded from a URDF file."""

    def __init__(self, urdf_path: Path | None = None):
        self.urdf_path = Path(urdf_path) if urdf_path is not None else robot_dir() / "toy_arm.urdf"
        if not self.urdf_path.is_file():
            raise FileNotFoundError(f"toy-arm URDF not found: {self.urdf_path}")
        text = self.urdf_path.read_text()
        self.chain = pk.build_chain_from_urdf(text).to(dtype=torch.float64)
        self.serial = pk.build_serial_chain_from_urdf(text, "ee_link").to(dtype=torch.float64)
        names = self.chain.get_joint_parameter_names()
        if tuple(names) != ARM_JOINTS + FINGER_JOINTS:
            raise ValueError(f"{self.urdf_path}: unexpected joints {names}")
        low, high = self.serial.get_joint_limits()
        self.joint_limits = np.stack([np.asarray(low), np.asarray(high)], -1)  # (6, 2)
        self.link_meshes: dict[str, trimesh.Trimesh] = {}
        for frame_name in self.chain.get_frame_names(exclude_fixed=False):
            frame = self.chain.find_frame(frame_name)
            meshes = [m for m in (_visual_mesh(v) for v in frame.link.visuals) if m is not None]
            if meshes:
                self.link_meshes[frame.link.name] = trimesh.util.concatenate(meshes)
        self.max_opening = float(self.chain.find_frame("left_finger_link").joint.limits[1] * 2)

    # ----------------------------------------------------------------- forward kinematics
    def _full_q(self, joints: np.ndarray, opening: np.ndarray) -> torch.Tensor:
        joints = np.asarray(joints, dtype=np.float64)
        opening = np.broadcast_to(np.asarray(opening, dtype=np.float64), joints.shape[:-1])
        if joints.shape[-1] != 6:
            raise ValueError(f"joints must have 6 entries in the last axis, got shape {joints.shape}")
        if not np.all(np.isfinite(joints)):
            raise ValueError("joints contain non-finite values")
        half = np.clip(opening, 0.0, self.max_opening)[..., None] / 2
        return torch.from_numpy(np.concatenate([joints, half, half], -1))

    def link_poses(self, joints: np.ndarray, opening: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
        """world_T_link (..., 4, 4) for every link with a mesh, plus `ee_link`."""
        batch = np.asarray(joints).shape[:-1]
        q = self._full_q(joints, opening).reshape(-1, 8)
        frames = self.chain.forward_kinematics(q)
        names = list(self.link_meshes) + ["ee_link"]
        return {n: frames[n].get_matrix().numpy().reshape(*batch, 4, 4) for n in names}

    def ee_pose(self, joints: np.ndarray) -> np.ndarray:
        """world_T_ee (..., 4, 4) of the grasp-center frame."""
        joints = np.asarray(joints, dtype=np.float64)
        batch = joints.shape[:-1]
        q = torch.from_numpy(joints.reshape(-1, 6))
        return self.serial.forward_kinematics(q).get_matrix().numpy().reshape(*batch, 4, 4)

    # ----------------------------------------------------------------- inverse kinematics
    def solve_ik_all(self, world_T_ee: np.ndarray, seeds: np.ndarray, max_iterations: int = 60,
                     pos_tolerance: float = 1e-3, rot_tolerance: float = 1e-2) -> IKResult:
        """Batched IK (pytorch-kinematics PseudoInverseIK) started from every seed configuration.

        world_T_ee: (N, 4, 4) goals; seeds: (M, 6) initial configurations tried for every goal.
        Returns solutions (N, M, 6) with converged / err_pos / err_rot of shape (N, M).
        """
        goals = np.asarray(world_T_ee, dtype=np.float64)
        if goals.ndim != 3 or goals.shape[1:] != (4, 4):
            raise ValueError(f"world_T_ee must be (N, 4, 4), got {goals.shape}")
        if not np.all(np.isfinite(goals)):
            raise ValueError("IK goals contain non-finite values")
        seeds_t = torch.as_tensor(np.atleast_2d(seeds), dtype=torch.float64)
        ik = pk.PseudoInverseIK(
            self.serial, max_iterations=max_iterations, retry_configs=seeds_t,
            joint_limits=torch.as_tensor(self.joint_limits), early_stopping_any_converged=False,
            pos_tolerance=pos_tolerance, rot_tolerance=rot_tolerance, lr=0.5,
        )
        with single_torch_thread():
            sol = ik.solve(pk.Transform3d(matrix=torch.from_numpy(goals)))
        return IKResult(sol.solutions.numpy(), sol.converged.numpy(), sol.err_pos.numpy(), sol.err_rot.numpy())

    def solve_ik(self, world_T_ee: np.ndarray, seeds: np.ndarray, **kwargs) -> IKResult:
        """Like `solve_ik_all`, keeping per goal the converged solution closest to the first seed: (N, 6)."""
        all_ = self.solve_ik_all(world_T_ee, seeds, **kwargs)
        first = np.atleast_2d(seeds)[:1]
        dist = np.linalg.norm(all_.joints - first[None], axis=-1) + 1e3 * (~all_.converged)
        best = dist.argmin(1)
        idx = np.arange(len(best))
        return IKResult(all_.joints[idx, best], all_.converged[idx, best], all_.err_pos[idx, best],
                        all_.err_rot[idx, best])

    def solve_ik_path(self, world_T_ee: np.ndarray, seeds: np.ndarray, start: np.ndarray | None = None,
                      **kwargs) -> IKPath:
        """IK for a sequence of goals (T, 4, 4): per frame the converged solution closest to the previous one.

        `start` (6,) is the configuration the path continues from (default: the first seed). A frame
        whose goal did not converge keeps its least-error solution and is flagged in `converged`.
        """
        ik = self.solve_ik_all(world_T_ee, seeds, **kwargs)
        previous = np.asarray(seeds if start is None else start, dtype=np.float64).reshape(-1, 6)[0]
        T = len(ik.joints)
        joints, converged = np.zeros((T, 6)), np.zeros(T, dtype=bool)
        err_pos, err_rot, step = np.zeros(T), np.zeros(T), np.zeros(T)
        for f in range(T):
            ok = ik.converged[f]
            if ok.any():
                candidates = np.nonzero(ok)[0]
                pick = candidates[np.linalg.norm(ik.joints[f][ok] - previous, axis=-1).argmin()]
            else:
                pick = int(np.argmin(ik.err_pos[f] + 0.1 * ik.err_rot[f]))
            joints[f], converged[f] = ik.joints[f, pick], ok.any()
            err_pos[f], err_rot[f] = ik.err_pos[f, pick], ik.err_rot[f, pick]
            step[f] = np.abs(joints[f] - previous).max()
            previous = joints[f]
        return IKPath(joints, converged, err_pos, err_rot, step)

    # ----------------------------------------------------------------- meshes
    def gripper_cad_mesh(self, opening: float = 0.06) -> trimesh.Trimesh:
        """The EE "CAD model": hand + fingers at `opening`, expressed in the ee_link frame."""
        poses = self.link_poses(np.zeros(6), opening)
        ee_T_world = np.linalg.inv(poses["ee_link"])
        parts = [self.link_meshes[n].copy().apply_transform(ee_T_world @ poses[n]) for n in GRIPPER_LINKS]
        return trimesh.util.concatenate(parts)


@lru_cache(maxsize=1)
def default_arm() -> ToyArm:
    """The shipped toy arm (cached)."""
    return ToyArm()


def write_robot_assets(folder: Path) -> dict[str, Path]:
    """Write toy_arm.urdf and ee_gripper.stl (the EE CAD model, in the ee_link frame) to `folder`.

    The mesh is built by a ToyArm loaded from the URDF just written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    urdf_path = folder / "toy_arm.urdf"
    urdf_path.write_text(urdf_text())
    arm = ToyArm(urdf_path)
    mesh_path = folder / "ee_gripper.stl"
    arm.gripper_cad_mesh().export(mesh_path)
    return {"urdf": urdf_path, "ee_mesh": mesh_path}
