"""Draw one frame of each plant family for the environments guide: ``docs/render-families.png``.

Each plant runs a classical baseline from a fixed seed and the frame is taken mid-episode with
``render_mode="rgb_array"``, exactly as a user's ``env.render()`` would. Usage:
``python scripts/render_gallery.py [OUT.png]``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
from PIL import Image

import armbench  # noqa: F401
from armbench.baselines import make

# (env id, controller, seconds into the episode, reset options)
SHOTS = (
    ("armbench/KhanTracking-v0", "pd", 0.9, {}),
    ("armbench/MarquesInverted-v0", "marques-hinf", 1.0, {}),
    ("armbench/CS223ABlock-v0", "pd", 0.05, {"initial_state": [-0.6, 0.0]}),
)


def frame(env_id: str, controller: str, at_s: float, options: dict[str, object]) -> np.ndarray:
    """The ``rgb_array`` frame of ``controller`` on ``env_id`` after ``at_s`` seconds."""
    env = gym.make(env_id, render_mode="rgb_array")
    policy = make(controller, env.unwrapped)
    obs, _ = env.reset(seed=0, options=options or None)
    state, start = None, np.ones(1, dtype=bool)
    for _ in range(round(at_s / env.unwrapped.dt)):
        action, state = policy.predict(obs[None], state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, *_ = env.step(np.asarray(action, np.float32).reshape(-1))
    image = env.render()
    env.close()
    return np.asarray(image)


def main(argv: list[str]) -> int:
    """Write the gallery image."""
    default = Path(__file__).resolve().parents[1] / "docs" / "render-families.png"
    out = Path(argv[0]) if argv else default
    tiles = [frame(*shot) for shot in SHOTS]
    Image.fromarray(np.concatenate(tiles, axis=1)).save(out, optimize=True)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
