"""`gem4d-lite train all` reproduces the shipped world models: the recipe in studies/recipes.py is theirs.

When a rebuild ships (`gem4d-lite ship-rebuild`), its recipe (studies/rebuilds.py) must move into WORLD_STEPS,
WORLD_EMA_DECAY, WORLD_SETTINGS and WORLD_DATA; this fails until it has."""

import pytest

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.recipes import (EQUAL_COMPUTE_NAME, WORLD_EMA_DECAY, WORLD_SETTINGS, WORLD_STEPS,
                                       world_data_settings)
from gem4d_lite.studies.ship_rebuild import NAMES


@pytest.mark.parametrize("name", NAMES)
def test_the_shipped_world_model_was_trained_by_the_recipe_of_train_all(name):
    header = read_header(checkpoint_dir() / name, "world_model")
    loop, config = header["meta"]["loop"], WorldModelConfig.from_record(header["config"])
    if name == EQUAL_COMPUTE_NAME:  # more steps: the wall time of `dynamic`
        assert loop["steps"] >= WORLD_STEPS
    else:
        assert loop["steps"] == WORLD_STEPS
    assert loop["ema_decay"] == WORLD_EMA_DECAY
    assert header["meta"].get("train_episodes") == world_data_settings().get("train_episodes")  # absent: the recipe's 1536
    defaults = WorldModelConfig(variant=config.variant)
    for field in ("instruction_tokens", "instruction_dropout", "object_weight", "hidden", "depth", "patch"):
        expected = WORLD_SETTINGS.get(field, getattr(defaults, field))
        assert getattr(config, field) == expected, (field, getattr(config, field), expected)
