"""The model card of a shipped residual agent: every training seed's verdicts against its base
(:mod:`armbench.evaluate.shipping.residual_verdicts`) and the shipped seed's cases, good or bad."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armbench.evaluate.run.results import index, linear_values
from armbench.evaluate.run.runner import Row
from armbench.evaluate.shipping.residual_verdicts import (
    ALPHA,
    TV_BAR,
    ResidualVerdict,
    residual_verdict,
    verdict_category,
)

CITATIONS = (
    "Residual policy learning: T. Silver, K. Allen, J. Tenenbaum, L. Kaelbling, "
    '"Residual Policy Learning", arXiv:1812.06298, 2018; T. Johannink, S. Bahl, A. Nair, '
    'J. Luo, A. Kumar, M. Loskyll, J. A. Ojea, E. Solowjow, S. Levine, "Residual '
    'Reinforcement Learning for Robot Control", ICRA 2019.'
)


@dataclass(frozen=True)
class SeedVerdict:
    """One training seed: its run's record and its verdicts."""

    seed: int
    timesteps: int
    wall_time_s: float
    verdict: ResidualVerdict
    command: str


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _num(x: float, digits: int = 3) -> str:
    return "inf" if math.isinf(x) else ("n/a" if math.isnan(x) else f"{x:.{digits}g}")


def _ratio(v: ResidualVerdict, cat: str) -> str:
    c = v.categories.get(cat)
    if c is None:
        return "no cases"
    note = ""
    if c.iqm_ratio == 0.0 or math.isinf(c.iqm_ratio) or math.isnan(c.iqm_ratio):
        note = " (an IQM is infinite: a quarter or more of the episodes were lost)"
    return f"{_num(c.iqm_ratio, 4)} [{_num(c.ci[0], 4)}, {_num(c.ci[1], 4)}]{note}"


def _significance(v: ResidualVerdict, cat: str) -> str:
    c = v.categories.get(cat)
    if c is None:
        return "—"
    if not c.testable:
        return f"not testable (n={c.episodes})"
    word = "better" if c.better else ("worse" if c.worse else "no difference")
    return f"{word} (p_Holm {c.p_holm:.2g})"


def verdict_rows(v: ResidualVerdict) -> list[str]:
    """The card's verdict lines of one agent (markdown bullets)."""
    rob = v.categories.get("robustness")
    lines = [
        f"- robustness: IQM score ratio to `{v.base}` {_ratio(v, 'robustness')}; "
        f"{_significance(v, 'robustness')} -> significantly better: "
        f"**{_yes(v.robustness_better)}**",
        f"- disturbance: IQM score ratio {_ratio(v, 'disturbance')}; "
        f"{_significance(v, 'disturbance')}",
        "- nominal (the task's tracking cases on the nominal plant): IQM score ratio "
        f"{_ratio(v, 'nominal')}; "
        f"{_significance(v, 'nominal')} -> not significantly worse: "
        f"**{_yes(v.nominal_not_worse)}**",
        f"- input variation: {_num(v.tv_ratio)} x `{v.base}`'s (bar {TV_BAR:g}x): "
        f"**{_yes(v.smooth)}**",
        f"- tangent loop at the operating point: spectral radius {_num(v.spectral_radius, 5)} "
        f"(`{v.base}`: {_num(v.base_spectral_radius, 5)}): stable **{_yes(v.stable)}**",
        f"- all four bars: **{_yes(v.passes)}**",
    ]
    if rob is None:
        lines.insert(0, "- the task has no robustness cases in the standard suite: bar 1 fails")
    return lines


def case_table(rows: Sequence[Row], agent: str, base: str, task_cases: Sequence[str]) -> list[str]:
    """Per case: category, success and mean score of the agent and its base."""
    out = [
        f"| case | category | success | `{base}` success | median score | `{base}` median score "
        "| ratio |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for case in task_cases:
        cells = []
        for who in (agent, base):
            mine = [r for r in rows if r["controller"] == who and r["scenario"] == case]
            ok = [r["value"] for r in mine if r["metric"] == "success" and r["joint"] is None]
            sc = [r["value"] for r in mine if r["metric"] == "score"]
            cells.append((float(np.mean(ok)) if ok else math.nan, _median(sc)))
        (sa, ma), (sb, mb) = cells
        ratio = ma / mb if mb not in (0.0, math.inf) and not math.isnan(mb) else math.nan
        out.append(
            f"| {case} | {verdict_category(case)} | {_pct(sa)} | {_pct(sb)} | {_num(ma, 4)} | "
            f"{_num(mb, 4)} | {_num(ratio)} |"
        )
    return out


def _ranges(rnd: Any) -> str:
    """``m1 x0.7-1.3, m3 +0-5`` of a recorded randomisation (the task's own: ``None``)."""
    if not rnd:
        return "the task's documented ranges"
    scale = [f"{k} x{lo:.3g}-{hi:.3g}" for k, (lo, hi) in sorted(rnd.get("scale", {}).items())]
    absolute = [
        f"{k} {lo:.3g}-{hi:.3g} (absolute)"
        for k, (lo, hi) in sorted(rnd.get("absolute", {}).items())
    ]
    noise = rnd.get("noise", [1.0, 1.0])
    spread = [] if noise == [1.0, 1.0] else [f"sensor noise x{noise[0]:.3g}-{noise[1]:.3g}"]
    return ", ".join(scale + absolute + spread)


def _masked(names: Any) -> str:
    if not names:
        return "the correction reads every observation entry"
    return "the correction does not read " + ", ".join(f"`{n}`" for n in names)


def _median(values: Sequence[float]) -> float:
    v = np.asarray([math.inf if math.isnan(x) else x for x in values], dtype=np.float64)
    return float(np.quantile(v, 0.5, method="inverted_cdf")) if v.size else math.nan


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f}%"


