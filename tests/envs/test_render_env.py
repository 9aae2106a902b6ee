"""Rendering through the environments: frame timing, videos, each plant drawn as itself."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401  (registers the ids)
from armbench.envs import rendering
from armbench.envs.registration import env_entries
from armbench.envs.rendering import ArmRenderer, plant_renderer
from armbench.envs.tasks import DEFAULT_TASK_OF_PLANT, TASKS, get_task

pytest.importorskip("pygame")

ALL_IDS = [e.id for e in env_entries()]
# Independent of the code: the control period of each id's task (tasks.py's table) in seconds.
PERIOD_S = {
    "armbench/TwoLinkArm-v0": 0.01,  # bhadra-upright
    "armbench/OneLinkArm-v0": 0.001,  # marques-stable
    "armbench/BhadraUpright-v0": 0.01,
    "armbench/KhanTracking-v0": 0.01,
    "armbench/MarquesStable-v0": 0.001,
    "armbench/MarquesInverted-v0": 0.001,
    "armbench/BhadraUpright-v1": 0.01,  # the -v1 ids differ from -v0 by their reward only
    "armbench/KhanTracking-v1": 0.01,
    "armbench/MarquesStable-v1": 0.001,
    "armbench/MarquesInverted-v1": 0.001,
    "armbench/TextbookRR-v0": 0.005,
    "armbench/CS223ABlock-v0": 0.001,
    "armbench/CS223ABlockCoulomb-v0": 0.001,
}


def test_period_table_covers_every_id() -> None:
    assert set(PERIOD_S) == set(ALL_IDS)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_render_fps_plays_in_real_time(env_id: str) -> None:
    """Frames drawn per simulated second equal ``render_fps``; 20-30 ms apart when skipping."""
    dt = PERIOD_S[env_id]
    env = gym.make(env_id, render_mode="rgb_array_list")
    base = env.unwrapped
    assert base.dt == dt
    fps = base.metadata["render_fps"]
    k = base.render_every
    assert fps == pytest.approx(1.0 / (k * dt), rel=1e-12)
    assert 0.02 <= k * dt < 0.03  # a sensible frame interval (the periods here are <= 20 ms)
    env.reset(seed=0)
    n_steps = round(1.0 / dt)  # one simulated second
    frames = env.render()
    for _ in range(n_steps):
        env.step(np.zeros(env.action_space.shape, np.float32))
        frames += env.render()
    assert len(frames) == 1 + fps  # the reset frame, then one per 1/fps s
    assert env.render() == []  # taken frames are forgotten
    env.close()
    # rgb_array: the caller takes one frame per step, so they play at 1/dt
    assert gym.make(env_id, render_mode="rgb_array").unwrapped.metadata["render_fps"] == round(
        1.0 / dt
    )
    assert gym.make(env_id, render_mode="human").unwrapped.metadata["render_fps"] == fps


def test_render_fps_follows_an_overridden_period() -> None:
    env = gym.make("armbench/KhanTracking-v0", dt=0.003, render_mode="rgb_array_list").unwrapped
    assert env.render_every == 7  # round(20 / 3)
    assert env.metadata["render_fps"] == pytest.approx(1.0 / 0.021)
    slow = gym.make("armbench/KhanTracking-v0", dt=0.05, render_mode="human").unwrapped
    assert (slow.render_every, slow.metadata["render_fps"]) == (1, 20)


def test_render_every_rule_and_validation() -> None:
    assert [rendering.render_every(dt) for dt in (0.001, 0.005, 0.01, 0.02, 0.04)] == [
        20,
        4,
        2,
        1,
        1,
    ]
    with pytest.raises(ValueError, match=r"dt must be a finite control period > 0"):
        rendering.render_every(0.0)
    with pytest.raises(ValueError, match=r"frame_interval must be finite and > 0"):
        rendering.render_every(0.01, frame_interval=float("nan"))


def _read_back(path: Path) -> tuple[int, float, float]:
    from moviepy.video.io.VideoFileClip import VideoFileClip

    clip = VideoFileClip(str(path))
    try:
        return sum(1 for _ in clip.iter_frames()), float(clip.fps), float(clip.duration)
    finally:
        clip.close()


@pytest.mark.parametrize(
    ("env_id", "mode", "fps", "every"),
    [
        ("armbench/KhanTracking-v0", "rgb_array_list", 50, 2),  # two-link
        ("armbench/KhanTracking-v0", "rgb_array", 100, 1),
        ("armbench/MarquesStable-v0", "rgb_array_list", 50, 20),  # one rotary link
        ("armbench/CS223ABlock-v0", "rgb_array_list", 50, 20),  # block on a rail
    ],
)
def test_record_video_duration(
    tmp_path: Path, env_id: str, mode: str, fps: int, every: int
) -> None:
    """Gymnasium's RecordVideo (moviepy, from armbench[render]) writes a real-time video."""
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    dt = PERIOD_S[env_id]
    n_steps = round(0.4 / dt)  # 0.4 s episodes
    env = RecordVideo(
        gym.make(env_id, render_mode=mode, max_episode_steps=n_steps),
        str(tmp_path / "videos"),
        episode_trigger=lambda _: True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        done = terminated or truncated
    env.close()  # saves the recording
    (video,) = sorted((tmp_path / "videos").glob("*.mp4"))
    frames, got_fps, duration = _read_back(video)
    assert got_fps == fps
    assert frames == 1 + n_steps // every  # the reset frame and one per `every` steps
    assert duration == pytest.approx(frames / fps, abs=0.5 / fps)
    assert duration == pytest.approx(0.4, abs=1.5 / fps)  # plays in real time


def _block_columns(frame: np.ndarray) -> np.ndarray:
    """Columns of the pixels in the block's fill colour."""
    return np.nonzero(np.all(frame == rendering._LINK_COLOR, axis=-1))[1]


def test_block_drawn_on_a_rail_moves_with_x() -> None:
    """The block's drawn centre is at ``centre + x * px_per_m`` on a fixed row, for each x."""
    env = gym.make("armbench/CS223ABlock-v0", render_mode="rgb_array").unwrapped
    size = 500
    half = 1.0  # rail half-length: max(1 m, 2 * (0 + 0.5 m)) for the task's starting spread
    px_per_m = 0.75 * (size / 2) / half
    rows = set()
    for x in (-0.8, -0.3, 0.0, 0.25, 0.7):
        env.reset(seed=0, options={"initial_state": [x, 0.0]})
        frame = env.render()
        cols = _block_columns(frame)
        assert cols.size > 100
        assert cols.mean() == pytest.approx(size / 2 + x * px_per_m, abs=1.0)
        ys = np.nonzero(np.all(frame == rendering._LINK_COLOR, axis=-1))[0]
        rows.add((int(ys.min()), int(ys.max())))
    assert len(rows) == 1  # horizontal motion only: a pendulum's bob would change rows
    env.close()


def test_block_beyond_the_rail_is_pinned_and_flagged() -> None:
    r = ArmRenderer("rail", (1.0,), "rgb_array", screen_size=200)
    inside = r.draw(np.array([1.0]), None, np.zeros(1), np.ones(1))
    beyond = r.draw(np.array([3.0]), None, np.zeros(1), np.ones(1))
    assert inside is not None and beyond is not None
    assert _block_columns(beyond).max() <= _block_columns(inside).max()
    assert np.any(np.all(beyond == rendering._SATURATED_COLOR, axis=-1))
    assert not np.any(np.all(inside == rendering._SATURATED_COLOR, axis=-1))


def test_block_force_arrow_points_along_the_force() -> None:
    r = ArmRenderer("rail", (1.0,), "rgb_array", screen_size=200)
    centre = r.rail_column(0.0)
    for u, side in ((0.5, 1), (-0.5, -1)):
        frame = r.draw(np.array([0.0]), None, np.array([u]), np.ones(1))
        assert frame is not None
        cols = np.nonzero(np.all(frame == rendering._INPUT_COLOR, axis=-1))[1]
        arrow = cols[np.abs(cols - centre) > 20]  # away from the bar under the rail's centre
        assert arrow.size > 0 and np.all(np.sign(arrow - centre) == side)


class _RecordingFont:
    """Stands in for a pygame font and remembers every text drawn."""

    def __init__(self, font: Any) -> None:
        self.font, self.texts = font, []

    def render(self, text: str, *args: Any) -> Any:
        self.texts.append(text)
        return self.font.render(text, *args)


# Independent table: what each plant's actuator input is.
INPUT_UNIT = {
    "bhadra-upright": "N m",
    "khan-tracking": "N m",
    "textbook-rr": "N m",
    "marques-stable": "V",
    "marques-inverted": "V",
    "cs223a-block": "N",
    "cs223a-block-coulomb": "N",
}
GEOMETRY = {
    "bhadra-upright": "two-link",
    "khan-tracking": "two-link",
    "textbook-rr": "two-link",
    "marques-stable": "single-axis",
    "marques-inverted": "single-axis",
    "cs223a-block": "rail",
    "cs223a-block-coulomb": "rail",
}


@pytest.mark.parametrize("task", sorted(TASKS))
def test_input_label_unit_and_no_negative_zero(task: str) -> None:
    assert set(INPUT_UNIT) == set(TASKS) == set(GEOMETRY)
    r = plant_renderer(get_task(task), "rgb_array", screen_size=200)
    assert r.geometry == GEOMETRY[task]
    assert r._font is not None
    font = _RecordingFont(r._font)
    r._font = font
    n = 2 if GEOMETRY[task] == "two-link" else 1
    r.draw(np.zeros(n), np.zeros(n), np.full(n, -0.0), np.ones(n))
    labels = [t for t in font.texts if t.startswith("u")]
    assert labels == [f"u{j + 1} = +0 {INPUT_UNIT[task]}" for j in range(n)]
    font.texts.clear()
    r.draw(np.full(n, -1e-5), np.zeros(n), np.full(n, -2.5), np.ones(n))
    assert f"u1 = -2.5 {INPUT_UNIT[task]}" in font.texts
    assert not any("-0 " in t or "-0.000" in t for t in font.texts), font.texts
    if GEOMETRY[task] == "rail":
        assert "x = +0.000 m   r = +0.000 m" in font.texts  # position readable, in m


def test_every_plant_has_a_task_and_a_drawing() -> None:
    assert set(DEFAULT_TASK_OF_PLANT) == set(rendering_plants())


def rendering_plants() -> list[str]:
    from armbench.envs.params import PARAMETER_SETS, PLANT_QUANTITIES

    assert set(PLANT_QUANTITIES) == set(PARAMETER_SETS)
    return list(PLANT_QUANTITIES)


def test_plant_quantities_unknown_name() -> None:
    from armbench.envs.params import plant_quantities

    with pytest.raises(ValueError, match=r"unknown parameter set 'marquez'.*did you mean"):
        plant_quantities("marquez")
