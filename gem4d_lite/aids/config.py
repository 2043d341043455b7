"""Every threshold of AIDS in one place, with its unit and the paper's symbol."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace


@dataclass(frozen=True)
class SegmentationConfig:
    """Color segmentation in OpenCV HSV (H in [0, 180), S and V in [0, 255])."""

    min_saturation: int = 90
    min_value: int = 60
    hue_tolerance: int = 12  # +- around the named color's hue
    min_pixels: int = 4  # a mask with fewer pixels counts as "not found"


@dataclass(frozen=True)
class TrackerConfig:
    """Pyramidal Lucas-Kanade with a forward-backward check (the CoTracker3 stand-in)."""

    window: int = 9  # LK window side, pixels
    pyramid_levels: int = 3
    forward_backward_px: float = 1.0  # max forward-backward error for a reliable point, pixels
    upsample: int = 2  # frames are upscaled by this factor before LK (64x64 is tiny)
    photometric_scale: float = 20.0  # gray levels: LK's mean patch difference that drops confidence by 1/e


@dataclass(frozen=True)
class GateConfig:
    """Dual-criterion confidence gate on the EE keypoints."""

    tau: float = 0.5  # re-anchor when the retention s_t < tau
    delta: float = 0.3  # re-ground when the drop ds_t < -delta
    max_keypoints: int = 48
    enabled: bool = True  # False: the "no gate" ablation (track the first keypoints, never re-anchor)


@dataclass(frozen=True)
class PoseConfig:
    """EE pose by CAD registration and the geometry-kinematics fallback."""

    yaw_hypotheses: int = 12  # initial rotations about the vertical, per registration
    icp_iterations: int = 25
    inlier_distance: float = 0.006  # meters, for fitness / inlier RMSE
    kappa_star: float = 0.6  # kappa*: below it the temporal check applies
    eps_t: float = 0.06  # meters: translation jump that rejects a low-confidence pose
    eps_R: float = 0.6  # radians: rotation jump that rejects a low-confidence pose
    fallback: bool = True  # False: the "no fallback" ablation


@dataclass(frozen=True)
class GraspConfig:
    """Antipodal parallel-jaw grasp sampling on the target point cloud, and the ranking."""

    friction: float = 0.5  # mu: contact normals within arctan(mu) of the closing line
    min_width: float = 0.01  # meters
    max_width: float = 0.075  # meters (the gripper's open width)
    samples: int = 200
    approach_angles: int = 8  # rotations about the closing axis tried per contact pair
    lambda_t: float = 1.0  # per meter
    lambda_R: float = 0.05  # per radian
    min_points: int = 8  # a smaller target cloud gives "no antipodal grasp found"
    normal_neighbors: int = 8  # k of the PCA normals
    complete_symmetry: bool = True  # add the half-turn image about the top-face axis (blocks, cups)
    top_face_tolerance: float = 0.006  # meters below the highest point that still count as top face
    max_approach_z: float = -0.5  # approach z-component must be below this (from above the table)
    min_center_height: float = 0.01  # meters: the EE origin must stay above this height


@dataclass(frozen=True)
class AIDSConfig:
    depth_source: str = "true"  # "true" (the episode's depth) or "estimator" (evaluation depth model)
    camera_source: str = "estimated"  # "estimated" (from tracked background) or "true" (episode poses)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    gate: GateConfig = field(default_factory=GateConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    seed: int = 0

    def __post_init__(self):
        if self.depth_source not in ("true", "estimator"):
            raise ValueError(f"depth_source must be 'true' or 'estimator', got {self.depth_source!r}")
        if self.camera_source not in ("true", "estimated"):
            raise ValueError(f"camera_source must be 'true' or 'estimated', got {self.camera_source!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> "AIDSConfig":
        """A copy with nested fields changed, e.g. cfg.with_(gate={"tau": 0.3})."""
        updates = {}
        for key, value in changes.items():
            current = getattr(self, key)
            updates[key] = replace(current, **value) if isinstance(value, dict) else value
        return replace(self, **updates)
