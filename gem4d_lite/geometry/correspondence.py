"""Where does a pixel go? The correspondence equation of the paper (Eq. 1).

A scene point seen at pixel p_t in frame t is seen in frame t+1 at

    p_{t+1} ~ K [ R D(p_t) K^-1 p~_t + T + dX ]

read from the inside out:

- ``p~_t = (u, v, 1)`` is the pixel in homogeneous coordinates and ``K^-1 p~_t`` its viewing
  ray in camera t, scaled so that z = 1;
- ``D(p_t)`` is the z-depth of the point (meters), so ``D K^-1 p~_t`` is the 3D point in camera t;
- ``(R, T)`` is the relative camera motion cam_{t+1} <- cam_t, i.e. the rotation and translation
  of the pose ``cam1_T_cam0 = inv(world_T_cam1) @ world_T_cam0``: it moves the point into
  camera t+1 as if the scene were static;
- ``dX`` is the scene flow: the point's own motion, expressed in the axes of camera t+1;
- ``K [.]`` followed by division by the third coordinate (the "~") gives the new pixel.

Four unknowns (D, R, T, dX) produce one observable (the pixel motion). The paper's first
lesson follows from that: a loss on pixels alone cannot tell them apart (see
``scale_ambiguity``). Conventions: OpenCV camera axes, pixel centers at integers (camera.py).
Functions take numpy arrays or torch tensors and return the kind they got.
"""

from __future__ import annotations

from typing import Optional, Union

import numpy as np
import torch

from .camera import project, unproject

Array = Union[np.ndarray, torch.Tensor]


# ----------------------------------------------------------------------------- small helpers


def _transpose(M: Array) -> Array:
    return M.transpose(-1, -2) if isinstance(M, torch.Tensor) else np.swapaxes(M, -1, -2)


def _rotate(R: Array, X: Array) -> Array:
    """R X for points stored as rows: X (..., N, 3), R (..., 3, 3) -> (..., N, 3)."""
    return X @ _transpose(R)


def _reference(*xs) -> Optional[torch.Tensor]:
    """The first torch tensor among the inputs (it decides dtype and device), or None for numpy."""
    return next((x for x in xs if isinstance(x, torch.Tensor)), None)


def _checked(x, name: str, tail: tuple[int, ...], ref: Optional[torch.Tensor]) -> Array:
    """``x`` as float64 numpy (or as a tensor like ``ref``), with last axes ``tail`` and finite values."""
    if ref is None:
        x = np.asarray(x, dtype=np.float64)
    else:
        dtype = ref.dtype if ref.is_floating_point() else torch.float64
        x = torch.as_tensor(x, dtype=dtype, device=ref.device)
    shape = tuple(x.shape)
    if len(shape) < len(tail) or shape[len(shape) - len(tail):] != tail:
        want = "(..., " + ", ".join(map(str, tail)) + ")" if tail else "(...)"
        raise ValueError(f"{name} must have shape {want}, got shape {shape}")
    finite = torch.isfinite(x).all() if isinstance(x, torch.Tensor) else np.isfinite(x).all()
    if not bool(finite):
        raise ValueError(f"{name} contains non-finite values (NaN or inf); shape {shape}")
    return x


def _eq1_inputs(pixels_t, depth_t, K, R, T, scene_flow):
    ref = _reference(pixels_t, depth_t, K, R, T, scene_flow)
    p = _checked(pixels_t, "pixels_t", (2,), ref)
    D = _checked(depth_t, "depth_t", (), ref)
    if tuple(D.shape) != tuple(p.shape[:-1]):
        raise ValueError(f"depth_t must have shape {tuple(p.shape[:-1])} to match pixels_t, got {tuple(D.shape)}")
    if not bool((D > 0).all()):
        raise ValueError("depth_t must be positive: it is the z-depth (meters) of points seen by camera t")
    K = _checked(K, "K", (3, 3), ref)
    if K.ndim != 2:
        raise ValueError(f"K must have shape (3, 3), got shape {tuple(K.shape)}")
    R = _checked(R, "R", (3, 3), ref)
    T = _checked(T, "T", (3,), ref)
    dX = None if scene_flow is None else _checked(scene_flow, "scene_flow", (3,), ref)
    if dX is not None and tuple(dX.shape[-2:]) != tuple(p.shape[-2:-1]) + (3,):
        raise ValueError(f"scene_flow must have shape (..., {p.shape[-2]}, 3) to match pixels_t, got {tuple(dX.shape)}")
    return p, D, K, R, T, dX


# ----------------------------------------------------------------------------- (R, T) and dX from poses


def relative_camera_motion(world_T_cam_t: Array, world_T_cam_t1: Array) -> tuple[Array, Array]:
    """(R (..., 3, 3), T (..., 3) in meters) of cam1_T_cam0 = inv(world_T_cam_t1) @ world_T_cam_t.

    With world_T_cam = [R_i, t_i]: R = R_1^T R_0 and T = R_1^T (t_0 - t_1).
    """
    ref = _reference(world_T_cam_t, world_T_cam_t1)
    P0 = _checked(world_T_cam_t, "world_T_cam_t", (4, 4), ref)
    P1 = _checked(world_T_cam_t1, "world_T_cam_t1", (4, 4), ref)
    R0, t0 = P0[..., :3, :3], P0[..., :3, 3]
    R1, t1 = P1[..., :3, :3], P1[..., :3, 3]
    R = _transpose(R1) @ R0
    T = ((t0 - t1)[..., None, :] @ R1)[..., 0, :]  # row-vector form of R_1^T (t_0 - t_1)
    return R, T


