"""Tests of armbench.evaluate.linear.analysis / jacobian: the generic closed-loop linearisation.

Oracles: the analytic loops of the classical controllers (``baselines.summary.linear_loop`` for
the discrete LTI ones, independently built discrete loops for PD/PID/LQR/computed torque), torch
autograd against finite differences, a hand-computed pure-gain loop, the env itself (observation
map and lifted plant) and nonlinear episodes at the operating point.
"""

from __future__ import annotations

import functools
import math

import control
import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import brentq, linear_sum_assignment

import armbench  # noqa: F401  (registers the envs)
from armbench.agents import AGENT_TASKS, is_residual_name, load, shipped_agents
from armbench.analysis.loops import (
    Loop,
    closed_loop_matrix,
    closed_loop_poles,
    make_loop,
    margins,
)
from armbench.baselines import make
from armbench.baselines.policies import (
    ComputedTorquePolicy,
    DiscreteLTIPolicy,
    PIDPolicy,
    ServoLQRPolicy,
)
from armbench.baselines.summary import linear_loop
from armbench.envs.signals import Hold, SensorNoise
from armbench.evaluate.linear import (
    EquilibriumError,
    find_equilibrium,
    fragility,
    linear_analysis,
    linear_rows,
    linearize_loop,
)
from armbench.evaluate.linear.jacobian import controller_jacobian, policy_map, torch_actor

MARQUES_INV = "armbench/MarquesInverted-v0"
MARQUES_STABLE = "armbench/MarquesStable-v0"
KHAN = "armbench/KhanTracking-v0"
BHADRA = "armbench/BhadraUpright-v0"


@functools.cache
def env_of(env_id: str, quiet: bool = False, **kw: float) -> gym.Env:
    """The env (``quiet``: noise-free, reference held at the operating point, long episodes)."""
    if not quiet:
        return gym.make(env_id, **kw)
    base = gym.make(env_id, **kw).unwrapped
    r = tuple(float(v) for v in base.sim.model.output_gain * base.sim.q_op)
    return gym.make(env_id, noise=SensorNoise(), reference=Hold(r), max_episode_steps=10**6, **kw)


@functools.cache
def controller(name: str, env_id: str, **kw: str) -> object:
    return make(name, env_of(env_id), **kw)


def agent_env(name: str, quiet: bool = False) -> gym.Env:
    """The env of a shipped agent's task (``-v2`` agents: the same task as v0's)."""
    return env_of(AGENT_TASKS[name.split("-", 1)[1].removesuffix("-v2")].env_id, quiet)


# ----------------------------------------------------------------------------- analytic loops
def analytic_discrete_loop(policy: object, env: gym.Env) -> Loop:
    """The classical controller's discrete loop built from its design (not from Jacobians)."""
    if isinstance(policy, DiscreteLTIPolicy):
        return linear_loop(policy, env)  # already discrete: the controller as it runs
    base = env.unwrapped
    model, q, dt, n = base.sim.model, base.sim.q_op, base.task.dt, base.sim.n
    lin = model.linearize(q)
    a21, a22, b2 = lin.A[n:, :n], lin.A[n:, n:], lin.B[n:, :]
    plant = control.c2d(control.ss(lin.A, lin.B, np.eye(2 * n), np.zeros((2 * n, n))), dt)
    zero, eye = np.zeros((n, n)), np.eye(n)
    if isinstance(policy, PIDPolicy):  # u = Kp e + Kd (rd - qd) + Ki z + u_eq(q)
        g = policy.gains
        du_eq_dq = -np.linalg.solve(b2, a21) if policy.gravity_compensation else zero
        d = np.hstack([np.diag(g.kp) - du_eq_dq, np.diag(g.kd)])  # on e = -(q, qd)
        if not np.any(g.ki):
            return make_loop(plant, d)
        ctrl = control.ss(eye, np.hstack([dt * eye, zero]), np.diag(g.ki), d, dt)  # z+ = z + T e
        return make_loop(plant, ctrl)
    if isinstance(policy, ComputedTorquePolicy):
        mass = model.mass_matrix(q) / model.actuator_gain
        return make_loop(
            plant, mass @ np.hstack([np.diag(policy.kp) + a21, np.diag(policy.kv) + a22])
        )
    if isinstance(
        policy, ServoLQRPolicy
    ):  # u = u_ff - G [z; s (y - r); s yd], z+ = z + T s (y - r)
        s, gain = policy.design.state_scale, policy.design.gain
        gz, gy, gyd = gain[:, :n], gain[:, n : 2 * n], gain[:, 2 * n :]
        ctrl = control.ss(
            eye, np.hstack([-dt * s * eye, zero]), -gz, np.hstack([s * gy, s * gyd]), dt
        )
        return make_loop(plant, ctrl)
    raise AssertionError(type(policy))


