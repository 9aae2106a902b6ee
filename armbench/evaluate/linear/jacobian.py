"""Any policy as a smooth discrete-time map, and its Jacobians (finite differences, autograd).

A policy is seen through :class:`PolicyMap`: ``(o, c) -> (u, c+)`` with ``o`` the observation
(float64), ``c`` the policy's internal state flattened to a vector, ``u`` the *physical* plant
input (N m, N or V) *before* the actuator limit, and ``c+`` the next internal state. Three
adapters build it (:func:`policy_map`):

* :class:`~armbench.agents.policy.LearnedPolicy`: the actor network at its decision instants
  (stateless: the ``action_repeat`` hold is lifted into the plant by
  :mod:`armbench.evaluate.linear.analysis`). The map is the *unsaturated* network: observation
  normalisation without its clip, the hidden layers as they are, the ``tanh`` output squash kept
  (it is smooth, its slope is the small-signal gain) and the PPO output clip removed.
* :class:`~armbench.baselines.protocol.ControllerPolicy`: its ``control`` law on the decoded
  observation (the saturation, anti-windup and ``u_max`` clip of ``predict`` are bypassed).
* anything else with SB3's ``predict``: ``predict`` itself (its state, if any, flattened; an
  ndarray or a tuple of ndarrays with a batch axis); actions are float32 there, so the
  finite-difference step is larger and the Jacobian accurate to about 1e-6 only.

:func:`controller_jacobian` differentiates the map by central finite differences (any policy)
or, for a learned policy, by torch autograd through an equivalent float64 torch module
(:func:`torch_actor`; torch is imported only then, it lives in the ``rl`` extra).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from armbench.agents.policy import LearnedPolicy, RatePolicy, mlp_forward
from armbench.agents.residual import ResidualPolicy
from armbench.baselines.protocol import ControllerPolicy, Policy

FloatArray = npt.NDArray[np.float64]
JacobianMethod = Literal["auto", "analytic", "autograd", "finite-difference"]
StepFn = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]

#: Relative central-difference step for float64 maps (about eps^(1/3)).
FD_STEP = 6e-6
#: Relative step for ``predict`` maps, whose actions are float32 (about eps32^(1/3)).
FD_STEP_FLOAT32 = 4e-3
#: A tanh-squashed output with ``|a| > 1 - TANH_LIMIT`` counts as saturated (slope < 0.02).
TANH_LIMIT = 0.01


@dataclass(frozen=True)
class PolicyMap:
    """A policy as the batched map ``(o, c) -> (u, c+)`` at its decision instants.

    Attributes
    ----------
    name : str
        The policy's name.
    kind : {"learned", "classical", "predict", "residual"}
        Which adapter built it (``residual``: a residual agent, its base's map plus the
        correction network's; ``parts`` holds both).
    n_obs, n_inputs, n_states : int
        Sizes of ``o``, ``u`` and ``c``.
    decision_steps : int
        Env steps per decision (``action_repeat``; the input is held in between).
    initial_state : ndarray, shape (n_states,)
        A starting guess of the internal state.
    step : callable
        ``step(o (B, n_obs), c (B, n_states)) -> (u (B, n_inputs), c+ (B, n_states))``,
        float64, ``u`` physical and unsaturated.
    fd_scale : ndarray, shape (n_obs + n_states,)
        Scale of each input of the map; the finite-difference step is ``fd_step * fd_scale``.
    fd_step : float
        Relative central-difference step.
    limits : callable
        ``limits(o, c) -> tuple[str, ...]``: the policy-internal limits active at a point.
    policy : object
        The wrapped policy.
    """

    name: str
    kind: Literal["learned", "classical", "predict", "residual"]
    n_obs: int
    n_inputs: int
    n_states: int
    decision_steps: int
    initial_state: FloatArray
    step: StepFn
    fd_scale: FloatArray
    fd_step: float
    limits: Callable[[FloatArray, FloatArray], tuple[str, ...]]
    policy: Any
    parts: tuple[Any, ...] = ()


@dataclass(frozen=True)
class ControllerJacobian:
    """Jacobians of ``(o, c) -> (u, c+)`` at one point (physical input units per obs unit).

    Attributes
    ----------
    u, c_next : ndarray
        The map's value at the point.
    du_do, du_dc, dc_do, dc_dc : ndarray
        ``(n_inputs, n_obs)``, ``(n_inputs, n_states)``, ``(n_states, n_obs)``,
        ``(n_states, n_states)``.
    method : {"autograd", "finite-difference"}
    """

    u: FloatArray
    c_next: FloatArray
    du_do: FloatArray
    du_dc: FloatArray
    dc_do: FloatArray
    dc_dc: FloatArray
    method: str


def env_base(env: Any) -> Any:
    base = getattr(env, "unwrapped", env)
    if not (hasattr(base, "sim") and hasattr(base, "obs_names") and hasattr(base, "task")):
        raise TypeError(
            f"{type(base).__name__} is not an armbench env (no sim/obs_names/task); pass an env "
            "from gym.make('armbench/...')"
        )
    return base


def env_input_scale(env: Any) -> FloatArray:
    """Physical input per unit of the env's action (``u_max`` if normalised, else ones)."""
    base = env_base(env)
    umax = np.asarray(base.sim.umax, dtype=np.float64)
    return umax.copy() if getattr(base, "normalize_actions", False) else np.ones_like(umax)


# ----------------------------------------------------------------------------- learned policies
def _normalisation(policy: LearnedPolicy, d: int) -> tuple[FloatArray, FloatArray]:
    if policy.obs_mean is None or policy.obs_std is None:
        return np.zeros(d), np.ones(d)
    return policy.obs_mean, policy.obs_std


def _learned_output_scale(policy: LearnedPolicy, env: Any) -> FloatArray:
    """Physical input per unit of the network's action in ``[-1, 1]`` on this env."""
    own = np.ones(policy.n_actions) if policy.normalized_actions else policy.u_max
    return np.asarray(own * env_input_scale(env), dtype=np.float64)


def _learned_map(policy: LearnedPolicy, env: Any) -> PolicyMap:
    base = env_base(env)
    names = tuple(base.obs_names)
    if names != policy.obs_names:
        raise ValueError(
            f"agent {policy.name!r} was trained on observations {list(policy.obs_names)}, but "
            f"this env observes {list(names)}; make the env with the agent's task defaults"
        )
    d = len(names)
    mean, std = _normalisation(policy, d)
    scale = _learned_output_scale(policy, env)
    tanh = policy.squash == "tanh"

    def step(o: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        a = mlp_forward(policy.layers, (o - mean) / std)
        return (np.tanh(a) if tanh else a) * scale, np.zeros((o.shape[0], 0))

    def limits(o: FloatArray, c: FloatArray) -> tuple[str, ...]:
        out: list[str] = []
        x = (o - mean) / std
        if policy.obs_clip is not None:
            out += [
                f"observation clip {nm}"
                for nm, v in zip(names, x, strict=True)
                if abs(v) > policy.obs_clip
            ]
        a = mlp_forward(policy.layers, x[None, :])[0]
        for j, aj in enumerate(a):
            if tanh and abs(math.tanh(aj)) > 1.0 - TANH_LIMIT:
                out.append(f"tanh squash u{j + 1}")
            if not tanh and abs(aj) > 1.0:
                out.append(f"action clip u{j + 1}")
        return tuple(out)

    return PolicyMap(
        name=policy.name,
        kind="learned",
        n_obs=d,
        n_inputs=policy.n_actions,
        n_states=0,
        decision_steps=max(1, int(policy.action_repeat)),
        initial_state=np.zeros(0),
        step=step,
        fd_scale=np.asarray(std, dtype=np.float64).copy(),
        fd_step=FD_STEP,
        limits=limits,
        policy=policy,
    )


def torch_actor(policy: LearnedPolicy, output_scale: npt.ArrayLike | None = None) -> Any:
    """A float64 ``torch.nn.Sequential`` equal to the agent's unsaturated map ``o -> u``.

    Normalisation ``(o - mean) / std`` (without the clip), the exported layers, the ``tanh``
    squash if the agent has one (a PPO clip is dropped) and a final scaling by ``output_scale``
    (physical input per unit action; default ones).
    """
    import torch
    from torch import nn

    d = len(policy.obs_names)
    mean, std = _normalisation(policy, d)
    scale = np.ones(policy.n_actions) if output_scale is None else np.asarray(output_scale, float)

    class Affine(nn.Module):
        def __init__(self, shift: FloatArray, gain: FloatArray) -> None:
            super().__init__()
            self.register_buffer("shift", torch.tensor(shift, dtype=torch.float64))
            self.register_buffer("gain", torch.tensor(gain, dtype=torch.float64))

        def forward(self, x: Any) -> Any:
            return (x - self.shift) * self.gain

    mods: list[nn.Module] = [Affine(mean, 1.0 / std)]
    for layer in policy.layers:
        if layer.kind == "linear":
            lin = nn.Linear(layer.w.shape[1], layer.w.shape[0]).double()
            with torch.no_grad():
                lin.weight.copy_(torch.tensor(layer.w, dtype=torch.float64))
                lin.bias.copy_(torch.tensor(layer.b, dtype=torch.float64))
            mods.append(lin)
        elif layer.kind == "tanh":
            mods.append(nn.Tanh())
        elif layer.kind == "relu":
            mods.append(nn.ReLU())
        elif layer.kind == "hardtanh":
            mods.append(nn.Hardtanh(layer.low, layer.high))
        else:
            raise ValueError(f"cannot build a torch layer of kind {layer.kind!r}")
    if policy.squash == "tanh":
        mods.append(nn.Tanh())
    mods.append(Affine(np.zeros(policy.n_actions), scale))
    return nn.Sequential(*mods)


def _tanh_step(x: FloatArray, jac: FloatArray) -> tuple[FloatArray, FloatArray]:
    y = np.tanh(x)
    return y, (1.0 - y * y)[:, None] * jac


def _analytic_jacobian(pmap: PolicyMap, env: Any, o: FloatArray) -> ControllerJacobian:
    """The chain rule through :func:`torch_actor`'s map in numpy (forward mode, float64): the
    same function and derivative as autograd on it, without importing torch (about 2 s of a
    process's CPU) or its per-call overhead. ReLU and hardtanh take the derivative torch's
    autograd takes at their kinks (0 at ``x = 0``; 0 at the bounds)."""
    policy: LearnedPolicy = pmap.policy
    mean, std = _normalisation(policy, len(policy.obs_names))
    scale = _learned_output_scale(policy, env)
    x = (o - mean) * (1.0 / std)
    jac = np.diag(1.0 / std)
    for layer in policy.layers:
        if layer.kind == "linear":
            x, jac = layer.w @ x + layer.b, layer.w @ jac
        elif layer.kind == "tanh":
            x, jac = _tanh_step(x, jac)
        elif layer.kind == "relu":
            x, jac = np.maximum(x, 0.0), (x > 0.0)[:, None] * jac
        elif layer.kind == "hardtanh":
            inside = (x > layer.low) & (x < layer.high)
            x, jac = np.clip(x, layer.low, layer.high), inside[:, None] * jac
        else:
            raise ValueError(f"cannot differentiate a layer of kind {layer.kind!r}")
    if policy.squash == "tanh":
        x, jac = _tanh_step(x, jac)
    zero = np.zeros((0, pmap.n_obs))
    return ControllerJacobian(
        x * scale,
        np.zeros(0),
        scale[:, None] * jac,
        np.zeros((pmap.n_inputs, 0)),
        zero,
        np.zeros((0, 0)),
        "analytic",
    )


def _autograd_jacobian(pmap: PolicyMap, env: Any, o: FloatArray) -> ControllerJacobian:
    import torch

    policy: LearnedPolicy = pmap.policy
    module = torch_actor(policy, _learned_output_scale(policy, env))
    x = torch.tensor(o, dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(module, x).detach().numpy()
    with torch.no_grad():
        u = module(x).numpy()
    zero = np.zeros((0, pmap.n_obs))
    return ControllerJacobian(
        u, np.zeros(0), jac, np.zeros((pmap.n_inputs, 0)), zero, np.zeros((0, 0)), "autograd"
    )


# ----------------------------------------------------------------------------- classical
def _classical_map(policy: ControllerPolicy, env: Any) -> PolicyMap:
    base = env_base(env)
    om = policy.obs_map
    if tuple(base.obs_names) != om.names:
        raise ValueError(
            f"{policy.name} was built for observations {list(om.names)}, but this env observes "
            f"{list(base.obs_names)}; build the controller with armbench.baselines.make(name, env)"
        )

    def step(o: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        u, c_next = policy.control(om.decode(o), c)
        return np.asarray(u, dtype=np.float64), np.asarray(c_next, dtype=np.float64)

    nc = policy.n_states
    return PolicyMap(
        name=policy.name,
        kind="classical",
        n_obs=len(om.names),
        n_inputs=om.n_joints,
        n_states=nc,
        decision_steps=1,
        initial_state=policy.initial_state(1)[0].astype(np.float64),
        step=step,
        fd_scale=np.ones(len(om.names) + nc),
        fd_step=FD_STEP,
        limits=lambda o, c: (),
        policy=policy,
    )


# ----------------------------------------------------------------------------- residual agents
def _residual_map(policy: ResidualPolicy, env: Any) -> PolicyMap:
    """The map of a residual agent: its base's map ``(o, c) -> (u_b, c+)`` plus the correction
    ``fraction * u_max * a(o)`` [input units], ``a`` the network's unsaturated output (the
    limits the linearisation ignores: the actuator's, the correction network's squash or clip
    and the bound, as for its parts alone)."""
    base = policy_map(policy.base, env)
    net = _learned_map(policy.agent, env)
    gain = _correction_gain(policy, env)

    def step(o: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        u, c_next = base.step(o, c)
        a, _ = net.step(o, np.zeros((o.shape[0], 0)))
        return u + a * gain, c_next

    def limits(o: FloatArray, c: FloatArray) -> tuple[str, ...]:
        return (*base.limits(o, c), *(f"correction {x}" for x in net.limits(o, c)))

    return PolicyMap(
        name=policy.name,
        kind="residual",
        n_obs=base.n_obs,
        n_inputs=base.n_inputs,
        n_states=base.n_states,
        decision_steps=1,
        initial_state=base.initial_state,
        step=step,
        fd_scale=base.fd_scale,
        fd_step=base.fd_step,
        limits=limits,
        policy=policy,
        parts=(base, net),
    )


def _correction_gain(policy: ResidualPolicy, env: Any) -> FloatArray:
    """Physical correction per unit of the network's map on ``env`` (the network's map is
    scaled as an agent's own actions would be: :func:`_learned_output_scale`)."""
    own = _learned_output_scale(policy.agent, env)
    return np.asarray(policy.fraction * policy.u_max / own, dtype=np.float64)


def _residual_jacobian(
    pmap: PolicyMap, env: Any, o: FloatArray, c: FloatArray
) -> ControllerJacobian:
    """The base's Jacobian (finite differences, exact for an affine law up to rounding) plus
    the correction's (the chain rule through the network)."""
    base, net = pmap.parts
    jb = controller_jacobian(base, env, o, c)
    jn = _analytic_jacobian(net, env, o)
    gain = _correction_gain(pmap.policy, env)
    return ControllerJacobian(
        jb.u + gain * jn.u,
        jb.c_next,
        jb.du_do + gain[:, None] * jn.du_do,
        jb.du_dc,
        jb.dc_do,
        jb.dc_dc,
        f"{jb.method} + analytic",
    )


# ----------------------------------------------------------------------------- any predict()
class _StateCodec:
    """Flatten a recurrent state (None, an ndarray or a tuple of ndarrays) to (B, k) and back."""

    def __init__(self, s1: Any, s2: Any) -> None:
        leaves1, leaves2 = self._leaves(s1), self._leaves(s2)
        self.tuple = isinstance(s1, tuple | list)
        self.axes: list[int] = []
        self.shapes: list[tuple[int, ...]] = []
        for a, b in zip(leaves1, leaves2, strict=True):
            diff = [i for i, (p, q) in enumerate(zip(a.shape, b.shape, strict=True)) if p != q]
            if a.ndim != b.ndim or len(diff) != 1:
                raise TypeError(
                    "the policy's recurrent state must be an array (or a tuple of arrays) with "
                    f"one batch axis; got shapes {a.shape} and {b.shape} for batches of 1 and 2"
                )
            self.axes.append(diff[0])
            self.shapes.append(tuple(np.delete(np.array(a.shape), diff[0]).tolist()))
        self.size = int(sum(math.prod(s) for s in self.shapes))

    @staticmethod
    def _leaves(s: Any) -> list[npt.NDArray[Any]]:
        if s is None:
            return []
        return [np.asarray(x) for x in (s if isinstance(s, tuple | list) else (s,))]

    def flatten(self, s: Any, b: int) -> FloatArray:
        parts = [
            np.moveaxis(leaf, ax, 0).reshape(b, -1)
            for leaf, ax in zip(self._leaves(s), self.axes, strict=True)
        ]
        return np.concatenate(parts, axis=1).astype(np.float64) if parts else np.zeros((b, 0))

    def unflatten(self, c: FloatArray) -> Any:
        if not self.shapes:
            return None
        b, out, k = c.shape[0], [], 0
        for shape, ax in zip(self.shapes, self.axes, strict=True):
            size = math.prod(shape)
            out.append(np.moveaxis(c[:, k : k + size].reshape(b, *shape), 0, ax))
            k += size
        return tuple(out) if self.tuple else out[0]


def _predict_map(policy: Any, env: Any) -> PolicyMap:
    base = env_base(env)
    d = len(base.obs_names)
    scale = env_input_scale(env)
    o0 = np.zeros((1, d))
    _, s1 = policy.predict(o0, state=None, episode_start=np.ones(1, bool), deterministic=True)
    _, s2 = policy.predict(
        np.zeros((2, d)), state=None, episode_start=np.ones(2, bool), deterministic=True
    )
    codec = _StateCodec(s1, s2)

    def step(o: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
        b = o.shape[0]
        a, s = policy.predict(
            o, state=codec.unflatten(c), episode_start=np.zeros(b, bool), deterministic=True
        )
        u = np.asarray(a, dtype=np.float64).reshape(b, -1) * scale
        return u, codec.flatten(s, b)

    return PolicyMap(
        name=str(getattr(policy, "name", type(policy).__name__)),
        kind="predict",
        n_obs=d,
        n_inputs=scale.size,
        n_states=codec.size,
        decision_steps=1,
        initial_state=codec.flatten(s1, 1)[0],
        step=step,
        fd_scale=np.ones(d + codec.size),
        fd_step=FD_STEP_FLOAT32,
        limits=lambda o, c: (),
        policy=policy,
    )


def policy_map(policy: Any, env: Any) -> PolicyMap:
    """The policy's ``(o, c) -> (u, c+)`` map on ``env`` (see the module docstring).

    Raises
    ------
    TypeError
        ``env`` is not an armbench env, or ``policy`` has no SB3 ``predict``.
    ValueError
        The policy was built for another observation layout.
    """
    env_base(env)
    if type(policy) is ResidualPolicy:
        return _residual_map(policy, env)
    if isinstance(policy, RatePolicy):  # its previous input is a state: the generic map
        return _predict_map(policy, env)
    if isinstance(policy, LearnedPolicy):
        return _learned_map(policy, env)
    if isinstance(policy, ControllerPolicy):
        return _classical_map(policy, env)
    if not isinstance(policy, Policy):
        raise TypeError(
            f"{type(policy).__name__} has no predict(observation, state, episode_start, "
            "deterministic); pass an armbench controller, a loaded agent or an SB3 model"
        )
    return _predict_map(policy, env)


# ----------------------------------------------------------------------------- Jacobians
def finite_difference_jacobian(pmap: PolicyMap, o: FloatArray, c: FloatArray) -> ControllerJacobian:
    """Central differences of the map at ``(o, c)``, all perturbed points in one batched call.

    Step ``fd_step * fd_scale_i`` on input ``i`` (input units); exact for affine maps up to
    rounding, ``O(step^2)`` otherwise.
    """
    o = np.asarray(o, dtype=np.float64).reshape(pmap.n_obs)
    c = np.asarray(c, dtype=np.float64).reshape(pmap.n_states)
    v = np.concatenate([o, c])
    m = v.size
    h = pmap.fd_step * pmap.fd_scale
    pts = np.tile(v, (2 * m + 1, 1))
    idx = np.arange(m)
    pts[2 * idx, idx] += h
    pts[2 * idx + 1, idx] -= h
    u, cn = pmap.step(pts[:, : pmap.n_obs], pts[:, pmap.n_obs :])
    out = np.hstack([u, cn])
    jac = ((out[0 : 2 * m : 2] - out[1 : 2 * m : 2]) / (2.0 * h)[:, None]).T
    nu, d = pmap.n_inputs, pmap.n_obs
    return ControllerJacobian(
        u=u[-1],
        c_next=cn[-1],
        du_do=jac[:nu, :d],
        du_dc=jac[:nu, d:],
        dc_do=jac[nu:, :d],
        dc_dc=jac[nu:, d:],
        method="finite-difference",
    )


def controller_jacobian(
    pmap: PolicyMap,
    env: Any,
    o: npt.ArrayLike,
    c: npt.ArrayLike | None = None,
    method: JacobianMethod = "auto",
) -> ControllerJacobian:
    """Jacobians of the policy map at observation ``o`` and internal state ``c``.

    Parameters
    ----------
    pmap : PolicyMap
        From :func:`policy_map`.
    env : gymnasium.Env
        The armbench env the map was built for (its action convention).
    o : array_like, shape (n_obs,)
        Observation (env units).
    c : array_like, shape (n_states,), optional
        Internal state (default: the map's initial state).
    method : {"auto", "analytic", "autograd", "finite-difference"}
        ``"analytic"`` (the chain rule through the network in numpy) and ``"autograd"``
        (torch) for learned policies only, ``"finite-difference"`` for any policy; ``"auto"``
        takes the chain rule for a learned policy, finite differences otherwise, and for a
        residual agent its base's finite differences plus its network's chain rule
        (``"analytic"`` too).

    Raises
    ------
    ValueError
        Unknown method, or a network's method asked for a policy that is not a learned agent.
    """
    if method not in ("auto", "analytic", "autograd", "finite-difference"):
        raise ValueError(
            f"method must be 'auto', 'analytic', 'autograd' or 'finite-difference', got {method!r}"
        )
    ov = np.asarray(o, dtype=np.float64).reshape(pmap.n_obs)
    cv = pmap.initial_state if c is None else np.asarray(c, dtype=np.float64)
    if pmap.kind == "residual" and method in ("auto", "analytic"):
        return _residual_jacobian(pmap, env, ov, cv)
    if method in ("analytic", "autograd") and pmap.kind != "learned":
        raise ValueError(
            f"{method} needs a learned agent's network; {pmap.name} is a {pmap.kind} policy: "
            "use method='finite-difference'"
        )
    if method == "auto":
        method = "analytic" if pmap.kind == "learned" else "finite-difference"
    if method == "analytic":
        return _analytic_jacobian(pmap, env, ov)
    if method == "autograd":
        return _autograd_jacobian(pmap, env, ov)
    return finite_difference_jacobian(pmap, ov, cv)


__all__ = [
    "ControllerJacobian",
    "PolicyMap",
    "controller_jacobian",
    "env_input_scale",
    "finite_difference_jacobian",
    "policy_map",
    "torch_actor",
]
