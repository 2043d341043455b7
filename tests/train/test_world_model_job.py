"""World-model training job: zero inference cost (the rollout without the geometry branch), Eq. 8, a pixel-blind geometry DiT,
falling losses for every variant, WorldModelJob batches and exports, depth tokens, standardization."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.flow.path import interpolate
from gem4d_lite.models.geometry_dit import GeometryDiT
from gem4d_lite.models.teacher import GeometryTeacher
from gem4d_lite.models.vae import TinyVAE, encode_clips
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.models.world_model_config import VARIANTS, WorldModelConfig
from gem4d_lite.train.jobs import random_indices
from gem4d_lite.train.world_model_job import (JointObjective, WorldModelJob, depth_tokens, object_weights, standardize,
                                              teacher_tokens)

torch.set_num_threads(1)

# tiny world: 16 x 16 frames -> 4 x 4 x 4 latents -> 2 x 2 patch tokens per frame, 2 future frames
B, FRAMES, LATENT, GEO_DIM = 2, 2, 4, 6
TOKENS = FRAMES * (LATENT // 2) ** 2
INSTRUCTIONS = ["pick up the red block", "slide the blue block to the green target", "reach the yellow target",
                "put the green block in the bin"]


def _config(variant="dynamic", **overrides) -> WorldModelConfig:
    settings = {"hidden": 32, "depth": 3, "heads": 4, "patch": 2, "latent_size": LATENT, "num_frames": FRAMES,
                "geo_hidden": 32, "geo_depth": 1, "mid_block": 1, "instruction_length": 12}
    return WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), **{**settings, **overrides})


def _perturb(module: torch.nn.Module, seed=0, std=0.05) -> None:
    """Move every parameter off its (adaLN-Zero / zero final layer) init, so outputs are non-zero."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=g) * std)


def _objective(variant="dynamic", seed=0, **overrides) -> JointObjective:
    torch.manual_seed(seed)
    objective = JointObjective(_config(variant, **overrides), geo_dim=GEO_DIM)
    _perturb(objective, seed)
    return objective


def _vae(seed=0) -> TinyVAE:
    torch.manual_seed(seed)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8))


def _batch(objective: JointObjective, seed=0, b=B) -> dict:
    """A batch as WorldModelJob.batch makes it, from random tensors."""
    g = torch.Generator().manual_seed(seed)
    config = objective.config
    shape = (b, FRAMES, objective.video.channels, LATENT, LATENT)  # 4 latent channels (+ tesseract's depth)
    ids = config.tokenizer().encode([INSTRUCTIONS[(seed + i) % len(INSTRUCTIONS)] for i in range(b)])
    return {"latents": torch.randn(shape, generator=g), "first": torch.randn(shape[0], *shape[2:], generator=g),
            "ids": ids, "t": torch.rand(b, generator=g) * 0.9 + 0.05, "noise": torch.randn(shape, generator=g),
            "g0": torch.randn(b, TOKENS, GEO_DIM, generator=g), "g_noise": torch.randn(b, TOKENS, GEO_DIM, generator=g),
            "mask_scores": torch.rand(b, TOKENS, generator=g)}


def _first_images(b=B, seed=0):
    return torch.rand(b, 3, 16, 16, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def _clips(n=4, frames=FRAMES + 1, size=16, tracks=5, seed=0) -> Clips:
    rng = np.random.default_rng(seed)
    return Clips(
        rgb=rng.integers(0, 256, (n, frames, size, size, 3), dtype=np.uint8),
        depth=rng.uniform(0.5, 3.0, (n, frames, size, size)).astype(np.float16),
        moving=rng.random((n, frames, size, size)) > 0.8,
        moved_objects=rng.random((n, frames, size, size)) > 0.9,
        gripper=np.zeros((n, frames, size, size), bool),
        cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, frames, 1, 1)),
        K=np.array([[20.0, 0, 8], [0, 20.0, 8], [0, 0, 1]], dtype=np.float32),
        tracks=rng.uniform(0, size, (n, frames, tracks, 2)).astype(np.float32),
        visible=np.ones((n, frames, tracks), dtype=bool),
        track_moving=np.zeros((n, tracks), dtype=bool),
        instructions=np.array([INSTRUCTIONS[i % len(INSTRUCTIONS)] for i in range(n)]),
        tasks=np.array(["pick_up_block"] * n),
        seeds=np.arange(n),
    )


