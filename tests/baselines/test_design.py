"""Pure design functions against python-control and closed-form answers, and their validation."""

from __future__ import annotations

import control
import numpy as np
import pytest

from armbench.baselines import DesignError
from armbench.baselines.design import (
    critically_damped_gains,
    design_lqr,
    design_pd,
    design_servo_lqr,
)
from armbench.baselines.lqg import observer_antiwindup_gain
from armbench.envs import make_model


def test_design_lqr_matches_python_control() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4))
    b = rng.normal(size=(4, 2))
    q = np.diag([1.0, 2.0, 0.0, 3.0])
    r = np.diag([0.5, 2.0])
    k_ref, _, _ = control.lqr(a, b, q, r)
    np.testing.assert_allclose(design_lqr(a, b, q, r), k_ref, rtol=1e-8)


def test_servo_lqr_is_the_augmented_lqr_of_bhadra() -> None:
    lin = make_model("bhadra").linearize([np.pi / 2, 0.0])
    q, r = np.diag([1.0, 1, 1, 1, 0, 0]), 1e-4 * np.eye(2)
    d = design_servo_lqr(lin.A[2:, :2], lin.B[2:], q, r, state_scale=180 / np.pi)
    z, i = np.zeros((2, 2)), np.eye(2)
    a = np.block([[z, i, z], [z, z, i], [z, lin.A[2:, :2], z]])  # designs.md A_LQ
    b = np.vstack([z, z, lin.B[2:] * 180 / np.pi])
    k_ref, _, poles = control.lqr(a, b, q, r)
    np.testing.assert_allclose(d.gain, k_ref, rtol=1e-8)
    # (python-control returns the poles in single precision)
    np.testing.assert_allclose(
        np.sort_complex(d.closed_loop_poles), np.sort_complex(poles), rtol=1e-6
    )
    np.testing.assert_allclose(np.diag(d.gain[:, :2]), 100.0, rtol=1e-5)  # sqrt(q_z / r)


@pytest.mark.parametrize(
    ("a", "b", "q", "r", "match"),
    [
        (np.ones((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1), "A must be square"),
        (np.eye(2), np.ones((3, 1)), np.eye(2), np.eye(1), "B must have 2 rows"),
        (np.eye(2), np.ones((2, 1)), np.eye(3), np.eye(1), "Q must be 2x2"),
        (np.eye(2), np.ones((2, 1)), [[1, 1], [0, 1]], np.eye(1), "Q must be symmetric"),
        (np.eye(2), np.ones((2, 1)), -np.eye(2), np.eye(1), "Q must be positive semidefinite"),
        (np.eye(2), np.ones((2, 1)), np.eye(2), [[0.0]], "R must be positive definite"),
        (np.eye(2), [[1.0], [0.0]], np.eye(2), np.eye(1), "not stabilisable"),
        ([[np.nan, 0], [0, 1]], np.ones((2, 1)), np.eye(2), np.eye(1), "A must be finite"),
    ],
)
def test_design_lqr_validation(a, b, q, r, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DesignError, match=match):
        design_lqr(a, b, q, r)


def test_design_pd_cs223a_known_answer_and_validation() -> None:
    g = design_pd(4.0, 20.0, 25.0, 36.0)  # designs.md: kp = 11, kv = 4
    np.testing.assert_allclose([g.kp[0], g.kd[0]], [11.0, 4.0])
    with pytest.raises(DesignError, match="own damping"):
        design_pd(4.0, 40.0, 25.0, 36.0)
    np.testing.assert_allclose(design_pd(4.0, 40.0, 25.0, 36.0, allow_overdamped=True).kd, 0.0)
    with pytest.raises(DesignError, match="inertia > 0"):
        design_pd(0.0, 1.0, 1.0, 1.0)


def test_critically_damped_gains() -> None:
    kp, kv = critically_damped_gains([10.0, 20.0])  # designs.md: RR computed torque
    np.testing.assert_allclose(kp, [100.0, 400.0])
    np.testing.assert_allclose(kv, [20.0, 40.0])
    with pytest.raises(DesignError):
        critically_damped_gains([0.0])


def test_observer_antiwindup_gain_stabilises_the_controller_observer() -> None:
    a = np.array([[1.0, 0.01], [0.0, 1.0]])  # a discrete double integrator (controller state)
    c = np.array([[1.0, 0.0]])
    ell = observer_antiwindup_gain(a, c)
    assert np.max(np.abs(np.linalg.eigvals(a - ell @ c))) < 1.0


def test_stabilisability_depends_on_the_time_base() -> None:
    from armbench.baselines.design import check_lqr_problem

    # the uncontrollable mode at -2: stable in continuous time, |z| = 2 > 1 in discrete time
    a, b = np.diag([-2.0, 0.5]), np.array([[0.0], [1.0]])
    q, r = np.eye(2), np.eye(1)
    check_lqr_problem(a, b, q, r, time="continuous")
    with pytest.raises(DesignError, match=r"mode at -2 \(\|lambda\| >= 1\) is uncontrollable"):
        check_lqr_problem(a, b, q, r, time="discrete")
    with pytest.raises(DesignError, match="A must be finite"):
        check_lqr_problem(np.array([[np.nan]]), np.ones((1, 1)), np.eye(1), np.eye(1))
