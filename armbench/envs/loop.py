"""Compiled closed loops: a batch of envs and a controller affine in the observation, stepped
together for a whole episode without Python between the steps.

The controller, in observation coordinates (``o`` the observation as float64, ``x`` its state):

.. math::

    u_k = u_0 + C x_k + D o_k, \\qquad
    x_{k+1} = A x_k + B o_k + x_{off} + L (\\operatorname{sat}(u_k) - u_k),

with the state entries flagged in ``freeze`` held at ``x_k`` on the steps where any input
saturates (conditional integration), and ``x_0 = E o_0``. Every discrete LTI controller and the
servo LQR of :mod:`armbench.baselines` have this form (their ``affine_law()``).

:func:`run_law_episodes` does exactly what the evaluator's Python loop
(:mod:`armbench.evaluate.run.episodes`) does with that controller's ``predict``, with a
model-based law's and with a residual agent's (a law plus a correction network): observations
delayed by ``delay`` steps, actions saturated at the controller's limits and cast to float32,
rows whose episode ended parked with a zero input, a row whose controller output or state stops
being finite stopped there (what the seed-by-seed re-run of the Python loop records), and a
non-finite action (a controller output that is finite but overflows the float32 action or its
scale) an error (``ValueError``), as ``env.step`` raises on one. The plant step is
:func:`armbench.envs.stepper.step_batch`, the same compiled kernel the envs run.

The same loop runs a feed-forward policy network (the learned agents) alone: observation
normalisation, the layers, the squashing, the action hold of an action repeat and the rate
action, all in :func:`mlp_actions`, which the agents' ``predict`` calls too, so both loops
compute the very same actions. It is the one compiled episode loop; the Python loop of
:mod:`armbench.evaluate.run.episodes` runs every other controller and is its reference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from armbench.envs import kernels as K
from armbench.envs.kernels import jit_inline, jit_kernel
from armbench.envs.params import KIND_TWO_LINK, S_J, S_KM
from armbench.envs.stepper import step_batch, true_tracking


@jit_kernel
def _saturates(u, u_sat):
    """True where the saturated input differs from the command (the policies' test)."""
    return abs(u - u_sat) > 1e-12 * max(1.0, abs(u_sat))


@jit_inline
def _require_finite_actions(u_cmd, step):
    """The action contract of ``env.step`` (:func:`armbench.envs.core.checked_actions`): a
    non-finite input is an error (``ValueError``), never simulated or scored."""
    rows, n = u_cmd.shape
    for i in range(rows):
        for q in range(n):
            if not math.isfinite(u_cmd[i, q]):
                raise ValueError(
                    "the action of row "
                    + str(i)
                    + " at step "
                    + str(step)
                    + " is not finite (NaN/inf); actions must be finite actuator inputs "
                    "(env.step rejects NaN/inf): check the controller's or agent's scales "
                    "(u_max, normalisation)"
                )


#: layer kinds of a packed network (:func:`mlp_actions`)
LAYER_LINEAR = 0
LAYER_TANH = 1
LAYER_RELU = 2
LAYER_HARDTANH = 3
#: output maps of a packed network
SQUASH_CLIP = 0
SQUASH_TANH = 1
SQUASH_NONE = 2


@jit_kernel
def mlp_actions(x, net):
    """Deterministic actions in ``[-1, 1]`` of a packed actor for a batch ``x`` (B, d).

    ``net = (kinds (L,), w_flat, w_off (L,), w_shape (L, 2), b_flat, b_off (L,), low (L,),
    high (L,), mean (d,), std (d,), clip, normalise, squash)``: layer ``l`` of kind
    ``LAYER_LINEAR`` is ``h @ W.T + b`` with ``W = w_flat[w_off[l]:...].reshape(w_shape[l])``;
    the observation is normalised as ``clip((x - mean) / std, -clip, clip)`` when ``normalise``;
    the output is squashed by ``tanh`` (``squash = SQUASH_TANH``), clipped to ``[-1, 1]``
    (``SQUASH_CLIP``) or left as it is (``SQUASH_NONE``: the network alone).
    """
    kinds, w_flat, w_off, w_shape, b_flat, b_off, low, high, mean, std, clip, norm, squash = net
    h = x.copy()
    if norm:
        h = np.minimum(np.maximum((h - mean) / std, -clip), clip)
    for layer in range(kinds.size):
        kind = kinds[layer]
        if kind == LAYER_LINEAR:
            rows, cols = w_shape[layer, 0], w_shape[layer, 1]
            w = w_flat[w_off[layer] : w_off[layer] + rows * cols].reshape((rows, cols))
            h = np.dot(h, w.T) + b_flat[b_off[layer] : b_off[layer] + rows]
        elif kind == LAYER_TANH:
            h = np.tanh(h)
        elif kind == LAYER_RELU:
            h = np.maximum(h, 0.0)
        elif kind == LAYER_HARDTANH:
            h = np.minimum(np.maximum(h, low[layer]), high[layer])
    if squash == SQUASH_TANH:
        return np.tanh(h)
    if squash == SQUASH_CLIP:
        return np.minimum(np.maximum(h, -1.0), 1.0)
    return h


@jit_kernel
def _advance(k, kernel_args, slot, hist, alive, ys, rs, us, length, lost, cost):
    """Step the plant with ``u_cmd``, record row ``k`` of ``ys``/``rs``/``us``, book the live
    rows' costs and ends, store the new observation in ``hist[slot]``; the live rows of the
    step."""
    (
        kind,
        x,
        u_cmd,
        u_applied,
        _d_applied,
        params,
        _umax,
        dt,
        _substeps,
        steps,
        keys,
        ref_kind,
        ref_par,
        _dist_par,
        _dist_state,
        _integ,
        _cfg_f,
        _cfg_i,
        obs,
        reward,
        status,
    ) = kernel_args
    step_batch(*kernel_args)
    rows, n = u_cmd.shape
    true_tracking(kind, x, params, steps, dt, keys, ref_kind, ref_par, rs[k], ys[k])
    live = 0
    for i in range(rows):
        for q in range(n):
            us[k, i, q] = u_applied[i, q]
        if alive[i]:
            live += 1
            cost[i] -= reward[i]
            if status[i] != K.STATUS_OK:
                length[i] = k + 1
                lost[i] = True
                alive[i] = False
        hist[slot, i] = obs[i]
    return live


@jit_kernel
def _history(obs, delay):
    """The delay line: ``delay + 1`` copies of the first observation."""
    hist = np.empty((delay + 1, obs.shape[0], obs.shape[1]), dtype=np.float32)
    for s in range(delay + 1):
        hist[s] = obs
    return hist


@jit_inline
def _affine_row(law, freeze, o, x, start, u_sat, x_next):  # noqa: C901 (one compiled step)
    """One step of an affine law for one row (the one arithmetic of :func:`affine_step` and
    :func:`run_law_episodes`): writes ``u_sat`` and ``x_next``; False if the unsaturated
    input or the next state is not finite (``x_next`` is then undefined).

    ``u = u0 + (C x) + (D o)`` and ``x+ = ((A x) + (B o)) + x_off``, each product summed from
    zero in index order; with ``start`` the state is ``E o`` instead of ``x``.
    """
    a, b, c, d, u0, e, aw, umax, _, x_off = law
    nx, dim = b.shape
    n = u0.shape[0]
    xs = np.empty(nx)
    for p in range(nx):
        if start:
            acc = 0.0
            for j in range(dim):
                acc += e[p, j] * o[j]
            xs[p] = acc
        else:
            xs[p] = x[p]
    finite = True
    u = np.empty(n)
    for q in range(n):
        s1 = 0.0
        for p in range(nx):
            s1 += c[q, p] * xs[p]
        s2 = 0.0
        for j in range(dim):
            s2 += d[q, j] * o[j]
        u[q] = (u0[q] + s1) + s2
        finite = finite and math.isfinite(u[q])
    for p in range(nx):
        s1 = 0.0
        for m in range(nx):
            s1 += a[p, m] * xs[m]
        s2 = 0.0
        for j in range(dim):
            s2 += b[p, j] * o[j]
        x_next[p] = (s1 + s2) + x_off[p]
        finite = finite and math.isfinite(x_next[p])
    if not finite:
        return False
    saturated = False
    for q in range(n):
        u_sat[q] = min(umax[q], max(-umax[q], u[q]))
        saturated = saturated or _saturates(u[q], u_sat[q])
    for p in range(nx):
        if saturated and freeze[p]:
            x_next[p] = xs[p]
        s1 = 0.0
        for q in range(n):
            s1 += aw[p, q] * (u_sat[q] - u[q])
        x_next[p] = x_next[p] + s1
    return True


@jit_kernel
def affine_step(law, freeze, o, x, start, u_sat, x_next):
    """One step of an affine law for a batch: ``o`` (B, d) float64 observations, ``x`` (B, nx)
    states, ``start`` (B,) episode starts; writes ``u_sat`` (B, n) and ``x_next`` (B, nx).
    Returns the rows whose input or state stopped being finite (B,) bool."""
    bad = np.zeros(o.shape[0], dtype=np.bool_)
    for i in range(o.shape[0]):
        bad[i] = not _affine_row(law, freeze, o[i], x[i], start[i], u_sat[i], x_next[i])
    return bad


#: kinds of a model-based law (:func:`model_step`)
LAW_PID = 0
LAW_COMPUTED_TORQUE = 1
#: ``ints`` of a model-based law: its kind, the plant kind, measured velocity, gravity
#: compensation, then the observation columns of r, e, v, rd, rdd (two per block, -1 absent)
MODEL_INTS = 4 + 5 * 2


@jit_inline
def _model_row(law, o, x, start, u_sat, x_next):  # noqa: C901 (one compiled step)
    """One step of a model-based law for one row (PD/PID with gravity compensation, or
    computed torque), in the arithmetic of :func:`model_step`: writes ``u_sat`` and
    ``x_next``; False if the input or the next state is not finite.

    ``law = (ints, floats, p, kp, kd, ki, umax)``: ``ints`` as :data:`MODEL_INTS` describes,
    ``floats = [output gain, dt, velocity filter coefficient]``, ``p`` the plant model's lumped
    coefficients, the per-joint gains (``kd`` is ``Kv`` for computed torque) and the limits.
    PID state: ``[z (n), q_prev (n), v_est (n), started]`` (zeros at an episode's start).
    """
    ints, floats, p, kp, kd, ki, umax = law
    n = kp.shape[0]
    g, dt, alpha = floats[0], floats[1], floats[2]
    q = np.zeros(2)
    qd = np.zeros(2)
    e = np.zeros(2)
    rd = np.zeros(2)
    rdd = np.zeros(2)
    for j in range(n):
        q[j] = (o[ints[4 + j]] - o[ints[6 + j]]) / g
        e[j] = o[ints[6 + j]] / g
        if ints[2]:
            qd[j] = o[ints[8 + j]] / g
        if ints[10 + j] >= 0:
            rd[j] = o[ints[10 + j]] / g
        if ints[12 + j] >= 0:
            rdd[j] = o[ints[12 + j]] / g
    u = np.zeros(2)
    two = ints[1] == KIND_TWO_LINK
    if two:
        m11, m12, m22 = K.mass_two_link(np.cos(q[1]), p)
        km = 1.0
    else:
        m11, m12, m22 = p[S_J], 0.0, 0.0
        km = p[S_KM]
    finite = True
    if ints[0] == LAW_PID:
        nx = x.shape[0]
        xs = np.zeros(nx)
        if not start:
            for i in range(nx):
                xs[i] = x[i]
        started = xs[3 * n] > 0.5
        for j in range(n):
            if ints[2]:
                v = qd[j]
                v_state = xs[2 * n + j]
            else:
                raw = (q[j] - xs[n + j]) / dt if started else 0.0
                v = xs[2 * n + j] + alpha * (raw - xs[2 * n + j])
                v_state = v
            u[j] = kp[j] * e[j] + kd[j] * (rd[j] - v) + ki[j] * xs[j]
            x_next[j] = xs[j] + dt * e[j]
            x_next[n + j] = q[j]
            x_next[2 * n + j] = v_state
        x_next[3 * n] = 1.0
        if ints[3]:  # gravity compensation: the input that holds the plant at rest at q
            a1, a2 = K.accel(ints[1], q[0], q[1], 0.0, 0.0, 0.0, 0.0, p)
            u[0] = u[0] + -(m11 * a1 + m12 * a2) / km
            if two:
                u[1] = u[1] + -(m12 * a1 + m22 * a2) / km
        for j in range(n):
            finite = finite and math.isfinite(u[j])
        for i in range(nx):
            finite = finite and math.isfinite(x_next[i])
        if not finite:
            return False
        for j in range(n):
            u_sat[j] = min(umax[j], max(-umax[j], u[j]))
            if _saturates(u[j], u_sat[j]):
                x_next[j] = xs[j]  # conditional integration, per joint
        return True
    a = np.zeros(2)
    for j in range(n):
        a[j] = rdd[j] + kd[j] * (rd[j] - qd[j]) + kp[j] * e[j]
    b1, b2 = K.accel(ints[1], q[0], q[1], qd[0], qd[1], 0.0, 0.0, p)
    u[0] = (m11 * (a[0] - b1) + m12 * (a[1] - b2)) / km
    if two:
        u[1] = (m12 * (a[0] - b1) + m22 * (a[1] - b2)) / km
    for j in range(n):
        finite = finite and math.isfinite(u[j])
        u_sat[j] = min(umax[j], max(-umax[j], u[j]))
    return finite


@jit_kernel
def model_step(law, o, x, start, u_sat, x_next):
    """:func:`affine_step` for a model-based law (:func:`_model_row`)."""
    bad = np.zeros(o.shape[0], dtype=np.bool_)
    for i in range(o.shape[0]):
        bad[i] = not _model_row(law, o[i], x[i], start[i], u_sat[i], x_next[i])
    return bad


@jit_kernel
def run_law_episodes(  # noqa: C901 (one compiled loop)
    kernel_args,
    act_scale,
    has_law,
    is_model,
    affine,
    freeze,
    model,
    nx,
    divisor,
    limit,
    net,
    fraction,
    repeat,
    rate_step,
    delay,
    horizon,
    ys,
    rs,
    us,
    length,
    lost,
    ctrl_div,
    cost,
):
    """Run every row for up to ``horizon`` steps under a compiled control law, a packed policy
    network, or both (a residual agent); returns the controller steps of live rows.

    The law (``has_law``) is ``affine`` with ``freeze`` (``is_model`` False;
    :func:`affine_step`) or the model-based ``model`` with ``nx`` states (``is_model`` True;
    :func:`model_step`); the unused one is :func:`empty_affine_law` or
    :func:`empty_model_law`. Its action is ``b = float32(sat(u) / divisor)``. The network
    ``net`` (:func:`mlp_actions`; :func:`empty_network` when ``fraction`` is 0: none) runs on
    the whole batch of last seen observations (rows whose episode ended keep their last one,
    as in the Python loop) every ``repeat``-th step, its action ``a`` held until the next
    decision (no forward pass in between). The input sent, times ``act_scale``, is

    - a law alone (``fraction`` 0): ``b``;
    - a network alone (``has_law`` False): ``float32(a * limit)``, ``limit`` the network's
      output scale (ones for an env with normalised actions, else ``u_max``);
    - a residual agent: ``float32(clip(b + fraction * limit * a, -limit, limit))`` with
      ``limit = u_max / divisor`` the actuator limit in action units (``repeat`` 1): with
      ``a = 0`` exactly the law's input.

    With a non-empty ``rate_step`` (n,) the network has the rate action
    (:class:`armbench.agents.rate.RateAction`, ``repeat`` 1): it reads the observation followed
    by its previous normalised input ``u`` (zero at the start), and ``a`` becomes the input
    ``clip(u + clip(a, -1, 1) * rate_step, -1, 1)``, as ``RatePolicy.predict`` computes it.

    Parameters
    ----------
    kernel_args : tuple
        The arguments of :func:`~armbench.envs.stepper.step_batch` after the reset
        (:meth:`armbench.envs.core.ArmSimulator.kernel_arguments`; the arrays are written in
        place): ``(kind, x, u_cmd, u_applied, d_applied, params, umax, dt, substeps, steps,
        keys, ref_kind, ref_par, dist_par, dist_state, integ, cfg_f, cfg_i, obs, reward,
        status)``, ``dt`` the control period [s] and ``substeps`` the RK4 substeps per period.
    act_scale : (n,) float64
        The env's action scale (its ``u_max`` for normalised actions, else ones).
    affine : tuple
        ``(A (nx, nx), B (nx, d), C (n, nx), D (n, d), u0 (n), E (nx, d), L (nx, n),
        u_max (n), action_divisor (n), x_off (nx))``: the controller and its input limits
        [input units].
    freeze : (nx,) bool
        The affine law's state entries held while an input saturates.
    divisor : (n,) float64
        What turns the law's input into its action (``u_max`` for normalised actions).
    delay : int
        Observation delay [steps].
    horizon : int
        Steps per episode.
    ys, rs, us : (horizon, N, n) float64
        Written: noise-free output, exact reference and applied input after each step.
    length : (N,) int64
        Written: steps of each row's episode (``horizon`` when it ran to the end).
    lost, ctrl_div : (N,) bool
        Written: the plant left its safe region or went non-finite; the controller diverged.
    cost : (N,) float64
        Written: minus the sum of the rewards of each row's live steps.
    """
    u_cmd = kernel_args[2]
    obs = kernel_args[18]
    rows, n = u_cmd.shape
    d = obs.shape[1]
    learned = fraction != 0.0
    rate = rate_step.size > 0
    hist = _history(obs, delay)
    alive = np.ones(rows, dtype=np.bool_)
    width = nx if is_model else affine[0].shape[0]
    xc = np.zeros((rows, width))
    xn = np.zeros(width)
    u_sat = np.zeros(n)
    o = np.zeros(d)
    seen = np.zeros((rows, d + n if rate else d))
    a = np.zeros((rows, n))
    held = np.zeros((rows, n))
    total = 0
    for k in range(horizon):
        slot = k % (delay + 1)
        for i in range(rows):
            if alive[i]:
                for j in range(d):
                    seen[i, j] = np.float64(hist[slot, i, j])
        decide = k % repeat == 0
        if learned and (rate or decide):
            a = mlp_actions(seen, net)
        for i in range(rows):
            for q in range(n):
                u_cmd[i, q] = 0.0  # parked unless alive
                if rate:
                    move = min(max(a[i, q], -1.0), 1.0) * rate_step[q]
                    held[i, q] = min(max(seen[i, d + q] + move, -1.0), 1.0)
                    seen[i, d + q] = held[i, q]
                elif learned and decide:
                    held[i, q] = a[i, q]
            if not alive[i]:
                continue
            if has_law:
                for j in range(d):
                    o[j] = seen[i, j]
                if is_model:
                    ok = _model_row(model, o, xc[i], k == 0, u_sat, xn)
                else:
                    ok = _affine_row(affine, freeze, o, xc[i], k == 0, u_sat, xn)
                if not ok:
                    ctrl_div[i] = True  # the controller diverged: it stops before this step
                    length[i] = k
                    alive[i] = False
                    continue
                xc[i] = xn
            for q in range(n):
                if not has_law:
                    b = np.float64(np.float32(held[i, q] * limit[q]))
                else:
                    b = np.float64(np.float32(u_sat[q] / divisor[q]))
                    if learned:
                        v = b + fraction * limit[q] * held[i, q]
                        b = np.float64(np.float32(min(max(v, -limit[q]), limit[q])))
                u_cmd[i, q] = b * act_scale[q]
        _require_finite_actions(u_cmd, k)
        total += _advance(k, kernel_args, slot, hist, alive, ys, rs, us, length, lost, cost)
        if not alive.any():
            break
    return total


def empty_affine_law() -> tuple[np.ndarray, ...]:
    """A placeholder affine law for :func:`run_law_episodes` with a model-based law (never
    evaluated: it only gives the argument its type)."""
    m, v = np.zeros((0, 0)), np.zeros(0)
    return (m, m, m, m, v, m, m, v, v, v)


def empty_model_law() -> tuple[np.ndarray, ...]:
    """A placeholder model-based law for :func:`run_law_episodes` with an affine law."""
    v = np.zeros(0)
    return (np.zeros(0, dtype=np.int64), v, v, v, v, v, v)


def empty_network() -> tuple[Any, ...]:
    """A placeholder packed network for :func:`run_law_episodes` without a correction
    (``fraction`` 0: never evaluated), of the types ``pack_network`` gives."""
    ints, floats = np.zeros(0, dtype=np.int64), np.zeros(0)
    return (ints, floats, ints, np.zeros((0, 2), dtype=np.int64), floats, ints, floats, floats,
            floats, floats, math.inf, False, 0)  # fmt: skip
