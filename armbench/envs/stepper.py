"""The compiled environment step: saturation, disturbance, RK4 substeps, sensing, reward.

The reward is minus the task cost (``reward="cost"``, the ``-v0`` ids) or minus the step of the
benchmark score (``reward="score"``, the ``-v1`` ids; definition in :mod:`armbench.envs.tasks`,
the numpy reference is :func:`armbench.evaluate.spec.metrics.episode_score`).

One kernel advances a batch of environments; the single env calls it with N = 1, the native vector
env with N = 4096. Per-env arrays have a leading batch axis; ``cfg_f``/``cfg_i`` are shared
configuration vectors whose layout is defined in :mod:`armbench.envs.kernels`.
"""

from __future__ import annotations

import math
import types
from typing import Any

import numba as nb
import numpy as np

from armbench.envs import kernels as K
from armbench.envs.kernels import jit_inline, jit_kernel, jit_parallel


@jit_kernel
def check_actions(u_cmd):
    """Index of the first environment whose action has a NaN/inf entry, or -1."""
    for i in range(u_cmd.shape[0]):
        for j in range(u_cmd.shape[1]):
            if not math.isfinite(u_cmd[i, j]):
                return i
    return -1


#: The largest float32, which an overflowing observation entry is clamped to.
FLOAT32_MAX = 3.4028234663852886e38


@jit_inline
def clamp_row(obs, i):
    """Replace the non-finite entries of row ``i`` of ``obs``: +-inf by +-:data:`FLOAT32_MAX`,
    NaN by 0 (the step is flagged ``STATUS_NONFINITE``; its observation stays finite)."""
    for k in range(obs.shape[1]):
        v = obs[i, k]
        if math.isnan(v):
            obs[i, k] = 0.0
        elif math.isinf(v):
            obs[i, k] = FLOAT32_MAX if v > 0 else -FLOAT32_MAX


@jit_inline
def row_finite(obs, i):
    """True if every entry of row ``i`` of ``obs`` is finite (after its float32 cast)."""
    for k in range(obs.shape[1]):  # noqa: SIM110 (numba compiles loops, not generators)
        if not math.isfinite(obs[i, k]):
            return False
    return True


@jit_inline
def _measure(i, j, gain, x, t, counter, key, ref_kind, ref_par, dist_par, cfg_f, angle_mode):
    """Joint ``j`` of row ``i``: measured output, velocity noise, reference and true error.

    The sensor noise's standard deviations are the task's (``cfg_f``) times the row's episode
    factor ``dist_par[i, j, D_SENSOR_SCALE]`` (1 unless the noise is randomised)."""
    y_true = gain * x[i, j]
    y = y_true
    w_vel = 0.0
    scale = dist_par[i, j, K.D_SENSOR_SCALE]
    pos_std = cfg_f[K.CF_POS_STD + j] * scale
    vel_std = cfg_f[K.CF_VEL_STD + j] * scale
    if pos_std > 0.0 or vel_std > 0.0:
        w_pos, w_vel = K.normal_pair(key, counter * K.STREAMS_PER_STEP + K.STREAM_SENSOR + j)
        y += pos_std * w_pos
        w_vel *= vel_std
    quantum = cfg_f[K.CF_QUANTUM]
    if quantum > 0.0:
        y = quantum * np.floor(y / quantum + 0.5)  # a float: math.floor is int64 in numba
    r, rd, rdd = K.reference(ref_kind[i, j], ref_par, i, t, key, j)
    e_true = r - y_true
    if angle_mode != 0:
        e_true = K.wrap(e_true)
    return y, w_vel, r, rd, rdd, e_true


