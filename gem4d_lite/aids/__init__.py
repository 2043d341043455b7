"""AIDS, the Adaptive Inverse Dynamic System (paper section 3.3): video frames -> joint actions.

grounding -> initial EE pose (CAD registration) -> dual-criterion gated keypoint tracking ->
per-frame EE pose with confidence + geometry-kinematics fallback -> grasp insertion ->
inverse kinematics -> replay in the simulator. Every threshold lives in `config.AIDSConfig`.
"""

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.evaluate import EpisodeReport, run_on_episode
from gem4d_lite.aids.pipeline import AIDSResult, extract_actions, replay_actions

__all__ = [
    "AIDSConfig",
    "EpisodeReport",
    "run_on_episode",
    "AIDSResult",
    "extract_actions",
    "replay_actions",
]
