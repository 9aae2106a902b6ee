"""Independent numpy oracles of the plant physics for the tests (not the simulation's code).

The simulation writes the physics once, in :mod:`armbench.envs.kernels`; these are the
textbook expressions written again, from the lumped parameters, so that the tests can check
the kernels against them: the Coriolis matrix from the Christoffel symbols of ``M(q)`` and the
total energy (models of [Bhadra], [Khan], [CS223A] and [Marques]; the equations are on the
documentation's plant pages).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from armbench.envs.models import ArmModel
from armbench.envs.params import (
    KIND_SINGLE_AXIS,
    P_BETA11,
    P_BETA12,
    P_GAMMA1,
    P_GAMMA12,
    S_K,
    S_MGL,
)


def coriolis_matrix(model: ArmModel, q: npt.ArrayLike, qd: npt.ArrayLike) -> np.ndarray:
    """``C(q, qd)`` from the Christoffel symbols of ``M(q) = [[a11 + b11 c2, a12 + b12 c2],
    [a12 + b12 c2, a22]]``, shape ``(..., n, n)``."""
    qa, qda = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
    shape = np.broadcast_shapes(qa.shape, qda.shape)
    if model.kind == KIND_SINGLE_AXIS:
        return np.zeros((*shape[:-1], 1, 1))
    p = model.lumped
    qa, qda = np.broadcast_to(qa, shape), np.broadcast_to(qda, shape)
    s2 = np.sin(qa[..., 1])
    c = np.zeros((*shape[:-1], 2, 2))
    c[..., 0, 0] = -0.5 * p[P_BETA11] * s2 * qda[..., 1]
    c[..., 0, 1] = -0.5 * p[P_BETA11] * s2 * qda[..., 0] - p[P_BETA12] * s2 * qda[..., 1]
    c[..., 1, 0] = 0.5 * p[P_BETA11] * s2 * qda[..., 0]
    return c


def energy(model: ArmModel, q: npt.ArrayLike, qd: npt.ArrayLike) -> np.ndarray:
    """Kinetic plus potential energy [J] (potential zero at ``q = 0``), shape ``(...,)``."""
    qa, qda = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qda, model.mass_matrix(qa), qda)
    p = model.lumped
    if model.kind == KIND_SINGLE_AXIS:
        potential = 0.5 * p[S_K] * qa[..., 0] ** 2 + p[S_MGL] * (1.0 - np.cos(qa[..., 0]))
    else:
        potential = p[P_GAMMA1] * np.sin(qa[..., 0]) + p[P_GAMMA12] * np.sin(
            qa[..., 0] + qa[..., 1]
        )
    return np.asarray(kinetic + potential, dtype=np.float64)
