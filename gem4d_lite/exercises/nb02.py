"""Checks for notebook 02 (dual flow matching): the time convention, Eq. 8 by hand, alpha = 0, the mask."""

from __future__ import annotations

from collections.abc import Callable

import torch

from gem4d_lite.exercises import call
from gem4d_lite.flow.path import interpolate, target_velocity
from gem4d_lite.flow.samplers import sample
from gem4d_lite.train.analysis import backbone_gradients, block_norms, decomposition_rows, warmed_objective


def check_time_convention(answer: Callable, seed: int = 3, n: int = 500) -> str:
    """Exercise 0: ``answer(x_t, v, t)`` -> (x_data, noise), (n, 2) each, on random straight paths."""
    gen = torch.Generator().manual_seed(seed)
    x, eps, t = 2 * torch.randn(n, 2, generator=gen), torch.randn(n, 2, generator=gen), torch.rand(n, generator=gen)
    x_t, v = interpolate(x, eps, t), target_velocity(x, eps)
    data, noise = call(answer, x_t, v, t)
    assert torch.allclose(torch.as_tensor(data), x, atol=1e-4), "the data sample is wrong: at t = 0 the path is x"
    assert torch.allclose(torch.as_tensor(noise), eps, atol=1e-4), "the noise is wrong: at t = 1 the path is the noise"
    half = torch.full((n,), 0.5)
    one_step = sample(lambda x_, t_: v, interpolate(x, eps, half), steps=1, t_start=0.5, t_end=0.0)
    assert torch.allclose(one_step, x, atol=1e-4)
    return ("x = x_t - t v* and noise = x_t + (1 - t) v*: t = 0 is data, t = 1 is noise, and one Euler step from t "
            "down to 0 with the true velocity (dt = -t) lands exactly on the data")


def reference_geometry_gradient(objective, batch: dict) -> dict[str, torch.Tensor]:
    """Joint minus appearance gradient of every video DiT parameter (Eq. 8's second term, alpha included)."""
    grads = backbone_gradients(objective, batch)
    return {n: grads["joint"][n] - grads["appearance"][n] for n in grads["joint"]}


def check_geometry_gradient(answer: Callable, blocks_answer: Callable, objective, batch: dict) -> str:
    """Exercise 1: ``answer(objective, batch)`` -> name -> gradient; ``blocks_answer(mid_block, depth)`` -> 1-indexed blocks."""
    reference = reference_geometry_gradient(objective, batch)
    yours = call(answer, objective, batch)
    missing = set(reference) - set(yours)
    assert not missing, f"your dict lacks {len(missing)} parameters, e.g. {sorted(missing)[:3]}"
    flat_yours = torch.cat([torch.as_tensor(yours[n]).detach().flatten() for n in reference])
    flat_ref = torch.cat([reference[n].flatten() for n in reference])
    assert flat_ref.norm() > 0, "the objective's geometry DiT has not moved yet: warm it up first"
    relative = ((flat_yours - flat_ref).norm() / flat_ref.norm()).item()
    assert relative < 1e-4, (f"relative difference {relative:.2e} to joint minus appearance: differentiate L_geo with "
                             "respect to m_t, push that back with grad_outputs, and multiply by alpha")
    depth, mid = objective.config.depth, objective.config.mid_block
    per_block = block_norms(reference, depth)
    reached = [i + 1 for i in range(depth) if per_block[i] > 0]
    blocks = list(call(blocks_answer, mid, depth))
    assert blocks == reached, f"with m_t after block {mid} of {depth}, your blocks {blocks} are not the ones reached"
    return (f"relative difference {relative:.1e}; the geometry-induced gradient reaches blocks {reached} of {depth} "
            "(per-block norms " + ", ".join(f"{x:.2g}" for x in per_block) + "): L_geo enters only through m_t, so "
            "it trains the blocks that produce m_t and leaves those above it and the output head alone")


def check_alpha_zero(answer: Callable, clips, vae, steps: int = 10, **run) -> str:
    """Exercise 2: ``answer()`` -> {"geometry_norm": float, "geometry_dit_learns": bool} for a run at alpha = 0."""
    yours = call(answer)
    rows = decomposition_rows(clips, vae, alpha=0.0, steps=steps, every=max(1, steps // 5), **run)
    norms = [r["geometry_norm"] for r in rows]
    assert all(n == float(yours["geometry_norm"]) for n in norms), (
        f"the geometry-induced norms were {sorted(set(round(n, 6) for n in norms))}, not {yours['geometry_norm']}")
    objective, _ = warmed_objective(clips, vae, alpha=0.0, steps=5, **run)
    head = objective.geometry.final_layer.linear
    learns = bool(torch.count_nonzero(head.weight) or torch.count_nonzero(head.bias))
    assert bool(yours["geometry_dit_learns"]) == learns, (
        "look at the geometry DiT's zero-initialized output layer after a few steps at alpha = 0: "
        f"it is {'no longer' if learns else 'still'} all zero")
    return ("with alpha = 0 the joint gradient is the appearance gradient exactly, and the geometry DiT gets an all-zero "
            "gradient too: its zero-initialized output layer stays at zero, it predicts v = 0, and L_geo stays the mean "
            "of (noise - g_0)^2, about 2 for standardized g_0 and unit noise (L_geo in the rows: "
            f"{rows[0]['L_geo']:.3f} -> {rows[-1]['L_geo']:.3f})")


def blind_ratios(objective, batch: dict, grid: list[float] | None = None) -> list[float]:
    """The mask ratios on ``grid`` (default 0, 0.05, ..., 1) at which the geometry DiT's output ignores g_t."""
    geometry = objective.geometry
    grid = grid or [round(0.05 * k, 2) for k in range(21)]
    with torch.no_grad():
        _, m_t = objective.video_loss(batch)
        t = batch["t"]
        g_a = interpolate(batch["g0"], batch["g_noise"], t)
        g_b = interpolate(batch["g0"], torch.randn(batch["g0"].shape, generator=torch.Generator().manual_seed(9)), t)

        def blind(ratio: float) -> bool:
            va = geometry(geometry.mask_tokens(g_a, ratio, scores=batch["mask_scores"])[0], t, m_t)
            vb = geometry(geometry.mask_tokens(g_b, ratio, scores=batch["mask_scores"])[0], t, m_t)
            return torch.equal(va, vb)

        return [r for r in grid if blind(r)]


def check_mask(answer: Callable, objective, batch: dict) -> str:
    """Exercise 3: ``answer(num_tokens)`` -> {"smallest_blind_ratio": float, "visible_at_0.95": int}."""
    n = int(batch["g0"].shape[1])
    yours = call(answer, n)
    found = blind_ratios(objective, batch)
    assert found, "no ratio on the grid hides g_t (is the geometry DiT's output layer still zero?)"
    assert float(yours["smallest_blind_ratio"]) == found[0], (
        f"at ratio {yours['smallest_blind_ratio']} the prediction still changes with g_t")
    visible = n - round(0.95 * n)
    assert int(yours["visible_at_0.95"]) == visible, f"mask_tokens hides round(ratio * N) of the N = {n} tokens"
    return (f"the prediction ignores g_t from ratio {found[0]:g} on, where round(ratio N) = N; at 0.95, {visible} of {n} "
            "tokens stay visible and attention spreads them to every token; the default 0.25 hides a quarter, whose geometry must come from "
            "m_t and the visible neighbours")
