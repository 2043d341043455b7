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
# # 03 · AIDS: from a video to robot actions
#
# **What you will see.** The Adaptive Inverse Dynamic System turning a clip of the toy world into joint
# actions, one step at a time: the instruction grounded in frame 0 (target and end-effector masks), the
# initial end-effector (EE) pose from CAD registration with its confidence $\kappa$, the dual-criterion
# gated tracker with its two signals $s_t$ and $\Delta s_t$ and the events they trigger, the per-frame
# poses with the geometry-kinematics fallback, the grasp candidates and the chosen grasp, the waypoints,
# inverse kinematics, and finally the replay of the actions in the simulator with its success. Then the
# same in 3D (meshcat, rerun), a widget over every threshold and artifact, a small fault study computed
# live, and exercises.
#
# **Paper section.** GEM-4D, Sec. 3.3 *"Adaptive Inverse Dynamic System"*: 3D scene grounding; the
# dual-criterion confidence-gated tracker (retention $s_t = |\mathcal V_t| / |\mathcal V_{t_0}|$, drop
# $\Delta s_t = s_t - s_{t-1}$; re-anchor when $s_t < \tau$, re-ground when $\Delta s_t < -\delta$); the
# geometry-kinematics pose fallback (when $\kappa_t < \kappa^\ast$, reject a pose whose translation jump
# exceeds $\epsilon_t$ or rotation jump exceeds $\epsilon_R$; recover its translation from the lifted EE
# mask and its rotation by slerp); grasp insertion ranked by $\lambda_t\|\mathbf t - \mathbf t_{ref}\| +
# \lambda_R\, d_{geo}(\mathbf R, \mathbf R_{ref})$; smoothing and inverse kinematics.
#
# **Lite substitutes** (docs/design.md §2): Qwen-VL + SAM 2 grounding → an instruction parser and color
# segmentation (`aids.grounding`); FoundationPose → multi-hypothesis ICP of the gripper's CAD mesh with an
# explicit confidence (`aids.ee_pose`), seeded frame to frame with the previous fit; CoTracker3 → OpenCV
# Lucas-Kanade with a forward-backward check (`aids.point_tracker`); GraspGen → an antipodal parallel-jaw
# sampler (`aids.grasp`); robot IK → pytorch-kinematics on the toy arm. One lite addition to the fallback:
# a floor $\kappa_{floor}$ below which a fit is rejected whatever its jump (`aids.fallback`, section 5 and
# exercise 3). The clips here are *true* renders of the world, optionally corrupted by the artifacts of
# generated video (`aids.faults`); notebook 04 feeds AIDS the world model's own rollouts. Everything is
# computed by the package (`gem4d_lite.aids`, `gem4d_lite.eval.aids_study`, `gem4d_lite.viz.aids_plots`); the notebook only calls and
# explains.
#
# Set `GEM4D_LITE_QUICK=1` to shrink the fault study (the tests do); nothing else changes.

# %%
# %matplotlib inline
import os
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.ee_pose import ee_pose_error
from gem4d_lite.aids.faults import FAULTS
from gem4d_lite.checkpoints.loaders import depth_function
from gem4d_lite.eval import aids_flips, aids_readout, aids_study
from gem4d_lite.eval.aids_evaluate import fault_table, fault_table_markdown, run_on_episode
from gem4d_lite.eval.replay import replay_actions
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.viz import aids_meshcat, aids_plots, aids_rerun, pose_views
from gem4d_lite.viz.plots import frame_strip
from gem4d_lite.viz.rerun_embed import show_recording, show_scene
from gem4d_lite.viz.shape_fit_view import shape_fit_plot
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS, TaskSpec

QUICK = os.environ.get("GEM4D_LITE_QUICK", "0") == "1"
OUT = Path(tempfile.gettempdir()) / "gem4d_lite_notebooks"
OUT.mkdir(parents=True, exist_ok=True)
np.set_printoptions(precision=3, suppress=True)
print("quick mode" if QUICK else "full mode", "| files go to", OUT)

# %% [markdown]
# ## 1. The clip and one extraction
#
# A held-out episode (a test-split seed, never used to tune AIDS): the scripted expert picks up a block
# while the camera orbits slowly. AIDS gets only what a robot would have: the frames, their depth, the
# intrinsics `K`, the calibrated first camera pose, the instruction and the arm's start joints. Camera
# motion after frame 0 is estimated from tracked table points.
#
# `run_on_episode` (`eval.aids_evaluate`) runs `aids.pipeline.extract_actions`, replays the actions in the
# simulator (`eval.replay`) from the episode's initial layout and measures the recovered EE poses against the
# true ones; with `keep_result=True` it keeps the `AIDSResult` with every intermediate result, which the rest
# of the notebook opens up. The result also carries the config it was extracted with (`result.config`), so
# the views below draw the thresholds that were actually used.

