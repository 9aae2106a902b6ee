"""Property-based tests of the plant physics and the environments (hypothesis).

Every property is checked against an oracle that does not come from the code under test:

* ``M(q)`` against the closed-form matrix of plants.md built from the physical parameters;
* ``Mdot`` by central finite differences of :meth:`ArmModel.mass_matrix`;
* energy conservation of the RK4 kernel, and its ~h^4 convergence when the step is halved;
* the static input against the gradient of the potential in the energy oracle
  (``physics_oracles.energy``, written apart from the kernels).

The hypothesis example database is off (``database=None``), so failing examples are not stored;
a failure prints the falsifying example and the seed to reproduce it.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import physics_oracles as oracles
import pytest
from hypothesis import HealthCheck, given, settings, target
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import armbench  # noqa: F401  (registers the armbench/ ids)
from armbench.envs import kernels as K
from armbench.envs import make_model
from armbench.envs.models import ArmModel
from armbench.envs.params import PARAMETER_SETS, SingleAxisParams, TwoLinkParams
from armbench.envs.tasks import TASKS

EPS = float(np.finfo(np.float64).eps)


def fast(max_examples: int) -> settings:
    """Hypothesis settings of this file: few examples, no deadline, no example database."""
    return settings(
        max_examples=max_examples,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )


# ----------------------------------------------------------------------------- strategies
def finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


#: Any joint configuration (the models are periodic in the angles, so a wide range suffices).
angles = st.lists(finite(-100.0, 100.0), min_size=2, max_size=2).map(np.array)
speeds = st.lists(finite(-50.0, 50.0), min_size=2, max_size=2).map(np.array)
payload = finite(0.0, 2.0)
mass_scale = finite(0.5, 2.0)

TWO_LINK_PHYSICAL = ("bhadra", "khan")


@st.composite
def two_link_models(draw: st.DrawFn, friction_free: bool = False) -> ArmModel:
    """A two-link plant: a nominal set, or a physical set with random payload and scaled masses.

    ``friction_free`` zeroes the viscous friction of ``khan`` (the only two-link set with any).
    """
    name = draw(st.sampled_from([*TWO_LINK_PHYSICAL, "textbook-rr"]))
    overrides: dict[str, float] = (
        {"fv1": 0.0, "fv2": 0.0} if name == "khan" and friction_free else {}
    )
    if name in TWO_LINK_PHYSICAL and draw(st.booleans()):
        base = PARAMETER_SETS[name]
        assert isinstance(base, TwoLinkParams)
        overrides["m3"] = draw(payload)
        for field in ("m1", "m2", "I1", "I2", "mm2"):
            overrides[field] = getattr(base, field) * draw(mass_scale)
    return make_model(name, **overrides)


def lagrange_mass_matrix(p: TwoLinkParams, q2: float) -> np.ndarray:
    """``M(q)`` of plants.md written from the physical parameters (independent of lumped())."""
    c2 = math.cos(q2)
    m11 = (
        p.I1
        + p.m1 * p.lc1**2
        + p.kr1**2 * p.Im1
        + p.I2
        + p.m2 * (p.a1**2 + p.lc2**2 + 2 * p.a1 * p.lc2 * c2)
        + p.Im2
        + p.mm2 * p.a1**2
        + p.m3 * (p.a1**2 + p.a2**2 + 2 * p.a1 * p.a2 * c2)
    )
    m12 = (
        p.I2
        + p.m2 * (p.lc2**2 + p.a1 * p.lc2 * c2)
        + p.kr2 * p.Im2
        + p.m3 * (p.a2**2 + p.a1 * p.a2 * c2)
    )
    m22 = p.I2 + p.m2 * p.lc2**2 + p.kr2**2 * p.Im2 + p.m3 * p.a2**2
    return np.array([[m11, m12], [m12, m22]])


def lagrange_gravity(p: TwoLinkParams, q: np.ndarray) -> np.ndarray:
    """``G(q)`` of plants.md from the physical parameters."""
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    g12 = (p.m2 * p.lc2 + p.m3 * p.a2) * p.g
    g1 = (p.m1 * p.lc1 + p.mm2 * p.a1 + p.m2 * p.a1 + p.m3 * p.a1) * p.g * c1 + g12 * c12
    return np.array([g1, g12 * c12])


# ----------------------------------------------------------------------------- 1. M(q) SPD
@fast(150)
@given(model=two_link_models(), q=angles)
def test_mass_matrix_symmetric_positive_definite(model: ArmModel, q: np.ndarray) -> None:
    m = model.mass_matrix(q)
    assert m.shape == (2, 2)
    assert m[0, 1] == m[1, 0]  # exactly symmetric
    eig = np.linalg.eigvalsh(m)
    assert np.all(eig > 0.0), (model.params, q, eig)
    # Sylvester's criterion as a second, eigensolver-free check
    assert m[0, 0] > 0.0
    assert m[0, 0] * m[1, 1] - m[0, 1] ** 2 > 0.0
    if isinstance(model.params, TwoLinkParams):
        oracle = lagrange_mass_matrix(model.params, q[1])
        np.testing.assert_allclose(m, oracle, rtol=0, atol=1e-12 * np.abs(oracle).max())


@fast(30)
@given(
    name=st.sampled_from(["marques", "cs223a-block", "cs223a-block-coulomb"]),
    q=finite(-100.0, 100.0),
    scale=mass_scale,
)
def test_single_axis_inertia_positive(name: str, q: float, scale: float) -> None:
    nominal = make_model(name).params
    assert isinstance(nominal, SingleAxisParams)
    model = make_model(name, J=nominal.J * scale)
    m = model.mass_matrix([q])
    assert m.shape == (1, 1)
    assert m[0, 0] > 0.0
    assert m[0, 0] == nominal.J * scale
    np.testing.assert_array_equal(oracles.coriolis_matrix(model, [q], [1.0]), [[0.0]])


@fast(20)
@given(model=two_link_models(), q=arrays(np.float64, (3, 4, 2), elements=finite(-10.0, 10.0)))
def test_mass_matrix_batched_positive_definite(model: ArmModel, q: np.ndarray) -> None:
    m = model.mass_matrix(q)
    assert m.shape == (3, 4, 2, 2)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.all(np.linalg.eigvalsh(m) > 0.0)


# ----------------------------------------------------------------------------- 2. Mdot - 2C
FD_STEP = 1e-5


def mdot_central_differences(model: ArmModel, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """``Mdot = sum_k dM/dq_k qd_k`` by central differences of ``mass_matrix``."""
    mdot = np.zeros((2, 2))
    for k in range(2):
        dq = np.zeros(2)
        dq[k] = FD_STEP
        mdot += (model.mass_matrix(q + dq) - model.mass_matrix(q - dq)) / (2 * FD_STEP) * qd[k]
    return mdot


def fd_tolerance(model: ArmModel, q: np.ndarray, qd: np.ndarray) -> float:
    """Ten times the error bound of the central difference with step ``FD_STEP``.

    Truncation ``h^2/6 |M'''| <= h^2/6 max(|beta11|, |beta12|)`` plus rounding
    ``~4 eps max|M| / h``, both per unit of ``|qd|_1``.
    """
    p = model.lumped
    beta = max(abs(p[1]), abs(p[3]))
    m_max = abs(p[0]) + abs(p[1]) + abs(p[2]) + abs(p[3]) + abs(p[4])
    per_speed = FD_STEP**2 / 6.0 * beta + 4.0 * EPS * m_max / FD_STEP
    return 10.0 * per_speed * float(np.abs(qd).sum()) + 1e-300


@fast(150)
@given(model=two_link_models(), q=angles, qd=speeds)
def test_mdot_minus_2c_is_skew_symmetric(model: ArmModel, q: np.ndarray, qd: np.ndarray) -> None:
    mdot = mdot_central_differences(model, q, qd)
    c = oracles.coriolis_matrix(model, q, qd)
    n = mdot - 2.0 * c
    tol = fd_tolerance(model, q, qd)
    np.testing.assert_allclose(n + n.T, 0.0, rtol=0, atol=tol)
    # equivalently C + C^T = Mdot, and the power of the velocity terms vanishes
    np.testing.assert_allclose(c + c.T, mdot, rtol=0, atol=tol)
    assert abs(qd @ n @ qd) <= 0.5 * tol * float(np.abs(qd).sum()) ** 2


@fast(150)
@given(model=two_link_models(friction_free=True), q=angles, qd=speeds)
def test_kernel_velocity_terms_equal_coriolis_matrix(
    model: ArmModel, q: np.ndarray, qd: np.ndarray
) -> None:
    """The simulated plant uses the same ``C(q, qd) qd`` as :meth:`coriolis_matrix`.

    Without friction ``M (qdd(q, qd, 0) - qdd(q, 0, 0)) = -C(q, qd) qd``.
    """
    zero = np.zeros(2)
    m = model.mass_matrix(q)
    qdd_v = model.forward_dynamics(q, qd, zero)
    qdd_0 = model.forward_dynamics(q, zero, zero)
    cqd = oracles.coriolis_matrix(model, q, qd) @ qd
    scale = np.abs(m).max() * (np.abs(qdd_v).max() + np.abs(qdd_0).max()) + np.abs(cqd).max()
    np.testing.assert_allclose(m @ (qdd_v - qdd_0), -cqd, rtol=0, atol=1e-11 * scale + 1e-300)


# ----------------------------------------------------------------------------- 3. energy
#: Friction-free plants at the default physics step of their task (dt / substeps), with the
#: relative drift bound asserted after ENERGY_HORIZON seconds (derivation of the bounds in
#: ``test_energy_is_conserved_without_friction_and_input``).
ENERGY_CASES: dict[str, tuple[dict[str, float], str, float]] = {
    "bhadra": ({}, "bhadra-upright", 5e-7),
    "textbook-rr": ({}, "textbook-rr", 5e-7),
    "khan": ({"fv1": 0.0, "fv2": 0.0}, "khan-tracking", 5e-7),
    "marques": ({"B": 0.0}, "marques-stable", 1e-9),
}
#: The default control period and substeps the bounds were derived for.
DEFAULT_STEPS = {
    "bhadra-upright": (0.010, 1),
    "textbook-rr": (0.005, 1),
    "khan-tracking": (0.010, 2),
    "marques-stable": (0.001, 1),
}
ENERGY_HORIZON = 10.0  # s
STATE_Q_MAX = math.pi  # rad
STATE_QD_MAX = 2.0  # rad/s


def potential_amplitude(model: ArmModel) -> float:
    """Range of the potential over the configurations: |gamma1| + |gamma12| or 2 MgL."""
    p = model.lumped
    return abs(p[5]) + abs(p[6]) if model.n_joints == 2 else 2.0 * abs(p[4])


def energy_scale(model: ArmModel, x0: np.ndarray) -> np.ndarray:
    """``max(|E(0)|, kinetic energy at 0, potential amplitude)`` of each row of ``x0``."""
    n = model.n_joints
    q, qd = x0[:, :n], x0[:, n:]
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qd, model.mass_matrix(q), qd)
    e0 = np.abs(oracles.energy(model, q, qd))
    return np.maximum(np.maximum(e0, kinetic), potential_amplitude(model))


def energy_drift(
    model: ArmModel, x0: np.ndarray, dt: float, substeps: int, horizon: float = ENERGY_HORIZON
) -> np.ndarray:
    """Relative energy drift ``|E(T) - E(0)| / energy_scale`` of each row after ``horizon`` s.

    Integrated with :func:`kernels.integrate_batch`, one call per control period ``dt`` of
    ``substeps`` RK4 steps, with zero input held, as the environments do.
    """
    n = model.n_joints
    x = np.ascontiguousarray(x0, dtype=np.float64).copy()
    f = np.zeros((x.shape[0], n))
    params = np.tile(model.lumped, (x.shape[0], 1))
    for _ in range(round(horizon / dt)):
        K.integrate_batch(model.kind, x, f, params, dt / substeps, substeps)
    assert np.all(np.isfinite(x))
    e0 = oracles.energy(model, x0[:, :n], x0[:, n:])
    e1 = oracles.energy(model, x[:, :n], x[:, n:])
    scale = energy_scale(model, x0)
    out = np.zeros(x.shape[0])
    moving = scale > 0.0  # textbook-rr at rest has E = 0 and does not move
    out[moving] = np.abs(e1 - e0)[moving] / scale[moving]
    return out


def energy_model(plant: str) -> ArmModel:
    return make_model(plant, **ENERGY_CASES[plant][0])


def test_energy_cases_use_the_task_default_steps() -> None:
    """The drift bounds below are for these default steps: re-derive them if a default changes."""
    for plant, (_, task, _) in ENERGY_CASES.items():
        cfg = TASKS[task]
        assert cfg.plant == plant
        assert (cfg.dt, cfg.substeps) == DEFAULT_STEPS[task]
        model = energy_model(plant)
        p = model.lumped
        friction = p[7:11] if model.n_joints == 2 else p[1:3]
        assert np.all(friction == 0.0), f"{plant}: the energy case must be friction-free"


def state_strategy(n: int) -> st.SearchStrategy[np.ndarray]:
    q = st.lists(finite(-STATE_Q_MAX, STATE_Q_MAX), min_size=n, max_size=n)
    qd = st.lists(finite(-STATE_QD_MAX, STATE_QD_MAX), min_size=n, max_size=n)
    return st.tuples(q, qd).map(lambda t: np.array([t[0] + t[1]]))


@pytest.mark.parametrize("plant", list(ENERGY_CASES))
@fast(12)
@given(data=st.data())
def test_energy_is_conserved_without_friction_and_input(plant: str, data: st.DataObject) -> None:
    """Relative energy drift after 10 s at the task's default step, from |q| <= pi, |qd| <= 2.

    Drift = |E(10 s) - E(0)| / max(|E(0)|, kinetic energy at 0, potential amplitude); potential
    amplitude |gamma1| + |gamma12| (two-link; 0 for textbook-rr) or 2 MgL (marques). Asserted
    bounds, for the default step only (bhadra 10 ms x 1, textbook-rr 5 ms x 1, friction-free khan
    10 ms x 2 substeps, friction-free marques 1 ms x 1): 5e-7 for the two-link plants and 1e-9
    for marques. Worst cases measured over 100 000 random states per plant, the corners of the
    box, a local search around the worst and a targeted hypothesis search: bhadra 2.3e-8,
    textbook-rr 1.8e-8, khan 1.5e-8, marques 5.0e-11, i.e. a safety factor >= 20. A wrong sign
    or factor in the Coriolis, gravity or potential terms, or a broken RK4 stage, drifts by
    orders of magnitude more.
    """
    model = energy_model(plant)
    task = ENERGY_CASES[plant][1]
    bound = ENERGY_CASES[plant][2]
    x0 = data.draw(state_strategy(model.n_joints), label="x0")
    cfg = TASKS[task]
    drift = energy_drift(model, x0, cfg.dt, cfg.substeps)
    target(math.log10(drift[0] + 1e-300), label="log10 relative drift")
    assert drift[0] <= bound, (plant, x0, drift)


@pytest.mark.parametrize("plant", list(ENERGY_CASES))
@fast(4)
@given(seed=st.integers(0, 2**32 - 1))
def test_energy_drift_converges_like_h4(plant: str, seed: int) -> None:
    """Halving the step divides the drift by ~2^4 (RK4 is fourth order); checked on a batch.

    For 64 random states (|q| <= pi, |qd| <= 2 rad/s) the drift after 10 s is computed at the
    default step and at half of it (twice the substeps). The observed order of each state is
    ``log2(drift(h) / drift(h / 2))``; the median over the batch (robust to the states whose
    drift happens to cross zero) is asserted in [3.3, 6]. Measured medians over 300+ batches per
    plant: bhadra 3.9-4.3, khan 4.4-4.9, textbook-rr 4.3-5.0, marques 4.8-5.0 (RK4's energy error
    on near-linear oscillations is O(h^5)). A third-order scheme gives ~3, a drift at rounding
    level ~0.
    """
    model = energy_model(plant)
    cfg = TASKS[ENERGY_CASES[plant][1]]
    n = model.n_joints
    rng = np.random.default_rng(seed)
    x0 = np.hstack(
        [
            rng.uniform(-STATE_Q_MAX, STATE_Q_MAX, (64, n)),
            rng.uniform(-STATE_QD_MAX, STATE_QD_MAX, (64, n)),
        ]
    )
    coarse = energy_drift(model, x0, cfg.dt, cfg.substeps)
    fine = energy_drift(model, x0, cfg.dt, 2 * cfg.substeps)
    assert coarse.max() <= ENERGY_CASES[plant][2]
    assert fine.max() <= coarse.max()
    resolved = (coarse > 1e3 * EPS) & (fine > 0.0)  # drift well above rounding
    assert resolved.sum() >= 32, "drift at rounding level: the convergence check is vacuous"
    orders = np.log2(coarse[resolved] / fine[resolved])
    order = float(np.median(orders))
    assert 3.3 <= order <= 6.0, (plant, order, coarse.max(), fine.max())


# ----------------------------------------------------------------------------- 4. envs
ENV_CASES: list[tuple[str, dict[str, Any]]] = [
    ("armbench/BhadraUpright-v0", {}),
    ("armbench/KhanTracking-v0", {}),
    ("armbench/MarquesStable-v0", {}),
    ("armbench/MarquesInverted-v0", {}),
    ("armbench/TextbookRR-v0", {}),
    ("armbench/CS223ABlock-v0", {}),
    ("armbench/CS223ABlockCoulomb-v0", {}),
    ("armbench/TwoLinkArm-v0", {}),
    ("armbench/TwoLinkArm-v0", {"arm": "khan"}),
    ("armbench/TwoLinkArm-v0", {"arm": "textbook-rr"}),
    ("armbench/OneLinkArm-v0", {}),
    ("armbench/OneLinkArm-v0", {"arm": "cs223a-block-coulomb"}),
    ("armbench/BhadraUpright-v0", {"normalize_actions": True}),
]
ENV_STEPS = 200
SHORT_EPISODE = 37  # steps: a TimeLimit that truncates within ENV_STEPS

#: Actions as fractions of the limit: exact extremes and zero are drawn often.
unit_action = st.one_of(st.sampled_from([-1.0, 1.0, 0.0]), st.floats(-1.0, 1.0, width=32))


def check_observation(env: gym.Env[Any, Any], obs: np.ndarray) -> None:
    assert isinstance(obs, np.ndarray)
    assert obs.dtype == np.float32
    assert np.all(np.isfinite(obs)), obs
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES)
@fast(6)
@given(seed=st.integers(0, 2**31 - 1), data=st.data())
def test_random_bounded_actions_keep_observations_finite(
    env_id: str, kwargs: dict[str, Any], seed: int, data: st.DataObject
) -> None:
    """~200 steps of bounded actions (extremes included), resetting on terminated/truncated.

    Every observation is a finite float32 array inside ``observation_space``, every reward a
    finite float, and the true state never becomes non-finite. Half of the examples use a short
    ``TimeLimit`` so that the truncation path is exercised too.
    """
    max_steps = data.draw(st.sampled_from([None, SHORT_EPISODE]), label="max_episode_steps")
    env = gym.make(env_id, max_episode_steps=max_steps, **kwargs)
    resets = 0
    try:
        high = np.asarray(env.action_space.high, dtype=np.float32)
        assert np.array_equal(np.asarray(env.action_space.low), -high)
        units = data.draw(
            arrays(np.float32, (ENV_STEPS, high.size), elements=unit_action), label="actions"
        )
        obs, info = env.reset(seed=seed)
        check_observation(env, obs)
        for unit in units:
            action = (unit * high).astype(np.float32)
            assert env.action_space.contains(action)
            obs, reward, terminated, truncated, info = env.step(action)
            check_observation(env, obs)
            assert isinstance(reward, float)
            assert math.isfinite(reward)
            assert not info["nonfinite"], (env_id, info)
            assert np.all(np.isfinite(info["state"]))
            if terminated or truncated:
                resets += 1
                obs, info = env.reset()
                check_observation(env, obs)
        if max_steps is not None:
            assert resets >= ENV_STEPS // (SHORT_EPISODE + 1)
    finally:
        env.close()


# ----------------------------------------------------------------------------- 5. equilibrium
ALL_PLANTS = ["bhadra", "khan", "textbook-rr", "marques", "cs223a-block", "cs223a-block-coulomb"]


@st.composite
def any_models(draw: st.DrawFn) -> ArmModel:
    if draw(st.booleans()):
        return draw(two_link_models())
    return make_model(draw(st.sampled_from(ALL_PLANTS)))


@fast(150)
@given(model=any_models(), data=st.data())
def test_equilibrium_input_holds_the_plant_at_rest(model: ArmModel, data: st.DataObject) -> None:
    """``forward_dynamics(q, 0, equilibrium_input(q)) = 0`` and ``Km u_eq = dV/dq``.

    ``dV/dq`` by central differences of the potential in :meth:`ArmModel.energy` (``qd = 0``);
    for the physical two-link sets also against ``G(q)`` of plants.md.
    """
    n = model.n_joints
    q_max = 10.0 if model.lumped[3] != 0.0 and n == 1 else 100.0  # spring: keep V moderate
    q = data.draw(st.lists(finite(-q_max, q_max), min_size=n, max_size=n).map(np.array), label="q")
    zero = np.zeros(n)
    u = model.equilibrium_input(q)
    assert u.shape == (n,)
    qdd_free = model.forward_dynamics(q, zero, zero)
    qdd = model.forward_dynamics(q, zero, u)
    np.testing.assert_allclose(qdd, 0.0, rtol=0, atol=1e-10 * (1.0 + np.abs(qdd_free).max()))

    km = model.lumped[5] if n == 1 else 1.0
    h = 1e-6
    grad = np.empty(n)
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = h
        grad[k] = (oracles.energy(model, q + dq, zero) - oracles.energy(model, q - dq, zero)) / (
            2 * h
        )
    v_max = potential_amplitude(model)
    if n == 1:  # plus the spring energy 0.5 k q^2
        v_max += 0.5 * abs(model.lumped[3]) * (float(np.abs(q).max()) + h) ** 2
    tol = 10.0 * (h**2 / 6.0 * potential_amplitude(model) + 4.0 * EPS * v_max / h) + 1e-300
    np.testing.assert_allclose(km * u, grad, rtol=0, atol=tol)
    if isinstance(model.params, TwoLinkParams):
        g = lagrange_gravity(model.params, q)
        np.testing.assert_allclose(u, g, rtol=0, atol=1e-12 * potential_amplitude(model))
