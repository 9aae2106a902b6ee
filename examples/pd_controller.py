"""A hand-written controller on the armbench leaderboard (docs/guide/own-controller.md).

``JointPD`` is a PD law with gravity compensation and a velocity feed-forward of the reference,
written against the public controller contract only (:mod:`armbench.baselines.catalog`): it
reads the observation by name, designs nothing but a gain per joint, and answers SB3's
``predict``. The class itself is the factory: the evaluator calls ``JointPD(env)`` with each
scenario's design env (nominal model, observation names, limits, period).

From the command line (run from this directory, or give the file path)::

    armbench evaluate --scenarios khan-quintic --controllers my-pd=pd_controller:JointPD
    armbench evaluate --scenarios khan-quintic --controllers examples/pd_controller.py:JointPD

From Python::

    from armbench.evaluate import evaluate
    from pd_controller import JointPD
    evaluate(scenarios=["khan-quintic"], controllers=[("my-pd", JointPD), "lqr"])
"""

from __future__ import annotations

from typing import Any

import numpy as np


class JointPD:
    """PD + gravity compensation on the two-link arms (torques in N m).

    Parameters
    ----------
    env : gymnasium.Env
        The design env of a two-link task.
    omega_n : float
        Closed-loop natural frequency per joint [rad/s] (critically damped, on the diagonal of
        the nominal mass matrix at the operating point).
    """

    version = "1.0"  # part of the identity of stored results: bump it when the law changes
    applies_to = ("two-link",)  # plant family (or task / plant names)

    def __init__(self, env: Any, omega_n: float = 10.0) -> None:
        base = env.unwrapped
        self.names = list(base.obs_names)
        self.model = base.sim.model
        inertia = np.diag(self.model.mass_matrix(np.asarray(base.sim.q_op, dtype=float)))
        self.kp = inertia * omega_n**2  # N m / rad
        self.kd = inertia * 2.0 * omega_n  # N m s / rad
        self.u_max = np.asarray(env.action_space.high, dtype=np.float64)
        self.cols = {
            k: [self.names.index(f"{k}{j}") for j in (1, 2)] for k in ("q", "qd", "rd", "e")
        }

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Torques for one observation (or a batch of them)."""
        obs = np.asarray(observation, dtype=np.float64)
        x = obs.reshape(-1, obs.shape[-1])
        q, qd = x[:, self.cols["q"]], x[:, self.cols["qd"]]
        rd, e = x[:, self.cols["rd"]], x[:, self.cols["e"]]
        u = self.model.gravity(q) + self.kp * e + self.kd * (rd - qd)
        u = np.clip(u, -self.u_max, self.u_max).astype(np.float32)
        return (u[0] if obs.ndim == 1 else u), None


def make(env: Any) -> JointPD:
    """A factory function (the other accepted form): ``pd_controller:make``."""
    return JointPD(env, omega_n=10.0)
