"""The toy arm, described once in Python and written out as a URDF plus the gripper's CAD mesh.

A 6-DoF arm (base yaw, shoulder pitch, elbow pitch, forearm roll, wrist pitch, wrist roll)
with a parallel-jaw gripper, built from boxes and cylinders. The files in tiny_data/robot are
produced by `gem4d_lite.world.arm.write_robot_assets` (a test checks that they match this module).

End-effector frame `ee_link` (the point the expert and AIDS track): the grasp center between
the fingertips, z = approach direction (out of the palm), y = finger closing axis, x = y cross z.
Dimensions in meters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARM_JOINTS = ("base_yaw", "shoulder_pitch", "elbow_pitch", "forearm_roll", "wrist_pitch", "wrist_roll")
FINGER_JOINTS = ("left_finger", "right_finger")


@dataclass(frozen=True)
class ArmDimensions:
    base_xy: tuple[float, float] = (0.0, 0.34)  # world position of the base on the table
    base_yaw: float = -np.pi / 2  # the arm's x axis points toward -y (the camera side)
    pedestal_height: float = 0.06
    shoulder_height: float = 0.10  # above the pedestal
    upper_arm: float = 0.30
    forearm_to_roll: float = 0.10
    roll_to_wrist: float = 0.18
    wrist_to_palm: float = 0.05
    palm_thickness: float = 0.02
    finger_length: float = 0.05
    finger_thickness: float = 0.012  # along the closing axis
    finger_width: float = 0.02
    max_opening: float = 0.08
    link_radius: float = 0.022

    @property
    def wrist_to_ee(self) -> float:
        """Distance from the wrist-pitch axis to the grasp center (fingertip midpoint minus a margin)."""
        return self.wrist_to_palm + self.palm_thickness + self.finger_length - 0.01


LIMITS = {
    "base_yaw": (-2.8, 2.8),
    "shoulder_pitch": (-1.7, 1.7),
    "elbow_pitch": (-2.7, 2.7),
    "forearm_roll": (-3.1, 3.1),
    "wrist_pitch": (-2.4, 2.4),
    "wrist_roll": (-3.1, 3.1),
}


def _box(size, xyz=(0, 0, 0), rpy=(0, 0, 0), material="arm_gray") -> str:
    return (
        f'<visual><origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/><geometry><box size="{_f(size)}"/></geometry>'
        f'<material name="{material}"/></visual>'
    )


def _cylinder(radius, length, xyz=(0, 0, 0), rpy=(0, 0, 0), material="arm_gray") -> str:
    return (
        f'<visual><origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/><geometry><cylinder radius="{radius:.4f}" '
        f'length="{length:.4f}"/></geometry><material name="{material}"/></visual>'
    )


def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _joint(name, kind, parent, child, xyz, axis=None, limit=None, rpy=(0, 0, 0)) -> str:
    text = f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
    text += f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>'
    if axis is not None:
        text += f'<axis xyz="{_f(axis)}"/>'
    if limit is not None:
        text += f'<limit lower="{limit[0]:.4f}" upper="{limit[1]:.4f}" effort="10" velocity="3"/>'
    return text + "</joint>"


def urdf_text(dims: ArmDimensions = ArmDimensions()) -> str:
    """The URDF of the toy arm as XML text. Root link `world`; end link `ee_link`."""
    d = dims
    r = d.link_radius
    half_pi = np.pi / 2
    links = {
        "world": "",
        "base_link": _cylinder(0.05, d.pedestal_height, xyz=(0, 0, d.pedestal_height / 2)),
        "turret": _cylinder(0.035, d.shoulder_height, xyz=(0, 0, d.shoulder_height / 2)),
        "upper_arm": _box((d.upper_arm, 2 * r, 2 * r), xyz=(d.upper_arm / 2, 0, 0)),
        "forearm": _box((d.forearm_to_roll, 1.8 * r, 1.8 * r), xyz=(d.forearm_to_roll / 2, 0, 0)),
        "wrist_link": _box((d.roll_to_wrist, 1.6 * r, 1.6 * r), xyz=(d.roll_to_wrist / 2, 0, 0)),
        "wrist_pitch_link": _cylinder(0.9 * r, d.wrist_to_palm, xyz=(d.wrist_to_palm / 2, 0, 0), rpy=(0, half_pi, 0)),
        # hand frame: origin on the palm face, x along the approach direction
        "hand": _box((d.palm_thickness, d.max_opening + 2 * d.finger_thickness + 0.01, 0.035),
                     xyz=(d.palm_thickness / 2, 0, 0), material="gripper_magenta"),
        "left_finger_link": _box((d.finger_length, d.finger_thickness, d.finger_width),
                                 xyz=(d.finger_length / 2, d.finger_thickness / 2, 0), material="gripper_magenta"),
        "right_finger_link": _box((d.finger_length, d.finger_thickness, d.finger_width),
                                  xyz=(d.finger_length / 2, -d.finger_thickness / 2, 0), material="gripper_magenta"),
        "ee_link": "",
    }
    bx, by = d.base_xy
    joints = [
        _joint("world_to_base", "fixed", "world", "base_link", (bx, by, 0), rpy=(0, 0, d.base_yaw)),
        _joint("base_yaw", "revolute", "base_link", "turret", (0, 0, d.pedestal_height), (0, 0, 1), LIMITS["base_yaw"]),
        _joint("shoulder_pitch", "revolute", "turret", "upper_arm", (0, 0, d.shoulder_height), (0, 1, 0),
               LIMITS["shoulder_pitch"]),
        _joint("elbow_pitch", "revolute", "upper_arm", "forearm", (d.upper_arm, 0, 0), (0, 1, 0), LIMITS["elbow_pitch"]),
        _joint("forearm_roll", "revolute", "forearm", "wrist_link", (d.forearm_to_roll, 0, 0), (1, 0, 0),
               LIMITS["forearm_roll"]),
        _joint("wrist_pitch", "revolute", "wrist_link", "wrist_pitch_link", (d.roll_to_wrist, 0, 0), (0, 1, 0),
               LIMITS["wrist_pitch"]),
        _joint("wrist_roll", "revolute", "wrist_pitch_link", "hand", (d.wrist_to_palm, 0, 0), (1, 0, 0),
               LIMITS["wrist_roll"]),
        # each finger slides along the closing axis (y); opening = left + right
        _joint("left_finger", "prismatic", "hand", "left_finger_link", (d.palm_thickness, 0, 0), (0, 1, 0),
               (0.0, d.max_opening / 2)),
        _joint("right_finger", "prismatic", "hand", "right_finger_link", (d.palm_thickness, 0, 0), (0, -1, 0),
               (0.0, d.max_opening / 2)),
        # ee_link: z along the hand's x (approach), y along the closing axis
        _joint("hand_to_ee", "fixed", "hand", "ee_link", (d.palm_thickness + d.finger_length - 0.01, 0, 0),
               rpy=(0, half_pi, 0)),
    ]
    body = "".join(f'<link name="{name}">{visual}</link>' for name, visual in links.items())
    materials = (
        '<material name="arm_gray"><color rgba="0.62 0.64 0.68 1"/></material>'
        '<material name="gripper_magenta"><color rgba="0.85 0.15 0.75 1"/></material>'
    )
    xml = f'<?xml version="1.0"?>\n<robot name="toy_arm">{materials}{body}{"".join(joints)}</robot>\n'
    return xml.replace("><", ">\n<")
