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
# # 02 · Dual flow matching: a video flow and a geometry flow that share $m_t$
#
# **What you will see.** Flow matching from scratch on a 2D toy (a straight path from data to noise, a tiny
# velocity network, Euler against Heun at several step counts); then the real stack of gem4d_lite: the tiny
# VAE's latents, a short joint training run whose widget splits the backbone gradient into the appearance
# term and the geometry-induced term of Eq. 8 (and checks that they add up to the joint gradient), linear
# probes that ask what the mid-level tokens $m_t$ of the shipped world models know about depth, camera motion
# and moving objects, rollouts of the shipped models beside the truth and the copy-$I_0$ floor, and a live
# measurement of what the geometry branch costs at inference (nothing: the samples are bit-identical without
# it). Exercises at the end, checked by asserts.
#
# **Paper section.** GEM-4D, Sec. 3.2 *"Geometry-Enhanced Velocity Alignment"*: *Flow Matching for Latent Video
# Generation* (a video DiT, backbone $E^{vid}_\theta$ and head $U^{vid}_\theta$, regresses the velocity of a noised
# VAE latent video, $\mathbf m_t = E^{vid}_\theta(\mathbf z_t, t, c)$, $\mathbf v^{vid}_\theta = U^{vid}_\theta(\mathbf m_t)$);
# *Correspondence Distillation via Geometry Flow* (a frozen geometry model $G$ gives dense tokens
# $\mathbf g_0 = G(\{\mathbf I_t\})$; a geometry DiT $\mathbf v^{geo}_\psi(\mathbf g_t, t, \mathbf m_t)$ whose **only** scene
# input is $\mathbf m_t$ predicts the velocity of the noised, masked $\mathbf g_t$); *Joint Objective and Geometric
# Grounding*:
#
# $$\mathcal L = \mathcal L^{vid}_{FM} + \alpha\,\mathcal L^{geo}_{FM} \quad\text{(Eq. 7)},\qquad
# \nabla_\theta\mathcal L = \underbrace{\nabla_\theta\mathcal L^{vid}_{FM}}_{\text{appearance}}
# + \alpha\,\underbrace{\frac{\partial\mathcal L^{geo}_{FM}}{\partial\mathbf m_t}\,\frac{\partial\mathbf m_t}{\partial\theta}}_{\text{geometry-induced}}
# \quad\text{(Eq. 8)}.$$
#
# At inference the geometry branch is dropped.
#
# **Lite substitutes** (docs/design.md §2 Lite substitutes):
#
# | paper | gem4d_lite |
# |---|---|
# | CogVideoX / Wan 3D VAE | a per-frame tiny VAE, 64×64×3 → 16×16×4 (`models.vae`, shipped in `tiny_data/checkpoints/vae`) |
# | video DiT | `models.video_dit.VideoDiT`: adaLN-Zero blocks, sin-cos space-time positions, latent patch 4 (16 tokens per frame, 8 future frames = 128 tokens); the clean latent of $I_0$ is **concatenated on the channel axis** to every noisy frame; the instruction (word embeddings, in order) joins the timestep in the adaLN condition; $m_t$ = the output of block 2 of 6; the flow runs over each future latent's **change from $I_0$'s** (`residual`, scaled to unit variance), so "nothing moves" is the zero of its data space |
# | geometry DiT | `models.geometry_dit.GeometryDiT`: 2 blocks; reads the scene **only** through $m_t$ (projected and added token by token); a learned mask token replaces a fraction of the noised geometry tokens |
# | PAGE-4D / VGGT teachers | tiny VGGT-like cross-frame transformers trained on the toy world (depth, camera pose relative to frame 0, motion mask), frozen; their tokens are $\mathbf g_0$: **`dynamic`** (the PAGE-4D stand-in, trained on every task) and **`static`** (the VGGT stand-in, trained on static twins where only the camera moves) |
# | the paper's ablations | `none` ($\alpha = 0$, no branch), **`dep`** (patchified log-depth as the geometry latent, no teacher needed: the widget uses it), `static`, `dynamic`, and **`repa`** (an extra baseline: REPA's cosine alignment of a projection of $m_t$ to the dynamic teacher's tokens, no geometry DiT) |
#
# **Time convention** (stated once in `gem4d_lite.flow.path`, as in the paper's text): $x_t = (1-t)\,x_{data} + t\,\varepsilon$,
# so **$t = 0$ is data and $t = 1$ is noise**; the regression target is $v^* = \varepsilon - x_{data}$, and sampling
# integrates $dx/dt = v(x, t)$ from $t = 1$ down to $t = 0$. Other libraries flip $t$ (e.g. facebookresearch/flow_matching
# puts the data at $t = 1$, so its velocity is $x_{data} - \varepsilon$): substitute $t \to 1 - t$ and negate the velocity.
#
# Everything below is computed live by the package (`gem4d_lite.flow`, `gem4d_lite.train`, `gem4d_lite.eval`,
# `gem4d_lite.viz.dual_flow_panel`); the notebook only calls and explains. Set `GEM4D_LITE_QUICK=1` for smaller data
# sets and shorter runs (the tests do); nothing else changes.