@jit_inline
def _write_joint(i, j, n, y, yd, r, rd, rdd, accumulate, dt, integ, cfg_f, cfg_i, obs):
    """Write joint ``j``'s entries of row ``i`` at their places in the observation layout."""
    angle_mode = cfg_i[K.CI_ANGLE_MODE]
    if angle_mode == 2:
        obs[i, 2 * j] = math.sin(y)
        obs[i, 2 * j + 1] = math.cos(y)
        k = 2 * n
    else:
        obs[i, j] = K.wrap(y) if angle_mode == 1 else y
        k = n
    if cfg_i[K.CI_VELOCITY] == 1:
        obs[i, k + j] = yd
        k += n
    obs[i, k + j] = r
    k += n
    nd = cfg_i[K.CI_REF_DERIVS]
    if nd >= 1:
        obs[i, k + j] = rd
        k += n
    if nd >= 2:
        obs[i, k + j] = rdd
        k += n
    e = r - y
    if angle_mode != 0:
        e = K.wrap(e)
    obs[i, k + j] = e
    k += n
    if accumulate:
        clip = cfg_f[K.CF_INTEG_CLIP]
        integ[i, j] = min(clip, max(-clip, integ[i, j] + e * dt))
    if cfg_i[K.CI_INTEGRAL] == 1:
        obs[i, k + j] = integ[i, j]


@jit_inline
def observe(
    i,
    kind,
    x,
    params,
    t,
    counter,
    keys,
    ref_kind,
    ref_par,
    dist_par,
    integ,
    dt,
    accumulate,
    cfg_f,
    cfg_i,
    obs,
):
    """Write row ``i``'s observation at time ``t``; return the true tracking errors (e1, e2).

    Per-joint values stay in registers (no scratch arrays, which numba must assume may alias).
    """
    n = x.shape[1] // 2
    key = keys[i]
    angle_mode = cfg_i[K.CI_ANGLE_MODE]
    gain = params[i, 6] if kind != 0 else 1.0
    y, wv, r, rd, rdd, e0 = _measure(
        i, 0, gain, x, t, counter, key, ref_kind, ref_par, dist_par, cfg_f, angle_mode
    )
    _write_joint(
        i, 0, n, y, gain * x[i, n] + wv, r, rd, rdd, accumulate, dt, integ, cfg_f, cfg_i, obs
    )
    e1 = 0.0
    if n == 2:
        y, wv, r, rd, rdd, e1 = _measure(
            i, 1, gain, x, t, counter, key, ref_kind, ref_par, dist_par, cfg_f, angle_mode
        )
        _write_joint(
            i, 1, n, y, gain * x[i, 3] + wv, r, rd, rdd, accumulate, dt, integ, cfg_f, cfg_i, obs
        )
    return e0, e1