# %%
episode = make_episode("pick_up_block", SEED_START["test"] + 501)
config = AIDSConfig()
report = run_on_episode(episode, config, keep_result=True)
result = report.result
assert result.config == config
print(f'"{episode.instruction}": {episode.num_frames} frames of {episode.rgb.shape[1]}x{episode.rgb.shape[2]}')
print(f"AIDS status {result.status}; replay success {report.success}; {report.seconds:.2f} s in all")
print("seconds per stage:", {k: round(v, 3) for k, v in result.seconds.items()})
frame_strip(episode, tracks=False)

# %% [markdown]
# ## 2. 3D scene grounding
#
# The instruction parser names the task and the objects ("grab the blue block" → `pick_up_block`, the
# blue block); color segmentation finds their masks in frame 0 and the depth lifts them into world points.
# The end effector is the magenta gripper. These clouds are all later steps see of the scene.

# %%
grounding = result.grounding
print("parsed:", grounding.instruction)
for obj in grounding.objects():
    print(f"  {obj.role:6s} {obj.name:14s} {obj.mask.sum():4d} pixels -> {len(obj.points):4d} points, "
          f"centroid {np.round(obj.centroid, 3)} m")
aids_plots.grounding_plot(episode.rgb[0], result)

# %% [markdown]
# ## 3. The initial EE pose: CAD registration and its confidence
#
# The FoundationPose stand-in registers the gripper's CAD mesh (at three openings) to the EE cloud:
# 168 initial hypotheses (approach directions × yaws), a vectorized coarse ICP, refinement of the best
# few, and a confidence
#
# $$\kappa = \text{fitness}\cdot\Big(1 - \frac{\text{inlier RMSE}}{\text{inlier distance}}\Big)\cdot\min\Big(1, \frac{M}{M_{full}}\Big) \in [0, 1].$$
#
# The CAD is sampled every 2 mm, so even a perfect fit keeps an RMSE of about 0.8 mm: **$\kappa$ tops out
# near 0.87**, not 1. Keep that in mind for $\kappa^\ast$ (exercise 2).

# %%
first = result.estimates[0]
t_err, r_err = ee_pose_error(first.world_T_ee, episode.world_T_ee[0])
print(f"frame 0: kappa {first.kappa:.3f} (fitness {first.fitness:.2f}, inlier RMSE {1000 * first.inlier_rmse:.2f} mm, "
      f"{first.num_points} points), opening {1000 * first.opening:.0f} mm")
print(f"error against the true EE pose: {1000 * t_err:.1f} mm, {np.degrees(r_err):.1f} deg")
print("kappa per frame:", result.kappa)
print(f"largest kappa on this clip {np.nanmax(result.kappa):.3f}, below the default kappa* = {config.pose.kappa_star}: "
      "no frame here skips the temporal check (kappa* = 0.9 sits above a perfect fit's ~0.87 on purpose, "
      "aids/config.py; exercise 2 shows what a lower kappa* does)")

# %% [markdown]
# ## 4. The dual-criterion gated tracker
#
# Keypoints anchored in the EE mask of frame 0 are tracked through the clip; $\mathcal V_t$ are the anchors
# in use that are still reliably tracked at frame $t$, and $s_t = |\mathcal V_t| / |\mathcal V_{t_0}|$ counts
# them against the number placed at $t_0$, the frame whose mask they were sampled in (frame 0 at first,
# later that of the last re-anchor or re-ground). Two signals decide, frame by frame:
#
# - $s_t < \tau$ (gradual drift): **re-anchor**: fresh keypoints from the last reliable mask, tracked on
#   from there;
# - $\Delta s_t < -\delta$ (abrupt collapse): **re-ground**: segment the EE anew in frame $t$ (the stand-in
#   for asking the vision-language model) and anchor fresh keypoints there. A frame that follows an empty
#   EE mask is re-grounded too: there is no reliable mask left to re-anchor from;
# - otherwise the EE mask is propagated from the surviving keypoints (the SAM 2 point-prompt stand-in).
#
# The drop test is checked first, so a frame that fails both is re-grounded. $s_t$ is stored as measured,
# before the gate acts on it (the crosses mark the events on the $s_t$ curve). $\Delta s_t$ is therefore
# *not* the difference of two stored values: its $s_{t-1}$ is the retention of the anchors in use once
# frame $t-1$ was dealt with. After a re-ground at $t-1$ those are fresh anchors that all count there,
# so $\Delta s_t = s_t - 1$; after a re-anchor, the fresh anchors' own retention at $t-1$; otherwise simply
# $s_{t-1}$. The row "reference" below is that value, $s_t - \Delta s_t$.

