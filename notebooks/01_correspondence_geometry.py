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
# # 01 · Correspondence geometry: where does a pixel go?
#
# **What you will see.** A real episode of the toy world, one of its exact point tracks, and the
# paper's correspondence equation (Eq. 1) evaluated on it step by step until it lands on the true
# pixel to about $10^{-6}$ px (float32 rounding). Widgets let you switch camera rotation, camera translation
# and object motion on and off and watch where each one moves the pixel. Then three rendered
# counter-examples show the paper's first lesson: **two different scenes can give the same video**,
# so a loss on pixels alone cannot tell which correspondences are right.
#
# **Paper section.** GEM-4D, Sec. 3.1.1 *"What Governs Inter-Frame Correspondence"*, Eq. 1 and its
# two insights:
#
# 1. pixel-level reconstruction losses cannot enforce correspondences (the map from
#    $(\mathbf D, \mathbf R, \mathbf T, \Delta\mathbf X)$ to pixels is many-to-one);
# 2. a representation that knows $(\mathbf D, \mathbf R, \mathbf T, \Delta\mathbf X)$ necessarily
#    produces correct correspondences, since Eq. 1 leaves no freedom.
#
# **Lite substitutes.** The paper reasons about real robot videos; here the scenes come from
# `gem4d_lite.world` (a procedural tabletop rendered by ray casting), whose tracks are *exact*:
# surface points carried by their object's pose and projected. Everything below is computed by the
# package (`gem4d_lite.geometry.correspondence`, `gem4d_lite.world.ambiguity`,
# `gem4d_lite.viz.correspondence_panel`); the notebook only calls and explains.
#
# Set `GEM4D_LITE_QUICK=1` to run a shorter episode (the tests do).

# %%
# %matplotlib inline
import os
import tempfile
from pathlib import Path

import numpy as np
from IPython.display import display

from gem4d_lite.viz.correspondence_panel import (
    ambiguity_figure, eq1_figure, eq1_steps, eq1_terms, pick_moving_point, pick_static_point,
)
from gem4d_lite.viz.plots import frame_strip
from gem4d_lite.world import ambiguity
from gem4d_lite.world.episode import WorldConfig, make_episode

QUICK = os.environ.get("GEM4D_LITE_QUICK", "0") == "1"
OUT = Path(tempfile.gettempdir()) / "gem4d_lite_notebooks"
OUT.mkdir(parents=True, exist_ok=True)
np.set_printoptions(precision=4, suppress=True)
print("quick mode" if QUICK else "full mode", "| files go to", OUT)

# %% [markdown]
# ## 1. A real episode
#
# `make_episode` plans a scripted expert, runs it in the kinematic simulator, moves the camera on
# a slow orbit and renders every frame. Besides RGB it returns the exact z-depth, the camera poses
# `world_T_cam`, and the tracks: pixels `(F, P, 2)`, their world points `(F, P, 3)` and visibility.
# Colored dots are the visible track points.

# %%
config = WorldConfig(num_frames=5 if QUICK else 9, num_tracks=128 if QUICK else 256)
episode = make_episode("slide_block_to_target", seed=1, config=config)
print(episode.instruction, "|", episode.rgb.shape, "frames", "| K =\n", episode.K)
frame_strip(episode)

# %% [markdown]
# ## 2. Eq. 1, term by term, on one real track
#
# $$
# \mathbf p_{t+1} \sim \mathbf K\big[\,\mathbf R_{t\to t+1}\, \mathbf D(\mathbf p_t)\, \mathbf K^{-1}\tilde{\mathbf p}_t
# \;+\; \mathbf T_{t\to t+1} \;+\; \Delta\mathbf X_t\,\big]
# $$
#
# Read it from the inside out:
#
# | step | what it is | units |
# |---|---|---|
# | $\tilde{\mathbf p}_t = (u, v, 1)$ | the pixel in homogeneous coordinates | px |
# | $\mathbf K^{-1}\tilde{\mathbf p}_t$ | its viewing ray in camera $t$, scaled to $z = 1$ | – |
# | $\mathbf D\,\mathbf K^{-1}\tilde{\mathbf p}_t$ | the 3D point in camera $t$ ($\mathbf D$ = z-depth) | m |
# | $\mathbf R(\cdot) + \mathbf T$ | the same point in camera $t{+}1$ *if it did not move*; $(\mathbf R, \mathbf T)$ is `cam1_T_cam0` | m |
# | $+\,\Delta\mathbf X$ | the point's own motion (scene flow), in camera $t{+}1$'s axes | m |
# | $\mathbf K(\cdot)$, then divide by the 3rd coordinate | back to pixels (the $\sim$) | px |
#
# We take the track point that moves most in the world (so that $\Delta\mathbf X \neq 0$).
# `eq1_steps` keeps every intermediate value; the residual is the distance to the stored track.

