"""Antipodal parallel-jaw grasps on the target point cloud: the kit's stand-in for GraspGen.

The paper asks GraspGen (a learned grasp generator) for candidate grasps on the target's
point cloud and keeps the one closest to a reference EE pose taken from the video
(paper section 3.3, "Grasp insertion and action synthesis"). The kit samples grasps the
classical way instead, as Dex-Net's antipodal sampler does:

1. normals by local PCA (`estimate_normals`), oriented toward the camera (or away from the
   cloud's centroid when no viewpoint is given);
2. a single view sees only the near side of an object, so the cloud is completed first by the
   object's symmetry (`complete_by_symmetry`): a 180-degree rotation about the vertical axis
   through the top-face center. This holds for the kit's blocks (cubes) and cups (cylinders);
   it does NOT hold for general objects, where GraspGen has learned such completions from data;
3. per sample: a contact point (a cloud point moved by up to half the point spacing in its
   tangent plane, so grasp centers are not pinned to pixel rows) and its normal n, a closing
   direction drawn inside the friction cone around -n (half-angle arctan(mu)); the surface
   points near that line give the two contacts (the first and the last point along it),
   accepted when the width lies in [min_width, max_width], both contact normals lie within
   arctan(mu) of the contact line and the whole cloud fits between the open jaws
   (`fits_between_jaws`);
4. approach rotations about the closing axis, starting with the most downward one; approaches
   that do not come from above the table, or whose fingertips would go into the table, are
   rejected.

Grasp poses use the EE frame of `world.robot_description`: origin at the grasp center (the
midpoint of the two contacts), z = approach direction, y = closing axis, x = y cross z.
A parallel-jaw gripper is symmetric under a half turn about its approach axis (swap the
fingers): `rank_grasps` scores both equivalent rotations and keeps the better one.
Units: meters and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from gem4d_lite.aids.config import GraspConfig
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.world.robot_description import ArmDimensions

_FINGERS = ArmDimensions()
# The fingertips reach this far beyond the EE origin along the approach axis (robot_description).
FINGERTIP_BEYOND_EE = _FINGERS.finger_length + _FINGERS.palm_thickness + _FINGERS.wrist_to_palm - _FINGERS.wrist_to_ee
HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0])  # rotation by pi about the EE approach axis


@dataclass
class GraspCandidates:
    """Grasp candidates: poses (M, 4, 4) world_T_ee, widths (M,) m, quality (M,) in [0, 1].

    `contacts` (M, 2, 3) are the two contact points (world, m); quality is
    1 - (largest contact-normal angle to the contact line) / arctan(mu): 1 = perfectly antipodal.
    M = 0 is the explicit "no antipodal grasp found" result; `message` then says why.
    """

    poses: np.ndarray
    widths: np.ndarray
    quality: np.ndarray
    contacts: np.ndarray
    message: str = ""

    def __len__(self) -> int:
        return len(self.widths)

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    @classmethod
    def empty(cls, message: str) -> "GraspCandidates":
        return cls(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 2, 3)), message)


@dataclass
class SelectedGrasp:
    """The best-ranked grasp: pose (4, 4) world_T_ee (half-turned toward the reference if that is closer)."""

    pose: np.ndarray
    width: float  # m, distance between the contacts
    quality: float
    cost: float  # lambda_t * ||t - t_ref|| + lambda_R * d_geo(R, R_ref)
    index: int  # into the candidates


# ----------------------------------------------------------------------------- the cloud


def _checked_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} contain non-finite values")
    return points


def estimate_normals(points: np.ndarray, k: int = GraspConfig.normal_neighbors,
                     viewpoint: np.ndarray | None = None) -> np.ndarray:
    """Unit normals (N, 3) of a point cloud (N, 3) by PCA of each point's k nearest neighbors.

    The normal is the direction of least variance of the neighborhood (the eigenvector of the
    smallest eigenvalue of its covariance). Its sign is chosen toward `viewpoint` (3,) (the
    camera center, world m) when given, else away from the cloud's centroid.
    """
    points = _checked_points(points)
    n = len(points)
    if n < 3:
        raise ValueError(f"normals need at least 3 points, got {n}")
    k = int(min(max(k, 3), n))
    _, idx = cKDTree(points).query(points, k=k)
    neighbors = points[idx]  # (N, k, 3)
    centered = neighbors - neighbors.mean(1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centered, centered) / k
    _, vectors = np.linalg.eigh(cov)  # eigenvalues ascending
    normals = vectors[:, :, 0]
    if viewpoint is not None:
        outward = np.asarray(viewpoint, dtype=np.float64).reshape(3) - points
    else:
        outward = points - points.mean(0)
    flip = np.einsum("ni,ni->n", normals, outward) < 0
    normals[flip] *= -1.0
    return normals


def top_face_center(points: np.ndarray, tolerance: float = GraspConfig.top_face_tolerance) -> np.ndarray:
    """(x, y) in meters of the top face's center: the points within `tolerance` m of the highest one,
    and the center of their minimum-area bounding rectangle (cv2.minAreaRect).

    The rectangle's center is less biased than the points' mean, which leans toward wherever
    the pixel grid happens to sample the face densely (and toward side-face rows just below the
    top edge): about 1 mm instead of 2-3 mm on the kit's blocks seen at 64x64.
    """
    points = _checked_points(points)
    top = points[points[:, 2] >= points[:, 2].max() - tolerance, :2]
    if len(top) < 3:
        return top.mean(0)
    (cx, cy), _, _ = cv2.minAreaRect(top.astype(np.float32))
    return np.array([cx, cy], dtype=np.float64)


def complete_by_symmetry(points: np.ndarray, normals: np.ndarray,
                         tolerance: float = GraspConfig.top_face_tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Add the half-turn image of a single-view cloud about the vertical axis through its top-face center.

    points, normals: (N, 3) world (z up). Returns (2N, 3) points and normals: the input followed
    by its images (x, y) -> 2 c - (x, y), normals (nx, ny, nz) -> (-nx, -ny, nz).
    Valid for objects with that symmetry (the kit's cubes and cylindrical cups) standing upright;
    the axis comes from the top face, which a camera above the table sees whole.
    """
    points = _checked_points(points)
    normals = _checked_points(normals, "normals")
    if normals.shape != points.shape:
        raise ValueError(f"normals {normals.shape} must match points {points.shape}")
    center = top_face_center(points, tolerance)
    mirrored = points.copy()
    mirrored[:, :2] = 2.0 * center - points[:, :2]
    mirrored_normals = normals * np.array([-1.0, -1.0, 1.0])
    return np.concatenate([points, mirrored]), np.concatenate([normals, mirrored_normals])