# %%
gate = result.gate
print("s_t      :", gate.retention)
print("ds_t     :", gate.drop)
print("reference:", gate.retention - gate.drop)
for event in gate.events:
    print(f"  frame {event.frame}: {event.kind:9s} s={event.retention:.2f} ds={event.drop:+.2f}  {event.detail}")
    if event.kind == "re-ground" and gate.masks[event.frame].any() and event.frame + 1 < len(gate.drop):
        assert np.isclose(gate.drop[event.frame + 1], gate.retention[event.frame + 1] - 1.0)  # fresh anchors count 1
regrounds = [e.frame for e in gate.events if e.kind == "re-ground"]
after = [gate.retention[t + 1] for t in regrounds if t + 1 < len(gate.retention)]
print(f"re-grounded on {len(regrounds)} of {episode.num_frames - 1} frames after frame 0 of this clean clip; "
      f"one frame after a re-ground, {min(after):.0%} to {max(after):.0%} of the fresh anchors are still tracked")
assert len(regrounds) >= (episode.num_frames - 1) / 2  # the note below: on half the frames or more
display(aids_plots.gate_plot(result))
aids_plots.mask_strip(episode, result)

# %% [markdown]
# **Read this honestly.** Count the re-grounds above: on a *clean* clip the tracker already loses a large
# share of the EE keypoints from one frame to the next, on half the frames or more (the last line above). The gripper is small (about
# 10 px across), nearly uniform magenta and moves several pixels per frame (9 frames for a whole pick),
# which Lucas-Kanade on 64×64 frames cannot follow. So $\Delta s_t$ falls below $-\delta$ on many frames and
# the gate re-grounds, artifact or not. In the paper re-grounding is a rare, expensive call to a
# vision-language model; here it is cheap (color segmentation) and frequent. Section 9 shows what the gate
# is worth all the same.

# %% [markdown]
# ## 5. Per-frame poses and the geometry-kinematics fallback
#
# Every frame's EE cloud is registered again: the gate's mask without the pixels whose depth lies more than
# 5 cm from the mask's median depth (a mask grown by blur picks up the table behind the gripper), lifted with
# depth and the estimated camera pose. The registration is seeded with the most recent fit that reached the
# floor $\kappa_{floor}$ (tracking: the seed alone is refined first and kept if it reaches
# $\kappa \ge$ `track_kappa`, mode "tracked"; otherwise the search of section 3 runs with the seed among its
# hypotheses, mode "global"). Then the fallback decides, frame by frame after frame 0:
#
# - a fit with $\kappa_t < \kappa_{floor}$ (the lite addition) explains too few of the observed points: it
#   is rejected whatever its jump;
# - a fit with $\kappa_t \ge \kappa^\ast$ is kept as it is; the default $\kappa^\ast = 0.9$ lies above what
#   a perfect fit scores, so every registered frame above the floor goes on to the next test;
# - the temporal check: the pose is rejected when its translation jumps more than $\epsilon_t$ or its
#   rotation more than $\epsilon_R$ from the previous frame's pose (its registration if accepted, else a
#   provisional recovery, so that one bad frame does not make the next correct one look like a jump).
#
# A rejected (or missing) pose is recovered from geometry: the centroid of the lifted EE mask plus the
# centroid-to-origin offset seen at the nearest accepted frame, and the slerp between the nearest accepted
# rotations. The translation falls back to the interpolation between the accepted neighbors when there is
# no mask, or, for a single rejected frame between two accepted ones, when the mask's point lies more than
# `centroid_tolerance` from that interpolation (a mask found in a corrupted frame can sit anywhere).
#
# Below: the clean clip, then a blurred copy of it. Blur lowers $\kappa_t$ (the EE mask and cloud get
# ragged), and wherever a low-confidence pose also jumps too far the fallback steps in (orange; the reasons
# are printed).

# %%
pose_cfg = config.pose
print(f"kappa_floor {pose_cfg.kappa_floor}, kappa* {pose_cfg.kappa_star}, eps_t {pose_cfg.eps_t} m, "
      f"eps_R {pose_cfg.eps_R} rad, track_kappa {pose_cfg.track_kappa}, centroid_tolerance "
      f"{pose_cfg.centroid_tolerance} m, EE depth band {pose_cfg.ee_depth_band} m")
