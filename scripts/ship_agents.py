"""Evaluate trained runs and copy their best agents into the package with a model card.

v0 agents: ``python scripts/ship_agents.py [--final] RUN_DIR [RUN_DIR ...]``. For each run
(``armbench train`` output): the best evaluated agent (``agent-best/``) and the classical ``lqr``
are evaluated on 20 seeds of the task's nominal scenario, the learning curve is plotted, and
``armbench/agents/pretrained/<algo>-<task>/`` receives the agent files, ``card.md`` and
``curve.png``. Agents below the 90 % bar are shipped only with a card that says so.

v2 agents: ``python scripts/ship_agents.py --v2 [--ship SEED --reason TEXT] [--suite] RUN_DIR
...``, the training seeds of one algorithm and task. Every seed's best evaluated agent is
measured against the shipping bars (:mod:`armbench.evaluate.shipping.verdicts`); the median
seed by mean score ships as ``<algo>-<task>-v2`` (or ``--ship SEED``, with the card stating
``--reason``), with a card that shows every seed; ``--suite`` adds the standard-suite success
of it and of the v0 agent.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import armbench  # noqa: F401
from armbench.agents import load, pretrained_dir
from armbench.agents.artifact import read_agent, write_agent
from armbench.baselines import make
from armbench.evaluate.shipping.cards import (
    SeedResult,
    evaluate_card,
    median_seed,
    model_card,
    model_card_v2,
)
from armbench.evaluate.shipping.verdicts import agent_verdicts


def train_command(cfg: dict[str, Any]) -> str:
    """The ``armbench train`` command that reproduces a run (from its ``config.json``)."""
    c = cfg["config"]
    headline = not str(c["task"]).startswith("armbench/")
    return (
        f"armbench train --algo {c['algo']} --task {c['task']}"
        + (" --reward cost" if headline and c.get("reward") == "cost" else "")
        + (" --no-randomize" if headline and c.get("randomize") is False else "")
        + (f" --action-repeat {c['action_repeat']}" if c.get("action_repeat") else "")
        + (" --action-mode rate" if c.get("action_mode") == "rate" else "")
        + _imitate_flags(c.get("imitation"))
        + f" --seed {c['seed']} --timesteps {cfg['timesteps']} --eval-freq {c['eval_freq']}"
        + (f" --n-envs {c['n_envs']}" if c.get("n_envs") else "")
        + (
            " --env-kwargs " + " ".join(f"{k}={json.dumps(v)}" for k, v in c["env_kwargs"].items())
            if c.get("env_kwargs")
            else ""
        )
        + (f" --conf-file {c['hyperparameters']}" if c.get("hyperparameters") else "")
        + (
            " --hyperparams " + " ".join(f"{k}={json.dumps(v)}" for k, v in c["overrides"].items())
            if c.get("overrides")
            else ""
        )
    )


def _imitate_flags(imitation: dict[str, Any] | None) -> str:
    """``--imitate`` and its options (the non-default ones) of a run's ``imitation`` config."""
    if not imitation:
        return ""
    defaults = {"steps": 200_000, "noise": 0.1, "epochs": 30}
    flags = f" --imitate {imitation['expert']}"
    for key, default in defaults.items():
        if imitation.get(key, default) != default:
            flags += f" --imitate-{key} {imitation[key]}"
    if imitation.get("critic_warmup"):
        flags += f" --critic-warmup {imitation['critic_warmup']}"
    if imitation.get("bc_weight"):
        flags += f" --bc-weight {float(imitation['bc_weight'])!r}"
    return flags


def plot_curve(run: Path, out: Path, title: str) -> None:
    """Mean evaluation return against env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(run / "eval" / "evaluations.npz")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    mean, std = data["results"].mean(axis=1), data["results"].std(axis=1)
    ax.plot(data["timesteps"], mean)
    ax.fill_between(data["timesteps"], mean - std, mean + std, alpha=0.3)
    ax.set(title=title, xlabel="env steps", ylabel="eval return (training reward)", yscale="symlog")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def ship(run: Path, final: bool = False) -> Path:
    """Evaluate and copy one run's best (or, with ``final``, last) agent into the package."""
    cfg = json.loads((run / "config.json").read_text())
    best = run / "agent-best"
    source = best if best.is_dir() and not final else run / "agent"
    meta = json.loads((source / "agent.json").read_text())
    meta["wall_time_s"] = cfg["wall_time_s"]
    meta["run_timesteps"] = cfg["timesteps"]
    env_id = meta["env_id"]
    agent_eval = evaluate_card(load(source, env=gym.make(env_id)), env_id)
    lqr_eval = evaluate_card(make("lqr", gym.make(env_id)), env_id)
    name = f"{meta['algo']}-{meta['task']}"
    dest = pretrained_dir() / name
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("agent.json", "weights.npz", "manifest.json"):
        shutil.copy2(source / f, dest / f)
    command = train_command(cfg)
    (dest / "card.md").write_text(model_card(meta, agent_eval, lqr_eval, command))
    plot_curve(run, dest / "curve.png", f"{name}: evaluation return")
    print(
        f"{name}: success {agent_eval.success_rate:.0%} (lqr {lqr_eval.success_rate:.0%}), "
        f"cost {agent_eval.mean_cost:.4g} (lqr {lqr_eval.mean_cost:.4g}) -> {dest}"
    )
    return dest