def _targets(clips: Clips) -> torch.Tensor:
    """"Dep" geometry targets matching the tiny grid: 8 x 8-pixel tokens, 2 x 2 pooled (4 channels)."""
    return depth_tokens(clips.depth[:, 1:], patch=8, pool=2)


# ---------------------------------------------------------------------------- 1. zero inference cost
def test_rollout_is_bit_identical_without_the_geometry_branch(monkeypatch):
    objective = _objective("dynamic")
    vae = _vae()
    first = _first_images()
    ids = objective.config.tokenizer().encode(INSTRUCTIONS[:B])
    noise = rollout_noise([3, 7], objective.video)
    with_branch = rollout(objective.video, vae, first, ids, noise, steps=3)
    assert with_branch.shape == (B, FRAMES, 3, 16, 16)
    assert with_branch.min() >= -1 and with_branch.max() <= 1
    # the perturbed video DiT really drives the result (an untrained one would give the same frames)
    fresh = JointObjective(_config("dynamic"), geo_dim=GEO_DIM).video
    assert (rollout(fresh, vae, first, ids, noise, steps=3) - with_branch).abs().max() > 1e-3

    def forbidden(*args, **kwargs):
        raise AssertionError("the geometry DiT ran during sampling")

    monkeypatch.setattr(GeometryDiT, "forward", forbidden)
    with pytest.raises(AssertionError, match="geometry DiT ran"):
        objective(_batch(objective))  # the patch is live: training does call the geometry DiT ...
    patched = rollout(objective.video, vae, first, ids, noise, steps=3)  # ... sampling does not
    assert torch.equal(patched, with_branch)
    monkeypatch.undo()

    del objective.geometry
    assert not any(name.startswith("geometry") for name, _ in objective.named_parameters())
    assert torch.equal(rollout(objective.video, vae, first, ids, noise, steps=3), with_branch)
    objective.geometry = None
    assert torch.equal(rollout(objective.video, vae, first, ids, noise, steps=3), with_branch)


def test_exported_video_dit_alone_reproduces_the_rollout():
    clips = _clips()
    vae = _vae()
    job = WorldModelJob(clips, vae, _config("dynamic"), _targets(clips))
    _perturb(job.module, seed=1)
    exported = job.export(job.module)
    assert not any(key.startswith(("geometry", "projector")) for key in exported)
    video = job.settings.build_video()
    video.load_state_dict(exported)  # strict: the export is exactly a video DiT
    first = to_model_images(clips.rgb[:B, 0])
    noise = rollout_noise([0, 1], video)
    assert torch.equal(rollout(video, vae, first, job.ids[:B], noise, steps=2),
                       rollout(job.module.video, vae, first, job.ids[:B], noise, steps=2))


# ---------------------------------------------------------------------------- 2. Eq. 8
@pytest.mark.parametrize("variant,mid_block", [("dynamic", 1), ("dynamic", 2), ("dep", 1), ("repa", 2)])
def test_joint_gradient_is_video_gradient_plus_alpha_times_gradient_through_m_t(variant, mid_block):
    objective = _objective(variant, alpha=0.7, mid_block=mid_block)
    batch = _batch(objective)
    names, params = zip(*objective.video.named_parameters())

    loss, logs = objective(batch)
    full = torch.autograd.grad(loss, params, allow_unused=True)

    l_vid, m_t = objective.video_loss(batch)
    l_geo = objective.geometry_loss(batch, m_t)
    assert logs["L_vid"] == pytest.approx(l_vid.item()) and logs["L_geo"] == pytest.approx(l_geo.item())
    video_part = torch.autograd.grad(l_vid, params, retain_graph=True, allow_unused=True)
    (d_m,) = torch.autograd.grad(l_geo, m_t, retain_graph=True)
    geometry_part = torch.autograd.grad(m_t, params, grad_outputs=d_m, allow_unused=True)

    def dense(grads):
        return [torch.zeros_like(p) if g is None else g for g, p in zip(grads, params)]

    full, video_part, geometry_part = dense(full), dense(video_part), dense(geometry_part)
    for name, g, gv, gg in zip(names, full, video_part, geometry_part):
        assert torch.allclose(g, gv + 0.7 * gg, atol=1e-6, rtol=1e-5), name

    def norm(prefix):
        return sum(gg.abs().sum().item() for name, gg in zip(names, geometry_part) if name.startswith(prefix))

    for index in range(objective.video.mid_block):
        assert norm(f"blocks.{index}.") > 0, f"block {index + 1} (<= mid_block) got no geometry gradient"
    for index in range(objective.video.mid_block, len(objective.video.blocks)):
        assert norm(f"blocks.{index}.") == 0, f"block {index + 1} (> mid_block) got geometry gradient"
    assert norm("final_layer.") == 0
    for prefix in ("x_embedder.", "t_embedder.", "instruction_embedder.", "instruction_mlp."):
        assert norm(prefix) > 0, prefix
    # the geometry part is not negligible next to the video part in the shared blocks
    assert norm("blocks.0.") > 1e-3 * sum(gv.abs().sum().item() for name, gv in zip(names, video_part)
                                          if name.startswith("blocks.0."))


