"""fitl: flight-in-the-loop validation of UAV surveillance routes along linear infrastructure.

The face users touch: the public Python API, the ``fitl`` command line (:mod:`fitl.cli`), the
pytest plugin and sweeps. The only package that imports every pipeline stage
(``scenarios`` -> ``planner`` -> ``logs`` -> ``flightsim``).
"""