@jit_inline
def step_row(  # noqa: C901 (one compiled step: splitting it costs speed)
    i,
    kind,
    x,
    u_cmd,
    u_applied,
    d_applied,
    params,
    umax,
    dt,
    substeps,
    steps,
    keys,
    ref_kind,
    ref_par,
    dist_par,
    dist_state,
    integ,
    cfg_f,
    cfg_i,
    obs,
    reward,
    status,
):
    """Advance environment ``i`` by one control period ``dt`` [s] (arguments as
    :func:`step_batch`'s): the one place of a row's step, so that the serial and the threaded
    kernel compute every row with the same scalar code (bit-identical results by construction:
    a row reads and writes only its own entries, nothing is reduced across rows)."""
    n = x.shape[1] // 2
    h = dt / substeps
    score = cfg_i[K.CI_REWARD] == 1
    t = steps[i] * dt
    key = keys[i]
    # band-limited noise: exact discretisation of a first-order (Ornstein-Uhlenbeck) filter
    for j in range(n):
        std = dist_par[i, j, K.D_NOISE_STD]
        if std > 0.0:
            a = math.exp(-dist_par[i, j, K.D_NOISE_BANDWIDTH] * dt)
            stream = steps[i] * K.STREAMS_PER_STEP + K.STREAM_DISTURBANCE + j
            w = K.normal(key, stream)
            dist_state[i, j] = a * dist_state[i, j] + std * math.sqrt(1.0 - a * a) * w
    # inputs and disturbances stay in scalars until the end (arrays may alias)
    u1 = min(umax[0], max(-umax[0], u_cmd[i, 0]))
    effort = (u1 / umax[0]) ** 2
    u2 = 0.0
    if n == 2:
        u2 = min(umax[1], max(-umax[1], u_cmd[i, 1]))
        effort += (u2 / umax[1]) ** 2
    # the score's rate term: u_applied still holds the previous step's input (none at k = 0)
    rate = 0.0
    if score and steps[i] > 0:
        rate = abs(u1 - u_applied[i, 0]) / cfg_f[K.CF_RATE_SCALE]
        if n == 2:
            rate += abs(u2 - u_applied[i, 1]) / cfg_f[K.CF_RATE_SCALE + 1]
        rate /= dt
    w1 = dist_state[i, 0]
    w2 = dist_state[i, 1] if n == 2 else 0.0
    q1 = x[i, 0]
    qd1 = x[i, n]
    q2 = x[i, 1] if n == 2 else 0.0
    qd2 = x[i, 3] if n == 2 else 0.0
    p = params[i]
    d1 = K.disturbance(dist_par, i, 0, t, w1)
    d2 = K.disturbance(dist_par, i, 1, t, w2) if n == 2 else 0.0
    d1_start = d1
    d2_start = d2
    for s in range(substeps):
        if s > 0:
            ts = t + s * h
            d1 = K.disturbance(dist_par, i, 0, ts, w1)
            d2 = K.disturbance(dist_par, i, 1, ts, w2) if n == 2 else 0.0
        q1, q2, qd1, qd2 = K.rk4(kind, q1, q2, qd1, qd2, u1 + d1, u2 + d2, p, h)
    u_applied[i, 0] = u1
    d_applied[i, 0] = d1_start
    if n == 2:
        u_applied[i, 1] = u2
        d_applied[i, 1] = d2_start
    st = K.STATUS_OK
    if not (math.isfinite(q1) and math.isfinite(q2) and math.isfinite(qd1) and math.isfinite(qd2)):
        st = K.STATUS_NONFINITE  # keep the last finite state
    else:
        x[i, 0] = q1
        x[i, n] = qd1
        if n == 2:
            x[i, 1] = q2
            x[i, 3] = qd2
        for j in range(n):
            if (
                x[i, j] < cfg_f[K.CF_Q_LO + j]
                or x[i, j] > cfg_f[K.CF_Q_HI + j]
                or abs(x[i, n + j]) > cfg_f[K.CF_QD_MAX + j]
            ):
                st = K.STATUS_UNSAFE
    status[i] = st
    steps[i] += 1
    e0, e1 = observe(
        i,
        kind,
        x,
        params,
        steps[i] * dt,
        steps[i],
        keys,
        ref_kind,
        ref_par,
        dist_par,
        integ,
        dt,
        True,
        cfg_f,
        cfg_i,
        obs,
    )
    if st != K.STATUS_NONFINITE and not row_finite(obs, i):
        st = K.STATUS_NONFINITE  # a finite state whose observation overflows float32
        status[i] = st
        clamp_row(obs, i)  # flagged, and no inf/NaN leaves the step
    if score:  # the benchmark score's step c_k (armbench.envs.tasks)
        cost = effort + rate + (e0 / cfg_f[K.CF_SCORE_BAND]) ** 2
        if n == 2:
            cost += (e1 / cfg_f[K.CF_SCORE_BAND + 1]) ** 2
        if st != K.STATUS_OK:  # charged as if it stayed there for the remaining steps
            cost += cost * max(0, cfg_i[K.CI_HORIZON] - steps[i])
    else:  # the task cost
        cost = cfg_f[K.CF_EFFORT_W] * effort + (e0 / cfg_f[K.CF_ERR_SCALE]) ** 2
        if n == 2:
            cost += (e1 / cfg_f[K.CF_ERR_SCALE + 1]) ** 2
    if st != K.STATUS_OK:
        cost += cfg_f[K.CF_TERM_COST]
    bonus = cfg_f[K.CF_BONUS]
    if bonus > 0.0:  # optional shaping: a bonus inside a tolerance band around zero error
        g = math.exp(-((e0 / cfg_f[K.CF_BONUS_BAND]) ** 2))
        if n == 2:
            g = 0.5 * (g + math.exp(-((e1 / cfg_f[K.CF_BONUS_BAND + 1]) ** 2)))
        cost -= bonus * g
    if not math.isfinite(cost):
        status[i] = K.STATUS_NONFINITE  # flagged, never silent
    reward[i] = -cost


