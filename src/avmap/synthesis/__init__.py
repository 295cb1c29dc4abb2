"""Synthesis (paper 2.2, 3.3 b): the method registry, subset choice, EM inversion, assembly,
MLPG trajectories, the hybrid, the baselines, the audio transforms (VTLN, fMLLR), offline and
streaming synthesis, the reference implementation.
"""
