"""Training configuration and the shipped hyperparameter files (rl-baselines3-zoo format).

The YAML files under ``armbench/agents/hyperparams/`` map an env id to hyperparameters exactly
as rl-baselines3-zoo reads them; this module reads them with ``yaml.safe_load`` and validates
every key and type (rl-zoo ``eval``s its string entries; here ``policy_kwargs`` and
``normalize`` strings are parsed as literal ``dict(...)`` calls, nothing is executed).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from armbench._names import suggest, unknown_name
from armbench.agents.imitation import Imitation
from armbench.agents.residual import Residual
from armbench.envs.tasks import TASKS

Algo = Literal["ppo", "sac", "td3"]
ALGOS: tuple[Algo, ...] = ("ppo", "sac", "td3")


@dataclass(frozen=True)
class AgentTask:
    """How agents train on a headline task: its registered id and its
    :class:`armbench.envs.tasks.AgentDefaults` (``TaskConfig.agent``, the one place of the
    fact). The agent is deployed with ``action_repeat`` on the task's own env."""

    env_id: str
    train_env_kwargs: dict[str, Any] = field(default_factory=dict)
    action_repeat: int = 1
    score_env_id: str | None = None


#: The headline tasks' training setups, read from their task configs.
AGENT_TASKS: dict[str, AgentTask] = {
    name: AgentTask(
        cfg.env_id, dict(cfg.agent.train_env_kwargs), cfg.agent.action_repeat, cfg.score_env_id
    )
    for name, cfg in TASKS.items()
    if cfg.agent is not None and cfg.env_id is not None
}

# keys rl-zoo understands in a hyperparameter entry, besides the algorithm's own arguments
_ZOO_KEYS = {
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "policy_kwargs",
    "noise_type",
    "noise_std",
}
_ALGO_KEYS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "ppo": {
        "n_steps": int,
        "batch_size": int,
        "gamma": float,
        "gae_lambda": float,
        "n_epochs": int,
        "learning_rate": float,
        "clip_range": float,
        "ent_coef": float,
        "vf_coef": float,
        "max_grad_norm": float,
        "use_sde": bool,
        "sde_sample_freq": int,
        "target_kl": float,
        "normalize_advantage": bool,
    },
    "sac": {
        "learning_rate": float,
        "buffer_size": int,
        "batch_size": int,
        "gamma": float,
        "tau": float,
        "learning_starts": int,
        "train_freq": int,
        "gradient_steps": int,
        "ent_coef": (float, str),
        "use_sde": bool,
        "sde_sample_freq": int,
        "target_entropy": (float, str),
    },
    "td3": {
        "learning_rate": float,
        "buffer_size": int,
        "batch_size": int,
        "gamma": float,
        "tau": float,
        "learning_starts": int,
        "train_freq": int,
        "gradient_steps": int,
        "policy_delay": int,
        "target_policy_noise": float,
        "target_noise_clip": float,
    },
}
_ZOO_TYPES: dict[str, type | tuple[type, ...]] = {
    "n_timesteps": float,
    "policy": str,
    "n_envs": int,
    "normalize": (bool, str),
    "policy_kwargs": str,
    "noise_type": str,
    "noise_std": float,
}
_ACTIVATIONS = {"nn.ReLU": "relu", "nn.Tanh": "tanh", "th.nn.ReLU": "relu", "th.nn.Tanh": "tanh"}


@dataclass(frozen=True)
class Hyperparameters:
    """Validated hyperparameters of one algorithm on one env."""

    algo: Algo
    env_id: str
    n_timesteps: int
    n_envs: int
    normalize_obs: bool
    normalize_reward: bool
    policy_kwargs: dict[str, Any]
    algo_kwargs: dict[str, Any]
    noise_std: float | None
    source: str


def hyperparameter_file(algo: str) -> Path:
    """Path of the shipped YAML for ``algo``."""
    if algo not in ALGOS:
        raise ValueError(unknown_name("algorithm", algo, ALGOS))
    return Path(str(resources.files("armbench.agents") / "hyperparams" / f"{algo}.yml"))


