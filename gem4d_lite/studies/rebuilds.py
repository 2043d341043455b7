"""Named recipe changes for the whole set of world models, each trained into its own folder.

A rebuild retrains every world model of the plan (``ship_rebuild.NAMES``) under one changed recipe, beside
the shipped models, against the shipped VAE, teachers and depth estimator (linked into the folder). It
takes longer than a session, so it is trained a few models at a time and each finished model is committed
as it lands; ``gem4d-lite ship-rebuild`` ships the folder once it is whole.

    gem4d-lite rebuild instruction-tokens-3x --only world_none_s0 world_dynamic_s0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gem4d_lite.checkpoints.loaders import checkpoint_dir
from gem4d_lite.studies.recipes import link_checkpoints, rebuild_all
from gem4d_lite.studies.ship_rebuild import NAMES

SHARED = ("vae", "teacher_dynamic", "teacher_static", "depth_estimator", "video_encoder")  # read, not retrained


@dataclass(frozen=True)
class Rebuild:
    """One recipe change: the steps of every model (at equal steps; the equal-compute `none` gets more)
    and the keywords of ``recipes.train_world_model`` that change (WorldModelConfig fields, ``ema_decay``)."""

    steps: int
    settings: dict = field(default_factory=dict)
    evidence: str = ""  # where the levers that chose it are measured


REBUILDS: dict[str, Rebuild] = {
    # the levers' "instruction tokens, 3x the compute, EMA 0.999": 3 x 3000 shipped steps at the tokens'
    # 1.13x step cost; its seeds 1 and 2 are the same train_world_model calls as world_none_s1 and _s2
    "instruction-tokens-3x": Rebuild(
        steps=7954, settings={"instruction_tokens": True, "instruction_dropout": 0.1, "ema_decay": 0.999},
        evidence="results/levers.md"),
}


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
    return rebuild_all(cache, out, world_steps=recipe.steps, quick=quick, progress=progress, device=device,
                       only=list(only or NAMES), world_settings=recipe.settings)