def scene_flow_in_camera(points_world_t: Array, points_world_t1: Array, world_T_cam_t1: Array) -> Array:
    """Scene flow dX (..., N, 3) in meters: the world motion X_{t+1} - X_t of each point, in camera t+1's axes.

    dX = R_{cam1<-world} (X_{t+1} - X_t), with R_{cam1<-world} = R_1^T. A displacement is a
    direction, so the translation of the camera plays no part.
    points_world_t, points_world_t1: (..., N, 3); world_T_cam_t1: (..., 4, 4).
    """
    ref = _reference(points_world_t, points_world_t1, world_T_cam_t1)
    X0 = _checked(points_world_t, "points_world_t", (3,), ref)
    X1 = _checked(points_world_t1, "points_world_t1", (3,), ref)
    if tuple(X0.shape) != tuple(X1.shape):
        raise ValueError(f"points_world_t {tuple(X0.shape)} and points_world_t1 {tuple(X1.shape)} must have one shape")
    P1 = _checked(world_T_cam_t1, "world_T_cam_t1", (4, 4), ref)
    return (X1 - X0) @ P1[..., :3, :3]  # row-vector form of R_1^T (X_{t+1} - X_t)


# ----------------------------------------------------------------------------- Eq. 1


def correspond(
    pixels_t: Array, depth_t: Array, K: Array, R: Array, T: Array, scene_flow: Optional[Array] = None
) -> tuple[Array, Array]:
    """Paper Eq. 1: pixels (N, 2) and z-depths (N,) in frame t+1 of points seen at ``pixels_t`` in frame t.

    pixels_t (N, 2) as (u, v); depth_t (N,) z-depth in meters (> 0); K (3, 3);
    R (3, 3), T (3,) the camera motion cam_{t+1} <- cam_t (see relative_camera_motion);
    scene_flow (N, 3) dX in camera t+1's axes, meters, or None for a static scene.
    Leading batch axes (..., N, 2) with R (..., 3, 3), T (..., 3) also work.

    Returns (pixels_t1 (N, 2), depth_t1 (N,)). A point with depth_t1 <= 0 is behind camera t+1:
    its pixel is meaningless (inf at exactly 0), so mask results with ``depth_t1 > 0``.
    """
    p, D, K, R, T, dX = _eq1_inputs(pixels_t, depth_t, K, R, T, scene_flow)
    X_t = unproject(p, D, K)  # D(p_t) K^-1 p~_t : the point in camera t
    X_t1 = _rotate(R, X_t) + T[..., None, :]  # R (.) + T : where it is in camera t+1 if it does not move
    if dX is not None:
        X_t1 = X_t1 + dX  # + dX : the point's own motion
    return project(X_t1, K)  # K [.] and the division by depth


def decompose_pixel_motion(
    pixels_t: Array, depth_t: Array, K: Array, R: Array, T: Array, scene_flow: Optional[Array] = None
) -> dict[str, Array]:
    """Split the pixel motion p_{t+1} - p_t into camera rotation, camera translation and object motion.

    Arguments as in ``correspond``. Returns a dict of (N, 2) pixel displacements:

    - ``rotation``: K R K^-1 p~_t - p_t, the infinite-depth homography (the limit D -> inf of Eq. 1).
      It does not depend on depth: a camera that only turns moves near and far points alike.
    - ``translation``: Eq. 1 with (R, T) and dX = 0, minus the rotation-only position. This is the
      parallax: it depends on depth (halve D and it changes) but only through T / D, so scaling
      D and T together leaves it unchanged.
    - ``object``: full Eq. 1 minus Eq. 1 with dX = 0: what the scene flow adds.
    - ``total``: p_{t+1} - p_t, equal to rotation + translation + object up to float rounding.

    The split depends on its order. Projection divides by depth, so the effects do not add: here R
    is applied first, then T, then dX, and each term is the change its step makes given the steps
    before it. Attributing T first (or dX before T) gives different terms with the same total; only
    the total is unique.
    """
    p, D, K, R, T, dX = _eq1_inputs(pixels_t, depth_t, K, R, T, scene_flow)
    ones = torch.ones_like(D) if isinstance(D, torch.Tensor) else np.ones_like(D)
    p_rotation_only, _ = project(_rotate(R, unproject(p, ones, K)), K)  # K R K^-1 p~_t
    p_static, _ = correspond(p, D, K, R, T)  # add T
    p_full = p_static if dX is None else correspond(p, D, K, R, T, dX)[0]  # add dX
    return {
        "rotation": p_rotation_only - p,
        "translation": p_static - p_rotation_only,
        "object": p_full - p_static,
        "total": p_full - p,
    }


def scale_ambiguity(
    depth: Array, T: Array, scene_flow: Optional[Array], scale: float
) -> tuple[Array, Array, Optional[Array]]:
    """(depth * s, T * s, scene_flow * s): a different scene that produces exactly the same pixels.

    In Eq. 1, R D K^-1 p~ + T + dX is a 3D point; multiplying D, T and dX by s > 0 multiplies that
    point by s, and the projection K [.] divides by its depth, so s cancels: p_{t+1} is unchanged
    while every depth (at t and at t+1) is multiplied by s. A loss on pixels therefore cannot see
    the metric scale of the scene, the camera motion or the object motion: a small scene close to
    the camera and a large one far away give the same video. This is one of the paper's lessons:
    a representation that knows depth (or camera motion) in meters fixes what pixels leave free.

    depth (...), T (..., 3), scene_flow (..., 3) or None (returned as None); scale s > 0.
    """
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be a finite positive number, got {scale}")
    return depth * scale, T * scale, (None if scene_flow is None else scene_flow * scale)
