"""The verdicts of a residual agent against its base, on the same matched episodes.

A residual agent (:mod:`armbench.agents.residual`) is judged where its base's model is wrong:

1. on the **robustness** cases (noise, delay, saturation, parameter sweeps, held-out plants)
   and the **disturbance** cases of its task: is it significantly better than its base
   (two-sided Wilcoxon signed-rank test on the matched episodes, success first as the
   leaderboard ranks, Holm-adjusted over the agent's three tests), and by how much (the IQM of
   its scores over its base's, with a 95 % stratified-bootstrap interval)?
2. on the **nominal** cases (the task's tracking cases on the nominal plant: no parameter
   override, no disturbance, no robustness tag): is it not significantly worse?
3. its **input variation** at most :data:`TV_BAR` times its base's;
4. its **tangent loop** at the task's operating point stable.

Bar 1 counts the robustness category; the disturbance verdict is reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.evaluate.reporting.report import category, score_blocks, success_blocks, task_of
from armbench.evaluate.run.episodes import design_env
from armbench.evaluate.run.runner import Row
from armbench.evaluate.spec.scenarios import SCENARIOS
from armbench.evaluate.spec.stats import (
    holm,
    iqm_ratio_interval,
    min_blocks,
    paired_differences,
    signed_rank_sum,
    wilcoxon_p,
)

FloatArray = npt.NDArray[np.float64]

#: the categories a residual agent must improve on (robustness, disturbance) and must not
#: worsen (``nominal``: the task's tracking cases on the nominal plant)
GAIN_CATEGORIES = ("robustness", "disturbance")
NOMINAL_CATEGORY = "nominal"
#: the level of the tests (Holm over the three tests of one agent)
ALPHA = 0.05
#: largest allowed ratio of the agent's input variation to its base's
TV_BAR = 3.0


@dataclass(frozen=True)
class CategoryVerdict:
    """A residual agent against its base on one category's matched episodes.

    Attributes
    ----------
    category : str
    cases, episodes : int
        Cases and matched episodes (case, seed) the comparison is over.
    iqm_ratio, ci : float, (float, float)
        IQM of the agent's scores over the base's (below 1: the agent is better) and its 95 %
        stratified-bootstrap interval (:func:`armbench.evaluate.spec.stats.iqm_ratio_interval`).
    median_difference : float
        Median of the paired differences agent - base (success first: ``-inf`` where only the
        agent met the band).
    rank_sum : float
        Wilcoxon's signed-rank sum of those differences: its sign is the direction of the
        test (negative: the agent lower), what ``better``/``worse`` read.
    p_value, p_holm : float
        Two-sided Wilcoxon signed-rank p-value and its Holm adjustment over the agent's three
        tests (robustness, disturbance, nominal).
    testable : bool
        Enough matched episodes for the adjusted test to reject at :data:`ALPHA`.
    """

    category: str
    cases: int
    episodes: int
    iqm_ratio: float
    ci: tuple[float, float]
    median_difference: float
    p_value: float
    p_holm: float
    testable: bool
    rank_sum: float = 0.0

    @property
    def better(self) -> bool:
        """Significantly better than the base (Holm-adjusted, lower scores)."""
        return self.p_holm < ALPHA and self.rank_sum < 0

    @property
    def worse(self) -> bool:
        """Significantly worse than the base."""
        return self.p_holm < ALPHA and self.rank_sum > 0


@dataclass(frozen=True)
class ResidualVerdict:
    """The four bars of a residual agent against its base (issue 31).

    Attributes
    ----------
    agent, base, task : str
    categories : dict
        ``{category: CategoryVerdict}`` for :data:`GAIN_CATEGORIES` and the nominal
        (``tracking``) cases, those the task has.
    tv_ratio : float
        Mean ``input_variation_per_s`` of the agent over its base's, over every matched
        episode neither lost.
    spectral_radius, base_spectral_radius : float
        Largest closed-loop pole modulus of the tangent loop on ``<task>-linear``.
    """

    agent: str
    base: str
    task: str
    categories: dict[str, CategoryVerdict]
    tv_ratio: float
    spectral_radius: float
    base_spectral_radius: float

    @property
    def robustness_better(self) -> bool:
        """Significantly better on the robustness category."""
        v = self.categories.get("robustness")
        return v is not None and v.better

    @property
    def nominal_not_worse(self) -> bool:
        """Not significantly worse on the nominal cases."""
        v = self.categories.get(NOMINAL_CATEGORY)
        return v is None or not v.worse

    @property
    def smooth(self) -> bool:
        """Input variation at most :data:`TV_BAR` times the base's."""
        return bool(self.tv_ratio <= TV_BAR)

    @property
    def stable(self) -> bool:
        """A stable tangent loop at the operating point."""
        return bool(self.spectral_radius < 1.0)

    @property
    def passes(self) -> bool:
        """All four bars: robustness better, nominal not worse, smooth, stable."""
        return self.robustness_better and self.nominal_not_worse and self.smooth and self.stable