def _seed_result(run: Path, candidate: str = "rl") -> tuple[SeedResult, Path, dict[str, Any]]:
    """Measure one seed's run: its best evaluated agent (``agent-best/``, else ``agent/``) and,
    for a run started from a clone, the clone (``agent-bc/``); ``candidate`` says which one
    would ship (``"rl"`` or ``"clone"``)."""
    cfg = json.loads((run / "config.json").read_text())
    best = run / "agent-best" if (run / "agent-best").is_dir() else run / "agent"
    clone_dir = run / "agent-bc"
    if candidate == "clone" and not clone_dir.is_dir():
        raise SystemExit(f"--candidate clone: {run} has no agent-bc/ (it was not --imitate'd)")
    task = str(json.loads((best / "agent.json").read_text())["task"])
    rl = agent_verdicts(lambda env: load(best, env=env), task)
    clone = None
    if clone_dir.is_dir():  # what reinforcement learning started from
        clone = agent_verdicts(lambda env: load(clone_dir, env=env), task)
    source = clone_dir if candidate == "clone" else best
    meta = json.loads((source / "agent.json").read_text())
    result = SeedResult(
        int(cfg["config"]["seed"]),
        int(meta["timesteps"]),
        int(cfg["timesteps"]),
        float(cfg["wall_time_s"]),
        clone if candidate == "clone" and clone is not None else rl,
        clone,
        rl if clone is not None else None,
    )
    return result, source, cfg


def _suite_success(agents: list[str]) -> list[float]:
    """Standard-suite success rate (all episodes of the agent's task) of each agent."""
    from armbench.evaluate import evaluate

    with tempfile.TemporaryDirectory() as out:
        result = evaluate("standard", controllers=agents, out_dir=out, figures=False)
    rates = []
    for agent in agents:
        name = Path(agent).name
        ok = [
            r["value"] for r in result.rows if r["controller"] == name and r["metric"] == "success"
        ]
        rates.append(sum(ok) / len(ok))
    return rates


def ship_v2(
    runs: list[Path], ship: int | None, reason: str | None, suite: bool, candidate: str = "rl"
) -> Path:
    """Measure every seed of one algorithm and task, ship the median (or ``ship``) seed's
    candidate (its best evaluated agent, or with ``candidate="clone"`` its clone)."""
    if candidate == "clone" and not reason:
        raise SystemExit("--candidate clone needs --reason TEXT: the card argues the choice")
    measured = [_seed_result(run, candidate) for run in runs]
    results = [m[0] for m in measured]
    for r in results:
        v = r.verdicts
        print(
            f"seed {r.seed}: mean score {r.mean_score:.4g}, lowest success "
            f"{min(c.success for c in v.cases):.0%}, input variation ratio "
            f"{v.max_input_variation_ratio:.3g}, spectral radius {v.spectral_radius:.4f}"
        )
    if ship is None:
        chosen = median_seed(results)
        why = "The median of the training seeds by mean score (not the best)."
        if reason:  # what the card adds to the rule
            why = f"{why} {reason}"
    else:
        chosen = next(r for r in results if r.seed == ship)
        if not reason:
            raise SystemExit("--ship SEED needs --reason TEXT: the card argues the choice")
        why = reason
    _, source, _ = measured[results.index(chosen)]
    meta, layers = read_agent(source)
    name = f"{meta['algo']}-{meta['task']}-v2"
    dest = pretrained_dir() / name
    if dest.exists():
        shutil.rmtree(dest)
    meta = {**meta, "name": name, "wall_time_s": chosen.wall_time_s}
    meta.setdefault("hyperparameters", measured[results.index(chosen)][2]["hyperparameters"])
    meta["run_timesteps"] = chosen.run_timesteps
    write_agent(dest, {k: v for k, v in meta.items() if k != "layers"}, layers)
    rates = None
    if suite:
        v2, v0 = _suite_success([str(dest), f"{meta['algo']}-{meta['task']}"])
        rates = {"v2": v2, "v0": v0}
    commands = [train_command(m[2]) for m in measured]
    meta = json.loads((dest / "agent.json").read_text())
    card = model_card_v2(meta, results, chosen, commands, why, rates)
    (dest / "card.md").write_text(card)
    plot_curve(runs[results.index(chosen)], dest / "curve.png", f"{name}: evaluation return")
    print(f"{name}: seed {chosen.seed} shipped -> {dest}")
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="training run directories")
    parser.add_argument("--final", action="store_true", help="v0: ship the last agent")
    parser.add_argument("--v2", action="store_true", help="the seeds of one v2 agent")
    parser.add_argument("--ship", type=int, help="v2: ship this seed instead of the median")
    parser.add_argument(
        "--reason",
        help="v2: why --ship's seed ships, or what the card adds to the median rule",
    )
    parser.add_argument("--suite", action="store_true", help="v2: standard-suite success vs v0")
    parser.add_argument(
        "--candidate",
        choices=("rl", "clone"),
        default="rl",
        help="v2: ship each seed's best evaluated agent (rl) or its behaviour clone (clone; "
        "needs --reason)",
    )
    args = parser.parse_args(argv)
    if args.v2:
        ship_v2(args.runs, args.ship, args.reason, args.suite, args.candidate)
        return 0
    for run in args.runs:
        ship(run, final=args.final)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
