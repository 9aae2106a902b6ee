"""Training throughput of PPO and SAC: the native vector env adapter against SB3's DummyVecEnv,
and where SAC's time goes.

Same hyperparameters, same number of envs, same run; prints env-steps/s of each and the ratio.
Then SAC's wall time split into the env (``VecEnv.step``), the gradient steps (``SAC.train``)
and the rest (action sampling, replay-buffer writes, SB3's Python loop), for several
``n_envs`` / ``gradient_steps`` / torch-thread settings at the same update-to-data ratio (one
gradient step per env step), each as env-steps/s and as a ratio to the first setting (the
anchor, measured in the same run).
Usage: ``python benchmarks/train_throughput.py [--steps-ppo N] [--steps-sac N] [--n-envs K]
[--breakdown-steps N]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import torch

import armbench  # noqa: F401
from armbench.envs.sb3 import ArmSB3VecEnv

ENV_ID = "armbench/KhanTracking-v0"


def native(n_envs: int) -> Any:
    """The native vector env behind SB3's VecEnv API."""
    return ArmSB3VecEnv(n_envs, task="khan-tracking", normalize_actions=True)


def dummy(n_envs: int) -> Any:
    """SB3's DummyVecEnv of single envs (the usual way)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: gym.make(ENV_ID, normalize_actions=True) for _ in range(n_envs)])


def steps_per_second(algo: str, make_env: Callable[[int], Any], n_envs: int, steps: int) -> float:
    """Env steps per second of ``algo.learn(steps)`` (after a short warm-up run)."""
    from stable_baselines3 import PPO, SAC

    kwargs: dict[str, Any] = (
        {"n_steps": 128, "batch_size": min(512, 128 * n_envs), "n_epochs": 5}
        if algo == "ppo"
        else {"learning_starts": 200, "gradient_steps": 1, "batch_size": 256, "train_freq": 1}
    )
    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", make_env(n_envs), seed=0, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=min(steps // 10, 2000))  # warm-up (numba cache, torch init)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


class SacSplit(NamedTuple):
    """Where ``SAC.learn`` spent its time [s] over ``steps`` env steps."""

    setting: str
    steps: int
    total_s: float
    env_s: float
    train_s: float

    @property
    def other_s(self) -> float:
        """Action sampling, replay-buffer writes and SB3's Python loop [s]."""
        return self.total_s - self.env_s - self.train_s


class _Timed:
    """Accumulates the wall time of calls to ``fn`` (a bound method replaced on its instance)."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0


def sac_split(
    n_envs: int,
    gradient_steps: int,
    threads: int,
    steps: int,
    learning_starts: int = 200,
    batch_size: int = 256,
) -> SacSplit:
    """Time SAC on the native vector env: ``train_freq=1`` (one call per vector step) with
    ``gradient_steps`` updates per call, so ``gradient_steps / n_envs`` updates per env step."""
    from stable_baselines3 import SAC

    torch.set_num_threads(threads)
    env = native(n_envs)
    model = SAC(
        "MlpPolicy",
        env,
        seed=0,
        device="cpu",
        verbose=0,
        learning_starts=learning_starts,
        batch_size=batch_size,
        train_freq=1,
        gradient_steps=gradient_steps,
    )
    model.learn(total_timesteps=learning_starts + 4 * n_envs)  # warm-up past learning_starts
    step, train = _Timed(env.step), _Timed(model.train)
    env.step = step
    model.train = train  # type: ignore[method-assign]
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    total = time.perf_counter() - t0
    setting = f"n_envs {n_envs}, gradient_steps {gradient_steps}, threads {threads}"
    return SacSplit(setting, steps, total, step.seconds, train.seconds)


def main(argv: list[str] | None = None) -> int:
    """Measure and print both algorithms on both vector envs."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps-ppo", type=int, default=100_000)
    p.add_argument("--steps-sac", type=int, default=3_000)
    p.add_argument("--n-envs", type=int, default=16)
    p.add_argument("--breakdown-steps", type=int, default=2_000)
    p.add_argument("--learning-starts", type=int, default=200)
    p.add_argument("--batch-size", type=int, default=256)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    print(f"{ENV_ID}, {args.n_envs} envs, torch threads 1")
    for algo, steps in (("ppo", args.steps_ppo), ("sac", args.steps_sac)):
        fast = steps_per_second(algo, native, args.n_envs, steps)
        slow = steps_per_second(algo, dummy, args.n_envs, steps)
        print(
            f"{algo}: native vector env {fast:,.0f} steps/s, DummyVecEnv {slow:,.0f} steps/s, "
            f"ratio {fast / slow:.2f}x"
        )
    print("\nSAC, one gradient step per env step: where the time goes")
    print("| setting | env-steps/s | x anchor | env | gradient steps | rest |")
    print("|---|---:|---:|---:|---:|---:|")
    anchor = None
    for n_envs, threads in ((1, 1), (4, 1), (16, 1), (16, 2)):
        split = sac_split(
            n_envs, n_envs, threads, args.breakdown_steps, args.learning_starts, args.batch_size
        )
        rate = split.steps / split.total_s
        anchor = anchor or rate
        shares = [f"{100 * x / split.total_s:.0f} %" for x in (split.env_s, split.train_s)]
        print(
            f"| {split.setting} | {rate:,.0f} | {rate / anchor:.2f} | {shares[0]} | "
            f"{shares[1]} | {100 * split.other_s / split.total_s:.0f} % |"
        )
    torch.set_num_threads(1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
