"""Behaviour cloning of a controller before RL (``armbench train --imitate``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import TrainConfig, load, train
from armbench.agents.imitation import Imitation, discounted_returns, expert_labels
from armbench.baselines import make
from armbench.evaluate.shipping.verdicts import agent_verdicts


def test_labels_are_the_normalised_input_or_the_rate_that_reaches_it() -> None:
    u = np.array([[100.0, -300.0]])  # N m; limits 200 N m
    u_max = np.array([200.0, 200.0])
    np.testing.assert_allclose(expert_labels(u, u_max, None, None), [[0.5, -1.0]])
    # rate steps 0.1 and 0.5 of u_max per decision, previous inputs 0.45 and -0.2 of u_max:
    # (0.5 - 0.45) / 0.1 = 0.5; (-1 - (-0.2)) / 0.5 = -1.6, clipped at the slew limit -1
    prev = np.array([[0.45, -0.2]])
    np.testing.assert_allclose(expert_labels(u, u_max, prev, np.array([0.1, 0.5])), [[0.5, -1.0]])


def test_discounted_returns_stop_at_each_episode_end() -> None:
    rewards = np.ones((4, 2))
    dones = np.zeros((4, 2), dtype=bool)
    dones[1, 0] = True  # env 0: an episode of steps 0-1, then one that does not end
    dones[3, 1] = True  # env 1: one episode of four steps
    out = discounted_returns(rewards, dones, gamma=0.5)
    np.testing.assert_allclose(out[:, 0], [1.5, 1.0, np.nan, np.nan])
    np.testing.assert_allclose(out[:, 1], [1.875, 1.75, 1.5, 1.0])


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("steps", 0, "positive"),
        ("noise", -0.1, r"\[0, 1\]"),
        ("expert", "", "name"),
        ("bc_weight", -0.4, ">= 0"),
        ("bc_weight", float("nan"), "finite"),
    ],
)
def test_a_bad_imitation_option_names_itself(field: str, value: object, match: str) -> None:
    kwargs: dict[str, object] = {"expert": "lqr", field: value}
    with pytest.raises(ValueError, match=match):
        Imitation(**kwargs)  # type: ignore[arg-type]


def test_imitation_needs_the_expert(tmp_path: Path) -> None:
    cfg = TrainConfig(
        algo="ppo", task="khan-tracking", imitation=Imitation("lqr"), out=str(tmp_path)
    )
    with pytest.raises(ValueError, match="pass expert="):
        train(cfg)


def test_a_rate_clone_of_lqr_matches_lqr_on_its_task(tmp_path: Path) -> None:
    """The clone alone (no RL step) meets the shipping bars the way LQR does: every episode
    succeeds, its score and input variation are LQR's within a few percent, and its tangent
    loop is stable. An untrained agent (or a label of the wrong sign) fails all three."""
    cfg = TrainConfig(
        algo="ppo",
        task="khan-tracking",
        action_mode="rate",
        timesteps=1,
        eval_freq=10**9,
        n_envs=16,
        imitation=Imitation("lqr", steps=40_000, noise=0.1, epochs=20),
        out=str(tmp_path),
    )
    run = train(cfg, expert=lambda env: make("lqr", env))
    v = agent_verdicts(lambda env: load(run / "agent-bc", env=env), "khan-tracking", seeds=[0, 1])
    assert v.passes, v
    for case in v.cases:
        assert case.score == pytest.approx(case.lqr_score, rel=0.05)
        assert case.input_variation_ratio == pytest.approx(1.0, abs=0.1)


def test_cli_clones_then_trains_and_the_clone_is_the_first_evaluation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from armbench.cli import main

    def cli(*extra: str) -> int:
        return main(
            ["train", "--algo", "ppo", "--task", "khan-tracking", "--timesteps", "256",
             "--n-envs", "2", "--out", str(tmp_path), "--eval-freq", "128", "--no-progress",
             "--hyperparams", "n_steps=32", "batch_size=64", "n_epochs=1",
             "--imitate-steps", "256", "--imitate-epochs", "2", *extra]
        )  # fmt: skip

    assert cli("--imitate", "lqr") == 0
    run = tmp_path / "ppo-khan-tracking-seed0"
    record = json.loads((run / "imitation.json").read_text())
    assert record["expert"] == "lqr" and record["samples"] == 256 and record["epochs"] == 2
    assert record["action_rmse"] < record["initial_action_rmse"]
    assert (run / "agent-bc" / "agent.json").is_file()
    evaluations = np.load(run / "eval" / "evaluations.npz")["timesteps"].tolist()
    assert evaluations == [0, 128, 256]  # the clone, then RL's evaluations
    for agent in ("agent-bc", "agent-best", "agent"):  # every agent file says where it started
        meta = json.loads((run / agent / "agent.json").read_text())
        assert meta["imitation"]["expert"] == "lqr", agent
    # a run shorter than its evaluation period still records its clone's evaluation
    assert cli("--imitate", "lqr", "--seed", "2", "--timesteps", "64", "--eval-freq", "1000") == 0
    short = np.load(tmp_path / "ppo-khan-tracking-seed2" / "eval" / "evaluations.npz")
    assert short["timesteps"].tolist() == [0] and short["results"].shape[0] == 1
    capsys.readouterr()
    assert cli("--imitate", "lqq", "--seed", "1") == 2
    assert "lqr" in capsys.readouterr().err  # the unknown controller, with a suggestion


def test_an_off_policy_clone_starts_with_the_demonstrations_in_its_replay_buffer() -> None:
    """Every demonstrated step is in SAC's buffer as SB3 stores its own: unnormalised
    observations, the next observation of a step within an episode is the one after it, and
    of an episode's last step its terminal observation (not the next episode's first)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.agents.imitation import ActionLayout, clone
    from armbench.agents.training import make_train_env
    from armbench.envs.arm_env import design_env

    cfg = TrainConfig(
        algo="sac", task="khan-tracking", action_mode="rate", env_kwargs={"max_episode_steps": 20}
    )
    venv = VecNormalize(make_train_env(cfg, 2, 0))
    model = SAC("MlpPolicy", venv, buffer_size=1000, seed=0, device="cpu")
    native = venv.venv.venv.venv.venv  # VecNormalize > monitor > rate > SB3 adapter > native
    expert = make("lqr", design_env(native.task.replace(randomization=None)))
    imitation = Imitation("lqr", steps=100, epochs=1)
    layout = ActionLayout(len(native.obs_names), native.sim.umax, np.array([0.1, 0.1]))
    report, demos = clone(model, venv, expert, layout, imitation, 0.99, 0)
    assert demos.obs.shape == (100, len(native.obs_names) + 2) and demos.actions.shape == (100, 2)
    buf = model.replay_buffer
    assert report.samples == 100 and buf.size() == 50 and report.episodes == 4
    obs, nxt, done = buf.observations[:50], buf.next_observations[:50], buf.dones[:50]
    assert np.all(np.abs(obs[:, :, -2:]) <= 1.0)  # the previous input, unnormalised
    within = done[:-1] == 0
    np.testing.assert_array_equal(nxt[:-1][within], obs[1:][within])
    ends = np.argwhere(done[:-1] == 1)
    assert len(ends) == 4  # steps 19 and 39 of both envs
    for t, e in ends:
        assert not np.allclose(nxt[t, e], obs[t + 1, e])  # the terminal observation
        np.testing.assert_allclose(nxt[t, e, -2:], nxt[t - 1, e, -2:], atol=0.11)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_critic_warmup_freezes_the_actor_then_releases_it(algo: str) -> None:
    """During the warm-up only the critic (PPO: the value network) learns: the actor's weights
    stay bit-identical while the critic's move; after it the actor learns again."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.agents.imitation import actor_parameters, critic_warmup_callback
    from armbench.agents.training import make_train_env

    venv = VecNormalize(make_train_env(TrainConfig(algo=algo, task="khan-tracking"), 2, 0))
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0)
        critic = list(model.policy.mlp_extractor.value_net.parameters())
    else:
        model = SAC("MlpPolicy", venv, learning_starts=0, batch_size=32, seed=0)
        critic = list(model.critic.parameters())

    def snapshot(params: list[torch.nn.Parameter]) -> list[torch.Tensor]:
        return [p.detach().clone() for p in params]

    actor0, critic0 = snapshot(actor_parameters(model)), snapshot(critic)
    model.learn(128, callback=critic_warmup_callback(10**6))
    actor1, critic1 = snapshot(actor_parameters(model)), snapshot(critic)
    assert all(torch.equal(a, b) for a, b in zip(actor0, actor1, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, critic1, strict=True))
    # frozen at the start of this segment (128 < 200 steps), released during it at 200
    model.learn(256, callback=critic_warmup_callback(200), reset_num_timesteps=False)
    actor2 = snapshot(actor_parameters(model))
    assert not all(torch.equal(a, b) for a, b in zip(actor1, actor2, strict=True))


def test_every_evaluation_runs_the_same_episodes(tmp_path: Path) -> None:
    """A policy that does not change gets the same evaluation return every time (the eval
    env is reseeded before each evaluation: the best agent is chosen on fixed episodes)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.agents.training import fixed_episodes_eval_class, make_train_env

    cfg = TrainConfig(algo="ppo", task="khan-tracking", env_kwargs={"max_episode_steps": 30})
    venv = VecNormalize(make_train_env(cfg, 2, 0), norm_obs=False, norm_reward=False)
    evals = VecNormalize(make_train_env(cfg, 2, 1), norm_obs=False, norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, learning_rate=0.0, seed=0)
    callback = fixed_episodes_eval_class()(
        7, evals, n_eval_episodes=4, eval_freq=16, log_path=str(tmp_path), verbose=0
    )
    model.learn(96, callback=callback)
    returns = np.mean(callback.evaluations_results, axis=1)
    assert len(returns) == 3 and np.ptp(returns) == 0.0, returns


