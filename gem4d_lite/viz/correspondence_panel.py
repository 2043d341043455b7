"""Eq. 1 on a real track, term by term: the pure functions behind notebook 01's widgets.

For track point i of an episode, between frames t and t+1 (paper Eq. 1):

    p_{t+1} ~ K [ R D(p_t) K^-1 p~_t + T + dX ]

- `eq1_steps` evaluates the equation from the inside out and keeps every intermediate value
  (the ray K^-1 p~_t, the 3D point D K^-1 p~_t, then R(.), + T, + dX, K(.), the division by depth).
- `eq1_terms` splits the pixel motion into camera rotation, camera translation and object
  motion (`geometry.correspondence.decompose_pixel_motion`: R first, then T, then dX) and
  predicts p_{t+1} with some of those terms switched off.
- `eq1_figure` draws frames t and t+1 with one arrow per term; `ambiguity_figure` draws an
  `world.ambiguity.AmbiguityPair`.
- `pick_moving_point` / `pick_static_point` choose good points to look at.

All inputs come from the episode: D is the exact z-depth of the track point in camera t
(not the rendered depth map, which is sampled at pixel centers), (R, T) from the camera poses
and dX from the point's world positions. Tracks are stored as float32, so Eq. 1 reproduces
them to about 1e-4 px.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gem4d_lite.geometry.camera import transform_points
from gem4d_lite.geometry.correspondence import decompose_pixel_motion, relative_camera_motion, scene_flow_in_camera
from gem4d_lite.world.ambiguity import AmbiguityPair, correspondence_error
from gem4d_lite.world.episode import Episode

TERMS = ("rotation", "translation", "object")
SWITCH_OF_TERM = {"rotation": "camera_rotation", "translation": "camera_translation", "object": "object_motion"}
# the colors of the paper's Eq. 1 annotations: R NavyBlue, T Plum, dX Mahogany, p_{t+1} Emerald
TERM_COLORS = {"rotation": "#006eb8", "translation": "#92268f", "object": "#a9341f"}
TRUE_COLOR, PREDICTED_COLOR = "#00a99a", "#ff8c00"


def _check_index(episode: Episode, point_index: int, frame: int) -> None:
    F, P = episode.tracks.shape[:2]
    if not 0 <= int(point_index) < P:
        raise IndexError(f"point_index {point_index} out of range: the episode has {P} tracks")
    if not 0 <= int(frame) < F - 1:
        raise IndexError(f"frame {frame} out of range: Eq. 1 needs frames t and t+1, so t lies in [0, {F - 2}]")


def _eq1_inputs(episode: Episode, i: int, t: int) -> dict:
    """Pixel (1, 2), depth (1,), K, R, T and scene flow (1, 3) of track i between frames t and t+1 (float64)."""
    X_t = episode.track_points[t, i:i + 1].astype(np.float64)  # (1, 3) world
    X_t1 = episode.track_points[t + 1, i:i + 1].astype(np.float64)
    cam_t = transform_points(np.linalg.inv(episode.world_T_cam[t]), X_t)
    R, T = relative_camera_motion(episode.world_T_cam[t], episode.world_T_cam[t + 1])
    return {
        "pixels_t": episode.tracks[t, i:i + 1].astype(np.float64),
        "depth_t": cam_t[:, 2],
        "K": np.asarray(episode.K, dtype=np.float64),
        "R": R,
        "T": T,
        "scene_flow": scene_flow_in_camera(X_t, X_t1, episode.world_T_cam[t + 1]),
    }


def eq1_steps(episode: Episode, point_index: int, frame: int) -> dict:
    """Eq. 1 evaluated from the inside out for track `point_index` from frame t = `frame` to t+1.

    Returns a dict, in evaluation order (vectors are (3,) float64, pixels (2,)):
    pixel_t p_t; homogeneous p~_t = (u, v, 1); ray K^-1 p~_t (z = 1); depth_t D (m);
    point_cam_t = D K^-1 p~_t (m, camera t); rotated = R (.); translated = (.) + T;
    moved = (.) + dX, the point in camera t+1; homogeneous_t1 = K (.); pixel_t1 = its first two
    coordinates divided by the third; pixel_t1_true, the stored track; residual_px, the distance.
    Also R (3, 3), T (3,), scene_flow (3,) and K (3, 3).
    """
    _check_index(episode, point_index, frame)
    x = _eq1_inputs(episode, int(point_index), int(frame))
    p = x["pixels_t"][0]
    homogeneous = np.array([p[0], p[1], 1.0])
    ray = np.linalg.solve(x["K"], homogeneous)
    D = float(x["depth_t"][0])
    point = D * ray
    rotated = x["R"] @ point
    translated = rotated + x["T"]
    moved = translated + x["scene_flow"][0]
    homogeneous_t1 = x["K"] @ moved
    pixel_t1 = homogeneous_t1[:2] / homogeneous_t1[2]
    true = episode.tracks[frame + 1, point_index].astype(np.float64)
    return {
        "pixel_t": p, "homogeneous": homogeneous, "ray": ray, "depth_t": D, "point_cam_t": point,
        "rotated": rotated, "translated": translated, "moved": moved, "homogeneous_t1": homogeneous_t1,
        "pixel_t1": pixel_t1, "pixel_t1_true": true, "residual_px": float(np.linalg.norm(pixel_t1 - true)),
        "R": x["R"], "T": x["T"], "scene_flow": x["scene_flow"][0], "K": x["K"],
    }


def eq1_terms(episode: Episode, point_index: int, frame: int, camera_rotation: bool = True,
              camera_translation: bool = True, object_motion: bool = True) -> dict:
    """Where each term of Eq. 1 moves track `point_index` from frame t = `frame` to t+1.

    Returns a dict:
      pixel_t (2,), depth_t (m), pixel_t1_true (2,) the stored track, visible_t / visible_t1,
      owner (the part the point is fixed to), R (3, 3), T (3,) m, scene_flow (3,) m,
      terms: {"rotation", "translation", "object", "total"} -> (2,) pixel displacements from
        `decompose_pixel_motion` (R first, then T, then dX; the three sum to "total"),
      switches: {"camera_rotation", "camera_translation", "object_motion"} -> bool,
      pixel_t1_predicted (2,) = pixel_t + the switched-on terms,
      error_px = |pixel_t1_predicted - pixel_t1_true|,
      eq1_residual_px = |pixel_t + total - pixel_t1_true| (all terms on; ~1e-4 px, float32 tracks).
    """
    _check_index(episode, point_index, frame)
    i, t = int(point_index), int(frame)
    x = _eq1_inputs(episode, i, t)
    terms = {k: v[0] for k, v in decompose_pixel_motion(**x).items()}
    switches = {"camera_rotation": bool(camera_rotation), "camera_translation": bool(camera_translation),
                "object_motion": bool(object_motion)}
    p_t = x["pixels_t"][0]
    predicted = p_t + sum((terms[k] for k in TERMS if switches[SWITCH_OF_TERM[k]]), np.zeros(2))
    true = episode.tracks[t + 1, i].astype(np.float64)
    return {
        "point_index": i, "frame": t, "owner": str(episode.track_owner[i]),
        "pixel_t": p_t, "depth_t": float(x["depth_t"][0]), "pixel_t1_true": true,
        "visible_t": bool(episode.visible[t, i]), "visible_t1": bool(episode.visible[t + 1, i]),
        "R": x["R"], "T": x["T"], "scene_flow": x["scene_flow"][0],
        "terms": terms, "switches": switches, "pixel_t1_predicted": predicted,
        "error_px": float(np.linalg.norm(predicted - true)),
        "eq1_residual_px": float(np.linalg.norm(p_t + terms["total"] - true)),
    }


# ----------------------------------------------------------------------------- choosing points


def _visible_pairs(episode: Episode, frame: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(frames t, point indices) where the point is visible in frames t and t+1."""
    both = episode.visible[:-1] & episode.visible[1:]  # (F-1, P)
    if frame is not None:
        _check_index(episode, 0, frame)
        mask = np.zeros_like(both)
        mask[frame] = both[frame]
        both = mask
    return np.nonzero(both)


