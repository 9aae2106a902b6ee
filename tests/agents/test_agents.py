"""Agents: training smoke tests, the safe format, loading errors and configuration errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import AgentFileError, TrainConfig, load, load_hyperparameters, train
from armbench.agents.config import AGENT_TASKS, ALGOS, parse_hyperparameters

TINY = {
    "ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 1},
    "sac": {"learning_starts": 100, "gradient_steps": 1, "batch_size": 64},
    "td3": {"learning_starts": 100, "gradient_steps": 1, "batch_size": 64},
}


def tiny_run(tmp: Path, algo: str, seed: int = 0, task: str = "khan-tracking") -> Path:
    cfg = TrainConfig(
        algo=algo,
        task=task,
        timesteps=512,
        n_envs=4,
        seed=seed,
        out=str(tmp),
        eval_freq=256,
        n_eval_episodes=2,
        overrides=TINY[algo],
    )
    return train(cfg)


@pytest.mark.parametrize("algo", ALGOS)
def test_train_save_load_predict_roundtrip(tmp_path: Path, algo: str) -> None:
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.vec_env import VecNormalize

    run = tiny_run(tmp_path, algo)
    for name in (
        "model.zip",
        "vecnormalize.pkl",
        "config.json",
        "agent/agent.json",
        "agent/weights.npz",
        "agent/manifest.json",
    ):
        assert (run / name).is_file(), name
    assert any((run / "tb").iterdir())  # TensorBoard logs
    assert (run / "agent-best" / "agent.json").is_file()  # the best evaluated agent
    env = gym.make("armbench/KhanTracking-v0", normalize_actions=True)
    agent = load(run, env=env)
    model = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo].load(run / "model.zip", device="cpu")
    vecnorm = VecNormalize.load(str(run / "vecnormalize.pkl"), venv=_dummy_venv())
    obs, _ = env.reset(seed=3)
    batch = np.stack([obs] + [env.step(env.action_space.sample())[0] for _ in range(5)])
    ours, _ = agent.predict(batch)
    sb3, _ = model.predict(vecnorm.normalize_obs(batch), deterministic=True)
    np.testing.assert_allclose(ours, np.clip(sb3, -1, 1), rtol=1e-5, atol=1e-5)
    physical = load(run, env=gym.make("armbench/KhanTracking-v0"))
    np.testing.assert_allclose(physical.predict(batch)[0], ours * 200.0, rtol=1e-5)


def _dummy_venv():  # type: ignore[no-untyped-def]
    from armbench.envs.sb3 import ArmSB3VecEnv

    return ArmSB3VecEnv(1, task="khan-tracking", normalize_actions=True)


def test_same_seed_same_training_curve(tmp_path: Path) -> None:
    a = tiny_run(tmp_path / "a", "ppo", seed=5)
    b = tiny_run(tmp_path / "b", "ppo", seed=5)
    c = tiny_run(tmp_path / "c", "ppo", seed=6)
    wa = np.load(a / "agent" / "weights.npz")
    wb = np.load(b / "agent" / "weights.npz")
    wc = np.load(c / "agent" / "weights.npz")
    for k in wa.files:
        np.testing.assert_array_equal(wa[k], wb[k])
    assert any(not np.array_equal(wa[k], wc[k]) for k in wa.files)
    ea = np.load(a / "eval" / "evaluations.npz")["results"]
    eb = np.load(b / "eval" / "evaluations.npz")["results"]
    np.testing.assert_array_equal(ea, eb)


def test_evaluate_policy_runs_an_agent_and_a_baseline_on_the_same_env(tmp_path: Path) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from armbench.baselines import make

    run = tiny_run(tmp_path, "ppo")
    env = Monitor(gym.make("armbench/KhanTracking-v0", normalize_actions=True))
    for policy in (load(run, env=env), make("lqr", env)):
        env.reset(seed=0)
        mean, _ = evaluate_policy(policy, env, n_eval_episodes=2)  # type: ignore[arg-type]
        # SB3's loop gives the returns of armbench's own loop over the same two episodes
        env.reset(seed=0)
        returns = [_episode_return(env, policy) for _ in range(2)]
        assert mean == pytest.approx(np.mean(returns), rel=1e-6, abs=1e-6)
        assert mean < 0.0  # minus a cost


def _episode_return(env: gym.Env, policy: Any) -> float:
    """Return of one episode (reset without a seed: continuing the env's generator)."""
    obs, _ = env.reset()
    state, start, total = None, np.array([True]), 0.0
    while True:
        action, state = policy.predict(obs[None, :], state, episode_start=start)
        start = np.array([False])
        obs, reward, terminated, truncated, _ = env.step(action[0])
        total += float(reward)
        if terminated or truncated:
            return total


def test_action_repeat_holds_actions(tmp_path: Path) -> None:
    assert AGENT_TASKS["marques-inverted"].action_repeat == 10
    run = tiny_run(tmp_path, "ppo", task="marques-inverted")
    meta = json.loads((run / "agent" / "agent.json").read_text())
    assert meta["action_repeat"] == 10 and meta["train_env_kwargs"]["dt"] == 0.01
    env = gym.make("armbench/MarquesInverted-v0")
    agent = load(run, env=env)
    obs, _ = env.reset(seed=0)
    state, actions = None, []
    for _ in range(25):
        a, state = agent.predict(obs, state)
        actions.append(float(a[0]))
        obs, *_ = env.step(a)
    acts = np.asarray(actions)
    assert np.all(acts[:10] == acts[0]) and np.all(acts[10:20] == acts[10])
    _, s0 = agent.predict(obs, state, episode_start=np.array([True]))
    assert s0[0, 0] == 1  # restarted: decided this step


def test_corrupt_truncated_or_mismatched_agent_files(tmp_path: Path) -> None:
    run = tiny_run(tmp_path, "ppo")
    agent_dir = run / "agent"
    weights = agent_dir / "weights.npz"
    original = weights.read_bytes()
    weights.write_bytes(original[: len(original) // 2])  # truncated
    with pytest.raises(AgentFileError, match=r"SHA-256 does not match"):
        load(run)
    weights.write_bytes(original)
    load(run)  # restored
    meta = agent_dir / "agent.json"
    text = meta.read_text()
    meta.write_text(text.replace('"algo": "ppo"', '"algo": "sac"'))  # tampered
    with pytest.raises(AgentFileError, match=r"agent\.json: SHA-256"):
        load(run)
    meta.write_text(text)
    (agent_dir / "manifest.json").unlink()
    with pytest.raises(AgentFileError, match=r"manifest\.json"):
        load(run)
    with pytest.raises(AgentFileError, match="does not exist"):
        load(tmp_path / "nowhere" / "agent")


def test_agent_refuses_an_env_with_another_observation_layout(tmp_path: Path) -> None:
    run = tiny_run(tmp_path, "ppo")
    with pytest.raises(ValueError, match="was trained on observations"):
        load(run, env=gym.make("armbench/KhanTracking-v0", output_feedback=True))


def test_unknown_names() -> None:
    with pytest.raises(ValueError, match="unknown agent 'sac-khan-trackin'"):
        load("sac-khan-trackin")
    with pytest.raises(ValueError, match=r"unknown algorithm 'dqn'"):
        TrainConfig(algo="dqn", task="khan-tracking")
    with pytest.raises(ValueError, match=r"unknown task 'khan'"):
        TrainConfig(algo="ppo", task="khan")


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ({"n_stepz": 10}, r"unknown hyperparameter 'n_stepz' for ppo \(did you mean 'n_steps'\?\)"),
        ({"n_steps": "many"}, r"'n_steps' must be int, got str"),
        ({"learning_rate": True}, r"'learning_rate' must be float"),
        ({"policy_kwargs": "dict(net_arch=__import__('os'))"}, "is not a literal"),
        ({"policy_kwargs": "os.system('x')"}, "must be a 'dict"),
        ({"normalize": "dict(norm_obs=True"}, "cannot parse"),
        ({"policy": "CnnPolicy"}, "only 'MlpPolicy'"),
    ],
)
def test_bad_hyperparameters(entry: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_hyperparameters("ppo", "armbench/KhanTracking-v0", entry)


def test_yaml_is_read_with_a_safe_loader(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yml"
    bad.write_text("armbench/KhanTracking-v0: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_hyperparameters("ppo", "armbench/KhanTracking-v0", bad)
    with pytest.raises(ValueError, match="has no entry for 'armbench/KhanTrack-v0'"):
        load_hyperparameters("ppo", "armbench/KhanTrack-v0")


@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_hyperparameter_files_are_valid(algo: str) -> None:
    for task in AGENT_TASKS.values():
        hp = load_hyperparameters(algo, task.env_id)
        assert hp.n_timesteps > 0 and hp.normalize_obs


def test_cli_train_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from armbench.cli import main

    code = main(
        [
            "train",
            "--algo",
            "ppo",
            "--task",
            "khan-tracking",
            "--timesteps",
            "256",
            "--n-envs",
            "2",
            "--out",
            str(tmp_path),
            "--eval-freq",
            "128",
            "--no-progress",
            "--hyperparams",
            "n_steps=32",
            "batch_size=64",
            "n_epochs=1",
            "--env-kwargs",
            "randomization=default",
        ]
    )
    assert code == 0
    assert "trained ppo on khan-tracking" in capsys.readouterr().out
    run = tmp_path / "ppo-khan-tracking-seed0"
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["config"]["env_kwargs"] == {"randomization": "default"}
    assert main(["train", "--algo", "dqn", "--task", "khan-tracking"]) == 2
    assert "unknown algorithm 'dqn'" in capsys.readouterr().err
    assert (
        main(["train", "--algo", "ppo", "--task", "khan-tracking", "--hyperparams", "n_stepz=3"])
        == 2
    )
    assert "unknown hyperparameter 'n_stepz'" in capsys.readouterr().err


@pytest.mark.slow
def test_rl_zoo3_trains_on_the_shipped_hyperparameters(zoo_run: Path) -> None:
    """README: ``rl_zoo3 train --gym-packages armbench ... --conf-file .../ppo.yml`` works (the
    training itself is the ``zoo_run`` fixture, shared with the import tests)."""
    assert (zoo_run / "armbench-KhanTracking-v0.zip").is_file()


def test_training_env_reward_and_randomisation() -> None:
    """By default a headline task trains on its -v1 (score) id with domain randomisation; the
    v0 agents' setup is ``reward="cost", randomize=False``."""
    from armbench.agents.training import make_train_env

    v2 = TrainConfig(algo="sac", task="bhadra-upright")
    assert v2.env_id == "armbench/BhadraUpright-v1"
    assert v2.train_env_kwargs["randomization"] == "default"
    v0 = TrainConfig(algo="sac", task="bhadra-upright", reward="cost", randomize=False)
    assert v0.env_id == "armbench/BhadraUpright-v0"
    assert "randomization" not in v0.train_env_kwargs
    # the env is what the config says: the plant differs between episodes only in v2
    plants = {}
    for name, cfg in (("v2", v2), ("v0", v0)):
        native = make_train_env(cfg, 4, seed=1).venv.venv  # VecMonitor -> SB3 adapter -> native
        native.reset(seed=1)
        plants[name] = {tuple(row) for row in native.sim.params}
        assert native.task.reward == ("score" if name == "v2" else "cost")
    assert len(plants["v2"]) == 4 and len(plants["v0"]) == 1
    with pytest.raises(ValueError, match="reward must be 'score' or 'cost'"):
        TrainConfig(algo="sac", task="bhadra-upright", reward="return")  # type: ignore[arg-type]


def test_action_repeat_trains_at_a_multiple_of_the_task_period() -> None:
    """``action_repeat=5`` on khan (10 ms, 2 RK4 substeps, 500 steps): 50 ms decisions with 10
    substeps of 5 ms (the same physics as holding the action for 5 periods), 100 steps."""
    cfg = TrainConfig(algo="ppo", task="khan-tracking", action_repeat=5)
    kw = cfg.train_env_kwargs
    assert (kw["dt"], kw["substeps"], kw["max_episode_steps"]) == (0.05, 10, 100)
    assert cfg.deploy_action_repeat == 5
    # the task's own repeat: its training options unchanged (marques: 10 ms on the 1 ms task)
    marques = TrainConfig(algo="ppo", task="marques-stable", action_repeat=10)
    assert (
        marques.train_env_kwargs == TrainConfig(algo="ppo", task="marques-stable").train_env_kwargs
    )
    assert TrainConfig(algo="ppo", task="khan-tracking").deploy_action_repeat == 1
    with pytest.raises(ValueError, match="action_repeat must be a positive integer"):
        TrainConfig(algo="ppo", task="khan-tracking", action_repeat=0)


def test_reference_scale_widens_the_training_setpoints() -> None:
    """``reference_scale``: the task's random setpoints over a range that many times as wide
    about its centre. marques-inverted at 1.8: within +-1.8 V of the upright output instead of
    +-1 V (covering the 1.5 and 1.7 V document steps); marques-stable at 2.25: +-4.5 V instead
    of +-2 V, seen in the setpoints the training env draws (the hanging arm stays up with a
    zero input, so its episodes run past the first change)."""
    from armbench.agents.training import make_train_env
    from armbench.envs.tasks import get_task

    inverted = get_task("marques-inverted").reference
    centre = 0.5 * (inverted.low + inverted.high)  # type: ignore[attr-defined]
    cfg = TrainConfig(algo="sac", task="marques-inverted", env_kwargs={"reference_scale": 1.8})
    ref = make_train_env(cfg, 1, seed=2).venv.venv.task.reference
    assert (ref.low, ref.high) == pytest.approx((centre - 1.8, centre + 1.8))
    assert ref.first == inverted.first  # type: ignore[attr-defined]
    plain = TrainConfig(algo="sac", task="marques-inverted")
    assert make_train_env(plain, 1, seed=2).venv.venv.task.reference == inverted

    stable = TrainConfig(algo="sac", task="marques-stable", env_kwargs={"reference_scale": 2.25})
    native = make_train_env(stable, 64, seed=2).venv.venv
    assert (native.task.reference.low, native.task.reference.high) == (-4.5, 4.5)
    native.reset(seed=2)
    r1 = list(native.obs_names).index("r1")
    setpoints = [native.step(np.zeros((64, 1)))[0][:, r1] for _ in range(320)]  # 3.2 s
    assert 2.0 < np.abs(np.concatenate(setpoints)).max() <= 4.5
    with pytest.raises(ValueError, match="reference_scale widens"):
        make_train_env(
            TrainConfig(algo="sac", task="khan-tracking", env_kwargs={"reference_scale": 2}), 1, 0
        )
    with pytest.raises(ValueError, match="finite factor > 0"):
        inverted.widened(0.0)  # type: ignore[attr-defined]


@pytest.mark.parametrize("algo", ALGOS)
def test_every_headline_id_has_hyperparameters(algo: str) -> None:
    """Both rewards of every headline task train with every algorithm (-v0 and -v1 entries)."""
    for task in AGENT_TASKS:
        for reward in ("cost", "score"):
            cfg = TrainConfig(algo=algo, task=task, reward=reward)  # type: ignore[arg-type]
            assert load_hyperparameters(algo, cfg.env_id).n_timesteps > 0, (algo, cfg.env_id)


def test_training_leaves_the_callers_torch_threads_unchanged(tmp_path: Path) -> None:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        tiny_run(tmp_path, "ppo")
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
