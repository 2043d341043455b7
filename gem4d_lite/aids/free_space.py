"""Free space, the lite version of FoundationPose's render-and-compare: CAD surface that faces the camera
must not float in front of the depth the camera saw (aids.ee_pose scales its confidence by it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gem4d_lite.aids.cad_model import CadModels
from gem4d_lite.geometry.se3 import invert_pose


@dataclass(frozen=True)
class CameraView:
    """The camera that saw the EE cloud: world_T_cam (4, 4), and optionally depth (H, W) meters and K (3, 3).

    Given to `register_ee`, the camera position tells which side of the CAD the camera sees
    (hypotheses are placed by the centroid of that side). With depth and K it also lets the
    score check free space, the lite version of FoundationPose's render-and-compare: model
    surface facing the camera must not float in front of what the camera actually saw there
    (it may hide behind it: occlusion is fine).
    """

    world_T_cam: np.ndarray
    depth: np.ndarray | None = None
    K: np.ndarray | None = None


def free_space_violation(world_T_ee: np.ndarray, which: np.ndarray, models: CadModels, view: CameraView,
                         margin: float) -> np.ndarray:
    """(H,) fraction of the camera-facing CAD samples that lie more than `margin` meters in front of the seen depth.

    world_T_ee (H, 4, 4) with opening indices which (H,). The seen depth is min-filtered over
    3 x 3 pixels so that samples on the silhouette, which round to a background pixel, are not
    counted. Samples outside the image are ignored; a pose with none in view scores 0.
    """
    depth = np.asarray(view.depth, dtype=np.float32)
    seen = cv2.erode(np.where(np.isfinite(depth), depth, np.inf).astype(np.float32), np.ones((3, 3), np.uint8))
    cam_T_world = invert_pose(np.asarray(view.world_T_cam, dtype=np.float64))
    eye = np.asarray(view.world_T_cam, dtype=np.float64)[:3, 3]
    K = np.asarray(view.K, dtype=np.float64)
    H, W = depth.shape
    out = np.zeros(len(world_T_ee))
    for h, (pose, o) in enumerate(zip(world_T_ee, which)):
        x = models.points[o] @ pose[:3, :3].T + pose[:3, 3]
        facing = np.einsum("ni,ni->n", eye - x, models.normals[o] @ pose[:3, :3].T) > 0
        x_cam = x[facing] @ cam_T_world[:3, :3].T + cam_T_world[:3, 3]
        z = x_cam[:, 2]
        ahead = z > 1e-6
        u = np.round(K[0, 0] * x_cam[ahead, 0] / z[ahead] + K[0, 2]).astype(int)
        v = np.round(K[1, 1] * x_cam[ahead, 1] / z[ahead] + K[1, 2]).astype(int)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        if inside.any():
            out[h] = np.mean(z[ahead][inside] < seen[v[inside], u[inside]] - margin)
    return out
