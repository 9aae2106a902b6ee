"""Train a PPO with plain Stable-Baselines3, import it, and put it on the leaderboard
(docs/guide/own-controller.md).

    python examples/sb3_ppo.py --timesteps 200000 --out ppo-khan

Nothing here is armbench-specific training: ``make_vec_env`` and ``VecNormalize`` as in SB3's
documentation. ``armbench agents import`` (or :func:`armbench.agents.import_agent`) then writes
the pickle-free agent format, checked against ``model.predict``; the evaluator loads that.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import armbench  # noqa: F401  (registers the armbench/ ids)
from armbench.agents import import_agent
from armbench.evaluate import evaluate


def train(timesteps: int, out: Path, seed: int = 0) -> Path:
    """Train, save ``model.zip`` + ``vecnormalize.pkl`` the SB3 way, import; the agent dir."""
    venv = VecNormalize(
        make_vec_env(
            "armbench/KhanTracking-v0", n_envs=4, seed=seed, env_kwargs={"normalize_actions": True}
        )
    )
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, seed=seed, device="cpu")
    model.learn(total_timesteps=timesteps)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    return import_agent(
        out / "model.zip",
        out / "agent",
        trust=True,  # we made these pickles ourselves a moment ago
        vecnormalize=out / "vecnormalize.pkl",
        task="khan-tracking",
        env_kwargs={"normalize_actions": True},
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--out", type=Path, default=Path("ppo-khan"))
    args = parser.parse_args()
    agent = train(args.timesteps, args.out)
    result = evaluate(
        scenarios=["khan-quintic"],
        controllers=[("my-ppo", str(agent)), "lqr"],
        seeds=4,
        out_dir=args.out / "results",
    )
    print(result.report.split("## All tasks pooled")[0])


if __name__ == "__main__":
    main()
