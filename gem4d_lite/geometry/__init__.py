"""Camera models, rigid motions and the correspondence equation (paper Eq. 1)."""

from .camera import depth_to_points, intrinsics_from_fov, look_at, pixel_grid, project, transform_points, unproject
from .correspondence import (
    correspond,
    decompose_pixel_motion,
    relative_camera_motion,
    scale_ambiguity,
    scene_flow_in_camera,
)
from .se3 import (
    compose,
    geodesic_distance,
    interpolate_pose,
    invert_pose,
    is_rotation,
    make_pose,
    orthonormalize,
    pose_to_quat_xyzw,
    quat_xyzw_to_rotation,
    random_rotation,
    rotation_about_axis,
    rotation_x,
    rotation_y,
    rotation_z,
    skew,
    slerp,
    so3_exp,
    so3_log,
)

__all__ = [
    # camera
    "intrinsics_from_fov",
    "transform_points",
    "project",
    "unproject",
    "pixel_grid",
    "depth_to_points",
    "look_at",
    # se3
    "make_pose",
    "invert_pose",
    "compose",
    "skew",
    "so3_exp",
    "so3_log",
    "geodesic_distance",
    "slerp",
    "interpolate_pose",
    "rotation_about_axis",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "random_rotation",
    "is_rotation",
    "orthonormalize",
    "pose_to_quat_xyzw",
    "quat_xyzw_to_rotation",
    # correspondence (paper Eq. 1)
    "relative_camera_motion",
    "scene_flow_in_camera",
    "correspond",
    "decompose_pixel_motion",
    "scale_ambiguity",
]
