"""The loss lab's cached sweep: every setting the notebook's widget can show without training.

``python -m gem4d_lite.studies.loss_lab_sweep [PATH] [--all]`` trains each setting of `sweep_configs` once
(about 20-40 s each on one core) on the same clips and writes PATH (default
notebooks/data/loss_lab_sweep.json; settings already there are kept unless ``--all``):
per setting the numbers of `loss_lab.run_setting`, its gradient rows and the predicted tracks of
`SHOWN_CLIPS` test clips (every `TRACK_STRIDE`-th track, 0.01 px). `lookup` finds a setting in it.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from gem4d_lite.eval.loss_lab import LabConfig, LabData, make_lab_data, run_setting

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "notebooks" / "data" / "loss_lab_sweep.json"
NUM_TRAIN, NUM_TEST, TRAIN_SEED, TEST_SEED = 96, 32, 0, 1
SHOWN_CLIPS, TRACK_STRIDE = 2, 8
KEYS = ("alpha", "mask_ratio", "mid_block", "geometry_reads", "seed")


def sweep_configs() -> list[LabConfig]:
    """alpha x mask ratio x m_t block for the paper's head (reads m_t only), the controls, and a second seed."""
    base = LabConfig()
    grid = [replace(base, alpha=a, mask_ratio=m, mid_block=b)
            for a in (0.0, 1.0, 4.0) for m in (0.0, 0.5, 1.0) for b in (1, 2, 4)]
    controls = [replace(base, geometry_reads=r, mask_ratio=m) for m in (0.5, 1.0)
                for r in ("m_t + noisy frames", "m_t + pixels")]
    seeds = [replace(base, alpha=a, seed=1) for a in (0.0, 1.0)]
    return grid + controls + seeds


def lab_data() -> tuple[LabData, LabData]:
    """The sweep's training and test clips (the notebook builds the same ones)."""
    return make_lab_data(NUM_TRAIN, TRAIN_SEED), make_lab_data(NUM_TEST, TEST_SEED)


def key(config: LabConfig | dict) -> str:
    values = asdict(config) if isinstance(config, LabConfig) else config
    return "|".join(f"{k}={values[k]}" for k in KEYS)


def compact(result: dict) -> dict:
    """The JSON-able part of a run_setting result, with a few test clips' predicted tracks."""
    out = {k: v for k, v in result.items() if k != "predicted_tracks"}
    tracks = np.asarray(result["predicted_tracks"])[:SHOWN_CLIPS, :, ::TRACK_STRIDE]
    out["shown_tracks"] = np.round(tracks, 2).tolist()
    return out


def lookup(cache: dict, config: LabConfig) -> dict | None:
    """The cached result of ``config`` (matched on KEYS; steps, sizes and lr must be the sweep's), or None."""
    return cache["settings"].get(key(config))


def load(path: Path = DEFAULT_PATH) -> dict:
    return json.loads(Path(path).read_text())


def main(path: Path = DEFAULT_PATH, only_missing: bool = True) -> None:
    """Train the settings of `sweep_configs` (with ``only_missing``, those not yet in ``path``) and write ``path``."""
    torch.set_num_threads(1)
    train, test = lab_data()
    settings = load(path)["settings"] if only_missing and Path(path).exists() else {}
    for config in sweep_configs():
        if key(config) in settings:
            continue
        result = compact(run_setting(config, train, test))
        settings[key(config)] = result
        print(f"{key(config)}: tracking {result['tracking_error_px']:.2f} px, R2 along {result['probe_r2_along']:.2f}, "
              f"geometry grad {result['geometry_gradient_late']:.3f} ({result['seconds']:.0f} s)", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"num_train": NUM_TRAIN, "num_test": NUM_TEST, "train_seed": TRAIN_SEED, "test_seed": TEST_SEED,
            "track_stride": TRACK_STRIDE, "shown_clips": SHOWN_CLIPS, "command": "python -m gem4d_lite.studies.loss_lab_sweep"}
    path.write_text(json.dumps({"meta": meta, "settings": settings}, separators=(",", ":")) + "\n")
    print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    paths = [a for a in sys.argv[1:] if a != "--all"]
    main(Path(paths[0]) if paths else DEFAULT_PATH, only_missing="--all" not in sys.argv[1:])