recovered = result.recovered
for t in range(episode.num_frames):
    est = result.estimates[t]
    print(f"frame {t}: kappa {result.kappa[t]:.2f} ({est.details.get('mode', est.status):7s}) "
          f"{recovered.source[t]:12s} error {1000 * report.translation_error[t]:5.1f} mm "
          f"{np.degrees(report.rotation_error[t]):5.1f} deg  {recovered.reasons[t]}")
display(pose_views.pose_error_plot(report))
blurred = aids_study.extract_with(episode, fault="blur")
print(aids_study.describe(blurred))
for t, reason in enumerate(blurred["result"].recovered.reasons):
    if reason:
        print(f"  blurred frame {t}: rejected, {reason}")
print(f"mean kappa after frame 0: clean {result.kappa[1:].mean():.3f}, blurred {blurred['result'].kappa[1:].mean():.3f}")
assert blurred["result"].kappa[1:].mean() < result.kappa[1:].mean()  # blur lowers kappa
pose_views.pose_error_plot(blurred["report"])

# %% [markdown]
# ## 6. Grasp candidates and the chosen grasp
#
# The reference pose is the recovered EE pose closest to the target. Antipodal grasps are sampled on the
# target cloud (completed by the block's symmetry: a single view misses its far side) and ranked by
# $\lambda_t\|\mathbf t - \mathbf t_{ref}\| + \lambda_R\, d_{geo}(\mathbf R, \mathbf R_{ref})$.
#
# `result.grasp_candidates` keeps the set the pipeline sampled. The plot draws the contact lines of its
# best-ranked candidates (blue, at most 30) and the pipeline's choice (lime), which is the best-ranked
# candidate of that same set.

# %%
grasp = result.grasp
candidates = aids_readout.grasp_candidates(result)  # the pipeline's own set: result.grasp_candidates
ranked = aids_readout.best_ranked(candidates, result)
assert candidates is result.grasp_candidates and len(candidates) == result.num_grasp_candidates
assert ranked[0] == grasp.index  # the chosen grasp is the best-ranked candidate
print(f"{len(candidates)} candidates sampled by the pipeline; reference = frame {result.grasp_frame}")
print(f"chosen: candidate {grasp.index}, center {np.round(grasp.pose[:3, 3], 3)} m, width {1000 * grasp.width:.0f} mm, "
      f"quality {grasp.quality:.2f}, cost {grasp.cost:.4f}")
aids_plots.grasp_plot(result)

# %% [markdown]
# ### The same grasp on estimated depth (what the closed loop sees)
#
# A generated video has no true depth: AIDS sees the evaluation depth estimator's. Lifted from that depth, the
# block's cloud is noisy and swollen at its edges, and antipodal grasps sampled on it often do not fit between
# the open jaws (before the shape fits, 8 of 9 validation grasp failures were that). So AIDS fits the block's
# known cube to the block's *mask* (`aids.shape_fit`: x, y and yaw on the table, by silhouette), samples the
# grasps on the fitted cube and keeps those centered on it (docs/aids.md). Below, gray: the cloud from true
# depth; colored by height: the cloud from estimated depth; lime: the fitted cube; red: the chosen grasp's
# contacts. The fit's mismatch is its silhouette error (about 0.1-0.3 for a good fit at 64x64).

# %%
estimated = run_on_episode(episode, AIDSConfig(depth_source="estimator"), keep_result=True,
                           depth_fn=depth_function())
noisy, exact = estimated.result.grounding.target.points, result.grounding.target.points
print(f"block cloud height range: {100 * np.ptp(noisy[:, 2]):.1f} cm from estimated depth, "
      f"{100 * np.ptp(exact[:, 2]):.1f} cm from true depth")
print(f"replay success on estimated depth: {estimated.success}")
shape_fit_plot(estimated.result, true_points=exact);

# %% [markdown]
# ## 7. Waypoints, inverse kinematics, replay
#
# The grasp replaces the reference frame as *pre-grasp → grasp (open) → grasp (close)*, the gripper is
# commanded closed from there on, and every segment is subdivided (straight-line translation + slerp).
# Inverse kinematics turns the waypoints into joint targets; the simulator executes them from the
# episode's initial layout and the task's success predicate decides.

# %%
waypoints = result.waypoints
print(len(waypoints.labels), "waypoints:", ", ".join(f"{label} [{1000 * g:.0f} mm]"
                                                   for label, g in zip(waypoints.labels, waypoints.gripper)))
ik = result.ik
print(f"IK: {len(ik.joints)} joint targets, all converged {ik.all_converged}, "
      f"max position error {1000 * ik.err_pos.max():.2f} mm, largest joint step {ik.max_step.max():.2f} rad")
spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
success, states = replay_actions(result, episode.layout(), spec, episode.joints[0], episode.gripper[0],
                                 substeps=episode.config["substeps"])
