"""Rigid motions: SO(3) rotations and SE(3) poses as numpy float64 arrays.

Conventions (docs/design.md §4 Conventions):

- A pose is a 4x4 homogeneous matrix named ``A_T_B``: it maps points given in frame B
  to frame A, ``x_A = R x_B + t``. Poses compose like their names: ``A_T_C = A_T_B @ B_T_C``.
- Batches put the matrix axes last: rotations are (..., 3, 3), poses (..., 4, 4),
  rotation vectors (axis * angle, radians) (..., 3). Every function accepts batches.
- Quaternions appear only at library borders, in scipy's (x, y, z, w) order.

Bad shapes and non-finite input raise ``ValueError`` naming the argument and its shape.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# Below this angle (radians) the Taylor series replace sin(theta)/theta and friends.
_SMALL_ANGLE = 1e-4
# Above pi minus this angle, so3_log reads the axis from the symmetric part of R.
_NEAR_PI = 1e-2


def _checked(x, name: str, tail: tuple[int, ...]) -> np.ndarray:
    """``x`` as a float64 array whose last axes are ``tail``; raises ValueError otherwise or on NaN/inf."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tail:
        want = "(..., " + ", ".join(map(str, tail)) + ")" if tail else "scalar or array"
        raise ValueError(f"{name} must have shape {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf); shape {arr.shape}")
    return arr


def _transpose(M: np.ndarray) -> np.ndarray:
    return np.swapaxes(M, -1, -2)


# ----------------------------------------------------------------------------- poses


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Pose (..., 4, 4) from rotation R (..., 3, 3) and translation t (..., 3) in meters (batch axes broadcast)."""
    R = _checked(R, "R", (3, 3))
    t = _checked(t, "t", (3,))
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse (..., 4, 4) of a rigid pose (..., 4, 4) in closed form: B_T_A = [R^T, -R^T t]."""
    T = _checked(T, "T", (4, 4))
    R_inv = _transpose(T[..., :3, :3])
    t = T[..., :3, 3]
    return make_pose(R_inv, -np.einsum("...ij,...j->...i", R_inv, t))


def compose(*poses: np.ndarray) -> np.ndarray:
    """Product of poses from left to right: compose(A_T_B, B_T_C, C_T_D) = A_T_D; shapes (..., 4, 4) broadcast."""
    if not poses:
        raise ValueError("compose needs at least one pose")
    result = _checked(poses[0], "poses[0]", (4, 4))
    for i, pose in enumerate(poses[1:], start=1):
        result = result @ _checked(pose, f"poses[{i}]", (4, 4))
    return result


# ----------------------------------------------------------------------------- SO(3)


