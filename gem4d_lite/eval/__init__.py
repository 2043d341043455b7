"""Evaluation of world models on held-out episodes.

competence (the two trivial floors), learning_curve, protocol + tables (mini Tables 1 and 3),
closed_loop + task_success (the whole system and mini Table 2), part_motion (motion by part),
aids_evaluate (AIDS on episodes: success, pose errors against the truth, the fault table), replay
(AIDS's actions replayed in the simulator), aids_attribution (AIDS's stages swapped for the truth),
the loss lab of notebook 02c.

The functions named like their module (``competence.competence``, ``closed_loop.closed_loop``,
``learning_curve.learning_curve``) are imported from the module, so the package attribute stays the module.

eval loads checkpoints (:mod:`gem4d_lite.checkpoints`) and grades them; it never trains a model of
the recipes (the studies that do are in :mod:`gem4d_lite.studies`).
"""

from gem4d_lite.eval.aids_evaluate import EpisodeReport, run_on_episode
from gem4d_lite.eval.closed_loop import ClosedLoopRun
from gem4d_lite.eval.competence import Competence, competence_4d, floors, generate_clips, generate_clips_4d
from gem4d_lite.eval.learning_curve import snapshot_stems, write_curve
from gem4d_lite.eval.protocol import ProtocolConfig, Row
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.eval.tables import run_table
from gem4d_lite.eval.task_success import SuccessConfig, run_table2

__all__ = [
    "EpisodeReport",
    "run_on_episode",
    "ClosedLoopRun",
    "Competence",
    "competence_4d",
    "floors",
    "generate_clips",
    "generate_clips_4d",
    "snapshot_stems",
    "write_curve",
    "ProtocolConfig",
    "Row",
    "replay_actions",
    "run_table",
    "SuccessConfig",
    "run_table2",
]
