"""Frequency-domain analysis and fragility of any policy, learned or classical, on an armbench env.

:func:`linear_analysis` linearises the closed loop that ``predict`` runs on the env about its
equilibrium at the task's operating point (:func:`linearize_loop`, method and limits in
:mod:`armbench.evaluate.linear.closedloop`), breaks it at the plant input and reports gain, phase
and disk margins (all channels and loop-at-a-time), the peaks of ``|S|`` and ``|T|`` and the
closed-loop poles. :func:`fragility` (:mod:`armbench.evaluate.linear.fragility`) perturbs the
controller's coefficients; :func:`linear_rows` is both as rows of the results table.

The room's public names are gathered in :mod:`armbench.evaluate.linear`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from armbench.analysis.loops import (
    Loop,
    closed_loop_poles,
    margins,
    robust_stability_input_multiplicative,
    sensitivity_peaks,
)
from armbench.evaluate.linear.closedloop import (
    EVALUATOR_LOOP,
    ClosedLoopLinearization,
    linearize_loop,
)
from armbench.evaluate.linear.fragility import fragility
from armbench.evaluate.linear.jacobian import JacobianMethod, env_base


# ----------------------------------------------------------------------------- analysis
@dataclass(frozen=True)
class ChannelMargins:
    """Loop-at-a-time margins of one plant-input channel (the other channels closed).

    Attributes
    ----------
    channel : int
        Input index (0-based; ``u1`` is channel 0).
    gain_margin_db, gain_margin_lower_db : float
        Gain increase / decrease [dB] that destabilises (``inf`` / ``-inf`` if none does).
    phase_margin_deg : float
        Phase lag or lead [deg] that destabilises (``inf`` if none does).
    disk_margin : float
        Balanced disk margin ``alpha``.
    disk_gain_margin_db, disk_phase_margin_deg : float
        Its gain [dB] and phase [deg] reading.
    """

    channel: int
    gain_margin_db: float
    gain_margin_lower_db: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float


_NAN = math.nan
_MARGIN_FIELDS = (
    "gain_margin_db",
    "gain_margin_lower_db",
    "phase_margin_deg",
    "disk_margin",
    "disk_gain_margin_db",
    "disk_phase_margin_deg",
)


def _margins_of(loop: Loop, channel: int | None, stable: bool) -> tuple[float, ...]:
    if not stable:
        return (_NAN,) * len(_MARGIN_FIELDS)
    m = margins(loop, channel=channel, side="input")
    return (
        m.gain_margin_db,
        m.gain_margin_lower_db,
        m.phase_margin_deg,
        m.disk_margin,
        m.disk_gain_margin_db,
        m.disk_phase_margin_deg,
    )


@dataclass(frozen=True)
class LinearAnalysis:
    """Small-signal analysis of one policy on one env, loop broken at the plant input.

    Margins are for all input channels perturbed together (``channels`` holds the
    loop-at-a-time ones); NaN when the linearised loop is unstable (undefined), ``inf`` when no
    finite perturbation destabilises. The method and its limits:
    :mod:`armbench.evaluate.linear.closedloop`.

    Attributes
    ----------
    controller : str
        Policy name.
    task : str
        The env's task.
    decision_period_s : float
        Sample time of the linearised loop [s].
    jacobian_method : str
        ``"analytic"``, ``"autograd"`` or ``"finite-difference"``.
    stable : bool
        All closed-loop poles strictly inside the unit circle.
    spectral_radius : float
        Largest closed-loop pole modulus ``|z|``.
    poles : tuple of complex
        Closed-loop poles (z-plane).
    gain_margin_db, gain_margin_lower_db, phase_margin_deg : float
        Multivariable (simultaneous) gain [dB] and phase [deg] margins.
    disk_margin, disk_gain_margin_db, disk_phase_margin_deg : float
        Balanced disk margin (diagonal complex perturbation) and its gain/phase reading.
    channels : tuple of ChannelMargins
        Loop-at-a-time margins per input.
    peak_sensitivity_db, peak_complementary_db : float
        ``max_w sigma(S_i)`` and ``max_w sigma(T_i)`` at the plant input [dB].
    peak_sensitivity_rad_s, peak_complementary_rad_s : float
        Where they occur [rad/s].
    equilibrium_error : tuple of float
        Steady-state error ``r - y`` per joint (output units: rad, or V for ``marques``).
    saturation : tuple of str
        Limits active at the equilibrium (the linearisation ignores them).
    removed_states : tuple of str
        States dropped because they cannot influence the plant input.
    linearization : ClosedLoopLinearization
        The loop itself.
    """

    controller: str
    task: str
    decision_period_s: float
    jacobian_method: str
    stable: bool
    spectral_radius: float
    poles: tuple[complex, ...]
    gain_margin_db: float
    gain_margin_lower_db: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    channels: tuple[ChannelMargins, ...]
    peak_sensitivity_db: float
    peak_complementary_db: float
    peak_sensitivity_rad_s: float
    peak_complementary_rad_s: float
    equilibrium_error: tuple[float, ...]
    saturation: tuple[str, ...]
    removed_states: tuple[str, ...]
    linearization: ClosedLoopLinearization = field(repr=False, compare=False)

    def metrics(self) -> dict[str, float]:
        """Flat ``{snake_case_name: value}`` for a results table (units in the names).

        ``stable`` and ``saturated`` are 1.0/0.0; ``equilibrium_error`` is the largest
        ``|r - y|`` over joints (output units); per-channel margins are ``u1_gain_margin_db``,
        ``u1_phase_margin_deg``, ... .
        """
        out: dict[str, float] = {
            "stable": float(self.stable),
            "spectral_radius": self.spectral_radius,
            "decision_period_s": self.decision_period_s,
        }
        out.update({k: float(getattr(self, k)) for k in _MARGIN_FIELDS})
        out["peak_sensitivity_db"] = self.peak_sensitivity_db
        out["peak_complementary_db"] = self.peak_complementary_db
        out["equilibrium_error"] = float(np.max(np.abs(self.equilibrium_error), initial=0.0))
        out["saturated"] = float(bool(self.saturation))
        for ch in self.channels:
            out.update({f"u{ch.channel + 1}_{k}": float(getattr(ch, k)) for k in _MARGIN_FIELDS})
        return out

    @property
    def loop(self) -> str:
        """Which loop these numbers are of (the name ``armbench design --loop evaluator``
        prints for the same loop)."""
        return f"discrete-time at T = {self.decision_period_s:g} s, {EVALUATOR_LOOP}"


def linear_analysis(policy: Any, env: Any, *, jacobian: JacobianMethod = "auto") -> LinearAnalysis:
    """Margins, sensitivity peaks and closed-loop poles of ``policy`` on ``env``.

    Parameters
    ----------
    policy : object
        A classical controller, a learned agent or anything with SB3's ``predict``.
    env : gymnasium.Env
        An armbench env.
    jacobian : {"auto", "analytic", "autograd", "finite-difference"}
        How the policy is differentiated (``"auto"``: the chain rule through a learned
        agent's network, finite differences for any other policy).

    Returns
    -------
    LinearAnalysis

    Raises
    ------
    TypeError, ValueError
        Not an armbench env, not a policy, a mismatched policy or a bad method.
    EquilibriumError
        No equilibrium near the operating point.
    """
    lin = linearize_loop(policy, env, jacobian=jacobian)
    loop = lin.loop
    poles = closed_loop_poles(loop)
    radius = float(np.max(np.abs(poles), initial=0.0))
    stable = radius < 1.0
    n_in = loop.plant.ninputs
    # one input: loop-at-a-time and simultaneous margins coincide (channel 0 is the fast path)
    overall = _margins_of(loop, 0 if n_in == 1 else None, stable)
    per = [overall if n_in == 1 else _margins_of(loop, j, stable) for j in range(n_in)]
    if stable:
        s_peak, t_peak = sensitivity_peaks(loop, side="input")
        peaks = (s_peak.value_db, t_peak.value_db, s_peak.omega_rad_s, t_peak.omega_rad_s)
    else:
        peaks = (_NAN, _NAN, _NAN, _NAN)
    return LinearAnalysis(
        controller=str(getattr(policy, "name", type(policy).__name__)),
        task=str(env_base(env).task.name),
        decision_period_s=lin.decision_period_s,
        jacobian_method=lin.jacobian.method,
        stable=stable,
        spectral_radius=radius,
        poles=tuple(complex(p) for p in poles),
        gain_margin_db=overall[0],
        gain_margin_lower_db=overall[1],
        phase_margin_deg=overall[2],
        disk_margin=overall[3],
        disk_gain_margin_db=overall[4],
        disk_phase_margin_deg=overall[5],
        channels=tuple(ChannelMargins(j, *per[j]) for j in range(n_in)),
        peak_sensitivity_db=peaks[0],
        peak_complementary_db=peaks[1],
        peak_sensitivity_rad_s=peaks[2],
        peak_complementary_rad_s=peaks[3],
        equilibrium_error=lin.equilibrium.error,
        saturation=lin.equilibrium.saturation,
        removed_states=lin.removed_states,
        linearization=lin,
    )


def linear_rows(
    policy: Any,
    env: Any,
    *,
    delta: float = 0.01,
    n_samples: int = 100,
    seed: int = 0,
    jacobian: JacobianMethod = "auto",
    input_weight: tuple[Sequence[float], Sequence[float]] | None = None,
) -> list[tuple[str, float]]:
    """``(metric, value)`` rows of :meth:`LinearAnalysis.metrics` and
    :meth:`SampledFragility.metrics` (``delta`` 1 %, 100 samples, seed 0 by default).

    With ``input_weight = (num, den)``, a continuous weight ``W(s)`` of input-multiplicative
    uncertainty ``P (I + W Δ)`` (one per input, ``‖Δ‖∞ <= 1`` diagonal), also
    ``input_uncertainty_mu``: the peak over frequency of the structured singular value bound of
    ``W T_i`` (< 1: robustly stable; ``W`` mapped to the loop's sample time by Tustin; nan when
    the nominal linearised loop is unstable).
    """
    analysis = linear_analysis(policy, env, jacobian=jacobian)
    rows = analysis.metrics()
    if input_weight is not None:
        rows["input_uncertainty_mu"] = _input_uncertainty_mu(analysis, input_weight)
    rows.update(fragility(policy, env, delta, n_samples, seed, jacobian=jacobian).metrics())
    return list(rows.items())


def _input_uncertainty_mu(
    analysis: LinearAnalysis, weight: tuple[Sequence[float], Sequence[float]]
) -> float:
    if not analysis.stable:
        return _NAN
    loop = analysis.linearization.loop
    n = loop.plant.ninputs
    w_d = control.c2d(control.tf(list(weight[0]), list(weight[1])), loop.dt, method="tustin")
    w_block = control.ss(w_d) if n == 1 else control.append(*([control.ss(w_d)] * n))
    return robust_stability_input_multiplicative(loop, w_block, "diagonal").mu_upper_bound


__all__ = ["ChannelMargins", "LinearAnalysis", "linear_analysis", "linear_rows"]
