"""The world model's config: what defines a world-model run, saved in its checkpoint.

:class:`WorldModelConfig` builds the video DiT (:meth:`WorldModelConfig.build_video`) and the
instruction tokenizer; the training job (:mod:`gem4d_lite.train.world_model_job`) reads the rest
(alpha, mask ratio, the geometry DiT's size, the time schedule, the loss weights). The variants are
described there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from gem4d_lite.data.tokenizer import WordTokenizer
from gem4d_lite.models.video_dit import VideoDiT

VARIANTS = ("none", "dep", "static", "dynamic", "repa", "gf", "tesseract")
VARIANT_FIELDS = ("gf_scale_weight", "depth_subcells")  # set for gf / tesseract only (None elsewhere)
OFF_BY_DEFAULT = ("instruction_tokens", "mirror")  # added after the shipped set: a record leaves them out while off
TEACHER_OF = {"static": "static", "dynamic": "dynamic", "repa": "dynamic", "gf": "dynamic"}
TESSERACT_SUBCELLS = 2  # 2 x 2 log depths per latent cell: D = 4 channels, as many as the VAE latent's
WEIGHT_PARTS = ("objects", "gripper", "moving")
GF_SCALE_WEIGHT = 1.0  # weight of GF's scale term beside its angular term (the release's default)


@dataclass
class WorldModelConfig:
    """Everything that defines a world-model run (saved in its checkpoint).

    variant: one of VARIANTS; alpha: weight of L_geo (ignored for ``none``); mask_ratio: the
    fraction of geometry tokens replaced by the mask token; loss_on_masked: L_geo on the masked
    tokens only (else on all); mid_block: the block whose output is m_t; hidden, depth, heads,
    patch: video DiT size; geo_hidden, geo_depth: geometry DiT size; time_mean, time_std: the
    logit-normal training-time schedule; vocabulary, instruction_length: the tokenizer; residual:
    the flow generates latent changes from I_0 (:class:`VideoDiT`'s residual parameterization);
    object_weight: extra weight of L_vid on the latent cells that show a moved object in frame f or
    in I_0 (:func:`gem4d_lite.train.world_model_job.object_weights`; 0 = the plain flow-matching mean;
    the shipped recipe is 20, which moves the block in every task, docs/results.md *Which motion is learned*);
    instruction_dropout: the fraction of training clips whose instruction is replaced by padding ids (the null condition of
    classifier-free guidance, :class:`gem4d_lite.models.world_model.Guidance`; 0 = never);
    weight_parts: which pixels ``object_weight`` weights (``WEIGHT_PARTS``): ``"objects"`` (the moved objects),
    ``"gripper"`` (the moved objects and the gripper, not the arm) or ``"moving"`` (everything that moves: the arm and
    the gripper too);
    gf_scale_weight: ``gf`` only, the weight of its scale term in L_geo (None = :data:`GF_SCALE_WEIGHT`);
    depth_subcells: ``tesseract`` only, s x s log depths per latent cell (None = :data:`TESSERACT_SUBCELLS`);
    instruction_tokens: the instruction's words also enter the video DiT's attention as tokens
    (CogVideoX's joint attention over text and video), beside the adaLN embedding (:class:`VideoDiT`);
    mirror: each training clip is shown mirrored left to right half of the time (a mirrored tabletop world, whose
    instructions name no side; ``none`` only, whose targets are the frames alone).
    gf_scale_weight and depth_subcells stay None for the other variants and instruction_tokens stays off unless
    asked for, so configs (and checkpoints written before these fields existed) mean exactly what they meant
    before; see :meth:`as_dict`.
    """

    variant: str = "none"
    alpha: float = 1.0
    mask_ratio: float = 0.25
    loss_on_masked: bool = False
    mid_block: int = 2
    hidden: int = 160  # 3.0 M parameters; 112 (1.5 M) learned too little motion (docs/results.md)
    depth: int = 6
    heads: int = 4
    patch: int = 4
    geo_hidden: int = 96
    geo_depth: int = 2
    time_mean: float = 0.8
    time_std: float = 0.8
    latent_channels: int = 4
    latent_size: int = 16
    num_frames: int = 8
    vocabulary: list[str] = field(default_factory=list)
    instruction_length: int = 12
    residual: bool = True
    object_weight: float = 20.0  # 0 (the plain mean) moved the block only when it was carried to the bin
    instruction_dropout: float = 0.0
    weight_parts: str = "objects"
    gf_scale_weight: float | None = None
    depth_subcells: int | None = None
    instruction_tokens: bool = False
    mirror: bool = False

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if not self.object_weight >= 0:
            raise ValueError(f"object_weight must be >= 0, got {self.object_weight}")
        if self.weight_parts not in WEIGHT_PARTS:
            raise ValueError(f"weight_parts must be one of {WEIGHT_PARTS}, got {self.weight_parts!r}")
        if not 0 <= self.instruction_dropout < 1:
            raise ValueError(f"instruction_dropout must lie in [0, 1), got {self.instruction_dropout}")
        if self.mirror and self.variant != "none":
            raise ValueError(f"mirror applies to variant 'none' only (its geometry targets or depth would have to be "
                             f"mirrored too), got {self.variant!r}")
        self._resolve("gf_scale_weight", "gf", GF_SCALE_WEIGHT)
        self._resolve("depth_subcells", "tesseract", TESSERACT_SUBCELLS)
        if self.variant == "gf" and not self.gf_scale_weight >= 0:
            raise ValueError(f"gf_scale_weight must be >= 0, got {self.gf_scale_weight}")
        if self.variant == "tesseract" and not (isinstance(self.depth_subcells, int) and self.depth_subcells >= 1):
            raise ValueError(f"depth_subcells must be an int >= 1, got {self.depth_subcells!r}")

    def _resolve(self, name: str, variant: str, default) -> None:
        """A variant-specific field: its default for ``variant``, and None (unset) for the others."""
        if self.variant == variant:
            if getattr(self, name) is None:
                setattr(self, name, default)
        elif getattr(self, name) is not None:
            raise ValueError(f"{name} applies to variant {variant!r} only, got {getattr(self, name)!r} "
                             f"for {self.variant!r}")

    def recipe(self) -> dict:
        """What every variant of one shipped set shares: the config less the variant and its own fields."""
        return {k: v for k, v in asdict(self).items() if k not in ("variant", *VARIANT_FIELDS)}

    @classmethod
    def from_record(cls, record: dict) -> "WorldModelConfig":
        """The config a checkpoint's record (:meth:`as_dict`) means. Records written before ``object_weight``
        existed were trained on the plain mean of L_vid (0); the fields :meth:`as_dict` leaves out take their
        defaults."""
        return cls(**{"object_weight": 0.0, **record})

    def as_dict(self) -> dict:
        """The config as its checkpoint records it: every field, less the variant-specific ones left
        None and the ``OFF_BY_DEFAULT`` ones left off (so the other records are byte for byte those written
        before these fields)."""
        return {k: v for k, v in asdict(self).items()
                if not (k in VARIANT_FIELDS and v is None) and not (k in OFF_BY_DEFAULT and not v)}

    @property
    def uses_geometry_targets(self) -> bool:
        """Whether the job needs g_0 (patchified depth or teacher tokens)."""
        return self.variant not in ("none", "tesseract")

    @property
    def uses_geometry_dit(self) -> bool:
        return self.variant in ("dep", "static", "dynamic")

    def build_video(self) -> VideoDiT:
        return VideoDiT(latent_channels=self.latent_channels, latent_size=self.latent_size,
                        num_frames=self.num_frames, patch=self.patch, hidden=self.hidden, depth=self.depth,
                        heads=self.heads, vocab_size=len(self.vocabulary) + 1, mid_block=self.mid_block,
                        instruction_length=self.instruction_length, residual=self.residual,
                        depth_subcells=self.depth_subcells or 0, instruction_tokens=self.instruction_tokens)

    def tokenizer(self) -> WordTokenizer:
        return WordTokenizer(list(self.vocabulary), self.instruction_length)
