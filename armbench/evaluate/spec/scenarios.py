"""Named, versioned evaluation scenarios.

A :class:`Scenario` is a fully specified experiment on one of the registered tasks
(:data:`armbench.envs.tasks.TASKS`): its fields override the task's initial state, reference,
disturbance, sensor noise, plant parameters, actuator limits, control period and duration, and
add what the evaluator needs to score it (when a step happens, when a push ends, the success
band, a measurement delay). Given a seed, an episode of a scenario is deterministic.

A scenario may have several **cases** (the document's several step sizes, the points of a
parameter sweep): case ``c`` of scenario ``s`` is reported as ``s/c``. Every case is run for every
seed. ``kind="linear"`` scenarios are no episodes: they linearise each controller's closed loop
at the task's operating point (:mod:`armbench.evaluate.linear.analysis`) and report margins, peak
sensitivity, closed-loop poles and fragility (seed-independent).

The controllers never see a scenario's perturbation: classical designs and the agents' training
use the task's nominal plant (:meth:`Scenario.design_config`).

The document experiments are described, with their sources, in ``docs/reference/experiments.md``
(the site's "The documents' experiments"); the source of every number is given in the
scenario's ``source``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from armbench._names import unknown_name
from armbench.envs.params import (
    MARQUES_POT_GAIN_V_PER_RAD,
    get_params,
    marques_interval_fractions,
)
from armbench.envs.signals import (
    Disturbance,
    Hold,
    InitialState,
    Quintic,
    RandomWalk,
    SensorNoise,
    SquareWave,
    Step,
)
from armbench.envs.tasks import TASKS, TaskConfig

DEG = math.pi / 180.0
_A = MARQUES_POT_GAIN_V_PER_RAD  # V/rad of the [Marques] potentiometer
Y_INVERTED = _A * math.pi  # potentiometer output of the inverted pose [V]

ScenarioKind = Literal["episode", "linear"]


#: The report's categories of an episode scenario case (:meth:`Scenario.category`).
CATEGORIES = ("tracking", "disturbance", "robustness")
#: Tags of the scenarios that perturb the plant itself: parameter sweeps and held-out plants
#: (:attr:`Scenario.perturbs_plant`; the ``robustness`` suite).
PLANT_TAGS = frozenset({"sweep", "held-out"})
#: Tags of the ``robustness`` category: the plant's perturbations and the loop's imperfections
#: (sensor noise, observation delays, tighter actuator limits).
ROBUSTNESS_TAGS = PLANT_TAGS | {"noise", "delay", "saturation"}


@dataclass(frozen=True)
class Case:
    """One variant of a scenario: a label and task-field overrides on top of the scenario's.

    ``delay_steps`` delays the observation the controller sees by that many control periods
    (0 = none): the whole observation vector (measurements, reference and the env's error
    integral) arrives late, a transport delay between the sensing side and the controller.
    ``success_band`` replaces the scenario's.
    """

    label: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    delay_steps: int = 0
    success_band: float | None = None


NOMINAL = Case("")


@dataclass(frozen=True)
class Scenario:
    """A named, versioned experiment on a registered task.

    Attributes
    ----------
    name : str
        Stable name (``armbench evaluate --scenarios NAME``).
    task : str
        Registered task (:data:`armbench.envs.tasks.TASKS`) it modifies.
    description : str
        One line for ``armbench scenarios``.
    source : str
        Where the experiment and its numbers come from (``[Bhadra]``, ``[Khan]``,
        ``[Marques]``, ``[CS223A]`` or ``armbench``).
    overrides : mapping
        :class:`~armbench.envs.tasks.TaskConfig` fields replaced for every case.
    cases : tuple of Case
        Variants (default: one unnamed case).
    kind : {"episode", "linear"}
        Episodes, or the linear closed-loop analysis at the operating point.
    step_time : float, optional
        The reference steps at this time [s]: step metrics (overshoot, rise/settling time,
        steady-state error) are reported, with a 2 % settling band.
    push_end : float, optional
        A disturbance (push) ends at this time [s]: ``recovery_time_s`` is reported (the time
        after it to stay within the success band).
    success_band : float, optional
        Success: no divergence and ``|r - y| <= success_band`` (output units) for every joint
        during the last ``success_window_s`` of the episode. Default: the task's band (2 % of
        its reference range, :data:`armbench.evaluate.shipping.cards.SUCCESS`).
    success_window_s : float
        Length of that final window [s].
    tags : tuple of str
        ``document`` (an experiment of a source document), ``noise``, ``delay``,
        ``saturation``, ``sweep``, ``held-out`` (a perturbation no agent was trained on).
    nominal_case : str, optional
        The unperturbed case of a sweep: the reference of its cost degradation.
    input_uncertainty : (num, den), optional
        ``kind="linear"``: a continuous weight ``W(s)`` of input-multiplicative uncertainty
        (per input); the analysis then reports ``input_uncertainty_mu`` (< 1: robustly
        stable).
    version : int
        Bumped whenever the scenario's definition changes (stored results of another version
        are recomputed, never mixed).
    """

    name: str
    task: str
    description: str
    source: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    cases: tuple[Case, ...] = (NOMINAL,)
    kind: ScenarioKind = "episode"
    step_time: float | None = None
    push_end: float | None = None
    success_band: float | None = None
    success_window_s: float = 1.0
    tags: tuple[str, ...] = ()
    nominal_case: str | None = None
    input_uncertainty: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    version: int = 1
    #: built configurations of the scenario's own cases by (kind, index): building one
    #: validates every field, and a unit asks for its case's several times (the configurations
    #: are shared: their ``params`` dict is not to be changed in place)
    _configs: dict[tuple[str, int], TaskConfig] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(unknown_name("task", self.task, TASKS))
        labels = [c.label for c in self.cases]
        if not labels or len(set(labels)) != len(labels):
            raise ValueError(f"scenario {self.name!r}: case labels must be unique, got {labels}")
        if self.nominal_case is not None and self.nominal_case not in labels:
            raise ValueError(
                f"scenario {self.name!r}: nominal_case {self.nominal_case!r} is not one of {labels}"
            )
        for case in self.cases:
            self._check_timing(self.config(case))  # every case must build a valid TaskConfig

    def _check_timing(self, cfg: TaskConfig) -> None:
        """``step_time`` and ``push_end`` must match the reference and disturbance they score."""
        if self.step_time is not None and not (
            isinstance(cfg.reference, Step) and cfg.reference.time == self.step_time
        ):
            raise ValueError(
                f"scenario {self.name!r}: step_time={self.step_time} needs a Step reference "
                f"at that time, got {cfg.reference!r}"
            )
        d = cfg.disturbance
        if self.push_end is not None and self.push_end not in (
            d.push_time + d.push_duration,
            d.step_time,
        ):
            raise ValueError(
                f"scenario {self.name!r}: push_end={self.push_end} s is neither the end of the "
                "disturbance's push nor the time of its step"
            )

    def case_names(self) -> list[str]:
        """Reported names of the cases: ``name`` or ``name/label``."""
        return [self.label(c) for c in self.cases]

    def label(self, case: Case) -> str:
        """Reported name of ``case``."""
        return f"{self.name}/{case.label}" if case.label else self.name

    def config(self, case: Case = NOMINAL) -> TaskConfig:
        """The task configuration an episode of ``case`` runs on."""
        key = self._own("run", case)
        if key is None or key not in self._configs:
            merged = {**self.overrides, **case.overrides}
            if "params" in self.overrides and "params" in case.overrides:
                merged["params"] = {**self.overrides["params"], **case.overrides["params"]}
            built = TASKS[self.task].replace(**merged)
            if key is None:
                return built
            self._configs[key] = built
        return self._configs[key]

    def _own(self, kind: str, case: Case) -> tuple[str, int] | None:
        """The cache key of one of the scenario's own cases (None: another case, not kept)."""
        for i, own in enumerate(self.cases):
            if own is case:
                return (kind, i)
        return None

    def design_config(self, case: Case = NOMINAL) -> TaskConfig:
        """What a controller is designed on: ``config(case)`` with the nominal plant.

        Plant-parameter overrides and per-episode randomisation are the scenario's secret; the
        control period, actuator limits and observation layout are known to the designer.
        """
        key = self._own("design", case)
        if key is None or key not in self._configs:
            nominal = TASKS[self.task]
            built = self.config(case).replace(
                params=nominal.params, randomization=nominal.randomization
            )
            if key is None:
                return built
            self._configs[key] = built
        return self._configs[key]

    def band(self, case: Case) -> float | None:
        """The success band of ``case`` (output units); None: the task's default."""
        return case.success_band if case.success_band is not None else self.success_band

    @property
    def perturbs_plant(self) -> bool:
        """A scenario of the plant's own perturbations (a parameter sweep or a held-out plant:
        :data:`PLANT_TAGS`), as in the ``robustness`` suite."""
        return bool(PLANT_TAGS & set(self.tags))

    def category(self, case: Case) -> str:
        """The report's category of ``case``: ``linear`` for the linear analysis, else one of
        :data:`CATEGORIES`: ``robustness`` for the plant's perturbations and the loop's
        imperfections (:data:`ROBUSTNESS_TAGS`), ``disturbance`` where the case adds one,
        else ``tracking``."""
        if self.kind == "linear":
            return "linear"
        if ROBUSTNESS_TAGS & set(self.tags):
            return "robustness"
        return "disturbance" if self.config(case).disturbance != Disturbance() else "tracking"

    def fingerprint(self) -> str:
        """A stable text identifying this scenario's definition (for resumable results)."""
        return f"{self.name}@v{self.version}:{self!r}"