def _step_rows(
    kind,
    x,
    u_cmd,
    u_applied,
    d_applied,
    params,
    umax,
    dt,
    substeps,
    steps,
    keys,
    ref_kind,
    ref_par,
    dist_par,
    dist_state,
    integ,
    cfg_f,
    cfg_i,
    obs,
    reward,
    status,
):
    """Advance every environment by one control period ``dt`` [s].

    Writes ``x``, ``u_applied`` (saturated input), ``d_applied`` (disturbance at the start of
    the period), ``steps``, ``integ``, ``obs``, ``reward`` and ``status`` in place. Returns -1,
    or, changing nothing, the index of the first environment whose action is not finite.

    Compiled twice from this one source: :func:`step_batch`, where ``prange`` is a plain
    ``range`` (one row after another), and :func:`step_batch_threaded`, where numba shares the
    rows among its threads. Each row runs :func:`step_row` and reads and writes only its own
    entries, so both give the same results bit for bit, whatever the thread count. The caller
    of the threaded kernel sets the thread count (``numba.set_num_threads`` around the call:
    :meth:`armbench.envs.core.ArmSimulator.step`).
    """
    bad = check_actions(u_cmd)
    if bad >= 0:
        return bad
    for i in nb.prange(x.shape[0]):
        step_row(
            i, kind, x, u_cmd, u_applied, d_applied, params, umax, dt, substeps, steps, keys,
            ref_kind, ref_par, dist_par, dist_state, integ, cfg_f, cfg_i, obs, reward, status,
        )  # fmt: skip
    return -1


def _twin(func: Any, name: str) -> Any:
    """A copy of the plain function ``func`` under ``name``: numba names a dispatcher's cache
    files by the function's qualified name and keys them without the compile flags, so the
    serial and the threaded compilation of one source need two names."""
    twin = types.FunctionType(
        func.__code__, func.__globals__, name, func.__defaults__, func.__closure__
    )
    twin.__qualname__ = name
    twin.__doc__ = func.__doc__
    twin.__module__ = func.__module__
    return twin


#: :func:`_step_rows` compiled serially (``prange`` runs as ``range``): the single env's and
#: the compiled episode loop's step
step_batch = jit_kernel(_twin(_step_rows, "step_batch"))
#: :func:`_step_rows` compiled with ``parallel=True``: the rows shared among numba's threads
step_batch_threaded = jit_parallel(_twin(_step_rows, "step_batch_threaded"))


@jit_kernel
def publish_rows(x, steps, dt, u_cmd, u_applied, d_applied, status, obs, reward, max_steps):
    """What a vector step hands out: new arrays, never views of the simulator's.

    Returns ``(obs, reward, terminated, truncated, state, time, u_applied, saturation,
    disturbance, diverged, nonfinite)``: copies of ``obs``, ``reward``, ``x``, ``u_applied``,
    ``d_applied``; ``terminated = diverged = status != STATUS_OK``, ``truncated = steps >=
    max_steps``, ``time = steps * dt`` [s], ``saturation = u_cmd - u_applied``, ``nonfinite =
    status == STATUS_NONFINITE``: the numpy expressions, element for element, so the values
    are theirs bit for bit. One serial call with flat loops over the contiguous arrays: it
    measured cheaper than eleven numpy operations and than a threaded version, whose parallel
    regions cost more than they share (``benchmarks/env_throughput.py`` times the vector step).
    """
    rows = x.shape[0]
    obs_out = np.empty_like(obs)
    state = np.empty_like(x)
    applied = np.empty_like(u_applied)
    saturation = np.empty_like(u_cmd)
    disturbance = np.empty_like(d_applied)
    reward_out = np.empty(rows)
    time = np.empty(rows)
    terminated = np.empty(rows, dtype=np.bool_)
    truncated = np.empty(rows, dtype=np.bool_)
    diverged = np.empty(rows, dtype=np.bool_)
    nonfinite = np.empty(rows, dtype=np.bool_)
    o, o_out = obs.reshape(-1), obs_out.reshape(-1)
    for k in range(o.size):
        o_out[k] = o[k]
    xs, x_out = x.reshape(-1), state.reshape(-1)
    for k in range(xs.size):
        x_out[k] = xs[k]
    ua, uc, da = u_applied.reshape(-1), u_cmd.reshape(-1), d_applied.reshape(-1)
    a_out, s_out, d_out = applied.reshape(-1), saturation.reshape(-1), disturbance.reshape(-1)
    for k in range(ua.size):
        a_out[k] = ua[k]
        s_out[k] = uc[k] - ua[k]
        d_out[k] = da[k]
    for i in range(rows):
        reward_out[i] = reward[i]
        st = status[i]
        terminated[i] = st != K.STATUS_OK
        diverged[i] = st != K.STATUS_OK
        nonfinite[i] = st == K.STATUS_NONFINITE
        truncated[i] = steps[i] >= max_steps
        time[i] = steps[i] * dt
    return (
        obs_out,
        reward_out,
        terminated,
        truncated,
        state,
        time,
        applied,
        saturation,
        disturbance,
        diverged,
        nonfinite,
    )


