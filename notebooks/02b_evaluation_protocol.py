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
# # 02b · Grading generated videos: mini Table 1 and mini Table 3
#
# Notebook 02 trained world models; this one grades them the way the paper's section 4.1 does, on **held-out test
# episodes** (seeds disjoint from every training and validation seed), and asks whether the geometry branch helps.
#
# | what the paper grades | how gem4d_lite grades it (`gem4d_lite.eval.protocol`) |
# |---|---|
# | RGB quality: PSNR, SSIM, FVD | PSNR and SSIM (Wang et al. settings) of the future frames against the truth; **FVD-lite**: the Frechet distance between the features of the generated clips and of real clips, in a small video classifier trained on the world (task x named color), the role I3D plays for FVD |
# | depth: Depth Anything on the generated frames vs the truth | the shipped evaluation depth estimator (never a distillation teacher) on the generated frames vs the true depth: AbsRel, $\delta_1$, $\delta_2$ |
# | point clouds: Chamfer | the estimated depth back-projected with the true intrinsics vs the true point cloud, Chamfer-L1 in cm |
# | tracking: CoTracker on the generated frames | the LK tracker from the true frame-0 query points vs the exact tracks: TAP-Vid $\delta_{avg}$ (all points, and the points that move) |
#
# Three reference rows use the same graders: the **ground-truth video** (each grader's own ceiling), **copy I_0**
# (every frame is the first one) and **zero motion** (each point stays where it was queried). A model row below a
# floor is flagged. Every model is sampled from the same noise for the same episode and generation, so rows are
# **paired**; the comparison against `none` is a bootstrap over episodes *and* training seeds. Because the joint
# objective costs more per step, Table 1 also has a `none` row trained for the wall-clock time of `dynamic`.

# %%
# %matplotlib inline
import json
import os
import tempfile
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display
from matplotlib.figure import Figure

from gem4d_lite.checkpoints.loaders import load_vae, load_world_model, world_model_stem
from gem4d_lite.eval.competence import generate_clips
from gem4d_lite.eval.protocol import ProtocolConfig, Row, noise_seeds, paired_difference
from gem4d_lite.eval.tables import load_test_clips, run_table
from gem4d_lite.viz.protocol_views import tracked_rollouts, tracks_figure

QUICK = os.environ.get("GEM4D_LITE_QUICK") == "1"
CACHE = Path("..") / "cache" / "notebook02b"  # the repo's cache/ folder (git-ignored)
RESULTS = Path("..") / "results"
print("quick mode" if QUICK else "full mode", "| test episodes are cached in", CACHE.resolve())

# %% [markdown]
# ## 1. The tables from the full run
#
# `gem4d-lite eval --table 1` and `--table 3` (32 test episodes, k = 4 generations, every shipped seed) wrote these
# files; docs/results.md shows the same tables. Read the `below a floor` column first: a row that does not beat doing
# nothing says nothing about geometry.

# %%
for table in (1, 3):
    path = RESULTS / f"table{table}.md"
    if path.exists():
        display(Markdown(f"**Table {table}**\n\n" + path.read_text()))
    else:
        print(f"{path} is missing: run `gem4d-lite eval --table {table}`")

# %% [markdown]
# In these tables the paper's direction shows only in part: at equal steps the geometry variants gain a little PSNR
# over `none` (the best is `static`, not `dynamic`), and at equal compute `none` wins (docs/results.md reads them row by
# row). With the plain flow loss (`object_weight` 0) it did not show at all, so `gem4d-lite investigate` changed one
# setting of that recipe at a time (alpha, the m_t block, the data size, and for `none` the training-time
# distribution), trained one seed of each and graded them on **validation** episodes beside every shipped seed of the
# time: the test episodes choose nothing. Compare each study's paired difference with the seed spread of the shipped
# rows; the studies below are that earlier record (hidden 112, plain loss).

# %%
path = RESULTS / "investigation.md"
display(Markdown(path.read_text()) if path.exists() else Markdown(f"`{path}` is missing: run `gem4d-lite investigate`"))

