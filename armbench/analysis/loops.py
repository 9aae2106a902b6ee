"""Linear-loop analysis on python-control objects (usable on any LTI loop and on a baseline).

Convention: unity negative feedback, ``e = r - y``, ``u = K e``, plant ``y = P u``. The loop
transfer functions are ``L_o = P K`` (broken at the plant output) and ``L_i = K P`` (at the
plant input); ``S = (I + L)^-1``, ``T = L (I + L)^-1``. Continuous-time and discrete-time
(common sample time) loops are supported.

Margins are *Nyquist-correct*: ``control.stability_margins`` reads Bode crossings and ignores
open-loop right-half-plane poles, so it reports margins for loops that are unstable. Here the
nominal closed loop is checked first (closed-loop poles), and gain/phase margins are the
smallest gain or phase change, inserted in the loop, that moves a closed-loop pole onto the
stability boundary, found from the closed-loop eigenvalues themselves (scan then bisection).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
import numpy.typing as npt

from armbench.errors import DesignError

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
Side = Literal["input", "output"]


def _ss(sys: control.LTI | npt.ArrayLike, name: str) -> control.StateSpace:
    if isinstance(sys, control.StateSpace):
        return sys
    if isinstance(sys, control.TransferFunction):
        return control.tf2ss(sys)
    arr = np.atleast_2d(np.asarray(sys, dtype=np.float64))
    if arr.ndim != 2:
        raise DesignError(f"{name} must be an LTI system or a static gain matrix")
    return control.ss([], [], [], arr)


@dataclass(frozen=True)
class Loop:
    """A feedback loop ``u = K (r - y)``, ``y = P u`` (see module docstring)."""

    plant: control.StateSpace
    controller: control.StateSpace

    @property
    def dt(self) -> float | None:
        """Sample time (None for continuous time)."""
        dt = self.plant.dt if self.plant.nstates else self.controller.dt
        return None if dt in (0, None) else float(dt)

    @property
    def loop_output(self) -> control.StateSpace:
        """``L_o = P K``."""
        return self.plant * self.controller

    @property
    def loop_input(self) -> control.StateSpace:
        """``L_i = K P``."""
        return self.controller * self.plant

    def sensitivity(self, side: Side = "output") -> control.StateSpace:
        """``S = (I + L)^-1`` at the plant output or input."""
        lp = self.loop_output if side == "output" else self.loop_input
        return control.feedback(control.ss([], [], [], np.eye(lp.noutputs), lp.dt), lp)

    def complementary_sensitivity(self, side: Side = "output") -> control.StateSpace:
        """``T = L (I + L)^-1`` (from ``r`` to ``y`` at the output side)."""
        lp = self.loop_output if side == "output" else self.loop_input
        return control.feedback(lp, np.eye(lp.noutputs))


def make_loop(plant: control.LTI | npt.ArrayLike, controller: control.LTI | npt.ArrayLike) -> Loop:
    """Validate dimensions and sample times, and build a :class:`Loop`."""
    p, k = _ss(plant, "plant"), _ss(controller, "controller")
    if k.ninputs != p.noutputs or k.noutputs != p.ninputs:
        raise DesignError(
            f"controller must map the plant's {p.noutputs} outputs to its {p.ninputs} inputs, "
            f"got {k.ninputs} -> {k.noutputs}"
        )
    if p.nstates and k.nstates and not _same_dt(p.dt, k.dt):
        raise DesignError(f"plant and controller sample times differ ({p.dt} vs {k.dt})")
    if k.nstates == 0 and p.nstates:
        k = control.ss([], [], [], k.D, p.dt)
    if p.nstates == 0 and k.nstates:
        p = control.ss([], [], [], p.D, k.dt)
    return Loop(p, k)


def _same_dt(a: float | bool | None, b: float | bool | None) -> bool:
    za = a in (0, None)
    zb = b in (0, None)
    return za == zb and (za or bool(np.isclose(float(a), float(b))))  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- closed loop
def closed_loop_matrix(
    loop: Loop, gain: npt.ArrayLike | complex = 1.0, side: Side = "input"
) -> npt.NDArray[np.complexfloating]:
    """State matrix of the loop with a (complex) gain ``Δ`` inserted at the plant input/output.

    ``Δ`` is a scalar or a vector of per-channel gains (diagonal). States ``[x_plant, x_ctrl]``.
    """
    p, k = loop.plant, loop.controller
    m = p.ninputs if side == "input" else p.noutputs
    d = np.diag(np.broadcast_to(np.asarray(gain, dtype=complex), (m,)))
    ap, bp, cp, dp = p.A, p.B, p.C, p.D
    ak, bk, ck, dk = k.A, k.B, k.C, k.D
    if side == "input":  # u_p = Δ u
        bp, dp = bp @ d, dp @ d
    else:  # y_measured = Δ y
        cp, dp = d @ cp, d @ dp
    # u = Ck xk + Dk e, e = -(Cp xp + Dp u)  ->  (I + Dk Dp) u = Ck xk - Dk Cp xp
    minv = np.linalg.inv(np.eye(k.noutputs) + dk @ dp)
    u_x = np.hstack([-minv @ dk @ cp, minv @ ck])  # u as a function of [xp, xk]
    y_x = np.hstack([cp, np.zeros((cp.shape[0], ak.shape[0]))]) + dp @ u_x
    top = np.hstack([ap, np.zeros((ap.shape[0], ak.shape[0]))]) + bp @ u_x
    bottom = np.hstack([np.zeros((ak.shape[0], ap.shape[0])), ak]) - bk @ y_x
    return np.vstack([top, bottom])


def closed_loop_poles(loop: Loop) -> ComplexArray:
    """Poles of the nominal closed loop (s-plane, or z-plane for discrete loops)."""
    return np.asarray(np.linalg.eigvals(closed_loop_matrix(loop)), dtype=np.complex128)


def _stability_measure(poles: npt.NDArray[np.complexfloating], dt: float | None) -> float:
    """< 0 when stable: max real part (continuous) or max |z| - 1 (discrete)."""
    if poles.size == 0:
        return -math.inf
    return float(np.max(np.abs(poles)) - 1.0) if dt else float(np.max(poles.real))


def is_stable(loop: Loop) -> bool:
    """Whether the nominal closed loop is asymptotically stable."""
    return _stability_measure(closed_loop_poles(loop), loop.dt) < 0.0


@dataclass(frozen=True)
class PoleInfo:
    """Closed-loop poles with damping ratio, natural frequency and time constant."""

    poles: ComplexArray
    damping: FloatArray
    natural_frequency_rad_s: FloatArray
    time_constant_s: FloatArray


def pole_info(loop: Loop) -> PoleInfo:
    """Closed-loop poles, damping, natural frequencies [rad/s] and time constants [s]."""
    poles = closed_loop_poles(loop)
    s = np.log(poles.astype(complex)) / loop.dt if loop.dt else poles.astype(complex)
    wn = np.abs(s)
    zeta = np.where(wn > 0, -s.real / np.where(wn > 0, wn, 1.0), 1.0)
    tau = np.where(s.real < 0, -1.0 / np.where(s.real < 0, s.real, -1.0), np.inf)
    return PoleInfo(poles, zeta, wn, tau)


# ----------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class Margins:
    """Nyquist-correct loop-at-a-time margins of one channel (or all channels together).

    ``gain_margin_upper``/``lower`` are the factors (> 1 and < 1) that destabilise; ``inf`` or
    ``0`` when no finite factor does. Phase margin in degrees; disk margin ``alpha`` with its
    gain (a factor, see :attr:`disk_gain_margin_db`) and phase (deg) interpretation, balanced
    skew (Seiler, Packard & Gahinet 2020).
    """

    channel: int | None
    gain_margin_upper: float
    gain_margin_lower: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin_deg: float

    @property
    def gain_margin_db(self) -> float:
        """Upper gain margin in dB."""
        return 20 * math.log10(self.gain_margin_upper) if self.gain_margin_upper > 0 else -math.inf

    @property
    def disk_gain_margin_db(self) -> float:
        """Disk-based gain margin in dB (what ``control.disk_margins`` reports)."""
        return 20 * math.log10(self.disk_gain_margin)

    @property
    def gain_margin_lower_db(self) -> float:
        """Lower gain margin in dB (negative; ``-inf`` when the gain can drop to zero)."""
        return 20 * math.log10(self.gain_margin_lower) if self.gain_margin_lower > 0 else -math.inf


def _measure_at(loop: Loop, side: Side, gain: npt.ArrayLike) -> float:
    a = np.asarray(closed_loop_matrix(loop, gain, side), dtype=complex)
    return _stability_measure(np.asarray(np.linalg.eigvals(a), dtype=complex), loop.dt)


def _critical(
    loop: Loop, side: Side, perturb: Callable[[float], npt.NDArray[Any]], values: FloatArray
) -> float:
    """Smallest |value| in ``values`` (sorted away from 0) at which the loop goes unstable."""
    prev = 0.0
    for v in values:
        if _measure_at(loop, side, perturb(v)) >= 0.0:
            lo, hi = prev, float(v)
            for _ in range(60):  # bisection on the boundary
                mid = 0.5 * (lo + hi)
                if mid in (lo, hi):  # adjacent floats: every further step would keep (lo, hi)
                    break
                lo, hi = (mid, hi) if _measure_at(loop, side, perturb(mid)) < 0.0 else (lo, mid)
            return 0.5 * (lo + hi)
        prev = float(v)
    return math.inf


def margins(loop: Loop, channel: int | None = None, side: Side = "input") -> Margins:
    """Gain, phase and disk margins, loop-at-a-time (``channel``) or all channels together.

    Raises
    ------
    DesignError
        If the nominal closed loop is unstable (margins are then meaningless).
    """
    if not is_stable(loop):
        raise DesignError(
            "the nominal closed loop is unstable (closed-loop poles "
            f"{np.round(closed_loop_poles(loop), 4).tolist()}); margins are undefined"
        )
    m = loop.plant.ninputs if side == "input" else loop.plant.noutputs
    mask = np.ones(m) if channel is None else np.eye(m)[channel]

    def gain(log_k: float) -> np.ndarray:
        return 1.0 + mask * (math.exp(log_k) - 1.0)

    def phase(phi: float) -> np.ndarray:
        return 1.0 + mask * (np.exp(1j * phi) - 1.0)

    up = np.linspace(1e-3, math.log(1e4), 120)  # log-gain scan (ln 1e4 / 120 ≈ 8 % steps)
    gm_up = math.exp(_critical(loop, side, gain, up))
    gm_lo = math.exp(-_critical(loop, side, lambda v: gain(-v), up))
    phis = np.linspace(1e-3, math.pi, 120)  # 1.5 deg steps, then bisection
    pm = min(_critical(loop, side, phase, phis), _critical(loop, side, lambda v: phase(-v), phis))
    dm, dgm, dpm = _disk(loop, channel, side)
    return Margins(
        channel,
        gm_up,
        gm_lo if math.isfinite(gm_lo) else 0.0,
        math.degrees(pm) if math.isfinite(pm) else math.inf,
        dm,
        dgm,
        dpm,
    )


def _disk(loop: Loop, channel: int | None, side: Side) -> tuple[float, float, float]:
    """Balanced disk margin ``alpha = 1 / max_w mu(S - I/2)`` on a frequency grid (the
    ``mu`` of a diagonal complex perturbation, one per channel; ``|S - 1/2|`` for SISO)."""
    omega = frequency_grid(loop)
    lp = loop.loop_input if side == "input" else loop.loop_output
    resp = _freqresp(lp, omega)  # (w, m, m)
    eye = np.eye(resp.shape[1])
    s = np.linalg.inv(eye + resp)
    if channel is not None:  # loop-at-a-time: the scalar loop seen by this channel
        li = 1.0 / s[:, channel, channel] - 1.0
        s_ch = 1.0 / (1.0 + li)
        peak = np.max(np.abs(s_ch - 0.5))  # |0.5 (S - T)| = |S - 1/2|
    else:  # independent complex perturbations per channel: a diagonal-structured mu bound
        peak = float(np.max(osborne_bounds(s - 0.5 * eye)))
    alpha = 1.0 / peak if peak > 0 else math.inf
    if alpha >= 2.0:
        return alpha, math.inf, 90.0
    dgm = (2.0 + alpha) / (2.0 - alpha)
    dpm = math.degrees(2.0 * math.atan(alpha / 2.0))
    return alpha, dgm, dpm


# ----------------------------------------------------------------------------- frequency domain
def frequency_grid(loop: Loop, n: int = 2000) -> FloatArray:
    """Log grid covering the loop's poles and zeros (up to Nyquist for discrete loops)."""
    poles = closed_loop_poles(loop)
    s = np.log(poles.astype(complex)) / loop.dt if loop.dt else poles
    mags = np.abs(s[np.isfinite(s) & (np.abs(s) > 0)])
    lo = 1e-3 if mags.size == 0 else max(1e-4, mags.min() / 100)
    hi = 1e4 if mags.size == 0 else mags.max() * 100
    if loop.dt:
        hi = min(hi, math.pi / loop.dt)
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _freqresp(sys: control.LTI, omega: FloatArray) -> ComplexArray:
    resp = sys(1j * omega if not sys.dt else np.exp(1j * omega * sys.dt))
    arr = np.asarray(resp, dtype=complex)
    if arr.ndim == 1:
        arr = arr[None, None, :]
    return np.moveaxis(arr, -1, 0)  # (w, out, in)


