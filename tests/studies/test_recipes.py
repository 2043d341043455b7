"""`gem4d-lite train all --quick`: the one command that rebuilds every checkpoint, end to end (smoke
sizes: 8 training clips, 3 steps per model), and what it writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from gem4d_lite import cli
from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.provenance import record_key
from gem4d_lite.checkpoints.loaders import (load_depth_estimator, load_teacher, load_vae, load_video_encoder,
                                            load_world_model)
from gem4d_lite.eval.protocol import ProtocolConfig
from gem4d_lite.eval.tables import run_table
from gem4d_lite.studies.recipes import EQUAL_COMPUTE_NAME, WORLD_MODEL_PLAN

torch.set_num_threads(1)
pytestmark = pytest.mark.xdist_group("rebuilt")  # one worker builds the module's quick rebuild, not each


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    root = tmp_path_factory.mktemp("rebuild")
    code = cli.main(["train", "all", "--quick", "--cache", str(root / "cache"), "--out", str(root / "ckpt"),
                     "--no-progress"])
    assert code == 0
    return root / "ckpt"


@pytest.mark.slow
def test_train_all_quick_writes_every_checkpoint_with_its_time(rebuilt, capsys):
    names = ["vae", "teacher_dynamic", "teacher_static", "depth_estimator", "video_encoder",
             EQUAL_COMPUTE_NAME] + [f"world_{v}_s{s}" for v, s in WORLD_MODEL_PLAN]
    times = json.loads((rebuilt / "training_times.json").read_text())
    assert sorted(times) == sorted(names) and all(t > 0 for t in times.values())
    for name in names:
        assert (rebuilt / f"{name}.safetensors").stat().st_size > 0, name
    assert WORLD_MODEL_PLAN.count(("none", 2)) == 1 and WORLD_MODEL_PLAN.count(("dynamic", 2)) == 1


@pytest.mark.slow
def test_rebuilt_checkpoints_load_and_carry_their_validation_numbers(rebuilt):
    vae = load_vae(rebuilt / "vae")
    assert read_header(rebuilt / "vae")["meta"]["val_psnr_db"] > 0
    for flavor in ("dynamic", "static"):
        teacher = load_teacher(rebuilt / f"teacher_{flavor}")
        assert not any(p.requires_grad for p in teacher.parameters())  # frozen
        meta = read_header(rebuilt / f"teacher_{flavor}")["meta"]
        assert {"depth_abs_rel", "rotation_error_deg", "translation_error_cm", "motion_iou"} <= set(meta["val"])
        assert meta["stored_dtype"] == "float16"
    load_depth_estimator(rebuilt / "depth_estimator")
    assert not any(p.requires_grad for p in load_video_encoder(rebuilt / "video_encoder").parameters())
    assert 0.0 <= read_header(rebuilt / "video_encoder")["meta"]["val"]["accuracy"] <= 1.0
    eqc, none = read_header(rebuilt / EQUAL_COMPUTE_NAME)["meta"], read_header(rebuilt / "world_none_s0")["meta"]
    assert eqc["steps"] >= none["steps"]  # none, given the wall-clock time of dynamic
    assert "abs_rel" in read_header(rebuilt / "depth_estimator")["meta"]["val"]
    video, config, meta = load_world_model(rebuilt / "world_dynamic_s0")
    assert config.variant == "dynamic" and meta["steps"] == 3
    assert {"psnr", "copy_first_psnr", "tracking", "zero_motion_tracking"} <= set(meta["val"])
    first = torch.zeros(1, 4, 16, 16)
    assert video(torch.zeros(1, 8, 4, 16, 16), torch.ones(1), first, torch.zeros(1, 12, dtype=torch.long)).shape == (
        1, 8, 4, 16, 16)
    assert vae.latent_channels == config.latent_channels


@pytest.mark.slow
def test_eval_writes_table1_with_every_seed_and_the_paired_comparisons(rebuilt, tmp_path, capsys):
    code = cli.main(["eval", "--table", "1", "--checkpoints", str(rebuilt), "--cache", str(rebuilt.parent / "cache"),
                     "--out", str(tmp_path), "--episodes", "2", "--k", "2", "--steps", "2", "--reference-clips", "3",
                     "--probe-clips", "4", "--no-progress"])
    assert code == 0
    result = json.loads((tmp_path / "table1.json").read_text())
    rows = {r["name"]: r for r in result["rows"]}
    assert list(rows) == ["ground-truth video", "copy I_0", "zero motion", "none", "repa", "dynamic", "gf", "tesseract",
                          "tesseract (its own depth)", "none (equal compute)"]
    assert rows["none"]["seeds"] == [0, 1, 2] and len(rows["none"]["per_run"]["psnr"]) == 3  # per-seed values
    for name in ("world_none_s2", "world_dynamic_s0", "world_none_eqc_s0"):  # what it was graded on, recorded
        stem = rebuilt / name
        assert result["graded_on"][record_key(stem)] == read_header(stem)["weights_sha256"]
    assert all(len(per_seed) == 2 for per_seed in rows["dynamic"]["per_run"]["tracking"])  # k generations
    assert len(rows["dynamic"]["per_clip"]["tracking"][0][0]) == 2  # per test episode
    baselines = ("gf", "tesseract", "tesseract (its own depth)")
    assert set(result["comparisons"]) == {"repa - none", "dynamic - none", "none (equal compute) - none",
                                          "dynamic - none (equal compute)", *(f"{b} - none" for b in baselines),
                                          *(f"{b} - dynamic" for b in baselines)}
    own = rows["tesseract (its own depth)"]["per_clip"]
    assert own["psnr"] == rows["tesseract"]["per_clip"]["psnr"]  # the same rollouts, its own depth graded
    assert own["depth_abs_rel"] != rows["tesseract"]["per_clip"]["depth_abs_rel"]
    assert min(result["test_seeds"]) >= 2_000_000 and not set(result["test_seeds"]) & set(result["reference_seeds"])
    text = (tmp_path / "table1.md").read_text()
    assert "FVD-lite" in text and "| dynamic |" in text and "gem4d-lite eval --table 1" in text
    assert "Paired differences" in capsys.readouterr().out
    assert set(result["probes"]) == {"none", "repa", "dynamic", "gf", "tesseract", "none (equal compute)"}
    assert len(result["probes"]["none"]) == 3 and "inverse_depth" in result["probes"]["none"][0]
    with pytest.raises(FileNotFoundError, match="no shipped checkpoints"):
        run_table(3, rebuilt.parent / "cache", tmp_path, ProtocolConfig(episodes=2, k=1, reference_clips=2),
                  variants=("nonexistent",), checkpoints=rebuilt, progress=False, probe_clip_count=0)


def test_equal_compute_steps_give_none_the_wall_clock_time_of_dynamic(tmp_path):
    from gem4d_lite.checkpoints.io import save_checkpoint
    from gem4d_lite.studies.recipes import equal_compute_steps

    def ship(name: str, seconds: float) -> None:
        save_checkpoint(tmp_path / name, {"w": torch.zeros(1)}, "world_model", {}, {"seconds": seconds})

    with pytest.raises(FileNotFoundError, match="no world_none_sN"):
        equal_compute_steps(tmp_path, 3000)
    ship("world_none_s0", 600.0)
    ship("world_dynamic_s0", 750.0)
    assert equal_compute_steps(tmp_path, 3000) == 3750  # dynamic took 1.25x as long per step
    ship("world_none_s1", 600.0)
    ship("world_dynamic_s1", 660.0)
    ship("world_none_s2", 500.0)
    ship("world_dynamic_s2", 1000.0)  # a busy host doubled this one
    assert equal_compute_steps(tmp_path, 3000) == 3750  # the median ratio of 1.1, 1.25, 2.0
    ship("world_dynamic_s0", 500.0)
    ship("world_dynamic_s1", 500.0)
    assert equal_compute_steps(tmp_path, 3000) == 3000  # never fewer steps than the recipe


@pytest.mark.slow
def test_investigation_trains_a_study_and_grades_it_beside_the_shipped_seeds(rebuilt, tmp_path):
    from gem4d_lite.studies.investigation import investigate, study_name

    title, twin = "dynamic, 1/4 of the data", "none, 1/4 of the data"
    config = ProtocolConfig(episodes=2, k=1, steps=2, reference_clips=2, bootstrap=20)
    cache = rebuilt.parent / "cache"
    result = investigate(cache, tmp_path, [title, twin], config, checkpoints=rebuilt, quick=True, progress=False)
    assert (cache / "studies" / f"{study_name(title)}.safetensors").exists()
    names = [r["name"] for r in result["rows"]]
    assert names[3:] == ["none (shipped seeds)", "dynamic (shipped seeds)", title, twin]
    assert len(result["rows"][4]["seeds"]) == 3  # every shipped seed of dynamic is a baseline
    assert f"{title} - dynamic (shipped seeds)" in result["comparisons"]
    assert f"{twin} - none (shipped seeds)" in result["comparisons"]
    assert f"{title} - {twin}" in result["comparisons"]  # the same change made to both variants
    assert (tmp_path / "investigation.md").read_text() == result["markdown"]
    header = read_header(cache / "studies" / study_name(title))
    assert header["config"]["variant"] == "dynamic"


def test_a_world_model_on_more_episodes_than_the_recipe_builds_them_first(monkeypatch, tmp_path):
    from gem4d_lite.studies import recipes

    built = []

    def build(split, count, cache, **_):
        built.append((split, count))
        raise KeyboardInterrupt  # stop before the data is read: the call is what is checked

    monkeypatch.setattr(recipes, "build_dataset", build)
    more = recipes.QUICK_EPISODES["train"] + 2
    with pytest.raises(KeyboardInterrupt):
        recipes.train_world_model(tmp_path, tmp_path, "none", quick=True, progress=False, train_episodes=more)
    assert built == [("train", more)]
    with pytest.raises(ValueError, match="train_episodes"):
        recipes.train_world_model(tmp_path, tmp_path, "none", quick=True, progress=False, train_episodes=0)
    assert len(built) == 1  # refused before any work


@pytest.mark.slow
def test_teacher_layer_study_reads_g0_from_an_earlier_teacher_block(rebuilt):
    from gem4d_lite.data.clips import load_clips
    from gem4d_lite.data.images import to_model_images
    from gem4d_lite.studies.investigation import study_name, train_studies
    from gem4d_lite.studies.recipes import geometry_targets_for

    cache = rebuilt.parent / "cache"
    clips = load_clips(cache, "train", count=2, progress=False)
    last = geometry_targets_for("dynamic", clips, rebuilt)
    second = geometry_targets_for("dynamic", clips, rebuilt, teacher_layer=2)
    teacher = load_teacher(rebuilt / "teacher_dynamic").eval()
    with torch.no_grad():
        _, block_2 = teacher._tokens(to_model_images(clips.rgb), stop_at=2)
    assert torch.allclose(second, block_2[:, 1:].flatten(1, 2))  # frames 1.. of block 2's output
    assert second.shape == last.shape and not torch.allclose(second, last)
    with pytest.raises(ValueError, match="teacher variants"):
        geometry_targets_for("none", clips, rebuilt, teacher_layer=2)
    with pytest.raises(ValueError, match=rf"\[1, {len(teacher.blocks)}\]"):
        geometry_targets_for("dynamic", clips, rebuilt, teacher_layer=len(teacher.blocks) + 1)

    title = "dynamic, teacher layer 2"
    train_studies(cache, rebuilt, [title], quick=True, progress=False)
    assert read_header(cache / "studies" / study_name(title))["meta"]["teacher_layer"] == 2


@pytest.mark.slow
def test_a_cached_study_from_another_recipe_is_refused_by_name(rebuilt):
    from gem4d_lite.checkpoints.io import read_tensors, save_checkpoint
    from gem4d_lite.studies.investigation import study_name, train_studies

    cache = rebuilt.parent / "cache"
    title = "none, width 224"
    train_studies(cache, rebuilt, [title], quick=True, progress=False)
    stem = cache / "studies" / study_name(title)
    train_studies(cache, rebuilt, [title], quick=True, progress=False)  # the same recipe: reused as it is
    header = read_header(stem)
    stale = {**header["config"], "hidden": 112}  # as if trained before the shipped width changed
    save_checkpoint(stem, read_tensors(stem), "world_model", stale, header["meta"])
    with pytest.raises(ValueError, match=r"study_none_width_224\.json: field 'hidden' is 112.*224"):
        train_studies(cache, rebuilt, [title], quick=True, progress=False)


@pytest.mark.slow
def test_a_named_rebuild_trains_its_recipe_into_its_own_folder(rebuilt, tmp_path, monkeypatch):
    from gem4d_lite.studies.rebuilds import REBUILDS, Rebuild, train_rebuild

    monkeypatch.setitem(REBUILDS, "plain-mean", Rebuild(steps=5, settings={"object_weight": 0.0, "ema_decay": 0.9}))
    cache = tmp_path / "cache"
    cache.mkdir()
    for split in ("train", "val", "train_static", "val_static"):  # the rebuild's episodes; its runs stay apart
        (cache / split).symlink_to(rebuilt.parent / "cache" / split)
    folder = tmp_path / "rebuild" / "plain-mean"
    times = train_rebuild(cache, "plain-mean", only=["world_none_s0", "world_dynamic_s0"], folder=folder,
                          checkpoints=rebuilt, quick=True, progress=False)
    assert set(times) == {"world_none_s0", "world_dynamic_s0"}
    assert set(json.loads((folder / "training_times.json").read_text())) == set(times)
    for name in times:
        header = read_header(folder / name)
        assert header["config"]["object_weight"] == 0.0 and header["meta"]["loop"]["ema_decay"] == 0.9
    assert (folder / "teacher_dynamic.safetensors").resolve() == (rebuilt / "teacher_dynamic.safetensors").resolve()
    assert read_header(rebuilt / "world_none_s0")["config"]["object_weight"] == 20.0  # the shipped recipe
    with pytest.raises(ValueError, match="not a world model of the plan"):
        train_rebuild(cache, "plain-mean", only=["vae"], folder=folder, checkpoints=rebuilt, quick=True)


    def stop_at_dynamic(cache, out, variant, seed, **kwargs):  # a run killed while it trains its second model
        if variant == "dynamic":
            raise KeyboardInterrupt
        return Path(out) / f"world_{variant}_s{seed}"

    monkeypatch.setattr("gem4d_lite.studies.recipes.train_world_model", stop_at_dynamic)
    with pytest.raises(KeyboardInterrupt):
        train_rebuild(cache, "plain-mean", only=["world_none_s1", "world_dynamic_s1"], folder=folder,
                      checkpoints=rebuilt, quick=True, progress=False)
    assert "world_none_s1" in json.loads((folder / "training_times.json").read_text())  # kept at once


@pytest.mark.slow
def test_levers_train_a_lever_and_grade_it_paired_with_the_reference(rebuilt, tmp_path, capsys):
    from gem4d_lite.studies.levers import REFERENCE_ROW, SAMPLER_TITLE, TEMPERATURE_OF, TEMPERATURE_TITLE, lever_name

    cache = rebuilt.parent / "cache"
    code = cli.main(["levers", "--quick", "--only", f"block weight 5;{SAMPLER_TITLE};{TEMPERATURE_TITLE}",
                     "--checkpoints", str(rebuilt), "--cache", str(cache), "--out", str(tmp_path), "--episodes", "2",
                     "--no-progress"])
    assert code == 0
    assert read_header(cache / "levers" / lever_name("block weight 5"))["config"]["object_weight"] == 5.0
    assert (cache / "levers" / f"{lever_name(TEMPERATURE_OF)}.safetensors").exists()  # trained to be sampled
    result = json.loads((tmp_path / "levers.json").read_text())
    assert {REFERENCE_ROW, "block weight 5, w 1", "block weight 5, w 2", f"{SAMPLER_TITLE}, 10 steps, w 1",
            f"{SAMPLER_TITLE}, 40 steps, w 1", f"{TEMPERATURE_TITLE}, 0.5, w 2",
            f"{TEMPERATURE_TITLE}, 0, w 2"} <= set(result["summaries"])
    assert f"{TEMPERATURE_OF}, w 2" not in result["summaries"]  # its model is sampled, its own rows not regraded
    assert all(len(progress) == 2 for progress in result["per_clip_progress"].values())  # per validation clip
    assert set(result["paired_with_reference"]) == set(result["summaries"]) - {
        REFERENCE_ROW, "VAE reconstruction (latent ceiling)", "zero motion (floor)"}
    assert set(result["paired_final_error_with_reference"]) == set(result["paired_with_reference"])
    assert all(len(errors) == 2 for errors in result["per_clip_final_error_px"].values())
    assert "| block weight 5, w 2 | " in (tmp_path / "levers.md").read_text()
    validation = (tmp_path / "levers.json").read_text()
    code = cli.main(["levers", "--quick", "--only", "block weight 5", "--split", "train", "--checkpoints", str(rebuilt),
                     "--cache", str(cache), "--out", str(tmp_path), "--episodes", "2", "--no-progress"])
    assert code == 0 and (tmp_path / "levers.json").read_text() == validation  # its own files
    on_training = json.loads((tmp_path / "levers_train.json").read_text())
    assert on_training["split"] == "train" and on_training["graded_seeds"] == [0, 1]  # the first training seeds
    assert "2 TRAINING episodes" in (tmp_path / "levers_train.md").read_text()
