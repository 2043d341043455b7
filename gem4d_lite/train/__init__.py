"""Training: the jobs (VAE, teachers, depth estimator, video encoder, world model) and the trainer.

A job turns clips (:mod:`gem4d_lite.data`) into a loss module and batches; :func:`train` runs any job
(AdamW, warm-up + cosine schedule, EMA, snapshots, resume) and writes its checkpoint
(:mod:`gem4d_lite.checkpoints`). The model configs live beside their models in :mod:`gem4d_lite.models`;
the recipes that build the shipped checkpoints are in :mod:`gem4d_lite.studies.recipes`.
"""

from gem4d_lite.train.geometry_jobs import DepthEstimatorJob, TeacherJob, gradient_matching_loss
from gem4d_lite.train.trainer import LoopConfig, TrainJob, TrainResult, make_optimizer, train
from gem4d_lite.train.vae_job import VAEJob
from gem4d_lite.train.video_encoder_job import VideoEncoderJob
from gem4d_lite.train.world_model_job import JointObjective, WorldModelJob

__all__ = [
    "DepthEstimatorJob",
    "TeacherJob",
    "gradient_matching_loss",
    "LoopConfig",
    "TrainJob",
    "TrainResult",
    "make_optimizer",
    "train",
    "VAEJob",
    "VideoEncoderJob",
    "JointObjective",
    "WorldModelJob",
]
