"""Mini Table 2: task success of AIDS on true videos and on world-model rollouts (paper section 4.2).

For held-out test episodes of every task, AIDS extracts actions and the simulator replays them from
the episode's true start state. Rows:

- **true video, true depth**: the ceiling of the extraction itself;
- **true video, estimated depth**: the same frames with the evaluation depth estimator's depth, the
  depth every rollout row must use (a generated video has no true depth);
- one row per world model: ``k`` rollouts per episode from the shared noise of
  :func:`gem4d_lite.eval.protocol.noise_seeds`, every shipped training seed, depth estimated;
- for ``tesseract``, which generates depth and is given the true first-frame depth, a second row
  on the same rollouts with AIDS reading the depth it generated (``tesseract (its own depth)``).

The same table on validation episodes (``SuccessConfig.split = "val"``: ``table2_val.json``) is the one to make
choices on (the guidance scale, the recipe, the best variant), so that the test table is run once at the end.

A run can keep the rows of an earlier ``table2.json`` (``keep=True``) when they were made with the
same configuration and episodes; only the variants that have no row there are rolled out.

Success is reported per task and overall, as the mean and standard deviation over training seeds of
the per-seed success rate (each rate over episodes x generations).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import checkpoint_dir, depth_function, load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.eval.closed_loop import CLOSED_LOOP_AIDS, closed_loop_runs
from gem4d_lite.eval.protocol import (OWN_DEPTH_SUFFIX, bootstrap_differences, guidance_words, noise_seed,
                                      require_guidable)
from gem4d_lite.eval.tables import shipped_stems
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, check_guidance_scale, sampling_guidance
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import Episode, make_episode
from gem4d_lite.world.tasks import TASKS

TABLE2_VARIANTS = ("none", "repa", "dynamic", "gf", "tesseract")
TABLE2_SEED_OFFSET = 3000  # test-split seeds of Table 2's episodes (the other tables use the first few hundred)


@dataclass(frozen=True)
class SuccessConfig:
    """episodes_per_task: held-out episodes of each task; k: rollouts per episode and model;
    steps: sampler steps; seed: offsets the rollout noise (as ProtocolConfig.seed); guidance: classifier-free
    guidance scale w of every rollout (as ProtocolConfig.guidance); split: "test" (the table) or "val" (the same
    table on validation episodes, to make choices on)."""

    episodes_per_task: int = 8
    k: int = 4
    steps: int = 20
    seed: int = 0
    guidance: float = SHIPPED_GUIDANCE
    split: str = "test"

    def __post_init__(self):
        check_guidance_scale(self.guidance)
        if self.split not in ("test", "val"):
            raise ValueError(f"split must be 'test' or 'val', got {self.split!r}")
        for name in ("episodes_per_task", "k", "steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


def table2_episodes(config: SuccessConfig) -> list[Episode]:
    """The held-out episodes, task-major: seeds of config.split from TABLE2_SEED_OFFSET on."""
    return [make_episode(task, SEED_START[config.split] + TABLE2_SEED_OFFSET + i)
            for task in TASKS for i in range(config.episodes_per_task)]


def table2_name(config: SuccessConfig) -> str:
    """The stem of the table's files: "table2" (test episodes) or "table2_val"."""
    return "table2" if config.split == "test" else f"table2_{config.split}"


def rollout_seed(episode: Episode, generation: int, config: SuccessConfig) -> int:
    """The noise seed of one rollout: the same for every model (as protocol.noise_seeds)."""
    return noise_seed(episode.seed, generation, config.seed)


def success_rates(success: np.ndarray, tasks: list[str]) -> dict[str, list[float]]:
    """success (S, K, N) bool -> {task or "all": per-seed success rates (S,)}."""
    tasks_array = np.array(tasks)
    out = {task: success[:, :, tasks_array == task].mean(axis=(1, 2)).tolist() for task in TASKS}
    out["all"] = success.mean(axis=(1, 2)).tolist()
    return out


def true_video_row(episodes: list[Episode], aids_config: AIDSConfig, depth_fn=None, progress: bool = True) -> dict:
    """AIDS on the episodes' own frames (one 'seed', one 'generation')."""
    success = np.array([[[run_on_episode(e, aids_config, depth_fn=depth_fn).success
                          for e in tqdm(episodes, desc=f"AIDS on true video ({aids_config.depth_source} depth)",
                                        disable=not progress)]]])
    return {"success": success, "seeds": [0]}