def _literal_dict_call(text: str, key: str) -> dict[str, Any]:
    """Parse ``"dict(a=1, b=[2, 3])"`` without evaluating code (literals and activations only)."""
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except SyntaxError as e:
        raise ValueError(f"hyperparameter {key!r}: cannot parse {text!r} ({e.msg})") from e
    if not (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "dict"
        and not node.args
    ):
        raise ValueError(
            f"hyperparameter {key!r} must be a 'dict(name=value, ...)' string, got {text!r}"
        )
    out: dict[str, Any] = {}
    for kw in node.keywords:
        if kw.arg is None:
            raise ValueError(f"hyperparameter {key!r}: '**' is not allowed")
        src = ast.unparse(kw.value)
        if src in _ACTIVATIONS:
            out[kw.arg] = _ACTIVATIONS[src]
            continue
        try:
            out[kw.arg] = ast.literal_eval(kw.value)
        except ValueError as e:
            raise ValueError(
                f"hyperparameter {key!r}: {kw.arg}={src} is not a literal (allowed: "
                f"numbers, lists, dicts, {sorted(_ACTIVATIONS)})"
            ) from e
    return out


def _check_type(key: str, value: Any, expected: type | tuple[type, ...]) -> Any:
    types = expected if isinstance(expected, tuple) else (expected,)
    if float in types and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if int in types and isinstance(value, float) and value.is_integer() and float not in types:
        value = int(value)
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        names = " or ".join(t.__name__ for t in types)
        raise ValueError(
            f"hyperparameter {key!r} must be {names}, got {type(value).__name__} {value!r}"
        )
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"hyperparameter {key!r} must be finite, got {value!r}")
    return value


def parse_hyperparameters(
    algo: str, env_id: str, entry: Any, source: str = "<dict>"
) -> Hyperparameters:
    """Validate one YAML entry (unknown keys and wrong types raise ``ValueError`` naming them)."""
    if algo not in ALGOS:
        raise ValueError(unknown_name("algorithm", algo, ALGOS))
    if not isinstance(entry, dict):
        raise ValueError(f"{source}: the entry of {env_id!r} must be a mapping")
    allowed = {**_ZOO_TYPES, **_ALGO_KEYS[algo]}
    values: dict[str, Any] = {}
    for key, value in entry.items():
        if key not in allowed:
            raise ValueError(
                f"{source}: unknown hyperparameter {key!r} for {algo}"
                f"{suggest(str(key), allowed)}; valid: {', '.join(sorted(allowed))}"
            )
        values[key] = _check_type(key, value, allowed[key])
    if values.get("policy", "MlpPolicy") != "MlpPolicy":
        raise ValueError(f"{source}: only 'MlpPolicy' is supported, got {values['policy']!r}")
    norm = values.get("normalize", False)
    norm_kw = (
        _literal_dict_call(norm, "normalize")
        if isinstance(norm, str)
        else {"norm_obs": bool(norm), "norm_reward": bool(norm)}
    )
    policy_kwargs = _literal_dict_call(values.get("policy_kwargs", "dict()"), "policy_kwargs")
    algo_kwargs = {k: v for k, v in values.items() if k in _ALGO_KEYS[algo]}
    noise = values.get("noise_type")
    if noise not in (None, "normal"):
        raise ValueError(f"{source}: noise_type must be 'normal', got {noise!r}")
    return Hyperparameters(
        algo=algo,
        env_id=env_id,
        n_timesteps=int(values.get("n_timesteps", 1e5)),
        n_envs=int(values.get("n_envs", 1)),
        normalize_obs=bool(norm_kw.get("norm_obs", False)),
        normalize_reward=bool(norm_kw.get("norm_reward", False)),
        policy_kwargs=policy_kwargs,
        algo_kwargs=algo_kwargs,
        noise_std=values.get("noise_std") if noise == "normal" else None,
        source=source,
    )


