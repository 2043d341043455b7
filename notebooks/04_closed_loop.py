# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 · The closed loop: instruction → world-model rollout → AIDS → replay
#
# The paper's whole system (section 4.2). A robot sees its scene (the first frame $I_0$) and is told what to do; the
# **world model** imagines the video of doing it; **AIDS** reads the imagined video like a demonstration (grounding,
# the tracked end effector, 6-DoF poses, a grasp, inverse kinematics) and turns it into joint actions; the
# **simulator** replays them from the real start state and judges success.
#
# | stage | here | the paper |
# |---|---|---|
# | world model | the shipped video DiT + VAE (`none`: pixels only; `dynamic`: trained with the geometry branch) | GEM-4D on Cosmos |
# | depth of the imagined frames | the shipped evaluation depth estimator (a rollout has no true depth) | a video depth model |
# | AIDS | `gem4d_lite.aids` with the camera estimated from the video | AIDS |
# | judge | the kinematic simulator, from the episode's true layout and joints | the real robot / simulator |
#
# Notebook 03 showed AIDS on *true* videos; here it reads *generated* ones. Everything is computed live by
# `gem4d_lite.eval.closed_loop` and `gem4d_lite.eval.task_success`; the notebook only calls and explains.

# %%
# %matplotlib inline
import json
import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display

from gem4d_lite.aids.ee_pose import ee_pose_error
from gem4d_lite.checkpoints.loaders import depth_function, load_vae, load_world_model, world_model_stem
from gem4d_lite.eval.closed_loop import closed_loop, fallback_frames, true_video_run
from gem4d_lite.eval.task_success import SuccessConfig, run_table2
from gem4d_lite.viz import aids_meshcat, aids_rerun
from gem4d_lite.viz.closed_loop_views import summary_rows, trajectory_figure
from gem4d_lite.viz.dual_flow_panel import rollout_figure
from gem4d_lite.viz.rerun_embed import show_scene
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS

QUICK = os.environ.get("GEM4D_LITE_QUICK") == "1"
OUT = Path(tempfile.gettempdir()) / "gem4d_lite_notebooks"
OUT.mkdir(parents=True, exist_ok=True)
RESULTS = Path("..") / "results"
vae, depth_fn = load_vae(), depth_function()
models = {}
for variant in ("none", "dynamic"):
    video, config, _ = load_world_model(world_model_stem(variant, 0))
    models[variant] = (video, config.tokenizer())
print("quick mode" if QUICK else "full mode", "| files go to", OUT)


# %% [markdown]
# ## 1. One instruction, two world models
#
# `run_both` builds a held-out test episode (its seed lies outside every training split), generates a rollout with
# each model **from the same noise**, and runs the closed loop on each. Beside them, the row **true video, estimated
# depth** runs AIDS on the episode's own frames with their depth estimated exactly as a rollout's is
# (`eval.closed_loop.true_video_run`): the closed loop with a perfect world model, the ceiling a rollout row is read
# against. Change the task, the episode or the noise in the widgets below, or switch that row off; the first call
# runs here so that the notebook also works headless. Under each call: on how many frames the pose came from the
# fallback.

# %%
TRUE_VIDEO = "true video, estimated depth"


def run_both(task: str = "reach_target", seed: int = 0, noise_seed: int = 0, steps: int = 10 if QUICK else 20,
             true_video: bool = True):
    episode = make_episode(task, SEED_START["test"] + 900_000 + seed)
    runs = {TRUE_VIDEO: true_video_run(episode, depth_fn)} if true_video else {}
    runs.update({variant: closed_loop(episode, video, vae, tokenizer, depth_fn, noise_seed=noise_seed, steps=steps)
                 for variant, (video, tokenizer) in models.items()})
    return episode, runs