def _scaled(plant: str, factors: Mapping[str, float]) -> dict[str, float]:
    """Absolute parameter overrides: the nominal value of each field times its factor."""
    nominal = dataclasses.asdict(get_params(plant))
    return {k: nominal[k] * f for k, f in factors.items()}


def _sweep(plant: str, fields: tuple[str, ...], factors: tuple[float, ...]) -> tuple[Case, ...]:
    return tuple(
        Case(f"x{f:g}", {"params": _scaled(plant, dict.fromkeys(fields, f))}) for f in factors
    )


# ---------------------------------------------------------------------------- document scenarios
_BHADRA_STEP = {
    "initial": InitialState(q=(90 * DEG, 0.0)),
    "max_episode_steps": 800,  # 8 s at 10 ms
}
_KHAN_QUINTIC = {
    "initial": InitialState(q=(0.0, 0.0)),
    "reference": Quintic(end=(math.pi / 4, math.pi / 2), duration=2.0, start=(0.0, 0.0)),
    "max_episode_steps": 500,  # 5 s at 10 ms
}
_MARQUES_STEP_STABLE = {"initial": InitialState(q=0.0), "max_episode_steps": 4000}  # 4 s at 1 ms
_MARQUES_STEP_INVERTED = {"initial": InitialState(q=math.pi), "max_episode_steps": 4000}


