"""What ships in tiny_data/: the robot files, sample episodes and the MANIFEST (file, bytes, sha256).

    python -m gem4d_lite.tiny_data           # regenerate robot files + samples, rewrite the manifest
    python -m gem4d_lite.tiny_data --check   # verify every file against the manifest
    python -m gem4d_lite.tiny_data --manifest  # only rewrite the manifest (after `gem4d-lite train all`)

The checkpoints in tiny_data/checkpoints are rebuilt by `gem4d-lite train all`, not here.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from gem4d_lite.paths import tiny_data_dir
from gem4d_lite.world.arm import write_robot_assets
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode, save_episode
from gem4d_lite.world.tasks import TASKS

# one sample episode per task, from the test split (never used for training)
SAMPLE_EPISODES = [(task, SEED_START["test"] + i) for i, task in enumerate(TASKS)]
# 40 MB for the kit, up to 64 MB for the world models it needs: 13 int8 world models (the set and the
# paper's two baselines) are 40 MB of the 44 MB
SIZE_LIMIT_BYTES = 64 * 10**6


def sample_path(task: str, root: Path | None = None) -> Path:
    """tiny_data/episodes/<task>.npz"""
    return (root or tiny_data_dir()) / "episodes" / f"{task}.npz"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def manifest_entries(root: Path) -> list[dict]:
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.name != "MANIFEST.json")
    return [{"file": p.relative_to(root).as_posix(), "bytes": p.stat().st_size, "sha256": _sha256(p)} for p in files]


def write_manifest(root: Path | None = None) -> Path:
    root = root or tiny_data_dir()
    entries = manifest_entries(root)
    total = sum(e["bytes"] for e in entries)
    if total > SIZE_LIMIT_BYTES:
        raise RuntimeError(f"tiny_data holds {total / 1e6:.1f} MB, over the {SIZE_LIMIT_BYTES / 1e6:.0f} MB limit")
    path = root / "MANIFEST.json"
    path.write_text(json.dumps({"total_bytes": total, "files": entries}, indent=1) + "\n")
    return path


def check_manifest(root: Path | None = None) -> list[str]:
    """Problems found (empty when every file matches the manifest and nothing is unlisted)."""
    root = root or tiny_data_dir()
    listed = json.loads((root / "MANIFEST.json").read_text())["files"]
    actual = {e["file"]: e for e in manifest_entries(root)}
    problems = []
    for entry in listed:
        found = actual.pop(entry["file"], None)
        if found is None:
            problems.append(f"missing: {entry['file']}")
        elif found["sha256"] != entry["sha256"] or found["bytes"] != entry["bytes"]:
            problems.append(f"changed: {entry['file']}")
    problems += [f"not in the manifest: {name}" for name in actual]
    return problems


def regenerate(root: Path | None = None) -> None:
    root = root or tiny_data_dir()
    write_robot_assets(root / "robot")
    for task, seed in SAMPLE_EPISODES:
        save_episode(make_episode(task, seed), sample_path(task, root))
    write_manifest(root)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--manifest", action="store_true", help="only rewrite MANIFEST.json")
    args = parser.parse_args(argv)
    if args.manifest:
        print(f"wrote {write_manifest()}")
        return 0
    if args.check:
        problems = check_manifest()
        print("\n".join(problems) or "tiny_data matches MANIFEST.json")
        return 1 if problems else 0
    regenerate()
    print(f"wrote {tiny_data_dir() / 'MANIFEST.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