def test_variant_none_has_no_geometry_loss_or_branch():
    objective = _objective("none")
    assert objective.geometry is None and objective.projector is None
    batch = _batch(objective)
    loss, logs = objective(batch)
    assert set(logs) == {"L_vid"}
    assert torch.equal(loss, objective.video_loss(batch)[0])
    assert not _config("none").uses_geometry_dit and _config("dep").uses_geometry_dit


def test_alpha_scales_the_geometry_loss():
    batch = _batch(_objective("dynamic"))
    loss_1, logs_1 = _objective("dynamic", alpha=1.0)(batch)
    loss_3, logs_3 = _objective("dynamic", alpha=3.0)(batch)
    assert logs_1 == logs_3 and logs_1["L_geo"] > 0
    assert loss_3.item() == pytest.approx(logs_3["L_vid"] + 3.0 * logs_3["L_geo"], rel=1e-5)
    assert loss_1.item() == pytest.approx(logs_1["L_vid"] + logs_1["L_geo"], rel=1e-5)


def test_loss_on_masked_counts_only_the_masked_tokens():
    objective = _objective("dynamic", mask_ratio=0.5, loss_on_masked=True)
    batch = _batch(objective)
    _, m_t = objective.video_loss(batch)
    masked_loss = objective.geometry_loss(batch, m_t)
    # by hand: the tokens with the lowest mask scores are replaced, the error is averaged over them
    lowest = batch["mask_scores"].argsort(dim=1)[:, : TOKENS // 2]
    mask = torch.zeros(B, TOKENS, dtype=torch.bool).scatter_(1, lowest, True)
    g_t = interpolate(batch["g0"], batch["g_noise"], batch["t"])
    g_t = torch.where(mask[..., None], objective.geometry.mask_token, g_t)
    error = (objective.geometry(g_t, batch["t"], m_t) - (batch["g_noise"] - batch["g0"])).square().mean(-1)
    assert torch.allclose(masked_loss, error[mask].mean(), atol=1e-6)
    objective.config.loss_on_masked = False
    all_loss = objective.geometry_loss(batch, m_t)
    assert torch.allclose(all_loss, error.mean(), atol=1e-6)
    assert (all_loss - masked_loss).abs() > 1e-3


# ---------------------------------------------------------------------------- 3. no pixels for the geometry DiT
def test_geometry_dit_sees_the_scene_only_through_m_t():
    objective = _objective("dynamic")
    assert list(inspect.signature(objective.geometry.forward).parameters) == ["g_t", "t", "m_t"]
    batch = _batch(objective, seed=0)
    other = _batch(objective, seed=1)
    with torch.no_grad():
        _, m_t = objective.video_loss(batch)
        _, other_m = objective.video_loss({**batch, "latents": other["latents"], "first": other["first"],
                                           "ids": other["ids"], "noise": other["noise"]})
        assert (other_m - m_t).abs().max() > 1e-3  # other frames, first frame, instruction: other m_t
        reference = objective.geometry_loss(batch, m_t)
        # with m_t fixed, the video's frames / latents / first frame / instruction / noise change nothing
        for key in ("latents", "first", "ids", "noise"):
            assert torch.equal(objective.geometry_loss({**batch, key: other[key]}, m_t), reference), key
        g_t = torch.randn(B, TOKENS, GEO_DIM, generator=torch.Generator().manual_seed(4))
        t = batch["t"]
        out = objective.geometry(g_t, t, m_t)
        assert torch.equal(objective.geometry(g_t, t, m_t.clone()), out)
        # changing m_t does change it
        assert (objective.geometry(g_t, t, other_m) - out).abs().max() > 1e-4
        assert (objective.geometry_loss(batch, other_m) - reference).abs() > 1e-5


# ---------------------------------------------------------------------------- 4. losses fall
@pytest.mark.parametrize("variant", VARIANTS)
def test_losses_fall_on_a_fixed_batch(variant):
    torch.manual_seed(0)
    objective = JointObjective(_config(variant), geo_dim=GEO_DIM)
    batch = _batch(objective, b=4)
    optimizer = torch.optim.Adam(objective.parameters(), lr=1e-3)
    history = []
    for _ in range(40):
        loss, logs = objective(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        history.append(logs)
    first, last = history[0], history[-1]
    assert last["L_vid"] < 0.7 * first["L_vid"], (first, last)
    if variant == "none":
        assert "L_geo" not in last
    elif variant == "repa":
        assert -1.0 <= last["L_geo"] < 0  # negative cosine: negative once aligned
        assert last["L_geo"] < min(first["L_geo"] - 0.3, -0.5), (first, last)  # measured: -0.11 -> -0.94
    else:
        assert last["L_geo"] < 0.7 * first["L_geo"], (first, last)


# ---------------------------------------------------------------------------- 5. WorldModelJob
def test_job_tensors_come_from_the_vae_and_tokenizer():
    clips = _clips()
    vae = _vae()
    config = _config("dynamic")
    targets = _targets(clips)
    job = WorldModelJob(clips, vae, config, targets)
    latents = encode_clips(vae, clips.rgb)
    assert latents.shape == (4, FRAMES + 1, 4, LATENT, LATENT)
    with torch.no_grad():
        assert torch.allclose(latents[2, 1], vae.encode(to_model_images(clips.rgb[2, 1:2]))[0], atol=1e-6)
    assert torch.equal(job.first, latents[:, 0])
    # residual parameterization: the flow's data are the changes from I_0, scaled to unit std per channel
    change = latents[:, 1:] - latents[:, :1]
    scale = change.transpose(0, 2).flatten(1).std(dim=1)
    assert torch.allclose(job.module.video.residual_scale, scale)
    assert torch.allclose(job.latents, change / scale.view(1, 1, -1, 1, 1), atol=1e-6)
    flat = job.latents.transpose(0, 2).flatten(1)
    assert torch.allclose(flat.std(dim=1), torch.ones(4), atol=1e-5)
    back = job.module.video.from_flow_space(job.latents, job.first)
    assert torch.allclose(back, latents[:, 1:], atol=1e-5)
    assert torch.equal(job.ids, config.tokenizer().encode(list(clips.instructions)))
    assert torch.allclose(job.g0, standardize(targets)[0])
    assert job.g0.shape == (4, TOKENS, 4) and job.module.geometry.geo_dim == 4


def test_job_batch_is_deterministic_and_well_shaped():
    clips = _clips()
    job = WorldModelJob(clips, _vae(), _config("dynamic"), _targets(clips))
    a = job.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    b = job.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    c = job.batch(torch.Generator().manual_seed(1), 3, torch.device("cpu"))
    # the shipped recipe weights L_vid toward the moved block, so the batch carries each clip's weights
    assert set(a) == {"latents", "first", "ids", "t", "noise", "g0", "g_noise", "mask_scores", "weights"}
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a["noise"], c["noise"]) and not torch.equal(a["t"], c["t"])
    assert a["latents"].shape == a["noise"].shape == (3, FRAMES, 4, LATENT, LATENT)
    assert a["first"].shape == (3, 4, LATENT, LATENT)
    assert a["ids"].shape == (3, 12) and a["ids"].dtype == torch.long
    assert a["t"].shape == (3,) and ((a["t"] > 0) & (a["t"] < 1)).all()
    assert a["g0"].shape == a["g_noise"].shape == (3, TOKENS, 4)
    assert a["mask_scores"].shape == (3, TOKENS)
    assert a["weights"].shape == (3, FRAMES, 1, LATENT, LATENT) and (a["weights"] >= 1).all()
    # every row of the batch is one clip: its latents, first frame, instruction and targets agree
    for row in range(3):
        (index,) = [i for i in range(len(clips)) if torch.equal(job.latents[i], a["latents"][row])]
        assert torch.equal(a["first"][row], job.first[index])
        assert torch.equal(a["ids"][row], job.ids[index])
        assert torch.equal(a["g0"][row], job.g0[index])
        assert torch.equal(a["weights"][row], job.weights[index])


def test_job_loss_is_a_pure_function_of_the_batch():
    clips = _clips()
    job = WorldModelJob(clips, _vae(), _config("dynamic"), _targets(clips))
    _perturb(job.module)
    batch = job.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    loss_a, logs_a = job.module(batch)
    loss_b, logs_b = job.module(batch)
    assert torch.equal(loss_a, loss_b) and logs_a == logs_b
    torch.manual_seed(99)  # the global RNG plays no part
    again = job.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    assert torch.equal(job.module(again)[0], loss_a)
    other = job.batch(torch.Generator().manual_seed(1), 3, torch.device("cpu"))
    assert job.module(other)[0].item() != loss_a.item()


def test_variant_none_job_exports_only_the_video_dit():
    clips = _clips()
    config = _config("none")
    job = WorldModelJob(clips, _vae(), config)
    assert job.g0 is None
    batch = job.batch(torch.Generator().manual_seed(0), 2, torch.device("cpu"))
    assert set(batch) == {"latents", "first", "ids", "t", "noise", "weights"}
    exported = job.export(job.module)
    reference = config.build_video().state_dict()
    assert set(exported) == set(reference)
    assert set(job.module.state_dict()) == {f"video.{key}" for key in reference}
    assert all(torch.equal(exported[k], v) for k, v in job.module.video.state_dict().items())
    assert job.config()["variant"] == "none" and job.config()["hidden"] == 32


def test_object_weights_mark_the_cells_where_a_moved_object_is_or_was():
    # 16 x 16 pixels, 4 x 4 latent cells of 4 x 4 pixels; frames 0, 1, 2 (1 and 2 are generated)
    mask = np.zeros((1, 3, 16, 16), bool)
    mask[0, 0, 0:4, 0:4] = True  # the block in I_0: cell (0, 0), in every future frame's weight
    mask[0, 2, 8:10, 12:16] = True  # half of cell (2, 3) in frame 2 only
    weights = object_weights(mask, latent_size=4, weight=10.0)
    assert weights.shape == (1, 2, 1, 4, 4) and weights.dtype == torch.float32
    expected = torch.ones(1, 2, 1, 4, 4)
    expected[0, :, 0, 0, 0] = 11.0
    expected[0, 1, 0, 2, 3] = 6.0
    assert torch.equal(weights, expected)
    assert torch.equal(object_weights(mask, 4, 0.0), torch.ones(1, 2, 1, 4, 4))


def test_weight_parts_moving_weights_the_arm_and_gripper_too():
    clips = _clips()
    clips.moving[:, :, :4, :4] = True  # something that moves (say the gripper) where no object is
    objects = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0))
    moving = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0, weight_parts="moving"))
    assert torch.equal(objects.weights, object_weights(clips.moved_objects, LATENT, 5.0))
    assert torch.equal(moving.weights, object_weights(clips.moving, LATENT, 5.0))
    assert not torch.equal(objects.weights, moving.weights)
    with pytest.raises(ValueError, match="weight_parts"):
        _config("none", weight_parts="arm")


