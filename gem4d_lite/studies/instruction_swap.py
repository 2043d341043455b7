"""The instruction-swap test (`eval.instruction_swap`) of trained world models, on validation episodes.

Each model rolls out every eligible clip of the first ``episodes`` validation episodes twice, with the protocol's
noise of generation 0 for both: under its own instruction and under the swapped one, at the guidance scale of the
levers' table (w 2 for a model trained with instruction dropout, w 1 without). Writes ``results/
instruction_swap.{json,md}``, keeping the other models already there.

    gem4d-lite levers --swap-instruction "instruction tokens, 5x the compute, EMA 0.999, 4x the data"
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import clips_from_episodes
from gem4d_lite.eval.competence import generate_clips
from gem4d_lite.eval.instruction_swap import NAMED, OTHER_NAMED, SORTS, sort_rollout, swap_summary, swapped_instruction
from gem4d_lite.eval.protocol import noise_seed
from gem4d_lite.eval.target_choice import instructed_object
from gem4d_lite.studies.lever_list import GUIDANCE
from gem4d_lite.world.dataset import build_dataset, open_dataset

RESULT_NAME = "instruction_swap"


def swap_model(stem: str | Path, episodes: list, vae, steps: int = 20, progress: bool = True) -> dict:
    """The swap test of the world model at ``stem`` on ``episodes`` (those with a swap): {"guidance", "seeds",
    "original", "swapped" (sorts per clip), "summary" (`swap_summary`)}."""
    video, config, _ = load_world_model(stem)
    video.eval()
    guidance = "w 2" if config.instruction_dropout > 0 else "w 1"
    pairs = [(e, swapped_instruction(e)) for e in episodes]
    pairs = [(e, s) for e, s in pairs if s is not None]
    if not pairs:
        raise ValueError("no episode holds a second object of its instructed one's kind")
    chosen = [e for e, _ in pairs]
    clips = clips_from_episodes(chosen)
    swapped_clips = replace(clips, instructions=np.array([text for _, (text, _) in pairs]))
    seeds = [noise_seed(e.seed, 0) for e in chosen]
    instructed, others = [instructed_object(e) for e in chosen], [other for _, (_, other) in pairs]
    runs = {"original": (clips, instructed, others), "swapped": (swapped_clips, others, instructed)}
    sorts = {}
    for which, (c, named, other_named) in tqdm(runs.items(), desc=Path(stem).name, disable=not progress):
        frames = generate_clips(video, vae, config.tokenizer(), c, noise_seeds=seeds, steps=steps,
                                guidance=GUIDANCE[guidance])
        sorts[which] = [sort_rollout(f, e, n, o) for f, e, n, o in zip(frames, chosen, named, other_named)]
    return {"guidance": guidance, "seeds": [int(e.seed) for e in chosen], **sorts,
            "summary": swap_summary(sorts["original"], sorts["swapped"], [e.task for e in chosen])}


def swap_markdown(models: dict[str, dict], episodes: int, commands: list[dict]) -> str:
    """One table per model: per task, the share of each sort among the original and the swapped rollouts."""
    lines = [f"The instruction-swap test (`eval.instruction_swap`) on the clips of the first {episodes} validation "
             "episodes whose scene holds a second object of the instructed one's kind: each clip rolled out under "
             "its instruction and under one naming that other object (same I_0, same noise). `named`: the gripper "
             "went for the object its own instruction names; `other named`: the one the other instruction names. "
             "A model that reads the instruction keeps `named` high in both columns; one that ignores it goes to "
             "the same object both times (`same object`).", ""]
    for title, m in models.items():
        lines += [f"**{title}** ({m['guidance']})", "",
                  "| task | clips | original: named | other named | none | swapped: named | other named | none | "
                  "both named | same object |", "|---|---|---|---|---|---|---|---|---|---|"]
        for task, s in m["summary"].items():
            o, w = s["original"], s["swapped"]
            lines.append(f"| {task} | {s['clips']} | {o[NAMED]:.0%} | {o[OTHER_NAMED]:.0%} | {o['none']:.0%} | "
                         f"{w[NAMED]:.0%} | {w[OTHER_NAMED]:.0%} | {w['none']:.0%} | {s['both named']:.0%} | "
                         f"{s['same object']:.0%} |")
        lines.append("")
    lines.append("Sorts: " + ", ".join(f"`{s}`" for s in SORTS) + " (`another`: a third object of the kind; the "
                 "shares of a row add up to 1 with it).")
    if commands:
        lines.append("Commands: " + "; ".join(f"`{c['command']}`" for c in commands) + ".")
    return "\n".join(lines) + "\n"


def instruction_swaps(models: dict[str, str | Path], episodes: int, cache: str | Path, out: str | Path,
                      checkpoints: str | Path | None = None, command: str = "", progress: bool = True) -> dict:
    """The swap test of ``models`` (title -> checkpoint stem) on the first ``episodes`` validation episodes (the VAE
    from ``checkpoints``, default the shipped ones); writes ``out/instruction_swap.json`` and .md, keeping the other
    models of an earlier result over the same episodes."""
    start = time.perf_counter()
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    vae = load_vae(checkpoints / "vae")
    build_dataset("val", episodes, cache, workers=2, progress=progress)
    dataset = open_dataset(cache, "val")
    chosen = [dataset[i] for i in range(episodes)]
    path = Path(out) / f"{RESULT_NAME}.json"
    earlier = json.loads(path.read_text()) if path.exists() else None
    if earlier and earlier.get("episodes") != episodes:
        earlier = None  # another set of clips: not comparable
    results = dict(earlier["models"]) if earlier else {}
    for title, stem in models.items():
        results[title] = swap_model(stem, chosen, vae, progress=progress)
    commands = [c for c in (earlier or {}).get("commands", []) if c.get("models") != list(models)] + [
        {"command": command, "models": list(models), "minutes": round((time.perf_counter() - start) / 60, 1)}]
    result = stamp({"episodes": episodes, "commands": commands, "models": results}, earlier)
    result["markdown"] = swap_markdown(results, episodes, commands)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    path.with_suffix(".md").write_text(result["markdown"])
    return result