def singular_values(sys: control.LTI, omega: npt.ArrayLike) -> FloatArray:
    """Singular values of ``sys(jω)``, shape ``(len(omega), min(p, m))``."""
    resp = _freqresp(sys, np.asarray(omega, dtype=float))
    return np.asarray(np.linalg.svd(resp, compute_uv=False), dtype=np.float64)


@dataclass(frozen=True)
class Peak:
    """Peak of the largest singular value over a frequency grid."""

    value: float
    value_db: float
    omega_rad_s: float


def peak_gain(sys: control.LTI, omega: npt.ArrayLike) -> Peak:
    """``max_ω σ̄(sys(jω))`` and where it occurs."""
    w = np.asarray(omega, dtype=float)
    sv = singular_values(sys, w)[:, 0]
    i = int(np.argmax(sv))
    return Peak(float(sv[i]), 20 * math.log10(float(sv[i])), float(w[i]))


def sensitivity_peaks(loop: Loop, side: Side = "output") -> tuple[Peak, Peak]:
    """Peaks ``M_S`` and ``M_T`` of the sensitivity and complementary sensitivity."""
    w = frequency_grid(loop)
    return peak_gain(loop.sensitivity(side), w), peak_gain(loop.complementary_sensitivity(side), w)


@dataclass(frozen=True)
class RobustStability:
    """Structured singular value bound of ``W_Δ T_i`` for input-multiplicative uncertainty."""

    structure: Literal["full", "diagonal"]
    mu_upper_bound: float
    omega_rad_s: float
    robustly_stable: bool