def print_fallbacks(runs):
    """Per run: the frames whose EE pose came from the geometry-kinematics fallback (eval.closed_loop.fallback_frames)."""
    for label, run in runs.items():
        frames, F = fallback_frames(run), run.episode.num_frames
        if frames is None:
            print(f"{label}: AIDS stopped at {run.report.result.stage} before any pose was recovered")
            continue
        after = [t for t in frames if t > 0]
        print(f"{label}: pose from the fallback on {len(after)} of the {F - 1} frames after frame 0 {after}; "
              f"the registration's own pose kept on {F - 1 - len(after)}; replay "
              f"{'success' if run.report.success else 'failure'}")


def show(episode, runs):
    truth = episode.rgb[None]
    generated = {variant: run.generated[None] for variant, run in runs.items() if variant in models}  # rollouts only
    display(rollout_figure(truth, generated, [episode.instruction], [0]))
    display(Markdown(summary_rows(runs)))
    extracted = {variant: run.report.result.trajectory for variant, run in runs.items()}
    display(trajectory_figure(episode.world_T_ee, extracted, title=f'"{episode.instruction}"'))
    print_fallbacks(runs)


episode, runs = run_both()
show(episode, runs)
recovered = [frames for frames in (fallback_frames(runs[v]) for v in models) if frames is not None]
print(f"\non the rollouts, the fallback gave {sum(len([t for t in f if t > 0]) for f in recovered)} of the "
      f"{len(recovered) * (episode.num_frames - 1)} poses after frame 0")

# %% [markdown]
# **On rollouts AIDS runs on the fallback almost throughout.** Where the gripper's CAD registration falls below the
# $\kappa$ floor or jumps too far, the pose comes from the **fallback** (the lifted EE mask's centroid plus the
# offset measured at frame 0, and slerped rotations); the lines above count it frame by frame. On the rollouts it is
# nearly every frame after frame 0, so the extracted path is only as good as the generated gripper mask's centroid.
# The true-video row shows that this alone is not what fails: with estimated depth the registration rarely passes on
# the *true* frames either (docs/aids.md: on 3% of the frames after frame 0; estimated depth flattens and widens the
# gripper's cloud), and there AIDS still succeeds on 97% of test episodes, because the true frames' mask is sharp and
# follows the expert's motion. What a rollout has to get right is the motion the fallback follows. Section 4 states
# how often the closed loop succeeds.

# %%
import ipywidgets as widgets

def on_change(task, seed, noise_seed, true_video):
    show(*run_both(task, seed, noise_seed, true_video=true_video))

widgets.interact_manual(on_change, task=widgets.Dropdown(options=list(TASKS), value="reach_target"),
                        seed=widgets.IntSlider(value=0, min=0, max=50), noise_seed=widgets.IntSlider(value=0, min=0, max=20),
                        true_video=widgets.Checkbox(value=True, description=TRUE_VIDEO));

# %% [markdown]
# ## 2. The replay in 3D (meshcat) and on timelines (rerun)
#
# The meshcat scene shows what AIDS saw (the generated frames back-projected with their estimated depth), the
# trajectory it extracted, the expert's path and the arm replaying the actions. The rerun recording has the frames,
# masks, the gate's scores, the poses and the events on a timeline.

# %%
for variant, run in runs.items():
    if variant not in models:  # the rollouts only (the true video's scene is notebook 03's)
        continue
    dreamed = replace(run.episode, rgb=run.generated, depth=run.depth)  # what AIDS saw
    try:
        display(Markdown(f"**{variant}**"))
        show_scene(aids_meshcat.aids_scene(dreamed, run.report.result), OUT / f"04_{variant}_scene.html")
    except Exception as err:  # no meshcat server possible here: say so and carry on
        print("could not build the meshcat scene:", err)
    path = aids_rerun.log_aids(run.generated, run.report.result, OUT / f"04_{variant}.rrd", report=run.report,
                               episode=run.episode)
    print(f"rerun recording of {variant}: {path}; open it with: rerun {path}")

# %% [markdown]
# ## 3. Task success: mini Table 2
#
# The shipped full run (`gem4d-lite eval --table 2`), if present, and a small live version: a few held-out episodes
# per task, one rollout each. Two true-video rows separate the two things a rollout has to get past: AIDS on the true
# frames with **true** depth (the extraction's ceiling) and with **estimated** depth (what every rollout row uses).