def test_a_resumed_clone_keeps_the_clone_as_best_and_a_fresh_run_over_it_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Resuming a cloned run whose best evaluation is the clone (step 0) restores the clone
    as ``agent-best/`` (no checkpoint exists at step 0); a fresh run into the directory of a
    cloned run is refused (its clone record would go into the new run's agent files); an
    imitation option without ``--imitate`` is an error."""
    import json

    from armbench.cli import main

    def cli(timesteps: int, *extra: str) -> int:
        return main(
            ["train", "--algo", "ppo", "--task", "khan-tracking", "--timesteps", str(timesteps),
             "--n-envs", "2", "--out", str(tmp_path), "--eval-freq", "128", "--no-progress",
             "--hyperparams", "n_steps=32", "batch_size=64", "n_epochs=1", "learning_rate=0.1",
             "--imitate", "lqr", "--imitate-steps", "1024", "--imitate-epochs", "20", *extra]
        )  # fmt: skip

    assert cli(256) == 0  # lr 0.1 wrecks the clone: RL's evaluations are worse than step 0's
    run = tmp_path / "ppo-khan-tracking-seed0"
    history = np.load(run / "eval" / "evaluations.npz")
    assert int(np.argmax(history["results"].mean(axis=1))) == 0, history["results"].mean(axis=1)
    # the cut-off segment exported something else as best; resuming must put the clone back
    from armbench.agents.artifact import read_agent, write_agent

    best_meta, layers = read_agent(run / "agent-best")
    write_agent(run / "agent-best", {**best_meta, "timesteps": 256}, layers)
    assert cli(384, "--resume") == 0
    restored = json.loads((run / "agent-best" / "agent.json").read_text())
    assert restored["timesteps"] == 0 and restored["imitation"]["expert"] == "lqr"
    bc_layers = read_agent(run / "agent-bc")[1]
    for a, b in zip(read_agent(run / "agent-best")[1], bc_layers, strict=True):
        np.testing.assert_array_equal(a.w, b.w)  # the clone's weights, bit for bit
        np.testing.assert_array_equal(a.b, b.b)
    capsys.readouterr()
    import shutil

    shutil.rmtree(run / "checkpoints")
    assert cli(256) == 2  # a fresh run over the clone's files
    assert "holds the clone of an earlier run" in capsys.readouterr().err
    assert main(["train", "--algo", "ppo", "--task", "khan-tracking", "--critic-warmup", "5"]) == 2
    assert "--critic-warmup need(s) --imitate CONTROLLER" in capsys.readouterr().err


def _small_sac() -> Any:
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.agents.training import make_train_env

    venv = VecNormalize(make_train_env(TrainConfig(algo="sac", task="khan-tracking"), 2, 0))
    return SAC("MlpPolicy", venv, learning_starts=0, batch_size=32, seed=0, device="cpu")


def test_the_bc_term_adds_its_gradient_to_each_actor_step() -> None:
    """TD3+BC's term: the actor's step gets the gradient of ``w mean|Q| mean((pi(s) - a)^2)``
    over a seeded batch of demonstrations (``mean|Q|`` held constant), on top of the loss
    SB3 backpropagated; nothing while the actor is frozen; the optimiser stays SB3's (its
    parameters save and load); PPO is refused."""
    import torch

    from armbench.agents.imitation import Demonstrations, regularize_actor

    model = _small_sac()
    params = list(model.actor.parameters())
    optimizer = model.actor.optimizer
    rng = np.random.default_rng(0)
    n, d = 50, model.observation_space.shape[0]
    demos = Demonstrations(rng.normal(size=(n, d)), rng.uniform(-1, 1, (n, 2)), np.zeros(n))
    term = regularize_actor(model, demos, lambda o: o, 0.7, 16, seed=3)
    assert model.actor.optimizer is optimizer  # SB3's own Adam, with a step pre-hook
    seen: list[list[Any]] = []  # the gradients the step uses (hooks run in their order)
    optimizer.register_step_pre_hook(
        lambda opt, a, k: seen.append([None if p.grad is None else p.grad.clone() for p in params])
    )
    obs0 = torch.as_tensor(demos.obs[:4], dtype=torch.float32)
    # by hand first (the step moves the weights): the same batch (the term's generator,
    # seeded 3) and autograd of the formula
    idx = torch.randint(n, (16,), generator=torch.Generator().manual_seed(3))
    obs = torch.as_tensor(demos.obs[idx.numpy()], dtype=torch.float32)
    target = torch.as_tensor(demos.actions, dtype=torch.float32)[idx]
    act = model.actor(obs, deterministic=True)
    q = torch.cat(model.critic(obs, act), dim=1).min(dim=1).values.abs().mean().detach()
    expected = model.actor(obs0, deterministic=True).sum() + 0.7 * q * ((act - target) ** 2).mean()
    grads = torch.autograd.grad(expected, params, allow_unused=True)  # log-std: unused
    assert sum(g is not None for g in grads) >= 6
    optimizer.zero_grad()
    model.actor(obs0, deterministic=True).sum().backward()  # SB3's actor loss, a stand-in
    optimizer.step()
    for got, want in zip(seen[0], grads, strict=True):
        if want is None:
            assert got is None
        else:
            torch.testing.assert_close(got, want)
    model.set_parameters(model.get_parameters())  # saving and loading see a plain Adam
    for p in params:  # a critic warm-up: the term is not added
        p.requires_grad_(False)
    optimizer.zero_grad()
    optimizer.step()
    assert all(g is None for g in seen[1])
    term.handle.remove()
    with pytest.raises(ValueError, match="SAC and TD3, not to PPO"):
        TrainConfig(algo="ppo", task="khan-tracking", imitation=Imitation("lqr", bc_weight=0.4))
    with pytest.raises(ValueError, match="finite number"):
        Imitation("lqr", bc_weight=True)  # type: ignore[arg-type]
    assert Imitation("lqr", bc_weight=np.float32(0.5)).bc_weight == 0.5


def test_the_bc_term_keeps_sac_near_its_clone() -> None:
    """A fast-learning SAC (lr 3e-3) drifts away from its clone's actions; with a strong
    behaviour-cloning term the same run stays several times closer to them."""
    import torch

    from armbench.agents.imitation import ActionLayout, clone, regularize_actor
    from armbench.envs.arm_env import design_env

    def drift(weight: float) -> float:
        model = _small_sac()
        venv = model.get_env()
        native = venv.venv.venv.venv  # VecNormalize > monitor > SB3 adapter > native
        expert = make("lqr", design_env(native.task.replace(randomization=None)))
        layout = ActionLayout(len(native.obs_names), native.sim.umax, None)
        _, demos = clone(
            model, venv, expert, layout, Imitation("lqr", steps=400, epochs=20), 0.99, 0
        )
        for group in model.actor.optimizer.param_groups:
            group["lr"] = 3e-3
        model.lr_schedule = lambda _: 3e-3
        if weight:
            regularize_actor(model, demos, venv.normalize_obs, weight, 64, seed=0)
        model.learn(300)
        obs = torch.as_tensor(venv.normalize_obs(demos.obs), dtype=torch.float32)
        with torch.no_grad():
            act = model.actor(obs, deterministic=True).numpy()
        return float(np.sqrt(np.mean((act - demos.actions) ** 2)))

    free, held = drift(0.0), drift(50.0)
    assert held < 0.5 * free, (held, free)


def test_a_resumed_run_keeps_its_bc_term_on_its_own_demonstrations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--bc-weight``: the run keeps its demonstrations; a resumed run installs the term on
    them again, and cannot resume without them; the option needs ``--imitate``."""
    from armbench.agents import training
    from armbench.cli import main

    def cli(timesteps: int, *extra: str) -> int:
        return main(
            ["train", "--algo", "sac", "--task", "khan-tracking", "--timesteps", str(timesteps),
             "--n-envs", "2", "--out", str(tmp_path), "--eval-freq", "64", "--no-progress",
             "--hyperparams", "batch_size=32", "buffer_size=2000",
             "--imitate", "lqr", "--imitate-steps", "128", "--imitate-epochs", "2",
             "--bc-weight", "0.4", *extra]
        )  # fmt: skip

    installed: list[float] = []
    real = training.regularize_actor

    def spy(model: Any, demos: Any, *args: Any, **kwargs: Any) -> Any:
        installed.append(float(demos.obs.shape[0]))
        return real(model, demos, *args, **kwargs)

    monkeypatch.setattr(training, "regularize_actor", spy)
    assert cli(64) == 0
    run = tmp_path / "sac-khan-tracking-seed0"
    with np.load(run / "demonstrations.npz") as data:
        assert data["obs"].shape[0] == 128 and data["actions"].shape == (128, 2)
    assert cli(128, "--resume") == 0
    assert installed == [128.0, 128.0]  # fresh, then resumed: the same demonstrations
    (run / "demonstrations.npz").unlink()
    capsys.readouterr()
    assert cli(192, "--resume") == 2
    assert "demonstrations.npz is missing" in capsys.readouterr().err
    assert main(["train", "--algo", "sac", "--task", "khan-tracking", "--bc-weight", "1"]) == 2
    assert "--bc-weight need(s) --imitate CONTROLLER" in capsys.readouterr().err