def _marques_walk(step: float, seconds: float = 24.0) -> dict[str, Any]:
    return {
        "initial": InitialState(q=0.0),
        "reference": RandomWalk(step=step, interval=3.0, low=-3.0, high=3.0, start=0.0),
        # one step short of a multiple of the 3 s interval: the episode ends before the
        # setpoint switches (else the last sample, inside every metric, sees a new step)
        "max_episode_steps": round(seconds / 0.001) - 1,
    }


def _document() -> list[Scenario]:
    return [
        Scenario(
            "bhadra-step-q1",
            "bhadra-upright",
            "1 deg step on theta1 about upright (90, 0) deg; coupling into theta2",
            "[Bhadra] upright step; LQR: about 30 % overshoot, 3 s settling on theta1",
            {**_BHADRA_STEP, "reference": Step(final=(91 * DEG, 0.0), initial=(90 * DEG, 0.0))},
            step_time=0.0,
            success_band=0.02 * DEG,  # 2 % of the step
            tags=("document",),
        ),
        Scenario(
            "bhadra-step-q2",
            "bhadra-upright",
            "1 deg step on theta2 about upright (90, 0) deg; coupling into theta1",
            "[Bhadra] upright step; LQR: about 20 % overshoot, 2.5 s settling on theta2",
            {**_BHADRA_STEP, "reference": Step(final=(90 * DEG, 1 * DEG), initial=(90 * DEG, 0))},
            step_time=0.0,
            success_band=0.02 * DEG,
            tags=("document",),
        ),
        Scenario(
            "khan-quintic",
            "khan-tracking",
            "quintic move (0, 0) -> (pi/4, pi/2) rad in 2 s (duration armbench's), then hold",
            "[Khan] point-to-point trajectory (the paper gives no duration)",
            _KHAN_QUINTIC,
            tags=("document",),
        ),
        Scenario(
            "khan-sine-disturbance",
            "khan-tracking",
            "the quintic move under 100 sin(100 t) N m at both joints, 10 s",
            "[Khan] sinusoidal disturbance (paper: error decays after about 90 s)",
            {
                **_KHAN_QUINTIC,
                "disturbance": Disturbance(sin_amplitude=100.0, sin_frequency=100.0),
                "max_episode_steps": 1000,
            },
            tags=("document",),
        ),
        Scenario(
            "khan-constant-disturbance",
            "khan-tracking",
            "the quintic move, then a persistent 100 N m at both joints from t = 3 s, 10 s",
            "[Khan] constant disturbance (paper: error back to zero after about 30 s)",
            {
                **_KHAN_QUINTIC,
                "disturbance": Disturbance(step_amplitude=100.0, step_time=3.0),
                "max_episode_steps": 1000,
            },
            push_end=3.0,
            tags=("document",),
        ),
        Scenario(
            "khan-payload",
            "khan-tracking",
            "the quintic move carrying a payload m3 (nominal 0)",
            "[Khan] uncertain payload mass m3",
            _KHAN_QUINTIC,
            cases=(
                Case("0.25kg", {"params": {"m3": 0.25}}),
                Case("0.5kg", {"params": {"m3": 0.5}}),
            ),
            tags=("document",),
        ),
        Scenario(
            "rr-hold-disturbance",
            "textbook-rr",
            "RR arm held at (0, 180) deg under tau_dist = (2, 4) N m, 2 s",
            "[CS223A] computed torque: steady-state error from M(q) Kp e = tau_dist",
            {
                "initial": InitialState(q=(0.0, math.pi)),
                "disturbance": Disturbance(constant=(2.0, 4.0)),
            },
            success_band=0.05,
            tags=("document",),
        ),
        Scenario(
            "marques-steps-stable",
            "marques-stable",
            "steps of 1, 2, 3 and 4 V from hanging at t = 0.5 s (4 V rides the 10 V rail), 4 s",
            "[Marques] steps in the stable region",
            _MARQUES_STEP_STABLE,
            cases=tuple(
                Case(f"{v:g}V", {"reference": Step(final=v, initial=0.0, time=0.5)}, 0, 0.02 * v)
                for v in (1.0, 2.0, 3.0, 4.0)
            ),
            step_time=0.5,
            success_window_s=0.5,
            tags=("document",),
        ),
        Scenario(
            "marques-steps-inverted",
            "marques-inverted",
            "steps of 1, 1.5 and 1.7 V about the inverted pose at t = 0.5 s, 4 s",
            "[Marques] steps about the inverted pose (larger ones are lost with +-10 V)",
            _MARQUES_STEP_INVERTED,
            cases=tuple(
                Case(
                    f"{v:g}V",
                    {"reference": Step(final=Y_INVERTED + v, initial=Y_INVERTED, time=0.5)},
                    0,
                    0.02 * v,
                )
                for v in (1.0, 1.5, 1.7)
            ),
            step_time=0.5,
            success_window_s=0.5,
            tags=("document",),
        ),
        Scenario(
            "marques-random-steps",
            "marques-stable",
            "a new setpoint every 3 s, +-1 V (or +-0.5 V) from the last, within +-3 V, 24 s",
            "[Marques] random step waveform through both regions",
            cases=(Case("1V", _marques_walk(1.0)), Case("0.5V", _marques_walk(0.5))),
            success_window_s=0.5,
            tags=("document",),
        ),
        Scenario(
            "marques-square",
            "marques-stable",
            "+-2 V square wave of period 6 s (about -90 to +90 deg), 12 s",
            "[Marques] square wave",
            {
                "initial": InitialState(q=0.0),
                "reference": SquareWave(amplitude=2.0, period=6.0),
                "max_episode_steps": 11999,  # ends before the switch at 12 s
            },
            success_window_s=0.5,
            tags=("document",),
        ),
        Scenario(
            "marques-push",
            "marques-stable",
            "held at 2 V, pushed by a 5 V-equivalent input for 0.2 s at t = 2 s, 6 s",
            "[Marques] push by hand away from a 2 V setpoint",
            {
                "initial": InitialState(q=2.0 / _A),
                "reference": Hold(2.0),
                "disturbance": Disturbance(push_amplitude=5.0, push_time=2.0, push_duration=0.2),
                "max_episode_steps": 6000,
            },
            push_end=2.2,
            success_window_s=0.5,
            tags=("document",),
        ),
        Scenario(
            "marques-uncertainty",
            "marques-stable",
            "the +-1 V random steps on a plant drawn from the identified interval model per seed",
            "[Marques] interval model (identified plant uncertainty)",
            {**_marques_walk(1.0), "randomization": "default"},
            success_window_s=0.5,
            tags=("document", "sweep"),
        ),
        Scenario(
            "block-coulomb-disturbance",
            "cs223a-block-coulomb",
            "block with Coulomb friction held at x = 0 under a constant force of 4 N, 3 s",
            "[CS223A] model-based control: steady-state error about 0.111",
            {"initial": InitialState(q=0.0), "disturbance": Disturbance(constant=4.0)},
            success_band=0.2,
            tags=("document",),
        ),
    ]


