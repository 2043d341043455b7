"""AIDS, the Adaptive Inverse Dynamic System (paper section 3.3): video frames -> joint actions.

grounding -> initial EE pose (CAD registration) -> dual-criterion gated keypoint tracking ->
per-frame EE pose with confidence + geometry-kinematics fallback -> grasp insertion ->
inverse kinematics. Every threshold lives in `config.AIDSConfig`. AIDS reads frames, depth, the
camera and the robot model, never simulator state: the replay of its actions in the simulator and
its evaluation on episodes are in `gem4d_lite.eval` (`replay`, `aids_evaluate`).
"""

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.pipeline import AIDSResult, extract_actions

__all__ = [
    "AIDSConfig",
    "AIDSResult",
    "extract_actions",
]
