"""Which lever makes the world models finish the instructed motion? One seed each, at equal compute.

Every lever run is the base recipe (``lever_list``: the 3000-step recipe the world models had when the levers were
measured) with one change, and with the instruction dropped (all padding ids) in ``INSTRUCTION_DROPOUT`` of its
training clips, so that classifier-free guidance (:class:`gem4d_lite.models.world_model.Guidance`) is a free
sampling-time sweep. Equal compute: a lever whose step costs c times the base step trains
``round(budget_steps / c)`` steps, with the step costs measured side by side in the same run (:func:`step_costs`),
and the learning-rate schedule set to that length from the start.

Each run is graded on VALIDATION episodes with the tracker-free follower of
:mod:`gem4d_lite.eval.part_motion`, the recipe's lever at every guidance setting of ``GUIDANCE``, the
others at ``GUIDANCE_OF_OTHER_LEVERS``: per task, the path
progress of the gripper and of the moved block by the last frame (median over clips, and as a
share of the VAE reconstruction's, the latent ceiling), the final-frame centroid errors (median px),
and the share of rollouts whose block is lost in the last frame (its colour changed or smeared
away) or whose gripper went the wrong way (progress < 0). The reference (the base recipe itself, seed 0, no
dropout, no guidance), the VAE reconstruction and zero motion stand beside them.

``gem4d-lite levers`` trains what is missing, the reference included (into ``cache/levers``; resumable), and writes
``results/levers.md`` + ``.json``.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.links import link_checkpoints
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import Clips, clips_from_episodes
from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.eval.competence import generate_clips
from gem4d_lite.eval.motion_grades import MotionGrades, grade_motion, paired_progress, summarize
from gem4d_lite.eval.protocol import noise_seed
from gem4d_lite.models.world_model import Guidance
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.lever_list import (BASE_EMA_DECAY, BASE_STEPS, CEILING_ROW, FLOOR_ROW, GUIDANCE,
                                           GUIDANCE_OF_OTHER_LEVERS, INSTRUCTION_DROPOUT, LEVERS, LOOP_FIELDS,
                                           REFERENCE_NAME, REFERENCE_ROW, REFERENCE_TITLE, SAMPLER_STEPS,
                                           SAMPLER_TITLE, SAMPLING_TITLES, TEMPERATURE_OF, TEMPERATURE_TITLE,
                                           TEMPERATURES, architecture, base_settings, lever_name)
from gem4d_lite.studies.lever_tables import levers_markdown
from gem4d_lite.studies.recipes import (QUICK_SAMPLER_STEPS, QUICK_STEPS, ensure_data, train_world_model,
                                       world_data_settings)
from gem4d_lite.train.trainer import LoopConfig, make_optimizer
from gem4d_lite.train.world_model_job import TEACHER_DIM, JointObjective, random_batch
from gem4d_lite.world.dataset import build_dataset, open_dataset

def cpu_step_seconds(objective, batch: dict, steps: int) -> float:
    """Median CPU seconds of one training step (forward, backward, AdamW) on ONE thread, after one warm-up step.

    Thread CPU time, not wall time: a core shared with other work slices the wall clock, not the
    work, so the costs of two models compare on a busy host too (wall-time ratios there swung 2x).
    """
    optimizer = make_optimizer(list(objective.parameters()), LoopConfig(lr=1e-4))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        times = []
        for _ in range(steps + 1):
            start = time.thread_time()
            loss, _ = objective(batch)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            times.append(time.thread_time() - start)
    finally:
        torch.set_num_threads(threads)
    return statistics.median(times[1:])


def interleaved_step_costs(configs: dict, rounds: int = 3, steps: int = 3) -> dict:
    """CPU seconds per training step (batch 16, one thread) of each WorldModelConfig in ``configs`` (key -> config),
    median over ``rounds`` interleaved rounds, so that a host's changing load hits every model alike."""
    objectives, batches = {}, {}
    for key, config in configs.items():
        torch.manual_seed(0)
        objectives[key] = JointObjective(config, geo_dim=TEACHER_DIM if config.uses_geometry_dit else 0)
        batches[key] = random_batch(config, 16, TEACHER_DIM, torch.Generator().manual_seed(0))
    times: dict = {key: [] for key in configs}
    for _ in range(rounds):
        for key in configs:
            times[key].append(cpu_step_seconds(objectives[key], batches[key], steps))
    return {key: statistics.median(t) for key, t in times.items()}


