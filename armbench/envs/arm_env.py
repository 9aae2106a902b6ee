"""Single Gymnasium environments of the arm tasks (an :class:`ArmSimulator` with N = 1)."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.core import RenderFrame

from armbench._names import unknown_name
from armbench.envs import rendering
from armbench.envs.core import ArmSimulator
from armbench.envs.kernels import STATUS_NONFINITE, STATUS_OK
from armbench.envs.tasks import (
    DEFAULT_TASK_OF_PLANT,
    TaskConfig,
    check_normalize_actions,
    get_task,
)

ObsType = npt.NDArray[np.float32]
_ROW0 = np.zeros(1, dtype=np.intp)
ActType = npt.NDArray[np.float32]


def resolve_task(
    arm: str | None, task: str | TaskConfig | None, family: str | None, **overrides: Any
) -> TaskConfig:
    """The task of an env constructor call: ``task`` by name/config, else ``arm``'s default."""
    if task is None:
        arm = arm if arm is not None else ("bhadra" if family == "two-link" else "marques")
        if arm not in DEFAULT_TASK_OF_PLANT:
            raise ValueError(unknown_name("arm", arm, DEFAULT_TASK_OF_PLANT))
        task = DEFAULT_TASK_OF_PLANT[arm]
    cfg = get_task(task, **overrides)
    if arm is not None and cfg.plant != arm:
        raise ValueError(f"arm={arm!r} contradicts task {cfg.name!r}, whose plant is {cfg.plant!r}")
    if family is not None:
        actual = plant_family(cfg.plant)
        if actual != family:
            other = "TwoLinkArm-v0" if actual == "two-link" else "OneLinkArm-v0"
            raise ValueError(
                f"plant {cfg.plant!r} is a {actual} plant; use armbench/{other} for it"
            )
    return cfg


def _frame_rate(frame_interval: float) -> float:
    """``1 / frame_interval`` [Hz], as an exact int when it is one (50, not 50.000000000001)."""
    fps = 1.0 / frame_interval
    return round(fps) if abs(fps - round(fps)) < 1e-9 * fps else fps


def plant_family(plant: str) -> str:
    """``"two-link"`` or ``"single-axis"``."""
    from armbench.envs.params import get_params

    return get_params(plant).kind


