"""Physical parameter sets of the plants (frozen dataclasses, SI units).

Every plant is reduced to a short *lumped* coefficient vector that the compiled dynamics kernel
(:mod:`armbench.envs.kernels`) reads. The physical dataclasses below are the public, documented
form; :meth:`lumped` is the only place where physics constants are combined.

Sources (the equations and tables: ``docs/reference/plants.md``):

* ``bhadra``  -- [Bhadra] heavy geared two-link arm (Siciliano & Sciavicco general form).
* ``khan``    -- [Khan] light two-link arm with viscous friction.
* ``textbook-rr`` -- [CS223A] RR manipulator, ``M = [[4 + c2, 1 + c2], [1 + c2, 1]]``.
* ``marques`` -- [Marques] voltage-driven one-link arm, output in potentiometer volts.
* ``cs223a-block`` / ``cs223a-block-coulomb`` -- [CS223A] 1-DOF block.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Literal

import numpy as np
import numpy.typing as npt

from armbench._names import suggest as _suggest
from armbench._names import unknown_name as _unknown

PlantKind = Literal["two-link", "single-axis"]

#: Potentiometer gain of the [Marques] rig: 0-360 deg <-> 0-6.96 V, in V/rad.
MARQUES_POT_GAIN_V_PER_RAD = 6.96 / (2.0 * math.pi)

#: [Marques]'s identified interval model of the arm (docs/reference/plants.md),
#: ``G(s) = (0.4127 ± 0.0373) / ((0.0138 ± 0.0075) s² + (0.0402 ± 0.0276) s ± 1)`` in V/V with
#: the gravity term normalised to 1 (``+1`` hanging, ``-1`` inverted): each coefficient's
#: nominal value and half-width, ``Km`` [V/V], ``J`` [s²], ``B`` [s]. The nominal plant, the
#: randomisation preset and the vertex scenarios all read it.
MARQUES_INTERVAL: dict[str, tuple[float, float]] = {
    "Km": (0.4127, 0.0373),
    "J": (0.0138, 0.0075),
    "B": (0.0402, 0.0276),
}


def marques_interval_fractions() -> dict[str, float]:
    """Half-width over nominal of each coefficient of :data:`MARQUES_INTERVAL` (``Km`` 9.0 %,
    ``J`` 54.3 %, ``B`` 68.7 %), as fractions."""
    return {name: half / nominal for name, (nominal, half) in MARQUES_INTERVAL.items()}


#: Index of the plant kinds in the compiled kernel.
KIND_TWO_LINK = 0
KIND_SINGLE_AXIS = 1

# Layout of the lumped vector (shared by both plant kinds, unused slots are zero); the kernels
# read it through these names.
N_LUMPED = 16
#: two-link: M11 = alpha11 + beta11 c2, M12 = alpha12 + beta12 c2, M22 = alpha22 [kg m^2];
#: gravity gamma1 cos q1 + gamma12 cos(q1 + q2) [N m]; viscous fv, Coulomb fc (smoothed over
#: v_coulomb [rad/s]); actuator gains km; output gains out
P_ALPHA11, P_BETA11, P_ALPHA12, P_BETA12, P_ALPHA22, P_GAMMA1, P_GAMMA12 = range(7)
P_FV1, P_FV2, P_FC1, P_FC2, P_V_COULOMB, P_KM1, P_KM2, P_OUT1, P_OUT2 = range(7, 16)
#: single-axis ``J thdd + B thd + Fc tanh(thd / v) + k th + MgL sin th = Km f``, output gain
S_J, S_B, S_FC, S_K, S_MGL, S_KM, S_OUT_GAIN, S_V_COULOMB = range(8)


def _check_fields(obj: Any, positive: tuple[str, ...], nonnegative: tuple[str, ...]) -> None:
    """Raise ``ValueError`` naming the first non-finite, non-positive or negative field."""
    for f in fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise TypeError(
                f"{type(obj).__name__}.{f.name} must be a real number, got {type(value).__name__} "
                f"{value!r}"
            )
        if not math.isfinite(value):
            raise ValueError(f"{type(obj).__name__}.{f.name} must be finite, got {value!r}")
    for name in positive:
        if getattr(obj, name) <= 0.0:
            raise ValueError(
                f"{type(obj).__name__}.{name} must be > 0 (a mass, inertia, length or gain), "
                f"got {getattr(obj, name)!r}"
            )
    for name in nonnegative:
        if getattr(obj, name) < 0.0:
            raise ValueError(
                f"{type(obj).__name__}.{name} must be >= 0, got {getattr(obj, name)!r}"
            )


@dataclass(frozen=True)
class TwoLinkParams:
    """Two-link planar arm with geared motors, tip payload and friction ([Bhadra], [Khan]).

    ``q1`` is measured from the horizontal x axis, ``q2`` relative to link 1, both
    counter-clockwise; gravity points along -y.

    Attributes
    ----------
    a1, a2 : float
        Link lengths [m].
    lc1, lc2 : float
        Distance of each link's centre of mass from its joint [m].
    m1, m2 : float
        Link masses [kg].
    I1, I2 : float
        Link inertias about their centres of mass [kg m^2].
    kr1, kr2 : float
        Gear ratios of the joint motors [-].
    Im1, Im2 : float
        Rotor inertias [kg m^2].
    mm2 : float
        Mass of motor 2, sitting at joint 2 [kg].
    m3 : float
        Point payload at the tip [kg] (nominal 0 for both document arms).
    fv1, fv2 : float
        Viscous friction [N m s/rad].
    fc1, fc2 : float
        Coulomb friction [N m], smoothed as ``fc tanh(qd / v_coulomb)``.
    v_coulomb : float
        Velocity scale of the Coulomb smoothing [rad/s].
    g : float
        Gravitational acceleration [m/s^2].
    """

    a1: float
    a2: float
    lc1: float
    lc2: float
    m1: float
    m2: float
    I1: float
    I2: float
    kr1: float = 1.0
    kr2: float = 1.0
    Im1: float = 0.0
    Im2: float = 0.0
    mm2: float = 0.0
    m3: float = 0.0
    fv1: float = 0.0
    fv2: float = 0.0
    fc1: float = 0.0
    fc2: float = 0.0
    v_coulomb: float = 0.01
    g: float = 9.81

    kind: ClassVar[PlantKind] = "two-link"

    def __post_init__(self) -> None:
        _check_fields(
            self,
            positive=("a1", "a2", "m1", "m2", "I1", "I2", "kr1", "kr2", "v_coulomb"),
            nonnegative=("lc1", "lc2", "Im1", "Im2", "mm2", "m3", "fv1", "fv2", "fc1", "fc2", "g"),
        )
        self.lumped()  # checks that M(q) is positive definite

    def lumped(self) -> npt.NDArray[np.float64]:
        """Lumped coefficients ``M11 = alpha11 + beta11 c2`` etc. (see module docstring)."""
        d0 = (self.m2 * self.lc2 + self.m3 * self.a2) * self.a1
        alpha11 = (
            self.I1
            + self.m1 * self.lc1**2
            + self.kr1**2 * self.Im1
            + self.I2
            + self.m2 * (self.a1**2 + self.lc2**2)
            + self.Im2
            + self.mm2 * self.a1**2
            + self.m3 * (self.a1**2 + self.a2**2)
        )
        alpha12 = self.I2 + self.m2 * self.lc2**2 + self.kr2 * self.Im2 + self.m3 * self.a2**2
        alpha22 = self.I2 + self.m2 * self.lc2**2 + self.kr2**2 * self.Im2 + self.m3 * self.a2**2
        gamma1 = (self.m1 * self.lc1 + (self.mm2 + self.m2 + self.m3) * self.a1) * self.g
        gamma12 = (self.m2 * self.lc2 + self.m3 * self.a2) * self.g
        out = np.zeros(N_LUMPED)
        out[:16] = (
            alpha11,
            2.0 * d0,
            alpha12,
            d0,
            alpha22,
            gamma1,
            gamma12,
            self.fv1,
            self.fv2,
            self.fc1,
            self.fc2,
            self.v_coulomb,
            1.0,
            1.0,
            1.0,
            1.0,
        )
        return _checked_two_link(out, type(self).__name__)


@dataclass(frozen=True)
class LumpedTwoLinkParams:
    """Two-link arm given directly by its inertia coefficients (used by ``textbook-rr``).

    ``M = [[alpha11 + beta11 c2, alpha12 + beta12 c2], [., alpha22]]``,
    ``G = (gamma1 c1 + gamma12 c12, gamma12 c12)``; the Coriolis matrix is derived from ``M``
    with the Christoffel symbols, so energy is conserved. Units: kg m^2 and N m.
    """

    alpha11: float
    beta11: float
    alpha12: float
    beta12: float
    alpha22: float
    gamma1: float = 0.0
    gamma12: float = 0.0
    fv1: float = 0.0
    fv2: float = 0.0
    fc1: float = 0.0
    fc2: float = 0.0
    v_coulomb: float = 0.01

    kind: ClassVar[PlantKind] = "two-link"

    def __post_init__(self) -> None:
        _check_fields(
            self,
            positive=("alpha11", "alpha22", "v_coulomb"),
            nonnegative=("fv1", "fv2", "fc1", "fc2"),
        )
        self.lumped()  # checks that M(q) is positive definite

    def lumped(self) -> npt.NDArray[np.float64]:
        """Lumped coefficient vector for the kernel."""
        out = np.zeros(N_LUMPED)
        out[:16] = (
            self.alpha11,
            self.beta11,
            self.alpha12,
            self.beta12,
            self.alpha22,
            self.gamma1,
            self.gamma12,
            self.fv1,
            self.fv2,
            self.fc1,
            self.fc2,
            self.v_coulomb,
            1.0,
            1.0,
            1.0,
            1.0,
        )
        return _checked_two_link(out, type(self).__name__)


@dataclass(frozen=True)
class SingleAxisParams:
    """Single-axis plant ``J thdd + B thd + Fc sign(thd) + k th + MgL sin th = Km (u + d)``.

    Attributes
    ----------
    J : float
        Inertia [kg m^2] (or mass [kg] for the block).
    B : float
        Viscous friction [N m s/rad].
    Fc : float
        Coulomb friction [N m], smoothed as ``Fc tanh(thd / v_coulomb)``.
    k : float
        Spring stiffness [N m/rad].
    MgL : float
        Gravity torque amplitude [N m]; the angle is measured from hanging straight down.
    Km : float
        Actuator gain [N m per input unit] (N m/V for ``marques``).
    output_gain : float
        Sensor gain [output unit per rad] (V/rad for the ``marques`` potentiometer).
    v_coulomb : float
        Velocity scale of the Coulomb smoothing [rad/s].
    """

    J: float
    B: float = 0.0
    Fc: float = 0.0
    k: float = 0.0
    MgL: float = 0.0
    Km: float = 1.0
    output_gain: float = 1.0
    v_coulomb: float = 0.01

    kind: ClassVar[PlantKind] = "single-axis"

    def __post_init__(self) -> None:
        _check_fields(self, positive=("J", "v_coulomb"), nonnegative=("B", "Fc", "k", "MgL"))
        for name in ("Km", "output_gain"):
            if getattr(self, name) == 0.0:
                raise ValueError(f"SingleAxisParams.{name} must be nonzero, got 0.0")

    def lumped(self) -> npt.NDArray[np.float64]:
        """Lumped coefficient vector for the kernel."""
        out = np.zeros(N_LUMPED)
        out[:8] = (
            self.J,
            self.B,
            self.Fc,
            self.k,
            self.MgL,
            self.Km,
            self.output_gain,
            self.v_coulomb,
        )
        return out


Params = TwoLinkParams | LumpedTwoLinkParams | SingleAxisParams

#: Largest magnitude of a lumped two-link coefficient (SI units; the plants' are below 1e3).
MAX_LUMPED = 1e12


def _checked_two_link(p: npt.NDArray[np.float64], name: str) -> npt.NDArray[np.float64]:
    """Check that ``M(q)`` is positive definite for every ``q2`` (det > 0 at c2 = ±1), after
    checking that every lumped coefficient is finite and within :data:`MAX_LUMPED`."""
    big = ~np.isfinite(p) | (np.abs(p) > MAX_LUMPED)
    if np.any(big):
        raise ValueError(
            f"{name}: a lumped coefficient is {p[big][0]:.4g}, beyond +-{MAX_LUMPED:g} (SI "
            "units): the dynamics cannot be represented; check the masses, lengths and inertias"
        )
    for c2 in (-1.0, 1.0, -p[P_BETA12] / p[P_BETA11] if p[P_BETA11] != 0 else 0.0):
        c2 = min(1.0, max(-1.0, c2))
        m11 = p[P_ALPHA11] + p[P_BETA11] * c2
        m12 = p[P_ALPHA12] + p[P_BETA12] * c2
        if m11 <= 0.0 or m11 * p[P_ALPHA22] - m12**2 <= 0.0:
            raise ValueError(
                f"{name}: the mass matrix is not positive definite at cos(q2) = {c2:+.3f} "
                f"(M11 = {m11:.4g}, det = {m11 * p[P_ALPHA22] - m12**2:.4g}); check the masses and "
                "inertias"
            )
    return p


PARAMETER_SETS: dict[str, Params] = {
    # [Bhadra]'s parameter table (docs/reference/plants.md): heavy geared arm, no friction.
    "bhadra": TwoLinkParams(
        a1=1.0,
        a2=1.0,
        lc1=0.5,
        lc2=0.5,
        m1=50.0,
        m2=50.0,
        I1=10.0,
        I2=10.0,
        kr1=100.0,
        kr2=100.0,
        Im1=0.01,
        Im2=0.01,
        mm2=5.0,
        g=9.81,
    ),
    # [Khan]: light arm with viscous friction Fv = diag(20, 30) N m s/rad.
    "khan": TwoLinkParams(
        a1=0.6,
        a2=0.4,
        lc1=0.3,
        lc2=0.2,
        m1=2.0,
        m2=1.0,
        I1=0.5,
        I2=0.5,
        fv1=20.0,
        fv2=30.0,
        g=9.8062,
    ),
    # [CS223A] RR manipulator, M = [[4 + c2, 1 + c2], [1 + c2, 1]], no gravity, no friction.
    "textbook-rr": LumpedTwoLinkParams(
        alpha11=4.0, beta11=1.0, alpha12=1.0, beta12=1.0, alpha22=1.0
    ),
    # [Marques] one-link arm, normalised MgL = 1 N m; Km = 0.4127 / A so that the V->V DC gain
    # of the hanging model is 0.4127.
    "marques": SingleAxisParams(
        J=MARQUES_INTERVAL["J"][0],
        B=MARQUES_INTERVAL["B"][0],
        MgL=1.0,
        Km=MARQUES_INTERVAL["Km"][0] / MARQUES_POT_GAIN_V_PER_RAD,
        output_gain=MARQUES_POT_GAIN_V_PER_RAD,
    ),
    # [CS223A] 1-DOF block 4 xdd + 20 xd + 25 x = f (units: kg, N s/m, N/m, N, m).
    "cs223a-block": SingleAxisParams(J=4.0, B=20.0, k=25.0),
    # [CS223A] block with Coulomb friction 4 xdd + 30 sign(xd) + 25 x = f.
    "cs223a-block-coulomb": SingleAxisParams(J=4.0, Fc=30.0, k=25.0, v_coulomb=0.01),
}


@dataclass(frozen=True)
class PlantQuantities:
    """What a plant's coordinates, input and output physically are (for labels and drawings).

    Attributes
    ----------
    motion : {"rotary", "linear"}
        ``"rotary"``: the joints turn (positions in rad, drawn as links); ``"linear"``: the axis
        slides (position in m, drawn as a block on a rail).
    input_unit : str
        Unit of the actuator input: ``"N m"`` (joint torque), ``"N"`` (force) or ``"V"``
        (motor voltage).
    output_unit : str
        Unit of the measured output: ``"rad"``, ``"m"`` or ``"V"`` (potentiometer).
    """

    motion: Literal["rotary", "linear"]
    input_unit: str
    output_unit: str


#: The physical quantities of every parameter set of :data:`PARAMETER_SETS` (same keys).
PLANT_QUANTITIES: dict[str, PlantQuantities] = {
    "bhadra": PlantQuantities("rotary", "N m", "rad"),
    "khan": PlantQuantities("rotary", "N m", "rad"),
    "textbook-rr": PlantQuantities("rotary", "N m", "rad"),
    "marques": PlantQuantities("rotary", "V", "V"),
    "cs223a-block": PlantQuantities("linear", "N", "m"),
    "cs223a-block-coulomb": PlantQuantities("linear", "N", "m"),
}


def plant_quantities(name: str) -> PlantQuantities:
    """The :class:`PlantQuantities` of parameter set ``name``.

    Examples
    --------
    >>> plant_quantities("cs223a-block").input_unit
    'N'
    """
    if name not in PLANT_QUANTITIES:
        raise ValueError(_unknown("parameter set", name, PLANT_QUANTITIES))
    return PLANT_QUANTITIES[name]


def get_params(name: str, **overrides: float) -> Params:
    """Return the named parameter set with fields overridden.

    Parameters
    ----------
    name : str
        One of :data:`PARAMETER_SETS`.
    **overrides : float
        Field values to replace (SI units), e.g. ``m3=0.5`` for a 0.5 kg payload.

    Raises
    ------
    ValueError
        Unknown set name, unknown field, or an invalid value (the message names the field).
    """
    if name not in PARAMETER_SETS:
        raise ValueError(_unknown("parameter set", name, PARAMETER_SETS))
    return replace_params(PARAMETER_SETS[name], **overrides)


def replace_params(params: Params, **values: float) -> Params:
    """Return ``params`` with fields replaced (validated; unknown fields raise ``ValueError``)."""
    valid = [f.name for f in fields(params)]
    for key in values:
        if key not in valid:
            raise ValueError(
                f"{type(params).__name__} has no field {key!r}{_suggest(key, valid)}; valid "
                f"fields: {', '.join(valid)}"
            )
    return dataclasses.replace(params, **values)  # type: ignore[arg-type]


def scale_params(params: Params, factors: dict[str, float]) -> Params:
    """Return ``params`` with each named field multiplied by its factor (e.g. ``{"m2": 1.2}``)."""
    valid = [f.name for f in fields(params)]
    for key in factors:
        if key not in valid:
            raise ValueError(
                f"cannot scale unknown field {key!r} of {type(params).__name__}"
                f"{_suggest(key, valid)}"
            )
    return replace_params(params, **{k: getattr(params, k) * v for k, v in factors.items()})