def test_weight_parts_gripper_weights_the_gripper_beside_the_objects():
    clips = _clips()
    clips.gripper[:, :, 8:12, :4] = True
    gripper = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0, weight_parts="gripper"))
    assert torch.equal(gripper.weights, object_weights(clips.moved_objects | clips.gripper, LATENT, 5.0))
    objects = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0))
    assert (gripper.weights >= objects.weights).all() and (gripper.weights > objects.weights).any()


def test_object_weight_reweights_only_the_video_loss():
    clips = _clips()
    plain = WorldModelJob(clips, _vae(), _config("dynamic", object_weight=0.0), _targets(clips))
    weighted = WorldModelJob(clips, _vae(), _config("dynamic", object_weight=5.0), _targets(clips))
    assert plain.weights is None
    assert torch.equal(weighted.weights, object_weights(clips.moved_objects, LATENT, 5.0))
    weighted.module.load_state_dict(plain.module.state_dict())
    _perturb(plain.module)
    _perturb(weighted.module)
    a = plain.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    b = weighted.batch(torch.Generator().manual_seed(0), 3, torch.device("cpu"))
    assert set(b) == set(a) | {"weights"} and b["weights"].shape == (3, FRAMES, 1, LATENT, LATENT)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    _, logs_a = plain.module(a)
    _, logs_b = weighted.module(b)
    assert logs_a["L_geo"] == logs_b["L_geo"]  # the geometry loss is not reweighted
    # L_vid is the weighted mean of the squared velocity error over latent elements
    x_t = interpolate(b["latents"], b["noise"], b["t"])
    with torch.no_grad():
        velocity = weighted.module.video(x_t, b["t"], b["first"], b["ids"])
    squared = (velocity - (b["noise"] - b["latents"])) ** 2
    w = b["weights"].expand_as(squared)
    assert logs_b["L_vid"] == pytest.approx(((w * squared).sum() / w.sum()).item(), rel=1e-5)
    assert logs_a["L_vid"] == pytest.approx(squared.mean().item(), rel=1e-5)
    assert b["weights"].min() == 1.0 and b["weights"].max() > 1.0  # the batch holds moved-object cells
    with pytest.raises(ValueError, match="object_weight"):
        _config("none", object_weight=-1.0)


