"""Studies: the commands that run many closed-loop simulations and report on them.

:mod:`~slungload.studies.reproduce` (the paper's three cases against its numbers),
:mod:`~slungload.studies.compare` (payload controllers over seeds),
:mod:`~slungload.studies.fgdf_tuning` (the FGDF's fading factor sweep) and
:mod:`~slungload.studies.campaign` (Monte Carlo runs and sweeps on Dask). They build on
``sim`` and ``analysis``; nothing but the command line (:mod:`slungload.cli`) imports them.
"""