# %%
point, t = pick_moving_point(episode)
steps = eq1_steps(episode, point, t)
print(f"track {point} on '{episode.track_owner[point]}', frames {t} -> {t + 1}\n")
print("p_t                   ", steps["pixel_t"], "px")
print("p~_t = (u, v, 1)      ", steps["homogeneous"])
print("K^-1 p~_t  (ray, z=1) ", steps["ray"])
print("D(p_t)                ", round(steps["depth_t"], 4), "m")
print("D K^-1 p~_t (cam t)   ", steps["point_cam_t"], "m")
print("R (.)                 ", steps["rotated"], "m")
print("  + T                 ", steps["translated"], "m   T =", steps["T"])
print("  + dX  (cam t+1)     ", steps["moved"], "m   dX =", steps["scene_flow"])
print("K [.]                 ", steps["homogeneous_t1"])
print("dehomogenized p_t+1   ", steps["pixel_t1"], "px")
print("true track p_t+1      ", steps["pixel_t1_true"], "px")
print(f"residual              {steps['residual_px']:.2e} px  (tracks are stored as float32)")
assert steps["residual_px"] < 1e-3

# %% [markdown]
# The residual is at float32 rounding: Eq. 1 with the true $(\mathbf D, \mathbf R, \mathbf T, \Delta\mathbf X)$
# *is* the track. Over every visible track and every pair of frames:

# %%
residuals = [eq1_terms(episode, p, f)["eq1_residual_px"]
             for f in range(episode.num_frames - 1)
             for p in np.nonzero(episode.visible[f] & episode.visible[f + 1])[0]]
print(f"{len(residuals)} (track, frame) pairs: max residual {max(residuals):.2e} px, median {np.median(residuals):.2e} px")

# %% [markdown]
# ## 3. Where each term moves the pixel
#
# `decompose_pixel_motion` splits $\mathbf p_{t+1} - \mathbf p_t$ into three displacements:
#
# - **rotation**: $\mathbf K\mathbf R\mathbf K^{-1}\tilde{\mathbf p}_t - \mathbf p_t$, the limit $\mathbf D\to\infty$.
#   It does not depend on depth: turning the camera moves near and far points alike.
# - **translation**: the parallax that $\mathbf T$ adds; it scales like $\mathbf T / \mathbf D$.
# - **object**: what $\Delta\mathbf X$ adds on top.
#
# The split is taken in that order (R, then T, then dX); projection divides by depth, so another
# order gives other terms with the same total. `eq1_terms` returns the terms and the prediction
# $\mathbf p_t$ + (the switched-on terms).

# %%
info = eq1_terms(episode, point, t)
for name, d in info["terms"].items():
    print(f"{name:12s} {d} px   |{np.linalg.norm(d):6.2f}| px")
print("sum of the three terms - total:", info["terms"]["rotation"] + info["terms"]["translation"] + info["terms"]["object"] - info["terms"]["total"])
eq1_figure(episode, point, t)

# %% [markdown]
# **Why the camera arrows are so short, and point in opposite directions.** The camera moves on a slow orbit around
# the table while turning to keep looking at its center (`world.camera_motion`). Turning alone would sweep the whole
# image sideways (the rotation term); moving sideways alone would shift near points the other way (the translation
# term). On an orbit the two are tied together: the turn is exactly the one that keeps the look-at point still, so for
# points near it the two terms cancel, and what remains, R + T, is the parallax of points in front of or behind it.
# Each term is about a pixel per frame here; the right-hand panel draws them magnified. Over every visible track and
# frame pair of this episode:

