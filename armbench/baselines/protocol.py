"""The policy protocol shared by classical controllers and learned agents (SB3-compatible).

``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``
exactly as Stable-Baselines3's ``BasePolicy.predict``: a batch of observations in, a batch of
actions out (a single observation gives a single action). Dynamic controllers carry their
internal state (integrators, observers, H-infinity states) in ``state`` — an array of shape
``(n_envs, n_states)`` — and reset the rows where ``episode_start`` is true, so SB3's
``evaluate_policy`` and ``VecEnv`` loops run them unchanged.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from armbench.envs.layout import ObservationLayout
from armbench.envs.loop import affine_step, model_step
from armbench.errors import ControllerDivergedError, DesignError
from armbench.predict_adapter import as_batch, episode_starts, recurrent_state, unbatch

FloatArray = npt.NDArray[np.float64]


@runtime_checkable
class Policy(Protocol):
    """Anything with SB3's ``predict`` signature."""

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: npt.NDArray[Any] | tuple[npt.NDArray[Any], ...] | None = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[Any], Any]:
        """Actions for a batch of observations (and the next recurrent state)."""
        ...


@dataclass(frozen=True)
class Measurements:
    """What a controller can see, decoded from a batch of observations (joint space, SI).

    Attributes
    ----------
    q : (B, n) measured joint angles [rad] (m for the block), unwrapped near the reference
    qd : (B, n) measured joint velocities [rad/s], or None in output-feedback mode
    r, rd, rdd : (B, n) reference and its derivatives in joint units, ``rd``/``rdd`` zero when
        the observation does not carry them
    e : (B, n) measured tracking error ``r - q`` [rad]
    y : (B, n) measured output in output units (V for ``marques``)
    ey : (B, n) tracking error in output units
    """

    q: FloatArray
    qd: FloatArray | None
    r: FloatArray
    rd: FloatArray
    rdd: FloatArray
    e: FloatArray
    y: FloatArray
    ey: FloatArray


@dataclass(frozen=True)
class ObservationMap:
    """How to read an armbench observation and how to write an action for one env.

    Built from the env (:meth:`from_env`): the named layout, the sensor gain (V/rad for
    ``marques``), the actuator limits and whether the env expects normalised actions.
    """

    names: tuple[str, ...]
    n_joints: int
    output_gain: float
    u_max: FloatArray
    normalized_actions: bool
    dt: float
    has_velocity: bool

    @classmethod
    def from_env(cls, env: gym.Env[Any, Any] | Any) -> ObservationMap:
        """Read the layout of an armbench env (wrapped or not)."""
        base: Any = getattr(env, "unwrapped", env)
        sim = getattr(base, "sim", None)
        if sim is None or not hasattr(base, "obs_names"):
            raise DesignError(
                f"{type(base).__name__} is not an armbench env (no obs_names/sim); build the "
                "controller with an env from gym.make('armbench/...')"
            )
        names = tuple(base.obs_names)
        n = sim.n
        return cls(
            names=names,
            n_joints=n,
            output_gain=float(sim.model.output_gain),
            u_max=np.asarray(sim.umax, dtype=np.float64),
            normalized_actions=bool(getattr(base, "normalize_actions", False)),
            dt=float(base.task.dt),
            has_velocity=ObservationLayout.from_names(names, n).columns("qd", "yd") is not None,
        )

    @functools.cached_property
    def _columns(self) -> dict[str, list[int] | None]:
        """Column indices of each named block (computed once: decode runs every step)."""
        layout = ObservationLayout.from_names(self.names, self.n_joints)
        cols = {p: layout.columns(p) for p in ("r", "e", "rd", "rdd")}
        cols["v"] = layout.columns("qd", "yd")
        return cols

    def as_batch(self, obs: npt.NDArray[Any]) -> FloatArray:
        """A (B, d) batch of observations as float64, its shape checked.

        Raises
        ------
        ValueError
            Another shape than ``(n_envs, d)``.
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != len(self.names):
            raise ValueError(
                f"observation batch must have shape (n_envs, {len(self.names)}), got {o.shape}; "
                "was the controller built for this env?"
            )
        return o

    def decode(self, obs: npt.NDArray[Any]) -> Measurements:
        """Decode a (B, d) batch of observations into joint-space measurements."""
        o = self.as_batch(obs)
        g = self.output_gain
        cols = self._columns
        r_idx, e_idx = cols["r"], cols["e"]
        if r_idx is None or e_idx is None:
            raise DesignError("observation lacks the reference r and error e entries")
        r_y = o[:, r_idx]
        e_y = o[:, e_idx]
        rd_idx, rdd_idx, v_idx = cols["rd"], cols["rdd"], cols["v"]
        zeros = np.zeros_like(r_y)
        y = r_y - e_y
        return Measurements(
            q=y / g,
            qd=None if v_idx is None else o[:, v_idx] / g,
            r=r_y / g,
            rd=zeros if rd_idx is None else o[:, rd_idx] / g,
            rdd=zeros if rdd_idx is None else o[:, rdd_idx] / g,
            e=e_y / g,
            y=y,
            ey=e_y,
        )

    def encode(self, u: FloatArray) -> npt.NDArray[np.float32]:
        """Physical inputs (B, n) -> the env's action batch (normalised if the env wants it)."""
        a = u / self.u_max if self.normalized_actions else u
        return np.asarray(a, dtype=np.float32)