def load_hyperparameters(algo: str, env_id: str, path: str | Path | None = None) -> Hyperparameters:
    """Hyperparameters of ``algo`` for ``env_id`` from the shipped (or a given) YAML file."""
    file = Path(path) if path is not None else hyperparameter_file(algo)
    try:
        data = yaml.safe_load(file.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{file}: not valid YAML ({e})") from e
    if not isinstance(data, dict):
        raise ValueError(f"{file}: expected a mapping from env id to hyperparameters")
    if env_id not in data:
        raise ValueError(
            f"{file} has no entry for {env_id!r}{suggest(env_id, data)}; entries: "
            f"{', '.join(sorted(data))}"
        )
    return parse_hyperparameters(algo, env_id, data[env_id], source=str(file))


@dataclass(frozen=True)
class TrainConfig:
    """One training run (``armbench train`` and :func:`armbench.agents.train`).

    Attributes
    ----------
    algo : {"ppo", "sac", "td3"}
    task : str
        A headline task (``bhadra-upright``, ``khan-tracking``, ``marques-stable``,
        ``marques-inverted``) or an ``armbench/...`` env id.
    env_kwargs : dict
        Extra env keyword arguments (e.g. ``{"randomization": None}``), over the task's
        training defaults.
    reward : {"score", "cost"}
        For a headline task: train on its ``-v1`` id (``"score"``, the benchmark score the
        leaderboard ranks by: tracking, effort and input rate) or on its ``-v0`` id (``"cost"``,
        the task cost the v0 agents were trained for). An ``armbench/...`` env id brings its own
        reward.
    action_repeat : int, optional
        For a headline task: the agent decides every ``action_repeat``-th control period of
        the task and holds its action in between (default: the task's,
        ``TaskConfig.agent.action_repeat``). Training then runs the task at ``action_repeat``
        times its period with as many times its RK4 substeps (the same physics) and
        ``1/action_repeat`` of its episode steps.
    randomize : bool
        For a headline task: randomise the plant per episode over the task's documented ranges
        (``randomization="default"``, domain randomisation; the evaluator's robustness cases
        lie outside them). Ignored for an env id (pass ``env_kwargs`` instead).
    timesteps : int, optional
        Total env steps (default: the YAML's ``n_timesteps``).
    seed : int
        Seeds the envs, their action spaces and torch: same seed, same training curve.
    n_envs : int, optional
        Parallel envs in the native vector env (default: the YAML's ``n_envs``).
    out : str
        Output directory (a run directory is created inside).
    eval_freq : int
        Env steps between evaluations (and checkpoints).
    n_eval_episodes : int
    progress_bar : bool
    hyperparameters : str, optional
        Path of a YAML file to use instead of the shipped one.
    overrides : dict
        Hyperparameters to replace (validated like the YAML entries).
    action_mode : {"input", "rate"}
        ``"input"``: the action is the (normalised) input. ``"rate"``: the action moves the
        input at up to the actuator's full-scale slew rate and the agent observes its previous
        input (:mod:`armbench.agents.rate`); the agent decides every period
        (``action_repeat`` 1).
    imitation : Imitation, optional
        Start the agent from a behaviour clone of a controller (:mod:`armbench.agents.imitation`;
        ``armbench train --imitate NAME``): :func:`armbench.agents.train` then needs the
        ``expert`` that builds it. A run is cloned once, at its start (``resume`` does not clone
        again).
    residual : Residual, optional
        Train a residual agent (:mod:`armbench.agents.residual`, ``armbench train --residual
        BASE``): the action is a correction, bounded to ``residual.fraction`` of the actuator
        limit, added to the base controller's input; the output layer starts at zero (the run
        starts as its base). :func:`armbench.agents.train` then needs ``base``, which builds the
        controller. The task runs at its own control period, the agent deciding every period
        as its base acts, over ``residual.randomization`` when given (else the task's
        documented ranges) and with ``residual.max_delay_steps``.
    resume : bool
        Continue the run directory's last complete checkpoint (model, observation statistics,
        the replay buffer of SAC/TD3 and the evaluation history) up to ``timesteps``, instead
        of starting afresh. Every other option must be the interrupted run's (``timesteps``
        may be raised). A resumed run is reproducible from its checkpoint (the envs and torch
        are reseeded with ``seed + checkpoint steps``), not bit-identical to an uninterrupted
        one.
    """

    algo: str
    task: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    reward: Literal["score", "cost"] = "score"
    randomize: bool = True
    action_repeat: int | None = None
    timesteps: int | None = None
    seed: int = 0
    n_envs: int | None = None
    out: str = "runs"
    eval_freq: int = 50_000
    n_eval_episodes: int = 16
    progress_bar: bool = False
    hyperparameters: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    action_mode: Literal["input", "rate"] = "input"
    imitation: Imitation | None = None
    residual: Residual | None = None
    resume: bool = False

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(unknown_name("algorithm", self.algo, ALGOS))
        if self.task not in AGENT_TASKS and not self.task.startswith("armbench/"):
            raise ValueError(
                unknown_name("task", self.task, AGENT_TASKS) + " (or an armbench/... env id)"
            )
        if self.reward not in ("score", "cost"):
            raise ValueError(f"TrainConfig.reward must be 'score' or 'cost', got {self.reward!r}")
        if self.action_mode not in ("input", "rate"):
            raise ValueError(
                f"TrainConfig.action_mode must be 'input' or 'rate', got {self.action_mode!r}"
            )
        if self.action_mode == "rate" and self.deploy_action_repeat != 1:
            raise ValueError(
                f"a rate agent decides every control period, but {self.task!r} deploys its "
                f"agents with action_repeat {self.deploy_action_repeat}; pass action_repeat=1 "
                "(--action-repeat 1)"
            )
        if self.imitation is not None and not isinstance(self.imitation, Imitation):
            raise TypeError(
                f"TrainConfig.imitation must be an armbench.agents.imitation.Imitation, got "
                f"{self.imitation!r}"
            )
        if self.imitation is not None and self.imitation.bc_weight > 0 and self.algo == "ppo":
            raise ValueError(
                "Imitation.bc_weight (--bc-weight) regularises an off-policy actor against its "
                "critic; it applies to SAC and TD3, not to PPO"
            )
        self._check_residual()
        for flag in ("randomize", "resume"):
            if not isinstance(getattr(self, flag), bool):
                raise TypeError(f"TrainConfig.{flag} must be a bool, got {getattr(self, flag)!r}")
        for name in ("timesteps", "n_envs", "action_repeat"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or v < 1):
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {v!r}")

    def _check_residual(self) -> None:
        """``residual``: a :class:`Residual`, on a headline task, with input actions."""
        if self.residual is None:
            return
        if not isinstance(self.residual, Residual):
            raise TypeError(
                f"TrainConfig.residual must be an armbench.agents.residual.Residual, got "
                f"{self.residual!r}"
            )
        if self.task not in AGENT_TASKS:
            raise ValueError(
                f"a residual agent trains on a headline task ({', '.join(AGENT_TASKS)}), "
                f"got {self.task!r}"
            )
        if self.action_mode != "input" or self.imitation is not None:
            raise ValueError(
                "a residual agent's action is a correction of its base's input: it cannot "
                "be combined with --action-mode rate or --imitate"
            )
        if self.action_repeat not in (None, 1):
            raise ValueError(
                "a residual agent decides every control period, as its base acts: "
                f"action_repeat 1, got {self.action_repeat}"
            )

    @property
    def agent_task(self) -> AgentTask:
        """The task's env ids, training env kwargs and deployment action repeat."""
        if self.task in AGENT_TASKS:
            return AGENT_TASKS[self.task]
        return AgentTask(self.task)

    @property
    def env_id(self) -> str:
        """The id trained on: the headline task's ``-v1`` (``reward="score"``) or ``-v0`` id,
        or the env id given as ``task``."""
        task = self.agent_task
        if self.task in AGENT_TASKS and self.reward == "score":
            if task.score_env_id is None:
                raise ValueError(f"task {self.task!r} has no score (-v1) env; use reward='cost'")
            return task.score_env_id
        return task.env_id

    @property
    def train_env_kwargs(self) -> dict[str, Any]:
        """The env options while training: the task's defaults, the randomisation, then
        ``env_kwargs``."""
        if self.task not in AGENT_TASKS:
            return dict(self.env_kwargs)
        randomization: dict[str, Any] = {"randomization": "default"} if self.randomize else {}
        defaults = dict(self.agent_task.train_env_kwargs)
        k = self.action_repeat
        if self.residual is not None:  # the task's own period: the repeat is the wrapper's
            for key in ("dt", "substeps", "max_episode_steps"):
                defaults.pop(key, None)
            if self.randomize and self.residual.randomization is not None:
                randomization = {"randomization": self.residual.randomization}
            if self.residual.reward_floor is not None and "precision_bonus" in defaults:
                defaults["precision_bonus"] = 0.0  # the log reward is of a cost
        elif k is not None and k != self.agent_task.action_repeat:
            task = TASKS[self.task]
            defaults.update(
                dt=task.dt * k,
                substeps=task.substeps * k,
                max_episode_steps=-(-task.max_episode_steps // k),
            )
        return {**defaults, **randomization, **self.env_kwargs}

    @property
    def deploy_action_repeat(self) -> int:
        """Control periods of the task's own env per agent decision."""
        if self.residual is not None:
            return 1
        if self.task in AGENT_TASKS and self.action_repeat is not None:
            return self.action_repeat
        return self.agent_task.action_repeat