# ----------------------------------------------------------------------------- sampling


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (S, 3) completing unit axes (S, 3) to right-handed frames; the first points most downward."""
    down = np.array([0.0, 0.0, -1.0])
    a = down - (axis @ down)[:, None] * axis
    weak = np.linalg.norm(a, axis=1) < 1e-6  # a vertical axis: any perpendicular will do
    a[weak] = np.cross(axis[weak], [1.0, 0.0, 0.0])
    a = _unit(a)
    return a, np.cross(axis, a)


def _sample_in_cone(axes: np.ndarray, half_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Unit directions (S, 3), uniform over the spherical caps of `half_angle` rad around unit axes (S, 3)."""
    s = len(axes)
    cos_theta = 1.0 - rng.random(s) * (1.0 - np.cos(half_angle))
    sin_theta = np.sqrt(np.clip(1.0 - cos_theta**2, 0.0, None))
    phi = rng.random(s) * 2.0 * np.pi
    a, b = _perpendicular_basis(axes)
    return _unit(cos_theta[:, None] * axes + sin_theta[:, None] * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b))


def point_spacing(points: np.ndarray) -> float:
    """Median distance (m) from each point to its nearest neighbor, clipped to [2 mm, 1 cm]."""
    if len(points) < 2:
        return 0.01
    distance, _ = cKDTree(points).query(points, k=2)
    return float(np.clip(np.median(distance[:, 1]), 0.002, 0.01))


