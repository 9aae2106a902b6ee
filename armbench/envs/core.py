"""Batched simulator state shared by the single env and the native vector env.

:class:`ArmSimulator` holds the arrays of N environments of one task and calls the compiled step
kernel. The single :class:`~armbench.envs.arm_env.ArmEnv` is an ``ArmSimulator`` with N = 1; the
vector env uses the same object with N sub-environments, so both run the same code path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from armbench.envs import kernels as K
from armbench.envs.layout import ObservationLayout
from armbench.envs.models import ArmModel, make_model
from armbench.envs.params import replace_params, scale_params
from armbench.envs.signals import Disturbance, Randomization, Reference, per_joint
from armbench.envs.stepper import (
    init_rows,
    initial_state_from_key,
    observe_rows,
    publish_rows,
    step_batch,
    step_batch_threaded,
    true_tracking,
)
from armbench.envs.tasks import TaskConfig

FloatArray = npt.NDArray[np.float64]

#: Keys accepted by ``reset(options=...)``.
RESET_OPTIONS = ("initial_state", "reference", "disturbance", "params")

_ANGLE_MODES = {"raw": 0, "wrapped": 1, "sincos": 2}
#: numpy dtype kinds accepted as actions: signed/unsigned integers and floats
_ACTION_KINDS = "iuf"


#: Rows from which :meth:`ArmSimulator.step` shares the rows among threads by default; below,
#: the serial kernel. Measured on the 2-core machine (``benchmarks/env_throughput.py``'s
#: scaling curve; a row's step costs about 0.4 us on an idle core): below 512 rows the threaded
#: step never won; at 512 it broke even on the workqueue layer with the cores shared with other
#: work (load average 8; numba's OpenMP layer, spinning, lost up to 16,384 rows at that load).
THREADED_MIN_ROWS = 512


def usable_threads() -> int:
    """Threads a threaded step may use: the CPUs of this process's affinity mask
    (``os.sched_getaffinity``), at most numba's ``NUMBA_NUM_THREADS`` [1]."""
    affinity = getattr(os, "sched_getaffinity", None)  # None on macOS and Windows
    cpus = len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)
    return max(1, min(cpus, thread_limit()))


