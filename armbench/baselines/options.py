"""Typed design options of the shipped classical baselines.

Every baseline's options are one frozen dataclass, so ``help()``, the docs and ``armbench
controllers`` show what a design accepts; ``armbench.baselines.make(name, env, **options)``
fills it by keyword (:func:`options_from_kwargs`: an unknown option is a :class:`DesignError`
naming the options). The evaluator runs a design with options as a controller entry of its own
(a factory ``lambda env: make("lqr", env, prefilter_rad_s=5)`` with a display name,
:mod:`armbench.evaluate.run.controllers`). ``None`` means "the plant's default" where the
default depends on the plant (the tables in :mod:`armbench.baselines.registry`).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

import numpy.typing as npt

from armbench.errors import DesignError

T = TypeVar("T")


def options_from_kwargs(name: str, defaults: T, kwargs: Mapping[str, Any]) -> T:
    """``defaults`` (a dataclass instance) with the options in ``kwargs`` replaced.

    Raises
    ------
    DesignError
        An option the dataclass does not have (the message lists the ones it has).
    """
    if not dataclasses.is_dataclass(defaults) or isinstance(defaults, type):
        raise TypeError(f"defaults must be a dataclass instance, got {defaults!r}")
    known = [f.name for f in dataclasses.fields(defaults)]
    unknown = sorted(set(kwargs) - set(known))
    if unknown:
        cls = type(defaults)
        raise DesignError(
            f"{name} got unknown design options {unknown}; its options are {known} "
            f"(see {cls.__module__}.{cls.__qualname__})"
        )
    return dataclasses.replace(defaults, **dict(kwargs))


def describe_options(
    name: str, cls: type, plant_tables: Mapping[str, Mapping[str, Any]] | None = None
) -> str:
    """Plain text of a baseline's design options: each option with its default, the options
    class's documentation, then the per-plant defaults it refers to (``registry.NAME`` in the
    documentation, looked up in ``plant_tables``: table name -> plant -> value). What
    ``armbench design NAME --help`` prints."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not an options dataclass")
    defaults = cls()
    lines = [f"design options of {name} ({cls.__module__}.{cls.__qualname__}):"]
    lines += [f"  {f.name} = {getattr(defaults, f.name)!r}" for f in dataclasses.fields(cls)]
    doc = inspect.cleandoc(cls.__doc__ or "")
    lines += ["", doc]
    tables = plant_tables or {}
    referred = dict.fromkeys(re.findall(r"registry\.([A-Z][A-Z0-9_]*)", doc))
    for table in (t for t in referred if t in tables):
        per_plant = ", ".join(f"{plant} {value!r}" for plant, value in tables[table].items())
        lines += ["", f"per-plant defaults, registry.{table}: {per_plant}"]
    return "\n".join(lines).rstrip()


@dataclass(frozen=True)
class PDOptions:
    """Options of ``pd``: independent-joint PD (plus gravity compensation on the arms).

    Attributes
    ----------
    omega_n : float or None
        Closed-loop natural frequency per joint [rad/s]; None: the plant's
        (``registry.DEFAULT_BANDWIDTH``).
    zeta : float
        Closed-loop damping ratio.
    closed_loop_stiffness : array_like or None
        Closed-loop stiffness per joint [N m/rad or N/m per actuator unit], instead of
        ``omega_n``; None: from ``omega_n`` ([CS223A]'s 36 on the blocks without gravity
        compensation).
    gravity_compensation : bool or None
        Add the model's gravity torque; None: wherever the plant has gravity.
    velocity_filter_s : float or None
        Time constant of the first-order filter on the measured velocity [s]; None: 5 control
        periods.
    """

    omega_n: float | None = None
    zeta: float = 1.0
    closed_loop_stiffness: npt.ArrayLike | None = None
    gravity_compensation: bool | None = None
    velocity_filter_s: float | None = None


@dataclass(frozen=True)
class PIDOptions(PDOptions):
    """Options of ``pid``: those of ``pd`` and the integral time.

    Attributes
    ----------
    integral_time_s : float or None
        Integral time ``Ti`` [s]; None: three closed-loop time constants of the slowest joint.
    """

    integral_time_s: float | None = None


@dataclass(frozen=True)
class ComputedTorqueOptions:
    """Options of ``computed-torque`` (feedback linearisation with a PD outer loop).

    Attributes
    ----------
    kp, kv : array_like or None
        Outer-loop gains per joint [1/s², 1/s]; give both or neither.
    omega_n : array_like or None
        Outer-loop natural frequency per joint [rad/s] when ``kp``/``kv`` are not given;
        None: [CS223A]'s (10, 20) rad/s on ``textbook-rr``, the plant's default elsewhere.
    zeta : float
        Outer-loop damping ratio.
    """

    kp: npt.ArrayLike | None = None
    kv: npt.ArrayLike | None = None
    omega_n: npt.ArrayLike | None = None
    zeta: float = 1.0