# %% [markdown]
# ## 2. The same protocol, live and small
#
# A few test episodes, one generation, one seed per variant, 10 Heun steps: a couple of minutes. The numbers are
# noisier than the full run's (read the intervals), but they come from the same code.

# %%
live = ProtocolConfig(episodes=4 if QUICK else 8, k=1, steps=10, reference_clips=16 if QUICK else 32, bootstrap=500)
out = Path(tempfile.mkdtemp(prefix="table1_"))
result = run_table(1, CACHE, out, live, variants=("none", "dynamic"), max_seeds=1, command="notebook 02b, section 2",
                   probe_clip_count=0)  # notebook 02 shows the probes of m_t
display(Markdown(result["markdown"]))

# %% [markdown]
# ## 3. Where $\delta_{avg}$ comes from: tracks on generated frames
#
# The tracking grade runs the tracker on each generated clip from the true frame-0 positions. Below, the top row is the
# truth with its exact tracks; the other rows are the tracker's output on each model's rollout from the same noise.
# Large dots with a white edge are points that move (arm, gripper, the manipulated object): where the instructed
# motion shows.

# %%
clips = load_test_clips(CACHE, live.episodes)
vae = load_vae()
rollouts = {}
for variant in ("none", "dynamic"):
    video, config, _ = load_world_model(world_model_stem(variant, 0))
    rollouts[variant] = generate_clips(video, vae, config.tokenizer(), clips, steps=live.steps,
                                       noise_seeds=noise_seeds(clips, 0, live))
for i in range(2):
    generated = {variant: frames[i] for variant, frames in rollouts.items()}
    tracked = tracked_rollouts(generated, clips.tracks[i], clips.visible[i])
    moving = clips.track_moving[i][clips.visible[i][0]]
    display(tracks_figure(clips.rgb[i], generated, tracked, moving, title=str(clips.instructions[i]),
                          frames=[0, 2, 4, 6, 8]))

# %% [markdown]
# ## 4. The paper's own baselines, in miniature
#
# The paper's Table 1 argues against two geometry-aware world models; both are variants here, trained with the same
# recipe, data and VAE (docs/baselines.md):
#
# - **Geometry Forcing (`gf`)** aligns the video model's middle features with a frozen 3D model's features. Here
#   m_t meets the dynamic teacher's tokens through an *angular* term (negative cosine, each token normalized over its
#   channels) and a *scale* term (a small head regresses the unnormalized teacher tokens). Like `repa` it has no
#   geometry DiT, and nothing of it runs at inference; unlike GEM-4D it aligns features instead of generating 4D
#   targets with a second flow.
# - **TesserAct (`tesseract`)** is *explicitly* 4D: the same tokens carry RGB latents and depth, both trained with the
#   flow loss, and it is conditioned on the first frame's depth as well as on I_0. No other row sees that depth. It
#   offers AIDS the depth it generates in place of the depth estimator; Table 2 grades AIDS with both.
#
# Below, one test clip of the `tesseract` rollout: its RGB, the evaluation depth estimator on those frames, the depth
# the model generated, and the truth (frame 0 is the given first frame).

# %%
from gem4d_lite.checkpoints.loaders import depth_function
from gem4d_lite.eval.competence import generate_clips_4d
from gem4d_lite.viz.depth_views import depth_rows_figure

video, config, _ = load_world_model(world_model_stem("tesseract", 0))
frames, own_depth = generate_clips_4d(video, vae, config.tokenizer(), clips.subset(slice(0, 1)), steps=live.steps,
                                      noise_seeds=noise_seeds(clips, 0, live)[:1])
estimated = depth_function()(frames[0])
display(depth_rows_figure(frames[0], {"estimator on the frames": estimated, "generated by tesseract": own_depth[0]},
                          clips.depth[0].astype(np.float32), shown=[0, 2, 4, 6, 8], title=str(clips.instructions[0])))

