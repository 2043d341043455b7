"""Evaluation: rollouts of world models on held-out clips, graded against the trivial floors."""