def model_success_rows(name: str, stems: list[Path], vae, depth_fn, episodes: list[Episode], config: SuccessConfig,
                       progress: bool = True) -> dict[str, dict]:
    """AIDS on k rollouts per episode of every checkpoint in ``stems``: {row name: {"success": (S, K, N), ...}}.

    One row (estimated depth); for a model that generates depth a second one, ``name`` +
    OWN_DEPTH_SUFFIX, in which AIDS reads that depth on the same rollouts."""
    success, seeds, median_error = {}, [], {}
    bar = tqdm(total=len(stems) * config.k * len(episodes), desc=f"closed loop {name}", disable=not progress)
    for stem in stems:
        video, model_config, meta = load_world_model(stem)
        seeds.append(int(meta.get("loop", {}).get("seed", len(seeds))))
        tokenizer = model_config.tokenizer()
        guidance = sampling_guidance(model_config, config.guidance)
        sources = ("estimator", "generated") if video.depth_channels else ("estimator",)
        per_seed = {source: [] for source in sources}
        for g in range(config.k):
            per_generation = {source: [] for source in sources}
            for episode in episodes:
                runs = closed_loop_runs(episode, video, vae, tokenizer, depth_fn, rollout_seed(episode, g, config),
                                        config.steps, CLOSED_LOOP_AIDS, sources, guidance)
                for source, run in runs.items():
                    per_generation[source].append(run.report.success)
                    median_error.setdefault(source, []).append(run.summary()["median_ee_translation_error_m"])
                bar.update()
            for source in sources:
                per_seed[source].append(per_generation[source])
        for source in sources:
            success.setdefault(source, []).append(per_seed[source])
    bar.close()
    names = {"estimator": name, "generated": name + OWN_DEPTH_SUFFIX}
    return {names[source]: {"success": np.array(rows), "seeds": seeds,
                            "median_ee_error_m": float(np.nanmedian(median_error[source]))}
            for source, rows in success.items()}


PAIRED = (("dynamic", "none"), ("repa", "none"), ("gf", "none"), ("tesseract", "none"),
          ("tesseract" + OWN_DEPTH_SUFFIX, "none"), ("gf", "dynamic"), ("tesseract", "dynamic"),
          ("tesseract" + OWN_DEPTH_SUFFIX, "dynamic"))  # Table 2's paired comparisons: a - b on the same episodes


def paired_success(a: np.ndarray, b: np.ndarray, resamples: int = 2000, seed: int = 0) -> dict:
    """Success rate of ``a`` minus ``b`` (each (S, K, N) bool over the same N episodes): the difference and its
    95 % paired-bootstrap interval (episodes shared, training seeds resampled per row)."""
    xa, xb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    low, high = np.percentile(bootstrap_differences(xa, xb, resamples, np.random.default_rng(seed)), [2.5, 97.5])
    return {"difference": float(xa.mean() - xb.mean()), "ci95": [float(low), float(high)]}


def rate_cells(rates: dict[str, list[float]], columns: list[str]) -> list[str]:
    """Table cells of per-seed success rates ({column: (S,)}): the mean, +- the sd over seeds when there are several."""
    cells = []
    for column in columns:
        values = np.array(rates[column])
        cells.append(f"{values.mean():.0%}" + (f" ± {values.std(ddof=1):.0%}" if len(values) > 1 else ""))
    return cells


def markdown(rows: dict[str, dict], tasks: list[str], config: SuccessConfig, command: str, seconds: float) -> str:
    """Success per task and overall: mean +- std over training seeds; then the paired differences."""
    columns = [*TASKS, "all"]
    lines = ["| row | seeds x gens | " + " | ".join(columns) + " |", "|" + "---|" * (len(columns) + 2)]
    for name, row in rows.items():
        cells = rate_cells(success_rates(row["success"], tasks), columns)
        runs = f"{row['success'].shape[0]} x {row['success'].shape[1]}"
        lines.append(f"| {name} | {runs} | " + " | ".join(cells) + " |")
    for a, b in PAIRED:
        if a in rows and b in rows:
            d = paired_success(rows[a]["success"], rows[b]["success"])
            lines.append(f"| {a} - {b} (paired, 95 % interval) | | | | | | {100 * d['difference']:+.1f} points "
                         f"[{100 * d['ci95'][0]:+.1f}, {100 * d['ci95'][1]:+.1f}] |")
    split = "test" if config.split == "test" else "validation"
    lines += ["", f"{config.episodes_per_task} held-out {split} episodes per task, k = {config.k} rollouts each "
              f"({config.steps} Heun steps{guidance_words(config.guidance)}); AIDS with the camera estimated from the "
              f"video; command: `{command}` "
              f"({seconds / 60:.1f} min, with the run that made any kept rows)."]
    if "tesseract" + OWN_DEPTH_SUFFIX in rows:
        lines += ["", "`tesseract` is given each episode's true first-frame depth, which no other row sees. In its row AIDS "
                  "reads the estimator's depth of its frames, as for every model; in the row "
                  f"\"tesseract{OWN_DEPTH_SUFFIX}\" it reads the depth the model generated (frame 0: the given true depth)."]
    return "\n".join(lines) + "\n"


