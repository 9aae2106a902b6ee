"""Exceptions shared across armbench's layers (all subclass builtins, as the project requires).

A module of its own, imported by :mod:`armbench.analysis` (which must not load the baselines,
the envs or numba) as well as by the designs and the evaluator. The baselines re-export them
(``armbench.baselines.DesignError`` is this class).
"""

from __future__ import annotations


class DesignError(ValueError):
    """A design's inputs are invalid (shapes, symmetry, definiteness, stabilisability, ...).

    The message names the violated condition and what to change.
    """


class SynthesisError(DesignError):
    """A synthesis routine cannot produce a controller for this problem (a failed rank or
    jω-axis condition, no stabilising Riccati solution, gamma iteration failure, ...)."""


class SynthesisTimeout(SynthesisError, TimeoutError):  # noqa: N818 (reads as the event)
    """A synthesis routine exceeded its time budget and was stopped."""


class ControllerDivergedError(ArithmeticError):
    """A controller's output or internal state became non-finite (an unstable controller, e.g.
    the 20 ms [Marques] controller as printed); the message names the controller."""
