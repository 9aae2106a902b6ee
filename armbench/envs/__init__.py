"""Plant models and Gymnasium environments.

``import armbench`` registers the ``armbench/`` ids; :func:`make_model` builds a plant model.
"""

from armbench.envs.arm_env import ArmEnv, OneLinkArmEnv, TwoLinkArmEnv
from armbench.envs.models import ArmModel, make_model, model_names
from armbench.envs.params import (
    PARAMETER_SETS,
    LumpedTwoLinkParams,
    SingleAxisParams,
    TwoLinkParams,
    get_params,
)
from armbench.envs.registration import env_entries, register_envs
from armbench.envs.signals import (
    Disturbance,
    Hold,
    InitialState,
    MultiStep,
    Quintic,
    Randomization,
    RandomQuintic,
    RandomWalk,
    Reference,
    SensorNoise,
    Sinusoid,
    SquareWave,
    Step,
)
from armbench.envs.tasks import TASKS, AgentDefaults, TaskConfig, get_task
from armbench.envs.vector import ArmVectorEnv

register_envs()

__all__ = [
    "PARAMETER_SETS",
    "TASKS",
    "AgentDefaults",
    "ArmEnv",
    "ArmModel",
    "ArmVectorEnv",
    "Disturbance",
    "Hold",
    "InitialState",
    "LumpedTwoLinkParams",
    "MultiStep",
    "OneLinkArmEnv",
    "Quintic",
    "RandomQuintic",
    "RandomWalk",
    "Randomization",
    "Reference",
    "SensorNoise",
    "SingleAxisParams",
    "Sinusoid",
    "SquareWave",
    "Step",
    "TaskConfig",
    "TwoLinkArmEnv",
    "TwoLinkParams",
    "env_entries",
    "get_params",
    "get_task",
    "make_model",
    "model_names",
    "register_envs",
]
