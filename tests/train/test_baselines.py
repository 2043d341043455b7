"""The paper's baselines in miniature: Geometry-Forcing-lite (``gf``) and TesserAct-lite
(``tesseract``). Their losses fall, GF normalizes over channels, ``gf`` samples without its heads,
``tesseract``'s depth channels come out in meters and its checkpoints round-trip; older configs load."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gem4d_lite.checkpoints.io import save_checkpoint
from gem4d_lite.checkpoints.loaders import load_world_model
from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.flow.losses import geometry_forcing_losses, negative_cosine_alignment
from gem4d_lite.flow.path import interpolate
from gem4d_lite.models.vae import TinyVAE, encode_clips
from gem4d_lite.models.video_dit import pooled_log_depth
from gem4d_lite.models.world_model import rollout, rollout_4d, rollout_noise
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.world_model_job import JointObjective, WorldModelJob

torch.set_num_threads(1)

# tiny world: 16 x 16 frames -> 4 x 4 x 4 latents -> 2 x 2 patch tokens per frame, 2 future frames
B, FRAMES, LATENT, GEO_DIM, SIZE = 2, 2, 4, 6, 16
TOKENS = FRAMES * (LATENT // 2) ** 2
INSTRUCTIONS = ["pick up the red block", "slide the blue block to the green target", "reach the yellow target",
                "put the green block in the bin"]


def _config(variant: str, **overrides) -> WorldModelConfig:
    settings = {"hidden": 32, "depth": 3, "heads": 4, "patch": 2, "latent_size": LATENT, "num_frames": FRAMES,
                "geo_hidden": 32, "geo_depth": 1, "mid_block": 1, "instruction_length": 12}
    return WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), **{**settings, **overrides})


def _perturb(module: torch.nn.Module, seed: int = 0, std: float = 0.05) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=g) * std)


def _vae() -> TinyVAE:
    torch.manual_seed(0)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8))


def _batch(objective: JointObjective, b: int = B, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    shape = (b, FRAMES, objective.video.channels, LATENT, LATENT)
    ids = objective.config.tokenizer().encode([INSTRUCTIONS[i % 4] for i in range(b)])
    return {"latents": torch.randn(shape, generator=g), "first": torch.randn(b, *shape[2:], generator=g), "ids": ids,
            "t": torch.rand(b, generator=g) * 0.9 + 0.05, "noise": torch.randn(shape, generator=g),
            "g0": torch.randn(b, TOKENS, GEO_DIM, generator=g)}  # standardized per channel, as the job's


def _plane_depth(n: int, frames: int, size: int = SIZE) -> np.ndarray:
    """A tilted table seen from above, moving away over the frames: smooth, 0.6 .. 1.6 m."""
    rows = np.linspace(0.0, 1.0, size)[:, None] * np.ones((1, size))
    depth = [[0.6 + 0.5 * rows + 0.05 * f + 0.1 * i for f in range(frames)] for i in range(n)]
    return np.asarray(depth, dtype=np.float16)


def _clips(n: int = 4, seed: int = 0) -> Clips:
    rng = np.random.default_rng(seed)
    frames, tracks = FRAMES + 1, 5
    return Clips(
        rgb=rng.integers(0, 256, (n, frames, SIZE, SIZE, 3), dtype=np.uint8),
        depth=_plane_depth(n, frames),
        moving=rng.random((n, frames, SIZE, SIZE)) > 0.8,
        moved_objects=rng.random((n, frames, SIZE, SIZE)) > 0.9,
        gripper=np.zeros((n, frames, SIZE, SIZE), bool),
        cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, frames, 1, 1)),
        K=np.array([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]], dtype=np.float32),
        tracks=rng.uniform(0, SIZE, (n, frames, tracks, 2)).astype(np.float32),
        visible=np.ones((n, frames, tracks), dtype=bool),
        track_moving=np.zeros((n, tracks), dtype=bool),
        instructions=np.array([INSTRUCTIONS[i % 4] for i in range(n)]),
        tasks=np.array(["pick_up_block"] * n),
        seeds=np.arange(n),
    )


def _fit(objective: JointObjective, batch: dict, steps: int = 40) -> list[dict]:
    optimizer = torch.optim.Adam(objective.parameters(), lr=1e-3)
    history = []
    for _ in range(steps):
        loss, logs = objective(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        history.append(logs)
    return history


# ---------------------------------------------------------------------------- gf: Geometry Forcing
def test_gf_losses_fall_on_a_fixed_batch():
    torch.manual_seed(0)
    objective = JointObjective(_config("gf"), geo_dim=GEO_DIM)
    history = _fit(objective, _batch(objective, b=4), steps=80)
    first, last = history[0], history[-1]
    assert set(last) == {"L_vid", "L_geo", "L_angular", "L_scale"}
    assert last["L_geo"] == pytest.approx(last["L_angular"] + last["L_scale"], abs=1e-5)  # gf_scale_weight 1
    assert last["L_vid"] < 0.7 * first["L_vid"], (first, last)
    assert -1.0 <= last["L_angular"] < min(first["L_angular"] - 0.3, -0.5), (first, last)
    # the magnitudes come from the token's direction alone: slower (measured 1.07 -> 0.74 in 80 steps)
    assert last["L_scale"] < 0.8 * first["L_scale"], (first, last)


def test_gf_normalizes_each_token_over_its_channels_not_over_tokens():
    g = torch.Generator().manual_seed(0)
    target = torch.randn(2, 5, 3, generator=g)
    per_token = torch.rand(2, 5, 1, generator=g) * 4 + 0.1  # a different positive scale for every token
    projected = target * per_token
    seen = []

    def head(x):
        seen.append(x)
        return x

    angular, scale = geometry_forcing_losses(projected, target, head)
    # every token points where its target does: the angular term is at its minimum, -1 ...
    assert angular.item() == pytest.approx(-1.0, abs=1e-6)
    # ... which the released axis (normalizing over the tokens, issue #4) does not give
    released = -(F.normalize(projected, dim=-2) * F.normalize(target, dim=-2)).sum(-1).mean()
    assert released.item() > -0.99
    # the scale head sees unit tokens (over channels), and regresses the UNNORMALIZED target
    assert torch.allclose(seen[0].norm(dim=-1), torch.ones(2, 5), atol=1e-6)
    assert not torch.allclose(seen[0].norm(dim=-2), torch.ones(2, 3), atol=1e-2)
    assert scale.item() == pytest.approx(F.mse_loss(F.normalize(target, dim=-1), target).item(), rel=1e-6)
    assert geometry_forcing_losses(projected, target, lambda x: x * target.norm(dim=-1, keepdim=True))[1] < 1e-10
    assert torch.equal(angular, negative_cosine_alignment(projected, target))


def test_gf_geometry_gradient_reaches_only_the_blocks_up_to_mid_block():
    torch.manual_seed(0)
    objective = JointObjective(_config("gf", mid_block=1), geo_dim=GEO_DIM)
    _perturb(objective)
    batch = _batch(objective)
    _, m_t = objective.video_loss(batch)
    l_geo = objective.geometry_loss(batch, m_t)
    names, params = zip(*objective.video.named_parameters())
    grads = torch.autograd.grad(l_geo, params, allow_unused=True)
    norm = {name: 0.0 if grad is None else grad.abs().sum().item() for name, grad in zip(names, grads)}
    assert sum(v for k, v in norm.items() if k.startswith("blocks.0.")) > 0
    assert sum(v for k, v in norm.items() if k.startswith(("blocks.1.", "blocks.2.", "final_layer."))) == 0


def test_gf_sampling_is_bit_identical_with_its_projector_deleted():
    torch.manual_seed(0)
    objective = JointObjective(_config("gf"), geo_dim=GEO_DIM)
    _perturb(objective)
    vae = _vae()
    first = torch.rand(B, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(1)) * 2 - 1
    ids = objective.config.tokenizer().encode(INSTRUCTIONS[:B])
    noise = rollout_noise([3, 7], objective.video)
    with_heads = rollout(objective.video, vae, first, ids, noise, steps=3)
    del objective.projector, objective.scale_head
    assert not any(name.startswith(("projector", "scale_head")) for name, _ in objective.named_parameters())
    assert torch.equal(rollout(objective.video, vae, first, ids, noise, steps=3), with_heads)


def test_gf_job_needs_teacher_tokens_and_exports_only_the_video_dit():
    clips = _clips()
    with pytest.raises(ValueError, match="geometry_targets"):
        WorldModelJob(clips, _vae(), _config("gf"))
    targets = torch.randn(len(clips), TOKENS, GEO_DIM)
    job = WorldModelJob(clips, _vae(), _config("gf"), targets)
    assert set(job.export(job.module)) == set(job.settings.build_video().state_dict())
    assert job.config()["gf_scale_weight"] == 1.0 and "depth_subcells" not in job.config()


# ---------------------------------------------------------------------------- tesseract: TesserAct
def test_tesseract_has_depth_channels_beside_the_latent_channels():
    config = _config("tesseract")
    assert config.depth_subcells == 2 and not config.uses_geometry_targets and not config.uses_geometry_dit
    video = config.build_video()
    assert (video.latent_channels, video.depth_channels, video.channels) == (4, 4, 8)
    assert video.residual_scale.shape == (8,)
    assert video.depth_mean.shape == video.depth_std.shape == (4,)
    # 4 x 4 latents of 16 x 16 frames: every cell holds 2 x 2 log depths of 2 x 2 pixels each
    depth = torch.rand(3, SIZE, SIZE) + 0.5
    raw = pooled_log_depth(depth, (LATENT, LATENT), 2)
    assert raw.shape == (3, 4, LATENT, LATENT)
    expected = depth.log()[1, 4:6, 6:8].mean()  # cell (1, 1), subcell (row 0, column 1)
    assert raw[1, 1, 1, 1].item() == pytest.approx(expected.item(), rel=1e-5)


def test_tesseract_loss_is_the_flow_loss_on_both_channel_groups_and_falls():
    torch.manual_seed(0)
    objective = JointObjective(_config("tesseract", alpha=1.0))
    assert objective.geometry is None and objective.projector is None and objective.scale_head is None
    batch = _batch(objective, b=4)
    loss, logs = objective(batch)
    assert set(logs) == {"L_vid", "L_geo"}
    with torch.no_grad():
        x_t = interpolate(batch["latents"], batch["noise"], batch["t"])
        squared = (objective.video(x_t, batch["t"], batch["first"], batch["ids"])
                   - (batch["noise"] - batch["latents"])) ** 2
    assert logs["L_vid"] == pytest.approx(squared[:, :, :4].mean().item(), rel=1e-5)
    assert logs["L_geo"] == pytest.approx(squared[:, :, 4:].mean().item(), rel=1e-5)
    assert loss.item() == pytest.approx(logs["L_vid"] + logs["L_geo"], rel=1e-5)
    _perturb(objective)
    history = _fit(objective, batch)
    assert history[-1]["L_vid"] < 0.7 * history[0]["L_vid"], (history[0], history[-1])
    assert history[-1]["L_geo"] < 0.7 * history[0]["L_geo"], (history[0], history[-1])


def test_tesseract_job_standardizes_depth_and_conditions_on_the_first_frames():
    clips = _clips()
    vae = _vae()
    job = WorldModelJob(clips, vae, _config("tesseract"))
    video = job.module.video
    raw = pooled_log_depth(clips.depth, (LATENT, LATENT), 2)  # (N, F+1, 4, h, w) log meters
    assert torch.allclose(video.depth_mean, raw.transpose(0, 2).flatten(1).mean(dim=1), atol=1e-5)
    latents = torch.cat([encode_clips(vae, clips.rgb), (raw - video.depth_mean.view(-1, 1, 1))
                         / video.depth_std.view(-1, 1, 1)], dim=2)
    assert torch.allclose(job.first, latents[:, 0], atol=1e-5)  # I_0's latent AND its depth latent
    assert job.first.shape == (4, 8, LATENT, LATENT)
    back = video.from_flow_space(job.latents, job.first)
    assert torch.allclose(back, latents[:, 1:], atol=1e-4)
    flat = job.latents.transpose(0, 2).flatten(1)
    assert torch.allclose(flat.std(dim=1), torch.ones(8), atol=1e-4)  # every channel at unit scale
    batch = job.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    assert set(batch) == {"latents", "first", "ids", "t", "noise", "weights"}
    assert batch["latents"].shape == batch["noise"].shape == (3, FRAMES, 8, LATENT, LATENT)
    # the depth channels of the data are the true future depth, in meters once de-standardized
    meters = video.depth_meters(video.split_channels(back)[1], (SIZE, SIZE))
    truth = clips.depth[:, 1:].astype(np.float32)
    assert meters.shape == (4, FRAMES, SIZE, SIZE)
    error = np.abs(meters.numpy() / truth - 1)  # a smooth table: pooling to 2 x 2 pixels costs ~1 %
    assert error.mean() < 0.01 and error.max() < 0.04  # the most at the borders (bilinear, clamped)


def test_tesseract_rollout_needs_first_depth_and_returns_meters_at_image_resolution():
    clips = _clips()
    vae = _vae()
    job = WorldModelJob(clips, vae, _config("tesseract"))
    video = job.module.video  # untrained: the final layer is zero, so the velocity is zero everywhere
    first = to_model_images(clips.rgb[:B, 0])
    first_depth = torch.from_numpy(clips.depth[:B, 0].astype(np.float32))
    ids = job.ids[:B]
    noise = rollout_noise([0, 1], video)
    with pytest.raises(ValueError, match="first_depth"):
        rollout(video, vae, first, ids, noise, steps=2)
    frames, depth = rollout_4d(video, vae, first, first_depth, ids, noise, steps=2)
    assert frames.shape == (B, FRAMES, 3, SIZE, SIZE) and depth.shape == (B, FRAMES, SIZE, SIZE)
    assert torch.equal(rollout(video, vae, first, ids, noise, steps=2, first_depth=first_depth), frames)
    assert torch.isfinite(depth).all() and (depth > 0).all()
    # zero noise under zero velocity is the flow's "nothing changes": every frame keeps I_0's depth, in meters
    _, still = rollout_4d(video, vae, first, first_depth, ids, torch.zeros_like(noise), steps=2)
    error = np.abs(still.numpy() / first_depth[:, None].numpy() - 1)
    assert error.mean() < 0.01 and error.max() < 0.04
    # the latent channels' noise is every other model's noise for the same seed (paired comparisons)
    plain = _config("none").build_video()
    assert torch.equal(noise[:, :, :4], rollout_noise([0, 1], plain))
    with pytest.raises(ValueError, match="depth channels"):
        rollout_4d(plain, vae, first, first_depth, ids, rollout_noise([0, 1], plain))


@pytest.mark.parametrize("precision", ["float32", "int8"])
def test_tesseract_checkpoint_round_trips_through_load_world_model(tmp_path, precision):
    clips = _clips()
    vae = _vae()
    job = WorldModelJob(clips, vae, _config("tesseract"))
    _perturb(job.module, seed=2)
    stem = tmp_path / "world_tesseract_s0"
    save_checkpoint(stem, job.export(job.module), "world_model", job.config(), {}, precision=precision)
    video, config, _ = load_world_model(stem)
    assert config.variant == "tesseract" and config.depth_subcells == 2 and video.depth_channels == 4
    original = job.module.video
    tolerance = 0 if precision == "float32" else 2e-3  # int8 rows; the 1-D buffers as float16
    for name in ("residual_scale", "depth_mean", "depth_std"):
        assert torch.allclose(getattr(video, name), getattr(original, name), rtol=tolerance, atol=0), name
    first = to_model_images(clips.rgb[:B, 0])
    first_depth = torch.from_numpy(clips.depth[:B, 0].astype(np.float32))
    noise = rollout_noise([4, 5], video)
    loaded = rollout_4d(video, vae, first, first_depth, job.ids[:B], noise, steps=2)
    trained = rollout_4d(original, vae, first, first_depth, job.ids[:B], noise, steps=2)
    for a, b in zip(loaded, trained):
        assert torch.equal(a, b) if precision == "float32" else (a - b).abs().max() < 0.1


# ---------------------------------------------------------------------------- configs old and new
def test_configs_without_the_new_fields_load_and_mean_what_they_meant(tmp_path):
    for variant in ("none", "dynamic", "repa"):
        config = _config(variant)
        assert config.gf_scale_weight is None and config.depth_subcells is None
        recorded = config.as_dict()
        assert "gf_scale_weight" not in recorded and "depth_subcells" not in recorded  # as written before
        assert "instruction_tokens" not in recorded and "mirror" not in recorded  # off: left out, as written before
        assert recorded == {k: v for k, v in asdict(config).items()
                            if k not in ("gf_scale_weight", "depth_subcells", "instruction_tokens", "mirror")}
        video = config.build_video()
        assert not hasattr(video, "depth_mean") and video.channels == 4
        save_checkpoint(tmp_path / variant, video.state_dict(), "world_model", recorded)
        loaded, loaded_config, _ = load_world_model(tmp_path / variant)
        assert loaded_config == config and loaded.channels == 4
        assert set(loaded.state_dict()) == set(video.state_dict())
    assert _config("tesseract").as_dict()["depth_subcells"] == 2
    assert _config("none", instruction_tokens=True).as_dict()["instruction_tokens"] is True
    assert _config("tesseract", depth_subcells=1).build_video().depth_channels == 1


def test_variant_specific_fields_are_refused_elsewhere():
    with pytest.raises(ValueError, match="depth_subcells"):
        _config("none", depth_subcells=2)
    with pytest.raises(ValueError, match="gf_scale_weight"):
        _config("repa", gf_scale_weight=0.5)
    with pytest.raises(ValueError, match="depth_subcells"):
        _config("tesseract", depth_subcells=0)
    with pytest.raises(ValueError, match="gf_scale_weight"):
        _config("gf", gf_scale_weight=-1.0)
    assert _config("gf", gf_scale_weight=0.5).gf_scale_weight == 0.5
