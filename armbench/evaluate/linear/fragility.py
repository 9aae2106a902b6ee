"""Fragility of any policy's linearised closed loop on an armbench env.

Each coefficient of the controller is multiplied by ``1 + delta * xi``, ``xi ~
U[-1, 1]`` (seeded generator), on a copy of the policy; the copy's equilibrium is found again
(from the nominal one) and its loop linearised. The coefficients are what the policy computes
with: every weight and bias of a learned agent's network; the realisation entries ``A, B, C, D``
of the LTI baselines (lqg-ltr, H-infinity, [Marques]); the gains of PD/PID (``kp, kd, ki``),
LQR (its gain matrix) and computed torque (``kp, kv``) — not the structural ``1`` and ``dt`` of
their discrete integrators, whose perturbation would only make the integrator leak or grow. For
any other policy the non-zero entries of its linearised controller matrices are perturbed. The
result is the fraction of ``n_samples`` perturbed loops that stay stable and the worst spectral
radius; a perturbed agent without an equilibrium near the nominal one counts as unstable.

The loop and its equilibrium are those of :mod:`armbench.evaluate.linear.closedloop`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.agents.artifact import Layer
from armbench.agents.policy import LearnedPolicy, RatePolicy
from armbench.baselines.design import PDGains
from armbench.baselines.policies import (
    ComputedTorquePolicy,
    DiscreteLTIPolicy,
    PIDPolicy,
    ServoLQRPolicy,
)
from armbench.evaluate.linear.closedloop import (
    LiftedPlants,
    closed_loop_matrix,
    linearize_loop,
    linearized_state_matrix,
)
from armbench.evaluate.linear.equilibrium import EquilibriumError
from armbench.evaluate.linear.jacobian import JacobianMethod

FloatArray = npt.NDArray[np.float64]
_NAN = math.nan


@dataclass(frozen=True)
class SampledFragility:
    """Stability of the linearised loop under random relative coefficient perturbations.

    Attributes
    ----------
    controller : str
    delta : float
        Relative perturbation size (each coefficient times ``1 + delta * U[-1, 1]``).
    n_samples : int
    seed : int or None
        The seed (None if a Generator was passed).
    perturbed : str
        What was perturbed.
    n_coefficients : int
        Number of perturbed coefficients.
    stable_fraction : float
        Fraction of samples whose linearised loop is stable (a sample without an equilibrium
        counts as unstable).
    worst_spectral_radius : float
        Largest spectral radius over the samples that have an equilibrium.
    nominal_spectral_radius : float
    n_without_equilibrium : int
        Samples (learned agents) whose perturbed loop has no equilibrium near the nominal one.
    """

    controller: str
    delta: float
    n_samples: int
    seed: int | None
    perturbed: str
    n_coefficients: int
    stable_fraction: float
    worst_spectral_radius: float
    nominal_spectral_radius: float
    n_without_equilibrium: int

    def metrics(self) -> dict[str, float]:
        """Flat ``{name: value}`` for a results table."""
        return {
            "fragility_delta": self.delta,
            "fragility_stable_fraction": self.stable_fraction,
            "fragility_worst_spectral_radius": self.worst_spectral_radius,
            "fragility_nominal_spectral_radius": self.nominal_spectral_radius,
        }


def _radius(a: FloatArray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(a)), initial=0.0)) if a.size else 0.0


def _check_fragility_args(delta: float, n_samples: int) -> None:
    if isinstance(delta, bool) or not isinstance(delta, int | float) or not math.isfinite(delta):
        raise TypeError(f"delta must be a finite real number (e.g. 0.01 for 1 %), got {delta!r}")
    if delta < 0:
        raise ValueError(f"delta must be >= 0 (a relative size, e.g. 0.01 for 1 %), got {delta}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer):
        raise TypeError(f"n_samples must be an integer >= 1, got {n_samples!r}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1 (e.g. 100), got {n_samples}")


Rebuild = Callable[[list[FloatArray]], Any]


def _coefficients(policy: Any) -> tuple[str, list[FloatArray], Rebuild] | None:
    """``(description, arrays, rebuild)`` of a policy's own feedback coefficients, if known."""
    if isinstance(policy, LearnedPolicy):
        lin = [la for la in policy.layers if la.kind == "linear"]

        def agent(arrays: list[FloatArray]) -> Any:
            it = iter(arrays)
            layers = [
                Layer("linear", next(it), next(it)) if la.kind == "linear" else la
                for la in policy.layers
            ]
            if isinstance(policy, RatePolicy):  # analysed through predict: repack the network
                repacked = RatePolicy(policy.meta, layers)
                repacked.normalized_actions = policy.normalized_actions
                return repacked
            other = copy.copy(policy)  # analysed through its layers (the learned map)
            other.layers = layers
            return other

        return "network weights and biases", [m for la in lin for m in (la.w, la.b)], agent
    if isinstance(policy, DiscreteLTIPolicy):
        return (
            "realisation entries (A, B, C, D)",
            [policy.a, policy.b, policy.c, policy.d],
            (lambda arrays: _copy_with(policy, dict(zip("abcd", arrays, strict=True)))),
        )
    if isinstance(policy, PIDPolicy):
        g = policy.gains
        return (
            "gains kp, kd, ki",
            [g.kp, g.kd, g.ki],
            (lambda arrays: _copy_with(policy, {"gains": PDGains(*arrays)})),
        )
    if isinstance(policy, ServoLQRPolicy):
        return (
            "state-feedback gain matrix",
            [policy.design.gain],
            (
                lambda arrays: _copy_with(
                    policy, {"design": dataclasses.replace(policy.design, gain=arrays[0])}
                )
            ),
        )
    if isinstance(policy, ComputedTorquePolicy):
        return (
            "gains kp, kv",
            [policy.kp, policy.kv],
            (lambda arrays: _copy_with(policy, {"kp": arrays[0], "kv": arrays[1]})),
        )
    return None


