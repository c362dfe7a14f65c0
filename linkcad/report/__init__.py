"""The run's report: ``RUN/report.html`` and its pictures.

- :mod:`~linkcad.report.page`: the page and the paper's Table 1 for the run.
- :mod:`~linkcad.report.render`: renders, the deployment GIF, plots, ``linkage.glb``.
"""