def step_costs(titles: list[str], rounds: int = 3, steps: int = 3) -> dict[str, float]:
    """CPU seconds per training step (batch 16, one thread) of each lever's model, median over ``rounds``
    interleaved rounds, with the base recipe as ``"reference"``: the costs that set equal compute."""
    changes = {"reference": {}, **{t: LEVERS[t] for t in titles}}
    distinct = {architecture(c): WorldModelConfig(vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                                                  **dict(architecture(c))) for c in changes.values()}
    costs = interleaved_step_costs(distinct, rounds, steps)
    return {t: costs[architecture(c)] for t, c in changes.items()}


RESULT_STEMS = {"val": "levers", "train": "levers_train"}  # what each split's grades are written as, under out


def train_levers(cache: str | Path, checkpoints: Path, titles: list[str], budget_steps: int,
                 costs: dict[str, float], quick: bool = False, progress: bool = True,
                 device: str = "cpu") -> dict[str, Path]:
    """Train (or resume, or reuse) each lever for ``budget_steps`` base steps' worth of compute (the costs are
    CPU seconds, so a run on another ``device`` takes the same steps); returns title -> checkpoint stem under
    ``cache/levers``."""
    out = _lever_folder(cache, checkpoints, quick, progress)
    stems = {}
    for title in titles:
        change = {k: v for k, v in LEVERS[title].items() if k not in LOOP_FIELDS}
        loop = {"ema_decay": LEVERS[title].get("ema_decay", BASE_EMA_DECAY)}
        compute = budget_steps * LEVERS[title].get("compute", 1.0)
        steps = QUICK_STEPS if quick else max(1, round(compute * costs["reference"] / costs[title]))
        name = lever_name(title)
        loop.update(world_data_settings(LEVERS[title].get("data", 1.0), quick))  # more (or fewer) episodes
        if not (out / f"{name}.safetensors").exists():
            train_world_model(cache, out, "none", seed=LEVERS[title].get("seed", 0), steps=steps, name=name,
                              quick=quick, progress=progress, val_clips=4 if quick else 32, device=device,
                              **loop, **{**base_settings(), **change, "instruction_dropout": INSTRUCTION_DROPOUT})
        stems[title] = out / name
    return stems


def train_reference(cache: str | Path, checkpoints: Path, budget_steps: int, quick: bool = False,
                    progress: bool = True, device: str = "cpu") -> Path:
    """The reference row's model: the base recipe itself, `none` seed 0 without dropout (the world model the base
    recipe shipped), trained into ``cache/levers`` when absent; returns its stem."""
    out = _lever_folder(cache, checkpoints, quick, progress)
    stem = out / REFERENCE_NAME
    if not stem.with_suffix(".safetensors").exists():
        train_world_model(cache, out, "none", seed=0, steps=QUICK_STEPS if quick else budget_steps,
                          name=REFERENCE_NAME, quick=quick, progress=progress, val_clips=4 if quick else 32,
                          device=device, ema_decay=BASE_EMA_DECAY, **base_settings())
    return stem


def _lever_folder(cache: str | Path, checkpoints: Path, quick: bool, progress: bool) -> Path:
    """``cache/levers``, with the training data built and the VAE linked in: where every lever run trains."""
    ensure_data(cache, quick=quick, progress=progress)
    out = Path(cache) / "levers"
    out.mkdir(parents=True, exist_ok=True)
    link_checkpoints(checkpoints, out, ("vae",))
    return out


def _reconstructed(vae, clips: Clips) -> np.ndarray:
    """The VAE's reconstruction of every frame: what the latent grid keeps of the motion."""
    frames = clips.rgb.reshape(-1, *clips.rgb.shape[2:])
    with torch.no_grad():
        out = np.concatenate([to_uint8_images(vae.decode(vae.encode(to_model_images(frames[i:i + 256]))))
                              for i in range(0, len(frames), 256)])
    return out.reshape(clips.rgb.shape)


