"""The published [Marques] H-infinity controller (design 2), continuous and discrete.

Coefficients from [Marques] (its design-2 controller and the discrete versions; the tables are
reproduced in ``docs/reference/designs.md``), highest power first. The controller maps the
tracking error in potentiometer volts to the motor voltage (unity negative feedback,
``u = C e``, ``e = r - y``).

What the simulation shows (tests in ``tests/baselines/test_marques.py``):

* The 1 ms discrete controller is the Tustin transform of the continuous one at T = 1 ms
  (coefficients agree to the printed digits) and stabilises the nonlinear arm in both regions.
* The 20 ms controller as printed has a pole at ``|z|`` = 1.024, outside the unit circle: the
  controller itself is unstable. The document reports that it stabilised the real arm in the
  stable region only; in simulation it loses the arm in both regions (its unstable mode grows
  until the ±10 V limit is reached).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
import numpy.typing as npt

from armbench.baselines.hinf import HinfDesign, Weight, gen_filter, mixsyn_design
from armbench.envs import make_model
from armbench.errors import DesignError

Variant = Literal["continuous", "discrete-20ms", "discrete-1ms"]

CONTINUOUS_NUM = (
    -0.0000448675,
    453.7661307045,
    30543021.9355337,
    642725722.2467380,
    4491215385.0456200,
    13168465210.1525,
    20552318849.3999,
)
CONTINUOUS_DEN = (
    1.0000000000,
    2022.5859937073,
    641140.0816065320,
    61667185.4113773,
    440026902.6730430,
    263657243.1399680,
    80308161.8533135,
)
DISCRETE_20MS_NUM = (24.75, -39.83, 33.00, 79.49, -7.924, -39.66, 16.18)
DISCRETE_20MS_DEN = (1.00, -1.362, -0.9064, 1.445, 0.1996, -0.2947, -0.08192)
DISCRETE_1MS_NUM = (
    3.644823913,
    -7.423533978,
    -3.094237079,
    14.01486777,
    -3.914123767,
    -6.590674972,
    3.362878124,
)
DISCRETE_1MS_DEN = (
    1.0,
    -4.756399191,
    9.118937422,
    -8.883057048,
    4.499740736,
    -1.04406394,
    0.064842021,
)


@dataclass(frozen=True)
class MarquesController:
    """A published controller as a discrete transfer function at sample time ``dt`` [s]."""

    variant: Variant
    transfer_function: control.TransferFunction
    dt: float

    def realisation(self) -> tuple[npt.NDArray[np.float64], ...]:
        """``(A, B, C, D)`` of a minimal discrete state-space realisation."""
        ss = control.tf2ss(self.transfer_function)
        return tuple(np.asarray(m, dtype=np.float64) for m in (ss.A, ss.B, ss.C, ss.D))


def continuous_controller() -> control.TransferFunction:
    """``C(s)`` of design 2 (V/V)."""
    return control.tf(CONTINUOUS_NUM, CONTINUOUS_DEN)


#: The document's perturbed controller ([Marques]; docs/reference/designs.md): q6 and q5
#: +200 %, p6 +300 % (factors on the continuous coefficients, highest power first).
PERTURBED_SCALES: dict[str, list[float]] = {
    "numerator_scale": [3.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    "denominator_scale": [4.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
}


def marques_controller(
    variant: Variant = "discrete-1ms",
    dt: float | None = None,
    numerator_scale: npt.ArrayLike | None = None,
    denominator_scale: npt.ArrayLike | None = None,
) -> MarquesController:
    """One of the published controllers, optionally with perturbed coefficients.

    Parameters
    ----------
    variant : {"discrete-1ms", "discrete-20ms", "continuous"}
        The discrete ones are used as printed (their sample time is fixed); ``"continuous"`` is
        discretised with Tustin at ``dt``.
    dt : float, optional
        Control period [s]; must equal the printed sample time for the discrete variants.
    numerator_scale, denominator_scale : array_like, optional
        Factors on each coefficient (highest power first), e.g. the document's perturbed
        controller: ``q6, q5 × 3`` (+200 %) and ``p6 × 4`` (+300 %).
    """
    table = {
        "discrete-1ms": (DISCRETE_1MS_NUM, DISCRETE_1MS_DEN, 0.001),
        "discrete-20ms": (DISCRETE_20MS_NUM, DISCRETE_20MS_DEN, 0.02),
        "continuous": (CONTINUOUS_NUM, CONTINUOUS_DEN, None),
    }
    if variant not in table:
        raise DesignError(f"unknown marques-hinf variant {variant!r}; choose one of {list(table)}")
    num, den, t_print = table[variant]
    scales = [
        np.ones(7) if v is None else np.asarray(v, dtype=float).reshape(-1)
        for v in (numerator_scale, denominator_scale)
    ]
    if any(sc.shape != (7,) for sc in scales):
        raise DesignError("coefficient scales must have 7 entries (powers 6 ... 0)")
    num_a = np.asarray(num, float) * scales[0]
    den_a = np.asarray(den, float) * scales[1]
    if t_print is None:
        if dt is None or not dt > 0:
            raise DesignError("the continuous marques-hinf controller needs the control period dt")
        tf = control.c2d(control.tf(num_a, den_a), dt, method="tustin")
        return MarquesController(variant, tf, float(dt))
    if dt is not None and not np.isclose(dt, t_print, rtol=1e-9, atol=0.0):
        raise DesignError(
            f"the published {variant} controller runs at T = {t_print * 1e3:g} ms, but the env's "
            f"control period is {dt * 1e3:g} ms; make the env with dt={t_print} (e.g. "
            f"gym.make('armbench/MarquesStable-v0', dt={t_print})) or use variant='continuous'"
        )
    return MarquesController(variant, control.tf(num_a, den_a, t_print), t_print)


# ----------------------------------------------------------------------- the H-infinity design
# [Marques]'s mixed-sensitivity synthesis, on the general solver of armbench.baselines.hinf


def _tustin_to_continuous(Gd: control.StateSpace) -> control.StateSpace:
    """Inverse Tustin map z = (1 + sT/2)/(1 − sT/2) of a discrete state-space model."""
    Ad, Bd, Cd, Dd = (np.asarray(m, dtype=float) for m in control.ssdata(Gd))
    T, eye = float(Gd.dt), np.eye(Ad.shape[0])
    A = (2.0 / T) * np.linalg.solve(eye + Ad, Ad - eye)
    Minv = np.linalg.inv((eye + Ad) * T / 2.0)
    return control.ss(A, Minv @ Bd, Cd @ (eye - (T / 2.0) * A), Dd - (T / 2.0) * Cd @ Minv @ Bd)


def marques_design_plant(
    *, d_frequency: float = 100.0, tustin_preprocess: bool = False, sample_time: float = 0.05
) -> control.StateSpace:
    """Hanging one-link model with ``D = +|G(j·d_frequency)|`` (the document's nonzero D term).

    Note ``|G(j100)|`` = 0.0030 for the model; the document's "≈ 0.0008" is ``|G(j193)|``.
    A positive D puts the new zeros at −1.46 ± 100j (a negative one would put a real zero in
    the RHP). With ``tustin_preprocess`` the plant is instead ZOH-discretised at ``sample_time`` and
    mapped back by Tustin; that model is biproper by itself (D ≈ −0.00047) and keeps it.  It
    has zeros at −1638 (the published controller's pole at −1658) and at +2/T = +40 rad/s.
    """
    G = make_model("marques").linearize([0.0])
    if tustin_preprocess:
        if not (np.isfinite(sample_time) and sample_time > 0):
            raise DesignError(f"sample_time must be positive (got {sample_time})")
        return _tustin_to_continuous(control.sample_system(G, sample_time, method="zoh"))
    if not (np.isfinite(d_frequency) and d_frequency > 0):
        raise DesignError(f"d_frequency must be positive rad/s (got {d_frequency})")
    d = abs(complex(control.evalfr(G, 1j * d_frequency)))
    return control.ss(G.A, G.B, G.C, [[d]])


def marques_weights(
    *,
    s_dc: float = 0.01,
    s_hf: float = 2.0,
    s_wc: float = 5.0,
    effort: float = 50.0,
    effort_corner: float = 100.0,
    t_dc: float = 1.25,
    t_hf: float = 0.01,
    t_wc: float = 60.0,
    zeta: float = 0.7,
) -> tuple[control.StateSpace, control.StateSpace, control.StateSpace]:
    """Reconstructed [Marques] weights (W1, W2, W3); the document's own formula is ambiguous.

    - ``W1 = 1/gen_filter(s_dc, s_hf, s_wc, ζ, ζ)``: the ``|S|`` bound is −40 dB at DC, rises
      40 dB/dec from about ωc/√α ≈ 3.5 rad/s and tops out at +6 dB (peak-sensitivity bound).
    - ``W3 = 1/gen_filter(t_dc, t_hf, t_wc, ζ, ζ)``: the ``|T|`` bound is +2 dB up to ≈ 60 rad/s
      and then falls 40 dB/dec to −40 dB (roll-off of T above ~100 rad/s).
    - ``W2 = (s/ωe + 1) / (effort · (s/(100 ωe) + 1))``: ``|K S|`` ≲ ``effort`` V/V up to
      ``effort_corner`` rad/s, 40 dB less at high frequency (keeps K from growing where the
      design plant's artificial D term would matter, and bounds the ±10 V input).
    """
    if not (effort > 0 and effort_corner > 0):
        raise DesignError("effort and effort_corner must be positive")
    W1 = control.ss(1 / gen_filter(s_dc, s_hf, s_wc, zeta, zeta))
    W3 = control.ss(1 / gen_filter(t_dc, t_hf, t_wc, zeta, zeta))
    W2 = control.ss(
        control.tf([1.0 / effort_corner, 1.0], [1.0 / (100 * effort_corner), 1.0]) / effort
    )
    return W1, W2, W3


def marques_mixsyn(
    *,
    weights: tuple[Weight, Weight, Weight] | None = None,
    plant: control.StateSpace | None = None,
    gamma_factor: float = 1.1,
    timeout_s: float = 120.0,
) -> HinfDesign:
    """[Marques] mixed-sensitivity design on :func:`marques_design_plant` (10 % suboptimal γ)."""
    W1, W2, W3 = weights if weights is not None else marques_weights()
    G = plant if plant is not None else marques_design_plant()
    return mixsyn_design(G, W1, W2, W3, timeout_s=timeout_s, gamma_factor=gamma_factor)
