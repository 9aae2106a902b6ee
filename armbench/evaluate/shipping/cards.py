"""Success criteria of the headline tasks and the model cards of shipped agents.

The cards' numbers are the evaluator's episodes, so this module sits in :mod:`armbench.evaluate`
(the agents package stays below the evaluator); ``scripts/ship_agents.py`` writes the cards.

Success (per evaluation episode, on the task's nominal scenario, the env as registered):
the episode runs to its end without leaving the safe region, and in the last ``window_s``
seconds every joint's true tracking error stays inside ``band`` (output units), the task's
``TaskConfig.success_band``. The bands are 2 % of each task's reference range: 0.2 deg for the
upright arm (setpoints within ±5 deg), 0.03 rad for ``khan`` (moves within ±π/2), 0.08 V for the
[Marques] arm (±2 V setpoints; ±1 V about inverted gives 0.04 V).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.envs.registration import env_entries
from armbench.envs.tasks import TASKS
from armbench.evaluate.shipping.verdicts import (
    DOCUMENT_MOVES,
    INPUT_VARIATION_BAR,
    SUCCESS_BAR,
    AgentVerdicts,
)
from armbench.evaluate.spec.stats import iqm_interval

#: the tasks with shipped agents (``TaskConfig.agent``)
_HEADLINE_TASKS = tuple(name for name, cfg in TASKS.items() if cfg.agent is not None)


FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SuccessCriterion:
    """``|e| <= band`` (output units) over the last ``window_s`` seconds of the episode."""

    band: float
    window_s: float


#: The criterion of every headline id (``-v0`` and ``-v1``), from its task's
#: ``TaskConfig.success_band`` and ``success_window_s`` (one place for the fact).
SUCCESS: dict[str, SuccessCriterion] = {
    e.id: SuccessCriterion(TASKS[e.task].success_band, TASKS[e.task].success_window_s)
    for e in env_entries()
    if e.task in _HEADLINE_TASKS
}


@dataclass(frozen=True)
class CardEvaluation:
    """Success rate and mean tracking cost (minus the episode return) over seeds."""

    env_id: str
    seeds: int
    success_rate: float
    mean_cost: float
    std_cost: float
    wall_time_s: float


def evaluate_card(
    policy: Any, env_id: str, seeds: int = 20, first_seed: int = 1000
) -> CardEvaluation:
    """Run ``policy`` on ``seeds`` episodes of ``env_id`` and apply the task's criterion.

    The episodes are the evaluator's (:func:`armbench.evaluate.run.episodes.simulate`, every seed
    in one batch, true noise-free errors), on the env as registered.
    """
    from armbench.envs.registration import env_entries
    from armbench.envs.tasks import get_task
    from armbench.evaluate.run.episodes import design_env, episode_success, simulate

    crit = SUCCESS[env_id]
    task = next(e.task for e in env_entries() if e.id == env_id)
    config = get_task(str(task))
    if hasattr(policy, "for_env"):  # learned agents adopt the env's action convention
        policy.for_env(design_env(config))
    start = time.perf_counter()
    episodes = simulate(policy, config, range(first_seed, first_seed + seeds))
    ok = [episode_success(t, crit.band, crit.window_s) for t in episodes.trajectories]
    return CardEvaluation(
        env_id,
        seeds,
        sum(ok) / seeds,
        float(np.mean(episodes.cost)),
        float(np.std(episodes.cost)),
        time.perf_counter() - start,
    )


def _best_of(meta: dict[str, Any]) -> str:
    run = meta.get("run_timesteps")
    if run is None or run == meta.get("timesteps"):
        return ""
    return f" (the best periodic evaluation of a {run}-step run)"


def model_card(
    meta: dict[str, Any], agent_eval: CardEvaluation, lqr_eval: CardEvaluation, command: str
) -> str:
    """Markdown model card of a shipped agent."""
    hp = meta.get("hyperparameters", {})
    params = {**hp.get("algo_kwargs", {}), **hp.get("policy_kwargs", {})}
    crit = SUCCESS[meta["env_id"]]
    verdict = "meets" if agent_eval.success_rate >= 0.9 else "does NOT meet"
    return "\n".join(
        [
            f"# {meta['name']}",
            "",
            f"- task: `{meta['task']}` (`{meta['env_id']}`), trained with env options "
            f"`{meta.get('train_env_kwargs', {})}`, deployed with action repeat "
            f"{meta.get('action_repeat', 1)}",
            f"- algorithm: {meta['algo'].upper()} (Stable-Baselines3), MLP actor "
            f"{[layer['shape'] for layer in meta['layers'] if layer['kind'] == 'linear']}",
            f"- timesteps: {meta.get('timesteps')}{_best_of(meta)}, seed {meta.get('seed')}, "
            f"wall time {meta.get('wall_time_s', float('nan')):.0f} s on a 2-core machine",
            f"- hyperparameters: `{params}`",
            "",
            "## Evaluation (20 seeds, nominal scenario)",
            "",
            f"Success: the episode ends without leaving the safe region and |e| <= {crit.band:.4g} "
            f"(output units) over the last {crit.window_s} s.",
            "",
            "| controller | success | cost (mean ± std) |",
            "|---|---:|---:|",
            f"| this agent | {agent_eval.success_rate:.0%} | {agent_eval.mean_cost:.4g} ± "
            f"{agent_eval.std_cost:.3g} |",
            f"| lqr (classical) | {lqr_eval.success_rate:.0%} | {lqr_eval.mean_cost:.4g} ± "
            f"{lqr_eval.std_cost:.3g} |",
            "",
            f"The agent {verdict} the shipping bar (success in at least 90 % of 20 seeds).",
            "",
            "## Reproduce",
            "",
            f"```bash\n{command}\n```",
            "",
        ]
    )


@dataclass(frozen=True)
class SeedResult:
    """One training seed of a v2 agent: its run's facts and its measured bars.

    Attributes
    ----------
    seed : int
    timesteps : int
        Env steps of the shipped (best evaluated) agent of that run.
    run_timesteps : int
        Env steps of the whole run.
    wall_time_s : float
        Training wall time [s] on the 2-core machine.
    verdicts : AgentVerdicts
        The bars of the seed's candidate (the agent that ships if this seed does).
    clone, rl : AgentVerdicts, optional
        For a run started from a behaviour clone (``armbench train --imitate``): the bars of
        the clone (before reinforcement learning) and of the best evaluated agent after it; the
        candidate is one of them.
    """

    seed: int
    timesteps: int
    run_timesteps: int
    wall_time_s: float
    verdicts: AgentVerdicts
    clone: AgentVerdicts | None = None
    rl: AgentVerdicts | None = None

    @property
    def mean_score(self) -> float:
        """Mean benchmark score over the task and its document moves (lower is better)."""
        return _mean_score(self.verdicts)


def median_seed(results: Sequence[SeedResult]) -> SeedResult:
    """The seed whose mean score is the median (the lower middle one for an even count)."""
    ranked = sorted(results, key=lambda r: (r.mean_score, r.seed))
    return ranked[(len(ranked) - 1) // 2]


def _yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _mean_score(v: AgentVerdicts) -> float:
    return float(np.mean([c.score for c in v.cases]))


def _bars_cells(v: AgentVerdicts) -> str:
    """Lowest success, mean score, largest input-variation ratio, radius, all bars."""
    lowest = min(c.success for c in v.cases)
    return (
        f"{lowest:.0%} | {_mean_score(v):.4g} | {v.max_input_variation_ratio:.3g} | "
        f"{v.spectral_radius:.4f} | {_yes(v.passes)}"
    )


def _which(shipped: SeedResult) -> str:
    """What the shipped seed's agent is, when it is its clone (shipped as the clone, or the
    best evaluated agent at 0 steps: RL never beat it)."""
    if shipped.clone is not None and shipped.verdicts is shipped.clone:
        return " (its behaviour clone, before reinforcement learning)"
    if shipped.clone is not None and shipped.timesteps == 0:
        return " (its best evaluated agent is the clone at 0 steps: RL never beat it)"
    return ""


def _before_after_lines(results: Sequence[SeedResult]) -> list[str]:
    """The card's table of each seed's clone and its agent after reinforcement learning."""
    pairs = [(r.seed, r.clone, r.rl) for r in results if r.clone is not None and r.rl is not None]
    if not pairs:
        return []
    lines = [
        "",
        "## Before and after reinforcement learning",
        "",
        "Each seed's behaviour clone (before the first RL step) and its best evaluated agent "
        "after RL (the same bars; an agent at 0 steps is the clone: RL did not beat it in the "
        "run's evaluations).",
        "",
        "| seed | agent | lowest success | mean score | max input variation / LQR | "
        "spectral radius | all bars |",
        "|---:|---|---:|---:|---:|---:|---|",
    ]
    for seed, clone, rl in pairs:
        lines.append(f"| {seed} | clone | {_bars_cells(clone)} |")
        lines.append(f"| {seed} | after RL | {_bars_cells(rl)} |")
    return lines


def _recipe_lines(meta: dict[str, Any]) -> list[str]:
    """The card's lines on the action (rate or input) and the clone the run started from."""
    lines = []
    if meta.get("action_mode") == "rate":
        lines.append(
            "- action: the rate of the input (`armbench train --action-mode rate`): each decision "
            f"moves the normalised input by at most {_fmt_steps(meta.get('rate_step', []))} "
            "(the actuator's full-scale slew rate times the period); the agent observes its "
            "previous input"
        )
    imitation = meta.get("imitation")
    if imitation:
        lines.append(
            f"- started from a behaviour clone of `{imitation['expert']}` (`--imitate`): "
            f"{imitation['samples']} demonstrated steps on the randomised training plants, the "
            f"executed actions perturbed by N(0, {imitation['noise']:g}^2) (DART), the actor "
            f"fitted "
            f"to the controller's actions over {imitation['epochs']} epochs (action RMSE "
            f"{imitation['initial_action_rmse']:.3g} -> {imitation['action_rmse']:.3g}, "
            "normalised units); then reinforcement learning on the reward"
        )
        warmup = int(imitation.get("critic_warmup", 0))
        if warmup:
            lines.append(
                f"- critic warm-up (`--critic-warmup {warmup}`): the actor was frozen for the "
                f"first {warmup} env steps of reinforcement learning; an agent evaluated within "
                "them has the clone's actor, with the observation statistics of that moment"
            )
        bc = float(imitation.get("bc_weight", 0.0))
        if bc:
            lines.append(
                f"- behaviour-cloning term (`--bc-weight {bc:g}`, TD3+BC, Fujimoto & Gu 2021): "
                f"every actor update of reinforcement learning also minimised {bc:g} x mean|Q| "
                "x the squared error to the controller's actions on a batch of the "
                "demonstrations"
            )
    return lines