def run_levers(cache: str | Path, out: str | Path, titles: list[str] | None = None, episodes: int = 64,
               budget_steps: int = BASE_STEPS, checkpoints: str | Path | None = None, quick: bool = False,
               progress: bool = True, command: str = "", device: str = "cpu", split: str = "val") -> dict:
    """Measure the step costs, train the missing levers and the reference (on ``device``), grade them on the CPU
    on the first ``episodes`` validation episodes; writes levers.md / .json under ``out``. ``split="train"``: the
    same grades on the first training episodes instead (``levers_train.*``): how much of a lever's motion is
    memorized rather than learned (every choice is still made on validation)."""
    start = time.perf_counter()
    if split not in RESULT_STEMS:
        raise ValueError(f"split must be one of {list(RESULT_STEMS)}, got {split!r}")
    titles = list(titles or [*LEVERS, *SAMPLING_TITLES])
    unknown = sorted(set(titles) - set(LEVERS) - set(SAMPLING_TITLES))
    if unknown:
        raise ValueError(f"unknown levers {unknown}; known: {[*LEVERS, *SAMPLING_TITLES]}")
    graded = [t for t in titles if t in LEVERS]
    sampled = [TEMPERATURE_OF] if TEMPERATURE_TITLE in titles and TEMPERATURE_OF not in graded else []
    trained = graded + sampled  # a sampling lever's model is trained when missing, not graded unless asked
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    reference = train_reference(cache, checkpoints, budget_steps, quick, progress, device)
    reference_sha = read_header(reference)["weights_sha256"]
    earlier = _earlier_result(Path(out) / f"{RESULT_STEMS[split]}.json", episodes, budget_steps, quick, reference_sha)
    costs_path = Path(cache) / "levers" / "step_costs.json"
    # the costs the earlier levers were sized by: measured once, on a quiet machine, before the first one trained
    known = json.loads(costs_path.read_text()) if costs_path.exists() else sized_by(Path(out), earlier)
    costs = known_architecture_costs(known, trained)
    if not set(trained) <= set(costs):
        costs = missing_step_costs(trained, costs, quick)
        costs_path.parent.mkdir(parents=True, exist_ok=True)
        costs_path.write_text(json.dumps(costs, indent=1))
    stems = train_levers(cache, checkpoints, trained, budget_steps, costs, quick, progress, device)
    build_dataset(split, episodes, cache, workers=2, progress=progress)
    dataset = open_dataset(cache, split)
    grading_episodes = [dataset[i] for i in range(episodes)]
    clips = clips_from_episodes(grading_episodes)
    vae = load_vae(checkpoints / "vae")
    ceiling = grade_motion(_reconstructed(vae, clips), grading_episodes)
    rows = {CEILING_ROW: ceiling, FLOOR_ROW: grade_motion(None, grading_episodes)}
    heun = 4 if quick else 20
    models = {REFERENCE_TITLE: (reference, {"w 1": (GUIDANCE["w 1"], heun, 1.0)})}
    for title in graded:
        sweep = GUIDANCE if title == "recipe + dropout" else {k: GUIDANCE[k] for k in GUIDANCE_OF_OTHER_LEVERS}
        models[title] = (stems[title], {name: (guidance, heun, 1.0) for name, guidance in sweep.items()})
    if SAMPLER_TITLE in titles:
        models[SAMPLER_TITLE] = (reference, {f"{n} steps, w 1": (GUIDANCE["w 1"], QUICK_SAMPLER_STEPS if quick else n,
                                                                 1.0) for n in SAMPLER_STEPS})
    if TEMPERATURE_TITLE in titles:
        models[TEMPERATURE_TITLE] = (stems[TEMPERATURE_OF], {f"{tau:g}, w 2": (GUIDANCE["w 2"], heun, tau)
                                                            for tau in TEMPERATURES})
    steps_of = {}
    for title, (stem, settings) in models.items():
        video, config, meta = load_world_model(stem)
        steps_of[title] = meta.get("steps")
        rows.update({f"{title}, {name}": grades for name, grades in
                     grade_settings(video, vae, config, clips, grading_episodes, settings, title, progress).items()})
    summaries = {name: summarize(grades, ceiling) for name, grades in rows.items()}
    per_clip = {name: grades.progress.tolist() for name, grades in rows.items()}
    per_clip_error = {name: grades.final_error_px.tolist() for name, grades in rows.items()}
    commands = [{"command": command, "minutes": round((time.perf_counter() - start) / 60, 1)}]
    kept_from = None  # the earlier result whose rows this one keeps
    seeds = [int(e.seed) for e in grading_episodes]
    if earlier and earlier.get("graded_seeds", earlier.get("validation_seeds")) == seeds:  # the key's earlier name
        earlier_commands = keep_earlier_levers(earlier, titles, summaries, steps_of, per_clip, per_clip_error)
        commands = earlier_commands + commands
        kept_from = earlier if earlier_commands else None
    lever_rows = [name for name in per_clip if name not in (CEILING_ROW, FLOOR_ROW, REFERENCE_ROW)]
    paired = {name: paired_progress(per_clip[name], per_clip[REFERENCE_ROW]) for name in lever_rows}
    paired_error = {name: paired_progress(per_clip_error[name], per_clip_error[REFERENCE_ROW])
                    for name in lever_rows if name in per_clip_error}
    seconds = time.perf_counter() - start
    result = {"command": command, "commands": commands, "seconds": round(seconds, 1), "episodes": episodes,
              "split": split,
              "budget_steps": budget_steps, "base_ema_decay": BASE_EMA_DECAY, "reference_sha256": reference_sha,
              "step_costs_s": costs, "steps": steps_of,
              "instruction_dropout": INSTRUCTION_DROPOUT, "graded_seeds": seeds,
              "summaries": summaries, "per_clip_progress": per_clip, "paired_with_reference": paired,
              "per_clip_final_error_px": per_clip_error, "paired_final_error_with_reference": paired_error}
    result["markdown"] = levers_markdown(result)
    stamp(result, kept_from)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{RESULT_STEMS[split]}.json").write_text(json.dumps(_finite(result), indent=1, allow_nan=False))
    (out / f"{RESULT_STEMS[split]}.md").write_text(result["markdown"])
    return result


