"""Move a finished world-model rebuild into tiny_data: every world model of the plan at once, or nothing.

A rebuild of the world models under a changed recipe (``gem4d-lite rebuild``, ``studies/rebuilds.py``) is
trained into its own folder and committed there model by model, because it takes longer than one
session. Once the folder holds every world model of the plan, this copies them into
``tiny_data/checkpoints``, merges their wall times into ``training_times.json`` and rewrites the
manifest; the results already graded on its models (``<folder>/results``, written beside its training) move
into results/. It refuses a folder that lacks one of them or whose models disagree on the recipe (every
field but the variant and its own fields, ``WorldModelConfig.recipe``), so the shipped tables never mix two recipes.

    gem4d-lite ship-rebuild rebuild/<name> [--check]
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.recipes import EQUAL_COMPUTE_NAME, WORLD_MODEL_PLAN
from gem4d_lite.tiny_data import SIZE_LIMIT_BYTES, write_manifest

NAMES = [f"world_{variant}_s{seed}" for variant, seed in WORLD_MODEL_PLAN] + [EQUAL_COMPUTE_NAME]


def check_rebuild(folder: Path) -> dict[str, float]:
    """Raise unless ``folder`` holds every world model of the plan with one recipe; returns their wall times."""
    missing = [name for name in NAMES if not (folder / f"{name}.safetensors").exists()]
    if missing:
        raise FileNotFoundError(f"{folder}: missing {missing}; the rebuild is not finished")
    recipes = {}
    for name in NAMES:  # one architecture and loss, one EMA, one training set (the steps differ for the eqc model)
        header = read_header(folder / name, "world_model")
        config = WorldModelConfig(**header["config"])
        meta = header["meta"]
        recipes[name] = json.dumps({**config.recipe(), "ema_decay": meta.get("loop", {}).get("ema_decay"),
                                    "train_episodes": meta.get("train_episodes")}, sort_keys=True)
    if len(set(recipes.values())) > 1:
        first = NAMES[0]
        other = next(name for name in NAMES if recipes[name] != recipes[first])
        raise ValueError(f"{folder}: {other} was trained with another recipe than {first}")
    times = json.loads((folder / "training_times.json").read_text())
    return {name: times[name] for name in NAMES}


def ship(folder: Path, target: Path, results: Path | None = None) -> str:
    """Copy the rebuild's world models into ``target`` and merge their wall times; move the results graded on them
    before the ship (``folder/results``, see ``studies.regrade_plan``) into ``results``, replacing the files of the
    same names; what was shipped, in words."""
    times = check_rebuild(folder)
    for name in NAMES:
        for suffix in (".json", ".safetensors"):
            shutil.copyfile(folder / f"{name}{suffix}", target / f"{name}{suffix}")
    graded = sorted(p for p in (folder / "results").glob("*") if p.is_file()) if results is not None else []
    for path in graded:
        results.mkdir(parents=True, exist_ok=True)
        shutil.move(path, results / path.name)
    log = target / "training_times.json"
    log.write_text(json.dumps({**json.loads(log.read_text()), **times}, indent=1, sort_keys=True))
    write_manifest()
    size = sum(p.stat().st_size for p in target.parent.rglob("*") if p.is_file())
    moved = f"; moved {len(graded)} results files graded on them into {results}" if graded else ""
    return (f"shipped {len(NAMES)} world models from {folder}; tiny_data is {size / 1e6:.1f} MB"
            f" (limit {SIZE_LIMIT_BYTES / 1e6:.0f}){moved}\n{AFTER_THE_SHIP}")


# what the ship leaves to do by hand: the pins and the tables of the shipped weights that the suite checks
AFTER_THE_SHIP = """next:
  set WORLD_STEPS, WORLD_EMA_DECAY, WORLD_SETTINGS and WORLD_DATA in gem4d_lite/studies/recipes.py to the
    rebuild's recipe (tests/studies/test_shipped_recipe.py) and SHIPPED_GUIDANCE in
    gem4d_lite/models/world_model.py to the sweep's choice (results/guidance_choice.md)
  python tests/checkpoints/test_shipped_samples.py        # re-pin the shipped world models' rollouts
  python tests/checkpoints/test_checkpoint_integrity.py   # docs/bad_inputs.md: the shipped files' sizes
  python -m pytest, commit, then gem4d-lite regrade (hours: nohup it)"""
