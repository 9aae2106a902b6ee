"""User code for the open-evaluator tests, imported by path (``tests.evaluate.user_code:...``)
from the repository root, as a user's own module would be."""

from __future__ import annotations

from typing import Any

from armbench.baselines import make


def make_lqr(env: Any) -> Any:
    """A factory returning the shipped LQR: its rows must equal the ``lqr`` rows exactly."""
    return make("lqr", env)


class LQRWrapper:
    """A class taking the env (the other factory form), delegating to the shipped LQR."""

    version = "test-1"

    def __init__(self, env: Any) -> None:
        self.inner = make("lqr", env)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> Any:
        return self.inner.predict(observation, state, episode_start, deterministic)


class SingleOnly:
    """Accepts one observation at a time only (the evaluator must fall back to per-seed calls)."""

    def __init__(self, env: Any) -> None:
        self.inner = make("lqr", env)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> Any:
        if getattr(observation, "ndim", 1) != 1:
            raise ValueError("one observation at a time, please")
        return self.inner.predict(observation, state, episode_start, deterministic)


NOT_A_CONTROLLER = 42