@dataclass(frozen=True)
class AffineLaw:
    """A controller affine in the observation, written in observation coordinates.

    With ``o`` a (float64) observation of ``d`` entries and ``x`` the controller state of ``nx``
    entries: ``u = u0 + C x + D o`` (input units), ``x+ = A x + B o + L (sat(u) - u)``, the
    entries flagged in ``freeze`` held on steps where any input saturates, ``x_offset`` added
    to ``x+``, and ``x = E o`` at an episode's first step. ``sat`` clips at ``u_max``; the
    action sent to the env is ``sat(u) / action_divisor`` (``u_max`` for an env with
    normalised actions, else ones).

    Attributes
    ----------
    a, b, c, d : (nx, nx), (nx, d), (n, nx), (n, d) arrays
    u0 : (n,) array
    e : (nx, d) array
    antiwindup : (nx, n) array
    freeze : (nx,) bool array
    u_max, action_divisor : (n,) arrays
    x_offset : (nx,) array
    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    u0: FloatArray
    e: FloatArray
    antiwindup: FloatArray
    freeze: npt.NDArray[np.bool_]
    u_max: FloatArray
    action_divisor: FloatArray
    x_offset: FloatArray

    def arrays(self) -> tuple[FloatArray, ...]:
        """The float arrays in the order the compiled step takes them
        (:func:`armbench.envs.loop.affine_step`), contiguous float64."""
        return tuple(
            np.ascontiguousarray(v, dtype=np.float64)
            for v in (
                self.a,
                self.b,
                self.c,
                self.d,
                self.u0,
                self.e,
                self.antiwindup,
                self.u_max,
                self.action_divisor,
                self.x_offset,
            )
        )


@dataclass(frozen=True)
class ModelLaw:
    """A controller that uses the plant model (PD/PID with gravity compensation, computed
    torque), in the form of :func:`armbench.envs.loop.model_step`.

    Attributes
    ----------
    ints : (loop.MODEL_INTS,) int64 array
        The law's kind (``loop.LAW_PID`` or ``loop.LAW_COMPUTED_TORQUE``), the plant kind,
        measured velocity (0/1), gravity compensation (0/1), then the observation columns of
        r, e, v, rd and rdd (two per block, -1 where absent).
    floats : (3,) array
        Output gain, control period [s], velocity filter coefficient.
    lumped : array
        The design model's lumped coefficients (the kernels' ``p``).
    kp, kd, ki : (n,) arrays
        Gains in input units per rad (``kd`` is ``Kv`` [1/s] for computed torque).
    u_max, action_divisor : (n,) arrays
    n_states : int
    """

    ints: npt.NDArray[np.int64]
    floats: FloatArray
    lumped: FloatArray
    kp: FloatArray
    kd: FloatArray
    ki: FloatArray
    u_max: FloatArray
    action_divisor: FloatArray
    n_states: int

    @classmethod
    def build(
        cls,
        policy: ControllerPolicy,
        kind: int,
        plant: Any,
        gains: tuple[FloatArray, FloatArray, FloatArray],
        gravity: bool,
        alpha: float = 0.0,
    ) -> ModelLaw:
        """The law of ``policy`` on the model ``plant`` (an ``ArmModel``)."""
        m, n = policy.obs_map, policy.obs_map.n_joints
        layout = ObservationLayout.from_names(m.names, n)
        ints = [kind, plant.kind, int(m.has_velocity), int(gravity)]
        for kinds in (("r",), ("e",), ("qd", "yd"), ("rd",), ("rdd",)):
            cols = layout.columns(*kinds)
            ints += (list(cols) + [-1] * (2 - n)) if cols is not None else [-1, -1]
        return cls(
            ints=np.array(ints, dtype=np.int64),
            floats=np.array([m.output_gain, m.dt, alpha], dtype=np.float64),
            lumped=np.ascontiguousarray(plant.lumped, dtype=np.float64),
            kp=np.ascontiguousarray(np.broadcast_to(gains[0], (n,)), dtype=np.float64),
            kd=np.ascontiguousarray(np.broadcast_to(gains[1], (n,)), dtype=np.float64),
            ki=np.ascontiguousarray(np.broadcast_to(gains[2], (n,)), dtype=np.float64),
            u_max=np.ascontiguousarray(m.u_max, dtype=np.float64),
            action_divisor=policy.action_divisor(),
            n_states=policy.n_states,
        )

    def arrays(self) -> tuple[Any, ...]:
        """The law in the compiled step's form."""
        return (self.ints, self.floats, self.lumped, self.kp, self.kd, self.ki, self.u_max)