def residual_card(
    name: str,
    meta: dict[str, Any],
    seeds: Sequence[SeedVerdict],
    shipped: SeedVerdict,
    rows: Sequence[Row],
    task_cases: Sequence[str],
    episodes_per_case: int,
) -> str:
    """The markdown card of residual agent ``name`` (``rows``: the standard-suite rows of
    every seed, named ``seed<N>``, and of the base)."""
    rec = meta["residual"]
    base, task = rec["base"], meta["task"]
    training = rec.get("training", {})
    passing = [s for s in seeds if s.verdict.passes]
    lines = [
        f"# {name}",
        "",
        f"- task: `{task}`; a residual agent over `{base}` ({rec.get('base_version')}): the "
        f"applied input is `{base}`'s plus a learned correction bounded to "
        f"{rec['fraction']:g} of the actuator limit, starting at zero (step 0 is `{base}`)",
        f"- trained with PPO (Stable-Baselines3) on `{meta['env_id']}` over the robustness "
        f"cases' ranges ({_ranges(training.get('randomization'))}) and observation "
        f"delays of 0 to {training.get('max_delay_steps')} control periods; "
        f"{_masked(training.get('masked_inputs'))}; reward "
        + (
            f"-log(1 + cost / {training['reward_floor']:.4g}), the cost relative to `{base}`'s "
            "median per-step cost on the nominal plant"
            if training.get("reward_floor")
            else "the task's"
        ),
        f"- shipped: seed {shipped.seed}, the median of the {len(seeds)} training seeds by "
        "robustness IQM ratio (not the best)",
        f"- {CITATIONS} What differs here: the base is a model-based design, the correction is "
        "bounded, training randomises the plant over the evaluator's robustness ranges, and "
        "the agent is judged against its own base on matched episodes.",
        "",
        "## Verdicts of every training seed",
        "",
        f"Standard-suite cases of `{task}`, {episodes_per_case} matched episodes per case "
        f"(the same seeds for the agent and `{base}`). Significance: two-sided Wilcoxon "
        f"signed-rank test, success first, Holm over the three tests, alpha {ALPHA:g}. "
        "IQM ratio: the agent's interquartile-mean score over the base's (below 1 is better), "
        "95 % stratified-bootstrap interval.",
        "",
        "| seed | steps | wall time | robustness IQM ratio | robustness | nominal IQM ratio "
        "| nominal worse | disturbance IQM ratio | TV ratio | spectral radius | all bars |",
        "|---:|---:|---:|---|---|---|---|---|---:|---:|---|",
    ]
    for s in seeds:
        v = s.verdict
        lines.append(
            f"| {s.seed} | {s.timesteps} | {s.wall_time_s / 60:.0f} min | "
            f"{_ratio(v, 'robustness')} | {_significance(v, 'robustness')} | "
            f"{_ratio(v, 'nominal')} | {_yes(not v.nominal_not_worse)} | "
            f"{_ratio(v, 'disturbance')} | {_num(v.tv_ratio)} | "
            f"{_num(v.spectral_radius, 5)} | {_yes(v.passes)} |"
        )
    lines += [
        "",
        f"{len(passing)} of {len(seeds)} seeds meet all four bars.",
        "",
        f"## The shipped agent (seed {shipped.seed}) against `{base}`",
        "",
        *verdict_rows(shipped.verdict),
        "",
        *case_table(rows, f"seed{shipped.seed}", base, task_cases),
        "",
        "## Reproduce",
        "",
        "```bash",
        *(s.command for s in seeds),
        "```",
        "",
    ]
    return "\n".join(lines)


def residual_markdown(rows: Sequence[Row], pairs: Sequence[Sequence[str]]) -> list[str]:
    """The report's section on residual agents: each ``(agent, base, task)`` of the run whose
    base ran too, with its verdicts on this run's matched episodes (its tangent loop where
    the run has the task's ``-linear`` case)."""
    if not pairs:
        return []
    lines = [
        "## Residual agents against their bases",
        "",
        "Each residual agent against the classical controller it corrects, on this run's "
        "matched episodes of its task (the verdicts of "
        "`armbench.evaluate.shipping.residual_verdicts`; significance: two-sided Wilcoxon, success "
        f"first, Holm over the agent's three tests, alpha {ALPHA:g}; IQM ratio below 1: the "
        "agent is better). A category this run has no cases of says `no cases`.",
        "",
        "| agent | base | robustness IQM ratio | robustness | disturbance IQM ratio "
        "| disturbance | nominal IQM ratio | nominal | TV ratio | tangent stable |",
        "|---|---|---|---|---|---|---|---|---:|---|",
    ]
    groups = index(rows)
    for agent, base, task in pairs:
        radii = []
        for who in (agent, base):
            vals = linear_values(groups.get((who, f"{task}-linear"), []))
            radii.append(float(vals.get("spectral_radius", math.nan)))
        v = residual_verdict(rows, agent, base, task, radii[0], radii[1])
        stable = "n/a (no -linear case)" if math.isnan(radii[0]) else _yes(v.stable)
        lines.append(
            f"| {agent} | {base} | {_ratio(v, 'robustness')} | {_significance(v, 'robustness')} "
            f"| {_ratio(v, 'disturbance')} | {_significance(v, 'disturbance')} "
            f"| {_ratio(v, 'nominal')} | {_significance(v, 'nominal')} | {_num(v.tv_ratio)} "
            f"| {stable} |"
        )
    return [*lines, ""]
