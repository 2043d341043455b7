"""The loss-effects lab: a toy where the pixel loss cannot pin the correspondence down and the geometry flow can.

The data are `world.ambiguity.aperture_pair` clips: a striped floor that moves `shift` m per frame
along world x, stripes at a random angle. Only the motion *across* the stripes changes pixels; the
part along them is invisible (configuration A, moving across the stripes only, renders the same
frames). The "teacher" knows the physical motion: g_0 is, per token (future frame f, 16 x 16 pixel
patch), the mean pixel displacement from frame 0 to f of B's exact tracks that start in that patch.

The model is a small copy of the world model's structure (`LabModel`): a transformer backbone over
the noisy future frames' patch tokens, each concatenated with frame 0's patch (as the video DiT
concatenates I_0), a video head on the last block (flow matching on the frames' change from frame
0), and a 2-block geometry head that predicts the velocity of the noised, masked g_t from m_t, the
output of block `mid_block` (`geometry_reads`: "m_t" as in the paper, or also the noisy frames or
the clean pixels, the control). L = L_vid + alpha L_geo with the same t for both.

`run_setting` trains one setting from scratch (300 steps, about 30 s on one core)
and measures: a ridge probe from m_t to each token's displacement, fitted on the training clips and
graded on held-out clips (R^2 of the visible across-stripe part and of the hidden along-stripe
part), the tracks it predicts (frame-0 pixel + its patch's predicted displacement) against B's
true tracks (px), and the geometry-induced and appearance gradient norms into the backbone.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from gem4d_lite.world import ambiguity

PATCH = 16
READS = ("m_t", "m_t + noisy frames", "m_t + pixels")


@dataclass(frozen=True)
class LabConfig:
    """One setting of the lab (alpha, mask_ratio, mid_block, geometry_reads are the widget's controls)."""

    alpha: float = 1.0
    mask_ratio: float = 0.5
    mid_block: int = 2
    geometry_reads: str = "m_t"
    steps: int = 300
    depth: int = 4
    hidden: int = 64
    batch_size: int = 16
    lr: float = 2e-3
    seed: int = 0


@dataclass
class LabData:
    """Clips of the aperture toy. N clips, F frames of H x W pixels, P tracks, n = (H / 16)^2 patches.

    frames (N, F, H, W) float32 grey levels in [0, 1]; tracks (N, F, P, 2) px (B, the physical
    motion); tracks_a (N, F, P, 2) px (A, the pixel-equivalent motion across the stripes); visible
    (N, F, P); patch (N, P) the frame-0 patch of each track; displacement (N, F - 1, n, 2) px, g_0
    before scaling; has_tracks (N, F - 1, n) bool; shift (N,) m per frame; angle_deg (N,).
    """

    frames: np.ndarray
    tracks: np.ndarray
    tracks_a: np.ndarray
    visible: np.ndarray
    patch: np.ndarray
    displacement: np.ndarray
    has_tracks: np.ndarray
    shift: np.ndarray
    angle_deg: np.ndarray

    def subset(self, index) -> "LabData":
        return LabData(**{k: getattr(self, k)[index] for k in self.__dataclass_fields__})

    def __len__(self) -> int:
        return len(self.frames)


def patch_displacement(tracks: np.ndarray, visible: np.ndarray, size: int) -> tuple[np.ndarray, ...]:
    """Per-patch mean displacement from frame 0 of the tracks that start in it.

    tracks (F, P, 2) px, visible (F, P) -> (patch (P,), displacement (F - 1, n, 2), has_tracks (F - 1, n)).
    """
    grid = size // PATCH
    cell = np.clip(np.floor(tracks[0] / PATCH).astype(int), 0, grid - 1)
    patch = cell[:, 1] * grid + cell[:, 0]
    frames, n = tracks.shape[0], grid * grid
    out, has = np.zeros((frames - 1, n, 2), np.float32), np.zeros((frames - 1, n), bool)
    for f in range(1, frames):
        ok = visible[0] & visible[f]
        for p in range(n):
            mine = ok & (patch == p)
            if mine.any():
                out[f - 1, p] = (tracks[f, mine] - tracks[0, mine]).mean(0)
                has[f - 1, p] = True
    return patch, out, has


def make_lab_data(num_clips: int, seed: int = 0, num_frames: int = 4, num_tracks: int = 400) -> LabData:
    """``num_clips`` aperture clips with shift ~ U(0.01, 0.05) m per frame and stripe angle ~ U(25, 65) deg."""
    rng = np.random.default_rng(seed)
    fields = {k: [] for k in LabData.__dataclass_fields__}
    for i in range(num_clips):
        shift, angle = float(rng.uniform(0.01, 0.05)), float(rng.uniform(25.0, 65.0))
        pair = ambiguity.aperture_pair(shift=shift, stripe_angle_deg=angle, num_frames=num_frames,
                                       seed=int(seed * 100_003 + i), num_tracks=num_tracks)
        patch, disp, has = patch_displacement(pair.tracks_b, pair.visible, pair.rgb_b.shape[1])
        fields["frames"].append(pair.rgb_b.astype(np.float32).mean(-1) / 255.0)
        fields["tracks"].append(pair.tracks_b)
        fields["tracks_a"].append(pair.tracks_a)
        fields["visible"].append(pair.visible)
        fields["patch"].append(patch)
        fields["displacement"].append(disp)
        fields["has_tracks"].append(has)
        fields["shift"].append(shift)
        fields["angle_deg"].append(angle)
    return LabData(**{k: np.stack(v) if k not in ("shift", "angle_deg") else np.array(v) for k, v in fields.items()})


def patchify(frames: torch.Tensor) -> torch.Tensor:
    """(B, F, H, W) -> (B, F * n, PATCH * PATCH) tokens, frame-major, row-major patches."""
    b, f, h, w = frames.shape
    x = frames.reshape(b, f, h // PATCH, PATCH, w // PATCH, PATCH).permute(0, 1, 2, 4, 3, 5)
    return x.reshape(b, f * (h // PATCH) * (w // PATCH), PATCH * PATCH)


def _time_features(t: torch.Tensor, dim: int) -> torch.Tensor:
    freqs = torch.exp(torch.linspace(0, np.log(100.0), dim // 2))
    return torch.cat([torch.sin(t[:, None] * freqs), torch.cos(t[:, None] * freqs)], dim=1)


def _block(hidden: int) -> nn.Module:
    return nn.TransformerEncoderLayer(hidden, nhead=4, dim_feedforward=2 * hidden, dropout=0.0, batch_first=True,
                                      norm_first=True)


class LabModel(nn.Module):
    """Backbone E (``depth`` blocks; m_t = output of block ``mid_block``), video head U, geometry head (2 blocks)."""

    def __init__(self, config: LabConfig, num_tokens: int) -> None:
        super().__init__()
        if not 1 <= config.mid_block <= config.depth:
            raise ValueError(f"mid_block must lie in [1, {config.depth}], got {config.mid_block}")
        if config.geometry_reads not in READS:
            raise ValueError(f"geometry_reads must be one of {READS}, got {config.geometry_reads!r}")
        h, d = config.hidden, PATCH * PATCH
        self.config = config
        self.embed = nn.Linear(2 * d, h)
        self.pos = nn.Parameter(0.02 * torch.randn(num_tokens, h))
        self.time = nn.Linear(h, h)
        self.blocks = nn.ModuleList(_block(h) for _ in range(config.depth))
        self.video_head = nn.Sequential(nn.LayerNorm(h), nn.Linear(h, d))
        self.g_embed = nn.Linear(2, h)
        self.mask_token = nn.Parameter(torch.zeros(h))
        self.from_m = nn.Linear(h, h)
        self.from_input = nn.Linear(d, h) if config.geometry_reads != "m_t" else None
        self.g_time = nn.Linear(h, h)
        self.g_blocks = nn.ModuleList(_block(h) for _ in range(2))
        self.g_head = nn.Sequential(nn.LayerNorm(h), nn.Linear(h, 2))

    def backbone(self, x_t: torch.Tensor, first: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Noisy tokens x_t (B, N, d), frame-0 tokens (B, N, d), t (B,) -> (video velocity (B, N, d), m_t (B, N, h))."""
        x = self.embed(torch.cat([x_t, first], -1)) + self.pos + self.time(_time_features(t, self.pos.shape[1]))[:, None]
        m_t = None
        for index, block in enumerate(self.blocks, start=1):
            x = block(x)
            if index == self.config.mid_block:
                m_t = x
        return self.video_head(x), m_t

    def geometry(self, g_t: torch.Tensor, t: torch.Tensor, m_t: torch.Tensor, mask: torch.Tensor,
                 extra: torch.Tensor | None = None) -> torch.Tensor:
        """Velocity of g_t (B, N, 2) from m_t (and ``extra`` (B, N, d) in the control); ``mask`` (B, N) bool hides g_t."""
        g = torch.where(mask[..., None], self.mask_token, self.g_embed(g_t))
        g = g + self.from_m(m_t) + self.g_time(_time_features(t, m_t.shape[-1]))[:, None]
        if self.from_input is not None:
            g = g + self.from_input(extra)
        for block in self.g_blocks:
            g = block(g)
        return self.g_head(g)


@dataclass
class Prepared:
    """Tensors of one LabData: future (B, N, d) change from frame 0 (scaled), first (B, N, d), pixels (B, N, d)
    the clean future frames, g0 (B, N, 2) scaled displacement, weight (B, N) 1 where a patch has tracks."""

    future: torch.Tensor
    first: torch.Tensor
    pixels: torch.Tensor
    g0: torch.Tensor
    weight: torch.Tensor


def prepare(data: LabData, video_scale: float, g_scale: float) -> Prepared:
    frames = torch.as_tensor(data.frames)
    later, first = frames[:, 1:], frames[:, :1].expand_as(frames[:, 1:])
    return Prepared(future=patchify(later - first) / video_scale, first=patchify(first), pixels=patchify(later),
                    g0=torch.as_tensor(data.displacement).flatten(1, 2) / g_scale,
                    weight=torch.as_tensor(data.has_tracks).flatten(1, 2).float())


def losses(model: LabModel, batch: Prepared, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L_vid, L_geo, m_t) of one batch, one t per clip shared by both flows (t = 0 data, 1 noise)."""
    b, n = batch.g0.shape[:2]
    t = torch.rand(b, generator=generator)
    noise = torch.randn(batch.future.shape, generator=generator)
    x_t = (1 - t[:, None, None]) * batch.future + t[:, None, None] * noise
    v_video, m_t = model.backbone(x_t, batch.first, t)
    l_vid = (v_video - (noise - batch.future)).square().mean()
    g_noise = torch.randn(batch.g0.shape, generator=generator)
    g_t = (1 - t[:, None, None]) * batch.g0 + t[:, None, None] * g_noise
    count = round(model.config.mask_ratio * n)
    order = torch.rand(b, n, generator=generator).argsort(dim=1)
    mask = torch.zeros(b, n, dtype=torch.bool).scatter_(1, order[:, :count], True)
    extra = {"m_t": None, "m_t + noisy frames": x_t, "m_t + pixels": batch.pixels}[model.config.geometry_reads]
    v_geo = model.geometry(g_t, t, m_t, mask, extra)
    per_token = (v_geo - (g_noise - batch.g0)).square().mean(-1)
    l_geo = (per_token * batch.weight).sum() / batch.weight.sum().clamp_min(1.0)
    return l_vid, l_geo, m_t


def _index(batch: Prepared, idx: torch.Tensor) -> Prepared:
    return Prepared(*(getattr(batch, k)[idx] for k in Prepared.__dataclass_fields__))


def gradient_split(model: LabModel, batch: Prepared, generator: torch.Generator) -> dict[str, float]:
    """Norms of the appearance gradient dL_vid/dtheta and the geometry-induced alpha dL_geo/dtheta (backbone only)."""
    params = [p for name, p in model.named_parameters()
              if name.startswith(("embed", "pos", "time", "blocks"))]
    l_vid, l_geo, _ = losses(model, batch, generator)
    appearance = torch.autograd.grad(l_vid, params, retain_graph=True, allow_unused=True)
    geometry = torch.autograd.grad(model.config.alpha * l_geo, params, allow_unused=True)
    norm = lambda grads: float(torch.sqrt(sum((g.square().sum() for g in grads if g is not None), torch.tensor(0.0))))
    return {"appearance_norm": norm(appearance), "geometry_norm": norm(geometry)}


@torch.no_grad()
def mid_tokens(model: LabModel, batch: Prepared, t: float = 0.5, seed: int = 123) -> np.ndarray:
    """m_t of every clip at a fixed t with seeded noise: (B, N, h)."""
    noise = torch.randn(batch.future.shape, generator=torch.Generator().manual_seed(seed))
    tt = torch.full((batch.future.shape[0],), t)
    _, m_t = model.backbone((1 - t) * batch.future + t * noise, batch.first, tt)
    return m_t.numpy()


def ridge_probe(x: np.ndarray, y: np.ndarray, ridge: float = 1e-2) -> np.ndarray:
    """Weights (h + 1, k) of y ~ [x, 1] W, fitted by ridge regression on (M, h) and (M, k)."""
    x1 = np.concatenate([x, np.ones((len(x), 1))], 1).astype(np.float64)
    return np.linalg.solve(x1.T @ x1 + ridge * len(x) * np.eye(x1.shape[1]), x1.T @ y.astype(np.float64))


def apply_probe(weights: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.concatenate([x, np.ones((len(x), 1))], 1) @ weights


def stripe_directions(data: LabData) -> np.ndarray:
    """Unit image direction (N, 2) along which A and B differ, from the data themselves (B - A at the last frame)."""
    gap = (data.tracks[:, -1] - data.tracks_a[:, -1])  # (N, P, 2), along the stripes in the image
    mean = np.where(data.visible[:, -1, :, None], gap, 0).sum(1)
    return mean / np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-9)


def r2(prediction: np.ndarray, truth: np.ndarray) -> float:
    return float(1 - np.square(prediction - truth).sum() / max(np.square(truth - truth.mean()).sum(), 1e-12))


def evaluate(model: LabModel, train: LabData, test: LabData, train_t: Prepared, test_t: Prepared,
             g_scale: float) -> dict:
    """Probe m_t -> displacement on ``train``, grade on ``test``: R^2 (all, across, along), tracking errors (px)."""
    mt_train, mt_test = mid_tokens(model, train_t), mid_tokens(model, test_t)
    keep = train.has_tracks.reshape(len(train), -1)
    w = ridge_probe(mt_train[keep], train.displacement.reshape(len(train), -1, 2)[keep])
    predicted = apply_probe(w, mt_test.reshape(-1, mt_test.shape[-1])).reshape(test.displacement.shape)
    has = test.has_tracks
    along = stripe_directions(test)[:, None, None, :]  # (N, 1, 1, 2)
    proj = lambda v: (v * along).sum(-1)
    across_dir = np.stack([-along[..., 1], along[..., 0]], -1)
    proj_across = lambda v: (v * across_dir).sum(-1)
    out = {"probe_r2": r2(predicted[has], test.displacement[has]),
           "probe_r2_along": r2(proj(predicted)[has], proj(test.displacement)[has]),
           "probe_r2_across": r2(proj_across(predicted)[has], proj_across(test.displacement)[has])}
    # tracks: frame-0 pixel + the predicted displacement of its patch
    n_clips, frames = test.tracks.shape[:2]
    pred_tracks = np.repeat(test.tracks[:, :1], frames, 1).astype(np.float64)
    for i in range(n_clips):
        pred_tracks[i, 1:] += predicted[i][:, test.patch[i]]
    ok = test.visible[:, 1:] & test.visible[:, :1]
    err = lambda tr: float(np.linalg.norm(tr[:, 1:] - test.tracks[:, 1:], axis=-1)[ok].mean())
    out.update({"tracking_error_px": err(pred_tracks), "zero_motion_error_px": err(np.repeat(test.tracks[:, :1], frames, 1)),
                "pixel_equivalent_error_px": err(test.tracks_a), "predicted_tracks": pred_tracks})
    oracle = np.repeat(test.tracks[:, :1], frames, 1).astype(np.float64)
    for i in range(n_clips):
        oracle[i, 1:] += test.displacement[i][:, test.patch[i]]
    out["patch_oracle_error_px"] = err(oracle)
    return out


def run_setting(config: LabConfig, train: LabData, test: LabData, record_every: int = 50) -> dict:
    """Train one setting from scratch and measure it; plain numbers (and the test clips' predicted tracks)."""
    torch.manual_seed(config.seed)
    start = time.perf_counter()
    video_scale = float(np.std(train.frames[:, 1:] - train.frames[:, :1])) + 1e-6
    g_scale = float(np.std(train.displacement[train.has_tracks])) + 1e-6
    train_t, test_t = prepare(train, video_scale, g_scale), prepare(test, video_scale, g_scale)
    model = LabModel(config, train_t.future.shape[1])
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=0.0)
    generator = torch.Generator().manual_seed(config.seed)
    rows = []
    for step in range(config.steps + 1):
        idx = torch.randint(0, len(train), (config.batch_size,), generator=generator)
        batch = _index(train_t, idx)
        if step % record_every == 0 or step == config.steps:
            split = gradient_split(model, batch, torch.Generator().manual_seed(step))
            rows.append({"step": step, **split})
        if step == config.steps:
            break
        l_vid, l_geo, _ = losses(model, batch, generator)
        loss = l_vid + config.alpha * l_geo
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        if step % record_every == 0:
            rows[-1].update({"L_vid": float(l_vid.detach()), "L_geo": float(l_geo.detach())})
    model.eval()
    result = evaluate(model, train, test, train_t, test_t, g_scale)
    late = [r for r in rows if r["step"] >= config.steps // 2]
    result.update({"config": asdict(config), "rows": rows, "seconds": time.perf_counter() - start,
                   "geometry_gradient_late": float(np.mean([r["geometry_norm"] for r in late])),
                   "appearance_gradient_late": float(np.mean([r["appearance_norm"] for r in late]))})
    return result