def pick_moving_point(episode: Episode, frame: int | None = None) -> tuple[int, int]:
    """(point_index, frame t) of the visible point that moves farthest in the world between t and t+1.

    Searches every frame unless `frame` is given. Raises ValueError when no visible point moves.
    """
    frames, points = _visible_pairs(episode, frame)
    motion = np.linalg.norm(episode.track_points[frames + 1, points] - episode.track_points[frames, points], axis=-1)
    if len(motion) == 0 or motion.max() <= 0.0:
        raise ValueError("no visible track point moves in the world between two frames of this episode")
    k = int(np.argmax(motion))
    return int(points[k]), int(frames[k])


def pick_static_point(episode: Episode, frame: int | None = None) -> tuple[int, int]:
    """(point_index, frame t) of a visible point at rest in the world, with the largest pixel motion.

    Its motion is the camera's alone (rotation + translation terms). Raises ValueError if none exists.
    """
    frames, points = _visible_pairs(episode, frame)
    still = np.all(episode.track_points[frames + 1, points] == episode.track_points[frames, points], axis=-1)
    frames, points = frames[still], points[still]
    if len(points) == 0:
        raise ValueError("no visible track point stays at rest between two frames of this episode")
    pixel_motion = np.linalg.norm(episode.tracks[frames + 1, points] - episode.tracks[frames, points], axis=-1)
    k = int(np.argmax(pixel_motion))
    return int(points[k]), int(frames[k])