def test_bad_variant_and_missing_or_wrong_targets_raise():
    with pytest.raises(ValueError, match="variant"):
        _config("geometry")
    clips = _clips()
    for variant in ("dep", "static", "dynamic", "repa"):
        with pytest.raises(ValueError, match="geometry_targets"):
            WorldModelJob(clips, _vae(), _config(variant))
    with pytest.raises(ValueError, match="geometry_targets"):
        WorldModelJob(clips, _vae(), _config("dynamic"), _targets(clips)[:, :-1])  # one token short
    with pytest.raises(ValueError, match="future frames"):
        WorldModelJob(clips, _vae(), _config("dynamic", num_frames=3), _targets(clips))


def test_depth_tokens_match_a_manual_log_depth_pooling():
    rng = np.random.default_rng(0)
    n, f, h, w, patch, pool = 2, 2, 4, 8, 4, 2
    depth = rng.uniform(0.2, 5.0, (n, f, h, w)).astype(np.float32)
    depth[1, 1, 0, 0] = 0.0  # clamped to 1 mm before the log
    tokens = depth_tokens(depth, patch=patch, pool=pool)
    gh, gw, cell = h // patch, w // patch, patch // pool
    assert tokens.shape == (n, f * gh * gw, pool * pool)
    log_depth = np.log(np.maximum(depth, 1e-3))
    expected = np.zeros((n, f * gh * gw, pool * pool), dtype=np.float64)
    for i in range(n):
        for frame in range(f):
            for row in range(gh):
                for col in range(gw):
                    token = (frame * gh + row) * gw + col  # order: frame, row, column
                    for py in range(pool):
                        for px in range(pool):
                            y0, x0 = row * patch + py * cell, col * patch + px * cell
                            expected[i, token, py * pool + px] = log_depth[i, frame, y0:y0 + cell, x0:x0 + cell].mean()
    assert np.allclose(tokens.numpy(), expected, atol=1e-5)
    # float16 input (as Clips stores depth) works too
    assert torch.allclose(depth_tokens(depth.astype(np.float16), patch, pool), tokens, atol=2e-3)