# %% [markdown]
# ## 5. A paired comparison, by hand
#
# The table's interval comes from `paired_difference`: resample the test episodes (the same ones for both rows, which
# is what *paired* means) and each row's training seeds, and take the difference of the means each time. The histogram
# shows the per-episode differences behind it.

# %%
rows = {r["name"]: r for r in result["rows"]}
tracking = {name: np.array(rows[name]["per_clip"]["tracking"]) for name in ("none", "dynamic")}  # (seeds, k, episodes)
per_episode = tracking["dynamic"].mean(axis=(0, 1)) - tracking["none"].mean(axis=(0, 1))
comparison = result["comparisons"]["dynamic - none"]["tracking"]
fig = Figure(figsize=(5, 2.6), layout="constrained")
ax = fig.subplots()
ax.hist(per_episode, bins=12, color="tab:blue")
ax.axvline(0, color="k", lw=0.8)
ax.axvspan(*comparison["ci95"], color="tab:orange", alpha=0.3, label="95 % interval of the mean")
ax.set_xlabel("delta_avg, dynamic - none (share of points within 1-16 px; per test episode)")
ax.set_ylabel("test episodes")
ax.legend(fontsize=7)
display(fig)
print(f"mean difference {comparison['difference']:+.4f}, interval [{comparison['ci95'][0]:+.4f}, "
      f"{comparison['ci95'][1]:+.4f}], dynamic better on {comparison['fraction_of_episodes_better']:.0%} of episodes")


# %% [markdown]
# ## 6. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb02b`: *not solved yet* for a blank stub, *not right yet* with a hint for a wrong answer,
# and the result once it is right. Model answers are in `gem4d_lite/solutions/nb02b.py`; look there only after trying.
#
# **Exercise 1: the copy-I_0 floor.** Compute its PSNR yourself: the mean over clips of the mean over frames 1..8 of
# the PSNR of frame 0 against frame f (uint8 range, 255). The check compares it with the table's row for the live test
# clips and with the package on noisy copies of them.

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb02b as checks


def exercise_1(rgb: np.ndarray) -> float:
    """rgb: uint8 (N, F, H, W, 3). Return the copy-I_0 PSNR in dB."""
    raise NotImplementedError


# %%
attempt(checks.check_copy_first, exercise_1, rgb=clips.rgb, table_value=float(np.mean(rows["copy I_0"]["per_run"]["psnr"])));

# %% [markdown]
# **Exercise 2: why paired?** Compute `n` bootstrap means of the difference `mean(a) - mean(b)` of two rows'
# per-episode scores twice: once **paired** (resample episode indices, the same for both rows), once **unpaired**
# (resample each row's episodes independently, as if the rows had been graded on different episodes). Then say which
# 95 % interval is narrower when the two rows' scores correlate at $r$ across episodes. The check runs your bootstrap
# on `dynamic` and `none` of section 5 and on made-up scores with $r = \pm 0.8$.

# %%
def exercise_2(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, n: int) -> tuple:
    """a, b: (N,) per-episode scores. Return (paired, unpaired): n bootstrap means of a - b each."""
    raise NotImplementedError


def exercise_2_narrower(correlation: float) -> str:
    """Return "paired" or "unpaired": the narrower interval when a and b correlate at `correlation`."""
    raise NotImplementedError


# %%
attempt(checks.check_bootstrap, exercise_2, exercise_2_narrower,
        a=tracking["dynamic"].mean(axis=(0, 1)), b=tracking["none"].mean(axis=(0, 1)));

# %% [markdown]
# This is why the protocol gives every model the same episodes and the same noise.
#
# ## What to take away
#
# - A generated video is graded by the graders of real videos (depth estimator, tracker, video classifier) against the
#   truth; each grader's own ceiling is the ground-truth row, and the floors say what doing nothing scores.
# - Compare variants only once the baseline beats the floors, at equal steps **and** equal compute, with the spread
#   over seeds and a paired interval. docs/results.md states what the full run shows; section 2 above is the small live
#   version of it, and its interval tells you how much to trust it.