def robust_stability_input_multiplicative(
    loop: Loop,
    weight: control.LTI,
    structure: Literal["full", "diagonal"] = "diagonal",
    omega: npt.ArrayLike | None = None,
) -> RobustStability:
    """Robust stability of ``P (I + W_Δ Δ)`` with ``‖Δ‖∞ ≤ 1`` (full or diagonal complex Δ).

    The loop is robustly stable iff ``μ(W_Δ T_i) < 1`` at every frequency; for the full block
    ``μ = σ̄``, for the diagonal block the upper bound ``min_D σ̄(D M D⁻¹)`` is computed by
    Osborne balancing on every frequency (exact for 2x2 complex diagonal blocks up to rounding).
    """
    if not is_stable(loop):
        raise DesignError("robust stability needs a stable nominal closed loop")
    w = frequency_grid(loop) if omega is None else np.asarray(omega, dtype=float)
    m = _freqresp(_ss(weight, "weight") * loop.complementary_sensitivity("input"), w)
    if structure == "full" or m.shape[1] == 1:
        mu = np.linalg.norm(m, ord=2, axis=(1, 2))
    else:
        mu = osborne_bounds(m)
    i = int(np.argmax(mu))
    return RobustStability(structure, float(mu[i]), float(w[i]), bool(mu[i] < 1.0))