def weights_hashes(stems: list[Path]) -> list[str]:
    """The recorded sha256 of each checkpoint's weights (what a kept row must have been made with)."""
    return [read_header(stem)["weights_sha256"] for stem in stems]


def kept_rows(path: Path, config: SuccessConfig, episodes: list[Episode], hashes: dict[str, list[str]]) -> dict:
    """The rows of an earlier table2.json that still hold: same configuration and episodes, and for each
    row the same checkpoints (``hashes``: row name -> weights hashes now; a row without them is redone)."""
    if not path.is_file():
        return {}
    earlier = json.loads(path.read_text())
    if earlier.get("config") != vars(config) or earlier.get("episodes") != [{"task": e.task, "seed": int(e.seed)}
                                                                            for e in episodes]:
        return {}
    return {name: {"success": np.array(row["success"], dtype=bool), "seeds": row["seeds"],
                   "checkpoints": row["checkpoints"],
                   **({"median_ee_error_m": row["median_ee_error_m"]} if "median_ee_error_m" in row else {})}
            for name, row in earlier["rows"].items() if name in hashes and row.get("checkpoints") == hashes[name]}


def run_table2(out: str | Path, config: SuccessConfig = SuccessConfig(), variants: tuple[str, ...] = TABLE2_VARIANTS,
               checkpoints: str | Path | None = None, progress: bool = True, command: str = "",
               max_seeds: int | None = None, keep: bool = False) -> dict:
    """Write table2.md / table2.json under ``out`` (table2_val.* for validation episodes: :func:`table2_name`);
    returns the result (with "markdown").

    ``keep``: reuse the rows of the JSON already there that :func:`kept_rows` accepts; the time reported
    is then this run's plus that of the run which made the kept rows."""
    start = time.perf_counter()
    out, table = Path(out), table2_name(config)
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    stems = {v: shipped_stems(v, checkpoints)[:max_seeds] for v in variants}
    missing = [v for v, s in stems.items() if not s]
    if missing:
        raise FileNotFoundError(f"no shipped checkpoints for {missing} in {checkpoints}")
    require_guidable([s for paths in stems.values() for s in paths], config.guidance)
    episodes = table2_episodes(config)
    tasks = [e.task for e in episodes]
    estimator = weights_hashes([checkpoints / "depth_estimator"])
    hashes = {"true video, true depth": [], "true video, estimated depth": estimator}
    for variant, paths in stems.items():
        hashes[variant] = hashes[variant + OWN_DEPTH_SUFFIX] = weights_hashes(paths) + estimator
    kept = kept_rows(out / f"{table}.json", config, episodes, hashes) if keep else {}
    earlier = json.loads((out / f"{table}.json").read_text()) if kept else None
    earlier_seconds = earlier["seconds"] if kept else 0.0
    depth_fn = depth_function(checkpoints / "depth_estimator")
    vae = load_vae(checkpoints / "vae")
    rows = {}
    for name, aids_config, fn in (("true video, true depth", AIDSConfig(), None),
                                  ("true video, estimated depth", CLOSED_LOOP_AIDS, depth_fn)):
        rows[name] = kept.get(name) or true_video_row(episodes, aids_config, fn, progress)
    for variant in variants:
        if variant in kept:
            rows.update({n: r for n, r in kept.items() if n in (variant, variant + OWN_DEPTH_SUFFIX)})
        else:
            rows.update(model_success_rows(variant, stems[variant], vae, depth_fn, episodes, config, progress))
    seconds = time.perf_counter() - start + earlier_seconds
    result = {"table": 2, "config": vars(config), "command": command, "seconds": round(seconds, 1),
              "kept_rows": sorted(kept),
              "episodes": [{"task": e.task, "seed": int(e.seed)} for e in episodes],
              "rows": {name: {"seeds": row["seeds"], "per_seed": success_rates(row["success"], tasks),
                              "success": row["success"].tolist(), "checkpoints": hashes[name],
                              **({"median_ee_error_m": row["median_ee_error_m"]} if "median_ee_error_m" in row else {})}
                       for name, row in rows.items()},
              "paired": {f"{a} - {b}": paired_success(rows[a]["success"], rows[b]["success"])
                         for a, b in PAIRED if a in rows and b in rows}}
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{table}.json").write_text(json.dumps(stamp(result, earlier), indent=1))
    text = markdown(rows, tasks, config, command, seconds)
    (out / f"{table}.md").write_text(text)
    result["markdown"] = text
    return result