# %%
path = RESULTS / "table2.md"
display(Markdown(path.read_text()) if path.exists() else Markdown(f"`{path}` is missing: run `gem4d-lite eval --table 2`"))
live = run_table2(OUT / "table2_live", SuccessConfig(episodes_per_task=1 if QUICK else 2, k=1, steps=10),
                  variants=("none", "dynamic"), max_seeds=1, command="notebook 04, section 3", progress=False)
display(Markdown(live["markdown"]))

# %% [markdown]
# ## 4. What the toy world shows, computed from the run above

# %%
rates = {name: float(np.mean(row["per_seed"]["all"])) for name, row in live["rows"].items()}
ceiling, estimated = rates["true video, true depth"], rates["true video, estimated depth"]
lines = [f"- AIDS succeeds on {ceiling:.0%} of the true videos with true depth and on {estimated:.0%} with the "
         "estimated depth that a rollout must use."]
for variant in ("none", "dynamic"):
    lines.append(f"- On rollouts of `{variant}` it succeeds on {rates[variant]:.0%}.")
if estimated < ceiling:
    lines.append(f"- So the depth estimator alone costs {ceiling - estimated:.0%} of success before any world model "
                 "is involved; a rollout row can only be read against the estimated-depth row, not the ceiling.")
if abs(rates["dynamic"] - rates["none"]) < 1 / max(1, len(live["episodes"])):
    lines.append("- `dynamic` and `none` differ by less than one episode here: no effect of geometry distillation on "
                 "action extraction is visible at this size.")
else:
    better = "dynamic" if rates["dynamic"] > rates["none"] else "none"
    lines.append(f"- `{better}` is ahead by {abs(rates['dynamic'] - rates['none']):.0%} on {len(live['episodes'])} "
                 "episodes, one rollout each: read the full table's spread before believing it.")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## 5. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb04`: *not solved yet* for a blank stub, *not right yet* with a hint for a wrong answer,
# and the result once it is right. Model answers are in `gem4d_lite/solutions/nb04.py`; look there only after trying.
#
# **Exercise 1: success per task by hand.** `live["rows"][name]["success"]` is a nested list (seeds x generations x
# episodes) of booleans, and `live["episodes"]` lists each episode's task. Write the success rate per task and overall
# (key `"all"`). The check runs it on the live `dynamic` row and on made-up outcomes with unequal rates (the live row
# may well be all failures, which an all-zero answer would match).

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb04 as checks


def exercise_1(success: np.ndarray, tasks: np.ndarray) -> dict:
    """success: bool (S, K, N); tasks: (N,) task names. Return {task: rate, ..., "all": rate}."""
    raise NotImplementedError


# %%
attempt(checks.check_rates, exercise_1, success=np.array(live["rows"]["dynamic"]["success"]),
        tasks=np.array([e["task"] for e in live["episodes"]]));

# %% [markdown]
# **Exercise 2: how far is the extracted path from the expert's?** Write the median over frames of the translation
# error (meters) between an extracted trajectory and the expert's `world_T_ee`, both (F, 4, 4). Frames where AIDS has
# no pose are NaN; leave them out. The check runs it on the `dynamic` run of section 1 and on a made-up path with
# known errors and a gap.

# %%
def exercise_2(trajectory: np.ndarray, truth: np.ndarray) -> float:
    """trajectory, truth: (F, 4, 4) world_T_ee. Return the median translation error in m over the frames with a pose."""
    raise NotImplementedError


# %%
attempt(checks.check_median_error, exercise_2, trajectory=runs["dynamic"].report.result.trajectory,
        truth=runs["dynamic"].episode.world_T_ee);

# %% [markdown]
# ## What to take away
#
# - The closed loop composes three models that were each graded alone: a world model (notebook 02, Table 1), a
#   depth estimator, and AIDS (notebook 03). Its success is bounded by each: the true-video rows of Table 2 measure
#   the last two without the first.
# - Read section 4's sentences, not the paper's claim: they are written from the numbers of this run.
