"""Plant models against the published linearisations and finite differences.

The published numbers come from :mod:`armbench.evaluate.papers.published` (the table ``armbench
reproduce`` reads too)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from armbench.envs import make_model
from armbench.envs.params import MARQUES_POT_GAIN_V_PER_RAD
from armbench.evaluate.papers.published import value

DEG = np.pi / 180.0


def truncate(x: np.ndarray, decimals: int) -> np.ndarray:
    """[Khan] prints its matrices truncated (not rounded) to two decimals."""
    f = 10.0**decimals
    return np.trunc(np.asarray(x) * f) / f


# ------------------------------------------------------------------------- [Bhadra]
BHADRA_A = np.array(
    [
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [value("bhadra/A[2,0]"), value("bhadra/A[2,1]"), 0, 0],
        [value("bhadra/A[3,0]"), value("bhadra/A[3,1]"), 0, 0],
    ]
)  # [Bhadra] about q = (90 deg, 0), rad units
BHADRA_B = np.array(
    [
        [0, 0],
        [0, 0],
        [value("bhadra/B[2,0]"), value("bhadra/B[2,1]")],
        [value("bhadra/B[3,0]"), value("bhadra/B[3,1]")],
    ]
)
BHADRA_B_DEG = np.array(
    [
        [value("bhadra/B_deg[2,0]"), value("bhadra/B_deg[2,1]")],
        [value("bhadra/B_deg[3,0]"), value("bhadra/B_deg[3,1]")],
    ]
)  # deg/s^2 per N m


@pytest.fixture(scope="module")
def bhadra_sys() -> control.StateSpace:
    return make_model("bhadra").linearize([90 * DEG, 0.0])


def test_bhadra_linearisation_rad(bhadra_sys: control.StateSpace) -> None:
    np.testing.assert_allclose(np.round(bhadra_sys.A, 4), BHADRA_A, atol=1e-12)
    np.testing.assert_allclose(np.round(bhadra_sys.B, 4), BHADRA_B, atol=1e-12)
    np.testing.assert_array_equal(bhadra_sys.C, np.hstack([np.eye(2), np.zeros((2, 2))]))
    np.testing.assert_array_equal(bhadra_sys.D, np.zeros((2, 2)))


def test_bhadra_linearisation_degree_scaling(bhadra_sys: control.StateSpace) -> None:
    # [Bhadra] rescales states and outputs by 180/pi: A unchanged, B[2:] in deg/s^2 per N m.
    sx = 180 / np.pi * np.eye(4)
    a_deg = sx @ bhadra_sys.A @ np.linalg.inv(sx)
    b_deg = sx @ bhadra_sys.B
    np.testing.assert_allclose(np.round(a_deg, 4), BHADRA_A, atol=1e-12)
    np.testing.assert_allclose(np.round(b_deg[2:], 4), BHADRA_B_DEG, atol=1e-12)


def test_bhadra_poles_dc_gain_and_structure(bhadra_sys: control.StateSpace) -> None:
    poles = np.sort(np.real(bhadra_sys.poles()))
    fast, slow = value("bhadra/pole_fast"), value("bhadra/pole_slow")
    np.testing.assert_allclose(poles, [-fast, -slow, slow, fast], atol=5e-5)
    sx, sy = 180 / np.pi * np.eye(4), 180 / np.pi * np.eye(2)
    a = bhadra_sys.A
    b_deg = sx @ bhadra_sys.B
    c_deg = sy @ bhadra_sys.C @ np.linalg.inv(sx)
    dc = c_deg @ np.linalg.solve(-a, b_deg)
    dc_pub = [
        [value("bhadra/dc_gain[0,0]"), value("bhadra/dc_gain[0,1]")],
        [value("bhadra/dc_gain[1,0]"), value("bhadra/dc_gain[1,1]")],
    ]
    np.testing.assert_allclose(np.round(dc, 4), dc_pub, atol=1e-12)
    sv = np.linalg.svd(dc, compute_uv=False)
    sv_pub = [value("bhadra/dc_sv_max"), value("bhadra/dc_sv_min")]
    np.testing.assert_allclose(np.round(sv, 4), sv_pub, atol=1e-12)
    assert np.linalg.matrix_rank(control.ctrb(a, bhadra_sys.B)) == 4
    assert np.linalg.matrix_rank(control.obsv(a, bhadra_sys.C)) == 4
    # no finite transmission zeros: the Rosenbrock system matrix has normal rank everywhere
    assert control.zeros(bhadra_sys).size == 0


# ------------------------------------------------------------------------- [Khan]
def test_khan_linearisation() -> None:
    sys = make_model("khan").linearize([0.0, 0.0])
    a_pub = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, 0, value("khan/A[2,2]"), value("khan/A[2,3]")],
            [0, 0, value("khan/A[3,2]"), value("khan/A[3,3]")],
        ]
    )  # [Khan] about q = (0, 0)
    b_pub = np.array(
        [
            [0, 0],
            [0, 0],
            [value("khan/B[2,0]"), value("khan/B[2,1]")],
            [value("khan/B[3,0]"), value("khan/B[3,1]")],
        ]
    )
    np.testing.assert_allclose(truncate(sys.A, 2), a_pub, atol=1e-12)
    np.testing.assert_allclose(truncate(sys.B, 2), b_pub, atol=1e-12)


# ------------------------------------------------------------------------- [Marques]
_M_HANG = complex(value("marques/pole_hanging_re"), value("marques/pole_hanging_im"))


@pytest.mark.parametrize(
    ("theta", "den", "poles"),
    [
        (
            0.0,
            [value("marques/plant_s2"), value("marques/plant_s1"), 1.0],
            [_M_HANG, _M_HANG.conjugate()],
        ),
        (
            np.pi,
            [
                value("marques/plant_s2_inverted"),
                value("marques/plant_s1_inverted"),
                value("marques/plant_s0_inverted"),
            ],
            [value("marques/pole_inverted_unstable"), value("marques/pole_inverted_stable")],
        ),
    ],
)
def test_marques_linear_models(theta: float, den: list[float], poles: list[complex]) -> None:
    # [Marques]: G(s) = 0.4127 / (0.0138 s^2 + 0.0402 s +- 1), V -> V
    tf = control.ss2tf(make_model("marques").linearize([theta]))
    num = np.asarray(tf.num[0][0], dtype=float)
    d = np.asarray(tf.den[0][0], dtype=float)
    scale = den[0] / d[0]
    np.testing.assert_allclose(num[-1] * scale, value("marques/plant_gain"), rtol=1e-12)
    np.testing.assert_allclose(d * scale, den, rtol=1e-12, atol=1e-15)
    got = np.sort_complex(np.roots(d))
    np.testing.assert_allclose(got, np.sort_complex(np.array(poles)), atol=5e-5)


def test_marques_output_is_potentiometer_volts() -> None:
    sys = make_model("marques").linearize([0.0])
    assert sys.C[0, 0] == pytest.approx(6.96 / (2 * np.pi))
    assert pytest.approx(value("marques/pot_gain"), abs=1e-4) == MARQUES_POT_GAIN_V_PER_RAD


# ------------------------------------------------------------------------- [CS223A] RR
def test_textbook_rr_mass_matrix() -> None:
    m = make_model("textbook-rr")
    np.testing.assert_allclose(
        m.mass_matrix([0.3, 0.0]), [[value("cs223a/rr_m11_q2_0"), 2.0], [2.0, 1.0]]
    )
    m180 = [[value("cs223a/rr_m11_q2_180"), 0.0], [0.0, value("cs223a/rr_m22_q2_180")]]
    np.testing.assert_allclose(m.mass_matrix([0.3, np.pi]), m180, atol=1e-15)
    np.testing.assert_allclose(m.gravity([0.2, 1.0]), [0.0, 0.0])


def test_block_models() -> None:
    tf = control.ss2tf(make_model("cs223a-block").linearize([0.0]))
    d = np.asarray(tf.den[0][0], dtype=float)
    np.testing.assert_allclose(d / d[0] * 4.0, [4.0, 20.0, 25.0])  # 4 xdd + 20 xd + 25 x = f
    coul = make_model("cs223a-block-coulomb")
    # Coulomb friction 30 N opposing motion (smoothed over 0.01 m/s)
    acc = coul.forward_dynamics([0.0], [1.0], [0.0])
    np.testing.assert_allclose(acc, [-30.0 / 4.0], rtol=1e-12)


# ------------------------------------------------------------------------- generic
@pytest.mark.parametrize("name", ["bhadra", "khan", "textbook-rr", "marques", "cs223a-block"])
def test_linearize_matches_central_differences(name: str) -> None:
    m = make_model(name, **({"fc1": 0.0} if name == "khan" else {}))
    rng = np.random.default_rng(1)
    n = m.n_joints
    q, qd, u = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    sys = m.linearize(q, qd, u)
    z0 = np.concatenate([q, qd, u])
    h = 1e-6
    jac = np.empty((n, 3 * n))
    for k in range(3 * n):
        dz = np.zeros(3 * n)
        dz[k] = h
        fp = m.forward_dynamics((z0 + dz)[:n], (z0 + dz)[n : 2 * n], (z0 + dz)[2 * n :])
        fm = m.forward_dynamics((z0 - dz)[:n], (z0 - dz)[n : 2 * n], (z0 - dz)[2 * n :])
        jac[:, k] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(sys.A[n:, :], jac[:, : 2 * n], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(sys.B[n:, :], jac[:, 2 * n :], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["bhadra", "khan", "marques", "cs223a-block"])
def test_equilibrium_input_holds_the_plant(name: str) -> None:
    m = make_model(name)
    q = np.linspace(-1.0, 1.0, m.n_joints) + 0.3
    u = m.equilibrium_input(q)
    np.testing.assert_allclose(m.forward_dynamics(q, np.zeros_like(q), u), 0.0, atol=1e-10)


def test_static_gravity_torques_and_default_limits() -> None:
    # Joint 2 of [Bhadra]: m2 lc2 g = 245.25 N m, as plants.md states. Joint 1: the equations that
    # reproduce [Bhadra]'s published A (A[2, 0] = 4.0421) give (m1 lc1 + (mm2 + m2) a1 + m2 lc2) g
    # = 105 kg m * g = 1030 N m; the sometimes quoted "about 1275 N m" (= 130 kg m * g) is not
    # consistent with that linearisation, so the default limits are checked against the larger
    # figure.
    from armbench.envs.tasks import TASKS

    g = make_model("bhadra").equilibrium_input([0.0, 0.0])
    np.testing.assert_allclose(g, [105 * 9.81, 245.25], rtol=1e-12)
    assert g[1] == pytest.approx(value("bhadra/gravity_q2"), abs=0.5)
    limits = np.asarray(TASKS["bhadra-upright"].action_limit)
    assert np.all(limits > [value("bhadra/gravity_q1"), value("bhadra/gravity_q2")])
    # [Khan]: about 13.7 and 2.0 N m
    gk = make_model("khan").equilibrium_input([0.0, 0.0])
    np.testing.assert_allclose(gk, [13.73, 1.96], atol=5e-3)
    np.testing.assert_allclose(gk, [value("khan/gravity_q1"), value("khan/gravity_q2")], atol=0.05)
    assert np.all(np.asarray(TASKS["khan-tracking"].action_limit) > 100.0 + gk)


def test_forward_dynamics_is_batched_and_disturbance_adds_to_input() -> None:
    m = make_model("khan")
    rng = np.random.default_rng(0)
    q, qd, u, d = (rng.normal(size=(3, 5, 2)) for _ in range(4))
    out = m.forward_dynamics(q, qd, u, disturbance=d)
    assert out.shape == (3, 5, 2)
    np.testing.assert_allclose(out, m.forward_dynamics(q, qd, u + d), rtol=0, atol=0)
    single = m.forward_dynamics(q[1, 2], qd[1, 2], u[1, 2], disturbance=d[1, 2])
    np.testing.assert_array_equal(single, out[1, 2])


def test_forward_dynamics_matches_lagrange_equation() -> None:
    """Independent oracle: M qdd + C qd + Fv qd + G = tau with the textbook matrices."""
    m = make_model("khan", m3=0.3)
    rng = np.random.default_rng(2)
    q, qd, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    p = m.params
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    mm = m.mass_matrix(q)
    h = -(p.m2 * p.lc2 + p.m3 * p.a2) * p.a1 * s2  # plants.md
    c = np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])
    g1 = (p.m1 * p.lc1 + p.mm2 * p.a1 + p.m2 * p.a1 + p.m3 * p.a1) * p.g * np.cos(q[0]) + (
        p.m2 * p.lc2 + p.m3 * p.a2
    ) * p.g * np.cos(q[0] + q[1])
    g2 = (p.m2 * p.lc2 + p.m3 * p.a2) * p.g * np.cos(q[0] + q[1])
    fv = np.diag([p.fv1, p.fv2])
    qdd = np.linalg.solve(mm, tau - c @ qd - fv @ qd - np.array([g1, g2]))
    np.testing.assert_allclose(m.forward_dynamics(q, qd, tau), qdd, rtol=1e-12)
    assert c2 == np.cos(q[1])


def test_linearize_validation() -> None:
    m = make_model("bhadra")
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        m.linearize([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        m.linearize([np.nan, 0.0])
