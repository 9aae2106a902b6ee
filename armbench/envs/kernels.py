"""Compiled dynamics kernels: the single source of every plant's physics.

All plants have at most two joints and are written as scalar functions of
``(q1, q2, qd1, qd2)`` so that numba keeps everything in registers; the batched drivers loop over a
leading batch axis. The same compiled code serves one environment (N = 1), the native vector
environment (N = 4096) and the linearisation (complex-step differentiation through
:func:`accel_batch`, which numba compiles for ``complex128`` on first use).

Kernels are private; the public entry points are :mod:`armbench.envs.models` and the envs.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from armbench.envs.jit_cache import register as register_kernel_cache
from armbench.envs.params import (
    KIND_TWO_LINK,
    P_ALPHA11,
    P_ALPHA12,
    P_ALPHA22,
    P_BETA11,
    P_BETA12,
    P_FC1,
    P_FC2,
    P_FV1,
    P_FV2,
    P_GAMMA1,
    P_GAMMA12,
    P_KM1,
    P_KM2,
    P_V_COULOMB,
    S_B,
    S_FC,
    S_J,
    S_K,
    S_KM,
    S_MGL,
    S_V_COULOMB,
)

# cache=True: numba keys a cached function on its own file only, and functions here are inlined
# into stepper.py and loop.py: their cache lives in a per-user folder keyed by every kernel
# source (armbench.envs.jit_cache), never in the package
register_kernel_cache()
jit_kernel = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
jit_inline = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")
#: the threaded kernels: rows shared among numba's threads by ``prange`` (thread count set by the
#: caller around each call); everything else is serial
jit_parallel = nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", parallel=True)

TWO_PI = 2.0 * math.pi

# --- reference kinds (see armbench.envs.signals) ---
REF_HOLD = 0
REF_STEP = 1
REF_MULTISTEP = 2
REF_SQUARE = 3
REF_SINE = 4
REF_QUINTIC = 5
REF_WALK = 6
N_REF_PAR = 6

# --- per-episode signal parameters: N_DIST_PAR slots per row and joint (D_* below) ---
N_DIST_PAR = 12
# --- slots of a row (armbench.envs.signals.Disturbance.encode): per joint
D_CONSTANT = 0  # constant input disturbance
D_STEP_AMPLITUDE = 1  # step added from D_STEP_TIME on
D_STEP_TIME = 2  # [s]
D_SIN_AMPLITUDE = 3
D_SIN_FREQUENCY = 4  # [rad/s]
D_SIN_PHASE = 5  # [rad]
D_PUSH_AMPLITUDE = 6  # a pulse on [D_PUSH_TIME, D_PUSH_TIME + D_PUSH_DURATION)
D_PUSH_TIME = 7  # [s]
D_PUSH_DURATION = 8  # [s]
D_NOISE_STD = 9  # stationary std of the band-limited (Ornstein-Uhlenbeck) noise
D_NOISE_BANDWIDTH = 10  # [rad/s]
D_SENSOR_SCALE = 11  # multiplier of the task's sensor-noise stds (1: the task's own)

# --- counter-based random streams: draw k of a row uses counter STREAMS_PER_STEP * k + stream
STREAMS_PER_STEP = 8
STREAM_SENSOR = 0  # + joint: one normal pair (position, velocity noise) per joint
STREAM_DISTURBANCE = 4  # + joint: the disturbance noise's innovation

# --- float configuration layout (cfg_f) ---
CF_POS_STD = 0  # 2 entries, output units
CF_VEL_STD = 2  # 2 entries, output units / s
CF_QUANTUM = 4  # ADC quantum of the position measurement, output units (0: none)
CF_ERR_SCALE = 5  # 2 entries, output units
CF_EFFORT_W = 7  # weight of (u / u_max)^2 in the cost
CF_INTEG_CLIP = 8  # |integral of error| clip, output units * s
CF_Q_LO = 9  # 2 entries, rad (state units)
CF_Q_HI = 11
CF_QD_MAX = 13
CF_TERM_COST = 15
CF_OBS_CLIP = 16
CF_BONUS = 17  # precision bonus per step (0: none)
CF_BONUS_BAND = 18  # 2 entries, output units
CF_SCORE_BAND = 20  # 2 entries: the score's tracking scale (success band), output units
CF_RATE_SCALE = 22  # 2 entries: the score's input-rate scale, input units / s
N_CFG_F = 24

# --- integer configuration layout (cfg_i) ---
CI_ANGLE_MODE = 0  # 0 raw, 1 wrapped to [-pi, pi), 2 sin/cos
CI_VELOCITY = 1  # 1: measured velocities in the observation
CI_REF_DERIVS = 2  # 0, 1 or 2 reference derivatives in the observation
CI_INTEGRAL = 3  # 1: integral of the tracking error in the observation
CI_REWARD = 4  # 0: the task cost (-v0 reward), 1: the benchmark score (-v1 reward)
CI_HORIZON = 5  # the task's max_episode_steps (the score's charge for a lost episode)
N_CFG_I = 6

STATUS_OK = 0
STATUS_UNSAFE = 1
STATUS_NONFINITE = 2

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)


@jit_inline
def mass_two_link(c2, p):
    """Entries ``(M11, M12, M22)`` of the two-link inertia matrix at ``cos(q2) = c2``
    [kg m^2] (the one place of ``M(q)``: :func:`accel` and :meth:`ArmModel.mass_matrix`)."""
    return p[P_ALPHA11] + p[P_BETA11] * c2, p[P_ALPHA12] + p[P_BETA12] * c2, p[P_ALPHA22]


@jit_inline
def accel(kind, q1, q2, qd1, qd2, f1, f2, p):
    """Joint accelerations of one plant for actuator-side input ``f = u + d``.

    Two-link: ``M qdd + C qd + Fv qd + Fc tanh(qd / v) + G = Km f`` with
    ``M11 = p0 + p1 c2``, ``M12 = p2 + p3 c2``, ``M22 = p4`` and the Christoffel-symbol Coriolis
    terms of that ``M``. Single-axis: ``J qdd + B qd + Fc tanh(qd / v) + k q + MgL sin q = Km f``.
    Branch-free in the state so that complex-step differentiation is exact.
    """
    if kind == KIND_TWO_LINK:
        c2 = np.cos(q2)
        s2 = np.sin(q2)
        c1 = np.cos(q1)
        c12 = c1 * c2 - np.sin(q1) * s2
        m11, m12, m22 = mass_two_link(c2, p)
        cq1 = -p[P_BETA11] * s2 * qd1 * qd2 - p[P_BETA12] * s2 * qd2 * qd2
        cq2 = 0.5 * p[P_BETA11] * s2 * qd1 * qd1
        g1 = p[P_GAMMA1] * c1 + p[P_GAMMA12] * c12
        g2 = p[P_GAMMA12] * c12
        fr1 = p[P_FV1] * qd1
        fr2 = p[P_FV2] * qd2
        if (
            p[P_FC1] != 0.0 or p[P_FC2] != 0.0
        ):  # branch on parameters only (complex step stays exact)
            fr1 = fr1 + p[P_FC1] * np.tanh(qd1 / p[P_V_COULOMB])
            fr2 = fr2 + p[P_FC2] * np.tanh(qd2 / p[P_V_COULOMB])
        r1 = p[P_KM1] * f1 - cq1 - fr1 - g1
        r2 = p[P_KM2] * f2 - cq2 - fr2 - g2
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
    tq = p[S_KM] * f1 - p[S_B] * qd1 - p[S_K] * q1 - p[S_MGL] * np.sin(q1)
    if p[S_FC] != 0.0:
        tq = tq - p[S_FC] * np.tanh(qd1 / p[S_V_COULOMB])
    return tq / p[S_J], 0.0 * q2


@jit_inline
def rk4(kind, q1, q2, qd1, qd2, f1, f2, p, h):
    """One classical Runge-Kutta step of length ``h`` [s] with the input held (ZOH)."""
    a1, b1 = accel(kind, q1, q2, qd1, qd2, f1, f2, p)
    hh = 0.5 * h
    a2, b2 = accel(kind, q1 + hh * qd1, q2 + hh * qd2, qd1 + hh * a1, qd2 + hh * b1, f1, f2, p)
    v1 = qd1 + hh * a1
    v2 = qd2 + hh * b1
    a3, b3 = accel(kind, q1 + hh * v1, q2 + hh * v2, qd1 + hh * a2, qd2 + hh * b2, f1, f2, p)
    w1 = qd1 + hh * a2
    w2 = qd2 + hh * b2
    a4, b4 = accel(kind, q1 + h * w1, q2 + h * w2, qd1 + h * a3, qd2 + h * b3, f1, f2, p)
    z1 = qd1 + h * a3
    z2 = qd2 + h * b3
    s = h / 6.0
    nq1 = q1 + s * (qd1 + 2.0 * v1 + 2.0 * w1 + z1)
    nq2 = q2 + s * (qd2 + 2.0 * v2 + 2.0 * w2 + z2)
    nqd1 = qd1 + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    nqd2 = qd2 + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return nq1, nq2, nqd1, nqd2


@jit_kernel
def accel_batch(kind, q, qd, f, params, out):
    """Batched accelerations: ``q, qd, f`` of shape (N, n), ``params`` (N, P) -> ``out`` (N, n).

    Works for float64 and complex128 state (complex-step linearisation).
    """
    n = q.shape[1]
    for i in range(q.shape[0]):
        if n == 2:
            a, b = accel(kind, q[i, 0], q[i, 1], qd[i, 0], qd[i, 1], f[i, 0], f[i, 1], params[i])
            out[i, 0] = a
            out[i, 1] = b
        else:
            a, _ = accel(
                kind, q[i, 0], 0.0 * q[i, 0], qd[i, 0], 0.0 * qd[i, 0], f[i, 0], 0.0, params[i]
            )
            out[i, 0] = a


@jit_kernel
def integrate_batch(kind, x, f, params, h, substeps):
    """Advance states ``x`` (N, 2n) in place by ``substeps`` RK4 steps of ``h`` with ``f`` held."""
    n = x.shape[1] // 2
    for i in range(x.shape[0]):
        q1 = x[i, 0]
        qd1 = x[i, n]
        q2 = x[i, 1] if n == 2 else 0.0
        qd2 = x[i, 3] if n == 2 else 0.0
        f2 = f[i, 1] if n == 2 else 0.0
        for _ in range(substeps):
            q1, q2, qd1, qd2 = rk4(kind, q1, q2, qd1, qd2, f[i, 0], f2, params[i], h)
        x[i, 0] = q1
        x[i, n] = qd1
        if n == 2:
            x[i, 1] = q2
            x[i, 3] = qd2


# ----------------------------------------------------------------------------- random numbers
@jit_inline
def _mix64(z):
    """splitmix64 finaliser (a bijective hash of a uint64)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit_inline
