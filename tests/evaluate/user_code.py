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


def kill_worker_once(env: Any) -> Any:
    """Kills the worker process building it the first time (a marker file in the working
    directory remembers), then behaves as the shipped LQR: a crash the retry recovers from."""
    import multiprocessing
    import os
    import signal
    from pathlib import Path

    marker = Path("killed-once.marker")
    if multiprocessing.parent_process() is not None and not marker.exists():
        marker.write_text("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return make("lqr", env)


def always_kill_worker(env: Any) -> Any:
    """Kills every worker process that builds it (the main process's up-front check passes)."""
    import multiprocessing
    import os
    import signal

    if multiprocessing.parent_process() is not None:
        os.kill(os.getpid(), signal.SIGKILL)
    return make("lqr", env)


class Slow:
    """The shipped PD, taking 50 ms per decision."""

    version = "slow-1"

    def __init__(self, env: Any) -> None:
        self.inner = make("pd", env)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> Any:  # fmt: skip
        import time

        time.sleep(0.05)
        return self.inner.predict(observation, state, episode_start, deterministic)


class FailsMidEpisode:
    """The shipped PD until its 20th decision, then an exception (a controller bug)."""

    version = "fails-1"

    def __init__(self, env: Any) -> None:
        self.inner = make("pd", env)
        self.calls = 0

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> Any:  # fmt: skip
        self.calls += 1
        if self.calls > 20:
            raise RuntimeError("a bug in the user's controller")
        return self.inner.predict(observation, state, episode_start, deterministic)
