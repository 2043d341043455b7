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
# # 02c · The loss lab: what $\alpha$, the mask and the $m_t$ block do to the learned correspondence
#
# **What you will see.** A toy where the pixel loss *cannot* decide the correspondence and the geometry flow can,
# trained from scratch in about 30 s per setting. Three controls of GEM-4D's joint objective (the weight $\alpha$ of
# $\mathcal L_{geo}$, the mask ratio of the geometry tokens, the block whose output is $m_t$) and one control the paper
# argues against (letting the geometry head read the noisy frames or the pixels besides $m_t$), each measured by what
# the backbone's $m_t$ knows about where every pixel goes: a **tracking error** in pixels, the tracks drawn against the
# truth, linear-probe $R^2$, and the geometry-induced gradient that reaches the backbone. A cached sweep makes the widget
# answer at once; a button trains the chosen setting live.
#
# **Paper section.** GEM-4D, Sec. 3.1.1 (pixel losses cannot enforce correspondences), Sec. 3.2 (*Correspondence
# Distillation via Geometry Flow*: the geometry DiT's only scene input is $m_t$; $\mathcal L = \mathcal L^{vid}_{FM} +
# \alpha\,\mathcal L^{geo}_{FM}$, Eq. 7, and the backbone gradient's geometry-induced term, Eq. 8).
#
# **The toy** (`gem4d_lite.eval.loss_lab`). Notebook 01's aperture pair: a striped floor moves `shift` m per frame along
# world x (configuration **B**, the physics), stripes at a random angle. Only the motion *across* the stripes changes
# pixels, so configuration **A**, moving across the stripes only, renders the very same frames: a model trained on
# pixels alone has no reason to prefer B's correspondence over A's. The "teacher" knows B: $\mathbf g_0$ holds, per
# token (future frame $f$, 16×16-pixel patch), the mean pixel displacement from frame 0 to $f$ of B's exact tracks that
# start in that patch. The model is a small copy of the world model's layout: a 4-block transformer backbone over the
# noisy future frames' patch tokens, each concatenated with frame 0's patch; a video head on the last block (flow
# matching on the frames' change from frame 0); a 2-block geometry head that predicts the velocity of the noised,
# masked $\mathbf g_t$ from $m_t$, with the same $t$.
#
# **What is measured.** After training, $m_t$ of held-out clips (noised to $t = 0.5$) goes through a ridge probe fitted
# on the training clips to each token's displacement. The probe's tracks (frame-0 pixel + its patch's predicted
# displacement) are graded against B's true tracks: the *tracking error*. Two reference errors bound it: **zero motion**
# (every point stays put) and **pixel-equivalent** (A's tracks: right about everything the pixels show, wrong about the
# hidden along-stripe part). The best any per-patch answer can do is the *patch oracle* (each patch's true mean).
#
# Set `GEM4D_LITE_QUICK=1` for the tests: fewer clips and a 40-step live run; the cached sweep is the same.

# %%
# %matplotlib inline
import os
from dataclasses import replace

import numpy as np
import torch
from IPython.display import display

from gem4d_lite.eval.loss_lab import LabConfig, make_lab_data, run_setting
from gem4d_lite.studies import loss_lab_sweep as sweep
from gem4d_lite.viz import loss_lab_panel

QUICK = os.environ.get("GEM4D_LITE_QUICK", "0") == "1"
torch.set_num_threads(1)  # the sweep ran on one thread; the live runs match it
cache = sweep.load()
meta = cache["meta"]
print("quick mode" if QUICK else "full mode", f"| {len(cache['settings'])} cached settings from `{meta['command']}`")

# %% [markdown]
# ## 1. The clips: the same frames, two correspondences
#
# `make_lab_data` renders the clips (4 frames of 64×64, 400 exact tracks each); the sweep used 96 training and 32 test
# clips. Below, two test clips: frame 0 with B's true paths (teal) and A's pixel-equivalent paths (dotted white).

# %%
num_train, num_test = (24, 8) if QUICK else (meta["num_train"], meta["num_test"])
train = make_lab_data(num_train, meta["train_seed"])
test = make_lab_data(num_test, meta["test_seed"])
shown = slice(0, meta["shown_clips"])
stride = meta["track_stride"]
first_frames = test.frames[shown, 0]
true_shown, pixel_shown = test.tracks[shown][:, :, ::stride], test.tracks_a[shown][:, :, ::stride]
visible_shown = test.visible[shown][:, :, ::stride]
gap = np.linalg.norm(test.tracks[:, -1] - test.tracks_a[:, -1], axis=-1)[test.visible[:, -1]]
print(f"train {train.frames.shape}, test {test.frames.shape} (clips, frames, H, W); shift "
      f"{test.shift.min():.3f}-{test.shift.max():.3f} m per frame, stripes at {test.angle_deg.min():.0f}-"
      f"{test.angle_deg.max():.0f} deg; A and B differ by {gap.mean():.2f} px at the last frame (mean)")