def assert_same_loop(generic: Loop, analytic: Loop) -> None:
    """Same closed-loop state matrix (same state order: q, qd, controller states), entry by
    entry; the poles then agree up to their conditioning (clusters near z = 1 at 1 ms)."""
    a, b = np.real(closed_loop_matrix(generic)), np.real(closed_loop_matrix(analytic))
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max())
    assert_same_poles(closed_loop_poles(generic), closed_loop_poles(analytic), 1e-6)


def assert_same_poles(a: np.ndarray, b: np.ndarray, tol: float) -> None:
    assert a.shape == b.shape
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(cost)
    assert np.max(cost[rows, cols]) < tol, (np.sort_complex(a), np.sort_complex(b))


def assert_close(a: float, b: float, rtol: float, what: str) -> None:
    if math.isinf(a) or math.isinf(b) or a == 0.0 or b == 0.0:
        assert a == b, f"{what}: {a} vs {b}"
    else:
        assert a == pytest.approx(b, rel=rtol, abs=1e-9), f"{what}: {a} vs {b}"


def assert_same_margins(
    generic: Loop, analytic: Loop, channels: list[int | None], rtol: float = 1e-6
) -> None:
    for ch in channels:
        mg, ma = margins(generic, ch, "input"), margins(analytic, ch, "input")
        for f in ("gain_margin_upper", "gain_margin_lower", "phase_margin_deg", "disk_margin"):
            assert_close(getattr(mg, f), getattr(ma, f), rtol, f"{f} channel {ch}")


# ----------------------------------------------------------------------------- correctness
MARQUES_CONTROLLERS = [
    "pd",
    "pid",
    "computed-torque",
    "lqr",
    "lqg-ltr",
    "hinf-loopshaping",
    "hinf-mixsyn",
    "marques-hinf",
]


@pytest.mark.parametrize("name", MARQUES_CONTROLLERS)
def test_generic_margins_equal_analytic_siso(name: str) -> None:
    """Inverted (open-loop unstable) one-link arm: every classical controller, T = 1 ms."""
    env = env_of(MARQUES_INV)
    policy = controller(name, MARQUES_INV)
    analytic = analytic_discrete_loop(policy, env)
    result = linear_analysis(policy, env)
    generic = result.linearization.loop
    assert generic.dt == analytic.dt == 0.001
    assert_same_loop(generic, analytic)
    # The closed-loop matrices agree to 1 ulp, but at 1 ms the poles cluster near z = 1 and the
    # eigenvalue-based margins are ill-conditioned: a 1e-14 relative change of the plant matrix
    # moves marques-hinf's lower gain margin by 1e-5 (relative). Hence rtol 1e-4 here.
    ma = margins(analytic, 0, "input")
    rtol = 1e-4
    assert_close(result.gain_margin_db, ma.gain_margin_db, rtol, "gain margin")
    assert_close(result.gain_margin_lower_db, ma.gain_margin_lower_db, rtol, "lower gain margin")
    assert_close(result.phase_margin_deg, ma.phase_margin_deg, rtol, "phase margin")
    assert_close(result.disk_margin, ma.disk_margin, rtol, "disk margin")
    assert result.stable and result.equilibrium_error == pytest.approx((0.0,), abs=1e-12)
    assert result.saturation == ()


@pytest.mark.parametrize(
    "name", ["pd", "pid", "computed-torque", "lqr", "lqg-ltr", "hinf-loopshaping", "hinf-mixsyn"]
)
def test_generic_margins_equal_analytic_mimo(name: str) -> None:
    """[Khan] arm at horizontal (gravity load 13.7 N m): loop-at-a-time margins per input."""
    env = env_of(KHAN)
    policy = controller(name, KHAN)
    generic = linearize_loop(policy, env).loop
    analytic = analytic_discrete_loop(policy, env)
    assert_same_loop(generic, analytic)
    assert_same_margins(generic, analytic, [0, 1])


def test_multivariable_margins_and_peaks_equal_analytic() -> None:
    env = env_of(BHADRA)
    policy = controller("lqg-ltr", BHADRA)
    result = linear_analysis(policy, env)
    analytic = linear_loop(policy, env)
    ma = margins(analytic, None, "input")
    assert_close(result.gain_margin_db, ma.gain_margin_db, 1e-6, "gain margin")
    assert_close(result.phase_margin_deg, ma.phase_margin_deg, 1e-6, "phase margin")
    assert_close(result.disk_margin, ma.disk_margin, 1e-6, "disk margin")
    s_peak = control.ss(analytic.sensitivity("input"))
    w = np.linspace(1e-3, math.pi / 0.01, 4000)
    resp = np.moveaxis(np.asarray(s_peak(np.exp(1j * w * 0.01))), -1, 0)
    s_max = 20 * math.log10(np.linalg.norm(resp, 2, axis=(1, 2)).max())
    assert result.peak_sensitivity_db == pytest.approx(s_max, abs=0.05)  # grids differ
    assert [c.channel for c in result.channels] == [0, 1]
    m = result.metrics()
    assert m["u2_phase_margin_deg"] == result.channels[1].phase_margin_deg
    assert all(isinstance(v, float) and not math.isnan(v) for v in m.values())


