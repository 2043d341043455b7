"""Named recipe changes for the whole set of world models, each trained into its own folder.

A rebuild retrains every world model of the plan (``ship_rebuild.NAMES``) under one changed recipe, beside
the shipped models, against the shipped VAE, teachers and depth estimator (linked into the folder). It
takes longer than a session, so it is trained a few models at a time and each finished model is committed
as it lands; ``gem4d-lite ship-rebuild`` ships the folder once it is whole.

Its models are trained in several sessions, possibly on different hosts, so the wall times of its runs do not
compare. The equal-compute `none` therefore gets its steps from the CPU cost of a `dynamic` step over a `none`
step under the recipe, measured side by side in one run (``equal_compute_ratio``) and kept in the folder's
``step_costs.json``, so that a resumed run keeps its step count.

    gem4d-lite rebuild instruction-tokens-3x --only world_none_s0 world_dynamic_s0
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

from gem4d_lite.checkpoints.links import link_checkpoints
from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.levers import interleaved_step_costs
from gem4d_lite.studies.recipes import EQUAL_COMPUTE_NAME, rebuild_all, world_data_settings
from gem4d_lite.studies.ship_rebuild import NAMES

SHARED = ("vae", "teacher_dynamic", "teacher_static", "depth_estimator", "video_encoder")  # read, not retrained


@dataclass(frozen=True)
class Rebuild:
    """One recipe change: the steps of every model (at equal steps; the equal-compute `none` gets more),
    the keywords of ``recipes.train_world_model`` that change (WorldModelConfig fields, ``ema_decay``) and the
    training episodes as a multiple of the recipe's (``data``; more are built on first use)."""

    steps: int
    settings: dict = field(default_factory=dict)
    data: float = 1.0

    def world_settings(self, quick: bool = False) -> dict:
        """The ``train_world_model`` keywords of every world model: ``settings``, and ``train_episodes`` where
        ``data`` asks for other than the recipe's episodes."""
        return {**self.settings, **world_data_settings(self.data, quick)}


REBUILDS: dict[str, Rebuild] = {
    # the levers' "instruction tokens, 3x the compute, EMA 0.999" (results/levers.md): 3 x 3000 shipped steps at
    # the tokens' 1.13x step cost; its seeds 1 and 2 are the same train_world_model calls as world_none_s1 and _s2
    "instruction-tokens-3x": Rebuild(
        steps=7954, settings={"instruction_tokens": True, "instruction_dropout": 0.1, "ema_decay": 0.999}),
    # the levers' "instruction tokens, 8x the compute, EMA 0.999, 4x the data": the first lever that beats the
    # shipped recipe with a paired interval that excludes 0 (results/levers.md); 8 x 3000 base steps at the
    # tokens' 1.13x step cost, on 6144 training episodes; its world_none_s0 is that lever's train_world_model call
    "instruction-tokens-8x-4x-data": Rebuild(
        steps=21211, settings={"instruction_tokens": True, "instruction_dropout": 0.1, "ema_decay": 0.999}, data=4.0),
}


def equal_compute_ratio(recipe: Rebuild, rounds: int = 3, steps: int = 3) -> dict[str, float]:
    """CPU seconds of a `none` and a `dynamic` training step under ``recipe`` (batch 16, one thread, median of
    ``rounds`` interleaved rounds of ``steps`` steps: ``levers.interleaved_step_costs``) and their ratio."""
    config_fields = {f.name for f in fields(WorldModelConfig)}
    settings = {k: v for k, v in recipe.settings.items() if k in config_fields}
    configs = {variant: WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                                         **settings) for variant in ("none", "dynamic")}
    costs = interleaved_step_costs(configs, rounds, steps)
    return {**costs, "ratio": costs["dynamic"] / costs["none"]}


def equal_compute_steps(recipe: Rebuild, folder: Path) -> int:
    """Steps of the rebuild's equal-compute `none`: recipe.steps x the measured cost ratio, measured once and
    kept in ``folder/step_costs.json`` (a resumed run must keep its step count)."""
    path = folder / "step_costs.json"
    if not path.exists():
        path.write_text(json.dumps(equal_compute_ratio(recipe), indent=1))
    return max(recipe.steps, round(recipe.steps * json.loads(path.read_text())["ratio"]))


def rebuild_folder(name: str) -> Path:
    """Where the rebuild ``name`` is trained and committed: rebuild/<name> (relative to the working directory)."""
    return Path("rebuild") / name


def train_rebuild(cache: str | Path, name: str, only: list[str] | None = None, folder: str | Path | None = None,
                  checkpoints: Path | None = None, device: str = "cpu", progress: bool = True,
                  quick: bool = False) -> dict[str, float]:
    """Train the world models ``only`` (default: all of the plan's) of rebuild ``name`` into ``folder``
    (default rebuild/<name>), against the VAE and teachers in ``checkpoints`` (default: the shipped ones);
    returns their wall times in s (also merged into the folder's training_times.json)."""
    if name not in REBUILDS:
        raise ValueError(f"unknown rebuild {name!r}; known: {sorted(REBUILDS)}")
    unknown = sorted(set(only or []) - set(NAMES))
    if unknown:
        raise ValueError(f"not a world model of the plan: {unknown}; the plan's: {NAMES}")
    recipe = REBUILDS[name]
    out = Path(folder) if folder is not None else rebuild_folder(name)
    out.mkdir(parents=True, exist_ok=True)
    link_checkpoints(checkpoints or checkpoint_dir(), out, SHARED)
    names = list(only or NAMES)
    equal_compute = equal_compute_steps(recipe, out) if EQUAL_COMPUTE_NAME in names and not quick else None
    return rebuild_all(cache, out, world_steps=recipe.steps, quick=quick, progress=progress, device=device,
                       only=names, world_settings=recipe.world_settings(quick), equal_compute=equal_compute)