# ---------------------------------------------------------------------------- beyond the documents
def _beyond() -> list[Scenario]:
    bhadra_step = {**_BHADRA_STEP, "reference": Step(final=(91 * DEG, 0.0), initial=(90 * DEG, 0))}
    marques_2v = {**_MARQUES_STEP_STABLE, "reference": Step(final=2.0, initial=0.0, time=0.5)}
    marques_1v_inverted = _marques_1v_inverted()
    bh_noise = TASKS["bhadra-upright"].noise
    kh_noise = TASKS["khan-tracking"].noise
    mq_noise = TASKS["marques-stable"].noise

    def noisier(base: SensorNoise, factor: float) -> SensorNoise:
        return dataclasses.replace(
            base,
            position_std=_times(base.position_std, factor),
            velocity_std=_times(base.velocity_std, factor),
        )

    return [
        Scenario(
            "bhadra-noise",
            "bhadra-upright",
            "the theta1 step with 10x and 100x the sensor noise (0.1 and 1 deg position std); "
            "success band 0.2 deg (the task's: 2 % of the step is below the noise)",
            "armbench ([Bhadra]'s goal of sensor-noise attenuation)",
            bhadra_step,
            cases=tuple(Case(f"{f:g}x", {"noise": noisier(bh_noise, f)}) for f in (10, 100)),
            step_time=0.0,
            success_band=0.2 * DEG,
            tags=("noise",),
        ),
        Scenario(
            "khan-noise",
            "khan-tracking",
            "the quintic move with 10x and 100x the sensor noise (0.01 and 0.1 rad position std)",
            "armbench",
            _KHAN_QUINTIC,
            cases=tuple(Case(f"{f:g}x", {"noise": noisier(kh_noise, f)}) for f in (10, 100)),
            tags=("noise",),
        ),
        Scenario(
            "marques-noise",
            "marques-stable",
            "the 2 V step with 10x the potentiometer noise (0.02 V std)",
            "armbench",
            marques_2v,
            cases=(Case("10x", {"noise": noisier(mq_noise, 10)}),),
            step_time=0.5,
            success_band=0.04,  # 2 % of the step, as marques-steps-stable/2V
            success_window_s=0.5,
            tags=("noise",),
        ),
        Scenario(
            "bhadra-delay",
            "bhadra-upright",
            "the theta1 step with the measurement delayed by 1, 3 and 5 control periods (10 ms)",
            "armbench",
            bhadra_step,
            cases=tuple(Case(f"{k * 10}ms", {}, k) for k in (1, 3, 5)),
            step_time=0.0,
            success_band=0.02 * DEG,
            tags=("delay",),
        ),
        Scenario(
            "khan-delay",
            "khan-tracking",
            "the quintic move with the measurement delayed by 1, 2 and 4 control periods (10 ms)",
            "armbench",
            _KHAN_QUINTIC,
            cases=tuple(Case(f"{k * 10}ms", {}, k) for k in (1, 2, 4)),
            tags=("delay",),
        ),
        Scenario(
            "marques-delay",
            "marques-stable",
            "the 2 V step with the measurement delayed by 5, 10 and 20 ms",
            "armbench",
            marques_2v,
            cases=tuple(Case(f"{k}ms", {}, k) for k in (5, 10, 20)),
            step_time=0.5,
            success_band=0.04,
            success_window_s=0.5,
            tags=("delay",),
        ),
        Scenario(
            "marques-inverted-delay",
            "marques-inverted",
            "the 1 V step about the inverted pose with the measurement delayed by 5 and 10 ms",
            "armbench",
            marques_1v_inverted,
            cases=tuple(Case(f"{k}ms", {}, k) for k in (5, 10)),
            step_time=0.5,
            success_band=0.02,  # 2 % of the step, as marques-steps-inverted/1V
            success_window_s=0.5,
            tags=("delay",),
        ),
        Scenario(
            "khan-saturation",
            "khan-tracking",
            "the quintic move with the actuators limited to 40 and 25 N m (gravity needs 13.7)",
            "armbench",
            _KHAN_QUINTIC,
            cases=tuple(Case(f"{u:g}Nm", {"action_limit": (u, u)}) for u in (40.0, 25.0)),
            tags=("saturation",),
        ),
        Scenario(
            "bhadra-saturation",
            "bhadra-upright",
            "the theta1 step with the actuators limited to 10 % (200, 60 N m) and 5 %",
            "armbench",
            bhadra_step,
            cases=(
                Case("10pct", {"action_limit": (200.0, 60.0)}),
                Case("5pct", {"action_limit": (100.0, 30.0)}),
            ),
            step_time=0.0,
            success_band=0.02 * DEG,
            tags=("saturation",),
        ),
        Scenario(
            "marques-inverted-hold",
            "marques-inverted",
            "hold the inverted pose for 60 s (slow drifts that 6 s episodes do not show)",
            "armbench (a slow unstable pole of a linearised loop shows here)",
            {
                "initial": InitialState(q=math.pi),
                "reference": Hold(Y_INVERTED),
                "max_episode_steps": 60000,
            },
            success_window_s=5.0,
            tags=("long",),
        ),
        *_sweeps(bhadra_step, marques_2v, marques_1v_inverted),
        *_linear(),
    ]