loss_lab_panel.tracks_figure(first_frames, true_shown, pixel_shown, {}, visible_shown,
                             title="B (teal) and A (dotted) render the same frames")

# %% [markdown]
# ## 2. The cached sweep
#
# `python -m gem4d_lite.studies.loss_lab_sweep` trained each setting once, 300 steps from scratch on the same clips and
# the same seed: $\alpha \in \{0, 1, 4\}$ × mask ratio $\in \{0, 0.5, 1\}$ × $m_t$ after block $\{1, 2, 4\}$, the two
# controls at mask ratios 0.5 and 1, and a second seed of $\alpha = 0$ and $\alpha = 1$ (the spread one seed gives). Its file,
# `notebooks/data/loss_lab_sweep.json`, is what the widget reads.

# %%
key_of = lambda **kw: sweep.key(kw)
get = lambda **kw: cache["settings"][key_of(**{"alpha": 1.0, "mask_ratio": 0.5, "mid_block": 2,
                                              "geometry_reads": "m_t", "seed": 0, **kw})]
print(f"{'setting':44s} {'tracking':>9s} {'R2 all':>7s} {'R2 across':>9s} {'R2 along':>8s} {'|geo grad|':>10s}")
for label, kw in [("alpha 0 (pixel loss only)", {"alpha": 0.0}), ("alpha 0, seed 1", {"alpha": 0.0, "seed": 1}),
                  ("alpha 1 (default: mask 0.5, block 2)", {}), ("alpha 1, seed 1", {"seed": 1}),
                  ("alpha 4", {"alpha": 4.0}), ("alpha 1, mask 0", {"mask_ratio": 0.0}),
                  ("alpha 1, mask 1", {"mask_ratio": 1.0}), ("alpha 1, m_t after block 1", {"mid_block": 1}),
                  ("alpha 1, m_t after block 4", {"mid_block": 4}),
                  ("control: head reads m_t + noisy frames", {"geometry_reads": "m_t + noisy frames"}),
                  ("control: head reads m_t + clean pixels", {"geometry_reads": "m_t + pixels"}),
                  ("alpha 1, mask 1, head reads m_t only", {"mask_ratio": 1.0}),
                  ("control, mask 1: + noisy frames", {"mask_ratio": 1.0, "geometry_reads": "m_t + noisy frames"}),
                  ("control, mask 1: + clean pixels", {"mask_ratio": 1.0, "geometry_reads": "m_t + pixels"})]:
    r = get(**kw)
    print(f"{label:44s} {r['tracking_error_px']:7.2f}px {r['probe_r2']:7.2f} {r['probe_r2_across']:9.2f} "
          f"{r['probe_r2_along']:8.2f} {r['geometry_gradient_late']:10.3f}")
base = get(alpha=0.0)
print(f"references: zero motion {base['zero_motion_error_px']:.2f} px, pixel-equivalent A "
      f"{base['pixel_equivalent_error_px']:.2f} px, patch oracle {base['patch_oracle_error_px']:.2f} px")
loss_lab_panel.sweep_figure(cache, key_of)

# %% [markdown]
# ## 3. The widget
#
# Pick a setting: the cached result shows at once (numbers, the probe's tracks on two test clips against the truth, and
# the backbone's two gradient norms during training). A combination outside the sweep says so; **train live** runs it
# from scratch here (about 30 s on one core), on the same clips and seed as the sweep.

# %%
import ipywidgets as widgets

live_results = {}


def describe(result: dict) -> str:
    return (f"tracking error {result['tracking_error_px']:.2f} px (zero motion {result['zero_motion_error_px']:.2f}, "
            f"pixel-equivalent {result['pixel_equivalent_error_px']:.2f}, patch oracle "
            f"{result['patch_oracle_error_px']:.2f}); probe R2 {result['probe_r2']:.2f} (across the stripes "
            f"{result['probe_r2_across']:.2f}, along them {result['probe_r2_along']:.2f}); geometry-induced gradient "
            f"{result['geometry_gradient_late']:.3f} against appearance {result['appearance_gradient_late']:.3f} "
            f"(mean over the second half of training); {result['seconds']:.0f} s to train")


def show_result(result: dict, label: str) -> None:
    print(label + ":\n" + describe(result))
    predicted = np.asarray(result["shown_tracks"]) if "shown_tracks" in result else \
        np.asarray(result["predicted_tracks"])[shown, :, ::stride]
    display(loss_lab_panel.tracks_figure(first_frames, true_shown, pixel_shown, {"this setting": predicted},
                                         visible_shown, title=label))
    display(loss_lab_panel.gradient_figure(result["rows"]))


