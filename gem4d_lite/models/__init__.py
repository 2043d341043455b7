"""Neural networks of gem4d_lite (docs/design.md §1.2-1.3 and §2).

- :mod:`gem4d_lite.models.dit`: shared DiT pieces as in facebookresearch/DiT (timestep
  embedder, adaLN-Zero block, final layer, frozen sin-cos space-time positions, patchify).
- :mod:`gem4d_lite.models.video_dit`: the video DiT (backbone E + head U) predicting the flow
  velocity of a noised latent clip, conditioned on the clean latent of I_0 (channel
  concatenation) and an instruction; exposes ``m_t``, the tokens after a mid-level block.
- :mod:`gem4d_lite.models.geometry_dit`: the small geometry DiT whose only scene input is
  ``m_t``, plus the token mask M.

``models`` knows nothing of ``world``: inputs are plain tensors (latents, token ids).
Time convention (t = 0 data, t = 1 noise): :mod:`gem4d_lite.flow.path`.
"""
