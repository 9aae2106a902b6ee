"""A third-party controller package: armbench finds it through its entry point alone.

``make_soft_lqr`` designs armbench's servo LQR with a ten times heavier input weight than
the shipped default (a gentler, slower loop) on the single-axis [Marques] arm.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from armbench.baselines import make


def make_soft_lqr(env: Any) -> Any:
    """Servo LQR with R ten times the default's (1 / (0.1 u_max)^2), i.e. about 3x less gain."""
    u_max = np.asarray(env.action_space.high, dtype=np.float64)
    n = u_max.size
    q = np.diag(np.concatenate([np.full(n, 1e3), np.full(n, 1e4), np.full(n, 1.0)]))
    return make("lqr", env, Q=q, R=np.diag(10.0 / (0.1 * u_max) ** 2))


make_soft_lqr.applies_to = ("marques",)  # type: ignore[attr-defined]