block = episode.task_objects["block"]
print(f"replay: success {success}; holding {states[-1].held!r}; {block} lifted to "
      f"{100 * states[-1].object_poses[block][2, 3]:.1f} cm")

# %% [markdown]
# ### In 3D: meshcat and rerun
#
# `aids_scene` draws the frame-0 point cloud, the lifted EE keypoints (one color per frame), the recovered
# EE trajectory as triads (teal: registration, orange: fallback; the brightest axis is the approach axis),
# the true EE path (dark gray), the pipeline's 30 best-ranked grasp candidates as wireframe grippers with
# the chosen one solid (lime), and the arm replaying the actions (press *play* in the viewer's Animations
# menu). `show_scene` writes it as a standalone page and, with a live front end, embeds it.
#
# `log_aids` writes a rerun recording: the frames with the EE mask and keypoints, $s_t$, $\Delta s_t$,
# $\tau$, $-\delta$, $\kappa_t$, $\kappa^\ast$ and $\kappa_{floor}$ as time series (the thresholds of
# `result.config`), every event in a text log, the recovered and true EE trajectories in 3D, the grasps,
# and the replayed arm on its own `replay_step` timeline. Open it with `rerun <path>`; with
# `rerun-notebook` installed it also shows below.

# %%
try:
    show_scene(aids_meshcat.aids_scene(episode, result, replay_states=states), OUT / "03_scene.html")
except Exception as err:  # no meshcat server possible here: say so and carry on
    print("could not build the meshcat scene:", err)

# %%
rrd_path = aids_rerun.log_aids(episode, result, OUT / "03_aids.rrd", report, replay_states=states)
show_recording(rrd_path, width=900, height=560)  # embeds a viewer that loads the file by URL; nothing headless

# %% [markdown]
# ## 8. Artifacts of generated video, and the widget
#
# Generated rollouts blur, get noisy, drop or repeat frames, collapse into texture soup for a frame, or
# hide the gripper behind something. `aids.faults` injects each one into the true clip (frame 0 stays
# real: it is the observation the rollout starts from). Red titles mark the frames that changed.

# %%
aids_plots.fault_gallery(episode, [f for f in FAULTS if f != "none"])

# %% [markdown]
# ### The widget
#
# Every threshold of the gate and the fallback ($\kappa_{floor}$ included), the artifact with its strength,
# the fault seed (the frame a drop, duplicate, collapse or occlusion hits, and the random noise) and the clip.
# Each change re-runs AIDS on the clip (about a second) through `aids_study.extract_with`, which the tests
# call too, and prints success, the median and the largest pose error and where the gate and the fallback
# acted. **Every frame is scored**: a faked (collapsed) frame against the true pose of the frame it was faked
# from (`aids.faults` carries it: `FaultyClip.truth_frame`), so a fake pose that gets through shows up as an
# error, not as a gap.
#
# **Where the outcome flips.** On most clips no single setting changes success: with true depth, the
# fallback's mask centroid carries a pick even when every registration is rejected (section 1's clip still
# succeeds with $\epsilon_t$ = 2 cm, under blur, and under a collapse with the floor off).
# `gem4d_lite.eval.aids_flips` searched clips, fault seeds and the widget's ranges for settings that do, and
# found them on a slide, whose push is decided by the EE height that a wrong pose gets wrong. The widget opens
# on that clip, collapsed on frame 4 (fault seed 1), where AIDS succeeds: the fake frame's fit scores
# $\kappa$ 0.35, under the floor, and its pose is interpolated. Each of these single changes makes it fail
# (`tests/eval/test_aids_flips.py` reruns them):
#
# | move | what happens |
# |---|---|
# | kappa floor to 0.3 or lower | the fake fit ($\kappa$ 0.35) is kept: it lands within $\epsilon_t$ and $\epsilon_R$ of the previous pose, 18 cm off |
# | kappa floor to 0.9, eps_t to 0.1 m or lower, or eps_R to 0.1 rad | every pose is rejected (the floor lies above every fit; the EE moves up to 10.6 cm per frame, so correct poses jump too far), and the fake frame, with no accepted neighbor to interpolate from, takes its collapsed mask's centroid, 18 cm off (on the clean clip the floor at 0.9 still succeeds) |
# | strength to 0.25 or 0.5 | a milder collapse: its fit ($\kappa$ 0.65) passes the floor and the jump test |
# | delta to 0.8 or higher | no re-grounding: the re-anchored tracker loses the EE on frames 3 and 5 |
# | artifact to occlusion | a borderline case, not among the tested flips: the occluded fits ($\kappa$ 0.6-0.7) pass the floor, 3.7 cm off on one CPU (the push still succeeds) and farther on others (it fails): the rendered frames differ in their last float bits between CPUs |
# | kappa floor to 0 with fault seed 4, 6, 7 or 11 | the same as seed 1: the floor was what caught the fake |
#
# **kappa\* never flips it, by design.** $\kappa$ never reaches 0.88 (a perfect fit scores about 0.87,
# section 3), and the default $\kappa^\ast = 0.9$ sits above that on purpose (`aids/config.py`: on
# validation clips, wrongly flipped fits scored 0.80-0.87, as high as correct ones), so every registered
# frame goes through the jump test. Lowering $\kappa^\ast$ lets fits skip the jump test, but the floor still
# catches this fake frame. $\kappa^\ast$ decides only with the floor off, on a clip whose fake pose the jump
# test catches: on `aids_flips.KAPPA_STAR_CLIP` (a pick collapsed on frame 7, fake fit $\kappa$ 0.56) with
# the floor at 0, AIDS succeeds at $\kappa^\ast \ge 0.7$ and fails at $\kappa^\ast \le 0.5$ (IK cannot
# reach the fake pose). The clip menu also offers section 1's pick: there a collapse with fault seed 1 does
# not flip anywhere on a coarse grid of the widget's ranges, not even with the floor at 0, where the fake
# pose is kept 14.5 cm off; a pick's outcome is decided around its grasp frame.

