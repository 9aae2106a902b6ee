"""Training throughput of PPO and SAC: the native vector env adapter against SB3's DummyVecEnv,
and where SAC's time goes.

Same hyperparameters, same number of envs, same run; prints env-steps/s of each and the ratio
(``--repeats`` round-robin repeats of both, which split the ``--steps-*`` budget between them).
Then SAC's wall time split into the env (``VecEnv.step``), the gradient steps (``SAC.train``)
and the rest (action sampling, replay-buffer writes, SB3's Python loop), for several
``n_envs`` / ``gradient_steps`` / torch-thread settings at the same update-to-data ratio (one
gradient step per env step), each as env-steps/s and as a ratio to the first setting (the
anchor, measured in the same run; the settings' repeats are interleaved round-robin too).
Usage: ``python benchmarks/train_throughput.py [--steps-ppo N] [--steps-sac N] [--n-envs K]
[--breakdown-steps N] [--repeats R] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
import harness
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


def learn_call(model: Any, steps: int) -> Callable[[], float]:
    """A call of ``model.learn(steps)`` (continuing) that returns the env steps it took."""

    def call() -> float:
        before = model.num_timesteps
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return float(model.num_timesteps - before)

    return call


def learner(algo: str, make_env: Callable[[int], Any], n_envs: int, warmup_steps: int) -> Any:
    """A PPO or SAC model on ``make_env(n_envs)``, warmed up (numba cache, torch init)."""
    from stable_baselines3 import PPO, SAC

    kwargs: dict[str, Any] = (
        {"n_steps": 128, "batch_size": min(512, 128 * n_envs), "n_epochs": 5}
        if algo == "ppo"
        else {"learning_starts": 200, "gradient_steps": 1, "batch_size": 256, "train_freq": 1}
    )
    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", make_env(n_envs), seed=0, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=warmup_steps)
    return model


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


class SacSetting:
    """SAC on the native vector env, warmed up past ``learning_starts``, its env steps and
    gradient steps timed: ``train_freq=1`` (one call per vector step) with ``gradient_steps``
    updates per call, so ``gradient_steps / n_envs`` updates per env step.

    Calling it with a number of env steps sets the torch threads and learns them; the
    accumulated ``env.seconds`` and ``train.seconds`` [s] split the time of those calls.
    """

    def __init__(
        self, n_envs: int, gradient_steps: int, threads: int, learning_starts: int, batch_size: int
    ) -> None:
        from stable_baselines3 import SAC

        self.name = f"n_envs {n_envs}, gradient_steps {gradient_steps}, threads {threads}"
        self.threads = threads
        torch.set_num_threads(threads)
        env = native(n_envs)
        self.model = SAC(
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
        self.model.learn(total_timesteps=learning_starts + 4 * n_envs)  # warm-up
        self.env, self.train = _Timed(env.step), _Timed(self.model.train)
        env.step = self.env
        self.model.train = self.train  # type: ignore[method-assign]

    def __call__(self, steps: int) -> float:
        """Learn ``steps`` more env steps with this setting's torch threads; return the count."""
        torch.set_num_threads(self.threads)
        return learn_call(self.model, steps)()


def main(argv: list[str] | None = None) -> int:
    """Measure and print both algorithms on both vector envs, then SAC's time split."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_common_args(p, repeats=3)
    p.add_argument("--steps-ppo", type=int, default=100_000)
    p.add_argument("--steps-sac", type=int, default=3_000)
    p.add_argument("--n-envs", type=int, default=16)
    p.add_argument("--breakdown-steps", type=int, default=2_000)
    p.add_argument("--learning-starts", type=int, default=200)
    p.add_argument("--batch-size", type=int, default=256)
    args = p.parse_args(argv)
    run = harness.Run(
        "armbench training throughput", {k: v for k, v in vars(args).items() if k != "json"}
    )
    run.print_header()
    torch.set_num_threads(1)
    print(f"{ENV_ID}, {args.n_envs} envs, torch threads 1")
    for algo, steps in (("ppo", args.steps_ppo), ("sac", args.steps_sac)):
        per_repeat, warmup = max(steps // args.repeats, 1), min(steps // 10, 2000)
        calls = {
            f"{algo} {kind}": learn_call(learner(algo, make_env, args.n_envs, warmup), per_repeat)
            for kind, make_env in (("native", native), ("DummyVecEnv", dummy))
        }
        fast, slow = run.add(harness.measure(calls, "steps/s", args.repeats, warmup=0)).values()
        print(
            f"{algo}: native vector env {fast.best:,.0f} steps/s, DummyVecEnv {slow.best:,.0f} "
            f"steps/s, ratio {run.ratio(fast.name, slow.name):.2f}x"
        )
    print("\nSAC, one gradient step per env step: where the time goes")
    settings = [
        SacSetting(n_envs, n_envs, threads, args.learning_starts, args.batch_size)
        for n_envs, threads in ((1, 1), (4, 1), (16, 1), (16, 2))
    ]
    per_repeat = max(args.breakdown_steps // args.repeats, 1)
    calls = {s.name: partial(s, per_repeat) for s in settings}
    measured = harness.measure(calls, "steps/s", args.repeats, warmup=0)
    run.add(measured)
    rows = []
    for s, m in zip(settings, measured, strict=True):
        total = sum(m.wall_s)
        shares = [100 * x / total for x in (s.env.seconds, s.train.seconds)]
        rows.append(
            [s.name, f"{m.best:,.0f}", f"{run.ratio(s.name, settings[0].name):.2f}"]
            + [f"{x:.0f} %" for x in (*shares, 100 - sum(shares))]
        )
    header = ["setting", "env-steps/s", "x anchor", "env", "gradient steps", "rest"]
    print(harness.format_table(header, rows))
    torch.set_num_threads(1)
    return run.finish(args.json)


if __name__ == "__main__":
    raise SystemExit(main())
