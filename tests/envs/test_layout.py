"""The observation layout (armbench.envs.layout): names, columns and the noise-free encoding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.envs.layout import ObservationLayout
from armbench.envs.signals import Hold, SensorNoise
from armbench.envs.tasks import TASKS


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("armbench/KhanTracking-v0", {}),
        ("armbench/BhadraUpright-v0", {"angle_encoding": "sincos"}),
        ("armbench/MarquesStable-v0", {"output_feedback": True}),
        ("armbench/TextbookRR-v0", {"angle_encoding": "wrapped"}),
    ],
)
def test_encode_is_what_the_env_observes(env_id: str, kwargs: dict[str, object]) -> None:
    """Independent check: the simulator's own (numba) observation of a set state, noise off,
    equals the layout's encoding, and the names round-trip through ``from_names``."""
    env = gym.make(env_id, noise=SensorNoise(), **kwargs).unwrapped
    sim = env.sim
    n = sim.n
    layout = ObservationLayout.of_task(env.task, n)
    assert layout.names == env.obs_names
    assert ObservationLayout.from_names(env.obs_names, n) == layout
    gain = sim.model.output_gain
    rng = np.random.default_rng(0)
    q = np.asarray(sim.q_op, dtype=float) + 0.2 * rng.normal(size=n)  # inside the safe region
    qd = 0.5 * rng.normal(size=n)
    r_y = gain * (np.asarray(sim.q_op, dtype=float) + 0.3)
    obs, _ = env.reset(
        seed=0, options={"initial_state": np.concatenate([q, qd]), "reference": Hold(r_y)}
    )
    z = np.zeros(len(layout.integral_joints))  # the env integral starts at zero
    o, jac = layout.encode(q, qd, r_y, z, gain, env.task.angle_encoding)
    np.testing.assert_allclose(o, obs, rtol=0, atol=1e-6)  # float32 observations
    # the Jacobian against central differences of the encoding
    h = 1e-6
    x = np.concatenate([q, qd, z])
    mode = env.task.angle_encoding

    def encoded(v: np.ndarray) -> np.ndarray:
        return layout.encode(v[:n], v[n : 2 * n], r_y, v[2 * n :], gain, mode)[0]

    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = h
        fd = (encoded(x + dx) - encoded(x - dx)) / (2 * h)
        np.testing.assert_allclose(fd, jac[:, k], atol=1e-6)


def test_columns_and_unknown_names() -> None:
    layout = ObservationLayout.of_task(TASKS["khan-tracking"], 2)
    names = layout.names
    assert layout.columns("r") == [names.index("r1"), names.index("r2")]
    assert layout.columns("yd", "qd") == [names.index("qd1"), names.index("qd2")]
    assert layout.columns("rddd") is None
    assert layout.integral_joints == (0, 1)
    with pytest.raises(ValueError, match="unknown observation entry 'qq1'"):
        ObservationLayout.from_names(("qq1",), 1)
