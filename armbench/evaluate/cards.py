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
from dataclasses import dataclass
from typing import Any

import numpy as np

from armbench.envs.registration import env_entries
from armbench.envs.tasks import TASKS

#: the tasks with shipped agents (``TaskConfig.agent``)
_HEADLINE_TASKS = tuple(name for name, cfg in TASKS.items() if cfg.agent is not None)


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

    The episodes are the evaluator's (:func:`armbench.evaluate.episodes.simulate`, every seed
    in one batch, true noise-free errors), on the env as registered.
    """
    from armbench.envs.registration import env_entries
    from armbench.envs.tasks import get_task
    from armbench.evaluate.episodes import design_env, episode_success, simulate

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
