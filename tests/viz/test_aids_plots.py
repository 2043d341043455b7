"""AIDS in matplotlib (viz/aids_plots.py): the figures draw the data they claim, with the thresholds of
`result.config`."""

import numpy as np
import pytest

from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.eval.aids_readout import faulty_clip
from gem4d_lite.viz import aids_plots


def _line_data(ax) -> list[np.ndarray]:
    return [np.asarray(line.get_ydata(), dtype=float) for line in ax.lines]


def test_gate_plot_draws_the_signals_thresholds_and_events(clean):
    result, config = clean["result"], clean["config"]
    fig = aids_plots.gate_plot(result)  # the thresholds of result.config
    top, bottom = fig.axes[:2]
    assert any(len(y) == len(result.gate.retention) and np.allclose(y, result.gate.retention) for y in _line_data(top))
    assert any(len(y) == len(result.gate.drop) and np.allclose(y, result.gate.drop) for y in _line_data(bottom))
    assert any(np.allclose(y, config.gate.tau) for y in _line_data(top))
    assert any(np.allclose(y, -config.gate.delta) for y in _line_data(bottom))
    vertical = [line for line in bottom.lines if np.ptp(np.asarray(line.get_xdata(), dtype=float)) == 0
                and len(line.get_xdata()) == 2]
    assert sorted(line.get_xdata()[0] for line in vertical) == sorted(e.frame for e in result.gate.events)
    crosses = [line for line in top.lines if line.get_marker() == "x"]
    assert sorted((line.get_xdata()[0], line.get_ydata()[0]) for line in crosses) == \
        sorted((e.frame, result.gate.retention[e.frame]) for e in result.gate.events)  # the events sit on s_t


def test_gate_plot_refuses_a_result_without_a_gate(episode):
    failed = extract_actions(episode.rgb, episode.depth, episode.K, episode.world_T_cam[0], "pick up the purple block",
                             episode.joints[0])
    assert failed.gate is None
    with pytest.raises(ValueError, match="no gated track"):
        aids_plots.gate_plot(failed)


def test_pose_error_plot_shades_the_fallback_frames(tight):
    fig = aids_plots.pose_error_plot(tight["report"])
    top = fig.axes[0]
    t_err = 1000 * tight["report"].translation_error
    assert any(np.allclose(y, t_err, equal_nan=True) for y in _line_data(top))
    assert len(top.patches) == len(tight["fallback_frames"])
    kappa_lines = _line_data(fig.axes[2])
    assert any(np.allclose(y, tight["result"].kappa) for y in kappa_lines)
    pose = tight["config"].pose  # kappa* and the floor of result.config, drawn as constants
    assert any(np.allclose(y, pose.kappa_star) for y in kappa_lines)
    assert any(np.allclose(y, pose.kappa_floor) for y in kappa_lines)
    given = aids_plots.pose_error_plot(tight["report"], kappa_star=0.8)
    assert any(np.allclose(y, 0.8) for y in _line_data(given.axes[2]))


def test_fault_gallery_has_a_row_per_fault_with_the_faulty_frames(episode):
    faults = ["none", "drop", "collapse"]
    fig = aids_plots.fault_gallery(episode, faults)
    F = episode.num_frames
    axes = np.array(fig.axes).reshape(len(faults), F)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == faults
    assert not axes[1, -1].axison and axes[1, -2].axison  # a dropped frame leaves the row one short
    titles = [ax.get_title() for ax in axes[2]]
    fake = faulty_clip(episode, "collapse").source_frame
    assert [t.endswith("fake") for t in titles] == list(fake < 0)
    np.testing.assert_array_equal(axes[0, 3].images[0].get_array(), episode.rgb[3])


def test_other_figures_draw(episode, clean):
    """Smoke test: the grounding, mask-strip and grasp figures build on a real result."""
    result = clean["result"]
    assert len(aids_plots.grounding_plot(episode.rgb[0], result).axes) == 1 + len(result.grounding.objects())
    assert len(aids_plots.mask_strip(episode, result).axes) == episode.num_frames
    assert len(aids_plots.grasp_plot(result).axes) == 2
