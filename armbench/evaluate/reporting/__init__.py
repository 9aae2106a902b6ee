"""What a run reports: ``report.md``, the leaderboard and decision-time tables, figures and
videos, all built from stored results.

Imports :mod:`armbench.evaluate.spec`, :mod:`~armbench.evaluate.linear` and
:mod:`~armbench.evaluate.run`.

- :mod:`~armbench.evaluate.reporting.report`: the leaderboards and ``report.md``;
- :mod:`~armbench.evaluate.reporting.tables`: ``leaderboard.csv`` and ``decision_time.csv``;
- :mod:`~armbench.evaluate.reporting.timing`: decision times against the decision period;
- :mod:`~armbench.evaluate.reporting.figures`, :mod:`~armbench.evaluate.reporting.styles`:
  the PNG figures and the run-wide controller styles;
- :mod:`~armbench.evaluate.reporting.video`: episode videos.
"""