def test_teacher_tokens_are_the_features_of_the_future_frames():
    torch.manual_seed(0)
    teacher = GeometryTeacher(image_size=16, num_frames=FRAMES + 1, patch=8, hidden=16, depth=2, heads=2)
    teacher.train()
    rgb = _clips(n=3).rgb
    tokens = teacher_tokens(teacher, rgb, batch=2)
    assert tokens.shape == (3, TOKENS, 16)
    assert not teacher.training
    with torch.no_grad():
        expected = teacher.features(to_model_images(rgb))[:, 1:].flatten(1, 2)
    assert torch.allclose(tokens, expected, atol=1e-5)


def test_standardize_gives_zero_mean_unit_std_per_channel():
    g = torch.Generator().manual_seed(0)
    tokens = torch.randn(3, 5, 4, generator=g) * torch.tensor([1.0, 10.0, 0.1, 3.0]) + torch.tensor([5.0, -2, 0, 100])
    out, mean, std = standardize(tokens)
    assert out.shape == tokens.shape and mean.shape == std.shape == (4,)
    assert torch.allclose(out.mean(dim=(0, 1)), torch.zeros(4), atol=1e-5)
    assert torch.allclose(out.std(dim=(0, 1)), torch.ones(4), atol=1e-5)
    assert torch.allclose(out * std + mean, tokens, atol=1e-4)
    # a constant channel does not divide by zero
    constant = torch.ones(2, 3, 1)
    out, _, std = standardize(constant)
    assert torch.isfinite(out).all() and std.item() == pytest.approx(1e-6)


