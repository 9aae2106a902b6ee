"""Native vector env: equality with single envs, autoreset semantics, SB3 adapter."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import armbench  # noqa: F401
from armbench.envs import ArmVectorEnv, SensorNoise
from armbench.envs.vector import TwoLinkArmVectorEnv

IDS = [
    "armbench/BhadraUpright-v0",
    "armbench/KhanTracking-v0",
    "armbench/MarquesInverted-v0",
    "armbench/CS223ABlockCoulomb-v0",
]


def _actions(space: gym.spaces.Box, steps: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(steps, n, *space.shape)).astype(np.float32)


@pytest.mark.parametrize("env_id", [*IDS, "armbench/KhanTracking-v0|randomized"])
def test_vector_env_equals_single_envs_across_autoresets(env_id: str) -> None:
    """Sub-env i of a vector env reset with seed s == a single env reset with seed s + i,
    including episodes started by NEXT_STEP autoreset (short episodes force many)."""
    n, steps, max_steps, seed = 5, 90, 25, 11
    env_id, _, variant = env_id.partition("|")
    kw = {"randomization": "default"} if variant else {}  # the general (per-row) reset path
    venv = gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=max_steps,
        **kw,
    )
    assert isinstance(venv.unwrapped, ArmVectorEnv)
    single_space = venv.single_action_space
    acts = _actions(single_space, steps, n, seed=0)
    vobs, _ = venv.reset(seed=seed)
    v_hist, v_out = [vobs], []
    for k in range(steps):
        vobs, vrew, vterm, vtrunc, _ = venv.step(acts[k])
        v_hist.append(vobs)
        v_out.append(np.stack([vrew, vterm, vtrunc]))
    v_hist_arr = np.asarray(v_hist)
    v_out_arr = np.asarray(v_out)
    for i in range(n):
        env = gym.make(env_id, max_episode_steps=max_steps, **kw)
        obs, _ = env.reset(seed=seed + i)
        hist, out, done = [obs], [], False
        for k in range(steps):
            if done:  # NEXT_STEP: this step's action is ignored, the env resets
                obs, _ = env.reset()
                done = False
                out.append([0.0, False, False])
            else:
                obs, rew, term, trunc, _ = env.step(acts[k, i])
                done = term or trunc
                out.append([rew, term, trunc])
            hist.append(obs)
        np.testing.assert_array_equal(np.asarray(hist), v_hist_arr[:, i])
        np.testing.assert_array_equal(np.asarray(out, dtype=np.float64), v_out_arr[:, :, i])


def test_make_vec_passes_max_episode_steps_and_adds_no_time_limit() -> None:
    venv = gym.make_vec(
        "armbench/KhanTracking-v0", num_envs=3, vectorization_mode="vector_entry_point"
    )
    assert type(venv) is TwoLinkArmVectorEnv  # no wrapper around it
    assert venv.max_episode_steps == 500  # registered value
    venv = gym.make_vec(
        "armbench/KhanTracking-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        max_episode_steps=7,
    )
    venv.reset(seed=0)
    zero = np.zeros((3, 2), np.float32)
    truncs = [venv.step(zero)[3].copy() for _ in range(7)]
    assert not any(t.any() for t in truncs[:6])
    assert truncs[6].all()  # the 7th step truncates
    _, reward, term, trunc, _ = venv.step(zero)  # next step: autoreset
    assert not trunc.any() and not term.any() and np.all(reward == 0.0)
    assert np.all(venv.unwrapped.sim.steps == 0)


def test_same_step_autoreset_reports_final_obs() -> None:
    venv = ArmVectorEnv(
        4, task="khan-tracking", max_episode_steps=5, autoreset_mode=AutoresetMode.SAME_STEP
    )
    venv.reset(seed=0)
    zero = np.zeros((4, 2), np.float32)
    for _ in range(4):
        _, _, _, trunc, info = venv.step(zero)
        assert "final_obs" not in info
    obs, _, _, trunc, info = venv.step(zero)
    assert trunc.all() and info["_final_obs"].all()
    assert not np.array_equal(info["final_obs"], obs)
    assert np.all(venv.sim.steps == 0)  # already reset


def test_disabled_autoreset_and_reset_mask() -> None:
    venv = ArmVectorEnv(3, task="khan-tracking", autoreset_mode="Disabled")
    venv.reset(seed=0)
    for _ in range(3):
        venv.step(np.zeros((3, 2), np.float32))
    venv.reset(options={"reset_mask": np.array([True, False, False])})
    np.testing.assert_array_equal(venv.sim.steps, [0, 3, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([1, 0, 0])})


def test_vector_env_errors() -> None:
    venv = ArmVectorEnv(2, task="khan-tracking")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\)"):
        venv.step(np.zeros((3, 2)))
    bad = np.zeros((2, 2))
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="action of environment 1 is not finite"):
        venv.step(bad)
    with pytest.raises(ValueError, match="one seed per sub-environment"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        ArmVectorEnv(0, task="khan-tracking")
    with pytest.raises(ValueError, match="use armbench/TwoLinkArm-v0"):
        gym.make_vec(
            "armbench/OneLinkArm-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            arm="khan",
        )


def test_vector_env_matches_sync_vector_env() -> None:
    """Gymnasium's own SyncVectorEnv of single envs gives the same numbers."""
    n = 4
    kw = {"noise": SensorNoise(position_std=1e-3, velocity_std=1e-2)}
    native = gym.make_vec(
        "armbench/KhanTracking-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw
    )
    sync = gym.make_vec("armbench/KhanTracking-v0", num_envs=n, vectorization_mode="sync", **kw)
    a, _ = native.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    acts = _actions(native.single_action_space, 60, n, seed=1)
    for k in range(60):
        ra = native.step(acts[k])
        rb = sync.step(acts[k])
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_allclose(ra[1], rb[1], rtol=1e-12)


