"""What is measured: the scenarios and suites, the episode metrics and the statistics.

The lowest room of the evaluator; it imports nothing else of :mod:`armbench.evaluate`.

- :mod:`~armbench.evaluate.spec.scenarios`: named scenarios, their cases and the suites;
- :mod:`~armbench.evaluate.spec.metrics`: the per-episode metrics and the benchmark score;
- :mod:`~armbench.evaluate.spec.stats`: paired tests, Holm, IQM and bootstrap intervals.
"""