def selection(obs_map: ObservationMap, kinds: tuple[str, ...]) -> FloatArray:
    """The ``(n, d)`` matrix picking, for each joint, the observation entry of the first of
    ``kinds`` present (a zero row block if none is)."""
    n, dim = obs_map.n_joints, len(obs_map.names)
    out = np.zeros((n, dim))
    cols = ObservationLayout.from_names(obs_map.names, n).columns(*kinds)
    if cols is not None:
        out[np.arange(n), cols] = 1.0
    return out


class ControllerPolicy(ABC):
    """Base class of the classical controllers: SB3's ``predict`` around a batched law.

    Subclasses implement :meth:`control` on decoded measurements and an internal state of
    ``n_states`` entries per env (0 for static laws). Actions are saturated at the actuator
    limits here, and the saturated input is handed back to :meth:`control` through
    ``u_prev_sat`` on the next call so that integrators can be conditioned (anti-windup).
    """

    #: Registry name of the controller (set by subclasses).
    name: str = "controller"

    def __init__(self, obs_map: ObservationMap, n_states: int = 0) -> None:
        self.obs_map = obs_map
        self.n_states = int(n_states)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.obs_map.dt

    def initial_state(self, n_envs: int) -> FloatArray:
        """Internal state at the start of an episode, shape (n_envs, n_states)."""
        return np.zeros((n_envs, self.n_states))

    @abstractmethod
    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Unsaturated input (B, n) and the next internal state (B, n_states)."""

    def update_state_after_saturation(
        self, state: FloatArray, state_next: FloatArray, u: FloatArray, u_sat: FloatArray
    ) -> FloatArray:
        """Anti-windup hook: adjust the next state given the saturated input (default: none).

        ``state`` is the state before this step, ``state_next`` what :meth:`control` returned.
        """
        return state_next

    def affine_law(self) -> AffineLaw | None:
        """This controller as an :class:`AffineLaw` when it is one (None: it is not).

        A subclass that returns one promises that its :meth:`control`,
        :meth:`update_state_after_saturation` and :meth:`initial_state` compute that law
        (the tests check each shipped one against them); ``predict`` then runs the law
        compiled, and the evaluator runs whole episodes of it in one compiled loop.
        """
        return None

    def model_law(self) -> ModelLaw | None:
        """This controller as a :class:`ModelLaw` when it is one (None: it is not); the same
        promise as :meth:`affine_law`."""
        return None

    @property
    def compiled_law(self) -> AffineLaw | ModelLaw | None:
        """:meth:`affine_law` or :meth:`model_law` when ``predict`` may run it: the class that
        wrote the law also wrote this controller's ``control``, anti-windup and initial
        state, none of them is replaced on the instance (a controller that changes any of
        them runs its own Python law), and the observation map is armbench's. Checked at
        every call."""
        cls = type(self)
        owner = next(
            (k for k in cls.__mro__ if "affine_law" in vars(k) or "model_law" in vars(k)),
            ControllerPolicy,
        )
        if owner is ControllerPolicy or type(self.obs_map) is not ObservationMap:
            return None
        for method in ("control", "update_state_after_saturation", "initial_state"):
            if method in vars(self) or getattr(cls, method) is not getattr(owner, method):
                return None
        return self._law[0]

    def action_divisor(self) -> FloatArray:
        """What :meth:`ObservationMap.encode` divides the input by (``u_max`` or ones)."""
        m = self.obs_map
        return m.u_max.copy() if m.normalized_actions else np.ones(m.n_joints)

    @functools.cached_property
    def _law(self) -> tuple[AffineLaw | ModelLaw | None, tuple[Any, ...], npt.NDArray[np.bool_]]:
        """The law (computed once) and its arrays in the compiled step's form."""
        law: AffineLaw | ModelLaw | None = self.affine_law()
        if law is None:
            law = self.model_law()
        if law is None:
            return None, (), np.zeros(0, dtype=bool)
        freeze = law.freeze if isinstance(law, AffineLaw) else np.zeros(0, dtype=bool)
        return law, law.arrays(), np.ascontiguousarray(freeze, dtype=np.bool_)

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
        """SB3-compatible: actions (and the next state) for a (batch of) observation(s)."""
        batch, single = as_batch(observation)
        x = recurrent_state(
            state, batch.shape[0], self.n_states, episode_start, self.initial_state, self.name
        )
        if self.compiled_law is not None:
            return self._predict_compiled(batch, x, state, episode_start, single)
        m = self.obs_map.decode(batch)
        with np.errstate(over="ignore", invalid="ignore"):
            u, x_next = self.control(m, x)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x_next))):
            raise self._diverged()
        u_sat = np.clip(u, -self.obs_map.u_max, self.obs_map.u_max)
        x_next = self.update_state_after_saturation(x, x_next, u, u_sat)
        return unbatch(self.obs_map.encode(u_sat), x_next if self.n_states else None, single)

    def _diverged(self) -> ControllerDivergedError:
        return ControllerDivergedError(
            f"{self.name}: the controller's output or state is not finite (the controller "
            "itself is unstable or was driven out of range); its episode cannot go on"
        )

    def _predict_compiled(
        self,
        batch: npt.NDArray[Any],
        x: FloatArray,
        state: Any,
        episode_start: npt.NDArray[Any] | None,
        single: bool,
    ) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
        """``predict`` through the compiled law (:func:`armbench.envs.loop.affine_step` or
        :func:`~armbench.envs.loop.model_step`)."""
        o = self.obs_map.as_batch(batch)
        rows = o.shape[0]
        starts = episode_starts(state, rows, episode_start, self.name)
        law, arrays, freeze = self._law
        u_sat = np.empty((rows, self.obs_map.n_joints))
        x_next = np.empty((rows, self.n_states))
        x0 = np.ascontiguousarray(x)
        with np.errstate(over="ignore", invalid="ignore"):
            if isinstance(law, AffineLaw):
                bad = affine_step(arrays, freeze, o, x0, starts, u_sat, x_next)
            else:
                bad = model_step(arrays, o, x0, starts, u_sat, x_next)
        if bad.any():
            raise self._diverged()
        return unbatch(self.obs_map.encode(u_sat), x_next if self.n_states else None, single)
