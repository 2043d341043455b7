"""Neural networks of gem4d_lite, each beside the config that builds it (docs/design.md §1.2-1.3 and §2).

- :mod:`gem4d_lite.models.dit`: shared DiT pieces as in facebookresearch/DiT (timestep
  embedder, adaLN-Zero block, final layer, frozen sin-cos space-time positions, patchify).
- :mod:`gem4d_lite.models.video_dit`: the video DiT (backbone E + head U) predicting the flow
  velocity of a noised latent clip, conditioned on the clean latent of I_0 (channel
  concatenation) and an instruction; exposes ``m_t``, the tokens after a mid-level block.
- :mod:`gem4d_lite.models.world_model_config`: :class:`WorldModelConfig`, which builds the video DiT
  and the tokenizer (saved in every world-model checkpoint).
- :mod:`gem4d_lite.models.world_model`: inference, :func:`rollout` from I_0 and an instruction.
- :mod:`gem4d_lite.models.geometry_dit`: the small geometry DiT whose only scene input is
  ``m_t``, plus the token mask M.
- :mod:`gem4d_lite.models.vae`, :mod:`.teacher`, :mod:`.depth_estimator`, :mod:`.video_encoder`: the
  tiny VAE, the geometry teacher, the evaluation depth estimator, the FVD-lite feature extractor, each
  with its config (``VAEConfig``, ``TeacherConfig``, ...; ``config.build()`` makes the module).

``models`` reads no world state: its inputs are plain tensors (latents, token ids). What it takes from
below is ``data`` (the tokenizer, the number of clip classes) and ``flow``; it never imports ``world``.
Time convention (t = 0 data, t = 1 noise): :mod:`gem4d_lite.flow.path`.
"""

from gem4d_lite.models.depth_estimator import DepthEstimator, DepthEstimatorConfig
from gem4d_lite.models.geometry_dit import GeometryDiT
from gem4d_lite.models.teacher import GeometryTeacher, TeacherConfig, teacher_loss
from gem4d_lite.models.vae import TinyVAE, VAEConfig, vae_loss
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.video_encoder import VideoEncoder, VideoEncoderConfig
from gem4d_lite.models.world_model import Guidance, rollout, rollout_4d, rollout_noise
from gem4d_lite.models.world_model_config import TEACHER_OF, VARIANTS, WorldModelConfig

__all__ = [
    "DepthEstimator",
    "DepthEstimatorConfig",
    "GeometryDiT",
    "GeometryTeacher",
    "TeacherConfig",
    "teacher_loss",
    "TinyVAE",
    "VAEConfig",
    "vae_loss",
    "VideoDiT",
    "VideoEncoder",
    "VideoEncoderConfig",
    "Guidance",
    "rollout",
    "rollout_4d",
    "rollout_noise",
    "TEACHER_OF",
    "VARIANTS",
    "WorldModelConfig",
]
