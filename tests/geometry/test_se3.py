"""SO(3)/SE(3) helpers against scipy.spatial.transform and closed-form identities."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from gem4d_lite.geometry import se3

ANGLES = [0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3, 0.1, 1.0, 2.0, 3.0, np.pi - 1e-2, np.pi - 1e-5, np.pi - 1e-8, np.pi - 1e-11]


def _unit(rng, n):
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def _random_pose(rng, size=None):
    shape = () if size is None else (size,)
    return se3.make_pose(se3.random_rotation(rng, size), rng.uniform(-2, 2, shape + (3,)))


# ----------------------------------------------------------------------------- exp / log


@pytest.mark.parametrize("angle", ANGLES)
def test_exp_log_match_scipy_across_angles(rng, angle):
    rotvecs = _unit(rng, 20) * angle
    R_ref = Rotation.from_rotvec(rotvecs).as_matrix()
    np.testing.assert_allclose(se3.so3_exp(rotvecs), R_ref, atol=1e-12, rtol=0)
    np.testing.assert_allclose(se3.so3_log(R_ref), Rotation.from_matrix(R_ref).as_rotvec(), atol=1e-8, rtol=0)
    # the angle itself is recovered to far better than 1e-8, even next to 0 and pi
    np.testing.assert_allclose(np.linalg.norm(se3.so3_log(R_ref), axis=-1), angle, atol=1e-12, rtol=0)


def test_log_at_exactly_pi_returns_a_valid_rotation_vector():
    # at pi, +axis and -axis are the same rotation; either answer is correct
    for axis in [np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([1.0, 2.0, -2.0]) / 3.0]:
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        w = se3.so3_log(R)
        assert np.linalg.norm(w) == pytest.approx(np.pi, abs=1e-12)
        assert abs(abs(w @ axis) - np.pi) < 1e-10
        np.testing.assert_allclose(se3.so3_exp(w), R, atol=1e-12)


def test_log_inverts_exp_on_random_rotations(rng):
    R = se3.random_rotation(rng, 500)
    np.testing.assert_allclose(se3.so3_exp(se3.so3_log(R)), R, atol=1e-12)
    assert np.all(np.linalg.norm(se3.so3_log(R), axis=-1) <= np.pi + 1e-12)


def test_exp_of_small_rotvec_is_first_order_accurate():
    w = np.array([1e-7, -2e-7, 3e-7])
    # R = I + [w]x + O(|w|^2); the second-order term is ~1e-13
    np.testing.assert_allclose(se3.so3_exp(w), np.eye(3) + se3.skew(w), atol=1e-13, rtol=0)


def test_skew_is_cross_product(rng):
    w, v = rng.standard_normal((2, 7, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", se3.skew(w), v), np.cross(w, v), atol=1e-14)


# ----------------------------------------------------------------------------- distances and interpolation


def test_geodesic_distance_matches_scipy_relative_magnitude(rng):
    R1 = se3.random_rotation(rng, 200)
    R2 = se3.random_rotation(rng, 200)
    expected = (Rotation.from_matrix(R1).inv() * Rotation.from_matrix(R2)).magnitude()
    np.testing.assert_allclose(se3.geodesic_distance(R1, R2), expected, atol=1e-9)


def test_geodesic_distance_is_precise_for_tiny_angles(rng):
    R1 = se3.random_rotation(rng, 10)
    for angle in [1e-9, 1e-7, 1e-5]:
        R2 = R1 @ se3.so3_exp(_unit(rng, 10) * angle)
        # relative accuracy 1e-6 at 1e-9 rad; the arccos formula would return 0 or ~2e-8 here
        np.testing.assert_allclose(se3.geodesic_distance(R1, R2), angle, rtol=1e-6)
    assert np.all(se3.geodesic_distance(R1, R1) == 0.0)


def test_slerp_matches_scipy_slerp(rng):
    R0 = se3.random_rotation(rng, 50)
    R1 = se3.random_rotation(rng, 50)
    s = np.array([0.0, 0.1, 0.37, 0.5, 0.9, 1.0])
    for i in range(50):
        ref = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([R0[i], R1[i]])))(s).as_matrix()
        np.testing.assert_allclose(se3.slerp(R0[i], R1[i], s), ref, atol=1e-10)


def test_slerp_broadcasts_s_over_batch_and_moves_at_constant_speed(rng):
    R0 = se3.random_rotation(rng, 8)
    R1 = se3.random_rotation(rng, 8)
    s = rng.uniform(0, 1, 8)
    out = se3.slerp(R0, R1, s)
    assert out.shape == (8, 3, 3)
    total = se3.geodesic_distance(R0, R1)
    np.testing.assert_allclose(se3.geodesic_distance(R0, out), s * total, atol=1e-9)
    np.testing.assert_allclose(se3.geodesic_distance(out, R1), (1 - s) * total, atol=1e-9)
    np.testing.assert_allclose(se3.slerp(R0, R1, 0.0), R0, atol=1e-12)
    np.testing.assert_allclose(se3.slerp(R0, R1, 1.0), R1, atol=1e-10)


def test_interpolate_pose_is_linear_in_translation(rng):
    T0, T1 = _random_pose(rng), _random_pose(rng)
    mid = se3.interpolate_pose(T0, T1, 0.25)
    np.testing.assert_allclose(mid[:3, 3], 0.75 * T0[:3, 3] + 0.25 * T1[:3, 3], atol=1e-14)
    np.testing.assert_allclose(mid[:3, :3], se3.slerp(T0[:3, :3], T1[:3, :3], 0.25), atol=1e-14)
    np.testing.assert_allclose(mid[3], [0, 0, 0, 1])
    assert se3.interpolate_pose(T0, T1, np.linspace(0, 1, 5)).shape == (5, 4, 4)


# ----------------------------------------------------------------------------- constructors


def test_axis_rotations_follow_the_right_hand_rule():
    q = np.pi / 2
    np.testing.assert_allclose(se3.rotation_z(q) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(se3.rotation_x(q) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(se3.rotation_y(q) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(se3.rotation_about_axis(np.array([0, 0, 5.0]), 0.3), se3.rotation_z(0.3), atol=1e-15)
    np.testing.assert_allclose(
        se3.rotation_about_axis(np.array([1.0, 1.0, 0.0]), 0.7),
        Rotation.from_rotvec(0.7 * np.array([1, 1, 0]) / np.sqrt(2)).as_matrix(),
        atol=1e-14,
    )
    assert se3.rotation_z(np.linspace(0, 1, 4)).shape == (4, 3, 3)


def test_random_rotation_shapes_are_rotations_and_are_uniform(rng):
    assert se3.random_rotation(rng).shape == (3, 3)
    assert se3.random_rotation(rng, (2, 3)).shape == (2, 3, 3, 3)
    R = se3.random_rotation(rng, 20000)
    assert se3.is_rotation(R, atol=1e-12)
    # Haar measure: E[R] = 0 and the angle has density (1 - cos) / pi, whose mean is pi/2 + 2/pi
    assert np.abs(R.mean(axis=0)).max() < 0.02
    angles = np.linalg.norm(se3.so3_log(R), axis=-1)
    assert angles.mean() == pytest.approx(np.pi / 2 + 2 / np.pi, abs=0.02)
    np.testing.assert_array_equal(
        se3.random_rotation(np.random.default_rng(7), 3), se3.random_rotation(np.random.default_rng(7), 3)
    )


def test_is_rotation_and_orthonormalize(rng):
    R = se3.random_rotation(rng, 10)
    assert se3.is_rotation(R)
    assert not se3.is_rotation(-R)  # orthogonal but det = -1
    assert not se3.is_rotation(R * 1.01)
    noisy = R + 1e-3 * rng.standard_normal(R.shape)
    fixed = se3.orthonormalize(noisy)
    assert se3.is_rotation(fixed, atol=1e-12)
    assert np.abs(fixed - R).max() < 5e-3
    reflected = R.copy()
    reflected[:, :, 0] *= -1  # an improper matrix projects to a proper rotation
    assert se3.is_rotation(se3.orthonormalize(reflected), atol=1e-12)
    np.testing.assert_allclose(se3.orthonormalize(R), R, atol=1e-12)


def test_quaternion_borders_use_scipy_xyzw(rng):
    T = _random_pose(rng, 6)
    q = se3.pose_to_quat_xyzw(T)
    assert q.shape == (6, 4)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), T[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(se3.quat_xyzw_to_rotation(q), T[:, :3, :3], atol=1e-12)
    # (x, y, z, w) order: the identity is (0, 0, 0, 1), a quarter turn about z is (0, 0, sin 45, cos 45)
    np.testing.assert_allclose(se3.pose_to_quat_xyzw(np.eye(4)), [0, 0, 0, 1])
    np.testing.assert_allclose(
        se3.quat_xyzw_to_rotation(np.array([0, 0, np.sqrt(0.5), np.sqrt(0.5)])), se3.rotation_z(np.pi / 2), atol=1e-15
    )


# ----------------------------------------------------------------------------- poses


def test_invert_and_compose_identities(rng):
    A_T_B = _random_pose(rng, 5)
    B_T_C = _random_pose(rng, 5)
    C_T_D = _random_pose(rng, 5)
    eye = np.broadcast_to(np.eye(4), (5, 4, 4))
    np.testing.assert_allclose(se3.compose(A_T_B, se3.invert_pose(A_T_B)), eye, atol=1e-12)
    np.testing.assert_allclose(se3.invert_pose(A_T_B), np.linalg.inv(A_T_B), atol=1e-12)
    np.testing.assert_allclose(se3.invert_pose(se3.compose(A_T_B, B_T_C)),
                               se3.compose(se3.invert_pose(B_T_C), se3.invert_pose(A_T_B)), atol=1e-12)
    np.testing.assert_allclose(se3.compose(A_T_B, B_T_C, C_T_D), A_T_B @ B_T_C @ C_T_D, atol=1e-12)
    # a point in D, mapped to A, equals chaining the maps one by one
    x_D = np.array([0.3, -0.2, 1.5, 1.0])
    chained = A_T_B[2] @ (B_T_C[2] @ (C_T_D[2] @ x_D))
    np.testing.assert_allclose(se3.compose(A_T_B, B_T_C, C_T_D)[2] @ x_D, chained, atol=1e-12)


def test_make_pose_broadcasts_and_batches_with_extra_axes(rng):
    R = se3.random_rotation(rng, (2, 3))
    t = rng.standard_normal(3)
    T = se3.make_pose(R, t)
    assert T.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(T[1, 2, :3, 3], t)
    np.testing.assert_allclose(T[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], (2, 3, 4)))
    assert se3.invert_pose(T).shape == (2, 3, 4, 4)
    assert se3.so3_log(R).shape == (2, 3, 3)
    assert se3.geodesic_distance(R, R[0]).shape == (2, 3)


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: se3.make_pose(np.eye(4), np.zeros(3)), "R"),
        (lambda: se3.make_pose(np.eye(3), np.zeros(4)), "t"),
        (lambda: se3.invert_pose(np.eye(3)), "T"),
        (lambda: se3.compose(np.eye(4), np.eye(3)), "poses[1]"),
        (lambda: se3.so3_exp(np.zeros(4)), "rotvec"),
        (lambda: se3.so3_log(np.zeros((3, 2))), "R"),
        (lambda: se3.geodesic_distance(np.eye(3), np.zeros(9)), "R2"),
        (lambda: se3.skew(np.zeros(2)), "w"),
        (lambda: se3.pose_to_quat_xyzw(np.eye(3)), "T"),
        (lambda: se3.quat_xyzw_to_rotation(np.zeros(3)), "q"),
        (lambda: se3.is_rotation(np.eye(4)), "R"),
    ],
)
def test_bad_shapes_raise_with_name_and_shape(call, name):
    with pytest.raises(ValueError, match=r"\(") as err:
        call()
    assert str(err.value).startswith(name + " ")
    assert "shape" in str(err.value)


@pytest.mark.parametrize(
    "call",
    [
        lambda: se3.so3_exp(np.array([0.1, np.nan, 0.0])),
        lambda: se3.so3_log(np.full((3, 3), np.inf)),
        lambda: se3.make_pose(np.eye(3), np.array([0.0, np.nan, 0.0])),
        lambda: se3.slerp(np.eye(3), np.eye(3), np.nan),
        lambda: se3.invert_pose(np.where(np.eye(4) > 0, np.nan, 0.0)),
        lambda: se3.geodesic_distance(np.eye(3), np.full((3, 3), np.nan)),
    ],
)
def test_non_finite_input_raises(call):
    with pytest.raises(ValueError, match="non-finite"):
        call()


def test_degenerate_inputs_raise():
    with pytest.raises(ValueError, match="axis"):
        se3.rotation_about_axis(np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="zero quaternion"):
        se3.quat_xyzw_to_rotation(np.zeros(4))
    with pytest.raises(ValueError, match="at least one"):
        se3.compose()


# ---------------------------------------------------------------------- registration
def test_kabsch_matches_scipy_align_vectors_and_recovers_a_pose():
    from scipy.spatial.transform import Rotation

    from gem4d_lite.geometry.registration import kabsch

    rng = np.random.default_rng(4)
    src = rng.normal(size=(40, 3))
    R_true = Rotation.random(random_state=5).as_matrix()
    dst = src @ R_true.T + np.array([0.3, -0.2, 1.0])
    pose = kabsch(src, dst)
    assert np.allclose(pose[:3, :3], R_true, atol=1e-10) and np.allclose(pose[:3, 3], [0.3, -0.2, 1.0])
    noisy = dst + rng.normal(scale=0.01, size=dst.shape)
    centered_src, centered_dst = src - src.mean(0), noisy - noisy.mean(0)
    reference, _ = Rotation.align_vectors(centered_dst, centered_src)
    assert np.allclose(kabsch(src, noisy)[:3, :3], reference.as_matrix(), atol=1e-9)


def test_kabsch_never_returns_a_reflection():
    from gem4d_lite.geometry.registration import kabsch

    src = np.random.default_rng(0).normal(size=(10, 3))
    mirrored = src * np.array([1.0, 1.0, -1.0])
    assert np.linalg.det(kabsch(src, mirrored)[:3, :3]) == pytest.approx(1.0)


def test_ransac_ignores_outliers_and_bad_input_is_refused():
    from gem4d_lite.geometry.registration import kabsch, ransac_rigid

    rng = np.random.default_rng(1)
    src = rng.uniform(-0.2, 0.2, size=(60, 3))
    dst = src + np.array([0.05, 0.0, 0.02])
    dst[:15] += rng.uniform(0.1, 0.3, size=(15, 3))
    pose, inliers = ransac_rigid(src, dst, 0.005, rng)
    assert np.allclose(pose[:3, 3], [0.05, 0.0, 0.02], atol=1e-9) and inliers.sum() == 45
    with pytest.raises(ValueError, match="at least 3"):
        kabsch(src[:2], dst[:2])
    with pytest.raises(ValueError, match="must both be"):
        kabsch(src, dst[:, :2])