# %%
import ipywidgets as widgets

widget_episode = aids_flips.clip_episode(aids_flips.WIDGET_CLIP)  # the slide on which the outcome flips
clips = [(f"slide, test seed {widget_episode.seed} (flips)", widget_episode),
         (f"pick, test seed {episode.seed} (section 1)", episode)]


def show_extraction(clip, tau, delta, kappa_floor, kappa_star, eps_t, eps_R, fault, strength, fault_seed):
    outcome = aids_study.extract_with(clip, tau=tau, delta=delta, kappa_star=kappa_star, eps_t=eps_t,
                                      eps_R=eps_R, fault=fault, strength=strength, fault_seed=fault_seed,
                                      kappa_floor=kappa_floor)
    print(aids_study.describe(outcome))
    errors = outcome["report"].translation_error
    if np.isfinite(errors).any():
        worst = int(np.nanargmax(errors))
        print(f"largest EE error: {1000 * errors[worst]:.0f} mm at frame {worst} "
              f"(scored against the true pose of frame {outcome['clip'].truth_frame[worst]})")
    if outcome["result"].gate is not None:
        display(aids_plots.gate_plot(outcome["result"]))  # the thresholds of outcome["result"].config
    display(pose_views.pose_error_plot(outcome["report"]))

controls = dict(
    clip=widgets.Dropdown(options=clips, value=widget_episode, description="clip"),
    tau=widgets.FloatSlider(value=config.gate.tau, min=0.0, max=1.0, step=0.05, description="tau"),
    delta=widgets.FloatSlider(value=config.gate.delta, min=0.0, max=1.0, step=0.05, description="delta"),
    kappa_floor=widgets.FloatSlider(value=config.pose.kappa_floor, min=0.0, max=1.0, step=0.05,
                                    description="kappa floor"),
    kappa_star=widgets.FloatSlider(value=config.pose.kappa_star, min=0.0, max=1.0, step=0.05, description="kappa*"),
    eps_t=widgets.FloatSlider(value=config.pose.eps_t, min=0.01, max=0.5, step=0.01, description="eps_t (m)"),
    eps_R=widgets.FloatSlider(value=config.pose.eps_R, min=0.05, max=3.14, step=0.05, description="eps_R (rad)"),
    fault=widgets.Dropdown(options=list(FAULTS), value=aids_flips.WIDGET_BASE["fault"], description="artifact"),
    strength=widgets.FloatSlider(value=1.0, min=0.0, max=2.0, step=0.25, description="strength"),
    fault_seed=widgets.IntSlider(value=aids_flips.WIDGET_BASE["fault_seed"], min=0, max=20, description="fault seed"),
)
widgets.interactive(show_extraction, {"manual": True, "manual_name": "extract"}, **controls)

# %% [markdown]
# Without a live kernel the widget does not run, so here are two calls as plain numbers: the widget's
# defaults (the slide, collapsed on frame 4), where AIDS succeeds, and the same with the kappa floor at 0,
# where it fails; then the floor over its range, and section 1's pick with the jump threshold $\epsilon_t$
# tightened to 2 cm, which does not flip.