def sized_by(out: Path, earlier: dict | None) -> dict[str, float]:
    """The step costs the earlier levers were sized by, when the cache has lost its copy: those of ``earlier``, else
    of the validation result under ``out`` (a first ``--split train`` run must not measure a new unit), else {}."""
    if earlier:
        return earlier["step_costs_s"]
    path = out / f"{RESULT_STEMS['val']}.json"
    return json.loads(path.read_text()).get("step_costs_s", {}) if path.exists() else {}


def missing_step_costs(titles: list[str], earlier_costs: dict[str, float], quick: bool = False) -> dict[str, float]:
    """``earlier_costs`` (what the earlier levers were sized by) and the step costs of those of ``titles`` it
    lacks: each measured beside the base step in one run and kept as its ratio to it, times the earlier
    base cost, so that the old and new levers share one unit. Without earlier costs, the measured ones."""
    missing = [t for t in titles if t not in earlier_costs]
    measured = step_costs(missing, rounds=1, steps=1) if quick else step_costs(missing)
    if "reference" not in earlier_costs:
        return measured
    scale = earlier_costs["reference"] / measured["reference"]
    return {**earlier_costs, **{t: measured[t] * scale for t in missing}}


def known_architecture_costs(costs: dict[str, float], titles: list[str]) -> dict[str, float]:
    """``costs`` with a cost added for each of ``titles`` whose architecture a costed row shares (a loss or
    loop lever costs the base step), so that adding such a lever measures nothing."""
    by_architecture = {architecture(LEVERS.get(t, {})): cost for t, cost in costs.items()
                       if t in LEVERS or t == "reference"}
    return {**costs, **{t: by_architecture[architecture(LEVERS[t])] for t in titles
                        if t not in costs and architecture(LEVERS[t]) in by_architecture}}


