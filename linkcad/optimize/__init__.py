"""Repositioning by simulated annealing (paper 5.2).

- :mod:`~linkcad.optimize.objective`: earliest collision and contraction ratio.
- :mod:`~linkcad.optimize.problem`: a sample, its checks (:class:`Limits`) and its score.
- :mod:`~linkcad.optimize.anneal`: Algorithm 1: proposals, schedule, one chain.
- :mod:`~linkcad.optimize.runner`: many chains, time budgets, checkpoints
  (annealing chains, not the bend's particle chains).
"""