# ----------------------------------------------------------------------------- figures


def _draw_terms(ax, info: dict) -> None:
    """Chained arrows rotation -> translation -> object from p_t; switched-off terms dashed and faint."""
    start = info["pixel_t"].copy()
    for name in TERMS:
        step = info["terms"][name]
        on = info["switches"][SWITCH_OF_TERM[name]]
        ax.annotate("", xy=start + step, xytext=start,
                    arrowprops=dict(arrowstyle="->", color=TERM_COLORS[name], lw=1.8 if on else 1.0,
                                    linestyle="-" if on else "--", alpha=1.0 if on else 0.45))
        ax.plot([], [], color=TERM_COLORS[name], lw=1.8 if on else 1.0, linestyle="-" if on else "--",
                label=f"{name} {np.linalg.norm(step):.2f} px" + ("" if on else " (off)"))
        start = start + step
    ax.scatter(*info["pixel_t"], s=30, facecolors="none", edgecolors="black", linewidths=1.2, label="p_t")
    ax.scatter(*info["pixel_t1_true"], s=60, marker="o", facecolors="none", edgecolors=TRUE_COLOR,
               linewidths=2.0, label="true p_t+1")
    ax.scatter(*info["pixel_t1_predicted"], s=40, marker="x", color=PREDICTED_COLOR, linewidths=1.5,
               label="predicted")