class ArmEnv(gym.Env[ObsType, ActType]):
    """Base class of the arm environments; see :class:`TwoLinkArmEnv` and :class:`OneLinkArmEnv`."""

    # render_fps here is the aim (one frame per FRAME_INTERVAL_S); each instance sets its own,
    # 1 / (render_every * dt), from its control period
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array", "rgb_array_list"],
        "render_fps": round(1.0 / rendering.FRAME_INTERVAL_S),
    }
    family: ClassVar[str | None] = None

    def __init__(
        self,
        arm: str | None = None,
        task: str | TaskConfig | None = None,
        render_mode: str | None = None,
        normalize_actions: bool = False,
        **overrides: Any,
    ) -> None:
        check_normalize_actions(normalize_actions)
        cfg = resolve_task(arm, task, self.family, **overrides)
        self.sim = ArmSimulator(cfg, 1)
        self.task = cfg
        self.model = self.sim.model
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.normalize_actions = bool(normalize_actions)
        n = self.sim.n
        umax = self.sim.umax.astype(np.float32)
        self.action_space = (
            spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
            if self.normalize_actions
            else spaces.Box(-umax, umax, dtype=np.float32)
        )
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.sim.obs_dim,), np.float32)
        self.obs_names = self.sim.obs_names
        self.dt = cfg.dt
        #: control steps per frame: "human" and "rgb_array_list" draw every k-th step (about 50
        #: frames per simulated second); in "rgb_array" the caller takes the frames (1 per step)
        self.render_every = 1 if render_mode == "rgb_array" else rendering.render_every(cfg.dt)
        self.metadata = {**self.metadata, "render_fps": _frame_rate(self.render_every * cfg.dt)}
        self._scale = self.sim.umax if self.normalize_actions else None
        self._renderer: Any = None
        self._frames: list[RenderFrame] = []  # "rgb_array_list" frames since render()

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Start an episode; ``options`` may fix ``initial_state``, ``reference``,
        ``disturbance`` and ``params`` (see :meth:`ArmSimulator.reset_row`)."""
        super().reset(seed=seed)
        self.sim.reset_rows(_ROW0, [self.np_random], options)
        self._frames = []
        if self.render_mode in ("human", "rgb_array_list"):
            self._draw_frame()
        return self.sim.obs[0].copy(), self._info()

    def step(self, action: ActType) -> tuple[ObsType, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one control period ``dt``."""
        sim = self.sim
        sim.set_actions(action, self._scale, batched=False)
        sim.step()
        status = sim.status.item()
        drawing = self.render_mode in ("human", "rgb_array_list")
        if drawing and sim.steps.item() % self.render_every == 0:
            self._draw_frame()
        obs = sim.obs[0].copy()
        return obs, sim.reward.item(), status != STATUS_OK, False, self._info(status)

    def _info(self, status: int | None = None) -> dict[str, Any]:
        """The step's ``info``: fresh arrays (copies of the simulator's row, which the next
        step overwrites, or computed now), so a caller may keep or modify them.

        ``status``: the row's status when the caller has it already.
        """
        sim = self.sim
        if status is None:
            status = sim.status.item()
        u_applied = sim.u_applied[0]
        return {
            "state": sim.x[0].copy(),
            "time": sim.steps.item() * self.dt,
            "u_applied": u_applied.copy(),
            "saturation": sim.u_cmd[0] - u_applied,
            "disturbance": sim.d_applied[0].copy(),
            "diverged": status != STATUS_OK,
            "nonfinite": status == STATUS_NONFINITE,
        }

    def render(self) -> RenderFrame | list[RenderFrame] | None:
        """Draw the plant, the reference pose and the applied input (Gymnasium's contract).

        ``"rgb_array"``: the frame now; ``"rgb_array_list"``: the frames drawn since the last
        call (at reset and every ``render_every``-th step), then forgotten; ``"human"``: the
        window is drawn on its own, this returns None.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        if self.render_mode == "human":
            self._draw_frame()
            return None
        return self._draw_frame()

    def _draw_frame(self) -> npt.NDArray[np.uint8] | None:
        """Draw the current state (kept for ``"rgb_array_list"``, returned for ``"rgb_array"``)."""
        if self._renderer is None:
            mode: Literal["human", "rgb_array"] = (
                "human" if self.render_mode == "human" else "rgb_array"
            )
            self._renderer = rendering.plant_renderer(
                self.task, mode, fps=self.metadata["render_fps"]
            )
        sim = self.sim
        frame: npt.NDArray[np.uint8] | None = self._renderer.draw(
            sim.x[0, : sim.n].copy(),
            sim.reference_positions(0),
            sim.u_applied[0].copy(),
            sim.umax,
            float(sim.time[0]),
        )
        if frame is not None and self.render_mode == "rgb_array_list":
            self._frames.append(frame)
        return frame

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class TwoLinkArmEnv(ArmEnv):
    r"""Nonlinear two-link planar arm (``bhadra``, ``khan`` or ``textbook-rr``).

    ## Description
    The two-link arm of [Bhadra], [Khan] and [CS223A] (equations and parameter tables:
    ``docs/reference/plants.md``): ``M(q) qdd + C(q, qd) qd + Fv qd + Fc sign(qd) + G(q) = tau +
    tau_dist`` with geared motors and an optional tip payload, integrated with fixed-step RK4
    (``substeps`` per control period ``dt``, the torque held over the period). ``q1`` is measured
    from the horizontal, ``q2`` relative to link 1; ``q = (90°, 0)`` is upright. The [Bhadra] arm is
    balanced about upright, the [Khan] arm tracks point-to-point moves from horizontal, the [CS223A]
    RR manipulator holds ``q2 = 180°``.

    ## Action Space
    ``Box(-tau_max, tau_max, (2,), float32)``: joint torques [N m]. Defaults ``tau_max``:
    ``bhadra`` (2000, 600) (above the 1275 / 245 N m static gravity torque of the horizontal arm),
    ``khan`` (200, 200) (the paper's disturbance tests inject 100 N m), ``textbook-rr``
    (100, 100). Torques outside are saturated (``info["saturation"]`` is the clipped amount);
    NaN/inf raise ``ValueError``; an action must be real numbers (int or float dtype, or a list
    of numbers) of shape ``(2,)``: strings, bools, complex numbers, ``None`` and other shapes
    raise ``TypeError``/``ValueError`` (:func:`armbench.envs.core.checked_actions`). With
    ``normalize_actions=True`` the space is ``[-1, 1]^2``,
    scaled by ``tau_max``.

    ## Observation Space
    ``Box(-inf, inf, (d,), float32)`` with named entries ``env.obs_names`` (default
    ``angle_encoding="wrapped"``, ``reference_derivatives=2``, ``integral_error=True``):

    - ``q1, q2``: measured angles (noisy), wrapped to [-π, π) [rad]
    - ``qd1, qd2``: measured velocities (absent with ``output_feedback=True``) [rad/s]
    - ``r1, r2``: reference [rad]
    - ``rd1, rd2``, ``rdd1, rdd2``: reference velocity and acceleration [rad/s, rad/s²]
    - ``e1, e2``: measured tracking error ``r - q``, wrapped [rad]
    - ``ie1, ie2``: integral of ``e`` since reset, clipped to ``±integral_clip`` [rad s]

    With ``angle_encoding="sincos"`` each angle is replaced by ``sin_q1, cos_q1, ...``; with
    ``"raw"`` angles are not wrapped. The true state ``(q, qd)`` is ``info["state"]``.

    ## Rewards
    .. math:: r_k = -\Big(\sum_i (e_i / e_{s,i})^2 + w_u \sum_i (u_i / u_{max,i})^2\Big)

    with the true (noise-free) error ``e``, ``error_scale`` ``e_s`` (1° for ``bhadra``, 0.1 rad
    for ``khan``) and ``effort_weight`` ``w_u = 0.01``; plus ``-termination_cost`` (1000) on the
    step that leaves the safe region (``reward="cost"``, the ``-v0`` ids).

    The ``-v1`` ids (``reward="score"``) pay minus the step of the benchmark score instead:

    .. math:: r_k = -\Big(\sum_i (e_i / b_i)^2 + \sum_i (u_i / u_{max,i})^2
        + \sum_i |u_{i,k} - u_{i,k-1}| / (\omega_{a,i} u_{max,i} \Delta t)\Big)

    with the success band ``b`` (0.2° for ``bhadra``, 0.03 rad for ``khan``) and the actuator
    bandwidth ``omega_a`` (20 and 10 rad/s); the rate term starts at the second step. The
    return of an episode that runs to its end is ``-N`` times the evaluator's ``score``;
    leaving the safe region also costs that step's term for every remaining step
    (:mod:`armbench.envs.tasks` has the definition and the reasons for the scales).

    ## Starting State
    ``initial.q`` plus uniform noise of ``±initial.q_spread`` (1° about upright for ``bhadra``,
    0.05 rad about horizontal for ``khan``), at rest. ``reset(options={"initial_state": ...})``
    fixes it.

    ## Episode End
    Terminated when an angle leaves ``q_bounds`` or a speed exceeds ``qd_max`` (``bhadra``:
    ±60° about upright, 5 rad/s), or the state becomes non-finite (``info["diverged"]``,
    ``info["nonfinite"]``; the observation keeps the last finite state), or a finite state's
    observation overflows float32 or the reward overflows (also ``info["nonfinite"]``; the
    native vector env flags the same steps). Truncated by
    ``max_episode_steps`` (``TimeLimit``; 500 steps = 5 s for both document arms).

    ## Rendering
    ``render_mode="human"`` (a pygame window), ``"rgb_array"`` (the frame now, a
    ``(500, 500, 3)`` uint8 image) or ``"rgb_array_list"`` (the frames since the last
    ``render()``), with ``pip install "armbench[render]"``. The arm is drawn to scale (unit links
    for ``textbook-rr``), its reference pose as a light ghost, each joint torque as an arc at its
    joint and a bar labelled in N m (red when saturated). Frames play in real time at
    ``metadata["render_fps"] = 1 / (render_every * dt)``: ``"human"`` and ``"rgb_array_list"``
    draw at reset and every ``render_every = max(1, round(20 ms / dt))``-th step (10 ms tasks:
    every 2nd step, 5 ms ``textbook-rr``: every 4th; 50 fps), while in ``"rgb_array"`` the caller
    takes the frames (Gymnasium's ``RecordVideo`` one per step), so ``render_every = 1`` and
    ``render_fps = 1 / dt`` (100 fps at 10 ms). ``RecordVideo(gym.make(id,
    render_mode="rgb_array_list"), folder)`` records at 50 fps (it warns once, on the first step
    without a frame, that ``render()`` "has just been called": expected).

    ## Arguments
    ``arm`` (``"bhadra"``, ``"khan"``, ``"textbook-rr"``), ``task`` (a task name or
    :class:`~armbench.envs.tasks.TaskConfig`), ``render_mode``, ``normalize_actions`` and any
    :class:`~armbench.envs.tasks.TaskConfig` field as keyword (``dt``, ``substeps``, ``noise``,
    ``disturbance``, ``reference``, ``randomization``, ``angle_encoding``, ``output_feedback``,
    ``params``, ``reward``, ...). Reset options: ``initial_state``, ``reference``,
    ``disturbance``, ``params``.

    ## Version History
    * v1 (``BhadraUpright-v1``, ``KhanTracking-v1``): the reward is minus the benchmark score
      (tracking over the success band, effort over the limit, input rate over the actuator's
      slew), what the evaluator ranks by. Dynamics, observation and episodes are v0's.
    * v0: initial version (reward: minus the task cost; unchanged).
    """

    family = "two-link"


class OneLinkArmEnv(ArmEnv):
    r"""Single-axis plant: the [Marques] voltage-driven one-link arm or the [CS223A] block.

    ## Description
    ``J thdd + B thd + Fc sign(thd) + k th + MgL sin th = Km (u + d)`` (the single-axis model of
    ``docs/reference/plants.md``); for the blocks ``th`` is the position ``x`` [m] of a 4 kg mass
    sliding on a spring. For ``marques`` the angle is measured from hanging straight down; the arm
    is open-loop stable about ``th = 0`` and unstable about ``th = 180°``. The input is the motor
    voltage and the output the potentiometer voltage ``y = A th`` with ``A = 6.96 V / 2π rad`` (a
    continuous angle: the simulated potentiometer does not wrap at 360°). Default control period
    1 ms, the rate at which the document ran its H-infinity controller.

    ## Action Space
    ``Box(-10, 10, (1,), float32)``: motor voltage [V] (``marques``; the block: force [N],
    limit 100). Saturated like an amplifier; NaN/inf raise ``ValueError``; a scalar or shape
    ``(1,)`` of real numbers is accepted, other shapes and dtypes are errors;
    ``normalize_actions=True``
    gives ``[-1, 1]``.

    ## Observation Space
    ``Box(-inf, inf, (d,), float32)``, names in ``env.obs_names`` (``marques`` defaults,
    ``angle_encoding="raw"``): ``y1`` measured potentiometer voltage [V] with Gaussian noise
    (2 mV) and 10-bit ADC quantisation (6.8 mV); ``yd1`` its rate [V/s] (absent with
    ``output_feedback=True``, the real rig's configuration); ``r1, rd1, rdd1`` reference [V, V/s,
    V/s²]; ``e1 = r1 - y1`` [V]; ``ie1`` its integral [V s]. True state ``(th, thd)`` [rad, rad/s]
    in ``info["state"]``.

    ## Rewards
    ``-((e / 0.5 V)^2 + 0.01 (u / 10 V)^2)`` per step with the true error, ``-1000`` on leaving
    the safe region (``-v0``). The ``-v1`` ids pay minus the step of the benchmark score,
    ``-((e / b)^2 + (u / 10 V)^2 + |u_k - u_{k-1}| / (100 rad/s * 10 V * dt))`` with the success
    band ``b`` (0.08 V hanging, 0.04 V inverted), as :class:`TwoLinkArmEnv` describes.

    ## Starting State
    Hanging (``marques-stable``) or inverted (``marques-inverted``) ± 0.05 / 0.02 rad, at rest.

    ## Episode End
    Terminated when ``|thd| > 60 rad/s``, the angle leaves ``q_bounds`` (inverted task:
    ±162° about inverted, i.e. the arm has fallen) or the state is non-finite. Truncated after
    ``max_episode_steps`` (6000 steps = 6 s: two 3 s setpoints).

    ## Rendering
    Modes and frame timing as for :class:`TwoLinkArmEnv`. ``marques``: a link with a weight at
    its tip, the angle from hanging straight down, the voltage as an arc and a bar in V. The
    blocks: a block on a rail marked in m (``x`` to the right, the rail's half-length at least
    1 m and twice the farthest starting position), tied to the wall by its spring, the reference
    as an outlined block, ``x`` and ``r`` written in m, the force as a horizontal arrow and a bar
    in N. At the default 1 ms a frame is drawn every 20th step in ``"human"`` and
    ``"rgb_array_list"`` (50 fps); ``"rgb_array"`` gives one frame per step, so
    ``render_fps = 1000``: record the 1 ms tasks with ``render_mode="rgb_array_list"``.

    ## Arguments
    ``arm`` (``"marques"``, ``"cs223a-block"``, ``"cs223a-block-coulomb"``), ``task``,
    ``render_mode``, ``normalize_actions`` and any ``TaskConfig`` field as keyword.

    ## Version History
    * v1 (``MarquesStable-v1``, ``MarquesInverted-v1``): the reward is minus the benchmark
      score; everything else is v0's.
    * v0: initial version (reward: minus the task cost; unchanged).
    """

    family = "single-axis"


def design_env(config: Any, normalize_actions: bool = False) -> ArmEnv:
    """A single env of the task ``config`` (a :class:`~armbench.envs.tasks.TaskConfig`): what
    controllers are designed on and agents check (physical actions unless
    ``normalize_actions``)."""
    cls = TwoLinkArmEnv if plant_family(config.plant) == "two-link" else OneLinkArmEnv
    return cls(task=config, normalize_actions=normalize_actions)