def skew(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrices [w]_x (..., 3, 3) of vectors w (..., 3), so that [w]_x v = w x v."""
    w = _checked(w, "w", (3,))
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )


def so3_exp(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (axis * angle in radians).

    Rodrigues: R = I + A [w]_x + B [w]_x^2 with A = sin(theta)/theta, B = (1 - cos(theta))/theta^2;
    both come from Taylor series for tiny angles so that the result stays exact near zero.
    """
    w = _checked(rotvec, "rotvec", (3,))
    theta = np.linalg.norm(w, axis=-1)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    th2 = theta**2
    A = np.where(small, 1.0 - th2 / 6.0 + th2**2 / 120.0, np.sin(safe) / safe)
    # 1 - cos(theta) = 2 sin^2(theta / 2) avoids the cancellation of 1 - cos.
    B = np.where(small, 0.5 - th2 / 24.0 + th2**2 / 720.0, 2.0 * np.sin(0.5 * safe) ** 2 / safe**2)
    W = skew(w)
    return np.eye(3) + A[..., None, None] * W + B[..., None, None] * (W @ W)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3), angle in [0, pi], of rotation matrices (..., 3, 3).

    The angle is atan2(sin, cos) with sin read from the antisymmetric part and cos from the trace,
    which is accurate for every angle. The axis comes from the antisymmetric part
    v = vee(R - R^T) = 2 sin(theta) axis, except near pi, where v vanishes: there the axis is read
    from the symmetric part (R + R^T)/2 = cos(theta) I + (1 - cos(theta)) axis axis^T (its largest
    diagonal entry gives the best-conditioned column), with the sign taken from v.
    At exactly pi both signs are the same rotation; the result is one of them.
    """
    R = _checked(R, "R", (3, 3))
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin_theta = 0.5 * np.linalg.norm(v, axis=-1)
    cos_theta = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin_theta, cos_theta)

    # Generic and small angles: w = theta / (2 sin theta) * v, with theta / sin theta by Taylor near 0.
    small = theta < _SMALL_ANGLE
    safe_sin = np.where(small, 1.0, sin_theta)
    th2 = theta**2
    factor = np.where(small, 0.5 * (1.0 + th2 / 6.0 + 7.0 * th2**2 / 360.0), 0.5 * theta / safe_sin)
    w = factor[..., None] * v

    # Near pi: axis axis^T = (S - cos(theta) I) / (1 - cos(theta)).
    near_pi = theta > np.pi - _NEAR_PI
    if np.any(near_pi):
        S = 0.5 * (R + _transpose(R))
        one_minus_cos = np.where(near_pi, 1.0 - cos_theta, 1.0)  # about 2 where it is used
        outer = (S - cos_theta[..., None, None] * np.eye(3)) / one_minus_cos[..., None, None]
        diag = np.diagonal(outer, axis1=-2, axis2=-1)
        k = np.argmax(diag, axis=-1)
        column = np.take_along_axis(outer, k[..., None, None], axis=-1)[..., 0]  # (..., 3)
        norm = np.linalg.norm(column, axis=-1, keepdims=True)
        axis = column / np.where(norm > 0.0, norm, 1.0)
        sign = np.where(np.sum(axis * v, axis=-1) < 0.0, -1.0, 1.0)
        w = np.where(near_pi[..., None], (sign * theta)[..., None] * axis, w)
    return w


def geodesic_distance(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """Rotation angle (...,) in radians, in [0, pi], between rotations R1 and R2 (..., 3, 3).

    ||R2 - R1||_F = 2 sqrt(2) sin(theta / 2), so theta = 2 asin(||R2 - R1||_F / (2 sqrt 2)).
    This is more precise for close rotations than arccos((tr(R1^T R2) - 1) / 2).
    """
    R1 = _checked(R1, "R1", (3, 3))
    R2 = _checked(R2, "R2", (3, 3))
    frob = np.linalg.norm(R2 - R1, axis=(-2, -1))
    return 2.0 * np.arcsin(np.clip(frob / (2.0 * np.sqrt(2.0)), 0.0, 1.0))


def slerp(R0: np.ndarray, R1: np.ndarray, s: float | np.ndarray) -> np.ndarray:
    """Geodesic interpolation R0 exp(s log(R0^T R1)) (..., 3, 3); s = 0 gives R0, s = 1 gives R1.

    R0, R1: (..., 3, 3). s: scalar or array (...) that broadcasts against the batch axes.
    Follows the shorter arc; at a relative angle of exactly pi the direction is arbitrary.
    """
    R0 = _checked(R0, "R0", (3, 3))
    R1 = _checked(R1, "R1", (3, 3))
    s = _checked(s, "s", ())
    relative = so3_log(_transpose(R0) @ R1)
    return R0 @ so3_exp(s[..., None] * relative)


def interpolate_pose(T0: np.ndarray, T1: np.ndarray, s: float | np.ndarray) -> np.ndarray:
    """Pose (..., 4, 4) between T0 and T1 (..., 4, 4): translation linear in s, rotation by slerp."""
    T0 = _checked(T0, "T0", (4, 4))
    T1 = _checked(T1, "T1", (4, 4))
    s = _checked(s, "s", ())
    t = (1.0 - s[..., None]) * T0[..., :3, 3] + s[..., None] * T1[..., :3, 3]
    return make_pose(slerp(T0[..., :3, :3], T1[..., :3, :3], s), t)


def rotation_about_axis(axis: np.ndarray, angle: float | np.ndarray) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` radians about ``axis`` (3,) (right-hand rule; any nonzero length).

    Batches broadcast: axis (..., 3) and angle (...) give (..., 3, 3).
    """
    axis = _checked(axis, "axis", (3,))
    angle = _checked(angle, "angle", ())
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError(f"axis must be nonzero, got {axis.tolist()}")
    return so3_exp(axis / norm * angle[..., None])


def rotation_x(angle: float | np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) by ``angle`` radians (scalar or (...)) about the x axis."""
    return rotation_about_axis(np.array([1.0, 0.0, 0.0]), angle)


def rotation_y(angle: float | np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) by ``angle`` radians (scalar or (...)) about the y axis."""
    return rotation_about_axis(np.array([0.0, 1.0, 0.0]), angle)


def rotation_z(angle: float | np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) by ``angle`` radians (scalar or (...)) about the z axis."""
    return rotation_about_axis(np.array([0.0, 0.0, 1.0]), angle)


def random_rotation(rng: np.random.Generator, size: int | tuple[int, ...] | None = None) -> np.ndarray:
    """Rotations drawn uniformly (Haar measure) from SO(3): (3, 3) if size is None, else (*size, 3, 3).

    A 4D standard normal vector, normalized, is a uniform unit quaternion, hence a uniform rotation.
    """
    shape = () if size is None else ((size,) if np.isscalar(size) else tuple(size))
    q = rng.standard_normal(shape + (4,)).reshape(-1, 4)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return Rotation.from_quat(q).as_matrix().reshape(shape + (3, 3))


def is_rotation(R: np.ndarray, atol: float = 1e-6) -> bool:
    """True when every matrix in R (..., 3, 3) satisfies R^T R = I and det R = +1 within ``atol``."""
    R = _checked(R, "R", (3, 3))
    orthogonal = np.allclose(_transpose(R) @ R, np.eye(3), atol=atol, rtol=0.0)
    return bool(orthogonal and np.allclose(np.linalg.det(R), 1.0, atol=atol, rtol=0.0))


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) (..., 3, 3) to matrices R (..., 3, 3), by SVD: U diag(1, 1, det) V^T."""
    R = _checked(R, "R", (3, 3))
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


# ----------------------------------------------------------------------------- library borders


def pose_to_quat_xyzw(T: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) in scipy's (x, y, z, w) order of the rotations of poses T (..., 4, 4)."""
    T = _checked(T, "T", (4, 4))
    batch = T.shape[:-2]
    return Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(batch + (4,))


def quat_xyzw_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) of quaternions q (..., 4) in scipy's (x, y, z, w) order (normalized first)."""
    q = _checked(q, "q", (4,))
    if np.any(np.linalg.norm(q, axis=-1) < 1e-12):
        raise ValueError(f"q contains a zero quaternion; shape {q.shape}")
    batch = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(batch + (3, 3))