def thread_limit() -> int:
    """numba's ``NUMBA_NUM_THREADS`` (its environment variable, else the CPU count): the most
    threads numba can run in this process [1]."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def _numeric_elements(action: Any) -> bool:
    """True if ``action`` (a number or nested lists/tuples of numbers) holds only real numbers."""
    if isinstance(action, (list, tuple)):
        return all(_numeric_elements(a) for a in action)
    if isinstance(action, np.ndarray):
        return action.dtype.kind in _ACTION_KINDS
    return isinstance(action, (int, float, np.integer, np.floating)) and not isinstance(
        action, (bool, np.bool_)
    )


def _has_masked_entries(action: Any) -> bool:
    """True if ``action`` is a :class:`numpy.ma.MaskedArray` with at least one masked entry."""
    return isinstance(action, np.ma.MaskedArray) and bool(np.ma.is_masked(action))


def is_fast_action(actions: Any, shape: tuple[int, ...]) -> bool:
    """True if ``actions`` may skip :func:`checked_actions`: exactly an ``ndarray`` (not a
    subclass such as a masked array) of ``shape`` with an int or float dtype.

    Such an action still has its finiteness checked: by the step kernel, which rejects a NaN or
    inf input before it changes anything (:meth:`ArmSimulator.step` raises ``ValueError``).
    """
    return (
        type(actions) is np.ndarray
        and actions.shape == shape
        and actions.dtype.kind in _ACTION_KINDS
    )


def checked_actions(
    actions: Any, shape: tuple[int, ...], what: str = "action"
) -> npt.NDArray[np.float64]:
    """Validate actions and return them as a float64 array of exactly ``shape``.

    The one check of every action that enters a simulator (single and vector env) but the
    fast path's (:func:`is_fast_action`: a plain ``ndarray`` of the right shape and a real
    dtype, whose finiteness the step kernel checks).

    Parameters
    ----------
    actions : array_like
        Real numbers (int or float dtypes, or Python numbers / nested lists of numbers), actuator
        input units (N m, N or V), or normalised units with ``normalize_actions=True``.
    shape : tuple of int
        The expected shape: ``(n,)`` for a single env (``n = 1`` also accepts a scalar, as
        Gymnasium's ``Box`` does), ``(num_envs, n)`` for the vector env.
    what : str
        Name used in messages.

    Returns
    -------
    ndarray of float64, shape ``shape``

    Raises
    ------
    TypeError
        None, strings, bools, complex numbers, objects or ragged lists.
    ValueError
        Another shape (no silent reshaping of extra or missing axes), NaN/inf entries, or a
        :class:`numpy.ma.MaskedArray` with masked entries (the mask is not dropped silently).
    """
    expected = f"a real (int or float) array of shape {shape}"
    if actions is None or isinstance(actions, (str, bytes)):
        raise TypeError(f"{what} must be {expected}, got {actions!r}")
    if _has_masked_entries(actions) or (
        isinstance(actions, (list, tuple)) and _holds_masked(actions)
    ):
        raise ValueError(
            f"{what} is (or holds) a masked array with masked entries; a masked entry is not an "
            "actuator input, and its hidden value would be applied: fill it "
            "(e.g. actions.filled(0.0)) or pass a plain ndarray"
        )
    if isinstance(actions, (list, tuple)) and not _numeric_elements(actions):
        raise TypeError(f"{what} must be {expected} (numbers only), got {actions!r}")
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{what} must be {expected}, got {actions!r} ({e})") from e
    if arr.dtype.kind not in _ACTION_KINDS:
        raise TypeError(
            f"{what} must be {expected}, got dtype {arr.dtype} ({type(actions).__name__}); "
            "bools, complex numbers, strings and objects are not actuator inputs"
        )
    if arr.shape != shape and not (len(shape) == 1 and shape == (1,) and arr.shape == ()):
        raise ValueError(
            f"{what} must have shape {shape} (one input per joint"
            f"{' per sub-environment' if len(shape) == 2 else ''}), got {arr.shape}"
        )
    out = np.asarray(arr, dtype=np.float64).reshape(shape)
    if not np.all(np.isfinite(out)):
        row = int(np.flatnonzero(~np.all(np.isfinite(out.reshape(-1, shape[-1])), axis=1))[0])
        raise ValueError(
            f"action of environment {row} is not finite: "
            f"{out.reshape(-1, shape[-1])[row].tolist()}; actions must be finite actuator "
            "inputs (NaN/inf are rejected, large values are saturated)"
        )
    return out


def _holds_masked(action: Any) -> bool:
    """True if nested lists/tuples ``action`` hold a masked array with masked entries."""
    if isinstance(action, (list, tuple)):
        return any(_holds_masked(a) for a in action)
    return _has_masked_entries(action)


def observation_names(task: TaskConfig, n: int) -> tuple[str, ...]:
    """Names of the observation entries, in order (see
    :class:`~armbench.envs.layout.ObservationLayout`)."""
    return ObservationLayout.of_task(task, n).names


class ArmSimulator:
    """N environments of one task, stepped together by the compiled kernel.

    Parameters
    ----------
    task : TaskConfig
        The task configuration.
    num_envs : int
        Batch size N.
    num_threads : int, optional
        Threads a step shares the rows among (numba's threading layer, ``prange`` over rows;
        1: the serial kernel). Default: :func:`usable_threads` from :data:`THREADED_MIN_ROWS`
        rows on, else 1. At most ``NUMBA_NUM_THREADS``; a step never uses more threads than
        ``numba.get_num_threads()`` of the calling thread. Results do not depend on it (each
        row is computed by the same scalar code, bit for bit).

    Notes
    -----
    The state arrays (``x``, ``u_cmd``, ``obs``, ...) are updated in place, never rebound: the
    kernel's arguments are bound once.
    """

    def __init__(self, task: TaskConfig, num_envs: int, num_threads: int | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        limit = thread_limit()
        if num_threads is None:
            num_threads = usable_threads() if num_envs >= THREADED_MIN_ROWS else 1
        elif (
            isinstance(num_threads, bool)
            or not isinstance(num_threads, int)
            or not 1 <= num_threads <= limit
        ):
            raise ValueError(
                f"num_threads must be an integer in [1, NUMBA_NUM_THREADS = {limit}], got "
                f"{num_threads!r}; pass None for the default, or raise NUMBA_NUM_THREADS in the "
                "environment before numba is imported"
            )
        self.num_threads: int = num_threads
        self.task = task
        self.model: ArmModel = make_model(task.plant, **task.params)
        n = self.n = self.model.n_joints
        self.num_envs = num_envs
        self.kind = self.model.kind
        self.umax = per_joint(task.action_limit, n, "action_limit")
        if not np.all(np.isfinite(self.umax)) or np.any(self.umax <= 0):
            raise ValueError(f"action_limit must be finite and > 0, got {self.umax.tolist()}")
        self.q_op = per_joint(task.operating_point, n, "operating_point")
        if len(task.q_bounds) != n:
            raise ValueError(f"q_bounds needs {n} (low, high) pairs, got {task.q_bounds!r}")
        self.q_lo = np.array([b[0] for b in task.q_bounds], dtype=np.float64)
        self.q_hi = np.array([b[1] for b in task.q_bounds], dtype=np.float64)
        self.qd_max = per_joint(task.qd_max, n, "qd_max")
        self.nominal_lumped = self.model.lumped
        self.obs_names = observation_names(task, n)
        self.obs_dim = len(self.obs_names)
        self.default_disturbance = task.disturbance.encode(n)
        self._x0_base, self._x0_spread = self._validate_default_episode()
        self._static_reference = task.reference.static_encoding(n)

        shape = (num_envs, n)
        self.x = np.zeros((num_envs, 2 * n))
        self.u_cmd = np.zeros(shape)
        self._u_kept = np.zeros(shape)  # the inputs before set_actions, until step accepts
        self._staged: Any = None  # the actions of set_actions, until step
        self.u_applied = np.zeros(shape)
        self.d_applied = np.zeros(shape)
        self.params = np.tile(self.nominal_lumped, (num_envs, 1))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.keys = np.zeros(num_envs, dtype=np.uint64)
        self.ref_kind = np.zeros(shape, dtype=np.int64)
        self.ref_par = np.zeros((num_envs, n, K.N_REF_PAR))
        self.dist_par = np.tile(self.default_disturbance, (num_envs, 1, 1))
        self.dist_state = np.zeros(shape)
        self.integ = np.zeros(shape)
        self.obs = np.zeros((num_envs, self.obs_dim), dtype=np.float32)
        self.reward = np.zeros(num_envs)
        self.status = np.zeros(num_envs, dtype=np.int8)
        self.cfg_f, self.cfg_i = self._configuration()
        self._kernel_args = (  # in step_batch's order (the arrays are never rebound)
            self.kind,
            self.x,
            self.u_cmd,
            self.u_applied,
            self.d_applied,
            self.params,
            self.umax,
            self.task.dt,
            self.task.substeps,
            self.steps,
            self.keys,
            self.ref_kind,
            self.ref_par,
            self.dist_par,
            self.dist_state,
            self.integ,
            self.cfg_f,
            self.cfg_i,
            self.obs,
            self.reward,
            self.status,
        )

        self._publish_args = (  # publish_rows' arrays, in its order (never rebound)
            self.x,
            self.steps,
            self.task.dt,
            self.u_cmd,
            self.u_applied,
            self.d_applied,
            self.status,
            self.obs,
            self.reward,
        )

    # ------------------------------------------------------------------ configuration
    def _configuration(self) -> tuple[FloatArray, npt.NDArray[np.int64]]:
        t, n = self.task, self.n
        pos_std, vel_std = t.noise.validated(n)
        err_scale = per_joint(t.error_scale, n, "error_scale")
        if np.any(err_scale <= 0):
            raise ValueError(f"error_scale must be > 0, got {err_scale.tolist()}")
        cfg_f = np.zeros(K.N_CFG_F)
        cfg_f[K.CF_POS_STD : K.CF_POS_STD + n] = pos_std
        cfg_f[K.CF_VEL_STD : K.CF_VEL_STD + n] = vel_std
        cfg_f[K.CF_QUANTUM] = t.noise.quantum
        cfg_f[K.CF_ERR_SCALE : K.CF_ERR_SCALE + 2] = 1.0
        cfg_f[K.CF_ERR_SCALE : K.CF_ERR_SCALE + n] = err_scale
        cfg_f[K.CF_EFFORT_W] = t.effort_weight
        cfg_f[K.CF_INTEG_CLIP] = t.integral_clip
        cfg_f[K.CF_Q_LO : K.CF_Q_LO + n] = self.q_lo
        cfg_f[K.CF_Q_HI : K.CF_Q_HI + n] = self.q_hi
        cfg_f[K.CF_QD_MAX : K.CF_QD_MAX + n] = self.qd_max
        cfg_f[K.CF_TERM_COST] = t.termination_cost
        cfg_f[K.CF_OBS_CLIP] = 1e30
        cfg_f[K.CF_BONUS] = t.precision_bonus
        band = per_joint(
            t.precision_band if t.precision_band is not None else t.error_scale, n, "precision_band"
        )
        if np.any(band <= 0):
            raise ValueError(f"precision_band must be > 0, got {band.tolist()}")
        cfg_f[K.CF_BONUS_BAND : K.CF_BONUS_BAND + 2] = 1.0
        cfg_f[K.CF_BONUS_BAND : K.CF_BONUS_BAND + n] = band
        scales = t.score_scales()
        cfg_f[K.CF_SCORE_BAND : K.CF_SCORE_BAND + 2] = 1.0
        cfg_f[K.CF_SCORE_BAND : K.CF_SCORE_BAND + n] = scales.tracking
        cfg_f[K.CF_RATE_SCALE : K.CF_RATE_SCALE + 2] = 1.0
        cfg_f[K.CF_RATE_SCALE : K.CF_RATE_SCALE + n] = scales.rate
        cfg_i = np.zeros(K.N_CFG_I, dtype=np.int64)
        cfg_i[K.CI_ANGLE_MODE] = _ANGLE_MODES[t.angle_encoding]
        cfg_i[K.CI_VELOCITY] = 0 if t.output_feedback else 1
        cfg_i[K.CI_REF_DERIVS] = t.reference_derivatives
        cfg_i[K.CI_INTEGRAL] = 1 if t.integral_error else 0
        cfg_i[K.CI_REWARD] = 1 if t.reward == "score" else 0
        cfg_i[K.CI_HORIZON] = t.max_episode_steps
        return cfg_f, cfg_i

    def _validate_default_episode(self) -> tuple[FloatArray, FloatArray]:
        """Check that the whole initial-state box lies in the safe region; return it."""
        init = self.task.initial
        n = self.n
        arrs = {}
        for what in ("q", "qd", "q_spread", "qd_spread"):
            arr = per_joint(getattr(init, what), n, f"initial.{what}")
            if not np.all(np.isfinite(arr)) or (what.endswith("spread") and np.any(arr < 0)):
                raise ValueError(
                    f"initial.{what} must be finite (spreads >= 0), got {arr.tolist()}"
                )
            arrs[what] = arr
        q, dq = arrs["q"], arrs["q_spread"]
        if np.any(q - dq < self.q_lo) or np.any(q + dq > self.q_hi):
            raise ValueError(
                f"initial.q = {q.tolist()} +- {dq.tolist()} leaves the safe region "
                f"q_bounds = {self.task.q_bounds}"
            )
        if np.any(np.abs(arrs["qd"]) + arrs["qd_spread"] > self.qd_max):
            raise ValueError(f"initial.qd +- qd_spread exceeds qd_max = {self.qd_max.tolist()}")
        base = np.concatenate([q, arrs["qd"]])
        spread = np.concatenate([dq, arrs["qd_spread"]])
        return base, spread

    # ------------------------------------------------------------------ episodes
    def reset_rows(
        self,
        rows: npt.NDArray[np.intp],
        rngs: Sequence[np.random.Generator],
        options: Mapping[str, Any] | None = None,
    ) -> None:
        """Start new episodes in ``rows``; row ``rows[k]`` draws from ``rngs[k]`` in a fixed order.

        Each row first draws its episode key (one 64-bit word of its generator); the initial
        state, the sensor noise, random setpoints and band-limited disturbances are pure functions
        of that key (counter-based, compiled). Then, if needed, the parameter perturbation and the
        reference's own draws (e.g. :class:`~armbench.envs.signals.RandomQuintic`) come from the
        generator. So a row of the vector env and a single env reset with the same seed start
        identical episodes, and the common case costs one generator call per row.

        ``options`` may fix ``initial_state`` (shape (2n,) ``(q, qd)`` or (n,) ``q`` [rad]),
        ``reference`` (a :class:`~armbench.envs.signals.Reference`), ``disturbance`` (a
        :class:`~armbench.envs.signals.Disturbance`) and ``params`` (parameter-field overrides
        for this episode, e.g. ``{"m3": 0.5}``).
        """
        opts = options or {}
        unknown = [k for k in opts if k not in RESET_OPTIONS]
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; valid options: {', '.join(RESET_OPTIONS)}"
            )
        rows = np.asarray(rows, dtype=np.intp)
        if not opts and self._static_reference is not None and self.task.randomization is None:
            # fast path: only the initial state and the key are drawn; one compiled call
            keys = np.array([rng.bit_generator.random_raw() for rng in rngs], dtype=np.uint64)
            kind, par = self._static_reference
            init_rows(
                rows,
                self._x0_base,
                self._x0_spread,
                keys,
                self.nominal_lumped,
                kind,
                par,
                self.default_disturbance,
                self.x,
                self.params,
                self.keys,
                self.ref_kind,
                self.ref_par,
                self.dist_par,
                self.steps,
                self.integ,
                self.dist_state,
                self.u_cmd,
                self.u_applied,
                self.d_applied,
                self.status,
                self.reward,
            )
        else:
            for k, i in enumerate(rows):
                self._reset_one(int(i), rngs[k], opts)
        bad = observe_rows(
            rows,
            self.kind,
            self.x,
            self.params,
            self.steps,
            self.task.dt,
            self.keys,
            self.ref_kind,
            self.ref_par,
            self.dist_par,
            self.integ,
            self.cfg_f,
            self.cfg_i,
            self.obs,
        )
        if bad >= 0:  # the details only when it fails
            i = int(bad)
            raise ValueError(
                f"the initial observation of environment {i} is not finite in float32: "
                f"{dict(zip(self.obs_names, self.obs[i].tolist(), strict=True))}; the reference, "
                "initial state or parameters are too large (float32 holds magnitudes up to "
                "3.4e38): choose values in the plant's range"
            )

    def _reset_one(self, i: int, rng: np.random.Generator, opts: Mapping[str, Any]) -> None:
        """General reset of row ``i`` (options, randomisation or an episode-dependent reference)."""
        n = self.n
        self.keys[i] = rng.bit_generator.random_raw()
        self.params[i] = self._episode_params(rng, opts.get("params"))
        self.x[i] = self._initial_state(int(self.keys[i]), opts.get("initial_state"))
        y0 = self.model.output_gain * self.x[i, :n]
        ref = opts.get("reference")
        if ref is None and self._static_reference is not None:
            self.ref_kind[i], self.ref_par[i] = self._static_reference
        else:
            ref = self.task.reference if ref is None else ref
            if not isinstance(ref, Reference):
                raise TypeError(
                    "reset option 'reference' must be a Reference (Hold, Step, ...), "
                    f"got {type(ref).__name__}"
                )
            self.ref_kind[i], self.ref_par[i] = ref.encode(n, rng, y0)
        dist = opts.get("disturbance")
        if dist is None:
            self.dist_par[i] = self.default_disturbance
        elif isinstance(dist, Disturbance):
            self.dist_par[i] = dist.encode(n)
        else:
            raise TypeError(
                f"reset option 'disturbance' must be a Disturbance, got {type(dist).__name__}"
            )
        rnd = self.task.randomization
        if isinstance(rnd, Randomization):  # the last draw, so the others do not shift
            self.dist_par[i, :, K.D_SENSOR_SCALE] = rnd.noise_factor(rng)
        self.steps[i] = 0
        self.integ[i] = 0.0
        self.dist_state[i] = 0.0
        self.u_cmd[i] = 0.0
        self.u_applied[i] = 0.0
        self.d_applied[i] = 0.0
        self.status[i] = 0
        self.reward[i] = 0.0

    def _episode_params(
        self, rng: np.random.Generator, overrides: Mapping[str, float] | None
    ) -> FloatArray:
        rnd = self.task.randomization
        if not overrides and rnd is None:
            return self.nominal_lumped
        params = self.model.params
        if isinstance(
            rnd, Randomization
        ):  # draws first, so an explicit override never shifts the draws
            factors = {k: rng.uniform(lo, hi) for k, (lo, hi) in sorted(rnd.scale.items())}
            params = scale_params(params, factors)
            absolute = {k: rng.uniform(lo, hi) for k, (lo, hi) in sorted(rnd.absolute.items())}
            if absolute:
                params = replace_params(params, **absolute)
        if overrides:  # explicit values win over randomisation
            if not isinstance(overrides, Mapping):
                raise TypeError("reset option 'params' must be a mapping of field -> value")
            params = replace_params(params, **dict(overrides))
        return params.lumped()

    def _initial_state(self, key: int, given: Any) -> FloatArray:
        n = self.n
        if given is not None:
            if np.ndim(given) != 1:
                raise ValueError(
                    f"reset option 'initial_state' must be a flat sequence of {n} (q) or "
                    f"{2 * n} (q, qd) numbers, got shape {np.shape(given)}"
                )
            x0 = np.asarray(given, dtype=np.float64).reshape(-1)
            if x0.shape == (n,):
                x0 = np.concatenate([x0, np.zeros(n)])
            if x0.shape != (2 * n,):
                raise ValueError(
                    f"reset option 'initial_state' must have {n} (q) or {2 * n} "
                    f"(q, qd) entries, got shape {np.shape(given)}"
                )
            if not np.all(np.isfinite(x0)):
                raise ValueError(f"reset option 'initial_state' must be finite, got {x0.tolist()}")
        else:  # the initial-state box was validated in __init__
            x0 = np.empty(2 * n)
            initial_state_from_key(np.uint64(key), self._x0_base, self._x0_spread, x0)
            return x0
        q0, qd0 = x0[:n], x0[n:]
        if np.any(q0 < self.q_lo) or np.any(q0 > self.q_hi) or np.any(np.abs(qd0) > self.qd_max):
            raise ValueError(
                f"initial state q = {q0.tolist()} rad, qd = {qd0.tolist()} rad/s is outside the "
                f"task's safe region (q_bounds = {self.task.q_bounds}, qd_max = "
                f"{self.qd_max.tolist()}); choose a state inside it"
            )
        return x0

    # ------------------------------------------------------------------ stepping
    def set_actions(self, actions: Any, scale: FloatArray | None, batched: bool) -> None:
        """Store ``actions * scale`` as the inputs of the next :meth:`step`.

        ``batched``: shape ``(num_envs, n)`` (the vector env), else ``(n,)`` for row 0.
        ``scale``: what an action is multiplied by (``u_max`` with normalised actions), None
        for none. A plain ``ndarray`` of the right shape and a real dtype takes the fast path
        (:func:`is_fast_action`: :meth:`step` rejects a NaN or inf entry, restoring the inputs
        it had); anything else is validated and converted by :func:`checked_actions`.
        """
        shape = self.u_cmd.shape if batched else self.u_cmd.shape[1:]
        if not is_fast_action(actions, shape):
            actions = checked_actions(actions, shape, "actions" if batched else "action")
        np.copyto(self._u_kept, self.u_cmd)  # put back by step() if it rejects these actions
        self._staged = actions
        target = self.u_cmd if batched else self.u_cmd[0]
        if scale is None:
            target[...] = actions
        else:
            np.multiply(actions, scale, out=target)

    def step(self) -> None:
        """Advance all rows by one control period with the inputs in :attr:`u_cmd`.

        Raises
        ------
        ValueError
            An input is NaN or inf. Nothing changes: the inputs of :meth:`set_actions` are
            replaced by those held before it.
        """
        bad = self._call(step_batch, step_batch_threaded, self._kernel_args)
        staged, self._staged = self._staged, None
        if bad >= 0:
            shown = self.u_cmd[bad].tolist()
            if staged is not None:  # the caller's action, and the inputs held before it
                shown = np.asarray(staged, dtype=np.float64).reshape(self.u_cmd.shape)[bad].tolist()
                np.copyto(self.u_cmd, self._u_kept)
            raise ValueError(
                f"action of environment {bad} is not finite: {shown}; actions must be finite "
                "actuator inputs (NaN/inf are rejected, large values are saturated)"
            )

    def kernel_arguments(self) -> tuple[Any, ...]:
        """The arguments of :func:`~armbench.envs.stepper.step_batch` (and of its threaded
        twin) for this simulator's arrays, in order (the arrays themselves, not copies)."""
        return self._kernel_args

    def publish(self, max_steps: int) -> tuple[npt.NDArray[Any], ...]:
        """What a vector step hands out, as new arrays: ``(obs, reward, terminated,
        truncated, state, time, u_applied, saturation, disturbance, diverged, nonfinite)``,
        ``truncated`` from ``steps >= max_steps`` (:func:`~armbench.envs.stepper.publish_rows`)."""
        return tuple(publish_rows(*self._publish_args, max_steps))

    def _call(self, serial: Any, threaded: Any, args: tuple[Any, ...]) -> Any:
        """``serial(*args)``, or with more than one thread ``threaded(*args)`` on
        ``min(num_threads, numba.get_num_threads())`` threads, the calling thread's numba
        thread count restored afterwards."""
        if self.num_threads == 1:
            return serial(*args)
        caller = numba.get_num_threads()
        threads = min(self.num_threads, caller)
        if threads == 1:
            return serial(*args)
        if threads == caller:  # the common case: no thread count to set and restore
            return threaded(*args)
        numba.set_num_threads(threads)
        try:
            return threaded(*args)
        finally:
            numba.set_num_threads(caller)

    @property
    def time(self) -> npt.NDArray[np.float64]:
        """Time since the start of each episode [s], shape (N,)."""
        return np.asarray(self.steps * self.task.dt, dtype=np.float64)

    def true_output_and_reference(self) -> tuple[FloatArray, FloatArray]:
        """Noise-free output ``y`` and exact reference ``r`` of every row now, shapes (N, n).

        Output units (rad, V or m), float64: what the evaluator scores (the observation holds
        the measured, noisy and float32 versions).
        """
        r = np.empty((self.num_envs, self.n))
        y = np.empty((self.num_envs, self.n))
        true_tracking(
            self.kind,
            self.x,
            self.params,
            self.steps,
            self.task.dt,
            self.keys,
            self.ref_kind,
            self.ref_par,
            r,
            y,
        )
        return y, r

    def reference_positions(self, i: int) -> FloatArray:
        """Reference of row ``i`` converted to joint angles [rad] (for rendering)."""
        start = self.obs_names.index("r1")
        return np.asarray(self.obs[i, start : start + self.n], dtype=np.float64) / (
            self.model.output_gain
        )