def uniform(key, counter):
    """Counter-based uniform on [0, 1): a pure function of ``(key, counter)``."""
    z = _mix64(key + np.uint64(counter) * _GOLDEN)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@jit_inline
def normal_pair(key, counter):
    """Two independent counter-based standard normals (Box-Muller on two uniforms)."""
    u1 = uniform(key, 2 * counter)
    u2 = uniform(key, 2 * counter + 1)
    rad = math.sqrt(-2.0 * math.log(1.0 - u1))
    return rad * math.cos(TWO_PI * u2), rad * math.sin(TWO_PI * u2)


@jit_kernel
def normal(key, counter):
    """Counter-based standard normal."""
    return normal_pair(key, counter)[0]


# ----------------------------------------------------------------------------- signals
@jit_inline
def reference(kind, par, i, t, key, joint):
    """Reference value and its first two time derivatives at time ``t`` [s].

    ``par`` is the (N, n, 6) parameter array; row ``i``, joint ``joint`` is evaluated.
    """
    if kind == REF_HOLD:
        return par[i, joint, 0], 0.0, 0.0
    if kind == REF_STEP:
        return (par[i, joint, 1] if t >= par[i, joint, 2] else par[i, joint, 0]), 0.0, 0.0
    if kind == REF_MULTISTEP:
        seg = 0 if math.isinf(par[i, joint, 2]) else math.floor(t / par[i, joint, 2])
        if seg == 0 and not math.isnan(par[i, joint, 3]):
            return par[i, joint, 3], 0.0, 0.0
        u = uniform(key ^ np.uint64(0x5EED), seg * 4 + joint)
        return par[i, joint, 0] + (par[i, joint, 1] - par[i, joint, 0]) * u, 0.0, 0.0
    if kind == REF_SQUARE:
        ph = (t + par[i, joint, 3]) % par[i, joint, 2]
        return (
            (
                par[i, joint, 0] + par[i, joint, 1]
                if ph < 0.5 * par[i, joint, 2]
                else par[i, joint, 0] - par[i, joint, 1]
            ),
            0.0,
            0.0,
        )
    if kind == REF_SINE:
        w = par[i, joint, 2]
        arg = w * t + par[i, joint, 3]
        sa = math.sin(arg)
        return (
            par[i, joint, 0] + par[i, joint, 1] * sa,
            par[i, joint, 1] * w * math.cos(arg),
            -par[i, joint, 1] * w * w * sa,
        )
    if kind == REF_WALK:  # start, step, interval, low, high: a +-step random walk, reflected
        seg = math.floor(t / par[i, joint, 2])
        v = par[i, joint, 0]
        for s in range(1, seg + 1):
            d = (
                par[i, joint, 1]
                if uniform(key ^ np.uint64(0x3A1C), s * 4 + joint) < 0.5
                else -par[i, joint, 1]
            )
            if not par[i, joint, 3] <= v + d <= par[i, joint, 4]:
                d = -d
            v += d
        return v, 0.0, 0.0
    # quintic: start, end, t0, duration
    s = (t - par[i, joint, 2]) / par[i, joint, 3]
    s = min(1.0, max(0.0, s))
    dq = par[i, joint, 1] - par[i, joint, 0]
    r = par[i, joint, 0] + dq * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    if s <= 0.0 or s >= 1.0:
        return r, 0.0, 0.0
    rd = dq / par[i, joint, 3] * 30.0 * s * s * (1.0 - s) * (1.0 - s)
    rdd = dq / (par[i, joint, 3] * par[i, joint, 3]) * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return r, rd, rdd


@jit_inline
def disturbance(par, i, j, t, filtered):
    """Deterministic part of row ``i``, joint ``j``'s input disturbance at ``t`` [s] plus the
    filtered-noise state; ``par`` is the (N, n, N_DIST_PAR) parameter array (``D_*`` slots)."""
    d = par[i, j, D_CONSTANT] + filtered
    if t >= par[i, j, D_STEP_TIME]:
        d += par[i, j, D_STEP_AMPLITUDE]
    if par[i, j, D_SIN_AMPLITUDE] != 0.0:
        d += par[i, j, D_SIN_AMPLITUDE] * math.sin(
            par[i, j, D_SIN_FREQUENCY] * t + par[i, j, D_SIN_PHASE]
        )
    if par[i, j, D_PUSH_TIME] <= t < par[i, j, D_PUSH_TIME] + par[i, j, D_PUSH_DURATION]:
        d += par[i, j, D_PUSH_AMPLITUDE]
    return d


@jit_inline
def wrap(a):
    """Wrap an angle to [-pi, pi)."""
    return a - TWO_PI * np.floor((a + math.pi) / TWO_PI)  # float (math.floor: int64)
