"""Notebook 02's panel: the widget's rows decompose the joint gradient (Eq. 8), alpha = 0 gives an exactly zero
geometry term, the hand-made gradient through m_t equals joint minus appearance and reaches only the blocks up to
m_t, the figures draw the numbers they are given, and the computed sentences follow the numbers."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.viz import dual_flow_panel as panel

torch.set_num_threads(1)

# tiny world: 32 x 32 frames -> 8 x 8 latents -> 2 x 2 tokens per frame (patch 4), 2 future frames
N, FRAMES, SIZE = 6, 3, 32
INSTRUCTIONS = ["pick up the red block", "slide the blue block to the green target", "reach the yellow target",
                "put the green block in the bin"]
SMALL = {"hidden": 32, "depth": 3, "batch_size": 2}


@pytest.fixture(scope="module")
def clips() -> Clips:
    rng = np.random.default_rng(0)
    return Clips(
        rgb=rng.integers(0, 256, (N, FRAMES, SIZE, SIZE, 3), dtype=np.uint8),
        depth=rng.uniform(0.5, 2.0, (N, FRAMES, SIZE, SIZE)).astype(np.float16),
        moving=rng.random((N, FRAMES, SIZE, SIZE)) < 0.1,
        moved_objects=np.zeros((N, FRAMES, SIZE, SIZE), bool),
        cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (N, FRAMES, 1, 1)),
        K=np.array([[40.0, 0, 16], [0, 40.0, 16], [0, 0, 1]], dtype=np.float32),
        tracks=np.zeros((N, FRAMES, 4, 2), np.float32), visible=np.ones((N, FRAMES, 4), bool),
        track_moving=np.zeros((N, 4), bool),
        instructions=np.array([INSTRUCTIONS[i % 4] for i in range(N)]), tasks=np.array(["t"] * N),
        seeds=np.arange(N))


@pytest.fixture(scope="module")
def vae() -> TinyVAE:
    torch.manual_seed(0)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()


@pytest.fixture(scope="module")
def run(clips, vae):
    return panel.update(clips, vae, alpha=1.0, mask_ratio=0.25, mid_block=2, steps=6, every=1, **SMALL)


def test_update_rows_decompose_the_joint_gradient(run):
    _, rows = run
    assert [r["step"] for r in rows] == list(range(6))
    assert max(r["decomposition_error"] for r in rows) < 1e-4  # grad L = appearance + geometry-induced
    assert rows[0]["geometry_norm"] == 0.0  # the geometry DiT's output layer starts at zero (adaLN-Zero)
    assert all(r["geometry_norm"] > 0 for r in rows[1:])  # once it has moved, L_geo depends on m_t
    assert all(r["appearance_norm"] > 0 for r in rows)
    assert all(-1.0 <= r["cosine"] <= 1.0 for r in rows)


def test_alpha_zero_gives_an_exactly_zero_geometry_term(clips, vae):
    _, rows = panel.update(clips, vae, alpha=0.0, steps=4, every=1, **SMALL)
    assert [r["geometry_norm"] for r in rows] == [0.0] * 4
    assert max(r["decomposition_error"] for r in rows) < 1e-6
    assert "at most" in panel.describe(rows)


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


def test_update_rejects_a_mid_block_past_the_depth(clips, vae):
    with pytest.raises(ValueError, match="mid_block"):
        panel.update(clips, vae, mid_block=4, steps=2, **SMALL)


def test_gradient_through_m_t_is_joint_minus_appearance_and_stops_at_m_t(clips, vae):
    objective, batch = panel.warmed_objective(clips, vae, alpha=2.0, mid_block=1, steps=3, **SMALL)
    named = [(n, p) for n, p in objective.video.named_parameters() if p.requires_grad]
    _, m_t = objective.video_loss(batch)
    l_geo = objective.geometry_loss(batch, m_t)
    d_m = torch.autograd.grad(l_geo, m_t, retain_graph=True)[0]
    through = torch.autograd.grad(m_t, [p for _, p in named], grad_outputs=d_m, allow_unused=True)
    mine = {n: 2.0 * (g if g is not None else torch.zeros_like(p)) for (n, p), g in zip(named, through)}

    ref = panel.backbone_gradients(objective, batch)
    diff = torch.cat([(ref["joint"][n] - ref["appearance"][n]).flatten() for n, _ in named])
    flat = torch.cat([mine[n].flatten() for n, _ in named])
    assert diff.norm() > 0
    assert ((flat - diff).norm() / diff.norm()).item() < 1e-4
    blocks = panel.block_norms(mine, objective.config.depth)
    assert blocks[0] > 0 and np.all(blocks[1:] == 0)  # m_t = output of block 1: blocks 2, 3 are not reached
    head = [n for n in mine if n.startswith("final_layer")]
    assert head and all(float(mine[n].norm()) == 0.0 for n in head)  # nor the output head U


def test_toy_figure_titles_carry_the_sample_moments():
    data = torch.randn(200, 2, generator=torch.Generator().manual_seed(0))
    samples = data[:100] * 2.0 + 3.0
    fig = panel.toy_figure(data, {"doubled": samples})
    title = fig.axes[1].get_title()
    mean = samples.mean(0).numpy()
    assert f"mean ({mean[0]:.2f}, {mean[1]:.2f})" in title
    with pytest.raises(ValueError, match="shape"):
        panel.toy_figure(data, {"bad": torch.zeros(5, 3)})


def test_vae_reconstructions_report_their_own_psnr(clips, vae):
    frames = clips.rgb[:2, 0]
    recon, values = panel.vae_reconstructions(vae, frames)
    assert recon.shape == frames.shape and recon.dtype == np.uint8
    for r, f, v in zip(recon, frames, values):
        assert v == pytest.approx(psnr(r.astype(np.float64), f.astype(np.float64), data_range=255.0))
    fig = panel.reconstruction_figure(frames, recon, values)
    assert len(fig.axes) == 4 and fig.axes[2].get_title() == f"{values[0]:.1f} dB"
    with pytest.raises(ValueError, match="uint8"):
        panel.vae_reconstructions(vae, frames.astype(np.float32))


def test_probe_sentence_follows_the_numbers():
    reports = {"a": {"inverse_depth": 0.50, "camera_motion_u": 0.40, "moving_fraction": 0.30},
               "b": {"inverse_depth": 0.70, "camera_motion_u": 0.41, "moving_fraction": 0.10}}
    sentence = panel.probe_sentence(reports, "a", "b")
    assert "inverse depth: b 0.70 is higher than a 0.50" in sentence
    assert "camera motion (u): b 0.41 is about the same as a 0.40" in sentence
    assert "moving fraction: b 0.10 is lower than a 0.30" in sentence
    fig = panel.probe_figure(reports)
    heights = sorted(round(p.get_height(), 2) for p in fig.axes[0].patches)
    assert heights == sorted([0.5, 0.4, 0.3, 0.7, 0.41, 0.1])


def test_rollout_figure_has_a_block_of_rows_per_clip(clips):
    generated = {"m1": clips.rgb[:, ::-1].copy(), "m2": clips.rgb}
    fig = panel.rollout_figure(clips.rgb, generated, clips.instructions, [0, 2],
                               psnr_db={"m1": np.arange(N, dtype=float), "m2": np.zeros(N)})
    assert len(fig.axes) == 2 * 3 * FRAMES
    assert fig.axes[FRAMES].get_ylabel() == "m1\n0.0 dB"
    np.testing.assert_array_equal(fig.axes[FRAMES].get_images()[0].get_array(), clips.rgb[0, -1])
    with pytest.raises(ValueError, match="shape"):
        panel.rollout_figure(clips.rgb, {"bad": clips.rgb[:2]}, clips.instructions, [0])


def test_best_time_keeps_the_fastest_call():
    calls = []
    seconds, result = panel.best_time(lambda: calls.append(1) or len(calls), repeats=3)
    assert result == 3 and len(calls) == 3 and 0 <= seconds < 1.0
