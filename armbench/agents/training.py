"""Training with Stable-Baselines3 on the native vector env, and export to the safe format."""

from __future__ import annotations

import dataclasses
import io
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from armbench.agents.artifact import RATE_INPUT_PREFIX, read_agent, write_agent
from armbench.agents.checkpoints import (
    Checkpoint,
    best_evaluated_steps,
    check_resumable,
    checkpoint,
    checkpoint_callback_class,
    complete_checkpoints,
    holds_a_run,
    restore_evaluations,
    run_identity,
    write_run_config,
)
from armbench.agents.config import TrainConfig, load_hyperparameters, parse_hyperparameters
from armbench.agents.imitation import (
    ActionLayout,
    CloneReport,
    Demonstrations,
    Imitation,
    clone,
    critic_warmup_callback,
    regularize_actor,
)
from armbench.agents.importing import actor_layers, obs_normalization
from armbench.agents.rate import RateAction, rate_vec_env_class
from armbench.agents.residual import (
    BaseFactory,
    mask_actor_inputs,
    residual_vec_env_class,
    zero_output_layer,
)
from armbench.files import DirectoryLock, write_atomic


def _algo_class(algo: str) -> Any:
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]


def make_train_env(
    config: TrainConfig, n_envs: int, seed: int, base: BaseFactory | None = None
) -> Any:
    """The native vector env behind SB3's ``VecEnv`` API, with monitor statistics (for a
    residual agent, inside its :func:`~armbench.agents.residual.residual_vec_env_class`
    wrapper around the controller ``base`` builds on the nominal plant)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from armbench.envs.sb3 import ArmSB3VecEnv
    from armbench.envs.tasks import get_task

    kwargs = config.train_env_kwargs
    import gymnasium as gym

    spec = gym.spec(config.env_id)
    base_task = spec.kwargs.get("task")
    steps = kwargs.pop("max_episode_steps", spec.max_episode_steps)
    widen = kwargs.pop("reference_scale", None)
    # the id's own task options (the -v1 ids' reward="score") under the training kwargs
    id_options = {k: v for k, v in spec.kwargs.items() if k != "task"}
    cfg = get_task(base_task, **{**id_options, **kwargs}) if base_task else None
    if widen is not None:
        cfg = _widened(cfg, widen, config.env_id)
    venv = ArmSB3VecEnv(
        n_envs, task=cfg, normalize_actions=True, max_episode_steps=steps, **({} if cfg else kwargs)
    )
    venv.seed(seed)
    if config.action_mode == "rate":
        return VecMonitor(rate_vec_env_class()(venv, _rate_action(venv)))
    if config.residual is not None:
        from armbench.envs.arm_env import design_env

        if base is None or cfg is None:
            raise ValueError(_NO_BASE.format(name=config.residual.base))
        nominal = design_env(cfg.replace(randomization=None), normalize_actions=True)
        wrapper = residual_vec_env_class()(
            venv,
            base(nominal),
            config.residual.fraction,
            max_delay_steps=config.residual.max_delay_steps,
            seed=seed,
            correction_penalty=config.residual.correction_penalty,
            reward_floor=config.residual.reward_floor,
        )
        return VecMonitor(wrapper)
    return VecMonitor(venv)


_NO_BASE = (
    "TrainConfig.residual adds a correction to {name!r}: pass base= (a function env -> "
    "policy, e.g. lambda env: armbench.baselines.make({name!r}, env)); armbench train "
    "--residual builds it"
)


def _plain(value: Any) -> Any:
    """JSON for the dataclasses of an env option (a ``Randomization``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _rate_action(venv: Any) -> RateAction:
    """The rate action on ``venv``'s task: its score's slew rate, limits and period."""
    native = _native(venv)
    task = native.task
    return RateAction.for_task(task.score_scales().rate, native.sim.umax, float(task.dt))


def _native(vec: Any) -> Any:
    """The native vector env under SB3 wrappers (VecNormalize, VecMonitor, the rate action,
    the SB3 adapter)."""
    from armbench.envs.vector import ArmVectorEnv

    while not isinstance(vec, ArmVectorEnv):
        vec = vec.venv
    return vec


def _widened(cfg: Any, factor: Any, env_id: str) -> Any:
    """The training option ``reference_scale``: the task's random setpoints over a range
    ``factor`` times as wide about its centre (e.g. to cover a plant's document moves)."""
    from armbench.envs.signals import MultiStep

    if cfg is None or not isinstance(cfg.reference, MultiStep):
        raise ValueError(
            f"the training option reference_scale widens a task's random setpoints (MultiStep); "
            f"{env_id} has {'no task' if cfg is None else type(cfg.reference).__name__}"
        )
    return cfg.replace(reference=cfg.reference.widened(factor))


def export_model(
    model: Any, vecnorm: Any, config: TrainConfig, out: Path, extra: dict[str, Any]
) -> Path:
    """Write the trained actor and frozen observation statistics in the safe format (with the
    run's :func:`_imitation_record`).

    The actor is exported as :func:`armbench.agents.importing.actor_layers` does for imported
    models: a model acting in a box other than ``[-1, 1]`` gets its box mapped onto the
    actuator limits (no silent rescaling).
    """
    layers, squash = actor_layers(model)
    vec = _native(vecnorm)
    rate = {}
    obs_names = list(vec.obs_names)
    if config.action_mode == "rate":
        n = len(vec.sim.umax)
        obs_names += [f"{RATE_INPUT_PREFIX}{j + 1}" for j in range(n)]
        rate = {"action_mode": "rate", "rate_step": _rate_action(vec).step.tolist()}
    meta = {
        "name": extra.pop("name"),
        "algo": config.algo,
        "task": config.task,
        "env_id": config.env_id,
        "train_env_kwargs": json.loads(json.dumps(config.train_env_kwargs, default=_plain)),
        "action_repeat": config.deploy_action_repeat,
        "obs_names": obs_names,
        "u_max": vec.sim.umax.tolist(),
        "squash": squash,
        "obs_normalization": obs_normalization(vecnorm),
        **rate,
        **({"residual": config.residual.record()} if config.residual is not None else {}),
        **_imitation_record(out.parent),
        **extra,
    }
    return write_agent(out, meta, layers)


def _imitation_record(run: Path) -> dict[str, Any]:
    """``{"imitation": ...}``: the clone the run started from (its ``imitation.json``), kept in
    every agent file the run exports; empty for a run that started from random weights."""
    record = run / "imitation.json"
    return {"imitation": json.loads(record.read_text())} if record.is_file() else {}


def fixed_episodes_eval_class() -> Any:
    from stable_baselines3.common.callbacks import EvalCallback

    class FixedEpisodesEval(EvalCallback):
        """SB3's ``EvalCallback`` on the same episodes at every evaluation (the eval env is
        reseeded with ``eval_seed`` before each), so that the best evaluated agent is chosen on
        a fixed set of plants and references, not on each evaluation's fresh draw."""

        def __init__(self, eval_seed: int, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.eval_seed = eval_seed

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(self.eval_seed)
            return bool(super()._on_step())

    return FixedEpisodesEval


def _export_best_class() -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class ExportBest(BaseCallback):
        """Export the agent (with the normalisation statistics of that moment) at each new best
        evaluation, so that the shipped agent is the best evaluated one, not the last."""

        def __init__(
            self, vecnorm: Any, config: TrainConfig, out: Path, meta: dict[str, Any]
        ) -> None:
            super().__init__()
            self.vecnorm, self.config, self.out, self.meta = vecnorm, config, out, meta

        def _on_step(self) -> bool:
            extra = {
                "name": agent_name(self.config),
                "timesteps": int(self.model.num_timesteps),
                "seed": self.config.seed,
                "best_mean_reward": float(getattr(self.parent, "best_mean_reward", 0.0)),
                **self.meta,
            }
            export_model(self.model, self.vecnorm, self.config, self.out, extra)
            return True

    return ExportBest


def train(
    config: TrainConfig,
    expert: Callable[[Any], Any] | None = None,
    base: BaseFactory | None = None,
) -> Path:
    """Train an agent; returns the run directory (SB3 files, the safe agent, logs, config).

    With ``config.imitation``, ``expert(env)`` builds the controller to clone (any policy with
    SB3's ``predict``) on a single env of the training task (nominal plant, physical actions);
    the clone is written to ``agent-bc/`` and its fit to ``imitation.json`` before RL starts.

    The run directory holds ``model.zip`` + ``vecnormalize.pkl`` (SB3's files),
    ``agent/`` (the safe format :func:`armbench.agents.load` reads; ``agent-best/`` is the best
    evaluated one), ``config.json`` (the resolved configuration and hyperparameters),
    ``run-config.json`` (what a resumed run must share), TensorBoard logs, evaluations and
    the checkpoints of :mod:`armbench.agents.checkpoints`; ``config.resume`` continues the
    last complete checkpoint. Torch runs on one thread meanwhile (reproducible curves on
    CPU); the caller's thread count is restored afterwards, whatever happens.

    Raises
    ------
    FileNotFoundError
        ``resume`` without a run directory or a complete checkpoint to continue.
    FileExistsError
        A fresh run (no ``resume``) into a run directory that holds an earlier run.
    ValueError
        ``resume`` with options other than the run's; ``config.imitation`` without ``expert``.
    DirectoryBusyError
        Another armbench command (a second ``train`` of the same run) holds the run directory.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _train_run(config, expert, base)
    finally:
        torch.set_num_threads(threads)


def _train_run(
    config: TrainConfig,
    expert: Callable[[Any], Any] | None = None,
    base: BaseFactory | None = None,
) -> Path:
    """:func:`train`'s work, on one torch thread."""

    _check_expert(config, expert)
    if config.residual is not None and base is None:
        raise ValueError(_NO_BASE.format(name=config.residual.base))
    env_id = config.env_id
    hp = load_hyperparameters(config.algo, env_id, config.hyperparameters)
    if config.overrides:
        merged = {**_yaml_entry(config), **config.overrides}
        hp = parse_hyperparameters(config.algo, env_id, merged, source="overrides")
    n_envs = config.n_envs or hp.n_envs
    timesteps = config.timesteps or hp.n_timesteps
    run = run_directory(config)
    with DirectoryLock(run, what="--out or --seed"):  # from the first check to the last file
        return _train_in(run, config, expert, hp, n_envs, timesteps, base)


def _train_in(
    run: Path,
    config: TrainConfig,
    expert: Callable[[Any], Any] | None,
    hp: Any,
    n_envs: int,
    timesteps: int,
    base: BaseFactory | None = None,
) -> Path:
    """:func:`train` into the locked run directory ``run``."""
    from stable_baselines3.common.vec_env import VecNormalize

    algo_cls = _algo_class(config.algo)
    off_policy = config.algo in ("sac", "td3")
    identity = run_identity(
        {**dataclasses.asdict(config), "n_envs": n_envs}, dataclasses.asdict(hp)
    )
    resumed = _checkpoint_to_resume(run, config, identity, off_policy)
    start_steps = resumed.steps if resumed else 0
    # a resumed run's envs and torch: fresh streams, seeded by (seed, steps)
    seed = _segment_seed(config.seed, start_steps)
    train_env = make_train_env(config, n_envs, seed, base)
    if resumed:
        venv = VecNormalize.load(str(resumed.vecnormalize), train_env)
    else:
        venv = VecNormalize(
            train_env,
            norm_obs=hp.normalize_obs,
            norm_reward=hp.normalize_reward,
            gamma=hp.algo_kwargs.get("gamma", 0.99),
        )
    eval_env = VecNormalize(
        make_train_env(config, min(8, config.n_eval_episodes), config.seed + 10_000, base),
        training=False,
        norm_obs=hp.normalize_obs,
        norm_reward=False,
    )
    if resumed:
        model = algo_cls.load(
            resumed.model, env=venv, device="cpu", tensorboard_log=str(run / "tb")
        )
        model.set_random_seed(seed)
        if resumed.replay_buffer is not None:
            model.load_replay_buffer(resumed.replay_buffer)
    else:
        model = _new_model(algo_cls, venv, hp, config.seed, run)
        if config.residual is not None:  # the run starts as its base
            zero_output_layer(model)
    _mask_residual_inputs(model, venv, config)
    run.mkdir(parents=True, exist_ok=True)
    cloned = _imitation_start(model, venv, config, expert, hp, seed, run, resumed is not None)
    freq = max(1, config.eval_freq // n_envs)
    best = _export_best_class()(
        venv, config, run / "agent-best", {"hyperparameters": dataclasses.asdict(hp)}
    )
    evaluation = fixed_episodes_eval_class()(
        config.seed + 10_000,
        eval_env,
        n_eval_episodes=config.n_eval_episodes,
        eval_freq=freq,
        log_path=str(run / "eval"),
        deterministic=True,
        verbose=0,
        callback_on_new_best=best,
    )
    if resumed:
        restore_evaluations(evaluation, resumed)
        _restore_best(run, resumed, train_env, config, hp, algo_cls)
    if cloned or (config.residual is not None and resumed is None):
        # a clone, or a residual agent at step 0 (its base): RL must beat it to replace it
        _evaluate_clone(evaluation, model, venv, eval_env, config, hp, run)
    warmup = config.imitation.critic_warmup if config.imitation else 0
    callbacks = [
        *([critic_warmup_callback(warmup)] if warmup else []),
        evaluation,
        checkpoint_callback_class()(
            freq, str(run / "checkpoints"), off_policy, run / "eval" / "evaluations.npz"
        ),
    ]
    if not resumed:
        write_run_config(run, identity)
    start = time.perf_counter()
    if timesteps > start_steps:
        model.learn(
            total_timesteps=timesteps - start_steps,
            callback=callbacks,
            progress_bar=config.progress_bar,
            reset_num_timesteps=resumed is None,
        )
    _save_run(run, model, venv, config, hp, n_envs, timesteps, start_steps, start)
    return run


def _checkpoint_to_resume(
    run: Path, config: TrainConfig, identity: Any, off_policy: bool
) -> Checkpoint | None:
    """The checkpoint ``--resume`` continues (None for a fresh run), after checking that the
    run is the same; a fresh run into a folder that holds one is refused."""
    if config.resume:
        check_resumable(run, identity)
        resumed = next(complete_checkpoints(run / "checkpoints", off_policy), None)
        if resumed is None:
            raise FileNotFoundError(
                f"cannot resume {run}: no complete checkpoint in {run / 'checkpoints'} (one is "
                "written every --eval-freq env steps); train it afresh without --resume "
                "(after deleting its checkpoints/ directory, if it has one)"
            )
        return resumed
    if holds_a_run(run):  # its checkpoints would mix with this run's and be resumed
        raise FileExistsError(
            f"{run} holds the checkpoints of an earlier run; pass --resume to continue it, "
            "choose another --out or --seed, or delete the directory"
        )
    return None


def _save_run(
    run: Path,
    model: Any,
    venv: Any,
    config: TrainConfig,
    hp: Any,
    n_envs: int,
    timesteps: int,
    start_steps: int,
    start: float,
) -> None:
    """The trained model, its normalisation, the resolved config and the exported agent."""
    wall = time.perf_counter() - start
    model.save(run / "model.zip")
    venv.save(str(run / "vecnormalize.pkl"))
    resolved = {
        "config": dataclasses.asdict(config),
        "hyperparameters": dataclasses.asdict(hp),
        "n_envs": n_envs,
        "timesteps": timesteps,
        "wall_time_s": wall,
        "resumed_from_timesteps": start_steps,
        "machine": platform.processor() or platform.machine(),
    }
    (run / "config.json").write_text(json.dumps(resolved, indent=2, default=str))
    export_model(
        model,
        venv,
        config,
        run / "agent",
        {
            "name": agent_name(config),
            "timesteps": int(model.num_timesteps),
            "seed": config.seed,
            "wall_time_s": wall,
            "hyperparameters": dataclasses.asdict(hp),
        },
    )


def _mask_residual_inputs(model: Any, venv: Any, config: TrainConfig) -> None:
    """Keep a residual agent's actor off its ``masked_inputs`` (fresh and resumed runs: the
    gradient hook is not saved with the model)."""
    if config.residual is None or not config.residual.masked_inputs:
        return
    names = list(_native(venv).obs_names)
    missing = sorted(set(config.residual.masked_inputs) - set(names))
    if missing:
        raise ValueError(
            f"Residual.masked_inputs {missing} are not observation entries of {config.task}: "
            f"{names}"
        )
    mask_actor_inputs(model, [names.index(n) for n in config.residual.masked_inputs])


def run_directory(config: TrainConfig) -> Path:
    """The run directory of ``config``: ``<out>/<algo>-<task>-seed<seed>``."""
    return Path(config.out) / f"{agent_name(config)}-seed{config.seed}"


def agent_name(config: TrainConfig) -> str:
    """The name of the agent a run trains: ``<algo>-<task>``, with ``-residual-<base>`` for a
    residual agent."""
    name = f"{config.algo}-{config.task.replace('/', '_')}"
    return name if config.residual is None else f"{name}-residual-{config.residual.base}"


def _check_expert(config: TrainConfig, expert: Callable[[Any], Any] | None) -> None:
    """Refuse an imitation without its expert, and a fresh run over an earlier run's clone
    (its record would go into this run's agent files)."""
    run = run_directory(config)
    if not config.resume and ((run / "imitation.json").exists() or (run / "agent-bc").exists()):
        raise FileExistsError(
            f"{run} holds the clone of an earlier run (imitation.json, agent-bc/); pass "
            "--resume to continue it, choose another --out or --seed, or delete the directory"
        )
    if config.imitation is not None and expert is None and not config.resume:
        raise ValueError(
            f"TrainConfig.imitation clones {config.imitation.expert!r}: pass expert= (a function "
            "env -> policy, e.g. lambda env: armbench.baselines.make('lqr', env)); armbench train "
            "--imitate builds it"
        )


def _start_from_clone(
    model: Any,
    venv: Any,
    config: TrainConfig,
    expert: Callable[[Any], Any] | None,
    hp: Any,
    seed: int,
    run: Path,
) -> CloneReport | None:
    """Clone ``expert`` (built on the training task's nominal plant) into ``model`` as
    ``config.imitation`` says; write ``imitation.json`` and the clone ``agent-bc/``."""
    from armbench.envs.arm_env import design_env

    if config.imitation is None or expert is None:
        return None
    native = _native(venv)
    policy = expert(design_env(native.task.replace(randomization=None)))
    layout = ActionLayout(
        len(native.obs_names),
        np.asarray(native.sim.umax, dtype=np.float64),
        _rate_action(native).step if config.action_mode == "rate" else None,
    )
    report, demos = clone(
        model,
        venv,
        policy,
        layout,
        config.imitation,
        float(hp.algo_kwargs.get("gamma", 0.99)),
        seed,
    )
    record = {**dataclasses.asdict(config.imitation), **dataclasses.asdict(report)}
    write_atomic(run / "imitation.json", json.dumps(record, indent=2))
    if config.imitation.bc_weight > 0.0:  # kept for the term, and for a resumed run's
        buf = io.BytesIO()
        np.savez_compressed(buf, obs=demos.obs, actions=demos.actions)
        write_atomic(run / DEMONSTRATIONS, buf.getvalue())
        _regularize(model, venv, config.imitation, demos, seed)
    extra = {
        "name": agent_name(config),
        "timesteps": 0,
        "seed": config.seed,
        "hyperparameters": dataclasses.asdict(hp),
    }
    export_model(model, venv, config, run / "agent-bc", extra)
    if hasattr(model, "learning_starts"):  # off-policy: no random-action phase after the clone
        model.learning_starts = 0
    return report


#: The demonstrations a run with a behaviour-cloning term keeps (``obs``, ``actions``).
DEMONSTRATIONS = "demonstrations.npz"


def _regularize(
    model: Any, venv: Any, imitation: Imitation, demos: Demonstrations, seed: int
) -> None:
    """Install the behaviour-cloning term of ``imitation.bc_weight`` on the model's actor."""
    regularize_actor(
        model, demos, venv.normalize_obs, imitation.bc_weight, imitation.batch_size, seed
    )


def _imitation_start(
    model: Any,
    venv: Any,
    config: TrainConfig,
    expert: Callable[[Any], Any] | None,
    hp: Any,
    seed: int,
    run: Path,
    resumed: bool,
) -> bool:
    """Clone the expert into a fresh run's model (True if it did); a resumed run's clone is
    its past, its behaviour-cloning term is installed again."""
    if resumed:
        return _resume_regularized(model, venv, config, run, seed)
    return _start_from_clone(model, venv, config, expert, hp, seed, run) is not None


def _resume_regularized(model: Any, venv: Any, config: TrainConfig, run: Path, seed: int) -> bool:
    """A resumed run with a behaviour-cloning term: the term again, on the run's own
    demonstrations (``demonstrations.npz``). Returns False (nothing was cloned).

    Raises
    ------
    FileNotFoundError
        The run has no ``demonstrations.npz``.
    """
    if config.imitation is None or config.imitation.bc_weight <= 0.0:
        return False
    path = run / DEMONSTRATIONS
    if not path.is_file():
        raise FileNotFoundError(
            f"cannot resume {run} with a behaviour-cloning term: {path} is missing (it is "
            "written when the run clones its expert); train it afresh"
        )
    with np.load(path) as data:
        obs, actions = np.asarray(data["obs"]), np.asarray(data["actions"])
    demos = Demonstrations(obs, actions, np.full(obs.shape[0], np.nan))
    _regularize(model, venv, config.imitation, demos, seed)
    return False


def _evaluate_clone(
    evaluation: Any,
    model: Any,
    venv: Any,
    eval_env: Any,
    config: TrainConfig,
    hp: Any,
    run: Path,
) -> None:
    """Evaluate the clone (or a residual agent before its first update: its base) as the run's
    first evaluation (at 0 env steps) and export it as the best agent so far: reinforcement
    learning must beat it to replace it."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    sync_envs_normalization(venv, eval_env)
    eval_env.seed(evaluation.eval_seed)  # the episodes of every later evaluation
    returns, lengths = evaluate_policy(
        model,
        eval_env,
        n_eval_episodes=config.n_eval_episodes,
        deterministic=True,
        return_episode_rewards=True,
    )
    evaluation.evaluations_timesteps = [0]
    evaluation.evaluations_results = [np.atleast_1d(returns).tolist()]
    evaluation.evaluations_length = [np.atleast_1d(lengths).tolist()]
    evaluation.best_mean_reward = float(np.mean(returns))
    # written now, as EvalCallback writes it: a run stopped before RL's first evaluation
    # still records its clone's
    if evaluation.log_path is not None:
        Path(evaluation.log_path).parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            evaluation.log_path,
            timesteps=evaluation.evaluations_timesteps,
            results=evaluation.evaluations_results,
            ep_lengths=evaluation.evaluations_length,
        )
    extra = {
        "name": agent_name(config),
        "timesteps": 0,
        "seed": config.seed,
        "best_mean_reward": evaluation.best_mean_reward,
        "hyperparameters": dataclasses.asdict(hp),
    }
    export_model(model, venv, config, run / "agent-best", extra)


def _segment_seed(seed: int, steps: int) -> int:
    """The seed of a run's segment that starts after ``steps`` env steps: ``seed`` itself for a
    fresh run, else one drawn from ``SeedSequence([seed, steps])`` (never the eval env's
    ``seed + 10_000`` stream by construction of a sum)."""
    if steps == 0:
        return seed
    return int(np.random.SeedSequence([seed, steps]).generate_state(1)[0])


def _restore_best(
    run: Path, resumed: Checkpoint, train_env: Any, config: TrainConfig, hp: Any, algo_cls: Any
) -> None:
    """Make ``agent-best/`` the best evaluated agent up to the checkpoint resumed from: an
    evaluation after it (in the segment that was cut off) may have exported a newer one."""
    from stable_baselines3.common.vec_env import VecNormalize

    best_dir = run / "agent-best"
    meta_file = best_dir / "agent.json"
    best = best_evaluated_steps(resumed)
    if best is None or not meta_file.is_file():
        return
    exported = int(json.loads(meta_file.read_text()).get("timesteps", -1))
    if exported == best:
        return
    with np.load(resumed.evaluations) as data:
        best_mean = float(np.max(np.mean(data["results"], axis=1)))
    if best == 0 and (run / "agent-bc" / "agent.json").is_file():  # the clone, at step 0
        meta, layers = read_agent(run / "agent-bc")
        write_agent(best_dir, {**meta, "best_mean_reward": best_mean}, layers)
        return
    ck = checkpoint(resumed.model.parent, best, resumed.replay_buffer is not None)
    model = algo_cls.load(ck.model, device="cpu")
    vecnorm = VecNormalize.load(str(ck.vecnormalize), train_env)
    extra = {
        "name": f"{config.algo}-{config.task}",
        "timesteps": best,
        "seed": config.seed,
        "best_mean_reward": best_mean,
        "hyperparameters": dataclasses.asdict(hp),
    }
    export_model(model, vecnorm, config, best_dir, extra)


def _new_model(algo_cls: Any, venv: Any, hp: Any, seed: int, run: Path) -> Any:
    """A fresh SB3 model with the run's hyperparameters."""
    import torch
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = dict(hp.algo_kwargs)
    if hp.noise_std is not None:
        n_act = int(np.prod(venv.action_space.shape or (1,)))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_act), hp.noise_std * np.ones(n_act))
    policy_kwargs = dict(hp.policy_kwargs)
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[
            policy_kwargs["activation_fn"]
        ]
    return algo_cls(
        "MlpPolicy",
        venv,
        seed=seed,
        device="cpu",
        tensorboard_log=str(run / "tb"),
        policy_kwargs=policy_kwargs,
        verbose=0,
        **kwargs,
    )


def _yaml_entry(config: TrainConfig) -> dict[str, Any]:
    import yaml

    from armbench.agents.config import hyperparameter_file

    path = (
        Path(config.hyperparameters) if config.hyperparameters else hyperparameter_file(config.algo)
    )
    entry: dict[str, Any] = yaml.safe_load(path.read_text())[config.env_id]
    return entry