def _marques_1v_inverted() -> dict[str, Any]:
    """The 1 V step about the inverted pose at t = 0.5 s (marques-steps-inverted/1V)."""
    step = Step(final=Y_INVERTED + 1.0, initial=Y_INVERTED, time=0.5)
    return {**_MARQUES_STEP_INVERTED, "reference": step}


def _sweeps(
    bhadra_step: dict[str, Any], marques_2v: dict[str, Any], marques_1v_inverted: dict[str, Any]
) -> list[Scenario]:
    # the vertices of [Marques]'s interval model: Km +-9.0 %, J +-54.3 %, B +-68.7 %
    interval = marques_interval_fractions()
    vertices = []
    for sk in (-1, 1):
        for sj in (-1, 1):
            for sb in (-1, 1):
                f = {"Km": 1 + sk * interval["Km"], "J": 1 + sj * interval["J"]}
                f["B"] = 1 + sb * interval["B"]
                label = "".join(
                    f"{k}{'+' if s > 0 else '-'}" for k, s in (("Km", sk), ("J", sj), ("B", sb))
                )
                vertices.append(Case(label, {"params": _scaled("marques", f)}))
    return [
        Scenario(
            "bhadra-mass-sweep",
            "bhadra-upright",
            "the theta1 step with both link masses scaled 0.7 ... 1.3",
            "armbench",
            bhadra_step,
            cases=_sweep("bhadra", ("m1", "m2"), (0.7, 0.85, 1.0, 1.15, 1.3)),
            step_time=0.0,
            success_band=0.02 * DEG,
            tags=("sweep",),
            nominal_case="x1",
        ),
        Scenario(
            "khan-friction-sweep",
            "khan-tracking",
            "the quintic move with the viscous friction scaled 0.5 ... 4",
            "armbench",
            _KHAN_QUINTIC,
            cases=_sweep("khan", ("fv1", "fv2"), (0.5, 1.0, 2.0, 4.0)),
            tags=("sweep",),
            nominal_case="x1",
        ),
        Scenario(
            "khan-payload-sweep",
            "khan-tracking",
            "the quintic move with a payload of 0 ... 2 kg (agents trained up to 0.5 kg at most)",
            "armbench ([Khan]'s uncertain m3)",
            _KHAN_QUINTIC,
            cases=tuple(Case(f"{m:g}kg", {"params": {"m3": m}}) for m in (0.0, 0.5, 1.0, 2.0)),
            tags=("sweep",),
            nominal_case="0kg",
        ),
        Scenario(
            "marques-interval-vertices",
            "marques-stable",
            "the 2 V step on the nominal plant and the 8 vertices of the identified interval "
            "model (Km, J, B at their limits)",
            "[Marques] interval model (identified plant uncertainty)",
            marques_2v,
            cases=(Case("nominal"), *vertices),
            nominal_case="nominal",
            step_time=0.5,
            success_band=0.04,
            success_window_s=0.5,
            tags=("sweep",),
        ),
        Scenario(
            "marques-inverted-vertices",
            "marques-inverted",
            "the 1 V step about the inverted pose on the nominal plant and the 8 vertices of the "
            "identified interval model",
            "[Marques] interval model (identified plant uncertainty)",
            marques_1v_inverted,
            cases=(Case("nominal"), *vertices),
            nominal_case="nominal",
            step_time=0.5,
            success_band=0.02,
            success_window_s=0.5,
            tags=("sweep",),
        ),
        Scenario(
            "khan-heldout-length",
            "khan-tracking",
            "the quintic move with link 1 20 % longer (never randomised in training)",
            "armbench",
            _KHAN_QUINTIC,
            cases=(Case("a1x1.2", {"params": _scaled("khan", {"a1": 1.2})}),),
            tags=("held-out",),
        ),
        Scenario(
            "bhadra-heldout-payload",
            "bhadra-upright",
            "the theta1 step carrying 10 kg at the tip (twice the largest randomised payload); "
            "success band 0.2 deg (the task's)",
            "armbench",
            bhadra_step,
            cases=(Case("10kg", {"params": {"m3": 10.0}}),),
            step_time=0.0,
            success_band=0.2 * DEG,
            tags=("held-out",),
        ),
        Scenario(
            "marques-heldout-gravity",
            "marques-stable",
            "the 2 V step with the gravity term MgL 30 % larger (fixed in the interval model)",
            "armbench",
            marques_2v,
            cases=(Case("MgLx1.3", {"params": _scaled("marques", {"MgL": 1.3})}),),
            step_time=0.5,
            success_band=0.04,
            success_window_s=0.5,
            tags=("held-out",),
        ),
    ]