# %%
camera_terms = np.array([[np.linalg.norm(i["terms"]["rotation"]), np.linalg.norm(i["terms"]["translation"]),
                          np.linalg.norm(i["terms"]["rotation"] + i["terms"]["translation"])]
                         for f in range(episode.num_frames - 1)
                         for i in (eq1_terms(episode, p, f) for p in np.nonzero(episode.visible[f] & episode.visible[f + 1])[0])])
median_r, median_t, median_rt = np.median(camera_terms, axis=0)
print(f"median |rotation| {median_r:.2f} px, |translation| {median_t:.2f} px, |rotation + translation| {median_rt:.2f} px "
      f"per frame: the camera's net motion is {median_rt / max(median_r, median_t):.0%} of its larger term")

# %% [markdown]
# ### The widget
#
# Choose a track and a frame and switch terms off. The arrows are chained from $\mathbf p_t$
# (rotation, translation, object motion; a switched-off term is dashed); the orange × is the
# prediction, the teal circle the true pixel in frame $t{+}1$. The widget only calls
# `eq1_figure` / `eq1_terms`, which the tests call too.
#
# Things to try: a table point (static) with *object motion* off — nothing changes; the moving
# point with *object motion* off — the error jumps to the object term's length; a far point
# (top of the image) with *camera translation* off — the error stays small, since parallax
# shrinks like 1/depth.

# %%
import ipywidgets as widgets

def show_eq1(point, frame, camera_rotation, camera_translation, object_motion):
    info = eq1_terms(episode, point, frame, camera_rotation, camera_translation, object_motion)
    seen = "visible" if info["visible_t"] and info["visible_t1"] else "NOT visible in both frames (occluded or out of view)"
    print(f"track {point} on '{info['owner']}' ({seen}); depth {info['depth_t']:.3f} m; "
          f"error {info['error_px']:.3f} px")
    display(eq1_figure(episode, point, frame, camera_rotation=camera_rotation,
                       camera_translation=camera_translation, object_motion=object_motion))

controls = dict(
    point=widgets.IntSlider(value=point, min=0, max=episode.tracks.shape[1] - 1, description="track"),
    frame=widgets.IntSlider(value=t, min=0, max=episode.num_frames - 2, description="frame t"),
    camera_rotation=widgets.Checkbox(value=True, description="camera rotation R"),
    camera_translation=widgets.Checkbox(value=True, description="camera translation T"),
    object_motion=widgets.Checkbox(value=True, description="object motion dX"),
)
widgets.interactive(show_eq1, **controls)

# %% [markdown]
# Without a live kernel the widget does not redraw, so here are the two switch experiments as
# plain numbers: object motion off for the moving point and for a static (table) point.

# %%
static_point, static_t = pick_static_point(episode)
for label, (p, f) in {"moving": (point, t), "static": (static_point, static_t)}.items():
    on = eq1_terms(episode, p, f)
    off = eq1_terms(episode, p, f, object_motion=False)
    print(f"{label:7s} track {p:3d} on {on['owner']!r:12s}: error {on['error_px']:.1e} px with dX, "
          f"{off['error_px']:6.2f} px without")
eq1_figure(episode, static_point, static_t, object_motion=False)

# %% [markdown]
# ## 4. The tracks in 3D: rerun and meshcat
#
# `log_episode` writes a rerun recording (`.rrd`): camera, images, depth, 2D and 3D tracks and
# their trails on a `frame` timeline. Open it with `rerun <path>` in a terminal; with a live front end the notebook
# viewer (`rerun-notebook`) is also shown below, loading the file by URL from a local server (`viz.rerun_embed`), so
# the saved notebook stays small. `episode_scene` builds the same
# episode as an animated meshcat scene (point clouds, track segments, the arm); `show_scene` writes it as a
# standalone page and, with a live front end, embeds it without a server connection. Neither step fails when no display or browser
# is around.

# %%
from gem4d_lite.viz.rerun_embed import show_recording, show_scene
from gem4d_lite.viz.rerun_log import log_episode