# %%
kept = aids_study.extract_with(widget_episode, **aids_flips.WIDGET_BASE)
unfloored = aids_study.extract_with(widget_episode, **aids_flips.WIDGET_BASE, kappa_floor=0.0)
fake = int(np.nonzero(kept["clip"].source_frame < 0)[0][0])
print(f'"{widget_episode.instruction}" (test seed {widget_episode.seed}), {kept["clip"].description}')
for name, outcome in (("default thresholds", kept), ("kappa floor 0", unfloored)):
    res, errors = outcome["result"], outcome["report"].translation_error
    verdict = res.recovered.reasons[fake] or "kept as registered"
    print(f"\n{name}: kappa on the fake frame {res.kappa[fake]:.2f} (floor {outcome['config'].pose.kappa_floor}) "
          f"-> {verdict}; its pose lies {1000 * errors[fake]:.0f} mm from the true pose of frame "
          f"{outcome['clip'].truth_frame[fake]}, the frame it was faked from")
    print(aids_study.describe(outcome))
assert kept["success"] and not unfloored["success"]  # the flip (tests/eval/test_aids_flips.py checks it too)
print(f"\nlargest kappa on this clip {np.nanmax(kept['result'].kappa):.3f} < kappa* {kept['config'].pose.kappa_star}: "
      "every fit goes through the jump test (kappa* sits above a perfect fit's ~0.87 on purpose)")

# %%
floors = [0.9] if QUICK else [0.0, 0.25, 0.3, 0.35, 0.4, 0.6, 0.75, 0.85, 0.9]
print("the kappa floor on the collapsed slide (aids_flips.one_at_a_time):")
for trial in aids_flips.one_at_a_time(widget_episode, aids_flips.WIDGET_BASE, {"kappa_floor": floors}):
    print("  " + trial.row())
tight = aids_study.extract_with(episode, eps_t=0.02)
true_steps = np.linalg.norm(np.diff(episode.world_T_ee[:, :3, 3], axis=0), axis=1)
print("\nsection 1's pick, clean, eps_t = 0.02 m:\n" + aids_study.describe(tight))
print(f"the true EE moves up to {100 * true_steps.max():.1f} cm per frame here: a 2 cm threshold rejects "
      f"{len(tight['fallback_frames'])} of the {episode.num_frames - 1} correct poses after frame 0, and the "
      f"fallback's mask centroids still {'carry' if tight['success'] else 'do not carry'} the pick")

# %% [markdown]
# ## 9. A small fault study, computed live
#
# Full AIDS against its two ablations (`eval.aids_evaluate.VARIANTS`: the gate off, the fallback off) on a few
# held-out episodes, clean and under a collapse and an occlusion. `fault_table` injects each fault with
# the episode's seed, so the faulty frame differs between episodes. Each cell: success rate (median EE
# translation error over every frame, a fake one against the frame it was faked from). Below the table: what full AIDS made of each
# collapsed clip's fake frame (the same runs again, with their results kept).

# %%
num_study = 2 if QUICK else 12
study_episodes = [make_episode(TASKS[i % len(TASKS)], SEED_START["test"] + 600 + i) for i in range(num_study)]
study = fault_table(study_episodes, ["none", "collapse", "occlusion"], config)
display(Markdown(fault_table_markdown(study)))
print(aids_study.fault_table_summary(study))

def fake_frame_verdict(ep):
    # the collapse exactly as fault_table injects it (fault seed = the episode's seed), with the result kept
    fake = int(np.nonzero(aids_readout.faulty_clip(ep, "collapse", 1.0, ep.seed).source_frame < 0)[0][0])
    kept = run_on_episode(ep, config, "collapse", 1.0, ep.seed, keep_result=True).result
    if kept.recovered is None:
        return f"AIDS failed at {kept.stage}"
    reason = kept.recovered.reasons[fake]
    return ("rejected by the kappa floor" if "floor" in reason else "rejected by the jump test" if "jump" in reason
            else f"rejected ({reason})" if reason else "accepted as registered")

verdicts = Counter(fake_frame_verdict(ep) for ep in study_episodes)
print(f"\nThe fake frame of the {num_study} collapsed clips, full AIDS: "
      + ", ".join(f"{kind} on {n}" for kind, n in verdicts.most_common()) + ".")