@jit_kernel
def observe_rows(
    rows, kind, x, params, steps, dt, keys, ref_kind, ref_par, dist_par, integ, cfg_f, cfg_i, obs
):
    """Observation of the given rows at their current time, without integrating the error.

    Returns the first of ``rows`` whose observation has a non-finite entry (in float32), or
    -1."""
    bad = -1
    for i in rows:
        observe(
            i,
            kind,
            x,
            params,
            steps[i] * dt,
            steps[i],
            keys,
            ref_kind,
            ref_par,
            dist_par,
            integ,
            dt,
            False,
            cfg_f,
            cfg_i,
            obs,
        )
        if bad < 0 and not row_finite(obs, i):
            bad = i
    return bad


@jit_kernel
def initial_state_from_key(key, base, spread, out):
    """``out = base + spread * U(-1, 1)``, the uniforms a pure function of the episode key."""
    salted = key ^ np.uint64(0x1A17)
    for c in range(out.shape[0]):
        out[c] = base[c] + spread[c] * (2.0 * K.uniform(salted, c) - 1.0)


@jit_kernel
def init_rows(
    rows,
    base,
    spread,
    new_keys,
    lumped,
    ref_kind0,
    ref_par0,
    dist_par0,
    x,
    params,
    keys,
    ref_kind,
    ref_par,
    dist_par,
    steps,
    integ,
    dist_state,
    u_cmd,
    u_applied,
    d_applied,
    status,
    reward,
):
    """Write fresh episodes (initial state from key ``new_keys[k]``, nominal parameters, the
    task's static reference and default disturbance) into ``rows``; zero the episode state."""
    for k in range(rows.shape[0]):
        i = rows[k]
        initial_state_from_key(new_keys[k], base, spread, x[i])
        params[i, :] = lumped
        keys[i] = new_keys[k]
        ref_kind[i, :] = ref_kind0
        ref_par[i, :, :] = ref_par0
        dist_par[i, :, :] = dist_par0
        steps[i] = 0
        status[i] = 0
        reward[i] = 0.0
        for j in range(integ.shape[1]):
            integ[i, j] = 0.0
            dist_state[i, j] = 0.0
            u_cmd[i, j] = 0.0
            u_applied[i, j] = 0.0
            d_applied[i, j] = 0.0


@jit_kernel
def true_tracking(kind, x, params, steps, dt, keys, ref_kind, ref_par, r_out, y_out):
    """Exact reference ``r`` and noise-free output ``y`` of every row at its current time.

    The same reference evaluation as the observation (float64, before the float32 cast).
    """
    n = x.shape[1] // 2
    for i in range(x.shape[0]):
        gain = params[i, 6] if kind != 0 else 1.0
        t = steps[i] * dt
        for j in range(n):
            r_out[i, j] = K.reference(ref_kind[i, j], ref_par, i, t, keys[i], j)[0]
            y_out[i, j] = gain * x[i, j]
