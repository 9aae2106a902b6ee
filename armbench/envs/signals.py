"""Reference, disturbance and sensor-noise specifications (frozen dataclasses).

References are in the plant's *output* units (rad for the arms, potentiometer volts for
``marques``, m for the block); disturbances in *input* units (N m, V, N), added to the actuator
input. Per-joint values are tuples; a scalar is broadcast to every joint. Each specification
encodes itself into the parameter rows read by the compiled kernel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from armbench.envs import kernels as K

PerJoint = float | Sequence[float]


def per_joint(value: PerJoint | None, n: int, what: str) -> npt.NDArray[np.float64]:
    """Broadcast a scalar or length-``n`` sequence to a float array of shape (n,)."""
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.shape == (1,):
        arr = np.repeat(arr, n)
    if arr.shape != (n,):
        raise ValueError(
            f"{what} must be a scalar or have {n} entries (one per joint), got shape {arr.shape}"
        )
    return arr


def _finite(arr: npt.NDArray[np.float64], what: str) -> npt.NDArray[np.float64]:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def _finite_scalar(value: float, what: str, positive: bool = False) -> float:
    """A finite real scalar (``> 0`` if ``positive``), else a ValueError naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{what} must be a finite number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v) or (positive and not v > 0.0):
        raise ValueError(f"{what} must be finite{' and > 0' if positive else ''}, got {value!r}")
    return v


def _not_nan(value: float, what: str, allowed: str = "a time in s or inf (never)") -> float:
    """A real scalar that is not NaN (it may be infinite; callers check their ranges)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{what} must be {allowed}, got {value!r} ({type(value).__name__})")
    if math.isnan(value):
        raise ValueError(f"{what} must be {allowed}, got nan")
    return float(value)


@dataclass(frozen=True)
class Reference:
    """Base class: subclasses encode themselves as kernel rows via :meth:`encode`."""

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Kernel ``(kind (n,), par (n, 6))``; ``y0`` is the true initial output, shape (n,)."""
        raise TypeError(f"{type(self).__name__} is not a concrete reference; use Hold, Step, ...")

    def static_encoding(
        self, n: int
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]] | None:
        """The encoding if it depends neither on the episode's draws nor on ``y0``, else None."""
        if isinstance(self, RandomQuintic) or any(
            getattr(self, name, 0.0) is None for name in ("value", "initial", "start")
        ):
            return None
        return self.encode(n, np.random.default_rng(0), np.zeros(n))


#: Largest magnitude of any finite reference parameter (setpoints, amplitudes, times; an
#: infinite time means never): a float32 observation of a larger one (a
#: ``Quintic(end=1e300)``) would be inf.
MAX_REFERENCE_VALUE = 1e6
#: Largest measurement noise a ``SensorNoise`` may add: position std [rad, V or m], velocity
#: std [per s] and the position quantum (a quantum of 1e300 read every position as 0).
MAX_POSITION_STD = 10.0
MAX_VELOCITY_STD = 1000.0
MAX_QUANTUM = 1.0


