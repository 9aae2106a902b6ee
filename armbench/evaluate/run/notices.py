"""One-line notices of the evaluator (shown once by the CLI, catchable with ``warnings``)."""

from __future__ import annotations

import warnings


class EvaluationNotice(UserWarning):
    """Something the user should know about a run that is not an error (a controller run in
    the main process, a plugin left out of a task, results that cannot be reused)."""


def notify(message: str) -> None:
    """Emit an :class:`EvaluationNotice`."""
    warnings.warn(message, EvaluationNotice, stacklevel=3)
