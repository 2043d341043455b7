"""Training: clips, jobs (VAE, teachers, depth estimator, world model), the trainer, checkpoints, recipes."""