def test_sb3_adapter_trains_and_evaluates() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from armbench.envs.sb3 import ArmSB3VecEnv

    venv = ArmSB3VecEnv(8, task="khan-tracking", normalize_actions=True, max_episode_steps=50)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (8, venv.venv.sim.obs_dim)
    norm = VecNormalize(VecMonitor(venv))
    model = PPO("MlpPolicy", norm, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    norm.training = False
    mean, _ = evaluate_policy(model, norm, n_eval_episodes=8)
    assert np.isfinite(mean)
    # terminal observations and TimeLimit flags follow SB3's convention
    venv.reset()
    for _ in range(49):
        _, _, dones, infos = venv.step(np.zeros((8, 2), np.float32))
        assert not dones.any()
    _, _, dones, infos = venv.step(np.zeros((8, 2), np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["terminal_observation"].shape == (venv.venv.sim.obs_dim,)
    assert venv.get_attr("render_mode") == [None] * 8
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 8


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_a_vector_step_hands_out_the_simulators_values_as_new_arrays(
    threads: int, mode: AutoresetMode
) -> None:
    """The compiled pass that builds a step's outputs gives what the numpy expressions on the
    simulator's arrays give, bit for bit, on one and two threads, in every autoreset mode, and
    hands out new arrays (a caller keeping them sees no later step)."""
    venv = ArmVectorEnv(
        num_envs=600, arm="khan", max_episode_steps=7, autoreset_mode=mode, num_threads=threads
    )
    sim = venv.sim
    acts = _actions(venv.single_action_space, 20, 600, seed=2)
    acts[:, ::5] *= 40.0  # some rows saturate (saturation != 0)
    venv.reset(seed=0)
    kept = None
    for k in range(20):
        obs, reward, term, trunc, info = venv.step(acts[k])
        if mode == AutoresetMode.SAME_STEP and k == 6:  # every row's episode ends at step 7
            assert info["_final_obs"].all()
        status = sim.status
        np.testing.assert_array_equal(obs, sim.obs)
        if "final_info" in info:  # SAME_STEP: the step's values before the reset of its ends
            before = info["final_info"]
            np.testing.assert_array_equal(term, before["diverged"])
            np.testing.assert_array_equal(trunc, np.rint(before["time"] / sim.task.dt) >= 7)
            assert not np.array_equal(before["state"], sim.x)
        else:
            np.testing.assert_array_equal(reward, sim.reward)
            np.testing.assert_array_equal(term, status != 0)
            np.testing.assert_array_equal(trunc, sim.steps >= 7)
        np.testing.assert_array_equal(info["state"], sim.x)
        np.testing.assert_array_equal(info["time"], sim.steps * sim.task.dt)
        np.testing.assert_array_equal(info["u_applied"], sim.u_applied)
        np.testing.assert_array_equal(info["saturation"], sim.u_cmd - sim.u_applied)
        np.testing.assert_array_equal(info["disturbance"], sim.d_applied)
        np.testing.assert_array_equal(info["diverged"], status != 0)
        np.testing.assert_array_equal(info["nonfinite"], status == 2)
        arrays = [obs, reward, term, trunc, *(info[key] for key in ("state", "time", "u_applied"))]
        for a in arrays:
            for b in (sim.obs, sim.reward, sim.x, sim.u_applied, sim.status, sim.steps):
                assert not np.shares_memory(a, b)
        if mode == AutoresetMode.DISABLED and (term | trunc).any():
            venv.reset(options={"reset_mask": term | trunc})
        if k == 3:
            kept = (obs.copy(), obs, info["state"].copy(), info["state"])
    assert kept is not None
    np.testing.assert_array_equal(kept[0], kept[1])  # unchanged by 16 later steps
    np.testing.assert_array_equal(kept[2], kept[3])
    assert np.any(info["saturation"] != 0.0)