def chosen_config(alpha, mask_ratio, mid_block, geometry_reads, seed) -> LabConfig:
    return LabConfig(alpha=alpha, mask_ratio=mask_ratio, mid_block=mid_block, geometry_reads=geometry_reads, seed=seed)


def show_setting(alpha, mask_ratio, mid_block, geometry_reads, seed):
    config = chosen_config(alpha, mask_ratio, mid_block, geometry_reads, seed)
    found = live_results.get(sweep.key(config)) or sweep.lookup(cache, config)
    if found is None:
        print(f"{sweep.key(config)} is not in the cached sweep: press 'train live'")
    else:
        show_result(found, sweep.key(config) + (" (trained live)" if sweep.key(config) in live_results else " (cached)"))


controls = dict(
    alpha=widgets.SelectionSlider(options=[0.0, 0.5, 1.0, 2.0, 4.0], value=1.0, description="alpha"),
    mask_ratio=widgets.SelectionSlider(options=[0.0, 0.25, 0.5, 0.75, 1.0], value=0.5, description="mask ratio"),
    mid_block=widgets.SelectionSlider(options=[1, 2, 3, 4], value=2, description="m_t block"),
    geometry_reads=widgets.Dropdown(options=["m_t", "m_t + noisy frames", "m_t + pixels"], value="m_t",
                                    description="head reads"),
    seed=widgets.Dropdown(options=[0, 1], value=0, description="seed"),
)
output = widgets.interactive_output(show_setting, controls)
button = widgets.Button(description="train live (~30 s)")
status = widgets.Output()


def train_live(_):
    config = chosen_config(**{k: c.value for k, c in controls.items()})
    with status:
        status.clear_output()
        print(f"training {sweep.key(config)} ...")
        live_results[sweep.key(config)] = run_setting(config, train, test)
        print("done")
    controls["seed"].value = 1 - config.seed  # redraw: toggle a control and back
    controls["seed"].value = config.seed


button.on_click(train_live)
display(widgets.VBox([widgets.HBox(list(controls.values())[:3]), widgets.HBox([*list(controls.values())[3:], button]),
                      status, output]))

# %% [markdown]
# Without a live kernel the widget does not redraw, so here are three cached settings as plain figures: the pixel loss
# alone, the default geometry flow, and the control where the head also reads the clean pixels.

# %%
for kw, label in [({"alpha": 0.0}, "alpha 0: the pixel loss alone"), ({}, "alpha 1, mask 0.5, m_t after block 2"),
                  ({"geometry_reads": "m_t + pixels"}, "control: the head also reads the clean pixels")]:
    result = get(**kw)
    predicted = np.asarray(result["shown_tracks"])
    print(label + ": " + describe(result))
    display(loss_lab_panel.tracks_figure(first_frames, true_shown, pixel_shown, {label: predicted}, visible_shown,
                                         title=label))

# %% [markdown]
# ## 4. One setting, trained here and now
#
# The default setting, trained live from scratch (full mode: the sweep's clips and steps, so the numbers should match
# the cached ones up to floating-point summation order; quick mode: 40 steps on 24 clips, a smoke test that says
# nothing about the effect).

# %%
live_config = LabConfig(steps=40) if QUICK else LabConfig()
live = run_setting(live_config, train, test)
cached = get()
print(f"live: {describe(live)}")
print(f"cached: tracking error {cached['tracking_error_px']:.2f} px, probe R2 along {cached['probe_r2_along']:.2f}")
if not QUICK:
    print(f"live - cached tracking error: {live['tracking_error_px'] - cached['tracking_error_px']:+.3f} px")
loss_lab_panel.gradient_figure(live["rows"], title=f"live run, {live_config.steps} steps")

# %% [markdown]
# ## 5. What the sweep shows, computed from the cache

# %%
def line(kw_a: dict, kw_b: dict, what: str) -> str:
    a, b = get(**kw_a), get(**kw_b)
    return (f"- {what}: tracking error {a['tracking_error_px']:.2f} -> {b['tracking_error_px']:.2f} px, probe R2 along the "
            f"stripes {a['probe_r2_along']:.2f} -> {b['probe_r2_along']:.2f}, across {a['probe_r2_across']:.2f} -> "
            f"{b['probe_r2_across']:.2f}.")


