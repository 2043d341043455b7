"""The levers of the world-model study: what each one changes, on which base recipe, and the rows it is graded in.

A lever is a dict of WorldModelConfig fields to change, plus loop settings (``LOOP_FIELDS``): its compute as a
multiple of the base recipe's steps, its EMA decay, its seed and its training data as a multiple of the recipe's
episodes. :mod:`gem4d_lite.studies.levers` trains and grades
them; :mod:`gem4d_lite.studies.lever_tables` writes their tables.
"""

from __future__ import annotations

from dataclasses import fields

from gem4d_lite.models.world_model import Guidance
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.recipes import WORLD_SETTINGS

INSTRUCTION_DROPOUT = 0.1
LEVERS: dict[str, dict] = {
    "recipe + dropout": {},
    "width 224": {"hidden": 224},
    "8x8-pixel tokens": {"patch": 2},
    "weight on every moving part": {"weight_parts": "moving"},
    "block weight 5": {"object_weight": 5.0},
    "3x the compute, EMA 0.999": {"compute": 3.0, "ema_decay": 0.999},
    "block weight 5, 3x the compute, EMA 0.999": {"object_weight": 5.0, "compute": 3.0, "ema_decay": 0.999},
    "instruction tokens in attention": {"instruction_tokens": True},
    "instruction tokens, 3x the compute, EMA 0.999": {"instruction_tokens": True, "compute": 3.0, "ema_decay": 0.999},
    "instruction tokens in attention, seed 1": {"instruction_tokens": True, "seed": 1},  # is the gain the seed's?
    "instruction tokens in attention, seed 2": {"instruction_tokens": True, "seed": 2},
    # as many steps as the instruction tokens' 1x run: what the finer grid adds when it is paid for
    "8x8-pixel tokens + instruction tokens, 5x the compute": {"patch": 2, "instruction_tokens": True, "compute": 5.0},
    "instruction tokens, 3x the compute, EMA 0.999, seed 1": {"instruction_tokens": True, "compute": 3.0,
                                                              "ema_decay": 0.999, "seed": 1},
    "instruction tokens, 3x the compute, EMA 0.999, seed 2": {"instruction_tokens": True, "compute": 3.0,
                                                              "ema_decay": 0.999, "seed": 2},
    # the gripper's final error fell 11.5 -> 8 px from 1x to 3x: does it keep falling with the compute?
    "instruction tokens, 5x the compute, EMA 0.999": {"instruction_tokens": True, "compute": 5.0, "ema_decay": 0.999},
    "instruction tokens, 5x the compute, EMA 0.999, seed 1": {"instruction_tokens": True, "compute": 5.0,
                                                              "ema_decay": 0.999, "seed": 1},  # the block's gain
    # the 5x lever ends the gripper 2.8 px off on its training clips and 6.8 px off on validation: more episodes
    "instruction tokens, 3x the compute, EMA 0.999, 4x the data": {"instruction_tokens": True, "compute": 3.0,
                                                                   "ema_decay": 0.999, "data": 4.0},
    # on training episodes the 5x models end 2.8-2.9 px off (validation 6.8-7.3); 4x the episodes at 3x fit them less
    "instruction tokens, 5x the compute, EMA 0.999, 4x the data": {"instruction_tokens": True, "compute": 5.0,
                                                                   "ema_decay": 0.999, "data": 4.0},
    # 4x the episodes at 5x: the gripper 5.6 px off and the held-out loss still falling at the last step, gap +0.08
    "instruction tokens, 8x the compute, EMA 0.999, 4x the data": {"instruction_tokens": True, "compute": 8.0,
                                                                   "ema_decay": 0.999, "data": 4.0},
    # the swap test: the 4x/5x gripper goes for the named object but ends within 8 px of none in 38 % of the clips
    # (aside more than short): weight the gripper's pixels too (not the arm's, as "every moving part")
    "gripper and block weight, instruction tokens, 5x the compute, EMA 0.999, 4x the data": {
        "weight_parts": "gripper", "instruction_tokens": True, "compute": 5.0, "ema_decay": 0.999, "data": 4.0},
    # 8x on 4x the episodes: the held-out loss flat from step 18500 on while the training loss falls (gap +0.100),
    # so the 6144 episodes are the limit there, not the steps: four times as many again, at the same compute
    "instruction tokens, 8x the compute, EMA 0.999, 16x the data": {"instruction_tokens": True, "compute": 8.0,
                                                                    "ema_decay": 0.999, "data": 16.0},
    # on validation every model ends the gripper where the task usually ends, not where the scene asks (grounding
    # near 0; near 1 on its training clips): mirrored clips double the layouts it sees, at the 3x seeds' compute
    "mirrored clips, instruction tokens, 3x the compute, EMA 0.999": {
        "mirror": True, "instruction_tokens": True, "compute": 3.0, "ema_decay": 0.999},
}
# a lever's training-loop settings: budget (x budget_steps), EMA, seed, training episodes (x the recipe's 1536)
LOOP_FIELDS = ("compute", "ema_decay", "seed", "data")
# The recipe every lever changes one thing of: the world models' recipe when the levers were measured (3000 steps,
# EMA 0.998, every WorldModelConfig field at its default, no instruction dropout). Frozen here, so that the study
# stays the same study once the shipped recipe has moved on to what the levers chose (docs/design.md §9).
BASE_STEPS = 3000
BASE_EMA_DECAY = 0.998
REFERENCE_TITLE = "3000-step none s0 (no dropout)"  # the base recipe itself, seed 0, graded at w 1 in every run
REFERENCE_NAME = "lever_reference_none_s0"  # its checkpoint under cache/levers (trained there when absent)
REFERENCE_ROW = f"{REFERENCE_TITLE}, w 1"  # what every row is paired with, clip by clip
SAMPLER_TITLE = "3000-step none s0, Heun steps"  # a sampling-only lever: the reference at other sampler step counts
SAMPLER_STEPS = (10, 40)  # beside the protocol's 20
# a sampling-only lever on a lever's model: its starting noise times a temperature below 1 (1 = the protocol's). Is the
# gripper's final error the spread of the samples (which a lower temperature narrows) or a bias of them?
TEMPERATURE_TITLE = "instruction tokens, 5x the compute, EMA 0.999, noise temperature"
TEMPERATURE_OF = "instruction tokens, 5x the compute, EMA 0.999"  # the lever whose model it samples, at w 2
TEMPERATURES = (0.5, 0.0)
SAMPLING_TITLES = (SAMPLER_TITLE, TEMPERATURE_TITLE)  # the levers that sample a trained model and train nothing
CEILING_ROW, FLOOR_ROW = "VAE reconstruction (latent ceiling)", "zero motion (floor)"
GUIDANCE: dict[str, Guidance] = {
    "w 1": Guidance(1.0), "w 1.5": Guidance(1.5), "w 2": Guidance(2.0), "w 3": Guidance(3.0),
    "w 2 on t in [0.2, 0.8]": Guidance(2.0, 0.2, 0.8),
}
GUIDANCE_OF_OTHER_LEVERS = ("w 1", "w 2")  # the full sweep runs on the recipe's lever; the others at off and 2
ARCHITECTURE_FIELDS = ("hidden", "depth", "heads", "patch", "instruction_tokens")  # what sets a step's cost


def lever_name(title: str) -> str:
    """Checkpoint name of a lever run: ``lever_`` + the title's words."""
    return "lever_" + "_".join("".join(c if c.isalnum() else " " for c in title).split())


def architecture(change: dict) -> tuple:
    """What sets a step's cost: the model's size (``ARCHITECTURE_FIELDS``), not its loss or loop."""
    return tuple(sorted((k, v) for k, v in change.items() if k in ARCHITECTURE_FIELDS))


def base_settings() -> dict:
    """The WorldModelConfig fields that undo the shipped recipe's settings (``recipes.WORLD_SETTINGS``): each at its
    default, as the base recipe had them."""
    defaults = {f.name: f.default for f in fields(WorldModelConfig)}
    return {name: defaults[name] for name in WORLD_SETTINGS}