@dataclass(frozen=True)
class LQROptions:
    """Options of ``lqr`` (servo LQR with integral action).

    Attributes
    ----------
    Q, R : array_like or None
        Weights on ``(z, y, yd)`` (3n) and on ``u`` (n) in the design units; None: [Bhadra]'s
        on ``bhadra``, Bryson-style elsewhere (``registry.lqr_weights``).
    prefilter_rad_s : float or None
        Bandwidth of a first-order reference prefilter [rad/s]; None: none.
    """

    Q: npt.ArrayLike | None = None
    R: npt.ArrayLike | None = None
    prefilter_rad_s: float | None = None


@dataclass(frozen=True)
class MarquesHinfOptions:
    """Options of ``marques-hinf`` (the published [Marques] controller).

    Attributes
    ----------
    variant : {"discrete-1ms", "discrete-20ms", "continuous"}
        Which printed form; the discrete ones need the env's period to equal theirs.
    numerator_scale, denominator_scale : array_like or None
        Multiplicative perturbation of the printed coefficients (fragility studies).
    """

    variant: Literal["continuous", "discrete-20ms", "discrete-1ms"] = "discrete-1ms"
    numerator_scale: npt.ArrayLike | None = None
    denominator_scale: npt.ArrayLike | None = None


@dataclass(frozen=True)
class LQGLTROptions:
    """Options of ``lqg-ltr`` ([Bhadra]'s LQG with loop-transfer recovery).

    Attributes
    ----------
    mu : float or None
        Target-loop bandwidth parameter (crossover near ``1 / sqrt(mu)`` rad/s in design
        units); None: the plant's (``registry.LQG_LTR_MU``).
    rho : float
        Recovery parameter (smaller: closer recovery of the target loop).
    shift : float or None
        Shift of the open-loop poles before the design [rad/s]; None: none.
    """

    mu: float | None = None
    rho: float = 1e-8
    shift: float | None = None


@dataclass(frozen=True)
class LoopShapingOptions:
    """Options of ``hinf-loopshaping`` (Glover-McFarlane loop shaping).

    Attributes
    ----------
    weights : {"default", "auto-pd"}
        ``"default"``: [Khan]'s weights on ``khan``, PI weights at ``crossover_rad_s``
        elsewhere; ``"auto-pd"``: [Khan]'s automatic PD selection.
    gamma_factor : float
        The controller is synthesised at ``gamma_factor`` times the optimal gamma.
    crossover_rad_s : float or None
        Crossover of the PI weights [rad/s] (``weights="default"`` off ``khan`` only); None:
        the plant's (``registry.LOOPSHAPING_CROSSOVER``).
    zeta, min_bandwidth : float or None
        Damping and least bandwidth [rad/s] of ``weights="auto-pd"`` (only there); None:
        0.01 and 5 rad/s.
    """

    weights: Literal["default", "auto-pd"] = "default"
    gamma_factor: float = 1.1
    crossover_rad_s: float | None = None
    zeta: float | None = None
    min_bandwidth: float | None = None


@dataclass(frozen=True)
class MixsynOptions:
    """Options of ``hinf-mixsyn`` (mixed-sensitivity H-infinity).

    On ``marques`` the design is [Marques]'s, with its weights; elsewhere armbench's weights
    ``W1 = (s/peak + wb)/(s + wb steady_state)``, ``W2 = effort``, ``W3`` optional.

    Attributes
    ----------
    bandwidth_rad_s : float or None
        ``wb`` [rad/s] (not on ``marques``); None: the plant's (``registry.MIXSYN_BANDWIDTH``).
    effort : float or None
        ``W2`` (not on ``marques``); None: 1e-3 on ``bhadra``, 0.01 elsewhere.
    peak, steady_state : float or None
        ``W1``'s high-frequency bound on ``|S|`` and its low-frequency gain (not on
        ``marques``); None: 2 and 1e-3.
    W3 : object or None
        Complementary-sensitivity weight (not on ``marques``).
    pole_shift : float or None
        Shift of the plant's poles before the synthesis [rad/s] (not on ``marques``).
    weights : tuple or None
        ``(W1, W2, W3)`` on ``marques`` only; None: [Marques]'s.
    gamma_factor : float
        Synthesis at ``gamma_factor`` times the optimal gamma.
    timeout_s : float
        Wall-time budget of the synthesis [s].
    """

    bandwidth_rad_s: float | None = None
    effort: float | None = None
    peak: float | None = None
    steady_state: float | None = None
    W3: Any = None
    pole_shift: float | None = None
    weights: Any = None
    gamma_factor: float = 1.1
    timeout_s: float = 120.0


def reject_unused(name: str, options: Any, unused: tuple[str, ...], why: str) -> None:
    """Raise if any of the ``unused`` options (all None by default) was set.

    Raises
    ------
    DesignError
        Naming the options that do not apply and ``why``.
    """
    set_ = [n for n in unused if getattr(options, n) is not None]
    if set_:
        raise DesignError(f"{name}: the options {set_} do not apply {why}")


__all__ = [
    "ComputedTorqueOptions",
    "LQGLTROptions",
    "LQROptions",
    "LoopShapingOptions",
    "MarquesHinfOptions",
    "MixsynOptions",
    "PDOptions",
    "PIDOptions",
    "options_from_kwargs",
    "reject_unused",
]