# %%
# %matplotlib inline
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from IPython.display import display
from torch import nn

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model, world_model_stem
from gem4d_lite.data.clips import load_clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.eval.competence import clip_psnr, generate_clips
from gem4d_lite.bench.timing import best_time
from gem4d_lite.eval.probes import mid_features, probe_report, probe_sentence
from gem4d_lite.eval.vae_reconstruction import vae_reconstructions
from gem4d_lite.flow.losses import flow_matching_loss
from gem4d_lite.flow.path import interpolate, sample_times, target_velocity
from gem4d_lite.flow.samplers import sample
from gem4d_lite.models.teacher import TeacherConfig
from gem4d_lite.models.vae import encode_clips
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.train import analysis
from gem4d_lite.train.world_model_job import JointObjective
from gem4d_lite.viz import dual_flow_panel
from gem4d_lite.world.dataset import build_dataset

QUICK = os.environ.get("GEM4D_LITE_QUICK") == "1"
CACHE = Path("..") / "cache" / "notebook02"  # the repo's cache/ folder (git-ignored)
np.set_printoptions(precision=3, suppress=True)
print("quick mode" if QUICK else "full mode", "| episodes are cached in", CACHE.resolve())

# %% [markdown]
# ## 1. Flow matching on a 2D toy
#
# Before the video model, the whole idea on points in the plane. The data is a mixture of three Gaussians.
# `flow.path.interpolate` puts a data point $x$ and a noise sample $\varepsilon$ on the straight line
# $x_t = (1-t)x + t\varepsilon$; along that line the velocity is constant, $v^* = \varepsilon - x$
# (`flow.path.target_velocity`). A network $v_\theta(x_t, t)$ trained with `flow.losses.flow_matching_loss`
# (the MSE to $v^*$) learns the *average* of those velocities over every pair that passes through $x_t$,
# which is a velocity field whose ODE carries the noise distribution onto the data distribution.
#
# The tiny MLP below is the toy's model (not part of the method); time enters through a few Fourier features.

# %%
MODES = torch.tensor([[-2.0, -1.0], [2.0, -1.0], [0.0, 2.0]])
MODE_STD = 0.3


def toy_data(n, generator):
    # (n, 2) points, each from one of the three modes with probability 1/3
    which = torch.randint(0, len(MODES), (n,), generator=generator)
    return MODES[which] + MODE_STD * torch.randn(n, 2, generator=generator)


