"""The source documents' printed results and ``armbench reproduce``, which recomputes them.

Reads the scenarios (:mod:`armbench.evaluate.spec`) and the designs; nothing else of the
evaluator depends on it.

- :mod:`~armbench.evaluate.papers.published`: every printed number, with its source;
- :mod:`~armbench.evaluate.papers.reproduce`: the numbers recomputed, compared and drawn.
"""
