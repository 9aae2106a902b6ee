"""``ArmModel.step_expression`` on casadi symbols is the compiled simulation step (to 1e-10)."""

from __future__ import annotations

import numpy as np
import pytest

from armbench.envs import kernels
from armbench.envs.models import make_model

ca = pytest.importorskip("casadi")


@pytest.mark.parametrize("plant", ["khan", "bhadra", "textbook-rr", "marques", "cs223a-block"])
def test_symbolic_step_equals_the_compiled_kernel(plant: str) -> None:
    model = make_model(plant)
    n = model.n_joints
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
    dt, substeps = 0.01, 3
    q_next, qd_next = model.step_expression(
        [x[j] for j in range(n)], [x[n + j] for j in range(n)], [u[j] for j in range(n)], dt, 3
    )
    step = ca.Function("step", [x, u], [ca.vertcat(*q_next, *qd_next)])
    rng = np.random.default_rng(1)
    states = rng.uniform(-3.0, 3.0, size=(20, 2 * n))
    inputs = rng.uniform(-5.0, 5.0, size=(20, n))
    compiled = states.copy()
    kernels.integrate_batch(
        model.kind, compiled, inputs, np.tile(model.lumped, (20, 1)), dt / substeps, substeps
    )
    symbolic = np.stack(
        [np.asarray(step(s, f)).ravel() for s, f in zip(states, inputs, strict=True)]
    )
    np.testing.assert_allclose(symbolic, compiled, rtol=1e-10, atol=1e-10)
    assert np.abs(compiled - states).max() > 1e-3  # the states moved


def test_step_expression_validates_its_input() -> None:
    model = make_model("khan")
    with pytest.raises(ValueError, match="needs 2 entries"):
        model.step_expression([0.0], [0.0, 0.0], [0.0, 0.0], 0.01, 1)
    with pytest.raises(ValueError, match="integer substeps >= 1"):
        model.step_expression([0.0] * 2, [0.0] * 2, [0.0] * 2, 0.01, 0)
