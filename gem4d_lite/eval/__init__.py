"""Evaluation of world models on held-out episodes.

competence (the two trivial floors), learning_curve, protocol + tables (mini Tables 1 and 3),
closed_loop + task_success (the whole system and mini Table 2).
"""
