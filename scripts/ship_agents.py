"""Evaluate trained runs and copy their best agents into the package with a model card.

Usage: ``python scripts/ship_agents.py RUN_DIR [RUN_DIR ...]`` where each RUN_DIR is a training
run (``armbench train`` output). For each run: the best evaluated agent (``agent-best/``) and the
classical ``lqr`` are evaluated on 20 seeds of the task's nominal scenario, the learning curve is
plotted, and ``armbench/agents/pretrained/<algo>-<task>/`` receives the agent files, ``card.md``
and ``curve.png``. Agents below the 90 % bar are shipped only with a card that says so.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import armbench  # noqa: F401
from armbench.agents import load, pretrained_dir
from armbench.baselines import make
from armbench.evaluate.cards import evaluate_card, model_card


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
    c = cfg["config"]
    command = (
        f"armbench train --algo {c['algo']} --task {c['task']} --seed {c['seed']} "
        f"--timesteps {cfg['timesteps']} --eval-freq {c['eval_freq']}"
        + (f" --n-envs {c['n_envs']}" if c.get("n_envs") else "")
        + (
            " --env-kwargs " + " ".join(f"{k}={json.dumps(v)}" for k, v in c["env_kwargs"].items())
            if c.get("env_kwargs")
            else ""
        )
    )
    (dest / "card.md").write_text(model_card(meta, agent_eval, lqr_eval, command))
    plot_curve(run, dest / "curve.png", f"{name}: evaluation return")
    print(
        f"{name}: success {agent_eval.success_rate:.0%} (lqr {lqr_eval.success_rate:.0%}), "
        f"cost {agent_eval.mean_cost:.4g} (lqr {lqr_eval.mean_cost:.4g}) -> {dest}"
    )
    return dest


if __name__ == "__main__":
    use_final = "--final" in sys.argv[1:]  # ship the last agent instead of the best evaluated
    for arg in sys.argv[1:]:
        if arg != "--final":
            ship(Path(arg), final=use_final)
