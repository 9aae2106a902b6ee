"""The shipping bars of the v2 agents, measured with the evaluator's own episodes and analysis.

An agent of a headline task ships as v2 when (issue 11):

1. it succeeds on at least :data:`SUCCESS_BAR` of 20 seeds of its task's nominal episode and of
   every case of its task's document moves (:data:`DOCUMENT_MOVES`: the source documents' step
   and point-to-point experiments);
2. its input variation (``input_variation_per_s``, N m/s or V/s, the mean over seeds and
   joints) on each of those cases is at most :data:`INPUT_VARIATION_BAR` times LQR's;
3. its tangent loop at the task's operating point is stable (closed-loop spectral radius below
   1 on the task's ``-linear`` scenario), so it does not survive only through saturation.

:func:`agent_verdicts` measures all three for any policy; the shipping script writes the
numbers into the card and ``tests/agents`` re-measure them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armbench.envs.tasks import TASKS
from armbench.evaluate.run.episodes import design_env, run_case
from armbench.evaluate.spec.scenarios import Scenario, get_scenario

#: success rate an agent must reach on each case (fraction of episodes)
SUCCESS_BAR = 0.9
#: largest allowed ratio of an agent's input variation to LQR's on a document move
INPUT_VARIATION_BAR = 3.0
#: the card's seeds (the v0 cards' too: 20 episodes from seed 1000)
CARD_SEEDS = tuple(range(1000, 1020))

#: The document moves of each headline task: the source documents' step (and, for [Khan],
#: point-to-point) experiments on that task's plant and region.
DOCUMENT_MOVES: dict[str, tuple[str, ...]] = {
    "bhadra-upright": ("bhadra-step-q1", "bhadra-step-q2"),
    "khan-tracking": ("khan-quintic",),
    "marques-stable": ("marques-steps-stable",),
    "marques-inverted": ("marques-steps-inverted",),
}


@dataclass(frozen=True)
class CaseVerdict:
    """One case's numbers for the agent and LQR.

    Attributes
    ----------
    case : str
        ``scenario`` or ``scenario/label`` (``task`` for the task's nominal episode).
    success, lqr_success : float
        Fraction of the episodes that succeed.
    score, lqr_score : float
        Mean benchmark score (lower is better; ``inf`` if an episode diverged).
    input_variation, lqr_input_variation : float
        Mean ``input_variation_per_s`` over seeds and joints (N m/s or V/s).
    scores, lqr_scores : tuple of float
        Every episode's score, in seed order (for the interquartile means over training seeds
        and episodes of the cards).
    """

    case: str
    success: float
    lqr_success: float
    score: float
    lqr_score: float
    input_variation: float
    lqr_input_variation: float
    scores: tuple[float, ...] = ()
    lqr_scores: tuple[float, ...] = ()

    @property
    def input_variation_ratio(self) -> float:
        """Agent's input variation over LQR's (``inf`` when LQR's is zero)."""
        if self.lqr_input_variation == 0.0:
            return math.inf
        return self.input_variation / self.lqr_input_variation


@dataclass(frozen=True)
class AgentVerdicts:
    """The three shipping bars of one agent on its task.

    Attributes
    ----------
    task : str
    cases : tuple of CaseVerdict
        The task's nominal episode first, then every case of :data:`DOCUMENT_MOVES`.
    spectral_radius : float
        Largest closed-loop pole modulus of the tangent loop (``nan`` if no equilibrium).
    seeds : int
    """

    task: str
    cases: tuple[CaseVerdict, ...]
    spectral_radius: float
    seeds: int

    @property
    def succeeds(self) -> bool:
        """At least :data:`SUCCESS_BAR` success on every case."""
        return all(c.success >= SUCCESS_BAR for c in self.cases)

    @property
    def max_input_variation_ratio(self) -> float:
        """The largest agent/LQR input-variation ratio over the document moves (NaN if any
        is NaN: no episode of the case that did not diverge)."""
        return float(np.max([c.input_variation_ratio for c in self.cases[1:]]))

    @property
    def smooth(self) -> bool:
        """Input variation at most :data:`INPUT_VARIATION_BAR` times LQR's on every move."""
        return self.max_input_variation_ratio <= INPUT_VARIATION_BAR

    @property
    def stable(self) -> bool:
        """Tangent loop stable (spectral radius < 1)."""
        return bool(self.spectral_radius < 1.0)

    @property
    def passes(self) -> bool:
        """All three bars met."""
        return self.succeeds and self.smooth and self.stable


def task_scenario(task: str) -> Scenario:
    """The task's own nominal episode as a scenario (its band and window)."""
    cfg = TASKS[task]
    return Scenario(
        name=task,
        task=task,
        description=f"the {task} task as registered",
        source="armbench",
        success_window_s=cfg.success_window_s,
    )


def _summary(rows: Sequence[tuple[int, str, int | None, float]]) -> tuple[float, float, float]:
    """Success rate, mean score and mean input variation (over the episodes that did not
    diverge: a diverged episode's is NaN, and it already fails the success bar)."""

    def values(metric: str) -> list[float]:
        return [v for _, m, _, v in rows if m == metric]

    variation = [v for v in values("input_variation_per_s") if not math.isnan(v)]
    mean_variation = float(np.mean(variation)) if variation else math.nan
    return float(np.mean(values("success"))), float(np.mean(values("score"))), mean_variation


def _episode_scores(rows: Sequence[tuple[int, str, int | None, float]]) -> tuple[float, ...]:
    return tuple(float(v) for _, v in sorted((s, v) for s, m, _, v in rows if m == "score"))


def agent_verdicts(
    build: Callable[[Any], Any],
    task: str,
    seeds: Sequence[int] = CARD_SEEDS,
    lqr: Callable[[Any], Any] | None = None,
) -> AgentVerdicts:
    """Measure the shipping bars of the policy ``build(design_env)`` on ``task``.

    Parameters
    ----------
    build : callable
        ``design_env -> policy`` (e.g. ``lambda env: armbench.agents.load(path, env=env)``).
    task : str
        A headline task (a key of :data:`DOCUMENT_MOVES`).
    seeds : sequence of int
        Episode seeds of every case (the cards use :data:`CARD_SEEDS`).
    lqr : callable, optional
        The reference controller (default: the shipped ``lqr`` design).

    Returns
    -------
    AgentVerdicts
    """
    from armbench.baselines import make
    from armbench.evaluate.linear.analysis import linear_analysis
    from armbench.evaluate.linear.equilibrium import EquilibriumError

    if task not in DOCUMENT_MOVES:
        raise ValueError(f"no shipping bars for task {task!r}; tasks: {', '.join(DOCUMENT_MOVES)}")
    reference = lqr if lqr is not None else (lambda env: make("lqr", env))
    cases = [(task_scenario(task), c) for c in task_scenario(task).cases]
    for name in DOCUMENT_MOVES[task]:
        scenario = get_scenario(name)
        cases += [(scenario, c) for c in scenario.cases]
    verdicts = []
    for scenario, case in cases:
        env = design_env(scenario.design_config(case))
        agent_rows = run_case(build(env), scenario, case, seeds)[0]
        base_rows = run_case(reference(env), scenario, case, seeds)[0]
        agent, base = _summary(agent_rows), _summary(base_rows)
        verdicts.append(
            CaseVerdict(
                scenario.label(case),
                agent[0],
                base[0],
                agent[1],
                base[1],
                agent[2],
                base[2],
                _episode_scores(agent_rows),
                _episode_scores(base_rows),
            )
        )
    linear = get_scenario(f"{task}-linear")
    env = design_env(linear.design_config())
    try:
        radius = linear_analysis(build(env), env).spectral_radius
    except EquilibriumError:
        radius = math.nan
    return AgentVerdicts(task, tuple(verdicts), radius, len(seeds))
