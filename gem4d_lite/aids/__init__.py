"""AIDS, the Adaptive Inverse Dynamic System (paper section 3.3): video frames -> joint actions.

grounding -> initial EE pose (CAD registration) -> dual-criterion gated keypoint tracking ->
per-frame EE pose with confidence + geometry-kinematics fallback -> grasp insertion ->
inverse kinematics -> replay in the simulator. Every threshold lives in `config.AIDSConfig`.
"""