def _osborne_bound(m: ComplexArray, iterations: int = 50) -> float:
    """``σ̄(D M D⁻¹)`` after Osborne's diagonal balancing of ``|M|`` (an upper bound on μ)."""
    return float(osborne_bounds(np.asarray(m)[None], iterations)[0])


def osborne_bounds(m: npt.NDArray[np.complexfloating], iterations: int = 50) -> FloatArray:
    """The Osborne bound of each matrix of a stack ``m`` of shape ``(k, n, n)``, shape ``(k,)``.

    ``min(σ̄(D M D⁻¹), σ̄(M))`` with the diagonal ``D`` of Osborne's balancing of ``|M|``: an
    upper bound on the μ of a diagonal complex perturbation (exact for rank-one matrices).
    The balancing runs on the whole stack at once (the same steps as one matrix at a time).
    """
    a = np.abs(m) + 1e-300
    k, n = m.shape[0], m.shape[1]
    d = np.ones((k, n))
    for _ in range(iterations):
        for i in range(n):
            row = np.sum(a[:, i, :] * d[:, i, None] / d, axis=1) - a[:, i, i]
            col = np.sum(a[:, :, i] * d / d[:, i, None], axis=1) - a[:, i, i]
            ok = (row > 0) & (col > 0)
            d[:, i] *= np.where(ok, np.sqrt(np.where(ok, col, 1.0) / np.where(ok, row, 1.0)), 1.0)
    scaled = (d[:, :, None] * m) / d[:, None, :]
    bounds = np.minimum(np.linalg.norm(scaled, 2, axis=(1, 2)), np.linalg.norm(m, 2, axis=(1, 2)))
    return np.asarray(bounds, dtype=np.float64)