rrd_path = log_episode(episode, OUT / "01_episode.rrd")
show_recording(rrd_path, width=900, height=520)  # embeds a viewer that loads the file by URL; nothing headless

# %%
from gem4d_lite.viz.meshcat_scene import episode_scene

try:
    show_scene(episode_scene(episode), OUT / "01_scene.html")
except Exception as err:  # no meshcat server possible here: say so and carry on
    print("could not build the meshcat scene:", err)

# %% [markdown]
# ## 5. Lesson 1, rendered: pixel losses cannot pin correspondences down
#
# `gem4d_lite.world.ambiguity` renders pairs of configurations A and B with the same renderer and
# returns both videos, depths and *true* tracks. `pixel_loss` is the mean squared RGB difference
# (intensities in [0, 1]); `correspondence_error` the mean distance between the two configurations'
# tracks, in pixels. A pixel loss of 0 means a video model trained on pixels has no reason to
# prefer A over B.
#
# ### 5a. Scale: $(\mathbf D, \mathbf T, \Delta\mathbf X) \to s\,(\mathbf D, \mathbf T, \Delta\mathbf X)$
#
# B is A with every length multiplied by $s$: meshes, texture blobs (centers and radius), block
# and camera positions. In Eq. 1 the bracket becomes $s\,[\dots]$ and the division by depth cancels
# $s$. The light is a fixed direction and shading uses normals, which scaling leaves alone.

# %%
scale_pair = ambiguity.scale_ambiguity_pair(scale=2.0, num_frames=4)
rgb_diff = np.abs(scale_pair.rgb_a.astype(int) - scale_pair.rgb_b.astype(int))
ratio = scale_pair.depth_b / scale_pair.depth_a
print(f"pixel loss                 {scale_pair.pixel_loss():.3g}   (max |rgb_a - rgb_b| = {rgb_diff.max()} levels)")
print(f"depth_b / depth_a          min {ratio.min():.6f}, max {ratio.max():.6f}")
print(f"track difference           {np.abs(scale_pair.tracks_a - scale_pair.tracks_b).max():.3g} px")
ambiguity_figure(scale_pair)

# %% [markdown]
# Here the frames and even the tracks agree: the pixel correspondences are right in both
# configurations, but the 3D story (how far, how large, how fast) is not recoverable from pixels.
# Depth and camera motion in meters — what a geometry model predicts — fix it.
#
# ### 5b. A textureless surface sliding along itself
#
# A uniformly colored conveyor belt runs through the room's walls (so its ends are never seen).
# In A it stands still; in B it slides along its length. Its top is one flat, uniform face, so no
# pixel changes — but every belt point in B travels across the image.

# %%
slide = ambiguity.textureless_slide_pair(shift=0.05, num_frames=4)
control = ambiguity.textureless_slide_pair(shift=0.05, num_frames=4, textured=True)
belt_last = slide.visible[-1] & (slide.track_owner == "belt")
last_error = ambiguity.correspondence_error(slide.tracks_a[-1], slide.tracks_b[-1], belt_last)
print(f"uniform belt : pixel loss {slide.pixel_loss():.3g}, belt correspondence error {slide.correspondence_error('belt'):.2f} px "
      f"(all frames), {last_error:.2f} px at the last frame")
print(f"textured belt: pixel loss {control.pixel_loss():.3g}  <- the same motion, now visible")
ambiguity_figure(slide)

# %%
ambiguity_figure(control)

# %% [markdown]
# ### 5c. The aperture problem
#
# A floor with parallel stripes (through all four walls, so no edge is seen) moves across its
# stripes in A and diagonally in B. Only the motion *across* the stripes changes the image; the
# component along them is invisible.

# %%
aperture = ambiguity.aperture_pair(shift=0.05, stripe_angle_deg=30.0, num_frames=4)
print(f"pixel loss {aperture.pixel_loss():.3g}, correspondence error {aperture.correspondence_error():.2f} px "
      "(how large the hidden 3D motion is: exercise 3)")
ambiguity_figure(aperture)

# %% [markdown]
# ### Lesson 2: knowing the geometry removes the freedom
#
# Give Eq. 1 the true depth, camera motion and scene flow of each configuration and it returns
# that configuration's tracks; the frames could not tell A from B, the geometry can.

