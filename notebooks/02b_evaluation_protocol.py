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

from gem4d_lite.eval.competence import generate_clips
from gem4d_lite.eval.protocol import ProtocolConfig, noise_seeds, paired_difference, Row
from gem4d_lite.eval.tables import load_test_clips, run_table
from gem4d_lite.train.loaders import load_vae, load_world_model, world_model_stem
from gem4d_lite.viz.protocol_views import tracked_rollouts, tracks_figure

QUICK = os.environ.get("GEM4D_LITE_QUICK") == "1"
CACHE = Path("..") / "cache" / "notebook02b"  # the repo's cache/ folder (git-ignored)
RESULTS = Path("..") / "results"
print("quick mode" if QUICK else "full mode", "| test episodes are cached in", CACHE.resolve())

# %% [markdown]
# ## 1. The tables from the full run
#
# `gem4d-lite eval --table 1` and `--table 3` (32 test episodes, k = 4 generations, every shipped seed) wrote these
# files; the README shows the same tables. Read the `below a floor` column first: a row that does not beat doing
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
# over `none` (the best is `static`, not `dynamic`), and at equal compute `none` wins (the README reads them row by
# row). With the plain flow loss shipped before, it did not show at all, so `gem4d-lite investigate` changed one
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
# ## 4. A paired comparison, by hand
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
ax.set_xlabel("delta_avg, dynamic - none (per test episode)")
ax.legend(fontsize=7)
display(fig)
print(f"mean difference {comparison['difference']:+.4f}, interval [{comparison['ci95'][0]:+.4f}, "
      f"{comparison['ci95'][1]:+.4f}], dynamic better on {comparison['fraction_of_episodes_better']:.0%} of episodes")


# %% [markdown]
# ## 5. Exercises
#
# Each exercise has a cell with your answer and a cell that checks it. **The answer cells come pre-filled with a
# correct answer so that the notebook runs from top to bottom;** cover them, write your own and re-run the check.
#
# **Exercise 1: the copy-I_0 floor.** Compute its PSNR yourself for the live test clips: the mean over clips of the
# mean over frames 1..8 of the PSNR of frame 0 against frame f (uint8 range, 255), and compare with the table's row.

# %%
def my_copy_first_psnr(rgb: np.ndarray) -> float:  # your answer; rgb is uint8 (N, F, H, W, 3)
    x = rgb.astype(np.float64)
    mse = ((x[:, 1:] - x[:, :1]) ** 2).mean(axis=(2, 3, 4))  # (N, F - 1)
    return float((10 * np.log10(255.0**2 / mse)).mean())


# %%
table_value = float(np.mean(rows["copy I_0"]["per_run"]["psnr"]))
mine = my_copy_first_psnr(clips.rgb)
assert abs(mine - table_value) < 1e-9, (mine, table_value)
print(f"correct: copy-I_0 PSNR {table_value:.3f} dB; a model must beat this before its PSNR means anything")

# %% [markdown]
# **Exercise 2: why paired?** Compute the 95 % interval of the mean tracking difference `dynamic - none` twice from
# the per-episode values `a` (dynamic) and `b` (none): once **paired** (resample episode indices, the same for both),
# once **unpaired** (resample each row's episodes independently, as if the rows had been graded on different
# episodes). Which interval is narrower?

# %%
width = lambda d: float(np.subtract(*np.percentile(d, [97.5, 2.5])))  # of a bootstrap distribution
rng = np.random.default_rng(0)
a, b = tracking["dynamic"].mean(axis=(0, 1)), tracking["none"].mean(axis=(0, 1))
# your answer: 2000 bootstrap means of the difference each way
my_paired = [(a - b)[idx].mean() for idx in rng.integers(0, a.size, (2000, a.size))]
my_unpaired = [rng.choice(a, a.size).mean() - rng.choice(b, b.size).mean() for _ in range(2000)]
my_narrower = "paired"  # your answer: "paired" or "unpaired"

# %%
print(f"interval width: paired {width(my_paired):.4f}, unpaired {width(my_unpaired):.4f}")
assert len(my_paired) == len(my_unpaired) == 2000
check = np.random.default_rng(1)
reference_paired = width([(a - b)[i].mean() for i in check.integers(0, a.size, (4000, a.size))])
reference_unpaired = width([check.choice(a, a.size).mean() - check.choice(b, b.size).mean() for _ in range(4000)])
assert abs(width(my_paired) - reference_paired) <= 0.25 * reference_paired + 1e-9, "paired: resample one index set"
assert abs(width(my_unpaired) - reference_unpaired) <= 0.25 * reference_unpaired + 1e-9, "unpaired: two index sets"
assert my_narrower == ("paired" if reference_paired < reference_unpaired else "unpaired")
correlation = float(np.corrcoef(a, b)[0, 1])
print(f"correct. The per-episode scores of the two models correlate at r = {correlation:.2f}: most of the spread of "
      "delta_avg is between episodes (an easy scene is easy for every model), and a paired difference cancels the "
      "shared part, so with r > 0 the paired interval is the narrower one.")

# %% [markdown]
# This is why the protocol gives every model the same episodes and the same noise.
#
# ## What to take away
#
# - A generated video is graded by the graders of real videos (depth estimator, tracker, video classifier) against the
#   truth; each grader's own ceiling is the ground-truth row, and the floors say what doing nothing scores.
# - Compare variants only once the baseline beats the floors, at equal steps **and** equal compute, with the spread
#   over seeds and a paired interval. The README states what the full run shows; section 2 above is the small live
#   version of it, and its interval tells you how much to trust it.
