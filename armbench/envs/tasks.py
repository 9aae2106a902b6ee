r"""Task configurations: everything an environment needs besides the plant physics.

A :class:`TaskConfig` is a frozen dataclass; the registered environments are built from the named
configurations in :data:`TASKS`, and any field can be overridden by keyword
(``gym.make("armbench/KhanTracking-v0", dt=0.005)``).

Default control periods (and why):

=================  ========  ========  =====================================================
task               dt [ms]   substeps  reason
=================  ========  ========  =====================================================
bhadra-upright     10        1         open-loop poles +-2.04, +-1.28 rad/s; LQR/LQG loops of a
                                       few rad/s; RK4 step error ~ (h lambda)^5 < 1e-9
khan-tracking      10        2         viscous-friction pole near -110 rad/s: 5 ms substeps keep
                                       h ``|lambda|`` = 0.55, well inside RK4's stability region
textbook-rr        5         1         computed torque with 20 rad/s closed-loop bandwidth
marques-*          1         1         the [Marques] controller was implemented at 1 ms (it has a
                                       pole near -1650 rad/s)
cs223a-block*      1         1         Coulomb smoothing (30 N over 0.01 m/s on 4 kg) is stiff
=================  ========  ========  =====================================================

The benchmark score
-------------------
Every task states the three physical scales of the benchmark's per-episode ``score`` (lower is
better; :func:`armbench.evaluate.spec.metrics.episode_score` computes it from a recorded
episode, the ``-v1`` envs pay minus its per-step terms as reward). Per step ``k`` of an episode
of ``N`` steps, summed over joints ``j``:

.. math::

    c_k = \sum_j \left(\frac{e_{jk}}{b_j}\right)^2
        + \sum_j \left(\frac{u_{jk}}{u_{\max,j}}\right)^2
        + \sum_j \frac{|u_{jk} - u_{j,k-1}|}{\omega_{a,j}\, u_{\max,j}\, \Delta t},
    \qquad \text{score} = \frac{1}{N} \sum_{k=1}^{N} c_k

(the rate term starts at the second step: before the first there is no applied input to
compare with). Each term is 1 at the edge of what the hardware accepts: the true tracking
error ``e`` at the task's success band ``b`` (``success_band``, the settling requirement), the
applied input ``u`` at the actuator limit (``action_limit``), and the input's total variation
per second at ``omega_a u_max``, the slew of a full-scale input at the actuator bandwidth
``omega_a`` (``actuator_bandwidth``; a full-scale sinusoid at ``omega_a`` costs ``2/pi`` per
step). So the rate term is the input-variation metric (``input_variation_per_s``) divided by
``omega_a u_max``: chattering between the limits every step costs about
``2 / (omega_a dt)`` per step and per joint. Like the comma.ai controls challenge's total cost
(lateral error plus jerk), it charges tracking and the wear a fast-moving input causes together.

=================  ============  ===========  ===================================================
task               band          omega_a      why
=================  ============  ===========  ===================================================
bhadra-upright     0.2 deg       20 rad/s     band: 2 % of the +-5 deg setpoint range; the heavy
                                              geared arm (kr = 100) is given an actuator 10x its
                                              fastest open-loop pole (2.04 rad/s) (armbench's)
khan-tracking      0.03 rad      10 rad/s     band: 2 % of the +-pi/2 moves; [Khan]'s
                                              input-multiplicative uncertainty
                                              ``(3 s + 2.843)/(s + 28.43)`` reaches 100 % at
                                              10 rad/s: above it the input channel is unknown
marques-stable     0.08 V        100 rad/s    band: 2 % of the +-2 V setpoints; [Marques]'
                                              specification rolls T off above about 100 rad/s
marques-inverted   0.04 V        100 rad/s    band: 2 % of the +-1 V setpoints; as above
textbook-rr        0.05 rad      200 rad/s    armbench's: 10x the 20 rad/s computed-torque loop
cs223a-block*      0.05 m        30 rad/s     armbench's: 10x the 3 rad/s PD loop ([CS223A])
=================  ============  ===========  ===================================================
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from armbench._names import suggest as _suggest
from armbench._names import unknown_name as _unknown
from armbench.envs.params import MARQUES_POT_GAIN_V_PER_RAD, marques_interval_fractions
from armbench.envs.signals import (
    Disturbance,
    Hold,
    InitialState,
    MultiStep,
    PerJoint,
    Randomization,
    RandomQuintic,
    Reference,
    SensorNoise,
    per_joint,
)

AngleEncoding = Literal["raw", "wrapped", "sincos"]
RewardKind = Literal["cost", "score"]
DEG = math.pi / 180.0
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ScoreScales:
    """The per-joint scales of the benchmark score (see the module docstring), shapes (n,).

    Attributes
    ----------
    tracking : tracking error that costs 1 per step (the success band), output units.
    effort : input that costs 1 per step (the actuator limit), input units.
    rate : input total variation per second that costs 1 per step
        (``actuator_bandwidth * action_limit``), input units / s.
    """

    tracking: FloatArray
    effort: FloatArray
    rate: FloatArray


@dataclass(frozen=True)
class AgentDefaults:
    """How the shipped agents train on a task (a fact of the task, next to its config).

    Attributes
    ----------
    train_env_kwargs : dict
        :class:`TaskConfig` overrides used only while training: the reward's shaping (a
        precision bonus inside the success band; the benchmark evaluates every controller on the
        unshaped reward) and the control period the agent acts at. The [Marques] tasks run at
        1 ms, an agent decides every 10 ms (``dt=0.01`` with 10 RK4 substeps of 1 ms, exactly
        the physics of holding its action for 10 steps).
    action_repeat : int
        The agent decides every ``action_repeat``-th step of the task's own env and holds its
        action in between (10 for the [Marques] tasks).
    """

    train_env_kwargs: dict[str, Any] = field(default_factory=dict)
    action_repeat: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.train_env_kwargs, dict) or not all(
            isinstance(k, str) for k in self.train_env_kwargs
        ):
            raise TypeError(
                "AgentDefaults.train_env_kwargs must be a dict of TaskConfig field -> value, "
                f"got {self.train_env_kwargs!r}"
            )
        _integer("action_repeat", self.action_repeat, 1)


@dataclass(frozen=True)
class TaskConfig:
    """Configuration of one arm task.

    Attributes
    ----------
    name : str
        Task name (for messages and reports).
    plant : str
        Parameter-set name for :func:`armbench.envs.make_model`.
    params : dict
        Parameter-field overrides of the plant (SI units).
    action_limit : float or tuple
        Actuator limit per joint (N m, N or V); the action space is ``[-limit, limit]``.
    dt : float
        Control period [s]; the action is held (zero-order hold) over it.
    substeps : int
        RK4 physics steps per control period.
    operating_point : float or tuple
        Nominal joint configuration [rad] (the linearisation point of the classical designs).
    initial : InitialState
        Initial-state distribution [rad, rad/s].
    reference : Reference
        Reference generator, in output units (rad, or V for ``marques``).
    disturbance : Disturbance
        Input disturbance, in input units.
    noise : SensorNoise
        Measurement noise, in output units.
    randomization : Randomization, "default" or None
        Per-episode parameter perturbation (domain randomisation); ``"default"`` selects the
        plant's documented ranges in :data:`RANDOMIZATION_PRESETS`.
    angle_encoding : {"raw", "wrapped", "sincos"}
        How measured positions appear in the observation.
    output_feedback : bool
        If True the observation has no velocities (positions only, as on the real one-link rig).
    reference_derivatives : int
        Number of reference derivatives in the observation (0, 1 or 2).
    integral_error : bool
        Include the integral of the measured tracking error (output units * s).
    integral_clip : float
        The integral is clipped to ``+-integral_clip``.
    error_scale : float or tuple
        Error that costs 1 per step in the reward, per joint, output units.
    effort_weight : float
        Weight of ``sum (u / u_max)^2`` in the per-step cost.
    q_bounds : tuple of (low, high)
        Safe region of each joint angle [rad]; leaving it terminates the episode.
    qd_max : float or tuple
        Safe bound of each joint speed [rad/s].
    termination_cost : float
        Cost added on the step that leaves the safe region (so that ending an episode early never
        pays).
    precision_bonus : float
        Optional reward shaping for training (0 = off, the benchmark's reward): adds
        ``precision_bonus * mean_j exp(-(e_j / precision_band_j)^2)`` per step.
    precision_band : float or tuple, optional
        Width of the bonus (output units); default ``error_scale``.
    max_episode_steps : int
        Episode length in control periods (registered with the env id).
    success_band : float
        Success: no divergence and every joint's true tracking error within ``success_band``
        (output units) over the final ``success_window_s`` of an episode of the task (2 % of its
        reference range on the headline tasks). Also the tracking scale of the score.
    actuator_bandwidth : float or tuple
        Actuator bandwidth [rad/s] per joint: the score's input-rate scale is
        ``actuator_bandwidth * action_limit`` (input units / s). See the module docstring.
    success_window_s : float
        Length of the final window of the success criterion [s].
    reward : {"cost", "score"}
        ``"cost"`` (the ``-v0`` reward): minus the task cost ``sum_j (e_j / error_scale_j)^2 +
        effort_weight sum_j (u_j / u_max_j)^2`` per step. ``"score"`` (the ``-v1`` reward):
        minus the per-step benchmark score ``c_k`` of the module docstring, so the return of an
        episode that runs to its end is ``-N * score``. In both, leaving the safe region costs
        ``termination_cost`` once; with ``"score"`` it also costs that step's ``c_k`` for each
        remaining step of ``max_episode_steps`` (the arm is charged as if it stayed where it
        left), so ending an episode early never pays. The evaluator scores a lost episode
        ``inf``.
    env_id : str, optional
        The Gymnasium id the task is registered under (``armbench/...-v0``); None for a task
        reachable only through the generic ``TwoLinkArm-v0``/``OneLinkArm-v0`` ids.
    score_env_id : str, optional
        The id of the task with the benchmark score as reward (``-v1``), if registered.
    agent : AgentDefaults, optional
        How the shipped agents train on the task (the headline tasks); None: no shipped agent.
    """

    name: str
    plant: str
    action_limit: PerJoint
    dt: float
    operating_point: PerJoint
    initial: InitialState
    reference: Reference
    error_scale: PerJoint
    q_bounds: tuple[tuple[float, float], ...]
    qd_max: PerJoint
    max_episode_steps: int
    success_band: float
    actuator_bandwidth: PerJoint
    substeps: int = 1
    params: dict[str, float] = field(default_factory=dict)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise: SensorNoise = field(default_factory=SensorNoise)
    randomization: Randomization | Literal["default"] | None = None
    angle_encoding: AngleEncoding = "wrapped"
    output_feedback: bool = False
    reference_derivatives: int = 2
    integral_error: bool = True
    integral_clip: float = 10.0
    effort_weight: float = 0.01
    termination_cost: float = 1000.0
    precision_bonus: float = 0.0
    precision_band: PerJoint | None = None
    success_window_s: float = 1.0
    reward: RewardKind = "cost"
    description: str = ""
    env_id: str | None = None
    score_env_id: str | None = None
    agent: AgentDefaults | None = None

    def __post_init__(self) -> None:
        self._check_types()
        _positive_number("dt", self.dt, "control period in s")
        if float(self.dt) > MAX_DT:
            raise ValueError(
                f"TaskConfig.dt must be a control period in (0, {MAX_DT:g}] s, got {self.dt!r} "
                "(a control period that long is no control loop)"
            )
        _integer("substeps", self.substeps, 1, MAX_SUBSTEPS)
        _integer("max_episode_steps", self.max_episode_steps, 1)
        if self.angle_encoding not in ("raw", "wrapped", "sincos"):
            raise ValueError(
                f"TaskConfig.angle_encoding must be 'raw', 'wrapped' or 'sincos', "
                f"got {self.angle_encoding!r}"
            )
        if isinstance(self.reference_derivatives, bool) or self.reference_derivatives not in (
            0,
            1,
            2,
        ):
            raise ValueError(
                "TaskConfig.reference_derivatives must be 0, 1 or 2, got "
                f"{self.reference_derivatives!r}"
            )
        _positive_number("integral_clip", self.integral_clip, "bound in output units * s")
        for name in ("effort_weight", "termination_cost", "precision_bonus"):
            _number(name, getattr(self, name), ">= 0 (a finite weight)", low=0.0)
        _per_joint_values("action_limit", self.action_limit, "finite and > 0", positive=True)
        if float(np.max(np.abs(np.asarray(self.action_limit, dtype=np.float64)))) > MAX_ACTION:
            raise ValueError(
                f"TaskConfig.action_limit must be within (0, {MAX_ACTION:g}] (input units), got "
                f"{self.action_limit!r}: the float32 action space must represent it"
            )
        _per_joint_values("operating_point", self.operating_point, "finite (rad)")
        _per_joint_values("error_scale", self.error_scale, "finite and > 0", positive=True)
        _per_joint_values("qd_max", self.qd_max, "finite and > 0 rad/s", positive=True)
        if self.precision_band is not None:
            _per_joint_values("precision_band", self.precision_band, "finite and > 0", True)
        self._check_score_fields()
        if self.randomization == "default":
            if self.plant not in RANDOMIZATION_PRESETS:
                raise ValueError(
                    f"TaskConfig.randomization='default' needs a plant with a preset "
                    f"({', '.join(RANDOMIZATION_PRESETS)}), got plant {self.plant!r}"
                )
            object.__setattr__(self, "randomization", RANDOMIZATION_PRESETS[self.plant])
        elif self.randomization is not None and not isinstance(self.randomization, Randomization):
            raise TypeError(
                "TaskConfig.randomization must be a Randomization, 'default' or None, got "
                f"{self.randomization!r}"
            )
        self._check_safe_region()

    def _check_types(self) -> None:
        """Fields that must be instances of a given class (messages name field, value, fix)."""
        expected: tuple[tuple[str, type | tuple[type, ...], str], ...] = (
            ("name", str, "a str"),
            ("plant", str, "a parameter-set name (str)"),
            ("description", str, "a str"),
            ("initial", InitialState, "an InitialState(q=..., q_spread=...)"),
            ("reference", Reference, "a Reference (Hold, Step, MultiStep, Quintic, ...)"),
            ("disturbance", Disturbance, "a Disturbance(...)"),
            ("noise", SensorNoise, "a SensorNoise(position_std=..., ...)"),
            ("output_feedback", bool, "True or False"),
            ("integral_error", bool, "True or False"),
            ("params", dict, "a dict of parameter field -> value"),
            ("env_id", (str, type(None)), "an 'armbench/Name-v0' id or None"),
            ("score_env_id", (str, type(None)), "an 'armbench/Name-v1' id or None"),
            ("agent", (AgentDefaults, type(None)), "an AgentDefaults(...) or None"),
        )
        for name, kind, allowed in expected:
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise TypeError(
                    f"TaskConfig.{name} must be {allowed}, got {value!r} ({type(value).__name__})"
                )
        for key, value in self.params.items():
            if not isinstance(key, str):
                raise TypeError(f"TaskConfig.params keys must be field names (str), got {key!r}")
            _number(f"params[{key!r}]", value, "a finite number (SI units)")

    def _check_score_fields(self) -> None:
        if self.reward not in ("cost", "score"):
            raise ValueError(f"TaskConfig.reward must be 'cost' or 'score', got {self.reward!r}")
        for name in ("success_band", "success_window_s"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"TaskConfig.{name} must be finite and > 0, got {value!r}")
        _per_joint_values(
            "actuator_bandwidth", self.actuator_bandwidth, "finite and > 0 rad/s", positive=True
        )

    def score_scales(self) -> ScoreScales:
        """The score's tracking, effort and rate scales per joint (module docstring)."""
        n = len(self.q_bounds)
        effort = per_joint(self.action_limit, n, "action_limit")
        return ScoreScales(
            tracking=per_joint(self.success_band, n, "success_band"),
            effort=effort,
            rate=per_joint(self.actuator_bandwidth, n, "actuator_bandwidth") * effort,
        )

    def _check_safe_region(self) -> None:
        try:
            bounds = np.asarray(self.q_bounds, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(
                f"TaskConfig.q_bounds must be finite (low, high) pairs, got {self.q_bounds!r}"
            ) from e
        if bounds.ndim != 2 or bounds.shape[1] != 2 or not np.all(np.isfinite(bounds)):
            raise ValueError(
                f"TaskConfig.q_bounds must be finite (low, high) pairs, got {self.q_bounds!r}"
            )
        if np.any(bounds[:, 0] >= bounds[:, 1]):
            raise ValueError(f"TaskConfig.q_bounds needs low < high, got {self.q_bounds!r}")

    def replace(self, **overrides: Any) -> TaskConfig:
        """Return a copy with fields replaced; unknown fields raise ``ValueError``."""
        valid = [f.name for f in dataclasses.fields(self)]
        for key in overrides:
            if key not in valid:
                raise ValueError(
                    f"unknown task option {key!r}{_suggest(key, valid)}; valid "
                    f"options: {', '.join(valid)}"
                )
        return dataclasses.replace(self, **overrides)


def _is_real(value: object) -> bool:
    """A real number that is not a bool (``True`` is an int to Python, not a number here)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _number(name: str, value: object, allowed: str, low: float | None = None) -> None:
    """Check a finite real scalar field (``>= low`` if given)."""
    if not _is_real(value):
        raise TypeError(
            f"TaskConfig.{name} must be {allowed}, got {value!r} ({type(value).__name__})"
        )
    v = float(value)  # type: ignore[arg-type]
    if not math.isfinite(v) or (low is not None and v < low):
        raise ValueError(f"TaskConfig.{name} must be {allowed}, got {value!r}")


def check_normalize_actions(value: Any) -> None:
    """``normalize_actions`` is True or False (not ``'yes'``, not 2)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(
            f"normalize_actions must be True or False, got {value!r} ({type(value).__name__})"
        )


#: Longest control period a task may have [s] (the tasks' own are 1-10 ms; up to this one a
#: numerical blow-up is flagged as a diverged, non-finite step).
MAX_DT = 1000.0
#: Largest actuator limit a task may have [input units] (the tasks' are at most 2000).
MAX_ACTION = 1e6
#: Most RK4 substeps per control period (the tasks use 1-10; one step of 10**9 ran minutes).
MAX_SUBSTEPS = 1000


def _positive_number(name: str, value: object, what: str) -> None:
    """Check a finite real scalar field > 0."""
    allowed = f"a positive {what} (finite, > 0)"
    _number(name, value, allowed)
    if not float(value) > 0.0:  # type: ignore[arg-type]
        raise ValueError(f"TaskConfig.{name} must be {allowed}, got {value!r}")


def _integer(name: str, value: object, low: int, high: int | None = None) -> None:
    """Check an integer field ``>= low`` (and ``<= high``; bools are not integers here)."""
    allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(
            f"TaskConfig.{name} must be an integer {allowed}, got {value!r} "
            f"({type(value).__name__})"
        )
    if value < low or (high is not None and value > high):
        raise ValueError(f"TaskConfig.{name} must be an integer {allowed}, got {value!r}")


def _per_joint_values(name: str, value: object, allowed: str, positive: bool = False) -> None:
    """Check a scalar-or-per-joint field: 1 or 2 finite real numbers (``> 0`` if positive)."""
    items = list(value) if isinstance(value, (tuple, list, np.ndarray)) else [value]
    if not 1 <= len(items) <= 2 or not all(_is_real(v) for v in items):
        raise TypeError(
            f"TaskConfig.{name} must be a number or one number per joint, {allowed}; got {value!r}"
        )
    arr = np.asarray(items, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or (positive and not np.all(arr > 0)):
        raise ValueError(f"TaskConfig.{name} must be {allowed} (per joint), got {value!r}")


#: Documented per-episode parameter ranges (``randomization="default"``). Multiplicative
#: ``scale`` ranges and absolute ``absolute`` ranges (payload in kg).
#: ``marques`` is the identified interval model of [Marques]
#: (:data:`~armbench.envs.params.MARQUES_INTERVAL`): ``Km`` ±9.0 %, ``J`` ±54.3 %, ``B`` ±68.7 %
#: with ``MgL`` fixed. The others are armbench's choice: ±10-20 %
#: on masses and inertias, ±30 % on friction, and [Khan]'s uncertain payload ``m3`` up to 0.5 kg.
RANDOMIZATION_PRESETS: dict[str, Randomization] = {
    "bhadra": Randomization(
        scale={"m1": (0.9, 1.1), "m2": (0.9, 1.1), "I1": (0.9, 1.1), "I2": (0.9, 1.1)},
        absolute={"m3": (0.0, 5.0)},
    ),
    "khan": Randomization(
        scale={"m1": (0.8, 1.2), "m2": (0.8, 1.2), "fv1": (0.7, 1.3), "fv2": (0.7, 1.3)},
        absolute={"m3": (0.0, 0.5)},
    ),
    "textbook-rr": Randomization(
        scale={"alpha11": (0.9, 1.1), "alpha12": (0.9, 1.1), "alpha22": (0.95, 1.05)}
    ),
    "marques": Randomization(
        scale={name: (1 - f, 1 + f) for name, f in marques_interval_fractions().items()}
    ),
    "cs223a-block": Randomization(scale={"J": (0.8, 1.2), "B": (0.8, 1.2), "k": (0.8, 1.2)}),
    "cs223a-block-coulomb": Randomization(
        scale={"J": (0.8, 1.2), "Fc": (0.8, 1.2), "k": (0.8, 1.2)}
    ),
}

_MARQUES_A = MARQUES_POT_GAIN_V_PER_RAD
_MARQUES_NOISE = SensorNoise(position_std=0.002, velocity_std=0.05, quantum=6.96 / 1024)

#: the [Marques] agents act every 10 ms: 10 RK4 substeps of 1 ms, 600 decisions per episode
_MARQUES_AGENT_KWARGS = {"dt": 0.01, "substeps": 10, "max_episode_steps": 600}

TASKS: dict[str, TaskConfig] = {
    "bhadra-upright": TaskConfig(
        name="bhadra-upright",
        plant="bhadra",
        description="[Bhadra] heavy geared arm balanced upright, random setpoints within 5 deg",
        action_limit=(2000.0, 600.0),  # > static gravity torques 1275 / 245 N m (arm horizontal)
        dt=0.01,
        operating_point=(90 * DEG, 0.0),
        initial=InitialState(q=(90 * DEG, 0.0), q_spread=1 * DEG),
        reference=MultiStep(low=(85 * DEG, -5 * DEG), high=(95 * DEG, 5 * DEG)),
        noise=SensorNoise(position_std=0.01 * DEG, velocity_std=0.1 * DEG),
        error_scale=1 * DEG,
        q_bounds=((30 * DEG, 150 * DEG), (-60 * DEG, 60 * DEG)),
        qd_max=5.0,
        max_episode_steps=500,
        success_band=0.2 * DEG,
        actuator_bandwidth=20.0,
        env_id="armbench/BhadraUpright-v0",
        score_env_id="armbench/BhadraUpright-v1",
        agent=AgentDefaults({"precision_bonus": 3.0, "precision_band": 0.2 * math.pi / 180}),
    ),
    "khan-tracking": TaskConfig(
        name="khan-tracking",
        plant="khan",
        description="[Khan] light arm with friction, quintic point-to-point moves from horizontal",
        action_limit=(200.0, 200.0),  # rejects [Khan]'s 100 N m disturbances plus gravity (13.7)
        dt=0.01,
        substeps=2,
        operating_point=(0.0, 0.0),
        initial=InitialState(q=(0.0, 0.0), q_spread=0.05),
        reference=RandomQuintic(low=-math.pi / 2, high=math.pi / 2, duration=2.0),
        noise=SensorNoise(position_std=1e-3, velocity_std=1e-2),
        error_scale=0.1,
        q_bounds=((-math.pi, math.pi), (-math.pi, math.pi)),
        qd_max=30.0,
        max_episode_steps=500,
        success_band=0.03,
        actuator_bandwidth=10.0,
        env_id="armbench/KhanTracking-v0",
        score_env_id="armbench/KhanTracking-v1",
        agent=AgentDefaults({"precision_bonus": 1.0, "precision_band": 0.03}),
    ),
    "textbook-rr": TaskConfig(
        name="textbook-rr",
        plant="textbook-rr",
        description="[CS223A] RR manipulator holding q = (0, 180 deg), no gravity",
        action_limit=(100.0, 100.0),
        dt=0.005,
        operating_point=(0.0, math.pi),
        initial=InitialState(q=(0.0, math.pi), q_spread=0.05),
        reference=Hold((0.0, math.pi)),
        angle_encoding="raw",
        noise=SensorNoise(position_std=1e-4, velocity_std=1e-3),
        error_scale=0.05,
        q_bounds=((-2 * math.pi, 2 * math.pi), (-2 * math.pi, 3 * math.pi)),
        qd_max=50.0,
        max_episode_steps=400,
        success_band=0.05,
        actuator_bandwidth=200.0,
        env_id="armbench/TextbookRR-v0",
    ),
    "marques-stable": TaskConfig(
        name="marques-stable",
        plant="marques",
        description="[Marques] one-link arm about hanging, random +-2 V setpoints every 3 s",
        action_limit=10.0,
        dt=0.001,
        operating_point=0.0,
        initial=InitialState(q=0.0, q_spread=0.05),
        reference=MultiStep(low=-2.0, high=2.0, interval=3.0),
        angle_encoding="raw",
        noise=_MARQUES_NOISE,
        error_scale=0.5,
        q_bounds=((-2 * math.pi, 2 * math.pi),),
        qd_max=60.0,
        max_episode_steps=6000,
        success_band=0.08,
        actuator_bandwidth=100.0,
        success_window_s=0.5,
        env_id="armbench/MarquesStable-v0",
        score_env_id="armbench/MarquesStable-v1",
        agent=AgentDefaults(_MARQUES_AGENT_KWARGS, action_repeat=10),
    ),
    "marques-inverted": TaskConfig(
        name="marques-inverted",
        plant="marques",
        description="[Marques] one-link arm balanced inverted, random +-1 V setpoints every 3 s",
        action_limit=10.0,
        dt=0.001,
        operating_point=math.pi,
        initial=InitialState(q=math.pi, q_spread=0.02),
        reference=MultiStep(
            low=_MARQUES_A * math.pi - 1.0,
            high=_MARQUES_A * math.pi + 1.0,
            interval=3.0,
            first=_MARQUES_A * math.pi,
        ),
        angle_encoding="raw",
        noise=_MARQUES_NOISE,
        error_scale=0.5,
        q_bounds=((0.1 * math.pi, 1.9 * math.pi),),  # +-162 deg: fallen = lost
        qd_max=60.0,
        max_episode_steps=6000,
        success_band=0.04,
        actuator_bandwidth=100.0,
        success_window_s=0.5,
        env_id="armbench/MarquesInverted-v0",
        score_env_id="armbench/MarquesInverted-v1",
        agent=AgentDefaults(_MARQUES_AGENT_KWARGS, action_repeat=10),
    ),
    "cs223a-block": TaskConfig(
        name="cs223a-block",
        plant="cs223a-block",
        description="[CS223A] 1-DOF block 4 xdd + 20 xd + 25 x = f, regulation to x = 0",
        action_limit=100.0,
        dt=0.001,
        operating_point=0.0,
        initial=InitialState(q=0.0, q_spread=0.5),
        reference=Hold(0.0),
        angle_encoding="raw",
        error_scale=0.05,
        q_bounds=((-10.0, 10.0),),
        qd_max=50.0,
        max_episode_steps=3000,
        success_band=0.05,
        actuator_bandwidth=30.0,
        env_id="armbench/CS223ABlock-v0",
    ),
}
TASKS["cs223a-block-coulomb"] = TASKS["cs223a-block"].replace(
    name="cs223a-block-coulomb",
    plant="cs223a-block-coulomb",
    description="[CS223A] 1-DOF block with Coulomb friction 4 xdd + 30 sign(xd) + 25 x = f",
    env_id="armbench/CS223ABlockCoulomb-v0",
)

#: Default task of each plant (used by ``TwoLinkArm-v0(arm=...)`` and ``OneLinkArm-v0(arm=...)``).
DEFAULT_TASK_OF_PLANT = {
    "bhadra": "bhadra-upright",
    "khan": "khan-tracking",
    "textbook-rr": "textbook-rr",
    "marques": "marques-stable",
    "cs223a-block": "cs223a-block",
    "cs223a-block-coulomb": "cs223a-block-coulomb",
}


def get_task(task: str | TaskConfig, **overrides: Any) -> TaskConfig:
    """Look up a task by name (or take a :class:`TaskConfig`) and apply field overrides."""
    if isinstance(task, TaskConfig):
        base = task
    elif isinstance(task, str):
        if task not in TASKS:
            raise ValueError(_unknown("task", task, TASKS))
        base = TASKS[task]
    else:
        raise TypeError(f"task must be a task name or a TaskConfig, got {type(task).__name__}")
    return base.replace(**overrides) if overrides else base