# %%
belt = slide.track_owner == "belt"
for which, other in (("a", "b"), ("b", "a")):
    predicted = slide.eq1_tracks(which, frame=0)  # Eq. 1 with configuration `which`'s true D, R, T, dX
    own = np.linalg.norm(predicted - getattr(slide, f"tracks_{which}")[1], axis=-1)[belt].max()
    cross = np.linalg.norm(predicted - getattr(slide, f"tracks_{other}")[1], axis=-1)[belt].mean()
    print(f"geometry of {which.upper()}: max error to its own tracks {own:.1e} px, mean error to {other.upper()}'s {cross:.2f} px")

# %% [markdown]
# **Why GEM-4D distills a geometry teacher.** In all three pairs the pixel loss is (near) zero
# while the scenes — and, in 5b and 5c, the correspondences — differ. A video model trained only to
# reconstruct pixels is free to pick either. A geometry model (PAGE-4D in the paper, a small
# cross-frame transformer here) predicts depth and camera pose, and its features encode how depth
# changes over time, i.e. the object motion: exactly $(\mathbf D, \mathbf R, \mathbf T, \Delta\mathbf X)$.
# GEM-4D makes the video backbone's mid-level tokens $m_t$ predict those features (the geometry
# flow loss), which is how it pushes the generator toward the one configuration that is physically
# consistent — at zero cost at inference. Note that no geometry model can undo 5a's global scale from
# one video either; the teacher fixes it by convention (the metric scale of its training data),
# which is what "knowing $\mathbf D$" means in practice.

# %% [markdown]
# ## 6. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb01`: the check computes the answer with the package, says *not solved yet* for a blank
# stub, *not right yet* with a hint for a wrong answer, and explains the result once it is right. Model answers are
# in `gem4d_lite/solutions/nb01.py`; look there only after trying.
#
# **Exercise 1 — rotation vs translation.** Two points lie on the optical axis (the principal point
# $(c_x, c_y)$ of `K`): a far wall point at depth 2.5 m and a table point at 0.5 m.
# (a) The camera pans by 1° about its own y axis ($\mathbf R$ = `rotation_y(1°)`, $\mathbf T = 0$).
# (b) The camera slides 1 cm to its right ($\mathbf R = \mathbf I$; points move by $\mathbf T = (-0.01, 0, 0)$ m in camera coordinates).
# By how many pixels does each point move in (a) and in (b)? Hint: $f$ = `K[0, 0]`. The check tries `episode.K` and a
# camera with twice its focal length.

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb01 as checks


def exercise_1(K: np.ndarray) -> dict:
    """Return {"rotation_far_px", "rotation_near_px", "translation_far_px", "translation_near_px"} in px."""
    raise NotImplementedError


# %%
attempt(checks.check_pixel_shifts, exercise_1, K=episode.K);

# %% [markdown]
# **Exercise 2 — what scale leaves the frames unchanged?** Given a wanted ratio of B's depths to A's (e.g. 3: every
# depth of B three times that of A) while the frames stay the same, return the scale $s$ that builds B
# (`ambiguity.scale_ambiguity_pair(scale=s)`) and how many times farther the blue block travels in B. The check
# renders the pair for ratios 3 and 1.5 and measures both.

# %%
def exercise_2(depth_ratio: float) -> dict:
    """Return {"scale": s, "block_motion_ratio": (blue block's travel in B) / (in A)}."""
    raise NotImplementedError


# %%
attempt(checks.check_scale, exercise_2);

# %% [markdown]
# **Exercise 3 — the hidden motion.** In the aperture pair, B's floor moves `shift_m` meters per frame along world x
# and the stripes make `stripe_angle_deg` with x; A's floor moves only across the stripes (section 5c). How far apart
# (in meters) are corresponding floor points of A and B after one frame? The check renders the pair for
# (5 cm, 30°) and (4 cm, 60°).

# %%
def exercise_3(shift_m: float, stripe_angle_deg: float) -> float:
    """Return the distance (m) between corresponding floor points of A and B after one frame."""
    raise NotImplementedError


# %%
attempt(checks.check_hidden_motion, exercise_3);