seed_spread = abs(get(seed=1)["tracking_error_px"] - get()["tracking_error_px"])
seed_spread_0 = abs(get(alpha=0.0, seed=1)["tracking_error_px"] - get(alpha=0.0)["tracking_error_px"])
mask_zero = [get(alpha=0.0, mask_ratio=m)["tracking_error_px"] for m in (0.0, 0.5, 1.0)]
lines = [line({"alpha": 0.0}, {}, "alpha 0 -> 1 (mask 0.5, block 2)"),
         line({}, {"alpha": 4.0}, "alpha 1 -> 4"),
         line({"mask_ratio": 0.0}, {"mask_ratio": 1.0}, "mask ratio 0 -> 1 (alpha 1)"),
         line({"mid_block": 1}, {"mid_block": 4}, "m_t after block 1 -> 4 (alpha 1, mask 0.5)"),
         line({"mid_block": 1, "mask_ratio": 1.0}, {"mid_block": 2, "mask_ratio": 1.0}, "m_t after block 1 -> 2 (alpha 1, mask 1)"),
         line({"mid_block": 2, "mask_ratio": 1.0}, {"mid_block": 4, "mask_ratio": 1.0}, "m_t after block 2 -> 4 (alpha 1, mask 1)"),
         line({}, {"geometry_reads": "m_t + noisy frames"}, "head reads m_t only -> also the noisy frames"),
         line({}, {"geometry_reads": "m_t + pixels"}, "head reads m_t only -> also the clean pixels"),
         f"- One seed's spread: the second seed moves the tracking error by {seed_spread:.2f} px at alpha 1 and "
         f"{seed_spread_0:.2f} px at alpha 0; read differences smaller than that as noise.",
         f"- At alpha 0 the mask ratio changes nothing: {', '.join(f'{e:.3f}' for e in mask_zero)} px for masks 0, "
         "0.5, 1 (the geometry head gets no gradient, and the backbone's training is the same run)."]
for mask in (0.5, 1.0):
    runs = {r: get(mask_ratio=mask, geometry_reads=r) for r in ("m_t", "m_t + noisy frames", "m_t + pixels")}
    geo = {r: v["geometry_gradient_late"] for r, v in runs.items()}
    worst = min(geo["m_t + noisy frames"], geo["m_t + pixels"]) / geo["m_t"]
    verdict = ("it collapses (below a third of m_t-only)" if worst < 1 / 3 else
               "it shrinks, but does not collapse" if worst < 0.9 else "it does not shrink")
    lines.append(
        f"- Control at mask {mask:g}: geometry-induced gradient into the backbone (second half of training) "
        f"{geo['m_t']:.3f} when the head reads only m_t, {geo['m_t + noisy frames']:.3f} with the noisy frames, "
        f"{geo['m_t + pixels']:.3f} with the clean pixels: {verdict}; tracking error from m_t "
        f"{runs['m_t']['tracking_error_px']:.2f} / {runs['m_t + noisy frames']['tracking_error_px']:.2f} / "
        f"{runs['m_t + pixels']['tracking_error_px']:.2f} px.")
from IPython.display import Markdown
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## 6. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb02c`: *not solved yet* for a blank stub, *not right yet* with a hint for a wrong answer,
# and the result once it is right. Model answers are in `gem4d_lite/solutions/nb02c.py`; look there only after trying.
#
# **Exercise 1: tracks from a per-patch displacement.** The lab turns the probe's per-token displacement into tracks:
# each track starts at its frame-0 pixel and moves with the displacement predicted for the patch it starts in. Given
# `tracks0` (P, 2) px, `patch` (P,) the patch index of each track and `displacement` (F - 1, n, 2) px, return the
# predicted tracks (F, P, 2). The check compares your tracks with the lab's on the test clips' *true* patch
# displacements (which must give the patch oracle's error).

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb02c as checks


def exercise_1(tracks0: np.ndarray, patch: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Return predicted tracks (F, P, 2) px: frame 0 is tracks0, frame f adds displacement[f - 1, patch]."""
    raise NotImplementedError


# %%
attempt(checks.check_tracks_from_patches, exercise_1, data=test);

# %% [markdown]
# **Exercise 2: the probe.** Write the ridge probe: weights $W$ ((h + 1) × k) minimizing
# $\|[X, 1]W - Y\|^2 + \lambda M \|W\|^2$ for features $X$ (M × h) and targets $Y$ (M × k), with a column of ones for
# the intercept (penalized too, as in the lab). The check fits it on $m_t$-like random features and compares the
# predictions with `loss_lab.ridge_probe`.

# %%
def exercise_2(x: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    """x: (M, h), y: (M, k). Return W: (h + 1, k) so that [x, 1] @ W predicts y."""
    raise NotImplementedError


# %%
attempt(checks.check_ridge_probe, exercise_2);

# %% [markdown]
# ## What to take away
#
# - In this toy the pixel loss is blind to the along-stripe motion by construction, and section 5's sentences say, from
#   the cached numbers, how much the geometry flow on $m_t$ changes what $m_t$ holds about it, and how $\alpha$, the
#   mask and the $m_t$ block move that.
# - The probe measures what is *linearly readable* from $m_t$: a backbone can hold information in a form a linear
#   probe misses, so a small $R^2$ is a lower bound on what $m_t$ knows, not a proof that it knows nothing.
# - One seed per setting, 300 steps, 96 clips: differences below the seed spread printed above are not effects.
