"""Episode datasets on disk: a deterministic cache of N episodes per split.

Seeds of the splits never overlap (train < 1e6 <= val < 2e6 <= test), and tasks take turns
(episode i of a split has task TASKS[i % 4] and seed start + i), so a split is a fixed list
and two builds of it give the same arrays bit for bit. Each episode is one .npz file; an
`index.json` records the world config and the file list, and a rebuild reuses files that
already match.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import torch
from tqdm.auto import tqdm

from gem4d_lite.world.episode import Episode, WorldConfig, load_episode, make_episode, save_episode
from gem4d_lite.world.tasks import TASKS

SEED_START = {"train": 0, "val": 1_000_000, "test": 2_000_000}
SPLIT_SIZE = 1_000_000


def episode_ids(split: str, count: int, tasks: tuple[str, ...] = TASKS) -> list[tuple[str, int]]:
    """(task, seed) of the first `count` episodes of a split."""
    if split not in SEED_START:
        raise ValueError(f"unknown split {split!r}; use one of {list(SEED_START)}")
    if not 0 <= count <= SPLIT_SIZE:
        raise ValueError(f"count must lie in [0, {SPLIT_SIZE}], got {count}")
    for t in tasks:
        if t not in TASKS:
            raise ValueError(f"unknown task {t!r}; known tasks: {', '.join(TASKS)}")
    return [(tasks[i % len(tasks)], SEED_START[split] + i) for i in range(count)]


def _build_one(args) -> str:
    task, seed, config_dict, path, freeze_scene = args
    torch.set_num_threads(1)
    save_episode(make_episode(task, seed, WorldConfig.from_dict(config_dict), freeze_scene=freeze_scene), path)
    return path


@dataclass
class EpisodeDataset:
    """A built split: `len(ds)`, `ds[i] -> Episode` (read from disk on access)."""

    root: Path
    files: list[Path]
    config: WorldConfig

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> Episode:
        return load_episode(self.files[i])


def build_dataset(split: str, count: int, cache_dir: str | Path, config: WorldConfig | None = None,
                  workers: int = 1, progress: bool = True, tasks: tuple[str, ...] = TASKS,
                  static: bool = False) -> EpisodeDataset:
    """Generate (or reuse) the first `count` episodes of `split` under cache_dir/split.

    ``static=True`` builds the static twins instead (``make_episode(..., freeze_scene=True)``:
    only the camera moves) under cache_dir/<split>_static.
    """
    config = config or WorldConfig()
    root = Path(cache_dir) / (f"{split}_static" if static else split)
    root.mkdir(parents=True, exist_ok=True)
    index_path = root / "index.json"
    indexed: list[str] = []
    if index_path.exists():
        index = json.loads(index_path.read_text())
        if index.get("config") != json.loads(json.dumps(config.to_dict())):
            raise ValueError(f"{index_path}: the cache was built with another world config; use a new cache_dir")
        indexed = index.get("files", [])
    ids = episode_ids(split, count, tasks)
    files = [root / f"{i:06d}_{task}_{seed}.npz" for i, (task, seed) in enumerate(ids)]
    todo = [(task, seed, config.to_dict(), str(path), static) for (task, seed), path in zip(ids, files) if not path.exists()]
    bar = tqdm(total=len(todo), desc=f"building {split}", disable=not progress or not todo)
    if workers > 1 and len(todo) > 1:
        pool = get_context("fork").Pool(workers)
        try:
            for _ in pool.imap_unordered(_build_one, todo, chunksize=4):
                bar.update()
            # workers leave on their own once the queue is drained: Pool.__exit__'s terminate() can SIGTERM a
            # worker that holds the queue's lock, and the other one then waits for that lock forever
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    else:
        for job in todo:
            _build_one(job)
            bar.update()
    bar.close()
    names = [f.name for f in files]
    if len(indexed) > len(names) and indexed[: len(names)] == names:
        names = indexed  # a smaller request never shrinks the index of a larger cache
    index = {"config": config.to_dict(), "split": split, "static": static, "files": names}
    tmp = index_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(index, indent=1))
    os.replace(tmp, index_path)
    return EpisodeDataset(root, files, config)


def open_dataset(cache_dir: str | Path, split: str, static: bool = False) -> EpisodeDataset:
    """Open a split built earlier by `build_dataset` (``static``: its static twins)."""
    index_path = Path(cache_dir) / (f"{split}_static" if static else split) / "index.json"
    if not index_path.exists():
        raise FileNotFoundError(f"no dataset index at {index_path}; build it with `gem4d-lite dataset`")
    index = json.loads(index_path.read_text())
    return EpisodeDataset(index_path.parent, [index_path.parent / f for f in index["files"]],
                          WorldConfig.from_dict(index["config"]))