def test_a_checkpoint_from_before_object_weight_loads_as_the_plain_mean(tmp_path):
    from dataclasses import asdict

    from gem4d_lite.checkpoints.io import save_checkpoint
    from gem4d_lite.checkpoints.loaders import load_world_model

    config = _config("none", object_weight=20.0)
    video = config.build_video()
    recorded = asdict(config)
    save_checkpoint(tmp_path / "new", video.state_dict(), "world_model", recorded)
    assert load_world_model(tmp_path / "new")[1].object_weight == 20.0
    del recorded["object_weight"]  # as written before the field existed
    save_checkpoint(tmp_path / "old", video.state_dict(), "world_model", recorded)
    assert load_world_model(tmp_path / "old")[1].object_weight == 0.0


def test_mirror_shows_about_half_of_each_batch_mirrored_and_leaves_the_rest_of_the_stream_alone():
    clips = _clips(n=6)
    plain = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0))
    mirror = WorldModelJob(clips, _vae(), _config("none", object_weight=5.0, mirror=True))
    a = plain.batch(torch.Generator().manual_seed(5), 32, torch.device("cpu"))
    b = mirror.batch(torch.Generator().manual_seed(5), 32, torch.device("cpu"))
    flipped = torch.tensor([not torch.equal(x, y) for x, y in zip(a["latents"], b["latents"])])
    assert 4 <= int(flipped.sum()) <= 28  # about half, drawn per sample
    for key in ("ids", "t", "noise"):
        assert torch.equal(a[key], b[key])  # the draws before the mirror's are unchanged
    assert torch.equal(a["latents"][~flipped], b["latents"][~flipped])
    assert torch.equal(b["weights"][flipped], torch.flip(a["weights"][flipped], dims=[-1]))
    index = random_indices(torch.Generator().manual_seed(5), len(clips.rgb), 32)
    # the mirrored rows are the VAE's latents of the mirrored frames, in the unmirrored clips' flow space
    latents = encode_clips(_vae(), np.ascontiguousarray(clips.rgb[:, :, :, ::-1]))
    video = mirror.module.video
    assert torch.equal(video.residual_scale, plain.module.video.residual_scale)
    assert torch.equal(b["first"][flipped], latents[index[flipped], 0])
    assert torch.allclose(b["latents"][flipped], video.to_flow_space(latents[:, 1:], latents[:, 0])[index[flipped]],
                          atol=1e-6)


def test_mirror_is_for_the_plain_variant_and_left_out_of_the_record_while_off():
    with pytest.raises(ValueError, match="mirror applies to variant 'none' only"):
        _config("dynamic", mirror=True)
    assert "mirror" not in _config("none").as_dict()
    assert _config("none", mirror=True).as_dict()["mirror"] is True