def grade_settings(video, vae, config: WorldModelConfig, clips: Clips, episodes: list,
                   settings: dict[str, tuple[Guidance, int, float]], title: str = "", progress: bool = True
                   ) -> dict[str, MotionGrades]:
    """One rollout per clip (the protocol's noise for generation 0, times a temperature) at each setting name ->
    (guidance, Heun steps, noise temperature), graded by :func:`grade_motion`."""
    seeds = [noise_seed(e.seed, 0) for e in episodes]
    out = {}
    for name, (guidance, steps, temperature) in tqdm(settings.items(), desc=title, disable=not progress):
        frames = generate_clips(video, vae, config.tokenizer(), clips, noise_seeds=seeds, steps=steps,
                                guidance=guidance, noise_scale=temperature)
        out[name] = grade_motion(frames, episodes)
    return out


def pair_rows(result: dict, a: str, b: str) -> dict:
    """Row ``a`` minus row ``b`` of a levers result, clip by clip (`paired_progress`): {"progress": per part,
    "final_error_px": per part}; the rows must have been graded with their per-clip values."""
    for name in (a, b):
        if name not in result["summaries"]:
            raise ValueError(f"no row {name!r}; the rows: {list(result['summaries'])}")
        if name not in result.get("per_clip_final_error_px", {}) or name not in result["per_clip_progress"]:
            raise ValueError(f"row {name!r} was graded before its per-clip values were recorded: rerun its lever")
    return {"progress": paired_progress(result["per_clip_progress"][a], result["per_clip_progress"][b]),
            "final_error_px": paired_progress(result["per_clip_final_error_px"][a],
                                              result["per_clip_final_error_px"][b])}


def _earlier_result(path: Path, episodes: int, budget_steps: int, quick: bool, reference_sha: str) -> dict | None:
    """The levers result already at ``path`` when it was graded at the same size and compute, against the same
    reference weights (its rows of levers that are not rerun are kept, so one lever can be added at a time: their
    pairs with the reference stay clip by clip); None otherwise (a retrained reference regrades every lever)."""
    if quick or not path.exists():
        return None
    earlier = json.loads(path.read_text())
    if (earlier.get("episodes"), earlier.get("budget_steps"), earlier.get("reference_sha256")) != (
            episodes, budget_steps, reference_sha):
        return None
    if "commands" not in earlier:  # written before one table could gather several runs
        earlier["commands"] = [{"command": earlier["command"], "minutes": round(earlier["seconds"] / 60, 1)}]
    return earlier


def row_title(name: str) -> str | None:
    """The lever (or the reference) whose row ``name`` ("<title>, <setting>") is: the longest title it starts with,
    so that a seed's rows ("<title>, seed 1, w 2") are not its seed 0's."""
    titles = [t for t in (*LEVERS, *SAMPLING_TITLES, REFERENCE_TITLE) if name.startswith(f"{t}, ")]
    return max(titles, key=len) if titles else None


def keep_earlier_levers(earlier: dict, titles: list[str], summaries: dict, steps_of: dict,
                        per_clip: dict | None = None, per_clip_error: dict | None = None) -> list[dict]:
    """Add to ``summaries``, ``steps_of``, ``per_clip`` (progress) and ``per_clip_error`` (final errors) in place
    the rows of the levers that ``earlier`` graded and this run does not rerun; returns the earlier commands when
    any row was kept, else []."""
    kept = [t for t in earlier["steps"] if t in (*LEVERS, *SAMPLING_TITLES) and t not in titles]
    names = [name for name in earlier["summaries"] if row_title(name) in kept]
    summaries.update({name: earlier["summaries"][name] for name in names})
    # rows graded before a per-clip grade was recorded have none of it (and no paired row of it)
    for key, per_clip_rows in (("per_clip_progress", per_clip), ("per_clip_final_error_px", per_clip_error)):
        if per_clip_rows is not None:
            per_clip_rows.update({name: earlier[key][name] for name in names if name in earlier.get(key, {})})
    steps_of.update({t: earlier["steps"][t] for t in kept})
    return earlier["commands"] if kept else []


def _finite(value):
    """``value`` with every NaN replaced by None (strict JSON: a grade that a clip set does not define is null)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return None if isinstance(value, float) and not np.isfinite(value) else value