def _linear() -> list[Scenario]:
    # [Khan]: W_delta(s) = (3 s + 2.843) / (s + 28.43), input-multiplicative, on the khan arm
    khan_w = ((3.0, 2.843), (1.0, 28.43))
    return [
        Scenario(
            f"{task}-linear",
            task,
            f"linearised closed loop at the {task} operating point: margins, |S|, poles, fragility"
            + (", robust stability against [Khan]'s W_delta" if task == "khan-tracking" else ""),
            "armbench (closed-loop Jacobian; armbench.evaluate.linear.analysis)"
            + (
                "; [Khan] input-multiplicative uncertainty weight"
                if task == "khan-tracking"
                else ""
            ),
            kind="linear",
            tags=("linear",),
            input_uncertainty=khan_w if task == "khan-tracking" else None,
        )
        for task in ("bhadra-upright", "khan-tracking", "marques-stable", "marques-inverted")
    ]


def _times(value: Any, factor: float) -> Any:
    if isinstance(value, (int, float)):
        return float(value) * factor
    return tuple(float(v) * factor for v in value)


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (*_document(), *_beyond())}

#: Seeds of the quick suite (the main job). Each of its tasks runs one case, so the matched
#: episodes per pair are the seeds. With the default controllers a task has up to 13 of them,
#: 78 pairs; the two-sided exact Wilcoxon test Holm-adjusted over 78 pairs can reject only with
#: at least ``stats.min_blocks(78) = 12`` matched episodes (``78 * 2 / 2**12 < 0.05``), so 12
#: seeds are the fewest with which the report's "≈ best" verdicts can say anything; a test
#: checks this against the default controllers.
QUICK_SEEDS = 12

