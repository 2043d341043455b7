"""The loss lab on a few clips: the patch displacements are the tracks' own, alpha 0 gives no geometry gradient,
the pixel-equivalent tracks are as wrong as A and B differ, and a short run returns every measurement."""

import numpy as np
import pytest
import torch

from gem4d_lite.eval.loss_lab import LabConfig, LabModel, make_lab_data, patch_displacement, run_setting

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data():
    return make_lab_data(6, seed=3, num_tracks=96), make_lab_data(3, seed=4, num_tracks=96)


def test_patch_displacement_averages_the_tracks_of_a_patch():
    tracks = np.zeros((2, 3, 2), np.float32)
    tracks[0] = [[1, 1], [2, 2], [20, 1]]  # two tracks in patch 0, one in patch 1
    tracks[1] = tracks[0] + [[1, 0], [3, 0], [0, 5]]
    patch, disp, has = patch_displacement(tracks, np.ones((2, 3), bool), 32)
    assert patch.tolist() == [0, 0, 1]
    np.testing.assert_allclose(disp[0, 0], [2, 0])
    np.testing.assert_allclose(disp[0, 1], [0, 5])
    assert has[0].tolist() == [True, True, False, False]


def test_a_short_run_measures_everything(data):
    train, test = data
    zero = run_setting(LabConfig(alpha=0.0, steps=4, batch_size=4), train, test, record_every=2)
    assert all(r["geometry_norm"] == 0.0 for r in zero["rows"])
    one = run_setting(LabConfig(alpha=1.0, steps=4, batch_size=4), train, test, record_every=2)
    assert one["rows"][-1]["geometry_norm"] > 0
    for r in (zero, one):
        assert r["zero_motion_error_px"] > r["patch_oracle_error_px"] >= 0
        assert np.isfinite(r["tracking_error_px"]) and r["predicted_tracks"].shape == test.tracks.shape
    gap = np.linalg.norm(test.tracks[:, 1:] - test.tracks_a[:, 1:], axis=-1)[test.visible[:, 1:] & test.visible[:, :1]]
    assert abs(one["pixel_equivalent_error_px"] - gap.mean()) < 1e-6 and gap.mean() > 0.5


def test_the_control_gives_the_head_another_input():
    assert LabModel(LabConfig(), 48).from_input is None
    assert LabModel(LabConfig(geometry_reads="m_t + pixels"), 48).from_input is not None
    with pytest.raises(ValueError):
        LabModel(LabConfig(mid_block=5), 48)
