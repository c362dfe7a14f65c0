"""Bent bars (paper 5.3): elastic particle chains that bend around collisions.

- :mod:`~linkcad.deform.model`: the chains, their layers, pairs and poses.
- :mod:`~linkcad.deform.energies`: stretching, bending and collision residuals.
- :mod:`~linkcad.deform.solve`: the contraction steps and their least squares.
"""