def _copy_with(policy: Any, attributes: dict[str, Any]) -> Any:
    other = copy.copy(policy)
    for key, value in attributes.items():
        setattr(other, key, value)
    return other


def fragility(
    policy: Any,
    env: Any,
    delta: float,
    n_samples: int = 100,
    seed: int | np.random.Generator | None = 0,
    *,
    jacobian: JacobianMethod = "auto",
) -> SampledFragility:
    """Fraction of random relative coefficient perturbations that keep the linear loop stable.

    Parameters
    ----------
    policy : object
        A learned agent (its weights and biases are perturbed), a classical controller (its
        realisation ``A, B, C, D`` or its gains) or any other policy (the non-zero entries of
        its linearised controller matrices).
    env : gymnasium.Env
        An armbench env.
    delta : float
        Relative size: each coefficient is multiplied by ``1 + delta * xi``, ``xi ~ U[-1, 1]``.
    n_samples : int
        Number of perturbed copies (>= 1).
    seed : int, numpy.random.Generator or None
        Seeds the perturbations (same seed, same result).
    jacobian : {"auto", "analytic", "autograd", "finite-difference"}
        How a learned agent is differentiated.

    Raises
    ------
    TypeError, ValueError
        Bad ``delta`` (negative or not finite) or ``n_samples`` (< 1), or the errors of
        :func:`linearize_loop`.
    """
    _check_fragility_args(delta, n_samples)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    plants = LiftedPlants(env)
    nominal = linearize_loop(policy, env, jacobian=jacobian, plants=plants)
    radii: list[float] = []
    failed = 0
    own = _coefficients(policy)
    if own is not None:  # perturb a copy of the policy, find its equilibrium, re-linearise
        perturbed, arrays, rebuild = own
        n_coef = int(sum(np.count_nonzero(m) for m in arrays))
        for _ in range(n_samples):
            other = rebuild([m * (1.0 + delta * rng.uniform(-1.0, 1.0, m.shape)) for m in arrays])
            try:
                a_cl = linearized_state_matrix(
                    other, env, jacobian=jacobian, guess=nominal.equilibrium, plants=plants
                )
            except EquilibriumError:
                failed += 1
                continue
            radii.append(_radius(a_cl))
    else:  # an unknown policy: perturb its linearised realisation
        perturbed = "non-zero entries of the linearised controller matrices (A, B, C, D)"
        mats = nominal.controller_matrices
        n_coef = int(sum(np.count_nonzero(m) for m in mats))
        p = nominal.loop.plant
        c = np.asarray(p.C, dtype=np.float64)
        c_fb = c[np.any(c != 0.0, axis=1)]
        for _ in range(n_samples):
            k = tuple(m * (1.0 + delta * rng.uniform(-1.0, 1.0, m.shape)) for m in mats)
            radii.append(_radius(closed_loop_matrix(np.asarray(p.A), np.asarray(p.B), c_fb, k)))
    stable = sum(r < 1.0 for r in radii)
    return SampledFragility(
        controller=str(getattr(policy, "name", type(policy).__name__)),
        delta=float(delta),
        n_samples=int(n_samples),
        seed=None if isinstance(seed, np.random.Generator) else seed,
        perturbed=perturbed,
        n_coefficients=n_coef,
        stable_fraction=stable / n_samples,
        worst_spectral_radius=max(radii, default=_NAN),
        nominal_spectral_radius=_radius(nominal.closed_loop_matrix),
        n_without_equilibrium=failed,
    )


__all__ = ["SampledFragility", "fragility"]
