"""The source documents' published numbers: one table, read by ``armbench reproduce`` and the tests.

Each :class:`Published` entry is one number as a document prints it, with the precision it is
printed to (as an absolute tolerance in the quantity's unit), where it is printed and, if
armbench is known not to reproduce it, the documented reason. The document tests and
:func:`armbench.evaluate.papers.reproduce.reproduce` read the values from here; nothing else in the
tests types a published number again.

The controller coefficients that the baselines are *built from* ([Marques]' design-2
controllers, [Khan]'s weights) live with the designs that use them
(:mod:`armbench.baselines.marques`, :func:`armbench.baselines.loopshaping.khan_weights`);
this table takes those printed coefficients from there instead of copying them.

Documents (short names as cited throughout the package):

* ``bhadra``: J. Bhadra, *Modeling and Control of 2 DOF Robotic Arm* (ASU preprint).
* ``khan``: M.U. Khan, I. Jan, N. Iqbal, J. Dai, *H-infinity Control of Robotic Manipulator
  using Automatic Loop-Shaping*, Aust. J. Basic & Appl. Sci. 4(7), 2010.
* ``marques``: F. Marques, *The robustness of H-infinity control*, MSc dissertation, University
  of Cape Town, 1999.
* ``cs223a``: Stanford CS223A problem-set solution (Winter 2007/2008).
* ``keel``: L.H. Keel and S.P. Bhattacharyya, *Robust, fragile, or optimal?*, IEEE Trans.
  Automatic Control 42(8), 1997, example 1 (the loop [Marques] checks the parametric stability
  margin on).

The transcriptions armbench was built from name the section, table or equation a number is
printed in, not the page; ``source`` says as much as they do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from armbench._names import unknown_name
from armbench.baselines.loopshaping import KHAN_W1
from armbench.baselines.marques import (
    CONTINUOUS_DEN,
    CONTINUOUS_NUM,
    DISCRETE_1MS_DEN,
    DISCRETE_1MS_NUM,
    DISCRETE_20MS_DEN,
    DISCRETE_20MS_NUM,
)

Bound = Literal["value", "at_most", "at_least"]

#: document short name -> citation
DOCUMENTS: dict[str, str] = {
    "bhadra": "[Bhadra] J. Bhadra, Modeling and Control of 2 DOF Robotic Arm (ASU preprint)",
    "khan": "[Khan] M.U. Khan et al., H-infinity Control of Robotic Manipulator using Automatic "
    "Loop-Shaping, Aust. J. Basic & Appl. Sci. 4(7), 2010",
    "marques": "[Marques] F. Marques, The robustness of H-infinity control, MSc dissertation, "
    "University of Cape Town, 1999",
    "cs223a": "[CS223A] Stanford CS223A problem-set solution, Winter 2007/2008",
    "keel": "Keel & Bhattacharyya, Robust, fragile, or optimal?, IEEE TAC 42(8), 1997, example 1",
}


@dataclass(frozen=True)
class Published:
    """One published number.

    Attributes
    ----------
    key : str
        Unique id, ``"<document>/<name>"``.
    quantity : str
        What the number is, with its unit.
    value : float
        The number as printed (a bound's limit for ``bound != "value"``; 1 for "yes", 0 for
        "no" where the document states an outcome).
    tolerance : float
        The printed precision as an absolute tolerance in the quantity's unit (half a unit of
        the last printed digit, one unit where the document truncates, the reading of "about").
    precision : str
        The printed precision in words.
    source : str
        Where the document prints it.
    bound : {"value", "at_most", "at_least"}
        ``"value"``: reproduced if within ``tolerance``; a bound: reproduced if on its side.
    reason : str or None
        Why armbench differs, where it is known to (documented, and shown by the tests).
    """

    key: str
    quantity: str
    value: float
    tolerance: float
    precision: str
    source: str
    bound: Bound = "value"
    reason: str | None = None

    @property
    def document(self) -> str:
        """The document's short name (the key's first part)."""
        return self.key.partition("/")[0]

    def agrees(self, measured: float) -> bool:
        """Whether ``measured`` reproduces this number within its printed precision."""
        if not math.isfinite(measured):
            return False
        if self.bound == "at_most":
            return measured <= self.value + self.tolerance
        if self.bound == "at_least":
            return measured >= self.value - self.tolerance
        return abs(measured - self.value) <= self.tolerance * (1 + 1e-9)


@dataclass(frozen=True)
class PublishedLoop:
    """A published SISO unity-feedback loop (coefficients highest power first)."""

    plant_num: tuple[float, ...]
    plant_den: tuple[float, ...]
    controller_num: tuple[float, ...]
    controller_den: tuple[float, ...]
    source: str


#: Keel & Bhattacharyya's example 1, the parametric stability margin's known answer
KEEL_EXAMPLE_1 = PublishedLoop(
    (1.0, -1.0),
    (1.0, -1.0, -2.0),
    (379, 39383, 192306, 382993, 383284, 192175, 38582),
    (3, -328, -38048, -179760, -314330, -239911, -67626),
    "Keel & Bhattacharyya example 1: plant (s - 1)/(s^2 - s - 2), 6th-order controller table",
)

#: [Marques]' second margin test loop: plant 1/(s - 1) with an H-infinity controller
MARQUES_PSM_LOOP = PublishedLoop(
    (1.0,),
    (1.0, -1.0),
    (
        0.000000159999999997,
        425.139016798282,
        12759360.3435794,
        2177265816.24752,
        15397169621.0792,
        13390582022.4634,
    ),
    (
        1.0,
        10220.025650291,
        2223036.53931794,
        130015139.095807,
        179886508.373335,
        126912699.221052,
    ),
    "[Marques], fragility chapter: 5th-order H-infinity controller for 1/(s - 1)",
)


def _dec(value: float, decimals: int, key: str, quantity: str, source: str) -> Published:
    """A number printed rounded to ``decimals`` decimals."""
    return Published(key, quantity, value, 0.5 * 10.0**-decimals, f"{decimals} decimals", source)


def _sig(value: float, key: str, quantity: str, source: str, printed: str) -> Published:
    """A number printed as ``printed`` (its digits set the tolerance: half a unit of the last)."""
    mantissa = printed.lstrip("-").split("e")[0]
    decimals = len(mantissa.partition(".")[2])
    exponent = int(printed.split("e")[1]) if "e" in printed else 0
    tol = 0.5 * 10.0 ** (exponent - decimals)
    return Published(key, quantity, value, tol, f"printed {printed}", source)


def _about(
    value: float, rel: float, key: str, quantity: str, source: str, reason: str | None = None
) -> Published:
    """A number printed as "about": read to +-``rel`` of itself."""
    tol = rel * abs(value)
    return Published(key, quantity, value, tol, f"'about' (+-{tol:.3g})", source, reason=reason)


def _outcome(key: str, quantity: str, source: str, reason: str | None = None) -> Published:
    """A stated yes-outcome (1 yes, 0 no)."""
    return Published(key, quantity, 1.0, 0.0, "stated outcome (1 yes, 0 no)", source, reason=reason)


_B_LIN = "[Bhadra] linear model about q = (90 deg, 0), rad units"
_B_DEG = "[Bhadra] linear model rescaled to degrees (sx = 180/pi I4)"
_B_LQR = "[Bhadra] LQR with integral action, Q = diag(1,1,1,1,0,0), R = 1e-4 I: step responses"
_B_LTR = "[Bhadra] LQG/LTR, mu = 0.1: step responses"
_LTR_REASON = (
    "reproduced as specified, the mu = 0.1 target loop itself overshoots 37 % / 30 % with "
    "2.6 / 3.3 s settling (the recovered loop more); the upright arm's real unstable poles "
    "(+2.04, +1.28 rad/s) force a sign change of the tracking error, so some overshoot is "
    "unavoidable; mu = 0.001 gives 9 % / 6.5 % (armbench.baselines.lqg)"
)
_K_LIN = "[Khan] linear model about q = (0, 0) with friction, printed truncated to 2 decimals"
_K_W = "[Khan] loop-shaping weights W1, W2"
_M_PLANT = "[Marques] identified plant G(s) = 0.4127 / (0.0138 s^2 + 0.0402 s +- 1)"
_M_CTRL = "[Marques] published design-2 controller table"

_ENTRIES: list[Published] = []


def _add(*entries: Published) -> None:
    _ENTRIES.extend(entries)


# ------------------------------------------------------------------------------ [Bhadra]
for (i, j), v in {(2, 0): 4.0421, (2, 1): 0.6419, (3, 0): 0.4017, (3, 1): 1.7479}.items():
    _add(_dec(v, 4, f"bhadra/A[{i},{j}]", f"A[{i},{j}] (1/s^2)", _B_LIN))
for (i, j), v in {(2, 0): 0.0043, (2, 1): -0.0017, (3, 0): -0.0017, (3, 1): 0.0088}.items():
    _add(_dec(v, 4, f"bhadra/B[{i},{j}]", f"B[{i},{j}] (rad/s^2 per N m)", _B_LIN))
for (i, j), v in {(2, 0): 0.2482, (2, 1): -0.0983, (3, 0): -0.0983, (3, 1): 0.5066}.items():
    _add(_dec(v, 4, f"bhadra/B_deg[{i},{j}]", f"B[{i},{j}] (deg/s^2 per N m)", _B_DEG))
_add(
    _dec(2.0370, 4, "bhadra/pole_fast", "open-loop pole pair +-p, fast (rad/s)", _B_DEG),
    _dec(1.2808, 4, "bhadra/pole_slow", "open-loop pole pair +-p, slow (rad/s)", _B_DEG),
)
for (i, j), v in {(0, 0): -0.0730, (0, 1): 0.0730, (1, 0): 0.0730, (1, 1): -0.3066}.items():
    _add(_dec(v, 4, f"bhadra/dc_gain[{i},{j}]", f"DC gain C(-A)^-1 B [{i},{j}] (deg/N m)", _B_DEG))
_add(
    _dec(0.3276, 4, "bhadra/dc_sv_max", "largest singular value of the DC gain", _B_DEG),
    _dec(0.0521, 4, "bhadra/dc_sv_min", "smallest singular value of the DC gain", _B_DEG),
    _about(
        30.0, 0.25, "bhadra/lqr_overshoot_q1", "LQR, 1 deg step on theta1: overshoot (%)", _B_LQR
    ),
    _about(
        3.0, 0.30, "bhadra/lqr_settling_q1", "LQR, 1 deg step on theta1: 2 % settling (s)", _B_LQR
    ),
    _about(
        20.0, 0.25, "bhadra/lqr_overshoot_q2", "LQR, 1 deg step on theta2: overshoot (%)", _B_LQR
    ),
    _about(
        2.5, 0.30, "bhadra/lqr_settling_q2", "LQR, 1 deg step on theta2: 2 % settling (s)", _B_LQR
    ),
    Published(
        "bhadra/ltr_overshoot_q1",
        "LQG/LTR, 1 deg step on theta1: overshoot (%)",
        10.0,
        0.0,
        "upper bound ('less than 10 %')",
        _B_LTR,
        bound="at_most",
        reason=_LTR_REASON,
    ),
    _about(
        2.0,
        0.30,
        "bhadra/ltr_settling_q1",
        "LQG/LTR, theta1 step: 2 % settling (s)",
        _B_LTR,
        reason=_LTR_REASON,
    ),
    _about(
        2.5,
        0.30,
        "bhadra/ltr_settling_q2",
        "LQG/LTR, theta2 step: 2 % settling (s)",
        _B_LTR,
        reason=_LTR_REASON,
    ),
)

_add(
    _about(1275.0, 0.5 / 1275, "bhadra/gravity_q1", "static gravity torque, joint 1, arm "
           "horizontal (N m)", "[Bhadra] parameter table (the static torque it implies)",
           reason="the equations that reproduce [Bhadra]'s printed A (A[2,0] = 4.0421) give "
           "(m1 lc1 + (mm2 + m2) a1 + m2 lc2) g = 105 kg m * g = 1030 N m; 1275 N m "
           "(130 kg m * g) is not consistent with that linearisation"),
    _about(245.0, 0.5 / 245, "bhadra/gravity_q2", "static gravity torque, joint 2, arm "
           "horizontal (N m)", "[Bhadra] parameter table (m2 lc2 g)"),
)  # fmt: skip

# [Bhadra]'s LQR design itself (eq. 20, 21, Table 3): state (z1, z2, theta1, theta2, theta1dot,
# theta2dot) in deg s, deg, deg/s; input in N m
_B_G = "[Bhadra] eq. 20: LQR gain G = R^-1 B^T K, u = -G x, degree units"
_B_K = "[Bhadra] eq. 21: CARE solution K (symmetric), degree units"
_B_POLES = "[Bhadra] Table 3: closed-loop poles of the LQR design"
_B_G_UNITS = ("N m/(deg s)", "N m/(deg s)", "N m/deg", "N m/deg", "N m s/deg", "N m s/deg")
BHADRA_LQR_GAIN = (
    (99.9999, 0.1717, 150.4323, 8.7327, 36.1025, 4.9309),
    (-0.1717, 99.9999, 8.2977, 125.1246, 4.8458, 22.9240),
)
BHADRA_LQR_CARE = (
    (1.3245, 0.0424, 0.3609, 0.0489, 0.0436, 0.0084),
    (0.0424, 1.2085, 0.0491, 0.2293, 0.0085, 0.0214),
    (0.3609, 0.0491, 0.4365, 0.0661, 0.0663, 0.0145),
    (0.0489, 0.2293, 0.0661, 0.2578, 0.0144, 0.0275),
    (0.0436, 0.0085, 0.0663, 0.0144, 0.0162, 0.0041),
    (0.0084, 0.0214, 0.0145, 0.0275, 0.0041, 0.0053),
)
for i, gains in enumerate(BHADRA_LQR_GAIN):
    for j, v in enumerate(gains):
        _add(_dec(v, 4, f"bhadra/lqr_G[{i},{j}]", f"LQR gain G[{i},{j}] ({_B_G_UNITS[j]})", _B_G))
for i, care_row in enumerate(BHADRA_LQR_CARE):
    for j in range(i, 6):  # the upper triangle (K is symmetric; the printout is too)
        _add(_dec(care_row[j], 4, f"bhadra/lqr_K[{i},{j}]", f"CARE solution K[{i},{j}]", _B_K))
#: Table 3, one row per pole (pair): name -> (Re, Im or None, zeta, omega_n, tau) as printed
_B_TABLE3 = {
    "fast_pair": ("-5.25", "5.14", "0.715", "7.35", "0.190"),
    "slow_pair": ("-3.56", "3.01", "0.764", "4.66", "0.281"),
    "real_slow": ("-0.989", None, "1.00", "0.989", "1.01"),
    "real_fast": ("-1.00", None, "1.00", "1.00", "1.00"),
}
_B_POLE_WHAT = {
    "fast_pair": "complex pair of larger omega_n",
    "slow_pair": "complex pair of smaller omega_n",
    "real_slow": "slower real pole",
    "real_fast": "faster real pole",
}
for name, printed in _B_TABLE3.items():
    for field, text, unit in zip(
        ("re", "im", "zeta", "wn", "tau"), printed, ("1/s", "rad/s", "-", "rad/s", "s"), strict=True
    ):
        if text is not None:
            _add(
                _sig(float(text), f"bhadra/lqr_pole_{name}.{field}",
                     f"LQR closed-loop {_B_POLE_WHAT[name]}: {field} ({unit})", _B_POLES, text)
            )  # fmt: skip

# [Bhadra]'s LQG/LTR target loop, mu = 0.1 (eq. 24, 25), degree units
_B_LTR_T = "[Bhadra] LQG/LTR, mu = 0.1: target-loop design"
for k, text in enumerate(("-3.1623", "-3.1623", "-2.0370", "-2.0370", "-1.2808", "-1.2808")):
    _add(
        _sig(float(text), f"bhadra/ltr_target_pole_{k + 1}", f"LQG/LTR target closed-loop pole "
             f"lambda(A - H_f C) no. {k + 1}, ascending (1/s)", f"{_B_LTR_T}, eq. 24", text)
    )  # fmt: skip
for k, text in enumerate(("-2.0370", "-1.2808", "-0.888", "-0.7088")):
    reason = None
    if text == "-0.888":
        reason = (
            "armbench's target loop has this zero at -0.8888 (its other three zeros agree to "
            "the 4 printed decimals), which rounds to -0.889: the document's -0.888 is it "
            "truncated, one unit in the last printed digit"
        )
    entry = _sig(
        float(text),
        f"bhadra/ltr_target_zero_{k + 1}",
        f"LQG/LTR target-loop transmission zero no. {k + 1}, ascending (1/s)",
        f"{_B_LTR_T}, eq. 25",
        text,
    )
    _add(replace(entry, reason=reason))

# ------------------------------------------------------------------------------ [Khan]
_KHAN_A = {(2, 2): -19.73, (2, 3): 36.18, (3, 2): 24.12, (3, 3): -99.78}
_KHAN_B = {(2, 0): 0.98, (2, 1): -1.20, (3, 0): -1.20, (3, 1): 3.32}
for name, table, unit in (("A", _KHAN_A, "1/s"), ("B", _KHAN_B, "rad/s^2 per N m")):
    for (i, j), v in table.items():
        _add(
            Published(
                f"khan/{name}[{i},{j}]", f"{name}[{i},{j}] ({unit})", v, 0.01,
                "2 decimals, truncated", _K_LIN,
            )
        )  # fmt: skip
for ch, (a1, a0, t) in enumerate(KHAN_W1):
    for label, v in (("a1", a1), ("a0", a0), ("tau", t)):
        _add(
            _sig(v, f"khan/W1[{ch},{ch}].{label}",
                 f"W1[{ch},{ch}] = (a1 s + a0)/(s (tau s + 1)): {label}", _K_W, f"{v:g}")
        )  # fmt: skip
_add(
    _sig(0.01, "khan/W2", "W2 = w I2: w", _K_W, "0.01"),
    Published(
        "khan/epsilon_ok",
        "optimal stability margin eps_max with [Khan]'s weights (weights fail below 0.25)",
        0.25,
        0.0,
        "lower bound (eps >= 0.25 means the weights succeeded)",
        "[Khan] McFarlane-Glover procedure: the weights are acceptable if eps > 0.25",
        bound="at_least",
    ),
    _about(13.7, 0.05 / 13.7, "khan/gravity_q1", "static gravity torque, joint 1, arm "
           "horizontal (N m)", "[Khan] parameter table (links 0.6/0.4 m, 2/1 kg)"),
    _about(2.0, 0.05 / 2.0, "khan/gravity_q2", "static gravity torque, joint 2, arm "
           "horizontal (N m)", "[Khan] parameter table (links 0.6/0.4 m, 2/1 kg)"),
    _sig(3.0, "khan/w_delta_b1", "uncertainty weight W_delta = (b1 s + b0)/(s + a0): b1",
         "[Khan] input-multiplicative uncertainty weight", "3"),
    _sig(2.843, "khan/w_delta_b0", "uncertainty weight W_delta: b0",
         "[Khan] input-multiplicative uncertainty weight", "2.843"),
    _sig(28.43, "khan/w_delta_a0", "uncertainty weight W_delta: a0",
         "[Khan] input-multiplicative uncertainty weight", "28.43"),
    Published(
        "khan/robust_mu",
        "robust stability against W_delta: peak mu of the loop-shaping design",
        1.0,
        0.0,
        "upper bound ('mu < 1 at all frequencies')",
        "[Khan] mu-analysis of the loop-shaping design",
        bound="at_most",
    ),
    _about(30.0, 0.25, "khan/recovery_constant", "constant 100 N m disturbance at both joints: "
           "time until the error is back to zero (s; armbench: 1 % of its peak, linear model)",
           "[Khan] constant-disturbance experiment",
           reason="armbench's design uses [Khan]'s weights without the decoupling pre/post "
           "compensators (the paper does not say where they are applied), on the "
           "linearisation, recovers in about half the time (the same order); 'about' is read as "
           "+-25 %, as for [Bhadra]'s overshoots"),
)  # fmt: skip

_K_GAMMA = "[Khan] McFarlane-Glover design with its weights: the performance index achieved"
_K_GAMMA_REASON = (
    "armbench designs with [Khan]'s weights on the plant itself, leaving the decoupling "
    "compensators U, V out (the paper does not say where they are applied), and gets the "
    "larger gamma_min = 1/eps_max that the transcription expects of such a design; the one- and "
    "two-sided placements of U, V tried (U G V, V G U, G U, G V, U G, V G) give larger values "
    "still (2.8 to 3.6), none the printed one"
)
_add(
    Published("khan/gamma_min", "optimal McFarlane-Glover index gamma_min = 1/eps_max", 2.565,
              5e-4, "3 decimals", _K_GAMMA, reason=_K_GAMMA_REASON),
    Published("khan/epsilon_max", "optimal stability margin eps_max = 1/gamma", 0.390, 5e-4,
              "3 decimals ('about')", _K_GAMMA, reason=_K_GAMMA_REASON),
)  # fmt: skip

# ------------------------------------------------------------------------------ [Marques]
_add(
    _dec(0.4127, 4, "marques/plant_gain", "plant numerator (V/V), hanging", _M_PLANT),
    _dec(0.0138, 4, "marques/plant_s2", "plant s^2 coefficient (s^2), hanging", _M_PLANT),
    _dec(0.0402, 4, "marques/plant_s1", "plant s coefficient (s), hanging", _M_PLANT),
    _dec(0.0138, 4, "marques/plant_s2_inverted", "plant s^2 coefficient (s^2), inverted", _M_PLANT),
    _dec(0.0402, 4, "marques/plant_s1_inverted", "plant s coefficient (s), inverted", _M_PLANT),
    _dec(-1.0, 4, "marques/plant_s0_inverted", "plant constant coefficient, inverted", _M_PLANT),
    _dec(-1.4565, 4, "marques/pole_hanging_re", "hanging poles: real part (rad/s)", _M_PLANT),
    _dec(8.3870, 4, "marques/pole_hanging_im", "hanging poles: imaginary part (rad/s)", _M_PLANT),
    _dec(7.1798, 4, "marques/pole_inverted_unstable", "inverted: unstable pole (rad/s)", _M_PLANT),
    _dec(-10.0928, 4, "marques/pole_inverted_stable", "inverted: stable pole (rad/s)", _M_PLANT),
    _dec(1.1077, 4, "marques/pot_gain", "potentiometer gain 6.96 V / 2 pi (V/rad)",
         "[Marques] rig: potentiometer, 0-360 deg to 0-6.96 V"),
)  # fmt: skip
_PRINTED = {  # coefficient tables as printed (digits set the precision)
    "continuous": (CONTINUOUS_NUM, CONTINUOUS_DEN, "s"),
    "1ms": (DISCRETE_1MS_NUM, DISCRETE_1MS_DEN, "z"),
    "20ms": (DISCRETE_20MS_NUM, DISCRETE_20MS_DEN, "z"),
}
for variant, (num, den, var) in _PRINTED.items():
    where = _M_CTRL if variant == "continuous" else f"[Marques] discrete controller, {variant}"
    for letter, coeffs in (("q", num), ("p", den)):
        for k, c in enumerate(coeffs):
            power = len(coeffs) - 1 - k
            _add(
                _sig(c, f"marques/{variant}_{letter}{power}",
                     f"{variant} controller {letter}{power} ({var}^{power} coefficient)",
                     where, repr(float(c)) if variant == "continuous" else f"{c:.10g}")
            )  # fmt: skip
_M_STEPS = "[Marques] simulated steps with the 1 ms controller, input within +-10 V"
for region, steps in (("stable", (1.0, 2.0, 3.0, 4.0)), ("inverted", (1.0, 1.5, 1.7))):
    for v in steps:
        _add(_outcome(f"marques/holds_{region}_{v:g}V", f"1 ms controller holds a {v:g} V step "
                      f"about the {region} pose", _M_STEPS))  # fmt: skip
_add(
    _about(1.7, 0.5 / 17, "marques/inverted_limit_v", "largest inverted step held (V; armbench: "
           "0.1 V grid)", _M_STEPS,
           reason="the simulated arm holds steps up to 2.0 V about the inverted pose (2.1 V "
           "is lost); the document's 'about 1.7 V' comes from its own simulation, whose "
           "model details (amplifier, friction) it does not give"),
    _outcome("marques/20ms_holds_stable", "20 ms controller holds the arm in the stable region",
             "[Marques] experiments at T = 20 ms",
             reason="the 20 ms controller as printed has a pole at |z| = 1.024, outside the unit "
             "circle: the controller itself is unstable, and in simulation its unstable mode "
             "grows until the +-10 V limit loses the arm (the real rig's behaviour is not "
             "reproduced)"),
    _outcome("marques/perturbed_holds", "perturbed controller (q6, q5 +200 %, p6 +300 %) holds "
             "the 1 V steps like the nominal one", "[Marques] perturbed-controller experiment"),
    _outcome("marques/perturbed_stable_beyond_rho", "perturbed controller's linear loop stays "
             "stable although the perturbation exceeds rho (both linear models)",
             "[Marques] fragility chapter"),
)  # fmt: skip

# [Marques]' parametric stability margin of the design-2 controller (continuous time). The
# document sweeps omega on a uniform grid and prints the grid point of least norm; its printed
# frequencies (14.21, 173.85 rad/s) give the grid step, 0.01 rad/s.
_M_PSM = "[Marques] fragility chapter: l2 parametric stability margin of the design-2 controller"
_M_PSM_FLOAT = 1e-14  # relative: float64 evaluations of one formula agree to a few tens of ulps
_M_HANGING_REASON = (
    "the printed margins are those of the inverted model 0.4127/(0.0138 s^2 + 0.0402 s - 1) "
    "(the rows above, which match to every printed digit); on the hanging model "
    "(+1) the same sweep gives about 1.006e4 at 18.21 rad/s to 20 rad/s and 18.7336 at "
    "173.85 rad/s to 500 rad/s"
)


def _ratio_entry(key: str, quantity: str, value: float, parts: list[tuple[float, float]],
                 source: str) -> Published:  # fmt: skip
    """A printed ratio of printed numbers: its tolerance propagated from theirs (relative sum)."""
    rel = sum(tol / abs(v) for v, tol in parts)
    return Published(key, quantity, value, rel * abs(value),
                     f"ratio of printed numbers (+-{rel:.2g} relative)", source)  # fmt: skip


_add(
    Published("marques/psm_rho_20", "rho, jw-axis sweep to 20 rad/s (0.01 rad/s grid), inverted "
              "model", 1.549768958908020e4, _M_PSM_FLOAT * 1.549768958908020e4,
              "printed 1.549768958908020e4, 16 digits (compared to 1e-14 relative, float64)",
              _M_PSM),
    _dec(14.21, 2, "marques/psm_omega_20", "frequency of the 20 rad/s sweep's minimum (rad/s)",
         _M_PSM),
    _dec(18.73769664, 8, "marques/psm_rho", "rho, jw-axis sweep to 500 rad/s (0.01 rad/s grid), "
         "inverted model", _M_PSM),
    _dec(173.85, 2, "marques/psm_omega", "frequency of the 500 rad/s sweep's minimum (rad/s)",
         _M_PSM),
    _sig(24832734896.0, "marques/psm_c0_norm", "l2 norm of p0, the controller's 14 coefficients",
         _M_PSM, "24832734896"),
    _ratio_entry("marques/psm_rho_relative", "rho / l2 norm of p0, inverted", 7.54556303055615e-10,
                 [(18.73769664, 5e-9), (24832734896.0, 0.5)], _M_PSM),
    Published("marques/psm_rho_20_hanging", "rho, sweep to 20 rad/s as above, hanging model",
              1.549768958908020e4, _M_PSM_FLOAT * 1.549768958908020e4,
              "printed 1.549768958908020e4 (compared to 1e-14 relative)", _M_PSM,
              reason=_M_HANGING_REASON),
    replace(_dec(18.73769664, 8, "marques/psm_rho_hanging", "rho, sweep to 500 rad/s as "
                 "above, hanging model", _M_PSM), reason=_M_HANGING_REASON),
    replace(_dec(907.53448, 5, "marques/psm_perturbed_norm", "norm of the perturbation "
                 "q6, q5 +200 %, p6 +300 % that leaves the loop stable", _M_PSM),
            reason="the stated perturbation (Delta q6 = 2 q6, Delta q5 = 2 q5, Delta p6 = 3 p6) "
            "has norm 907.53722; +200 % on p6 would give 907.53447, nearer the printed "
            "907.53448 but not it either (the document's perturbation is not fully stated)"),
)  # fmt: skip

#: [Marques]' second printing of the second test loop's controller (q2, q1, p3 differ)
MARQUES_PSM_LOOP_SECOND_PRINTING = PublishedLoop(
    MARQUES_PSM_LOOP.plant_num,
    MARQUES_PSM_LOOP.plant_den,
    (
        *MARQUES_PSM_LOOP.controller_num[:3],
        2177265316.24752,
        15397169521.0792,
        MARQUES_PSM_LOOP.controller_num[5],
    ),
    (
        *MARQUES_PSM_LOOP.controller_den[:2],
        2221036.53931794,
        *MARQUES_PSM_LOOP.controller_den[3:],
    ),
    "[Marques], fragility chapter: the same controller printed a second time, other digits",
)
_M_PSM2 = "[Marques] second margin test loop, plant 1/(s - 1), 5th-order H-infinity controller"
_M_PSM2_STEP = f"{_M_PSM2}: unit step response"
_L2 = "second test loop: "
_add(
    _about(20.0, 0.25, "marques/psm2_overshoot", f"{_L2}unit step: overshoot (%)", _M_PSM2_STEP),
    _about(0.7, 0.30, "marques/psm2_settling", f"{_L2}unit step: 2 % settling (s)", _M_PSM2_STEP,
           reason="the loop of the printed controller settles into the 2 % band in 0.43 s "
           "(0.38 s into 5 %): faster than 'about 0.7 s', which the document reads off its "
           "step plot"),
    _dec(147.2265312, 7, "marques/psm2_rho", f"{_L2}rho, jw-axis sweep (0.1 rad/s grid)",
         _M_PSM2),
    _dec(117.7, 1, "marques/psm2_omega", f"{_L2}frequency of rho's minimum (rad/s)", _M_PSM2),
    _sig(20522829808.0, "marques/psm2_c0_norm", f"{_L2}l2 norm of p0 (12 coefficients)",
         _M_PSM2, "20522829808"),
    _ratio_entry("marques/psm2_rho_relative", f"{_L2}rho / l2 norm of p0", 7.173792921218382e-9,
                 [(147.2265312, 5e-8), (20522829808.0, 0.5)], _M_PSM2),
    _dec(-3.0582, 4, "marques/psm2_dq5", f"{_L2}destabilising perturbation Delta q5", _M_PSM2),
    _dec(147.1632, 4, "marques/psm2_dp5", f"{_L2}destabilising perturbation Delta p5", _M_PSM2),
    _sig(1911404003.0, "marques/psm2_dq5_pct", f"{_L2}abs(Delta q5 / q5) (%)", _M_PSM2,
         "1911404003"),
    _sig(14716.0, "marques/psm2_dp5_pct", f"{_L2}abs(Delta p5 / p5) (%)", _M_PSM2, "14716"),
    _outcome("marques/psm2_below_100pct_stable", f"{_L2}no perturbation below 100 % of each "
             "coefficient destabilises (armbench: the 4096 vertices of the +-99 % box and 2000 "
             "random points in it, all stable?)", _M_PSM2,
             reason="not so with the printed controller: q2 alone lowered by 86 % destabilises "
             "the loop (q1 by 95 %, p3 by 92 %, p2 by 89 %), and so do 64 of the 4096 vertices "
             "of the +-50 % box (every vertex of the +-45 % box is stable); what holds is that "
             "the minimum-norm perturbation rho is thousands of percent of q5 and p5"),
    replace(_dec(147.2265312, 7, "marques/psm2_rho_second_printing", f"{_L2}rho with the "
                 "controller's second printing (q2, q1, p3 other digits)", _M_PSM2),
            reason="the document's second printing of the controller (q2 2177265316.24752, q1 "
            "15397169521.0792, p3 2221036.53931794) gives rho = 147.0822; the first printing "
            "(the table armbench uses, MARQUES_PSM_LOOP) reproduces rho, its frequency and "
            "the l2 norm of p0 to every printed digit"),
)  # fmt: skip

# ------------------------------------------------------------------------------ [CS223A]
_C_BLOCK = "[CS223A] 1-DOF block 4 xdd + 20 xd + 25 x = f, PD for stiffness 36, critical damping"
_C_PART = "[CS223A] block with Coulomb friction, partitioned control, stiffness 36"
_C_RR = "[CS223A] RR arm, computed torque, natural frequencies 10 and 20 rad/s, critical damping"
_add(
    _sig(11.0, "cs223a/pd_kp", "PD gain kp (N/m)", _C_BLOCK, "11"),
    _sig(4.0, "cs223a/pd_kv", "PD gain kv (N s/m)", _C_BLOCK, "4"),
    _sig(9.0, "cs223a/block_kp", "partitioned gain kp' (1/s^2)", _C_PART, "9"),
    _sig(6.0, "cs223a/block_kv", "partitioned gain kv' (1/s)", _C_PART, "6"),
    _dec(0.111, 3, "cs223a/block_sse", "steady-state error under a constant force 4 (m)", _C_PART),
    _sig(100.0, "cs223a/rr_kp1", "Kp joint 1 (1/s^2)", _C_RR, "100"),
    _sig(400.0, "cs223a/rr_kp2", "Kp joint 2 (1/s^2)", _C_RR, "400"),
    _sig(20.0, "cs223a/rr_kv1", "Kv joint 1 (1/s)", _C_RR, "20"),
    _sig(40.0, "cs223a/rr_kv2", "Kv joint 2 (1/s)", _C_RR, "40"),
    _sig(5.0, "cs223a/rr_m11_q2_0", "RR mass matrix M11 at q2 = 0 (kg m^2)",
         "[CS223A] RR arm M(q) = [[4 + c2, 1 + c2], [1 + c2, 1]]", "5"),
    _sig(3.0, "cs223a/rr_m11_q2_180", "RR mass matrix M11 at q2 = 180 deg (kg m^2)",
         "[CS223A] RR arm M(q) = [[4 + c2, 1 + c2], [1 + c2, 1]]", "3"),
    _sig(1.0, "cs223a/rr_m22_q2_180", "RR mass matrix M22 at q2 = 180 deg (kg m^2)",
         "[CS223A] RR arm M(q) = [[4 + c2, 1 + c2], [1 + c2, 1]]", "1"),
    Published("cs223a/rr_sse1", "RR steady-state error joint 1 under tau = (2, 4) N m at "
              "q2 = 180 deg (rad), from M(q) Kp e = tau", 2 / 300, 2 / 300 * 1e-3,
              "exact relation (simulated to 0.1 %)", "[CS223A] computed-torque disturbance "
              "problem: M(q) Kp e = tau_dist"),
    Published("cs223a/rr_sse2", "RR steady-state error joint 2 under tau = (2, 4) N m at "
              "q2 = 180 deg (rad), from M(q) Kp e = tau", 4 / 400, 4 / 400 * 1e-3,
              "exact relation (simulated to 0.1 %)", "[CS223A] computed-torque disturbance "
              "problem: M(q) Kp e = tau_dist"),
)  # fmt: skip

# ------------------------------------------------------------------------------ Keel-Bhattacharyya
_add(
    _dec(0.158139031, 9, "keel/rho", "l2 parametric stability margin rho", KEEL_EXAMPLE_1.source),
    _dec(14.2717, 4, "keel/omega", "frequency of the destabilising perturbation (rad/s)",
         KEEL_EXAMPLE_1.source),
)  # fmt: skip

#: every published number, by key
PUBLISHED: dict[str, Published] = {}
for _entry in _ENTRIES:
    if _entry.key in PUBLISHED:
        raise RuntimeError(f"duplicate published key {_entry.key!r}")
    if any(
        p.document == _entry.document and p.quantity == _entry.quantity for p in PUBLISHED.values()
    ):
        raise RuntimeError(f"{_entry.key!r}: another entry of its document has its quantity")
    if any("|" in text for text in (_entry.quantity, _entry.source, _entry.precision)):
        raise RuntimeError(f"{_entry.key!r}: '|' would split its markdown table cell")
    if _entry.document not in DOCUMENTS:
        raise RuntimeError(f"published key {_entry.key!r} names no known document")
    PUBLISHED[_entry.key] = _entry


def published(key: str) -> Published:
    """The published entry ``key`` (e.g. ``"keel/rho"``); a clear error for an unknown key."""
    try:
        return PUBLISHED[key]
    except KeyError:
        raise KeyError(unknown_name("published quantity", key, PUBLISHED)) from None


def value(key: str) -> float:
    """The published value of ``key``."""
    return published(key).value


def of_document(document: str) -> list[Published]:
    """The entries of one document, in table order."""
    if document not in DOCUMENTS:
        raise ValueError(unknown_name("document", document, DOCUMENTS))
    return [p for p in PUBLISHED.values() if p.document == document]


def marques_table(variant: Literal["continuous", "1ms", "20ms"]) -> tuple[list[float], list[float]]:
    """A printed [Marques] controller ``(numerator, denominator)``, highest power first."""
    if variant not in _PRINTED:
        raise ValueError(unknown_name("marques controller table", variant, _PRINTED))
    num, den, _ = _PRINTED[variant]
    return (
        [value(f"marques/{variant}_q{len(num) - 1 - k}") for k in range(len(num))],
        [value(f"marques/{variant}_p{len(den) - 1 - k}") for k in range(len(den))],
    )