# ----------------------------------------------------------------------------- Jacobians
#: the shipped agents whose map is their network alone (a rate agent's previous input is a
#: state: its map is the generic one, finite differences only; its loop is checked by the
#: v2 cards' tests)
#: (a residual agent's network is a correction: its map with its base is tested in
#: tests/evaluate/run/test_residual.py)
NETWORK_AGENTS = [
    n
    for n in shipped_agents()
    if load(n).meta.get("action_mode") != "rate" and not is_residual_name(n)
]


def forward_rounding_bound(agent, o: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """An a-priori bound of the rounding error of one float64 evaluation of the agent's
    unsaturated map ``o -> scale * squash(net((o - mean) / std))`` (the units of ``scale``,
    shape ``(n_actions,)``), in any summation order.

    Higham's bound for a dot product of length ``n``, ``|fl(w . x) - w . x| <= gamma_n |w| . |x|``
    with ``gamma_n = n eps / (1 - n eps)``, propagated through the layers: an affine layer adds
    ``gamma_{n+1} (|W| |x| + |b|)`` to ``|W| e``, ``tanh`` (slope <= 1) adds 2 ulp of its value
    (libm's and torch's tanh are within about one ulp), ReLU and hardtanh add nothing. Two
    implementations (numpy's, torch's) each lie within the bound of the exact value, so they
    differ by at most twice it: the tolerance comes from the computation's conditioning (the
    cancellation ``|W| |x|`` against ``W x``), not from the machine.
    """
    eps = np.finfo(np.float64).eps
    d = len(agent.obs_names)
    mean = np.zeros(d) if agent.obs_mean is None else np.asarray(agent.obs_mean, float)
    std = np.ones(d) if agent.obs_std is None else np.asarray(agent.obs_std, float)
    x = (np.asarray(o, float) - mean) / std
    err = 3 * eps * (np.abs(o) + np.abs(mean)) / std  # the subtraction, the division
    for layer in agent.layers:
        if layer.kind == "linear":
            n = layer.w.shape[1] + 1
            gamma = n * eps / (1 - n * eps)
            err = np.abs(layer.w) @ err + gamma * (np.abs(layer.w) @ np.abs(x) + np.abs(layer.b))
            x = layer.w @ x + layer.b
        elif layer.kind == "tanh":
            x = np.tanh(x)
            err = err + 2 * eps * np.abs(x)
        elif layer.kind == "relu":
            x = np.maximum(x, 0.0)
        elif layer.kind == "hardtanh":
            x = np.clip(x, layer.low, layer.high)
        else:
            raise ValueError(f"no rounding bound for a layer of kind {layer.kind!r}")
    if agent.squash == "tanh":
        x = np.tanh(x)
        err = err + 2 * eps * np.abs(x)
    return np.asarray(scale * err + eps * np.abs(scale * x), dtype=np.float64)


def physical_scale(agent, env) -> np.ndarray:
    """Physical input per unit of the agent's action on ``env`` (its ``u_max`` unless it acts
    in the env's normalised units, times the env's ``u_max`` if the env normalises)."""
    base = env.unwrapped
    own = np.ones(agent.n_actions) if agent.normalized_actions else np.asarray(agent.u_max, float)
    return own * (np.asarray(base.sim.umax, float) if base.normalize_actions else 1.0)


@pytest.mark.parametrize("name", NETWORK_AGENTS)
def test_autograd_equals_finite_differences(name: str) -> None:
    env = agent_env(name)
    agent = load(name, env)
    pmap = policy_map(agent, env)
    o_eq = np.asarray(find_equilibrium(pmap, env).observation)  # a point where nothing saturates
    rng = np.random.default_rng(0)
    for o in (o_eq, o_eq + 0.1 * rng.standard_normal(o_eq.shape) * pmap.fd_scale):
        ad = controller_jacobian(pmap, env, o, method="autograd")
        fd = controller_jacobian(pmap, env, o, method="finite-difference")
        assert ad.method == "autograd" and fd.method == "finite-difference"
        # two float64 evaluations of one map in other summation orders (torch, numpy)
        bound = 2 * forward_rounding_bound(agent, o, physical_scale(agent, env))
        assert np.all(np.abs(ad.u - fd.u) <= bound), (ad.u - fd.u, bound)
        scale = np.abs(ad.du_do).max()
        assert scale > 0.0
        np.testing.assert_allclose(fd.du_do, ad.du_do, rtol=1e-6, atol=1e-8 * scale)
        # the unsaturated map is the agent's own action where nothing clips
        u_phys = agent.predict(np.asarray(o, np.float32))[0].astype(float)
        if not pmap.limits(o, np.zeros(0)):
            np.testing.assert_allclose(ad.u, u_phys, rtol=1e-5, atol=1e-5 * agent.u_max.max())


@pytest.mark.parametrize("name", NETWORK_AGENTS)
def test_the_chain_rule_equals_autograd(name: str) -> None:
    """The numpy chain rule ("auto" for a learned agent) against torch's autograd on
    :func:`torch_actor`: the same map and Jacobian to rounding, at the equilibrium and at
    points that switch hidden units on and off."""
    env = agent_env(name)
    agent = load(name, env)
    pmap = policy_map(agent, env)
    o_eq = np.asarray(find_equilibrium(pmap, env).observation)
    rng = np.random.default_rng(1)
    for spread in (0.0, 0.3, 3.0):
        o = o_eq + spread * rng.standard_normal(o_eq.shape) * pmap.fd_scale
        cr = controller_jacobian(pmap, env, o)  # auto
        ad = controller_jacobian(pmap, env, o, method="autograd")
        assert cr.method == "analytic"
        scale = max(np.abs(ad.du_do).max(), 1e-300)
        bound = 2 * forward_rounding_bound(agent, o, physical_scale(agent, env))
        assert np.all(np.abs(cr.u - ad.u) <= bound), (cr.u - ad.u, bound)
        # the two sum in other orders: rounding, amplified where hidden units saturate
        np.testing.assert_allclose(cr.du_do, ad.du_do, rtol=1e-9, atol=1e-11 * scale)


def test_the_linear_analysis_of_an_agent_does_not_import_torch() -> None:
    """``jacobian="auto"`` differentiates an agent in numpy: an evaluator worker no longer
    imports torch (about 2 s of CPU) for its first agent's linear analysis."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import gymnasium as gym, armbench\n"
        "from armbench.agents import load\n"
        "from armbench.evaluate.linear.analysis import linear_analysis\n"
        "env = gym.make('armbench/KhanTracking-v0')\n"
        "result = linear_analysis(load('sac-khan-tracking', env), env)\n"
        "assert result.jacobian_method == 'analytic', result.jacobian_method\n"
        "print('torch' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "False"


def test_torch_actor_matches_numpy_network() -> None:
    agent = load("sac-khan-tracking")
    x = np.random.default_rng(1).standard_normal((5, len(agent.obs_names))) * 0.1
    import torch

    with torch.no_grad():
        out = torch_actor(agent)(torch.tensor(x)).numpy()
    ours = agent.actions(x)  # tanh: no clip
    for k in range(x.shape[0]):
        bound = 2 * forward_rounding_bound(agent, x[k], np.ones(agent.n_actions))
        assert np.all(np.abs(out[k] - ours[k]) <= bound), (out[k] - ours[k], bound)


def test_autograd_only_for_learned_policies() -> None:
    env = env_of(MARQUES_INV)
    pmap = policy_map(controller("lqr", MARQUES_INV), env)
    for method in ("autograd", "analytic"):
        with pytest.raises(ValueError, match="finite-difference"):
            controller_jacobian(pmap, env, np.zeros(pmap.n_obs), method=method)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- the env's maps
@pytest.mark.parametrize("name", ["ppo-marques-stable", "sac-khan-tracking"])
def test_lifted_plant_and_observation_map_replicate_env(name: str) -> None:
    """Step the env from the equilibrium plus a small deviation, held input over the decision
    period (10 x 1 ms for the [Marques] agent, 2 RK4 substeps for [Khan]); the linear model
    predicts the next observation to first order."""
    env = agent_env(name, quiet=True)
    lin = linearize_loop(load(name, env), env)
    eq, base, plant = lin.equilibrium, env.unwrapped, lin.loop.plant
    n, k = base.sim.n, round(lin.decision_period_s / base.task.dt)
    assert lin.plant_states[-n:] == tuple(f"ie{j + 1}" for j in range(n))  # the agent reads ie
    rng = np.random.default_rng(2)
    dx = 1e-4 * rng.standard_normal(2 * n)
    du = 1e-3 * np.asarray(base.sim.umax) * rng.standard_normal(n)
    obs0, _ = env.reset(seed=0, options={"initial_state": np.concatenate([eq.q, np.zeros(n)]) + dx})
    dxz = np.concatenate([dx, -np.asarray(eq.integral)])  # the env starts with ie = 0
    np.testing.assert_allclose(obs0, np.asarray(eq.observation) + plant.C @ dxz, atol=2e-6)
    for _ in range(k):
        obs, *_ = env.step(np.asarray(eq.input) + du)  # physical action (not normalised)
    predicted = np.asarray(eq.observation) + plant.C @ (plant.A @ dxz + plant.B @ du)
    np.testing.assert_allclose(obs, predicted, atol=5e-6)


# ----------------------------------------------------------------------------- closed form
class PureGain:
    """``u = K e1`` through SB3's predict (float32 actions, no state)."""

    name = "pure-gain"

    def __init__(self, gain: float, e_index: int) -> None:
        self.gain, self.e_index = gain, e_index

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        o = np.asarray(observation, dtype=np.float64)
        u = self.gain * o[..., self.e_index : self.e_index + 1]
        return u.astype(np.float32), None


def test_pure_gain_margins_closed_form() -> None:
    """``L(z) = K (b1 z + b0) / (z^2 + a1 z + a0)`` (ZOH of the hanging arm, V -> V).

    Gain margin from the Jury boundaries of ``z^2 + (a1 + k b1) z + a0 + k b0``: a complex pair
    on the unit circle at ``a0 + k b0 = 1`` or a root at ``z = -1``; phase margin where
    ``|L(e^jw)| = 1``, a quadratic in ``cos w``.
    """
    env = env_of(MARQUES_STABLE)
    base = env.unwrapped
    gain = 2.0
    policy = PureGain(gain, base.obs_names.index("e1"))
    result = linear_analysis(policy, env)
    assert result.removed_states == ("ie1",) and result.decision_period_s == 0.001
    sys = control.ss(base.sim.model.linearize(base.sim.q_op))
    tf = control.ss2tf(control.c2d(sys, 0.001))
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    num = num[-2:] / den[0]
    b1, b0 = num
    _, a1, a0 = den / den[0]
    k_pair = (1 - a0) / (gain * b0)
    k_minus1 = (1 - a1 + a0) / (gain * (b1 - b0))
    kappa = min(k for k in (k_pair, k_minus1) if k > 1)
    assert result.gain_margin_db == pytest.approx(20 * math.log10(kappa), rel=1e-5)
    assert result.gain_margin_lower_db == -math.inf  # open-loop stable: any gain down to 0
    coeffs = [
        4 * a0,
        2 * a1 * (1 + a0) - 2 * gain**2 * b1 * b0,
        1 + a1**2 + a0**2 - 2 * a0 - gain**2 * (b1**2 + b0**2),
    ]

    def loop(w: float) -> complex:
        z = np.exp(1j * w)
        return complex(gain * (b1 * z + b0) / (z**2 + a1 * z + a0))

    pms = []
    for c in np.roots(coeffs):
        if abs(c.imag) < 1e-12 and -1 <= c.real <= 1:
            w0 = math.acos(c.real)  # the quadratic cancels digits at 1 ms: polish the root
            w = brentq(lambda w: abs(loop(w)) - 1.0, 0.999 * w0, 1.001 * w0, xtol=1e-15)
            assert w == pytest.approx(w0, rel=1e-4)
            pms.append(abs(180.0 + math.degrees(np.angle(loop(w)))))
    assert result.phase_margin_deg == pytest.approx(min(pms), abs=1e-4)
    assert result.stable and result.equilibrium_error == (0.0,)


class Wrapped:
    """A classical controller seen only through ``predict`` (state as array or LSTM-like tuple)."""

    def __init__(self, inner: object, as_tuple: bool) -> None:
        self.inner, self.as_tuple, self.name = inner, as_tuple, "wrapped"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        s = state[0][0] if (self.as_tuple and state is not None) else state
        a, s_next = self.inner.predict(observation, s, episode_start)
        return a, ((s_next[None],) if self.as_tuple else s_next)


@pytest.mark.parametrize("as_tuple", [False, True])
def test_recurrent_predict_policy_matches_controller(as_tuple: bool) -> None:
    env = env_of(MARQUES_INV)
    inner = controller("lqg-ltr", MARQUES_INV)
    generic = linear_analysis(Wrapped(inner, as_tuple), env)
    direct = linear_analysis(inner, env)
    assert generic.linearization.controller_states == tuple(f"c{i + 1}" for i in range(4))
    assert generic.linearization.jacobian.method == "finite-difference"
    assert generic.spectral_radius == pytest.approx(direct.spectral_radius, abs=1e-6)
    for f in ("gain_margin_db", "phase_margin_deg", "disk_margin", "peak_sensitivity_db"):
        assert getattr(generic, f) == pytest.approx(getattr(direct, f), rel=1e-3), f


# ----------------------------------------------------------------------------- nonlinear check
def stays_put(policy: object, env: gym.Env, seconds: float, offset: float = 1e-3) -> bool:
    """Run the noise-free env from the equilibrium plus ``offset`` rad; True if it returns."""
    lin = linearize_loop(policy, env)
    eq, base = lin.equilibrium, env.unwrapped
    n = base.sim.n
    obs, _ = env.reset(options={"initial_state": np.asarray(eq.q) + offset})
    ie = [i for i, nm in enumerate(base.obs_names) if nm.startswith("ie")]
    base.sim.integ[0, : len(ie)] = eq.integral  # start the env integral at its equilibrium
    obs[ie] = eq.integral
    state = np.asarray(eq.controller_state)[None] if eq.controller_state else None
    dev = math.inf
    for _ in range(round(seconds / base.task.dt)):
        action, state = policy.predict(obs, state)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            return False
        x = info["state"]
        dev = float(np.max(np.abs(np.concatenate([x[:n] - eq.q, x[n:]]))))
    return dev < 0.1 * offset


STABILITY_CASES = [
    ("lqr", BHADRA, {}, 5.0),
    ("marques-hinf", MARQUES_INV, {}, 5.0),
    ("marques-hinf", MARQUES_STABLE, {"variant": "discrete-20ms", "dt": 0.02}, 5.0),
    ("ppo-marques-stable", None, {}, 5.0),
    ("sac-marques-inverted", None, {}, 5.0),
    ("ppo-khan-tracking", None, {}, 5.0),  # unstable tangent: it chatters between the limits
    ("sac-khan-tracking", None, {}, 5.0),  # unstable tangent (z = -1.05): a small limit cycle
    # spectral radius 0.99988 at 10 ms: the slowest mode has tau = 86 s, so 5 s cannot show
    # the return to within 10 % of the offset; 60 s does
    ("sac-marques-stable", None, {}, 60.0),
]


@pytest.mark.parametrize(("name", "env_id", "kw", "seconds"), STABILITY_CASES)
def test_linear_stability_agrees_with_nonlinear_episode(name, env_id, kw, seconds) -> None:
    kw = dict(kw)
    if env_id is None:
        env = agent_env(name, quiet=True)
        policy = load(name, env)
    else:
        env = env_of(env_id, quiet=True, **({"dt": kw.pop("dt")} if "dt" in kw else {}))
        policy = make(name, env, **kw)
    result = linear_analysis(policy, env)
    assert result.stable == stays_put(policy, env, seconds=seconds), result.spectral_radius
    if not result.stable:
        assert math.isnan(result.gain_margin_db) and math.isnan(result.peak_sensitivity_db)
        assert result.spectral_radius >= 1.0


def test_learned_equilibrium_has_gravity_bias() -> None:
    """The [Khan] arm at horizontal needs 13.7 / 1.96 N m: the agent's integral supplies it
    (the shipped 1e6-step agent holds it with about 0.04 / 0.03 rad s in its integrals)."""
    env = agent_env("sac-khan-tracking", quiet=True)
    eq = find_equilibrium(policy_map(load("sac-khan-tracking", env), env), env)
    u_eq = env.unwrapped.sim.model.equilibrium_input(env.unwrapped.sim.q_op)
    np.testing.assert_allclose(eq.input, u_eq, rtol=1e-9)
    assert np.max(np.abs(eq.integral)) > 0.01 and eq.error == pytest.approx((0.0, 0.0), abs=1e-12)
    assert eq.saturation == () and eq.residual < 1e-10


class WeakPID:
    """``u = kp e - kd qd + ki ie`` per joint on the env's own integral, through predict."""

    name = "weak-pid"

    def __init__(self, names: tuple[str, ...], kp: float, kd: float, ki: float) -> None:
        self.cols = [[names.index(f"{p}{j}") for j in (1, 2)] for p in ("e", "qd", "ie")]
        self.gains = (kp, -kd, ki)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        o = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        u = sum(k * o[:, c] for k, c in zip(self.gains, self.cols, strict=True))
        u = np.asarray(u, dtype=np.float32)
        return (u[0] if np.ndim(observation) == 1 else u), None


def test_integral_clip_pins_the_equilibrium() -> None:
    """[Khan] needs 13.7 N m at joint 1; with ki = 1 the integral would need 13.7 > clip 10:
    the env holds it at 10 and the error e1 = (u_eq - 10) / kp remains."""
    env = env_of(KHAN, quiet=True)
    base = env.unwrapped
    policy = WeakPID(base.obs_names, kp=100.0, kd=20.0, ki=1.0)
    result = linear_analysis(policy, env)
    eq = result.linearization.equilibrium
    assert result.saturation == ("integral clip ie1",)
    assert eq.integral[0] == 10.0
    u_eq = base.sim.model.equilibrium_input(np.asarray(eq.q))
    assert result.equilibrium_error[0] == pytest.approx((u_eq[0] - 10.0) / 100.0, rel=1e-5)
    assert result.equilibrium_error[0] > 0.03 and abs(result.equilibrium_error[1]) < 1e-9
    assert result.metrics()["equilibrium_error"] == pytest.approx(result.equilibrium_error[0])
    obs, _ = env.reset(options={"initial_state": list(eq.q)})  # the env agrees: it stays there
    base.sim.integ[0] = eq.integral
    obs[[base.obs_names.index("ie1"), base.obs_names.index("ie2")]] = eq.integral
    for _ in range(300):
        obs, *_, info = env.step(policy.predict(obs)[0])
    np.testing.assert_allclose(info["state"][:2], eq.q, atol=1e-6)
    np.testing.assert_allclose(base.sim.integ[0], eq.integral, atol=1e-6)


# ----------------------------------------------------------------------------- fragility
def test_marques_fragility_tiny_delta_is_stable() -> None:
    """The published 1 ms controller (poles up to |z| = 1.0000001, closed-loop radius 0.9987):
    relative perturbations of 1e-12 of its realisation entries keep the loop stable, 1e-9 do
    not (the clustered poles near z = 1 move by about delta^(1/3))."""
    env = env_of(MARQUES_STABLE)
    policy = controller("marques-hinf", MARQUES_STABLE)
    res = fragility(policy, env, 1e-12, n_samples=30, seed=0)
    assert res.stable_fraction == 1.0 and res.n_without_equilibrium == 0
    assert res.perturbed == "realisation entries (A, B, C, D)"
    assert res.n_coefficients == sum(
        np.count_nonzero(m) for m in (policy.a, policy.b, policy.c, policy.d)
    )
    assert res.worst_spectral_radius == pytest.approx(res.nominal_spectral_radius, abs=1e-4)
    assert res.nominal_spectral_radius == pytest.approx(
        linear_analysis(policy, env).spectral_radius
    )
    fragile = fragility(policy, env, 1e-9, n_samples=30, seed=0)
    assert fragile.stable_fraction < 0.5 and fragile.worst_spectral_radius > 1.0


def test_fragility_is_deterministic_for_a_seed() -> None:
    env = agent_env("sac-marques-inverted")
    agent = load("sac-marques-inverted", env)
    a = fragility(agent, env, 0.05, n_samples=6, seed=7)
    b = fragility(agent, env, 0.05, n_samples=6, seed=7)
    c = fragility(agent, env, 0.05, n_samples=6, seed=8)
    assert a == b and a.worst_spectral_radius != c.worst_spectral_radius
    assert a.perturbed == "network weights and biases"
    assert a.n_coefficients == sum(
        la.w.size + la.b.size for la in agent.layers if la.kind == "linear"
    )
    assert 0.0 <= a.stable_fraction <= 1.0
    lti = controller("lqg-ltr", MARQUES_INV)
    x = fragility(lti, env_of(MARQUES_INV), 0.02, n_samples=20, seed=1)
    assert x == fragility(lti, env_of(MARQUES_INV), 0.02, n_samples=20, seed=1)


def test_linear_rows_are_named_floats() -> None:
    rows = dict(linear_rows(controller("pid", MARQUES_INV), env_of(MARQUES_INV), n_samples=5))
    for key in ("gain_margin_db", "phase_margin_deg", "disk_margin", "peak_sensitivity_db"):
        assert math.isfinite(rows[key])
    assert rows["spectral_radius"] < 1.0 and rows["fragility_stable_fraction"] == 1.0
    assert all(k == k.lower() and " " not in k for k in rows)


# ----------------------------------------------------------------------------- bad input
def test_bad_input_raises_with_the_fix() -> None:
    env = env_of(MARQUES_INV)
    policy = controller("pid", MARQUES_INV)
    with pytest.raises(TypeError, match=r"gym.make\('armbench/"):
        linear_analysis(policy, gym.make("CartPole-v1"))
    with pytest.raises(TypeError, match="predict"):
        linear_analysis(object(), env)
    with pytest.raises(ValueError, match=">= 0"):
        fragility(policy, env, -0.1)
    with pytest.raises(ValueError, match=">= 1"):
        fragility(policy, env, 0.1, n_samples=0)
    with pytest.raises(TypeError, match="integer"):
        fragility(policy, env, 0.1, n_samples=2.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="finite"):
        fragility(policy, env, math.nan)
    with pytest.raises(ValueError, match="task defaults"):
        linear_analysis(load("ppo-khan-tracking"), env)
    with pytest.raises(ValueError, match=r"baselines\.make"):
        linear_analysis(controller("pid", KHAN), env)
    with pytest.raises(ValueError, match="method must be"):
        linear_analysis(policy, env, jacobian="exact")  # type: ignore[arg-type]


class Drifting:
    """A policy that never holds the arm: constant full positive input."""

    name = "drifting"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        o = np.atleast_2d(observation)
        return np.full((o.shape[0], 1), 10.0, np.float32), None


def test_policy_without_equilibrium_raises() -> None:
    with pytest.raises(EquilibriumError, match="does not hold the arm"):
        linear_analysis(Drifting(), env_of(MARQUES_INV))


def test_khan_linear_scenario_reports_robust_stability_against_khans_weight() -> None:
    # [Khan]: W_delta = (3 s + 2.843) / (s + 28.43) input-multiplicative; the loop-shaping design
    # with [Khan]'s weights is robustly stable against it (mu < 1); SISO oracle: |W T| by hand
    from armbench.evaluate.papers.published import published, value
    from armbench.evaluate.run.controllers import resolve
    from armbench.evaluate.run.runner import Unit, run_unit
    from armbench.evaluate.spec.scenarios import get_scenario

    sc = get_scenario("khan-tracking-linear")
    assert sc.input_uncertainty == (
        (value("khan/w_delta_b1"), value("khan/w_delta_b0")),
        (1.0, value("khan/w_delta_a0")),
    )
    res = run_unit(Unit(resolve("hinf-loopshaping"), sc, sc.cases[0], (0,)))
    mu = {r["metric"]: r["value"] for r in res.rows}["input_uncertainty_mu"]
    assert mu > 0.0 and published("khan/robust_mu").agrees(mu)  # [Khan]: mu < 1


def test_input_uncertainty_mu_equals_the_siso_peak_of_w_times_t() -> None:
    from armbench.evaluate.linear.analysis import linear_analysis, linear_rows

    env = gym.make("armbench/MarquesStable-v0")
    pol = controller("lqr", "armbench/MarquesStable-v0")
    weight = ((0.5, 1.0), (0.01, 1.0))
    mu = dict(linear_rows(pol, env, n_samples=1, input_weight=weight))["input_uncertainty_mu"]
    loop = linear_analysis(pol, env).linearization.loop
    li = loop.loop_input  # L_i = K P, negative feedback
    w = np.logspace(-2, np.log10(np.pi / loop.dt), 4000)
    z = np.exp(1j * w * loop.dt)
    l_resp = np.array([complex(np.squeeze(li(zk))) for zk in z])
    t = l_resp / (1 + l_resp)
    wd = control.c2d(control.tf(*weight), loop.dt, method="tustin")
    w_resp = np.array([complex(np.squeeze(wd(zk))) for zk in z])
    assert mu == pytest.approx(np.max(np.abs(w_resp * t)), rel=2e-3)


@pytest.mark.parametrize(
    ("name", "env_id"), [("lqg-ltr", KHAN), ("sac-marques-inverted-v2", MARQUES_INV)]
)
def test_the_state_matrix_alone_is_the_linearised_loop_s_bit_for_bit(
    name: str, env_id: str
) -> None:
    from armbench.evaluate.linear.closedloop import LiftedPlants, linearized_state_matrix

    env = agent_env(name) if name in shipped_agents() else env_of(env_id)
    policy = load(name, env) if name in shipped_agents() else controller(name, env_id)
    full = linearize_loop(policy, env).closed_loop_matrix  # through the state-space objects
    plants = LiftedPlants(env)
    for _ in range(2):  # the second time from the kept plant
        alone = linearized_state_matrix(policy, env, plants=plants)
        assert alone.shape == full.shape and alone.tobytes() == full.tobytes()


def test_lifted_plants_are_kept_per_equilibrium_and_env() -> None:
    from armbench.evaluate.linear.closedloop import LiftedPlants

    env = env_of(BHADRA)
    base = env.unwrapped
    plants, fresh = LiftedPlants(env), LiftedPlants(env)
    q_op = np.asarray(base.sim.q_op, dtype=np.float64)
    tilted = q_op + np.array([0.2, -0.1])
    a_op, _ = plants.lifted(base, q_op, 1)
    a_tilted, _ = plants.lifted(base, tilted, 1)  # gravity's slope differs off upright
    assert not np.array_equal(a_op, a_tilted)
    assert np.array_equal(a_tilted, fresh.lifted(base, tilted, 1)[0])
    a_two, _ = plants.lifted(base, q_op, 2)  # two env steps per decision
    assert np.allclose(a_two[:4, :4], a_op[:4, :4] @ a_op[:4, :4], rtol=1e-9, atol=1e-12)
    assert plants.lifted(base, q_op, 1)[0] is a_op  # computed once
    assert not a_op.flags.writeable  # shared: read-only
    with pytest.raises(ValueError, match="one env"):
        plants.lifted(env_of(KHAN).unwrapped, q_op, 1)