# ----------------------------------------------------------------------------- time domain
@dataclass(frozen=True)
class StepMetrics:
    """Linear closed-loop step response of one reference channel (output units)."""

    overshoot_pct: float
    rise_time_s: float
    settling_time_s: float
    steady_state_error: float
    peak: float


def step_metrics(loop: Loop, channel: int = 0, t_final: float | None = None) -> StepMetrics:
    """Overshoot, rise/settling time (2 %) and steady-state error of a unit reference step."""
    t_cl = loop.complementary_sensitivity("output")
    info = pole_info(loop)
    slow = np.max(info.time_constant_s[np.isfinite(info.time_constant_s)], initial=1.0)
    tf = t_final or min(max(10.0 * slow, 1.0), 1e4)
    t = np.arange(0.0, tf, loop.dt) if loop.dt else np.linspace(0.0, tf, 5000)
    resp = control.step_response(t_cl, T=t, input=channel)
    y = np.asarray(resp.outputs)[channel] if t_cl.noutputs > 1 else np.asarray(resp.outputs)
    y = y.reshape(-1)
    si = control.step_info(y, T=t, SettlingTimeThreshold=0.02)
    return StepMetrics(
        float(si["Overshoot"]),
        float(si["RiseTime"]),
        float(si["SettlingTime"]),
        float(1.0 - y[-1]),
        float(si["Peak"]),
    )
