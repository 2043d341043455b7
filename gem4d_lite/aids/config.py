"""Every threshold of AIDS in one place, with its unit and the paper's symbol."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace


@dataclass(frozen=True)
class SegmentationConfig:
    """Color segmentation in OpenCV HSV (H in [0, 180), S and V in [0, 255])."""

    # Shading and blob textures keep the hue but move S and V: test the hue tightly, S and V
    # loosely (measured on rendered episodes: object pixels have S >= ~55, V >= ~45; the table
    # is H = 16 and yellow H = 25, so the tolerance must stay below ~8).
    min_saturation: int = 50
    min_value: int = 40
    hue_tolerance: int = 6  # +- around the named color's hue
    min_pixels: int = 4  # a mask with fewer pixels counts as "not found"
    # the bin: a dark warm gray (H ~ 15; the arm and room are cool grays, the cup near-white S < 8)
    bin_hue_tolerance: int = 10
    bin_min_saturation: int = 3
    bin_max_saturation: int = 45
    bin_max_value: int = 230
    flat_max_height: float = 0.01  # meters above the table: a target disk (4 mm) is below, a block above
    footprint_margin: float = 0.004  # meters: low pixels within the block's xy footprint + this belong to it
    merge_radius: float = 0.06  # meters: fragments whose 3D centroid is this close join the chosen object
    ee_merge_px: int = 4  # pixels: magenta fragments this close to the largest one join the EE mask
    prompt_radius_px: float = 1.5  # pixels: a component within this distance of a seed point is prompted


@dataclass(frozen=True)
class TrackerConfig:
    """Pyramidal Lucas-Kanade with a forward-backward check (the CoTracker3 stand-in)."""

    window: int = 9  # LK window side, pixels of the UPSCALED frame (9 at upsample 2 = 4.5 frame pixels)
    pyramid_levels: int = 3
    forward_backward_px: float = 1.0  # max forward-backward error for a reliable point, pixels
    upsample: int = 2  # frames are upscaled by this factor before LK (64x64 is tiny)
    photometric_scale: float = 20.0  # gray levels: LK's mean patch difference that drops confidence by 1/e
    min_eigenvalue: float = 1e-5  # OpenCV's minEigThreshold: flatter (textureless) windows are not tracked
    color: bool = False  # LK on RGB, not gray: delta_avg +0.013 overall (gripper 0.06 -> 0.11), ~2.5x slower
    # a tracked point is reliable when visible and its confidence exceeds this: the default cut of
    # PointTracks.reliable(), the only matches that move the tracker's anchor, and V_t of the gate
    reliable_confidence: float = 0.5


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

    yaw_hypotheses: int = 12  # initial rotations about the approach axis, over [0, pi) (the gripper's symmetry)
    icp_iterations: int = 6  # fine ICP iterations (voxel-grid neighbours) per refined hypothesis and opening
    exact_iterations: int = 3  # then this many with exact (KD-tree) neighbours
    inlier_distance: float = 0.006  # meters, for fitness / inlier RMSE
    approach_directions: int = 14  # initial approach axes on a Fibonacci sphere (straight down included)
    coarse_iterations: int = 10  # ICP iterations on every hypothesis (voxel-grid nearest neighbours)
    icp_method: str = "point_to_plane"  # or "point_to_point" (Kabsch on the correspondences)
    prune_after: int = 6  # coarse iterations on every hypothesis, after which only the best...
    prune_keep: int = 24  # ...this many go on
    coarse_points: int = 40  # observed points used in the coarse stage (a subsample, for speed)
    refine_top_k: int = 5  # coarse winners refined at every opening (+ init_pose when given)...
    distinct_translation: float = 0.01  # ...distinct: no kept pose within this many meters...
    distinct_rotation: float = 0.25  # ...and this many radians (beyond the pi symmetry)
    trim_start: float = 0.03  # meters: coarse ICP ignores correspondences farther than this at first...
    trim_end: float = 0.012  # ...shrinking to this
    trim_fine_start: float = 0.02  # meters: the fine ICP (each opening) starts at this trim, shrinking to trim_end
    cad_spacing: float = 0.002  # meters between CAD surface samples
    min_points: int = 8  # fewer observed EE points: no registration (status "too_few_points", kappa 0)
    max_points: int = 200  # larger clouds are subsampled to this many points (speed)
    free_space_margin: float = 0.01  # meters: CAD surface this far in front of the seen depth violates free space
    track_kappa: float = 0.8  # with init_pose: accept its refinement at once if kappa >= this (> 1: always search)
    tie_tolerance: float = 0.02  # kappas this close are tied: nearest init_pose, else most downward approach, wins
    full_support_points: int = 30  # kappa is scaled by min(1, M / this): few points, less confidence
    # kappa*: below it the temporal check applies. 0.9 lies above what a perfect fit scores (~0.87), so
    # every frame is checked: on val episodes, flipped fits reached kappa 0.80-0.87, as high as correct ones.
    kappa_star: float = 0.9
    kappa_floor: float = 0.5  # lite addition: a fit below this explains too few points and is always rejected
    centroid_tolerance: float = 0.1  # meters: a rejected frame's mask centroid farther than this from the
    # interpolation between accepted neighbors is not trusted (the interpolation is used instead)
    eps_t: float = 0.3  # meters: translation jump that rejects a low-confidence pose (9-frame clips: the EE moves up to ~0.26 m per frame)
    eps_R: float = 1.0  # radians: rotation jump that rejects a low-confidence pose
    fallback: bool = True  # False: the "no fallback" ablation
    openings: tuple[float, ...] = (0.0, 0.05, 0.075)  # meters: gripper openings the CAD is registered at
    ee_depth_band: float = 0.05  # meters around the median depth of the EE mask (the gripper spans less along a ray)
    # frame 0's pose is the start pose the robot knows from its joints (not its registration): the fallback's
    # centroid-to-origin offset is then measured against the truth, which cancels most of a depth bias
    anchor_start: bool = True


@dataclass(frozen=True)
class GraspConfig:
    """Antipodal parallel-jaw grasp sampling on the target point cloud, and the ranking."""

    friction: float = 0.5  # mu: contact normals within arctan(mu) of the closing line
    min_width: float = 0.01  # meters
    max_width: float = 0.075  # meters (the gripper's open width)
    samples: int = 500  # contact samples per call (~6 ms at 60 points; 200 left grasp centers ~1.5 cm off)
    approach_angles: int = 8  # rotations about the closing axis tried per contact pair
    lambda_t: float = 1.0  # per meter
    lambda_R: float = 0.05  # per radian
    min_points: int = 8  # a smaller target cloud gives "no antipodal grasp found"
    max_points: int = 1000  # larger clouds are randomly subsampled to this many points
    normal_neighbors: int = 8  # k of the PCA normals
    complete_symmetry: bool = True  # add the half-turn image about the top-face axis (blocks, cups)
    top_face_tolerance: float = 0.004  # meters below the highest point that still count as top face
    max_approach_z: float = -0.5  # approach z-component must be below this (from above the table)
    min_center_height: float = 0.01  # meters: the EE origin must stay above this height
    jaw_clearance: float = 0.005  # meters: the whole cloud must fit within max_width/2 - this of the grasp center
    # with a fitted block only grasps centered on it within this (meters) are kept, > 0.05: all; the video's EE
    # sits 1.5-2.5 cm high at the grasp frame on estimated depth and pulled the grasp to the block's top edge
    fitted_center_tolerance: float = 0.01
    # reach insertion (aids.trajectory.insert_reach), with a fitted target disk only:
    reach_height: float = 0.035  # meters: EE origin above the target (fingertips 1 cm beyond it: ~2 cm above the disk)
    reach_radius: float = 0.05  # meters: the video's EE must come this close (in the plane) to the target
    # push insertion (aids.trajectory.insert_push), slide with a fitted block only:
    push_height: float = 0.02  # meters: EE origin while pushing (fingertips 1 cm lower; the block is 5 cm high)
    push_below: float = 0.08  # meters: frames whose EE is lower than this are the push phase


@dataclass(frozen=True)
class CameraPoseConfig:
    """Camera motion from tracked background (table) points lifted with depth (aids.camera_pose)."""

    inlier_distance: float = 0.02  # meters: RANSAC inlier threshold between lifted frame-0 and frame-t points
    ransac_iterations: int = 20  # 3-point hypotheses per frame (20% outliers: a frame fails with p ~ 1e-6)
    weighted_refit: bool = True  # refit on the inliers with inverse-variance weights of the lifted points
    min_points: int = 6  # fewer usable tracks (or inliers) -> keep the previous pose and flag the frame
    max_depth_jump: float = 0.03  # relative depth spread of the 4 neighbors that marks a depth edge
    table_height: float = 0.003  # meters: |world z| of a query pixel on the table (target disks are 4 mm)
    mask_margin: int = 2  # pixels between a query and the excluded masks
    border: int = 3  # pixels between a query and the image border (the LK window)
    background_tracks: int = 48  # table points sampled in frame 0 and tracked through the clip
    seed: int = 0


@dataclass(frozen=True)
class ShapeConfig:
    """Known object shapes fitted to masks (aids.shape_fit): depth-free poses of blocks and target disks."""

    block_size: float = 0.05  # meters: the kit's blocks are cubes of this side (as the EE's CAD, a known model)
    disk_radius: float = 0.045  # meters: target disks
    disk_height: float = 0.004  # meters
    disk_sections: int = 24  # polygon vertices of a disk's outline
    softness: float = 0.35  # pixels: the sigmoid scale of a pixel's coverage by a projected polygon
    window_margin: int = 3  # pixels around the mask's bounding box that the silhouette cost looks at
    search_radius: float = 0.03  # meters: grid search +- this around the mask centroid's ray on the table...
    search_step: float = 0.0075  # ...in steps of this
    yaw_step_deg: float = 10.0  # block yaw grid over [0, 90) degrees (a cube's 4-fold symmetry)
    refine_starts: int = 3  # Nelder-Mead from this many best grid points
    refine_iterations: int = 80
    model_spacing: float = 0.004  # meters between points of the fitted block's model cloud
    max_component_mismatch: float = 0.5  # a color component neither shape fits better than this is "unknown"
    enabled: bool = True  # False: blocks and disks by the height split alone, grasps from the cloud alone


@dataclass(frozen=True)
class TrajectoryConfig:
    """From the recovered EE trajectory to action waypoints (aids.trajectory)."""

    pregrasp_height: float = 0.08  # meters back along the grasp's approach axis
    release_tie: float = 0.01  # meters: a put releases at the earliest frame this close to the closest to the place
    smoothing_subdivisions: int = 2  # every segment between two waypoints is cut into this many


@dataclass(frozen=True)
class IKConfig:
    """Inverse kinematics of the waypoints (aids.ik)."""

    pos_tolerance: float = 1e-3  # meters: a frame converged when its position error is below this ...
    rot_tolerance: float = 1e-2  # radians: ... and its rotation error below this
    retries: int = 2  # rounds of retries for the frames that did not converge
    random_seeds: int = 24  # random joint configurations added to the starts of each retry


@dataclass(frozen=True)
class AIDSConfig:
    depth_source: str = "true"  # "true" (the episode's depth) or "estimator" (evaluation depth model)
    camera_source: str = "estimated"  # "estimated" (from tracked background) or "true" (episode poses)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    gate: GateConfig = field(default_factory=GateConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    camera_pose: CameraPoseConfig = field(default_factory=CameraPoseConfig)
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    ik: IKConfig = field(default_factory=IKConfig)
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
