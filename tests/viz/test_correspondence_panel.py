"""Eq. 1 panel: the terms reproduce the exact tracks, the switches remove what they should, figures draw."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gem4d_lite.viz.correspondence_panel import (  # noqa: E402
    ambiguity_figure,
    eq1_figure,
    eq1_steps,
    eq1_terms,
    pick_moving_point,
    pick_static_point,
)
from gem4d_lite.world.ambiguity import textureless_slide_pair  # noqa: E402
from gem4d_lite.world.episode import WorldConfig, make_episode  # noqa: E402


@pytest.fixture(scope="module")
def episode():
    return make_episode("pick_up_block", 0, WorldConfig(num_frames=5, num_tracks=128))


def visible_pairs(episode):
    f, p = np.nonzero(episode.visible[:-1] & episode.visible[1:])
    return list(zip(p.tolist(), f.tolist()))


def test_all_terms_on_reproduce_every_visible_track(episode):
    pairs = visible_pairs(episode)
    assert len(pairs) > 100
    errors = [eq1_terms(episode, p, f)["error_px"] for p, f in pairs]
    assert max(errors) < 1e-3  # measured ~4e-6 px: float32 tracks


def test_terms_sum_to_total_and_total_is_the_track_motion(episode):
    for p, f in visible_pairs(episode)[::7]:
        info = eq1_terms(episode, p, f)
        terms = info["terms"]
        summed = terms["rotation"] + terms["translation"] + terms["object"]
        np.testing.assert_allclose(summed, terms["total"], atol=1e-9)
        np.testing.assert_allclose(info["pixel_t"] + terms["total"], episode.tracks[f + 1, p], atol=1e-3)


def test_object_switch_matters_for_a_moving_point_only(episode):
    p, f = pick_moving_point(episode)
    assert not episode.track_owner[p] == "table"
    on = eq1_terms(episode, p, f)
    off = eq1_terms(episode, p, f, object_motion=False)
    assert np.linalg.norm(on["scene_flow"]) > 0.005  # meters
    assert off["error_px"] > 2.0
    np.testing.assert_allclose(off["error_px"], np.linalg.norm(on["terms"]["object"]), rtol=1e-6)

    q, g = pick_static_point(episode)
    assert episode.track_owner[q] == "table"
    on = eq1_terms(episode, q, g)
    off = eq1_terms(episode, q, g, object_motion=False)
    np.testing.assert_allclose(on["terms"]["object"], 0.0, atol=1e-9)
    np.testing.assert_allclose(off["pixel_t1_predicted"], on["pixel_t1_predicted"], atol=1e-9)
    assert off["error_px"] < 1e-3


def test_camera_switches_remove_their_terms(episode):
    q, g = pick_static_point(episode)
    full = eq1_terms(episode, q, g)
    no_rotation = eq1_terms(episode, q, g, camera_rotation=False)
    no_camera = eq1_terms(episode, q, g, camera_rotation=False, camera_translation=False)
    removed = full["pixel_t1_predicted"] - no_rotation["pixel_t1_predicted"]
    np.testing.assert_allclose(removed, full["terms"]["rotation"])
    np.testing.assert_allclose(no_camera["pixel_t1_predicted"], full["pixel_t"])  # a static point, camera off: it stays
    assert no_camera["error_px"] == pytest.approx(np.linalg.norm(full["terms"]["total"]), rel=1e-6, abs=1e-6)
    assert no_camera["error_px"] > 0.5  # the orbiting camera moves table points by pixels


def test_steps_follow_eq1(episode):
    p, f = pick_moving_point(episode)
    s = eq1_steps(episode, p, f)
    np.testing.assert_allclose(s["ray"][2], 1.0)
    np.testing.assert_allclose(s["point_cam_t"], s["depth_t"] * s["ray"])
    np.testing.assert_allclose(s["moved"], s["R"] @ s["point_cam_t"] + s["T"] + s["scene_flow"])
    # the point in camera t+1 is the track's world point seen from camera t+1
    cam1 = np.linalg.inv(episode.world_T_cam[f + 1]) @ np.append(episode.track_points[f + 1, p], 1.0)
    np.testing.assert_allclose(s["moved"], cam1[:3], atol=1e-5)
    assert s["residual_px"] < 1e-3


def test_bad_indices_raise(episode):
    F, P = episode.tracks.shape[:2]
    with pytest.raises(IndexError, match="frame"):
        eq1_terms(episode, 0, F - 1)  # no frame t+1
    with pytest.raises(IndexError, match="point_index"):
        eq1_terms(episode, P, 0)


def test_figures_smoke(episode):
    p, f = pick_moving_point(episode)
    fig = eq1_figure(episode, p, f, object_motion=False)
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    vectors = fig.axes[3]
    assert vectors.get_xlabel() == "du (px)" and vectors.get_ylabel() == "dv (px)"
    info = eq1_terms(episode, p, f)
    camera = np.linalg.norm(info["terms"]["rotation"] + info["terms"]["translation"])
    assert any(f"R + T (camera) {camera:.2f} px" == t.get_text() for t in vectors.get_legend().get_texts())
    # the magnified panel shows a 1 px term at least a tenth of its width
    assert np.diff(vectors.get_xlim())[0] <= 12.5 * max(1.0, max(np.abs(v).max() for v in info["terms"].values()))


def test_ambiguity_figure_has_scales_and_a_per_frame_title():
    pair = textureless_slide_pair(num_frames=3, num_tracks=32)
    fig = ambiguity_figure(pair)
    assert isinstance(fig, Figure) and len(fig.axes) == 8  # six panels and two colorbars
    labels = [ax.get_ylabel() for ax in fig.axes[6:]]
    assert labels == ["|A - B| x 10 (levels)", "depth (m)"]
    last = np.linalg.norm(pair.tracks_a[-1] - pair.tracks_b[-1], axis=-1)[pair.visible[-1]].mean()
    assert f"at frame 2 {last:.2f} px" in fig.get_suptitle()
