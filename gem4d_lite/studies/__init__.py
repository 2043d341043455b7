"""Orchestration: the recipes that train the shipped checkpoints and the studies that train models to answer a question.

- :mod:`.recipes`: one function per shipped model and :func:`~gem4d_lite.studies.recipes.rebuild_all`
  (``gem4d-lite train``);
- :mod:`.rebuilds` and :mod:`.ship_rebuild`: the world models retrained under a named recipe change, a few
  at a time into rebuild/<name>, and shipped whole (``gem4d-lite rebuild``, ``ship-rebuild``);
- :mod:`.investigation`: one-factor studies of the recipe, graded on validation (``gem4d-lite investigate``);
- :mod:`.levers`: which lever makes the world models finish the instructed motion (``gem4d-lite levers``);
- :mod:`.regrade_plan`: after a ship, the graders still to do, run in order (``gem4d-lite regrade``);
  :mod:`.regrade`: the per-frame models' held-out numbers (``gem4d-lite regrade-frame-models``);
- :mod:`.loss_lab_sweep`: the loss lab's cached sweep (``python -m gem4d_lite.studies.loss_lab_sweep``).

Layer: above ``eval`` and ``viz`` (it trains with ``train`` and grades with ``eval``), below ``cli``.
"""

from gem4d_lite.studies.recipes import (EQUAL_COMPUTE_NAME, WORLD_MODEL_PLAN, WORLD_STEPS, ensure_data, rebuild_all,
                                        train_depth_estimator, train_teacher, train_vae, train_video_encoder,
                                        train_world_model)

__all__ = [
    "EQUAL_COMPUTE_NAME",
    "WORLD_MODEL_PLAN",
    "WORLD_STEPS",
    "ensure_data",
    "rebuild_all",
    "train_depth_estimator",
    "train_teacher",
    "train_vae",
    "train_video_encoder",
    "train_world_model",
]