def _antipodal_pairs(points: np.ndarray, normals: np.ndarray, spacing: float, config: GraspConfig,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sampled contact pairs that pass the antipodal test: (contacts (P, 2, 3), quality (P,)).

    Per sample: a cloud point moved by up to half the point spacing in its tangent plane (so
    grasp centers are not pinned to the pixel rows), a closing direction d in the friction cone
    around -normal, and the line through them. Cloud points within one spacing of the line are
    "on" it; the first and the last of them along d give the two contacts (projected onto the
    line), the contact normals those points' normals.
    """
    half_angle = float(np.arctan(config.friction))
    first = rng.integers(len(points), size=config.samples)
    a, b = _perpendicular_basis(normals[first])
    radius = 0.5 * spacing * np.sqrt(rng.random(len(first)))[:, None]
    phi = 2.0 * np.pi * rng.random(len(first))[:, None]
    origin = points[first] + radius * (np.cos(phi) * a + np.sin(phi) * b)  # (S, 3)
    direction = _sample_in_cone(-normals[first], half_angle, rng)  # (S, 3) closing directions
    offsets = points[None, :, :] - origin[:, None, :]  # (S, N, 3)
    along = np.einsum("snk,sk->sn", offsets, direction)
    across = np.linalg.norm(offsets - along[..., None] * direction[:, None, :], axis=-1)
    on_line = across < spacing
    lo = np.where(on_line, along, np.inf).argmin(1)  # first surface point along the line
    hi = np.where(on_line, along, -np.inf).argmax(1)  # last surface point along the line
    rows = np.arange(len(first))
    s_lo, s_hi = along[rows, lo], along[rows, hi]
    width = s_hi - s_lo  # 0 when only one point is on the line
    angle1 = np.arccos(np.clip(np.einsum("si,si->s", normals[lo], -direction), -1.0, 1.0))
    angle2 = np.arccos(np.clip(np.einsum("si,si->s", normals[hi], direction), -1.0, 1.0))
    worst = np.maximum(angle1, angle2)
    ok = (width >= config.min_width) & (width <= config.max_width) & (worst <= half_angle)
    c1 = origin + s_lo[:, None] * direction
    c2 = origin + s_hi[:, None] * direction
    return np.stack([c1[ok], c2[ok]], 1), 1.0 - worst[ok] / half_angle


def fits_between_jaws(points: np.ndarray, contacts: np.ndarray, opening: float, clearance: float) -> np.ndarray:
    """(P,) bool: the cloud (N, 3) lies within +-(opening/2 - clearance) m of each pair's center along its line.

    contacts (P, 2, 3). Conservative: the object must fit between the open jaws anywhere along the
    approach, as the kit's simulator requires (it grasps a block only when the block's full extent
    along the closing axis fits in the opening). A closing line tilted off a cube's face normal
    meets a wider object: s (|cos a| + |sin a|) instead of s. The clearance covers the object's
    extremes that fall between the sampled points (up to about one point spacing).
    """
    center = contacts.mean(1)
    axis = _unit(contacts[:, 1] - contacts[:, 0])
    along = np.einsum("pnk,pk->pn", points[None] - center[:, None], axis)
    return np.abs(along).max(1) <= opening / 2 - clearance


def _grasp_frames(contacts: np.ndarray, approach_angles: int) -> np.ndarray:
    """Poses (P, A, 4, 4) at the contact midpoints, y along the closing line, A approach rotations about it."""
    y = _unit(contacts[:, 1] - contacts[:, 0])
    a, b = _perpendicular_basis(y)
    theta = 2.0 * np.pi * np.arange(approach_angles) / approach_angles  # theta = 0: the most downward approach
    z = np.cos(theta)[None, :, None] * a[:, None] + np.sin(theta)[None, :, None] * b[:, None]
    y = np.broadcast_to(y[:, None], z.shape)
    poses = np.zeros(z.shape[:2] + (4, 4))
    poses[..., :3, 0] = np.cross(y, z)
    poses[..., :3, 1] = y
    poses[..., :3, 2] = z
    poses[..., :3, 3] = contacts.mean(1)[:, None]
    poses[..., 3, 3] = 1.0
    return poses


def clear_of_table(poses: np.ndarray, openings: np.ndarray, config: GraspConfig) -> np.ndarray:
    """(M,) bool: the approach comes from above and the open fingers stay above the table (z = 0).

    poses (M, 4, 4) world_T_ee, openings (M,) m. Checks: approach z-component < config.max_approach_z,
    EE origin higher than config.min_center_height, and the lowest fingertip corner
    (FINGERTIP_BEYOND_EE along the approach, half the opening plus a finger thickness along
    the closing axis, half a finger width along x) above z = 0.
    """
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    tip = t[:, 2] + FINGERTIP_BEYOND_EE * R[:, 2, 2]
    reach = ((openings / 2 + _FINGERS.finger_thickness) * np.abs(R[:, 2, 1])
             + _FINGERS.finger_width / 2 * np.abs(R[:, 2, 0]))
    return (R[:, 2, 2] < config.max_approach_z) & (t[:, 2] > config.min_center_height) & (tip - reach > 0.0)


def sample_antipodal_grasps(points: np.ndarray, config: GraspConfig, rng: np.random.Generator,
                            normals: np.ndarray | None = None,
                            viewpoint: np.ndarray | None = None) -> GraspCandidates:
    """Antipodal grasp candidates on a target point cloud (N, 3), world frame, meters.

    normals (N, 3): outward unit normals; estimated by `estimate_normals` (oriented toward
    `viewpoint`, the camera center, when given) if None. With config.complete_symmetry the cloud
    is first completed by `complete_by_symmetry` (single views miss the far side).
    Returns GraspCandidates; an empty one (with a message) when none passes the tests.
    """
    points = _checked_points(points)
    if len(points) < config.min_points:
        return GraspCandidates.empty(f"no antipodal grasp found: {len(points)} points < {config.min_points}")
    if normals is None:
        normals = estimate_normals(points, config.normal_neighbors, viewpoint)
    normals = _unit(_checked_points(normals, "normals"))
    if normals.shape != points.shape:
        raise ValueError(f"normals {normals.shape} must match points {points.shape}")
    if len(points) > config.max_points:  # the line search costs samples x points
        keep = rng.choice(len(points), config.max_points, replace=False)
        points, normals = points[keep], normals[keep]
    spacing = point_spacing(points)  # of the observed cloud: the completed one interleaves two grids
    if config.complete_symmetry:
        points, normals = complete_by_symmetry(points, normals, config.top_face_tolerance)
    contacts, quality = _antipodal_pairs(points, normals, spacing, config, rng)
    if len(contacts) == 0:
        return GraspCandidates.empty(
            "no antipodal grasp found: no contact pair passed the friction-cone and width tests")
    fit = fits_between_jaws(points, contacts, config.max_width, config.jaw_clearance)
    if not fit.any():
        return GraspCandidates.empty("no antipodal grasp found: the object does not fit between the open jaws")
    contacts, quality = contacts[fit], quality[fit]
    poses = _grasp_frames(contacts, config.approach_angles)  # (P, A, 4, 4)
    A = config.approach_angles
    poses = poses.reshape(-1, 4, 4)
    contacts = np.repeat(contacts, A, 0)
    quality = np.repeat(quality, A)
    widths = np.linalg.norm(contacts[:, 1] - contacts[:, 0], axis=1)
    keep = clear_of_table(poses, np.full(len(poses), config.max_width), config)
    if not keep.any():
        return GraspCandidates.empty("no antipodal grasp found: every approach points upward or hits the table")
    return GraspCandidates(poses[keep], widths[keep], quality[keep], contacts[keep])


def centered(candidates: GraspCandidates, center: np.ndarray, tolerance: float) -> GraspCandidates:
    """The candidates whose grasp center lies within `tolerance` m of `center` (3,); all of them if none does."""
    if candidates.is_empty:
        return candidates
    keep = np.linalg.norm(candidates.poses[:, :3, 3] - np.asarray(center, dtype=np.float64), axis=1) <= tolerance
    if not keep.any():
        return candidates
    return GraspCandidates(candidates.poses[keep], candidates.widths[keep], candidates.quality[keep],
                           candidates.contacts[keep], candidates.message)


# ----------------------------------------------------------------------------- ranking


def grasp_costs(candidates: GraspCandidates, world_T_ref: np.ndarray,
                config: GraspConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-candidate cost (M,) and whether the half-turned rotation scored better (M,) bool.

    cost = lambda_t ||t - t_ref|| + lambda_R min(d_geo(R, R_ref), d_geo(R Rz(pi), R_ref)).
    """
    ref = np.asarray(world_T_ref, dtype=np.float64)
    if ref.shape != (4, 4) or not np.all(np.isfinite(ref)):
        raise ValueError(f"world_T_ref must be a finite (4, 4) pose, got shape {ref.shape}")
    R = candidates.poses[:, :3, :3]
    d_plain = geodesic_distance(R, ref[:3, :3])
    d_turned = geodesic_distance(R @ HALF_TURN_Z, ref[:3, :3])
    dist = np.linalg.norm(candidates.poses[:, :3, 3] - ref[:3, 3], axis=1)
    return config.lambda_t * dist + config.lambda_R * np.minimum(d_plain, d_turned), d_turned < d_plain


def rank_grasps(candidates: GraspCandidates, world_T_ref: np.ndarray,
                config: GraspConfig) -> tuple[np.ndarray, np.ndarray]:
    """(order (M,) int, best first; costs (M,)) of the candidates against a reference pose (4, 4) (paper's cost)."""
    costs, _ = grasp_costs(candidates, world_T_ref, config)
    return np.argsort(costs, kind="stable"), costs


def best_grasp(candidates: GraspCandidates, world_T_ref: np.ndarray, config: GraspConfig) -> SelectedGrasp | None:
    """The lowest-cost candidate, its rotation half-turned about z if that is closer to the reference.

    Returns None when there are no candidates: the caller reports "no antipodal grasp found".
    """
    if candidates.is_empty:
        return None
    costs, turned = grasp_costs(candidates, world_T_ref, config)
    i = int(np.argmin(costs))
    pose = candidates.poses[i].copy()
    if turned[i]:
        pose[:3, :3] = pose[:3, :3] @ HALF_TURN_Z
    return SelectedGrasp(pose, float(candidates.widths[i]), float(candidates.quality[i]), float(costs[i]), i)
