"""Notebook 02's figures (viz/dual_flow_panel.py) draw the numbers they are given: the decomposition rows of a short
run (train/analysis.py computes them, tests/train/test_analysis.py checks them), the toy samples, the VAE
reconstructions, the probes and the rollouts."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.eval.vae_reconstruction import vae_reconstructions
from gem4d_lite.train.analysis import decomposition_rows
from gem4d_lite.viz import dual_flow_panel as panel

torch.set_num_threads(1)

# tiny world: 32 x 32 frames -> 8 x 8 latents -> 2 x 2 tokens per frame (patch 4), 2 future frames
N, FRAMES, SIZE = 6, 3, 32
INSTRUCTIONS = ["pick up the red block", "slide the blue block to the green target", "reach the yellow target",
                "put the green block in the bin"]
SMALL = {"hidden": 32, "depth": 3, "batch_size": 2}


@pytest.fixture(scope="module")
def clips(random_clips) -> Clips:
    return random_clips(N, FRAMES, SIZE, instructions=INSTRUCTIONS)


@pytest.fixture(scope="module")
def vae() -> TinyVAE:
    torch.manual_seed(0)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()


@pytest.fixture(scope="module")
def run(clips, vae):
    rows = decomposition_rows(clips, vae, alpha=1.0, mask_ratio=0.25, mid_block=2, steps=6, every=1, **SMALL)
    return panel.decomposition_figure(rows, panel.run_title(1.0, 0.25, 2, SMALL["depth"], 6)), rows


def test_figure_has_the_four_panels_and_draws_the_rows(run):
    fig, rows = run
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == list(panel.PANEL_TITLES)
    loss_lines = axes[0].get_lines()
    np.testing.assert_allclose(loss_lines[0].get_ydata(), [r["L_vid"] for r in rows])
    np.testing.assert_allclose(loss_lines[1].get_ydata(), [r["L_geo"] for r in rows])
    np.testing.assert_allclose(axes[1].get_lines()[1].get_ydata(), [r["geometry_norm"] for r in rows])
    assert axes[3].get_yscale() == "log"
    drawn_error = axes[3].get_lines()[0].get_ydata()
    assert drawn_error[0] == pytest.approx(max(rows[0]["decomposition_error"], panel.ZERO_FLOOR))
    assert "alpha = 1" in fig._suptitle.get_text()


def test_toy_figure_titles_carry_the_sample_moments():
    data = torch.randn(200, 2, generator=torch.Generator().manual_seed(0))
    samples = data[:100] * 2.0 + 3.0
    fig = panel.toy_figure(data, {"doubled": samples})
    title = fig.axes[1].get_title()
    mean = samples.mean(0).numpy()
    assert f"mean ({mean[0]:.2f}, {mean[1]:.2f})" in title
    with pytest.raises(ValueError, match="shape"):
        panel.toy_figure(data, {"bad": torch.zeros(5, 3)})


def test_rollout_figure_has_a_block_of_rows_per_clip(clips):
    generated = {"m1": clips.rgb[:, ::-1].copy(), "m2": clips.rgb}
    fig = panel.rollout_figure(clips.rgb, generated, clips.instructions, [0, 2],
                               psnr_db={"m1": np.arange(N, dtype=float), "m2": np.zeros(N)})
    assert len(fig.axes) == 2 * 3 * FRAMES
    assert fig.axes[FRAMES].get_ylabel() == "m1\n0.0 dB"
    np.testing.assert_array_equal(fig.axes[FRAMES].get_images()[0].get_array(), clips.rgb[0, -1])
    with pytest.raises(ValueError, match="shape"):
        panel.rollout_figure(clips.rgb, {"bad": clips.rgb[:2]}, clips.instructions, [0])


def test_the_reconstruction_figure_titles_each_reconstruction_with_its_psnr(clips, vae):
    frames = clips.rgb[:2, 0]
    recon, values = vae_reconstructions(vae, frames)
    fig = panel.reconstruction_figure(frames, recon, values)
    assert len(fig.axes) == 4 and fig.axes[2].get_title() == f"{values[0]:.1f} dB"


def test_probe_figure_draws_every_report():
    reports = {"a": {"inverse_depth": 0.50, "camera_motion_u": 0.40, "moving_fraction": 0.30},
               "b": {"inverse_depth": 0.70, "camera_motion_u": 0.41, "moving_fraction": 0.10}}
    fig = panel.probe_figure(reports)
    heights = sorted(round(p.get_height(), 2) for p in fig.axes[0].patches)
    assert heights == sorted([0.5, 0.4, 0.3, 0.7, 0.41, 0.1])
