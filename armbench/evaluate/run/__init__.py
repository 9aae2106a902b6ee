"""Running an evaluation: controller entries, episodes, units of work, their storage and the
tidy results table.

Imports :mod:`armbench.evaluate.spec` and :mod:`armbench.evaluate.linear` only.

- :mod:`~armbench.evaluate.run.controllers`: resolving ``--controllers`` entries;
- :mod:`~armbench.evaluate.run.residual`: residual agents' training ranges and deployment;
- :mod:`~armbench.evaluate.run.episodes`: one controller on one case for the run's seeds;
- :mod:`~armbench.evaluate.run.runner`: units, the worker pool, resumable storage;
- :mod:`~armbench.evaluate.run.storage`: unit files, their keys and signatures;
- :mod:`~armbench.evaluate.run.results`: the tidy table and its cell statistics;
- :mod:`~armbench.evaluate.run.distributed`: a Dask scheduler for the units;
- :mod:`~armbench.evaluate.run.notices`: the evaluator's one-line notices;
- :mod:`~armbench.evaluate.run.listing`: ``armbench controllers``.
"""
