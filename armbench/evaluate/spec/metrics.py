"""Trajectory metrics: pure functions of one recorded episode, plus risk statistics over episodes.

Conventions (all metrics): the tracking error is ``e = r - y`` (output units: rad, or V);
"per joint" results are float64 arrays of shape ``(n,)``. Integrals use the **trapezoid rule
on the recorded samples** (uniform step ``dt``), so a window of ``M`` samples spans
``T = (M - 1) dt``; the interval between reset and the first sample (if the record starts at
``dt``) is not integrated. Hence a constant error ``e`` gives exactly ``iae = |e| T``,
``ise = e^2 T`` and ``itae = |e| T^2 / 2``. Sample statistics (RMS, max, fractions) use
the samples in the window with equal weight.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from armbench.envs.tasks import ScoreScales

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
Worst = Literal["high", "low"]
QuantileMethod = Literal["linear", "inverted_cdf"]

MetricGroup = Literal["tracking", "step", "disturbance", "whole-loop", "score"]
#: what a stored value may be: ``flag`` 0 or 1, ``nonnegative`` >= 0 (``nan`` where undefined,
#: ``inf`` where documented), ``fraction`` in [0, 1], ``signed`` any real number
MetricKind = Literal["flag", "nonnegative", "fraction", "signed"]


@dataclass(frozen=True)
class MetricInfo:
    """One metric of the results table: the one place its name, unit and checks are kept.

    Attributes
    ----------
    name : str
        The ``metric`` column of a row.
    group : {"tracking", "step", "disturbance", "whole-loop", "score"}
        ``tracking``, ``step`` and ``disturbance`` metrics are per joint (``joint`` 1, 2, ...);
        the others are whole-loop (``joint`` empty).
    kind : {"flag", "nonnegative", "fraction", "signed"}
        The values a stored row may hold (checked when a unit file is read).
    unit : str
        ``y`` is the plant's output unit (rad, V or m), ``u`` its input unit (N m, V or N);
        ``1`` dimensionless.
    summary : bool
        Shown per table cell as the mean over seeds of the worst (largest) joint.
    episode : bool
        In every episode's rows (the whole-loop ones; ``error`` is the runner's).
    """

    name: str
    group: MetricGroup
    kind: MetricKind
    unit: str
    summary: bool = False
    episode: bool = False

    @property
    def per_joint(self) -> bool:
        """A value per joint (``joint`` 1, 2, ...), else one per episode."""
        return self.group in ("tracking", "step", "disturbance")


_N: MetricKind = "nonnegative"
_F: MetricKind = "fraction"
_S: MetricKind = "signed"
_B: MetricKind = "flag"
#: Every episode metric of the results table, in the order rows are written (the linear
#: analysis' rows are :mod:`armbench.evaluate.linear.analysis`'s).
METRICS: tuple[MetricInfo, ...] = (
    MetricInfo("iae", "tracking", _N, "y s", summary=True),
    MetricInfo("ise", "tracking", _N, "y^2 s"),
    MetricInfo("itae", "tracking", _N, "y s^2"),
    MetricInfo("rms_error", "tracking", _N, "y", summary=True),
    MetricInfo("max_error", "tracking", _N, "y", summary=True),
    MetricInfo("control_energy", "tracking", _N, "u^2 s"),
    MetricInfo("peak_input", "tracking", _N, "u", summary=True),
    MetricInfo("saturated_fraction", "tracking", _F, "1", summary=True),
    MetricInfo("input_variation_per_s", "tracking", _N, "u/s", summary=True),
    MetricInfo("overshoot_pct", "step", _S, "%", summary=True),
    MetricInfo("rise_time_s", "step", _N, "s"),
    MetricInfo("settling_time_s", "step", _N, "s", summary=True),
    MetricInfo("steady_state_error", "step", _S, "y", summary=True),
    MetricInfo("disturbance_attenuation", "disturbance", _N, "1", summary=True),
    MetricInfo("disturbance_error_rms", "disturbance", _N, "y", summary=True),
    MetricInfo("recovery_time_s", "disturbance", _N, "s", summary=True),
    MetricInfo("success", "whole-loop", _B, "1", episode=True),
    MetricInfo("diverged", "whole-loop", _B, "1", episode=True),
    MetricInfo("controller_diverged", "whole-loop", _B, "1", episode=True),
    MetricInfo("cost", "whole-loop", _N, "1", episode=True),
    MetricInfo("score", "score", _N, "1", episode=True),
    MetricInfo("score_tracking", "score", _N, "1", episode=True),
    MetricInfo("score_effort", "score", _N, "1", episode=True),
    MetricInfo("score_rate", "score", _N, "1", episode=True),
    MetricInfo("solver_failures", "whole-loop", _N, "1", episode=True),
    MetricInfo("error", "whole-loop", _B, "1"),
)
METRIC_INFO: dict[str, MetricInfo] = {m.name: m for m in METRICS}


def _names(group: MetricGroup) -> tuple[str, ...]:
    return tuple(m.name for m in METRICS if m.group == group)


TRACKING_METRICS = _names("tracking")
STEP_METRICS = _names("step")
DISTURBANCE_METRICS = _names("disturbance")
#: the per-joint metrics
METRIC_NAMES: tuple[str, ...] = TRACKING_METRICS + STEP_METRICS + DISTURBANCE_METRICS
WHOLE_LOOP_METRICS = ("success", "diverged")
#: The benchmark score and its three terms (whole loop, summed over joints; lower is better).
SCORE_METRICS = _names("score")
#: Whole-loop metrics of every episode (``joint`` empty), in row order.
EPISODE_METRICS = tuple(m.name for m in METRICS if m.episode)
#: Per-joint metrics a table cell summarises as the mean over seeds of the worst joint.
SUMMARY_METRICS = tuple(m.name for m in METRICS if m.summary)
FLAG_METRICS = frozenset(m.name for m in METRICS if m.kind == "flag")
NONNEGATIVE_METRICS = frozenset(m.name for m in METRICS if m.kind in ("nonnegative", "fraction"))
FRACTION_METRICS = frozenset(m.name for m in METRICS if m.kind == "fraction")
SATURATION_RTOL = 1e-9  # |u| >= (1 - SATURATION_RTOL) u_max counts as saturated


def _field(name: str, value: Any, shape: tuple[int | None, ...], finite: bool = True) -> FloatArray:
    """Read-only float64 copy of ``value``; checks its shape (``None``: any size) and values."""
    arr = np.array(value, dtype=np.float64)
    if arr.ndim != len(shape) or any(
        s not in (None, a) for s, a in zip(shape, arr.shape, strict=False)
    ):
        want = ", ".join("n" if s is None else str(s) for s in shape) + ("," * (len(shape) == 1))
        raise ValueError(f"Trajectory.{name} must have shape ({want}), got {arr.shape}")
    ok = np.isfinite(arr) if finite else ~np.isnan(arr)
    if not ok.all():
        what = "not finite" if finite else "NaN"
        first = tuple(map(int, np.argwhere(~ok)[0]))
        raise ValueError(f"Trajectory.{name} is {what} at index {first}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)  # identity equality: fields are arrays
class Trajectory:
    """One recorded episode (arrays are copied to read-only float64; compared by identity).

    Attributes
    ----------
    t : (N,) sample times [s] on a uniform grid of step ``dt`` (any offset, e.g. 0 or ``dt``).
    y, r, u : (N, n) true output, reference and applied (saturated) input per joint.
    u_max : (n,) actuator limits, > 0 (``inf`` = unlimited).
    dt : sample step [s], > 0.
    y0 : (n,) output at reset (needed by `trajectory_step_metrics` when no sample precedes
        the step).
    diverged, success : whole-loop outcomes (``success=None``: the task defines none).
    """

    t: FloatArray
    y: FloatArray
    r: FloatArray
    u: FloatArray
    u_max: FloatArray
    dt: float
    y0: FloatArray | None = None
    diverged: bool = False
    success: bool | None = None

    def __post_init__(self) -> None:
        dt = float(self.dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"Trajectory.dt must be finite and > 0, got {self.dt!r}")
        t = _field("t", self.t, (None,))
        y = _field("y", self.y, (t.size, None))
        N, n = y.shape
        if N == 0:
            raise ValueError("Trajectory.t must hold at least one sample, got shape (0,)")
        steps = np.diff(t)
        tol = 1e-6 * dt + 16 * np.finfo(float).eps * float(np.max(np.abs(t)))
        if steps.size and float(np.max(np.abs(steps - dt))) > tol:
            raise ValueError(f"Trajectory.t: steps {steps.min()}..{steps.max()} are not dt={dt}")
        fields: dict[str, Any] = {"dt": dt, "t": t, "y": y, "r": _field("r", self.r, (N, n))}
        fields["u"] = _field("u", self.u, (N, n))
        fields["u_max"] = _field("u_max", self.u_max, (n,), finite=False)
        if not np.all(fields["u_max"] > 0):
            raise ValueError(f"Trajectory.u_max must be > 0 (inf: unlimited), got {self.u_max}")
        if self.y0 is not None:
            fields["y0"] = _field("y0", self.y0, (n,))
        fields["diverged"] = bool(self.diverged)
        if self.success is not None:
            fields["success"] = bool(self.success)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def error(self) -> FloatArray:
        """Tracking error ``r - y``, shape (N, n)."""
        return self.r - self.y


def _check_band(band: float) -> float:
    band = float(band)
    if not (0 < band < 1):
        raise ValueError(f"settling_band must be in (0, 1) (fraction of the step), got {band}")
    return band


def _trapezoid(f: FloatArray, dt: float) -> FloatArray:
    return dt * (f.sum(axis=0) - 0.5 * (f[0] + f[-1]))


def tracking_metrics(
    traj: Trajectory, *, settling_band: float = 0.02, window: tuple[float, float] | None = None
) -> dict[str, FloatArray]:
    """Tracking and effort metrics per joint over the samples with ``t0 <= t <= t1``.

    With ``e = r - y``, ``tau = t - t_w`` (``t_w``: first sample of the window) and trapezoid
    integrals over the window's samples (module docstring): ``iae = ∫|e| dt`` [unit·s],
    ``ise = ∫e² dt`` [unit²·s], ``itae = ∫tau|e| dt`` [unit·s²], ``rms_error = sqrt(mean e²)``,
    ``max_error = max|e|`` [unit]; ``control_energy = ∫u² dt`` [input²·s],
    ``peak_input = max|u|``, ``saturated_fraction`` = fraction of samples with
    ``|u| >= (1 - 1e-9) u_max`` (in [0, 1]) and ``input_variation_per_s = sum|u[k+1] - u[k]| /
    T`` [input/s], the input's total variation per second: small for a smooth input, about
    ``2 u_max / dt`` for one that chatters between its limits every sample (a held input, e.g.
    an agent's action repeat, counts only its jumps).

    Parameters
    ----------
    traj : the recorded episode.
    settling_band : validated (in (0, 1)) for a call signature uniform with
        `trajectory_step_metrics`; no tracking metric depends on it.
    window : ``(t0, t1)`` in seconds, inclusive (to 1e-6 dt); ``None`` = the whole record.
        It must contain at least 2 samples.
    """
    _check_band(settling_band)
    mask = np.ones(traj.t.size, dtype=bool)
    if window is not None:
        t0, t1 = (float(w) for w in window)
        tol = 1e-6 * traj.dt
        mask = (traj.t >= t0 - tol) & (traj.t <= t1 + tol)
    if np.count_nonzero(mask) < 2:
        raise ValueError(f"window {window} holds < 2 samples of t = {traj.t[0]}..{traj.t[-1]} s")
    t, e, u = traj.t[mask], traj.error[mask], traj.u[mask]
    abs_e = np.abs(e)
    tau = (t - t[0])[:, None]
    return {
        "iae": _trapezoid(abs_e, traj.dt),
        "ise": _trapezoid(e**2, traj.dt),
        "itae": _trapezoid(tau * abs_e, traj.dt),
        "rms_error": np.sqrt(np.mean(e**2, axis=0)),
        "max_error": abs_e.max(axis=0),
        "control_energy": _trapezoid(u**2, traj.dt),
        "peak_input": np.abs(u).max(axis=0),
        "saturated_fraction": np.mean(np.abs(u) >= (1 - SATURATION_RTOL) * traj.u_max, axis=0),
        "input_variation_per_s": np.abs(np.diff(u, axis=0)).sum(axis=0) / (t[-1] - t[0]),
    }


def episode_score(traj: Trajectory, scales: ScoreScales) -> dict[str, float]:
    r"""The benchmark score of one episode and its three terms (lower is better).

    Per recorded step ``k = 1..N`` (the samples of ``traj``; the env's steps), summed over the
    joints ``j``, with the scales of the task (:meth:`armbench.envs.tasks.TaskConfig.score_scales`):

    .. math::

        \text{score\_tracking} = \frac{1}{N} \sum_k \sum_j (e_{jk} / b_j)^2, \quad
        \text{score\_effort} = \frac{1}{N} \sum_k \sum_j (u_{jk} / u_{\max,j})^2,

        \text{score\_rate} = \frac{1}{N} \sum_{k \ge 2} \sum_j
            \frac{|u_{jk} - u_{j,k-1}|}{\rho_j \Delta t}, \quad
        \text{score} = \text{score\_tracking} + \text{score\_effort} + \text{score\_rate}

    with the true error ``e = r - y``, the tracking scale ``b`` (the success band), the effort
    scale ``u_max`` (the actuator limit) and the rate scale ``rho = omega_a u_max`` [input/s].
    ``score_rate`` is the input's total variation per second over ``rho`` (like
    ``input_variation_per_s``, but averaged over the ``N`` steps instead of ``N - 1``
    intervals). This is the numpy reference of the ``-v1`` envs' compiled reward: their
    return over an episode that runs to its end is ``-N * score`` (the env wraps errors to
    ``[-pi, pi)`` on wrapped-angle tasks, so the two agree while ``|e| < pi``).

    Parameters
    ----------
    traj : the recorded episode (``y``, ``r``, ``u`` of shape (N, n)).
    scales : the task's scales, each of shape (n,) and > 0.

    Returns
    -------
    dict
        ``score``, ``score_tracking``, ``score_effort``, ``score_rate`` (dimensionless, per step).

    See Also
    --------
    tracking_metrics : ``input_variation_per_s``, ``control_energy``, ``ise`` per joint.

    Examples
    --------
    >>> import numpy as np
    >>> from armbench.envs.tasks import ScoreScales
    >>> one = np.ones(1)
    >>> traj = Trajectory(t=[0.1, 0.2], y=[[0.0], [0.0]], r=[[0.5], [0.5]], u=[[1.0], [2.0]],
    ...                   u_max=[4.0], dt=0.1)
    >>> s = episode_score(traj, ScoreScales(tracking=one, effort=4 * one, rate=20 * one))
    >>> [round(s[k], 6) for k in ("score_tracking", "score_effort", "score_rate")]
    [0.25, 0.15625, 0.25]
    """
    n = traj.y.shape[1]
    fields = {"tracking": scales.tracking, "effort": scales.effort, "rate": scales.rate}
    for name, value in fields.items():
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (n,) or not np.all(np.isfinite(arr) & (arr > 0)):
            raise ValueError(
                f"ScoreScales.{name} must be finite, > 0 and of shape ({n},) (one per joint), "
                f"got {value!r}"
            )
    N = traj.t.size
    tracking = float(np.sum((traj.error / scales.tracking) ** 2)) / N
    effort = float(np.sum((traj.u / scales.effort) ** 2)) / N
    rate = float(np.sum(np.abs(np.diff(traj.u, axis=0)) / (scales.rate * traj.dt))) / N
    return {
        "score": tracking + effort + rate,
        "score_tracking": tracking,
        "score_effort": effort,
        "score_rate": rate,
    }


def _time_to_stay_within(times: FloatArray, dev: FloatArray, band: float) -> float:
    """First time from which ``dev <= band`` for every later sample (0 if always; else inf)."""
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return 0.0
    return float(times[outside[-1] + 1]) if outside[-1] + 1 < times.size else math.inf


def _first_crossing(times: FloatArray, x: FloatArray, level: float) -> float:
    """Time at which ``x`` first reaches ``level`` (linear interpolation; ``inf`` if never)."""
    hits = np.flatnonzero(x >= level)
    if hits.size == 0:
        return math.inf
    k = int(hits[0])
    if k == 0:
        return float(times[0])
    frac = (level - x[k - 1]) / (x[k] - x[k - 1])
    return float(times[k - 1] + frac * (times[k] - times[k - 1]))


def _step_split(traj: Trajectory, step_time: float) -> tuple[FloatArray, FloatArray, BoolArray]:
    """``(y_initial, r_f, post)``: output at the step, final reference, post-step sample mask."""
    tol = 1e-6 * traj.dt
    before = np.flatnonzero(traj.t <= step_time + tol)
    post = traj.t > step_time + tol
    if np.count_nonzero(post) < 2:
        raise ValueError(f"step_time={step_time} s leaves < 2 samples (t ends at {traj.t[-1]} s)")
    if before.size:
        y_initial = traj.y[before[-1]]
    elif traj.y0 is not None:
        y_initial = traj.y0
    else:
        raise ValueError(f"step_time={step_time} s precedes t[0]={traj.t[0]} s: give Trajectory.y0")
    r_f = traj.r[-1]
    r_post = traj.r[post]
    if not np.allclose(r_post, r_f, rtol=1e-9, atol=1e-12):
        raise ValueError(f"reference r is not constant after step_time={step_time} s")
    return y_initial, r_f, post


#: the steady state of a record: its last ``1 / STEADY_STATE_DIVISOR`` (rounded up)
STEADY_STATE_DIVISOR = 10


def steady_state_samples(n_samples: int) -> int:
    """The samples a record's steady-state error is the mean over: its last
    ``ceil(n_samples / STEADY_STATE_DIVISOR)`` (the last tenth)."""
    return -(-int(n_samples) // STEADY_STATE_DIVISOR)


def trajectory_step_metrics(
    traj: Trajectory, *, settling_band: float = 0.02, step_time: float = 0.0
) -> dict[str, FloatArray]:
    """Step-response metrics per joint for a reference stepping at ``step_time`` to ``r_f``.

    ``y_initial`` is the output of the last sample at or before ``step_time`` (else
    ``traj.y0``); ``r_f = r[-1]`` (the reference must be constant after the step) and
    ``step = r_f - y_initial``. The response is the point ``(step_time, y_initial)`` followed
    by the samples after the step, normalised as ``x = (y - y_initial) / step``:

    - ``overshoot_pct = 100 max(0, max x - 1)``, the peak beyond ``r_f`` in the step direction.
    - ``rise_time_s``: time from ``x = 0.1`` to ``x = 0.9`` (first crossings, linearly
      interpolated between samples); ``inf`` if 0.9 is never reached.
    - ``settling_time_s``: time after ``step_time`` of the first sample from which
      ``|y - r_f| <= settling_band |step|`` holds to the end of the record (sample-based, as in
      ``control.step_info``); ``inf`` if the last sample is outside the band.
    - ``steady_state_error = mean(r_f - y)`` over the last ``ceil(N / 10)`` samples of the
      record (clipped to the post-step samples) [output units].

    A joint whose ``|step| <= 1e-12 max(1, |r_f|)`` has no step to characterise: its
    overshoot, rise and settling times are ``nan``; ``steady_state_error`` is still given.
    """
    band = _check_band(settling_band)
    step_time = float(step_time)
    if not math.isfinite(step_time):
        raise ValueError(f"step_time must be finite, got {step_time}")
    y_initial, r_f, post = _step_split(traj, step_time)
    times = np.concatenate(([0.0], traj.t[post] - step_time))
    ys = np.vstack((y_initial, traj.y[post]))
    n_ss = min(steady_state_samples(traj.t.size), int(np.count_nonzero(post)))
    out = {name: np.full(traj.y.shape[1], np.nan) for name in STEP_METRICS}
    out["steady_state_error"] = np.mean(r_f - traj.y[-n_ss:], axis=0)
    for j in range(traj.y.shape[1]):
        step = float(r_f[j] - y_initial[j])
        if abs(step) <= 1e-12 * max(1.0, abs(float(r_f[j]))):
            continue
        x = (ys[:, j] - y_initial[j]) / step
        out["overshoot_pct"][j] = 100.0 * max(0.0, float(x.max()) - 1.0)
        t90 = _first_crossing(times, x, 0.9)  # inf if never reached (then 0.1 may not be)
        out["rise_time_s"][j] = (
            math.inf if math.isinf(t90) else t90 - _first_crossing(times, x, 0.1)
        )
        dev = np.abs(ys[:, j] - r_f[j])
        out["settling_time_s"][j] = _time_to_stay_within(times, dev, band * abs(step))
    return out


def disturbance_attenuation(traj_with: Trajectory, traj_without: Trajectory) -> FloatArray:
    """``RMS(e_with) / RMS(e_without)`` per joint, RMS over all samples of each record.

    1 means the disturbance added no tracking error; larger is worse. Both records must share
    the time grid. A zero denominator gives ``inf`` (or ``nan`` if both RMS values are 0).
    """
    if traj_with.y.shape != traj_without.y.shape or not np.allclose(traj_with.t, traj_without.t):
        shapes = f"{traj_with.y.shape} and {traj_without.y.shape}"
        raise ValueError(f"traj_with and traj_without must share t and joints; y shapes {shapes}")
    num = np.sqrt(np.mean(traj_with.error**2, axis=0))
    den = np.sqrt(np.mean(traj_without.error**2, axis=0))
    safe = np.where(den > 0, den, 1.0)
    return np.where(den > 0, num / safe, np.where(num > 0, np.inf, np.nan))


def disturbance_error_rms(traj_with: Trajectory, traj_without: Trajectory) -> FloatArray:
    """``RMS(e_with - e_without)`` per joint [output units]: the tracking error the disturbance
    adds. With the same seed (same noise and reference) everything else cancels, so it is
    defined even where the undisturbed error is zero (where the ratio of
    `disturbance_attenuation` is ``inf``). 0 means the disturbance is fully rejected."""
    if traj_with.y.shape != traj_without.y.shape or not np.allclose(traj_with.t, traj_without.t):
        shapes = f"{traj_with.y.shape} and {traj_without.y.shape}"
        raise ValueError(f"traj_with and traj_without must share t and joints; y shapes {shapes}")
    return np.sqrt(np.mean((traj_with.error - traj_without.error) ** 2, axis=0))


def recovery_time(traj: Trajectory, push_end_time: float, band: npt.ArrayLike) -> FloatArray:
    """Per joint, time [s] after ``push_end_time`` of the first sample from which
    ``|r - y| <= band`` holds to the end of the record (0 if within from the first sample at or
    after ``push_end_time``; ``inf`` if the last sample is outside). ``band``: absolute, in
    output units, scalar or (n,), > 0."""
    n = traj.y.shape[1]
    bands = np.array(band, dtype=np.float64) * np.ones(n)
    if bands.shape != (n,) or not np.all((bands > 0) & np.isfinite(bands)):
        raise ValueError(f"band must be finite and > 0, a scalar or shape ({n},); got {band!r}")
    t_end = float(push_end_time)
    after = traj.t >= t_end - 1e-6 * traj.dt
    if not (math.isfinite(t_end) and np.any(after)):
        raise ValueError(f"push_end_time={t_end} s is not within the record (t0..{traj.t[-1]} s)")
    times = traj.t[after] - t_end
    dev = np.abs(traj.error[after])
    return np.array([_time_to_stay_within(times, dev[:, j], bands[j]) for j in range(n)])


def _values(values: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"values[{bad[0]}] is {arr[bad[0]]}; all values must be finite")
    return arr


def _sorted_worst_first(values: npt.ArrayLike, worst: Worst) -> FloatArray:
    if worst not in ("high", "low"):
        raise ValueError(f"worst must be 'high' (costs) or 'low' (rewards), got {worst!r}")
    arr = np.sort(_values(values))
    return arr[::-1] if worst == "high" else arr


def cvar(values: npt.ArrayLike, alpha: float = 0.1, worst: Worst = "high") -> float:
    """Conditional value at risk: mean of the worst ``k = ceil(alpha N)`` of the N values
    (the highest for ``worst="high"``, e.g. costs; the lowest for ``"low"``, e.g. returns).
    ``alpha`` in (0, 1]; ``alpha = 1`` gives the mean. ``alpha N`` within 1e-12 relative of an
    integer counts as that integer (0.1 * 30 -> 3)."""
    if not (0 < float(alpha) <= 1):
        raise ValueError(f"alpha must be in (0, 1], got {alpha}")
    arr = _sorted_worst_first(values, worst)
    return float(np.mean(arr[: cvar_count(arr.size, alpha)]))


def cvar_count(n: int, alpha: float) -> int:
    """How many of ``n`` values :func:`cvar` averages: ``ceil(alpha n)``, at least 1."""
    return max(1, math.ceil(float(alpha) * n * (1 - 1e-12)))


def worst_case(values: npt.ArrayLike, worst: Worst = "high") -> float:
    """The worst value: max for ``worst="high"`` (costs), min for ``"low"``."""
    return float(_sorted_worst_first(values, worst)[0])


def bootstrap_ci(
    values: npt.ArrayLike,
    stat: Callable[[FloatArray], Any] = np.mean,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
    quantile_method: QuantileMethod = "linear",
    vectorized: bool | None = None,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat``: resample the N values with replacement
    ``n_resamples`` times (``np.random.default_rng(seed)``, all resamples drawn at once as an
    ``(n_resamples, N)`` index array, so deterministic for a seed) and return the
    ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles of the statistic
    (``np.quantile`` with ``method=quantile_method``; ``"inverted_cdf"`` interpolates nothing,
    so a statistic that can be ``inf`` keeps its order).

    ``vectorized``: ``stat`` takes an ``axis`` keyword and reduces along it (as
    ``scipy.stats.bootstrap``'s option of that name), so all resamples are evaluated in one
    call; the default ``None`` means true for ``np.mean`` and ``np.median``, false otherwise
    (``stat`` is then called once per resample on a 1-D array)."""
    arr = _values(values)
    if not (0 < float(confidence) < 1):
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_resamples) != n_resamples or n_resamples < 1:
        raise ValueError(f"n_resamples must be a positive integer, got {n_resamples}")
    rng = np.random.default_rng(seed)
    samples = arr[rng.integers(0, arr.size, size=(int(n_resamples), arr.size))]
    if vectorized is None:
        vectorized = stat is np.mean or stat is np.median
    if vectorized:
        stats = np.asarray(stat(samples, axis=-1), dtype=np.float64)  # type: ignore[call-arg]
        if stats.shape != (int(n_resamples),):
            raise ValueError(
                f"a vectorized stat must reduce (n_resamples, N) along axis -1 to "
                f"({int(n_resamples)},), got shape {stats.shape}"
            )
    else:
        stats = np.empty(int(n_resamples))
        for i, sample in enumerate(samples):
            s = np.asarray(stat(sample), dtype=np.float64)
            if s.size != 1:
                raise ValueError(f"stat must return a scalar, got shape {s.shape}")
            stats[i] = s.item()
    lo, hi = np.quantile(
        stats, [(1 - confidence) / 2, (1 + confidence) / 2], method=quantile_method
    )
    return float(lo), float(hi)