def _fmt_steps(steps: Sequence[float]) -> str:
    return ", ".join(f"{x:.3g}" for x in steps) or "?"


def model_card_v2(
    meta: dict[str, Any],
    results: Sequence[SeedResult],
    shipped: SeedResult,
    commands: Sequence[str],
    reason: str,
    suite: dict[str, float] | None = None,
) -> str:
    """Markdown card of a v2 agent: every training seed's bars, the shipped seed's cases.

    Parameters
    ----------
    meta : dict
        The shipped agent's ``agent.json``.
    results : sequence of SeedResult
        Every training seed.
    shipped : SeedResult
        The one shipped (one of ``results``).
    commands : sequence of str
        The training command of each seed.
    reason : str
        Why this seed ships (the median one, unless argued otherwise).
    suite : dict, optional
        Standard-suite success rate of this agent and of its v0 (keys ``"v2"``, ``"v0"``).
    """
    hp = meta.get("hyperparameters", {})
    params = {**hp.get("algo_kwargs", {}), **hp.get("policy_kwargs", {})}
    v = shipped.verdicts
    lines = [
        f"# {meta['name']}",
        "",
        f"- task: `{meta['task']}`, trained on `{meta['env_id']}` (reward: minus the benchmark "
        f"score's per-step terms) with env options `{meta.get('train_env_kwargs', {})}`, "
        f"deployed with action repeat {meta.get('action_repeat', 1)}",
        f"- algorithm: {meta['algo'].upper()} (Stable-Baselines3), MLP actor "
        f"{[layer['shape'] for layer in meta['layers'] if layer['kind'] == 'linear']}",
        f"- hyperparameters: `{params}`",
        *_recipe_lines(meta),
        f"- shipped: seed {shipped.seed}{_which(shipped)}. {reason}",
        "",
        "## Training seeds",
        "",
        f"Bars (each on {v.seeds} seeds): success >= {SUCCESS_BAR:.0%} on the task and on every "
        f"case of its document moves ({', '.join(DOCUMENT_MOVES[v.task])}); input variation at "
        f"most {INPUT_VARIATION_BAR:g}x LQR's on every move; a stable tangent loop (spectral "
        f"radius < 1 on `{v.task}-linear`).",
        "",
    ]
    lines += [
        "| seed | steps (best / run) | wall time | lowest success | mean score | "
        "max input variation / LQR | spectral radius | all bars |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.seed} | {r.timesteps} / {r.run_timesteps} | {r.wall_time_s / 60:.0f} min | "
            f"{_bars_cells(r.verdicts)} |"
        )
    lines += _before_after_lines(results)
    lines += [
        "",
        f"## The shipped agent (seed {shipped.seed}) against LQR",
        "",
        "| case | success | LQR success | score | LQR score | input variation | LQR input "
        "variation | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in v.cases:
        ratio = "" if c.case == v.task else f"{c.input_variation_ratio:.3g}"
        lines.append(
            f"| {c.case} | {c.success:.0%} | {c.lqr_success:.0%} | {c.score:.4g} | "
            f"{c.lqr_score:.4g} | {c.input_variation:.4g} | {c.lqr_input_variation:.4g} | "
            f"{ratio} |"
        )
    lines += [
        "",
        f"- success bar: {_yes(v.succeeds)}",
        f"- input-variation bar: {_yes(v.smooth)} "
        f"(largest ratio {v.max_input_variation_ratio:.3g})",
        f"- tangent loop stable: {_yes(v.stable)} (spectral radius {v.spectral_radius:.4f})",
    ]
    if suite is not None:
        lines.append(
            f"- standard-suite success: {suite['v2']:.0%} (the v0 agent: {suite['v0']:.0%}; "
            f"raised: {_yes(suite['v2'] > suite['v0'])})"
        )
    lines += _across_seeds_lines(results)
    lines += ["", "## Reproduce", "", "```bash", *commands, "```", ""]
    return "\n".join(lines)


def relative_scores(results: Sequence[SeedResult]) -> tuple[FloatArray, FloatArray] | None:
    """Every episode's score over LQR's mean score on its case: a ``(seeds x episodes,
    cases)`` matrix of the agent's training seeds and a ``(episodes, cases)`` one of LQR
    (None when the verdicts carry no episode scores, or LQR's mean on a case is not finite and
    positive). 1 is LQR's mean; lower is better."""
    cases = results[0].verdicts.cases
    if not all(c.scores and c.lqr_scores for r in results for c in r.verdicts.cases):
        return None
    base = np.array([np.mean(c.lqr_scores) for c in cases])
    if not np.all(np.isfinite(base) & (base > 0)):  # LQR lost an episode: no scale
        return None
    agent = np.vstack([np.column_stack([c.scores for c in r.verdicts.cases]) for r in results])
    lqr = np.column_stack([c.lqr_scores for c in cases])
    return agent / base, lqr / base


def _across_seeds_lines(results: Sequence[SeedResult]) -> list[str]:
    """The card's interquartile mean over training seeds and episodes (Agarwal et al. 2021)."""
    matrices = relative_scores(results)
    if matrices is None:
        return []
    agent, lqr = (iqm_interval(m) for m in matrices)
    episodes, n_cases = matrices[1].shape
    return [
        "",
        "## Across training seeds",
        "",
        f"Interquartile mean of the score relative to LQR's mean on each case (1 = LQR, lower is "
        f"better) over {len(results)} training seeds x {episodes} episodes of each of the "
        f"{n_cases} cases, with its 95 % stratified-bootstrap interval (Agarwal et al. 2021, "
        "resampling runs within each case):",
        "",
        f"- this agent's {len(results)} training seeds: **{agent[0]:.3g}** "
        f"[{agent[1]:.3g}, {agent[2]:.3g}]",
        f"- LQR (the same episodes): {lqr[0]:.3g} [{lqr[1]:.3g}, {lqr[2]:.3g}]",
    ]
