"""studies/ship_rebuild.py (`gem4d-lite ship-rebuild`): a rebuild folder ships only whole and under one recipe."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest
import torch

from gem4d_lite.checkpoints.io import save_checkpoint
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.models.world_model_config import WorldModelConfig

from gem4d_lite.studies.ship_rebuild import NAMES, check_rebuild, ship


def _write(folder: Path, name: str, meta: dict | None = None, **settings) -> None:
    variant = name.split("_")[1]
    config = WorldModelConfig(variant=variant, hidden=16, depth=1, heads=2, patch=4, latent_size=4, num_frames=1,
                              vocabulary=world_vocabulary(), **settings)
    save_checkpoint(folder / name, {"w": torch.zeros(2)}, "world_model", asdict(config), {"steps": 3, **(meta or {})})


def _rebuild(folder: Path, **settings) -> Path:
    folder.mkdir()
    for name in NAMES:
        _write(folder, name, **settings)
    (folder / "training_times.json").write_text(json.dumps({name: 60.0 + i for i, name in enumerate(NAMES)}))
    return folder


def test_a_complete_rebuild_of_one_recipe_ships_with_its_times(tmp_path, monkeypatch):
    folder = _rebuild(tmp_path / "rebuild", object_weight=20.0)
    assert check_rebuild(folder) == {name: 60.0 + i for i, name in enumerate(NAMES)}
    target = tmp_path / "tiny_data" / "checkpoints"
    target.mkdir(parents=True)
    (target / "training_times.json").write_text(json.dumps({"vae": 420.0, NAMES[0]: 1.0}))
    monkeypatch.setattr("gem4d_lite.studies.ship_rebuild.write_manifest", lambda: None)
    said = ship(folder, target)
    assert said.startswith(f"shipped {len(NAMES)} world models")
    assert "test_shipped_samples.py" in said and "SHIPPED_GUIDANCE" in said  # what is left to do by hand
    for name in NAMES:
        assert (target / f"{name}.safetensors").read_bytes() == (folder / f"{name}.safetensors").read_bytes()
    times = json.loads((target / "training_times.json").read_text())
    assert times["vae"] == 420.0 and times[NAMES[0]] == 60.0  # the rebuild's time replaces the old one


def test_the_results_graded_before_the_ship_move_with_it(tmp_path, monkeypatch):
    folder = _rebuild(tmp_path / "rebuild", object_weight=20.0)
    (folder / "results").mkdir()
    (folder / "results" / "table2.json").write_text('{"new": 1}')
    target, results = tmp_path / "checkpoints", tmp_path / "results"
    target.mkdir()
    results.mkdir()
    (target / "training_times.json").write_text("{}")
    (results / "table2.json").write_text('{"old": 1}')
    (results / "table1.json").write_text('{"old": 1}')
    monkeypatch.setattr("gem4d_lite.studies.ship_rebuild.write_manifest", lambda: None)
    assert f"moved 1 results files graded on them into {results}\n" in ship(folder, target, results)
    assert json.loads((results / "table2.json").read_text()) == {"new": 1}  # replaced
    assert json.loads((results / "table1.json").read_text()) == {"old": 1}  # left for the regrade
    assert not (folder / "results" / "table2.json").exists()


def test_an_unfinished_or_mixed_rebuild_is_refused(tmp_path):
    folder = _rebuild(tmp_path / "rebuild", object_weight=20.0)
    (folder / f"{NAMES[3]}.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match=NAMES[3]):
        check_rebuild(folder)
    _write(folder, NAMES[3], object_weight=0.0)  # the plain recipe beside nine weighted ones
    with pytest.raises(ValueError, match=f"{NAMES[3]} was trained with another recipe"):
        check_rebuild(folder)
    _write(folder, NAMES[3], meta={"train_episodes": 6144}, object_weight=20.0)  # on 4x the others' episodes
    with pytest.raises(ValueError, match=f"{NAMES[3]} was trained with another recipe"):
        check_rebuild(folder)
    _write(folder, NAMES[3], meta={"loop": {"ema_decay": 0.99}}, object_weight=20.0)  # another EMA
    with pytest.raises(ValueError, match=f"{NAMES[3]} was trained with another recipe"):
        check_rebuild(folder)
    _write(folder, NAMES[3], object_weight=20.0)
    check_rebuild(folder)