def verdict_category(label: str) -> str:
    """The report's category of a case label (:func:`armbench.evaluate.reporting.report.category`),
    with its tracking cases on the nominal plant (no parameter override) as ``nominal``."""
    cat = category(label)
    if cat != "tracking":
        return cat
    name, _, case_label = label.partition("/")
    scenario = SCENARIOS.get(name)
    if scenario is None:
        return cat
    case = next((c for c in scenario.cases if c.label == case_label), scenario.cases[0])
    overrides = {**scenario.overrides, **case.overrides}
    return "tracking" if overrides.get("params") else NOMINAL_CATEGORY


def _variation(rows: Sequence[Row], controller: str) -> dict[tuple[str, int], float]:
    """Mean ``input_variation_per_s`` over the joints of each episode (NaN: lost)."""
    per: dict[tuple[str, int], list[float]] = {}
    for r in rows:
        if (
            r["controller"] == controller
            and r["metric"] == "input_variation_per_s"
            and r["seed"] is not None
        ):
            per.setdefault((r["scenario"], int(r["seed"])), []).append(float(r["value"]))
    return {k: float(np.mean(v)) for k, v in per.items()}


def _matrices(
    a: dict[tuple[str, int], float], b: dict[tuple[str, int], float], keys: list[tuple[str, int]]
) -> tuple[FloatArray, FloatArray]:
    """``(seeds, cases)`` score matrices of the matched keys (lost: ``inf``); cases with fewer
    seeds are cut to the fewest."""
    cases = sorted({c for c, _ in keys})
    seeds = [sorted(s for c2, s in keys if c2 == c) for c in cases]
    n = min(len(s) for s in seeds)

    def matrix(d: dict[tuple[str, int], float]) -> FloatArray:
        cols = [[d[(c, s)] for s in ss[:n]] for c, ss in zip(cases, seeds, strict=True)]
        m = np.asarray(cols, dtype=np.float64).T
        return np.where(np.isnan(m), math.inf, m)

    return matrix(a), matrix(b)


def residual_verdict(
    rows: Sequence[Row],
    agent: str,
    base: str,
    task: str,
    spectral_radius: float,
    base_spectral_radius: float,
) -> ResidualVerdict:
    """The bars of residual agent ``agent`` against ``base`` from an evaluation's rows.

    ``rows`` hold both controllers on the same cases and seeds of ``task`` (e.g. its standard
    suite cases: ``armbench evaluate --suite standard``); the matched episodes are the
    ``(case, seed)`` both have. The spectral radii come from
    :func:`armbench.evaluate.linear.analysis.linear_analysis` on ``<task>-linear``.
    """
    mine = [r for r in rows if task_of(r["scenario"]) == task]
    blocks, met = score_blocks(mine), success_blocks(mine)
    scores = {c: blocks.get(c, {}) for c in (agent, base)}
    success = {c: met.get(c, {}) for c in (agent, base)}
    keys = sorted(set(scores[agent]) & set(scores[base]))
    tests: dict[str, tuple[int, int, float, float, tuple[float, float], float, float]] = {}
    for cat in (*GAIN_CATEGORIES, NOMINAL_CATEGORY):
        ks = [k for k in keys if verdict_category(k[0]) == cat]
        if not ks:
            continue
        a = {k: scores[agent][k] for k in ks}
        b = {k: scores[base][k] for k in ks}
        d = paired_differences(a, b, success[agent], success[base])
        x, y = _matrices(a, b, ks)
        ratio, lo, hi = iqm_ratio_interval(x, y)
        cases = len({c for c, _ in ks})
        med = float(np.median(d))
        tests[cat] = (cases, len(ks), ratio, med, (lo, hi), wilcoxon_p(d), signed_rank_sum(d))
    adjusted = holm([t[5] for t in tests.values()]) if tests else np.zeros(0)
    needed = min_blocks(max(1, len(tests)), ALPHA)
    categories = {
        cat: CategoryVerdict(
            cat, t[0], t[1], t[2], t[4], t[3], t[5], float(q), t[1] >= needed, t[6]
        )
        for (cat, t), q in zip(tests.items(), adjusted, strict=True)
    }
    tv_a, tv_b = _variation(mine, agent), _variation(mine, base)
    both = [k for k in keys if not (math.isnan(tv_a.get(k, math.nan)) or
                                    math.isnan(tv_b.get(k, math.nan)))]  # fmt: skip
    tv_ratio = (
        float(np.mean([tv_a[k] for k in both]) / np.mean([tv_b[k] for k in both]))
        if both
        else math.nan
    )
    return ResidualVerdict(
        agent, base, task, categories, tv_ratio, float(spectral_radius), float(base_spectral_radius)
    )


def tangent_radius(build: Any, task: str) -> float:
    """Spectral radius of the tangent loop of ``build(design_env)`` on ``<task>-linear``
    (``nan`` without an equilibrium)."""
    from armbench.evaluate.linear.analysis import linear_analysis
    from armbench.evaluate.linear.equilibrium import EquilibriumError

    linear = SCENARIOS[f"{task}-linear"]
    env = design_env(linear.design_config())
    try:
        return float(linear_analysis(build(env), env).spectral_radius)
    except EquilibriumError:
        return math.nan