def _rows(
    kind: int, n: int, *cols: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    par = np.zeros((n, K.N_REF_PAR))
    for c, col in enumerate(cols):
        par[:, c] = col
    big = np.isfinite(par) & (np.abs(par) > MAX_REFERENCE_VALUE)  # inf: a time never reached
    if np.any(big):
        raise ValueError(
            f"a reference parameter is {par[big].flat[0]:g}, beyond +-{MAX_REFERENCE_VALUE:g} "
            "(output units or s): the observation could not represent it; give setpoints, "
            "amplitudes and times within that range"
        )
    return np.full(n, kind, dtype=np.int64), par


@dataclass(frozen=True)
class Hold(Reference):
    """Constant setpoint ``value``; ``None`` holds the initial output."""

    value: PerJoint | None = None

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        v = y0 if self.value is None else per_joint(self.value, n, "Hold.value")
        return _rows(K.REF_HOLD, n, _finite(v, "Hold.value"))


@dataclass(frozen=True)
class Step(Reference):
    """Step from ``initial`` (default: initial output) to ``final`` at ``time`` [s]."""

    final: PerJoint
    time: float = 0.0
    initial: PerJoint | None = None

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        a = y0 if self.initial is None else per_joint(self.initial, n, "Step.initial")
        b = per_joint(self.final, n, "Step.final")
        return _rows(
            K.REF_STEP,
            n,
            _finite(a, "Step.initial"),
            _finite(b, "Step.final"),
            np.full(n, _finite(np.array([self.time]), "Step.time")[0]),
        )


@dataclass(frozen=True)
class MultiStep(Reference):
    """Random setpoints, uniform in ``[low, high]``, a new one every ``interval`` [s].

    The setpoints are a pure function of the episode's noise key (drawn from the env's
    ``np_random`` at reset), so the same seed gives the same sequence. ``first`` fixes the first
    setpoint; ``interval=inf`` gives a single random setpoint per episode.
    """

    low: PerJoint
    high: PerJoint
    interval: float = math.inf
    first: PerJoint | None = None

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        lo = _finite(per_joint(self.low, n, "MultiStep.low"), "MultiStep.low")
        hi = _finite(per_joint(self.high, n, "MultiStep.high"), "MultiStep.high")
        if np.any(hi < lo):
            raise ValueError(
                f"MultiStep needs low <= high, got low={lo.tolist()}, high={hi.tolist()}"
            )
        if not _not_nan(self.interval, "MultiStep.interval", "> 0 s (inf: one setpoint)") > 0.0:
            raise ValueError(f"MultiStep.interval must be > 0 s, got {self.interval}")
        first = (
            np.full(n, np.nan)
            if self.first is None
            else _finite(per_joint(self.first, n, "MultiStep.first"), "MultiStep.first")
        )
        return _rows(K.REF_MULTISTEP, n, lo, hi, np.full(n, self.interval), first)

    def widened(self, factor: float) -> MultiStep:
        """The same generator with ``[low, high]`` scaled by ``factor`` about its centre (e.g.
        training references that also cover larger moves than the task's own)."""
        if isinstance(factor, bool) or not isinstance(factor, int | float):
            raise TypeError(f"MultiStep.widened needs a number > 0, got {factor!r}")
        if not 0.0 < factor < math.inf:
            raise ValueError(f"MultiStep.widened needs a finite factor > 0, got {factor}")
        lo, hi = np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * factor
        new_lo, new_hi = mid - half, mid + half
        return replace(
            self,
            low=float(new_lo) if new_lo.ndim == 0 else tuple(new_lo.tolist()),
            high=float(new_hi) if new_hi.ndim == 0 else tuple(new_hi.tolist()),
        )


@dataclass(frozen=True)
class RandomWalk(Reference):
    """Setpoint steps of ``+-step`` every ``interval`` [s], the sign drawn at random.

    The [Marques] "random step waveform": from ``start`` (default: the initial output), every
    ``interval`` seconds the setpoint moves by ``+step`` or ``-step`` (probability 1/2 each, a
    pure function of the episode's noise key); a move that would leave ``[low, high]`` is
    reflected (taken with the other sign). ``high - low`` must be at least ``2 step`` and the
    start inside ``[low, high]``. Output units (V for ``marques``).
    """

    step: PerJoint
    interval: float
    low: PerJoint
    high: PerJoint
    start: PerJoint | None = None

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        step = _finite(per_joint(self.step, n, "RandomWalk.step"), "RandomWalk.step")
        lo = _finite(per_joint(self.low, n, "RandomWalk.low"), "RandomWalk.low")
        hi = _finite(per_joint(self.high, n, "RandomWalk.high"), "RandomWalk.high")
        v0 = y0 if self.start is None else per_joint(self.start, n, "RandomWalk.start")
        if not (math.isfinite(self.interval) and self.interval > 0.0):
            raise ValueError(f"RandomWalk.interval must be finite and > 0 s, got {self.interval}")
        if np.any(step <= 0) or np.any(hi - lo < 2 * step):
            raise ValueError(
                "RandomWalk needs step > 0 and high - low >= 2 step, got "
                f"step={step.tolist()}, low={lo.tolist()}, high={hi.tolist()}"
            )
        if np.any(v0 < lo) or np.any(v0 > hi):
            raise ValueError(
                f"RandomWalk starts at {v0.tolist()}, outside [low, high] = "
                f"[{lo.tolist()}, {hi.tolist()}]; give start= or wider bounds"
            )
        return _rows(
            K.REF_WALK, n, _finite(v0, "RandomWalk.start"), step, np.full(n, self.interval), lo, hi
        )


@dataclass(frozen=True)
class SquareWave(Reference):
    """``offset + amplitude`` for the first half of each ``period`` [s], then minus."""

    amplitude: PerJoint
    period: float
    offset: PerJoint = 0.0
    delay: float = 0.0

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        if not _not_nan(self.period, "SquareWave.period", "> 0 s") > 0.0 or math.isinf(self.period):
            raise ValueError(f"SquareWave.period must be > 0 s and finite, got {self.period}")
        return _rows(
            K.REF_SQUARE,
            n,
            _finite(per_joint(self.offset, n, "SquareWave.offset"), "SquareWave.offset"),
            _finite(per_joint(self.amplitude, n, "SquareWave.amplitude"), "SquareWave.amplitude"),
            np.full(n, self.period),
            np.full(n, -_finite_scalar(self.delay, "SquareWave.delay")),
        )


@dataclass(frozen=True)
class Sinusoid(Reference):
    """``offset + amplitude sin(frequency t + phase)``; ``frequency`` in rad/s, ``phase`` in rad."""

    amplitude: PerJoint
    frequency: float
    offset: PerJoint = 0.0
    phase: PerJoint = 0.0

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        return _rows(
            K.REF_SINE,
            n,
            _finite(per_joint(self.offset, n, "Sinusoid.offset"), "Sinusoid.offset"),
            _finite(per_joint(self.amplitude, n, "Sinusoid.amplitude"), "Sinusoid.amplitude"),
            np.full(n, _finite_scalar(self.frequency, "Sinusoid.frequency")),
            _finite(per_joint(self.phase, n, "Sinusoid.phase"), "Sinusoid.phase"),
        )


@dataclass(frozen=True)
class Quintic(Reference):
    """Quintic point-to-point move, zero velocity and acceleration at both ends, then hold.

    From ``start`` (default: initial output) to ``end`` between ``t_start`` and
    ``t_start + duration`` [s].
    """

    end: PerJoint
    duration: float
    start: PerJoint | None = None
    t_start: float = 0.0

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        if not _not_nan(self.duration, "Quintic.duration", "> 0 s") > 0.0 or math.isinf(
            self.duration
        ):
            raise ValueError(f"Quintic.duration must be > 0 s and finite, got {self.duration}")
        a = y0 if self.start is None else per_joint(self.start, n, "Quintic.start")
        return _rows(
            K.REF_QUINTIC,
            n,
            _finite(a, "Quintic.start"),
            _finite(per_joint(self.end, n, "Quintic.end"), "Quintic.end"),
            np.full(n, _finite_scalar(self.t_start, "Quintic.t_start")),
            np.full(n, self.duration),
        )


@dataclass(frozen=True)
class RandomQuintic(Reference):
    """Quintic move from the initial output to a target drawn uniformly in ``[low, high]``."""

    low: PerJoint
    high: PerJoint
    duration: float

    def encode(
        self, n: int, rng: np.random.Generator, y0: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        lo = _finite(per_joint(self.low, n, "RandomQuintic.low"), "RandomQuintic.low")
        hi = _finite(per_joint(self.high, n, "RandomQuintic.high"), "RandomQuintic.high")
        if np.any(hi < lo):
            raise ValueError(
                f"RandomQuintic needs low <= high, got low={lo.tolist()}, high={hi.tolist()}"
            )
        end = lo + (hi - lo) * rng.random(n)
        return Quintic(end=tuple(end), duration=self.duration).encode(n, rng, y0)


@dataclass(frozen=True)
class Disturbance:
    """Input disturbance ``d(t)`` added to the actuator input, per joint, in input units.

    ``d = constant + step_amplitude 1(t >= step_time) + sin_amplitude sin(sin_frequency t +
    sin_phase) + push_amplitude 1(push_time <= t < push_time + push_duration) + w(t)`` where
    ``w`` is band-limited noise: a first-order low-pass (Ornstein-Uhlenbeck) process of stationary
    standard deviation ``noise_std`` and bandwidth ``noise_bandwidth`` [rad/s], drawn from the
    episode's noise key. Times in s, frequencies in rad/s. The deterministic part is evaluated at
    the start of every physics substep (zero-order hold over a substep).
    """

    constant: PerJoint = 0.0
    step_amplitude: PerJoint = 0.0
    step_time: float = math.inf
    sin_amplitude: PerJoint = 0.0
    sin_frequency: float = 0.0
    sin_phase: PerJoint = 0.0
    push_amplitude: PerJoint = 0.0
    push_time: float = math.inf
    push_duration: float = 0.0
    noise_std: PerJoint = 0.0
    noise_bandwidth: float = 10.0

    def encode(self, n: int) -> npt.NDArray[np.float64]:
        """Kernel rows, shape (n, N_DIST_PAR): the ``D_*`` slots of :mod:`armbench.envs.kernels`."""
        _not_nan(self.step_time, "Disturbance.step_time")
        _not_nan(self.push_time, "Disturbance.push_time")
        if self.push_duration < 0.0 or not self.noise_bandwidth > 0.0:
            raise ValueError(
                "Disturbance.push_duration must be >= 0 and noise_bandwidth > 0, got "
                f"{self.push_duration} and {self.noise_bandwidth}"
            )
        std = per_joint(self.noise_std, n, "Disturbance.noise_std")
        if np.any(std < 0.0):
            raise ValueError(f"Disturbance.noise_std must be >= 0, got {std.tolist()}")
        out = np.zeros((n, K.N_DIST_PAR))
        out[:, K.D_CONSTANT] = per_joint(self.constant, n, "constant")
        out[:, K.D_STEP_AMPLITUDE] = per_joint(self.step_amplitude, n, "step")
        out[:, K.D_STEP_TIME] = self.step_time
        out[:, K.D_SIN_AMPLITUDE] = per_joint(self.sin_amplitude, n, "sin_amplitude")
        out[:, K.D_SIN_FREQUENCY] = self.sin_frequency
        out[:, K.D_SIN_PHASE] = per_joint(self.sin_phase, n, "sin_phase")
        out[:, K.D_PUSH_AMPLITUDE] = per_joint(self.push_amplitude, n, "push_amplitude")
        out[:, K.D_PUSH_TIME] = self.push_time
        out[:, K.D_PUSH_DURATION] = self.push_duration
        out[:, K.D_NOISE_STD] = std
        out[:, K.D_NOISE_BANDWIDTH] = self.noise_bandwidth
        out[:, K.D_SENSOR_SCALE] = 1.0  # the task's sensor noise (Randomization.noise scales it)
        times = [K.D_STEP_TIME, K.D_PUSH_TIME]  # may be inf (never)
        finite_cols = [c for c in range(K.N_DIST_PAR) if c not in times]
        if not np.all(np.isfinite(out[:, finite_cols])):
            raise ValueError("Disturbance amplitudes, frequencies and durations must be finite")
        return out


@dataclass(frozen=True)
class SensorNoise:
    """Measurement noise in output units.

    Attributes
    ----------
    position_std : float or tuple
        Gaussian noise standard deviation on each measured position (rad, V or m).
    velocity_std : float or tuple
        Gaussian noise standard deviation on each measured velocity (per s).
    quantum : float
        ADC quantisation step of the position measurement (0: none).
    """

    position_std: PerJoint = 0.0
    velocity_std: PerJoint = 0.0
    quantum: float = 0.0

    def validated(self, n: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Per-joint standard deviations, checked non-negative and finite."""
        pos = _finite(per_joint(self.position_std, n, "SensorNoise.position_std"), "position_std")
        vel = _finite(per_joint(self.velocity_std, n, "SensorNoise.velocity_std"), "velocity_std")
        quantum = _not_nan(self.quantum, "SensorNoise.quantum", "a step >= 0 (0: none)")
        if np.any(pos < 0) or np.any(vel < 0) or not (0.0 <= quantum < math.inf):
            raise ValueError("SensorNoise standard deviations and quantum must be finite and >= 0")
        for what, value, high in (
            ("position_std", float(np.max(pos)), MAX_POSITION_STD),
            ("velocity_std", float(np.max(vel)), MAX_VELOCITY_STD),
            ("quantum", quantum, MAX_QUANTUM),
        ):
            if value > high:
                raise ValueError(
                    f"SensorNoise.{what} must be within [0, {high:g}] (output units), got "
                    f"{value:g}: a larger one leaves nothing of the measurement"
                )
        return pos, vel


@dataclass(frozen=True)
class InitialState:
    """Initial state ``q + U(-q_spread, q_spread)``, ``qd + U(-qd_spread, qd_spread)``.

    Units: rad (m for the block) and rad/s.
    """

    q: PerJoint
    qd: PerJoint = 0.0
    q_spread: PerJoint = 0.0
    qd_spread: PerJoint = 0.0


@dataclass(frozen=True)
class Randomization:
    """Per-episode parameter perturbation (domain randomisation).

    ``scale`` maps a parameter field to a multiplicative range ``(low, high)``, sampled uniformly
    each episode (e.g. ``{"m2": (0.8, 1.2)}``); ``absolute`` maps a field to an absolute range
    (e.g. the payload ``{"m3": (0.0, 0.5)}`` kg, whose nominal value is 0). ``noise`` is a
    multiplicative range ``(low, high)`` of the task's sensor-noise standard deviations
    (position and velocity alike, the quantum unchanged), sampled log-uniformly each episode
    (e.g. ``(1.0, 10.0)``: up to the ``*-noise/10x`` cases); a single value ``(f, f)`` draws
    nothing, and the default ``(1.0, 1.0)`` keeps the task's noise.
    """

    scale: dict[str, tuple[float, float]] = field(default_factory=dict)
    absolute: dict[str, tuple[float, float]] = field(default_factory=dict)
    noise: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name, rng in (*self.scale.items(), *self.absolute.items()):
            lo, hi = rng
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(
                    f"Randomization range for {name!r} must be finite with low <= high, got {rng}"
                )
        noise = self.noise
        if not (
            isinstance(noise, tuple)
            and len(noise) == 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in noise)
            and 0 < noise[0] <= noise[1]
        ):
            raise ValueError(
                "Randomization.noise must be a (low, high) pair of factors with 0 < low <= high "
                f"(e.g. (1.0, 10.0)), got {noise!r}"
            )

    def noise_factor(self, rng: np.random.Generator) -> float:
        """One episode's factor of the sensor-noise standard deviations: log-uniform over
        ``noise``, one draw of ``rng``; a range of one value (the default ``(1, 1)``) is that
        value exactly, with no draw."""
        lo, hi = self.noise
        if lo == hi:
            return float(lo)
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