def _draw_vectors(ax, info: dict) -> None:
    """The three terms as vectors from the origin (px), with the camera's sum R + T: a 1 px arrow made readable."""
    terms = info["terms"]
    camera = terms["rotation"] + terms["translation"]
    vectors = [("rotation", terms["rotation"], TERM_COLORS["rotation"], "-"),
               ("translation", terms["translation"], TERM_COLORS["translation"], "-"),
               ("R + T (camera)", camera, "black", ":"),
               ("object", terms["object"], TERM_COLORS["object"], "-")]
    extent = max(1.0, max(float(np.abs(v).max()) for _, v, _, _ in vectors)) * 1.25
    for name, v, color, style in vectors:
        on = name not in SWITCH_OF_TERM or info["switches"][SWITCH_OF_TERM[name]]
        ax.annotate("", xy=v, xytext=(0, 0), arrowprops=dict(arrowstyle="->", color=color, lw=1.8,
                                                             linestyle=style, alpha=1.0 if on else 0.45))
        ax.plot([], [], color=color, lw=1.8, linestyle=style, label=f"{name} {np.linalg.norm(v):.2f} px")
    ax.axhline(0, color="0.8", lw=0.6)
    ax.axvline(0, color="0.8", lw=0.6)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(extent, -extent)  # image rows grow downward, as in the frames
    ax.set_aspect("equal")
    ax.set_xlabel("du (px)", fontsize=8)
    ax.set_ylabel("dv (px)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), framealpha=0.9)
    ax.set_title("the terms, magnified", fontsize=9)


def eq1_figure(episode: Episode, point_index: int, frame: int, zoom_px: float = 8.0, **switches) -> Figure:
    """Frames t and t+1 of `episode` with Eq. 1's terms drawn as arrows for one track point.

    Left: frame t with p_t. Second: frame t+1 with the arrows (rotation, then translation, then
    object motion; switched-off terms dashed), the true p_{t+1} (circle) and the prediction (x).
    Third: the same, zoomed to +- `zoom_px` pixels around the motion (axes in px). Right: each term
    as a vector from the origin on its own px scale, with the camera's sum R + T (on the slow orbit
    the rotation and translation terms are each about a pixel and largely cancel). `switches` go to
    `eq1_terms`.
    """
    info = eq1_terms(episode, point_index, frame, **switches)
    t = info["frame"]
    fig = Figure(figsize=(14.0, 3.8), layout="constrained")
    axes = fig.subplots(1, 4)
    axes[0].imshow(episode.rgb[t], interpolation="nearest")
    axes[0].scatter(*info["pixel_t"], s=40, facecolors="none", edgecolors="white", linewidths=1.5)
    axes[0].set_title(f"frame t = {t}: p_t, depth {info['depth_t']:.3f} m", fontsize=9)
    for ax in axes[1:3]:
        ax.imshow(episode.rgb[t + 1], interpolation="nearest")
        _draw_terms(ax, info)
    axes[1].set_title(f"frame t+1 = {t + 1}", fontsize=9)
    corners = np.stack([info["pixel_t"], info["pixel_t1_true"], info["pixel_t1_predicted"]])
    lo, hi = corners.min(0) - zoom_px, corners.max(0) + zoom_px
    axes[2].set_xlim(lo[0], hi[0])
    axes[2].set_ylim(hi[1], lo[1])  # image rows grow downward
    axes[2].set_xlabel("u (px)", fontsize=8)
    axes[2].set_ylabel("v (px)", fontsize=8)
    axes[2].tick_params(labelsize=7)
    axes[2].set_title(f"zoom: error {info['error_px']:.3f} px", fontsize=9)
    _draw_vectors(axes[3], info)
    for ax in axes[:2]:
        ax.set_axis_off()
    fig.suptitle(f"track {info['point_index']} on '{info['owner']}'", fontsize=10)
    return fig


def ambiguity_figure(pair: AmbiguityPair, frame: int = -1) -> Figure:
    """One frame of both configurations: RGB A, RGB B, |A - B| (x 10), depth A, depth B, and the tracks.

    The track panel draws frame-0 -> `frame` paths of A (circles) and B (crosses) on B's image:
    the frames agree while the paths do not.
    """
    F = pair.rgb_a.shape[0]
    f = frame % F
    fig = Figure(figsize=(13.0, 2.9), layout="constrained")
    axes = fig.subplots(1, 6)
    diff = np.abs(pair.rgb_a[f].astype(np.int16) - pair.rgb_b[f].astype(np.int16)).max(-1)
    low = float(min(pair.depth_a[f].min(), pair.depth_b[f].min()))
    high = float(max(pair.depth_a[f].max(), pair.depth_b[f].max()))
    panels = [(pair.rgb_a[f], "A: rgb", {}), (pair.rgb_b[f], "B: rgb", {}),
              (np.clip(diff * 10, 0, 255), f"|A - B| x 10 (max {diff.max()})",
               {"cmap": "gray", "vmin": 0, "vmax": 255}),
              (pair.depth_a[f], "A: depth (m)", {"cmap": "viridis", "vmin": low, "vmax": high}),
              (pair.depth_b[f], "B: depth (m)", {"cmap": "viridis", "vmin": low, "vmax": high})]
    images = []
    for ax, (image, title, kw) in zip(axes, panels):
        images.append(ax.imshow(image, interpolation="nearest", **kw))
        ax.set_title(title, fontsize=8)
        ax.set_axis_off()
    fig.colorbar(images[2], ax=axes[2], shrink=0.8, label="|A - B| x 10 (levels)").ax.tick_params(labelsize=7)
    fig.colorbar(images[4], ax=list(axes[3:5]), shrink=0.8, label="depth (m)").ax.tick_params(labelsize=7)
    ax = axes[5]
    ax.imshow(pair.rgb_b[f], interpolation="nearest")
    moving = pair.visible[f] & (np.linalg.norm(pair.tracks_a[f] - pair.tracks_b[f], axis=-1) > 0.5)
    for k in np.nonzero(moving)[0]:
        ax.plot(pair.tracks_a[: f + 1, k, 0], pair.tracks_a[: f + 1, k, 1], color="white", lw=0.8)
        ax.plot(pair.tracks_b[: f + 1, k, 0], pair.tracks_b[: f + 1, k, 1], color="black", lw=0.8)
    ax.scatter(pair.tracks_a[f, moving, 0], pair.tracks_a[f, moving, 1], s=12, facecolors="none", edgecolors="white")
    ax.scatter(pair.tracks_b[f, moving, 0], pair.tracks_b[f, moving, 1], s=12, marker="x", color="black")
    ax.set_xlim(-0.5, pair.rgb_a.shape[2] - 0.5)
    ax.set_ylim(pair.rgb_a.shape[1] - 0.5, -0.5)
    ax.set_title("tracks: A (o) vs B (x)", fontsize=8)
    ax.set_axis_off()
    at_f = correspondence_error(pair.tracks_a[f], pair.tracks_b[f], pair.visible[f])
    fig.suptitle(f"{pair.description}: pixel loss {pair.pixel_loss():.2e}; correspondence error at frame {f} "
                 f"{at_f:.2f} px, mean over all frames {pair.correspondence_error():.2f} px "
                 "(every visible track)", fontsize=9)
    return fig