#: Suites: scenario names (``name`` = all cases, ``name/label`` = one case) and the default
#: number of seeds.
SUITES: dict[str, tuple[tuple[str, ...], int]] = {
    "quick": (
        (
            "bhadra-step-q1",
            "khan-quintic",
            "marques-steps-stable/2V",
            "marques-steps-inverted/1V",
            "rr-hold-disturbance",
            "block-coulomb-disturbance",
            "marques-inverted-linear",
        ),
        QUICK_SEEDS,
    ),
    "standard": (tuple(SCENARIOS), 10),
    "robustness": (
        tuple(n for n, s in SCENARIOS.items() if s.perturbs_plant),
        10,
    ),
}


def get_scenario(name: str) -> Scenario:
    """The registered scenario ``name`` (``ValueError`` with a suggestion if unknown)."""
    if name not in SCENARIOS:
        raise ValueError(unknown_name("scenario", name, SCENARIOS))
    return SCENARIOS[name]


def select(names: list[str] | tuple[str, ...]) -> list[tuple[Scenario, Case]]:
    """Resolve ``name`` (every case) and ``name/label`` (one case) entries, in order, unique."""
    out: list[tuple[Scenario, Case]] = []
    for entry in names:
        base, _, label = entry.partition("/")
        scenario = get_scenario(base)
        if label:
            cases = [c for c in scenario.cases if c.label == label]
            if not cases:
                raise ValueError(
                    f"scenario {base!r} has no case {label!r}; its cases are "
                    f"{', '.join(c.label for c in scenario.cases)}"
                )
        else:
            cases = list(scenario.cases)
        for case in cases:
            if (scenario, case) not in out:
                out.append((scenario, case))
    return out


def suite(name: str) -> tuple[list[tuple[Scenario, Case]], int]:
    """The scenario cases of suite ``name`` and its default number of seeds."""
    if name not in SUITES:
        raise ValueError(unknown_name("suite", name, SUITES))
    names, seeds = SUITES[name]
    return select(names), seeds