class ToyVelocity(nn.Module):
    # v(x, t): (B, 2), (B,) -> (B, 2)
    def __init__(self, hidden=128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(2 + 6, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
                                 nn.Linear(hidden, 2))

    def forward(self, x, t):
        freqs = torch.tensor([1.0, 2.0, 4.0]) * torch.pi
        features = torch.cat([torch.sin(t[:, None] * freqs), torch.cos(t[:, None] * freqs)], dim=1)
        return self.net(torch.cat([x, features], dim=1))


g = torch.Generator().manual_seed(0)
print("sample_times quartiles, logit-normal (the world models' default, biased toward noise):",
      np.quantile(sample_times(10000, g).numpy(), [0.25, 0.5, 0.75]).round(2))
print("sample_times quartiles, uniform (used for this toy, which needs the low-noise end as much):",
      np.quantile(sample_times(10000, g, schedule="uniform").numpy(), [0.25, 0.5, 0.75]).round(2))

torch.manual_seed(0)
toy = ToyVelocity()
optimizer = torch.optim.Adam(toy.parameters(), lr=2e-3)
toy_steps = 800 if QUICK else 1500
toy_losses = []
for step in range(toy_steps):
    x_data = toy_data(256, g)
    noise = torch.randn(256, 2, generator=g)
    t = sample_times(256, g, schedule="uniform")
    loss = flow_matching_loss(toy(interpolate(x_data, noise, t), t), x_data, noise)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    toy_losses.append(loss.item())
toy.eval()
print(f"{toy_steps} steps: loss {np.mean(toy_losses[:50]):.3f} (first 50) -> {np.mean(toy_losses[-50:]):.3f} (last 50)")
print("The loss does not go to 0: many (x, noise) pairs pass through the same x_t with different v*, and the "
      "network can only learn their average.")

# %% [markdown]
# ### Sampling: Euler against Heun, and the number of steps
#
# `flow.samplers.sample` integrates $dx/dt = v_\theta(x, t)$ from $t = 1$ (noise) to $t = 0$ (data) on a uniform grid,
# so every step has a **negative** $dt$. Euler uses one velocity evaluation per step, Heun two (a predictor and a
# trapezoid corrector). The ODE is deterministic: the same noise always ends at the same point once the solver is
# accurate enough, so each solver is measured below against a 256-step Heun solution from the *same* noise
# (its discretization error), besides the sample mean and standard deviation against the data's. Compare them per
# velocity evaluation, not per step.

# %%
noise = torch.randn(3000, 2, generator=torch.Generator().manual_seed(1))
data = toy_data(3000, torch.Generator().manual_seed(2))
reference = sample(toy, noise, steps=256, method="heun")
print(f"data:              mean {data.mean(0).numpy()}  std {data.std(0).numpy()}")
print(f"Heun, 256 steps:   mean {reference.mean(0).numpy()}  std {reference.std(0).numpy()}")
print(f"{'method':6s} {'steps':>5s} {'evals':>5s} {'distance to the 256-step solution':>34s}   sample mean / std")
toy_samples, toy_errors = {}, {}
for method in ("euler", "heun"):
    for steps in (1, 2, 4, 8, 16, 32):
        x = sample(toy, noise, steps=steps, method=method)
        toy_samples[method, steps] = x
        toy_errors[method, steps] = (x - reference).norm(dim=1).mean().item()
        evals = steps * (1 if method == "euler" else 2)
        print(f"{method:6s} {steps:5d} {evals:5d} {toy_errors[method, steps]:34.4f}   "
              f"{x.mean(0).numpy()} / {x.std(0).numpy()}")
print(f"\nAt 8 velocity evaluations: Euler (8 steps) {toy_errors['euler', 8]:.4f}, Heun (4 steps) "
      f"{toy_errors['heun', 4]:.4f} -> {'Heun' if toy_errors['heun', 4] < toy_errors['euler', 8] else 'Euler'} "
      "is closer to the converged solution in this run.")
dual_flow_panel.toy_figure(data, {"Euler, 2 steps": toy_samples["euler", 2], "Heun, 2 steps": toy_samples["heun", 2],
                                  "Euler, 32 steps": toy_samples["euler", 32]})

# %% [markdown]
# Two different errors are on display: the 256-step solution against the data is the **model's** error (a tiny MLP,
# briefly trained), and each solver against the 256-step solution is the **solver's** discretization error.
# One step of Euler from $t = 1$ lands every noise sample at $\varepsilon - v_\theta(\varepsilon, 1)$, roughly the
# average of the data seen from there, so the modes are smeared together; more steps let the trajectories bend toward
# their mode. The world models below sample with Heun, 20 steps (`models.world_model.rollout`'s default).
#
# ## 2. The real stack: held-out clips and the tiny VAE
#
# The world models work on VAE latents of 64×64 frames. Two small sets of episodes are built here (or reused
# from `cache/notebook02`): **held-out** clips from the validation split (seeds the world models never trained on)
# for the probes, the rollouts and the timing, and a few **training** clips for the short joint runs of section 3.
# `data.clips.load_clips` turns a built split into dense arrays (frames, depth, moving-object masks, camera poses,
# exact tracks).

# %%
NUM_VAL = 16 if QUICK else 32
NUM_TRAIN = 16 if QUICK else 32
build_dataset("val", NUM_VAL, CACHE, progress=False)
build_dataset("train", NUM_TRAIN, CACHE, progress=False)
val_clips = load_clips(CACHE, "val", count=NUM_VAL, progress=False)
train_clips = load_clips(CACHE, "train", count=NUM_TRAIN, progress=False)
print(f"held-out clips {val_clips.rgb.shape} (N, frames, H, W, 3); training clips {len(train_clips)}")
print("tasks of the held-out clips:", dict(zip(*np.unique(val_clips.tasks, return_counts=True))))

vae = load_vae()
vae_meta = read_header(checkpoint_dir() / "vae")["meta"]
latents = encode_clips(vae, val_clips.rgb[:1])
print(f"one clip -> standardized latents {tuple(latents.shape)} (clip, frames, channels, h, w)")
print(f"the video DiT sees frames 1..8 as 8 x (16/4)^2 = {8 * (16 // 4) ** 2} tokens of 4 x 4 x 4 latent values "
      "plus the I_0 latent at the same place (channel concatenation)")

# %%
shown = val_clips.rgb[:3, ::4].reshape(-1, *val_clips.rgb.shape[2:])  # frames 0, 4, 8 of three clips
recon, recon_psnr = vae_reconstructions(vae, shown)
_, all_psnr = vae_reconstructions(vae, val_clips.rgb.reshape(-1, *val_clips.rgb.shape[2:]))
print(f"VAE reconstruction PSNR: {all_psnr.mean():.2f} dB over the {all_psnr.size} frames here; "
      f"{vae_meta['val_psnr_db']} dB on the {vae_meta['val_frames']} validation frames of its checkpoint")
dual_flow_panel.reconstruction_figure(shown, recon, recon_psnr)

# %% [markdown]
# The VAE is blurry (textures are low-frequency blobs on purpose, docs/design.md §9): its PSNR is roughly the
# ceiling of every rollout below, since every generated frame is a decoded latent.

# %% [markdown]
# ## 2b. What the teachers see: $\mathbf g_0$ and its readout
#
# The geometry flow distils the frozen teacher's tokens $\mathbf g_0 = G(\{\mathbf I_t\})$. The tokens themselves
# are 128 numbers per 16×16-pixel patch, so what they *hold* is shown through the teacher's own heads, which read the
# same final tokens: per-pixel depth, a per-pixel "this moves" probability and the camera pose relative to frame 0.
# Below, both shipped teachers (`checkpoints.loaders.load_teacher("dynamic" | "static")`) on the held-out clip where a block
# moves most, beside the simulator's truth (`eval.teacher_view`, figures by `viz.teacher_panel`). The **dynamic**
# teacher (PAGE-4D stand-in) was trained on every task, the **static** one (VGGT stand-in) on static twins where only
# the camera moves, so it never learnt a motion mask. Then $\mathbf g_0$ itself: each teacher's tokens projected on
# their first three principal axes and drawn as colours, one 4×4 grid per frame.

# %%
from gem4d_lite.checkpoints.loaders import load_teacher
from gem4d_lite.eval.teacher_view import pick_moving_block_clip, teacher_errors, teacher_readout, token_pca
from gem4d_lite.viz import teacher_panel

shown_clip = pick_moving_block_clip(val_clips.moved_objects)
teacher_truth = {"depth": val_clips.depth[shown_clip].astype(np.float64), "moving": val_clips.moving[shown_clip]}
readouts = {flavor: teacher_readout(load_teacher(flavor), val_clips.rgb[shown_clip]) for flavor in ("dynamic", "static")}
print(f'clip {shown_clip}: "{val_clips.instructions[shown_clip]}"; g_0 per teacher: '
      f"{readouts['dynamic']['tokens'].shape} (frames, tokens, channels)")
for flavor, readout in readouts.items():
    grades = teacher_errors(readout, teacher_truth["depth"], teacher_truth["moving"], val_clips.cam0_T_cam[shown_clip])
    print(f"{flavor:8s} depth abs. rel. error {grades['depth_abs_rel']:.3f}, motion-mask IoU {grades['motion_iou']:.2f}, "
          f"camera error {grades['camera_translation_cm']:.2f} cm / {grades['camera_rotation_deg']:.2f} deg (mean over frames 1-8)")
display(teacher_panel.teacher_figure(val_clips.rgb[shown_clip], teacher_truth, readouts))
display(teacher_panel.camera_figure(val_clips.cam0_T_cam[shown_clip], readouts))
teacher_panel.token_figure(token_pca({k: v["tokens"] for k, v in readouts.items()}), grid=4)

# %% [markdown]
# Read it with the numbers above: both teachers get the coarse depth (the patch grid shows: each token writes its
# 16×16 patch through one linear map) and the camera's small orbit; only the dynamic teacher marks the arm and the
# block as moving, blurred over their patches. The static teacher's tokens change mostly from frame to frame as a whole
# (its principal colours drift with time), the dynamic one's vary across the patches of a frame: what a geometry
# flow on them asks of $m_t$ differs accordingly.
#
# ## 3. The joint objective and the gradient decomposition (Eq. 8), live
#
# `train.world_model_job.JointObjective` computes, for one batch, $\mathcal L_{vid}$ (flow matching of the future
# frames' latents) and $m_t$ in one pass of the video DiT, then $\mathcal L_{geo}$ from $m_t$ and the noised,
# masked geometry tokens, with the **same** $t$ as the video flow. `train.analysis.gradient_decomposition` takes three
# autograd passes over the backbone parameters $\theta$ (the video DiT): the gradient of $\mathcal L_{vid}$
# (appearance), the gradient of $\mathcal L_{geo}$ with respect to $m_t$ pushed back through $m_t$ only, times
# $\alpha$ (geometry-induced), and the gradient of the joint $\mathcal L$. Their norms, their cosine and the relative
# error of the sum against the joint gradient are the rows of `train.analysis.short_run`, a short training run
# **from scratch** with the `dep` variant (log-depth tokens as $\mathbf g_0$: no teacher needed), a smaller video DiT
# (4 blocks, width 64) and the shipped VAE.
#
# The widget calls `analysis.decomposition_rows(train_clips, vae, alpha=..., mask_ratio=..., mid_block=..., steps=...)`,
# which returns the rows (the tests call it too); `dual_flow_panel.decomposition_figure` draws them. Each run
# trains from scratch, a few seconds per 20 steps; press *train* after moving the sliders. Things to look at:
#
# - the **geometry-induced norm is exactly 0 at step 0**, whatever $\alpha$: the geometry DiT's output layer starts
#   at zero (adaLN-Zero), so $\mathcal L_{geo}$ does not depend on $m_t$ until that layer has moved;
# - $\alpha = 0$ keeps the branch but gives it no weight: the geometry norm stays 0 (exercise 2);
# - `mid_block` moves $m_t$ deeper: the geometry gradient then reaches more blocks (exercise 1 counts them);
# - the **decomposition error** is float32 round-off (about $10^{-7}$): the joint gradient *is* the sum of the two terms.
#
# What this widget does *not* show is what the loss does to the model: over 20-60 steps from scratch the mask ratio
# and the $m_t$ block barely move $\mathcal L_{geo}$ or the ratio of the two norms, and the geometry norm grows with
# $\alpha$ mostly because it *is* $\alpha$ times a gradient. Notebook **02c** (the loss lab) trains a toy where the
# pixel loss cannot decide the correspondence, long enough for $\alpha$, the mask and the block to change what $m_t$
# knows, and tests the paper's reason for letting the geometry head read only $m_t$.

# %%
import ipywidgets as widgets

WIDGET_STEPS = 20 if QUICK else 30


def show_run(alpha, mask_ratio, mid_block, steps):
    rows = analysis.decomposition_rows(train_clips, vae, alpha=alpha, mask_ratio=mask_ratio, mid_block=mid_block,
                                       steps=steps)
    print(analysis.describe_rows(rows))
    display(dual_flow_panel.decomposition_figure(rows, dual_flow_panel.run_title(alpha, mask_ratio, mid_block, 4, steps)))


controls = dict(
    alpha=widgets.FloatSlider(value=1.0, min=0.0, max=4.0, step=0.25, description="alpha"),
    mask_ratio=widgets.FloatSlider(value=0.25, min=0.0, max=1.0, step=0.05, description="mask ratio"),
    mid_block=widgets.IntSlider(value=2, min=1, max=4, description="m_t after block"),
    steps=widgets.IntSlider(value=WIDGET_STEPS, min=5, max=200, step=5, description="steps"),
)
widgets.interactive(show_run, {"manual": True, "manual_name": "train"}, **controls)

# %% [markdown]
# Without a live kernel the widget does not run, so here is its default call, with the rows it returns:

# %%
rows = analysis.decomposition_rows(train_clips, vae, alpha=1.0, mask_ratio=0.25, mid_block=2, steps=WIDGET_STEPS)
fig = dual_flow_panel.decomposition_figure(rows, dual_flow_panel.run_title(1.0, 0.25, 2, 4, WIDGET_STEPS))
print(f"{'step':>4s} {'L_vid':>7s} {'L_geo':>7s} {'|appearance|':>12s} {'|geometry|':>11s} {'cosine':>7s} {'decomp. error':>13s}")
for r in rows:
    print(f"{r['step']:4d} {r['L_vid']:7.3f} {r['L_geo']:7.3f} {r['appearance_norm']:12.4f} {r['geometry_norm']:11.4f} "
          f"{r['cosine']:+7.3f} {r['decomposition_error']:13.1e}")
assert rows[0]["geometry_norm"] == 0.0  # the zero-initialized output layer of the geometry DiT
assert max(r["decomposition_error"] for r in rows) < 1e-4  # grad L = appearance + geometry-induced
later = [r for r in rows if r["step"] > 0]
print(analysis.describe_rows(rows))
print(f"After step 0 the geometry-induced term is {min(r['geometry_norm'] / r['appearance_norm'] for r in later):.1%} "
      f"to {max(r['geometry_norm'] / r['appearance_norm'] for r in later):.1%} of the appearance term's norm, and the "
      f"cosine between them lies in [{min(r['cosine'] for r in later):+.2f}, {max(r['cosine'] for r in later):+.2f}] "
      "(0: orthogonal pushes, > 0: they help each other, < 0: they compete).")
fig

# %% [markdown]
# ## 4. What do the shipped world models' $m_t$ know? Linear probes
#
# The shipped world models (`tiny_data/checkpoints/world_<variant>_s0`) were trained by the same recipe
# (`studies.recipes.train_world_model`, same clips, same seed; their step counts are printed below): `none`
# ($\alpha = 0$, no geometry branch) and `dynamic` (the geometry flow on the dynamic teacher's tokens). `eval.probes.mid_features` runs each video DiT once on the held-out
# clips, noised to $t = 0.5$ with per-clip seeded noise, and keeps $m_t$ (the output of block 2).
# `eval.probes.probe_report` fits a ridge regression from each $m_t$ token to three per-token quantities of the
# *true* clip (mean inverse depth, the horizontal pixel motion the camera alone would cause from the previous frame,
# the fraction of pixels that move) on half of the held-out clips and reports $R^2$ on the other half.
# $R^2 = 1$: a linear map of $m_t$ recovers the quantity on clips it has not seen; $0$: no better than predicting its
# mean; negative: worse.
#
# A third row is a reference: the same architecture **untrained**. Its blocks start as the identity (adaLN-Zero), so its
# $m_t$ is a random linear embedding of the noisy latent patch and the $I_0$ patch: what a linear probe reads from the
# input tokens themselves.
#
# All numbers are computed here and now, on few clips (quick mode: 16, so 8 probe-test clips); they vary with the
# clips and with the training seed. The sentence under the chart is written from them.

# %%
MODEL_VARIANTS = ("none", "dynamic")  # alpha = 0 first, then the geometry-enhanced model
models = {}
for variant in MODEL_VARIANTS:
    video, config, meta = load_world_model(world_model_stem(variant, 0))
    alpha = 0.0 if config.variant == "none" else config.alpha
    label = f"alpha = {alpha:g} ({variant})"
    models[label] = (video, config)
    val = meta.get("val", {})
    print(f"{label}: {sum(p.numel() for p in video.parameters()) / 1e6:.2f} M parameters, m_t after block "
          f"{config.mid_block} of {config.depth}, flow over "
          f"{'latent changes from I_0 (residual)' if getattr(config, 'residual', False) else 'latents'}, "
          f"{meta.get('steps', '?')} training steps; its checkpoint's own grading on {meta.get('val_clips', '?')} validation clips: "
          f"PSNR {val.get('psnr', float('nan')):.2f} dB (copy-I_0 floor {val.get('copy_first_psnr', float('nan')):.2f})")
NONE_LABEL, GEO_LABEL = list(models)
tokenizer = models[NONE_LABEL][1].tokenizer()

torch.manual_seed(0)
untrained = models[NONE_LABEL][1].build_video().eval()
reports = {"untrained (input tokens)": probe_report(mid_features(untrained, vae, tokenizer, val_clips), val_clips)}
for label, (video, config) in models.items():
    reports[label] = probe_report(mid_features(video, vae, config.tokenizer(), val_clips), val_clips)
for label, report in reports.items():
    print(f"{label:26s}", {k: round(v, 3) for k, v in report.items()})
print("\n" + probe_sentence(reports, NONE_LABEL, GEO_LABEL))
dual_flow_panel.probe_figure(reports)

# %% [markdown]
# How to read it: a higher $R^2$ for the geometry-enhanced model means its $m_t$ holds more of that quantity in a
# linearly readable form, which is what the geometry loss asks of $m_t$ (Eq. 8's second term acts on exactly these
# tokens). It says nothing yet about the samples: the probes can change a lot while the rollouts change very
# little (docs/design.md §9). A difference of a few hundredths on 8 test clips can easily be within what another
# seed or another set of clips would change.
#
# ## 5. Rollouts beside the truth
#
# `eval.competence.generate_clips` samples the 8 future frames of each held-out clip from its true $I_0$ and its
# instruction (Heun, 20 steps), and decodes them with the VAE; each clip's starting noise comes from its own seed, so
# both models get **the same noise per clip** (a paired comparison). `eval.competence.clip_psnr` grades the future
# frames against the truth, beside the **copy-$I_0$ floor**: predicting every future frame as $I_0$. Until a model
# beats that floor, comparing variants means little (docs/design.md §9).

# %%
rollout_clips = val_clips.subset(slice(0, 4 if QUICK else 8))
generated = {label: generate_clips(video, vae, config.tokenizer(), rollout_clips) for label, (video, config) in models.items()}
copy_floor = np.array([clip_psnr(np.repeat(c[:1], len(c), axis=0), c) for c in rollout_clips.rgb])
rollout_psnr = {label: np.array([clip_psnr(g_, c) for g_, c in zip(frames, rollout_clips.rgb)])
                for label, frames in generated.items()}
print(f"{'clip':>4s} {'copy-I_0 floor':>14s} " + " ".join(f"{label:>22s}" for label in generated) + "   instruction")
for i in range(len(rollout_clips)):
    print(f"{i:4d} {copy_floor[i]:14.2f} " + " ".join(f"{rollout_psnr[label][i]:22.2f}" for label in generated)
          + f"   {rollout_clips.instructions[i]}")
print(f"mean {copy_floor.mean():14.2f} " + " ".join(f"{rollout_psnr[label].mean():22.2f}" for label in generated))
for label in generated:
    beats = int((rollout_psnr[label] > copy_floor).sum())
    print(f"{label}: above the copy-I_0 floor on {beats} of {len(rollout_clips)} clips")
dual_flow_panel.rollout_figure(rollout_clips.rgb, generated, rollout_clips.instructions, range(3 if not QUICK else 2),
                               psnr_db=rollout_psnr)

# %% [markdown]
# ### Does the gripper go where it should? The motion, measured without a tracker
#
# PSNR rewards a blurry average, and the LK tracker loses even the TRUE arm (it moves ~24 px in a clip).
# `eval.part_motion.part_errors` asks the plain question instead: follow the gripper (the only magenta part) and the
# block the task moves by their color in each video, the way AIDS grounds them, and measure how far their image
# centroid lands from the TRUE centroid (from the episode's instance masks), averaged over frames 1-8. The follower on
# the true frames is its own ceiling (about 0 px); holding the frame-0 centroid still is the zero-motion floor. A
# model whose gripper error is well below the floor has learned where the arm goes; one at the floor has not.
# The path progress says how far along its true path a part got by the last frame (its displacement from frame 0
# projected on the true one, over the true one's length): 0 for standing still, 1 for arriving. And since a block only
# moves once the gripper is there, `closest_approach_px` asks how close the followed gripper ever comes to the
# followed block (about 4 px on the true frames).

# %%
from gem4d_lite.eval.part_motion import closest_approach_px, part_errors
from gem4d_lite.world.dataset import open_dataset

val_episodes = open_dataset(CACHE, "val")
rows = {"true frames (ceiling)": [], "zero motion (floor)": [], **{label: [] for label in generated}}
for i in range(len(rollout_clips)):
    episode = val_episodes[i]
    assert episode.seed == rollout_clips.seeds[i]  # the same held-out clip
    rows["true frames (ceiling)"].append(part_errors(episode.rgb, episode))
    rows["zero motion (floor)"].append(part_errors(None, episode))
    for label, frames in generated.items():
        rows[label].append(part_errors(frames[i], episode))
for part in ("gripper", "object"):
    print(f"{part}: mean centroid error over frames 1-8 (px), the share of frames where it was found, "
          "and the median path progress")
    for name, per_clip in rows.items():
        errors = [r[part]["error_px"] for r in per_clip if part in r]
        found = [r[part]["found"] for r in per_clip if part in r]
        progress = [r[part]["progress"] for r in per_clip if part in r]
        print(f"  {name:>32s}: {np.nanmean(errors):5.1f} px, found {np.mean(found):4.0%}, "
              f"progress {np.nanmedian(progress):5.2f}  ({len(errors)} clips)")
videos = {"true frames (ceiling)": rollout_clips.rgb, "zero motion (floor)": None, **generated}
print("the gripper's closest approach to the block it should move (px, median over the clips that move one)")
for name, frames in videos.items():
    gaps = np.array([closest_approach_px(None if frames is None else frames[i], val_episodes[i])
                     for i in range(len(rollout_clips))])
    gaps = gaps[np.isfinite(gaps)]  # reaches move no block
    print(f"  {name:>32s}: " + (f"{np.median(gaps):5.1f} px  ({len(gaps)} clips)" if len(gaps) else "no clip moves a block"))

# %% [markdown]
# The same measurement on 128 validation clips and every shipped seed is in `results/motion_by_part.md`
# (`gem4d-lite eval --motion`), with the LK tracking split by part beside it and the path progress by task. At the
# shipped guidance scale the gripper gets 0.93-0.94 of its way (the VAE's reconstruction: 0.98); the block gets 0.67
# of its way over all clips: 0.88-0.92 in the bin drops, 0.50-0.57 in the slides, 0.58-0.59 in the lifts.
#
# The block moves because of the loss. It covers about 4 of the 256 latent cells of a frame, so in the plain mean of
# $\mathcal L^{vid}_{FM}$ its motion weighs under 2 %, next to the camera's orbit over the textured table, and the
# models trained on that plain mean (with the earlier 3000-step recipe, `results/motion_object_weight.md`) moved it
# only when they carried it to the bin (path progress 0.10 over all clips, 0.04 in the lifts). The shipped
# recipe's `WorldModelConfig(object_weight=20)` weights each latent cell's squared velocity error by $1 + 20\,c$,
# $c$ the fraction of its pixels showing a moved object now or in $I_0$ (`train.world_model_job.object_weights`,
# from the simulator's masks at training time only; the sampler never sees them). It costs scene: with the 3000-step recipe, 0.4 dB of validation PSNR and a scene tracking that only
# just cleared zero motion (0.45 against 0.43; the shipped models, trained longer, track the scene at 0.47). The cell
# below shows the weights of one lift.

# %%
import matplotlib.pyplot as plt

from gem4d_lite.train.world_model_job import object_weights

lift = int(np.flatnonzero(train_clips.tasks == "pick_up_block")[0])
weights = object_weights(train_clips.moved_objects[lift : lift + 1], latent_size=16, weight=20.0)[0, :, 0]
fig, axes = plt.subplots(2, 4, figsize=(10, 5))
for f, ax in enumerate(axes.flat):
    ax.imshow(train_clips.rgb[lift, f + 1])
    moved = np.ma.masked_equal(weights[f].numpy(), 1.0)  # the table's cells (weight 1) stay clear
    overlay = ax.imshow(moved, cmap="viridis", alpha=0.5, vmin=1, vmax=21, extent=(-0.5, 63.5, 63.5, -0.5))
    ax.set_title(f"frame {f + 1}: weights up to {weights[f].max():.0f}", fontsize=8)
    ax.axis("off")
fig.colorbar(overlay, ax=axes, shrink=0.8, label="weight of a latent cell's squared error (1 = plain)")
fig.suptitle(f'object weights of L_vid, "{train_clips.instructions[lift]}" (clear: 1; a cell full of block: 21)')
plt.show()
print(f"share of the loss weight on moved-object cells in this clip: "
      f"{((weights - 1).sum() / weights.sum()).item():.0%}")

# %% [markdown]
# Four clips (eight in full mode) are far too few to rank models (docs/design.md §9: differences of a tenth of a dB need dozens of clips
# and several seeds per arm, paired per clip); this is a look, not a table. Frame 0 of every row is the true $I_0$.
#
# ## 6. The geometry branch costs nothing at inference, measured
#
# A `JointObjective` for the `dynamic` configuration owns the video DiT **and** the geometry DiT (its tokens are the
# teacher's, 128 channels). The shipped video weights go into `objective.video`; the geometry DiT stays untrained (its
# weights do not matter here, since nothing at inference calls it). `models.world_model.rollout` receives the video DiT
# alone, so the branch cannot run at inference by construction. Below: the same rollouts, timed, with the branch
# attached and after `objective.geometry = None`, from the same noise (`rollout_noise`), and the frames compared bit for
# bit. For contrast, one training step's forward and backward pass with and without $\mathcal L_{geo}$: that is where the
# branch costs something.

# %%
geo_video, geo_config = models[GEO_LABEL]
objective = JointObjective(replace(geo_config, variant="dynamic"), geo_dim=TeacherConfig().hidden)
objective.video.load_state_dict(geo_video.state_dict())
objective.eval()
cost_clips = val_clips.subset(slice(0, 2 if QUICK else 4))
first_images = to_model_images(cost_clips.rgb[:, 0])
instruction_ids = geo_config.tokenizer().encode(list(cost_clips.instructions))
cost_noise = rollout_noise(list(range(len(cost_clips))), objective.video)
repeats = 1 if QUICK else 2  # quick mode (the tests): one timing, a smoke test of the cell


def run_rollout():
    return rollout(objective.video, vae, first_images, instruction_ids, cost_noise)


# one training step, with and without the geometry loss (random g_0 of the right shape: only the cost matters here)
cost_latents = encode_clips(vae, cost_clips.rgb)
gen = torch.Generator().manual_seed(0)
step_batch = {"latents": cost_latents[:, 1:], "first": cost_latents[:, 0], "ids": instruction_ids,
              "t": sample_times(len(cost_clips), gen), "noise": torch.randn(cost_latents[:, 1:].shape, generator=gen),
              "g0": torch.randn(len(cost_clips), objective.video.num_tokens, TeacherConfig().hidden, generator=gen)}
step_batch["g_noise"] = torch.randn(step_batch["g0"].shape, generator=gen)
step_batch["mask_scores"] = torch.rand(step_batch["g0"].shape[:2], generator=gen)
t_joint, _ = best_time(lambda: objective(step_batch)[0].backward(), repeats)
t_video, _ = best_time(lambda: objective.video_loss(step_batch)[0].backward(), repeats)
objective.zero_grad(set_to_none=True)

video_params = sum(p.numel() for p in objective.video.parameters())
branch_params = sum(p.numel() for p in objective.geometry.parameters())
t_with, frames_with = best_time(run_rollout, repeats)
objective.geometry = None  # throw the branch away
t_without, frames_without = best_time(run_rollout, repeats)
identical = torch.equal(frames_with, frames_without)
print(f"parameters: video DiT {video_params / 1e6:.2f} M, geometry branch {branch_params / 1e6:.2f} M (training only)")
print(f"rollout of {len(cost_clips)} clips (Heun, 20 steps = 40 video DiT passes): {t_with:.3f} s with the branch "
      f"attached, {t_without:.3f} s without; ratio {t_with / t_without:.2f} (the same computation: any difference "
      "is timing noise); "
      f"frames bit-identical: {identical}")
print(f"one training step (forward + backward, batch {len(cost_clips)}): {t_joint:.3f} s with L_geo, {t_video:.3f} s "
      f"with L_vid alone; ratio {t_joint / t_video:.2f}")
assert identical


# %% [markdown]
# ## 7. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb02`: the check computes the reference with the package, says *not solved yet* for a
# blank stub, *not right yet* with a hint for a wrong answer, and explains the result once it is right. Model answers
# are in `gem4d_lite/solutions/nb02.py`; look there only after trying.
#
# **Exercise 0: the time convention.** On the path $x_t = (1 - t)x + t\varepsilon$ with $v^* = \varepsilon - x$, write the
# clean sample $x$ and the noise $\varepsilon$ as functions of $x_t$, $v^*$ and $t$ (this is what one Euler step of
# size $-t$ does with a perfect velocity).

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb02 as checks


def exercise_0(x_t: torch.Tensor, v: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """x_t, v: (B, 2); t: (B,). Return (x_data, noise), (B, 2) each."""
    raise NotImplementedError


# %%
attempt(checks.check_time_convention, exercise_0);

# %% [markdown]
# **Exercise 1: Eq. 8 by hand.** `analysis.warmed_objective` gives the joint objective of section 3 after 10
# training steps (so the geometry DiT's output layer has moved) and one batch. With `torch.autograd.grad`, compute the
# geometry-induced gradient $\alpha\,\frac{\partial\mathcal L_{geo}}{\partial m_t}\frac{\partial m_t}{\partial\theta}$ of every
# video DiT parameter **through $m_t$ only**: first the gradient of $\mathcal L_{geo}$ with respect to $m_t$
# (`objective.video_loss(batch)` returns $(\mathcal L_{vid}, m_t)$, `objective.geometry_loss(batch, m_t)` returns
# $\mathcal L_{geo}$), then push it back through $m_t$ with `grad_outputs`. The check compares it with joint minus
# appearance gradient. Then say which DiT blocks (1-indexed) receive a non-zero geometry-induced gradient when $m_t$ is
# the output of block `mid_block` of `depth`.

# %%
ex_objective, ex_batch = analysis.warmed_objective(train_clips, vae, alpha=1.0, mid_block=2, steps=10)


def exercise_1(objective, batch: dict) -> dict:
    """Return {parameter name: geometry-induced gradient} for objective.video's parameters (zeros where it does not reach)."""
    raise NotImplementedError


def exercise_1_blocks(mid_block: int, depth: int) -> list:
    """Return the 1-indexed DiT blocks that L_geo's gradient reaches."""
    raise NotImplementedError


# %%
attempt(checks.check_geometry_gradient, exercise_1, exercise_1_blocks, objective=ex_objective, batch=ex_batch);

# %% [markdown]
# **Exercise 2: $\alpha = 0$.** Predict the geometry-induced gradient norm at every recorded step of a short run with
# $\alpha = 0$ (the branch is still there, with no weight), and whether the geometry DiT learns anything at all
# (does its zero-initialized output layer move?). The check runs 10 steps at $\alpha = 0$ and looks.

# %%
def exercise_2() -> dict:
    """Return {"geometry_norm": float, "geometry_dit_learns": bool}."""
    raise NotImplementedError


# %%
attempt(checks.check_alpha_zero, exercise_2, clips=train_clips, vae=vae);

# %% [markdown]
# **Exercise 3: the mask.** `GeometryDiT.mask_tokens` replaces `round(ratio * N)` of the $N$ noised geometry tokens by a
# learned mask token. What is the smallest ratio on the grid $0, 0.05, \dots, 1$ at which the geometry DiT's predicted
# velocity no longer depends on $\mathbf g_t$ at all, so that it must come from $m_t$ and $t$ alone? And how many tokens
# stay visible at 0.95? (The loss still depends on $\mathbf g_0$ through the target $v^*$.)

# %%
def exercise_3(num_tokens: int) -> dict:
    """Return {"smallest_blind_ratio": float, "visible_at_0.95": int} for N = num_tokens geometry tokens."""
    raise NotImplementedError


# %%
attempt(checks.check_mask, exercise_3, objective=ex_objective, batch=ex_batch);

# %% [markdown]
# ## What to take away
#
# - Flow matching regresses the constant velocity $\varepsilon - x$ of straight paths; the learned field is their
#   average, and an ODE solver from $t = 1$ to $0$ turns noise into samples (Heun buys accuracy per step with two
#   velocity evaluations).
# - GEM-4D adds a second flow, over geometry tokens, whose only view of the scene is the video backbone's $m_t$. The
#   backbone gradient is *exactly* the appearance term plus $\alpha$ times the term that arrives through $m_t$ (the
#   decomposition error above is round-off), and only the blocks up to $m_t$ receive the second term.
# - Whether that makes $m_t$ more geometric, and whether that shows in the samples, is measured above on a handful of
#   clips; read the computed sentences, not a claim from the paper. The branch's cost is a training cost only: the
#   rollouts are bit-identical without it.