# %% [markdown]
# **What this shows, and what it does not.** The sentences above are computed from this run, so they say
# what it measured. Read every fault column against the *clean* column of the same variant: in this toy
# world the gate's main job is the tracker's own keypoint loss (section 4), which leaves a gate-less
# tracker with an empty EE mask within a few frames on clean clips as well, so a gap that is already there
# on clean clips is not the artifact's doing. The fallback's job is a frame whose registration goes wrong,
# as a collapsed frame's does: the last line counts the clips on which each test caught the fake frame,
# and those on which none did. Without the fallback that pose is used as registered and becomes a waypoint; whether that
# costs the replay depends on where it lands and when, so compare 'no fallback' with 'full' in the
# collapse row (the summary says whether it cost anything in this run). A few episodes per cell make this
# a sketch (quick mode: 4, full mode: 12); `gem4d-lite aids-eval` measures the table on more.

# %% [markdown]
# ## 10. Exercises
#
# Each exercise is a function to fill in (it raises `NotImplementedError` until you do) and a cell that checks it
# with `gem4d_lite.exercises.nb03`, which re-runs AIDS to get the reference: *not solved yet* for a blank stub, *not
# right yet* with a hint for a wrong answer, and the result once it is right. Model answers are in
# `gem4d_lite/solutions/nb03.py`; look there only after trying.
#
# **Exercise 1: switch the drop test off.** Set $\delta = 1$: since $s_t \in [0, 1]$, a drop
# $\Delta s_t < -1$ can never happen, so no frame is re-grounded for its drop (only one that follows an
# empty EE mask still would be). Which kind of gate event appears instead on the clean clip
# (`"re-anchor"`, `"re-ground"` or `"lost"`)? And does the extraction still succeed? (Try it in the widget, or call
# `aids_study.extract_with(episode, delta=1.0)`.)

# %%
from gem4d_lite.exercises import attempt
from gem4d_lite.exercises import nb03 as checks


def exercise_1() -> dict:
    """Return {"event_kind": "re-anchor" | "re-ground" | "lost", "succeeds": bool} for delta = 1 on the clean clip."""
    raise NotImplementedError


# %%
attempt(checks.check_no_drop_test, exercise_1, episode=episode);

# %% [markdown]
# **Exercise 2: which frames does the temporal check see?** The temporal check runs on every registered frame after
# frame 0 with $\kappa_{floor} \le \kappa_t < \kappa^\ast$ (a fit below the floor is rejected before any jump is
# measured; an unregistered frame has no $\kappa$). Write the rule as a function of the per-frame $\kappa$. The check
# compares it with the pipeline at $\kappa^\ast = 1.0$, the default 0.9 and 0.8 (look at the $\kappa_t$ printed in
# section 3 first: which of the three settings lets some frame skip the check?).

# %%
def exercise_2(kappa: np.ndarray, kappa_floor: float, kappa_star: float) -> list:
    """kappa: (F,) per-frame confidence. Return the frames t that go through the temporal (jump) check."""
    raise NotImplementedError


# %%
attempt(checks.check_checked_frames, exercise_2, episode=episode);

# %% [markdown]
# **Exercise 3: the $\kappa$ floor against the jump test.** The jump test cannot be tight on 9-frame
# clips: $\epsilon_t$ must exceed the true motion between frames (section 8: 2 cm rejects correct poses
# here, and on other clips the EE moves up to about 26 cm per frame, hence $\epsilon_t = 0.3$ m). A
# collapsed frame's registration lands somewhere, often closer than that to the previous pose. The floor
# rejects a fit that explains too few of the observed points, wherever it lands.
#
# Below: eight collapsed copies of the clip (fault seeds 0 to 7, each drawing its fake frame anew),
# each with the fake frame's $\kappa$ and how far its registered pose jumps from the previous frame's pose
# (measured with every check switched off: $\kappa_{floor} = \kappa^\ast = 0$; NaN: not registered). Apply the rules of
# section 5 as a function: is a fake frame's pose accepted, given the thresholds? The check compares your rule with the
# pipeline with the floor off ($\kappa_{floor} = 0$) and at the default floor.

# %%
fakes = checks.collapsed_fakes(episode, range(8))
for fake in fakes:
    print(f"fault seed {fake['seed']}: fake frame {fake['frame']}, kappa {fake['kappa']:.3f}, "
          f"jumps {fake['jump_t']:.3f} m and {fake['jump_R']:.2f} rad")
print(f"thresholds: eps_t {pose_cfg.eps_t} m, eps_R {pose_cfg.eps_R} rad, kappa* {pose_cfg.kappa_star}, "
      f"floor {pose_cfg.kappa_floor}")


# %%
def exercise_3(fake: dict, eps_t: float, eps_R: float, kappa_star: float, kappa_floor: float) -> bool:
    """fake: one row above (kappa, jump_t in m, jump_R in rad). Return True if the pipeline keeps its registered pose."""
    raise NotImplementedError


# %%
attempt(checks.check_floor, exercise_3, episode=episode, fakes=fakes, pose_cfg=pose_cfg);
