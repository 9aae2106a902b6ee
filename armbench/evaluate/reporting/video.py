"""Videos of an evaluation: the first seed of each case, every controller side by side.

``armbench evaluate --video`` writes one MP4 per episode case to ``OUT/videos/``, linked from
``report.md``. The videos are drawn from the first-seed ``trace`` every finished unit already
stores (time, true output, reference, applied input, input limit; see
:mod:`armbench.evaluate.run.runner`), with the env's own renderer
(:func:`armbench.envs.rendering.plant_renderer`) fed the stored states: nothing is simulated
again, so a video shows exactly the scored episode, and the units, their fingerprints and the
numbers are the same with or without ``--video``.

Every panel shares one time axis: frame ``i`` shows each controller's latest stored sample at
``t = i / fps`` (the trace keeps at most ~1000 samples an episode: every sample of a 1 ms,
6 s episode's every 6th step, 6 ms apart, finer than a 25 fps frame). A controller whose
episode ended early (the arm left its safe region or the controller diverged) keeps its last
state, captioned ``lost at ... s``; a unit that ended in an error has no trace and no panel
(named in the report). Encoding uses moviepy (``armbench[render]``), the library Gymnasium's
``RecordVideo`` uses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium.error import DependencyNotInstalled

from armbench.envs.models import make_model
from armbench.envs.rendering import ArmRenderer, plant_renderer
from armbench.evaluate.run.runner import Unit, UnitResult, make_executor

VIDEO_DIR = "videos"
_BORDER = (160, 160, 160)


@dataclass(frozen=True)
class VideoOptions:
    """How the evaluation videos are drawn.

    Attributes
    ----------
    fps : float
        Frames per second of video, which plays in real time (default 25).
    panel_px : int
        Width and height of each controller's panel [px], even (H.264 needs even sizes).
    columns : int
        Panels per row at most.
    """

    fps: float = 25.0
    panel_px: int = 300
    columns: int = 4

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 120.0):
            raise ValueError(f"VideoOptions.fps must be in [1, 120] Hz, got {self.fps!r}")
        if not (isinstance(self.panel_px, int) and self.panel_px >= 64 and self.panel_px % 2 == 0):
            raise ValueError(
                f"VideoOptions.panel_px must be an even integer >= 64, got {self.panel_px!r}"
            )
        if not (isinstance(self.columns, int) and self.columns >= 1):
            raise ValueError(f"VideoOptions.columns must be an integer >= 1, got {self.columns!r}")


@dataclass(frozen=True)
class Video:
    """One written video: a case's first seed, its controllers side by side.

    ``path`` is relative to the results directory; ``duration_s = frames / fps`` is the
    longest episode of the case, ``t_end``, to a frame (``frames = floor(t_end * fps)``, frame
    ``i`` at ``t = i / fps``): the whole episode (``max_episode_steps * dt``) unless every
    controller lost it.
    """

    scenario: str
    path: str
    controllers: tuple[str, ...]
    missing: tuple[str, ...]  # controllers of the case whose unit has no trace (an error)
    unit_keys: tuple[str, ...]
    frames: int
    fps: float
    duration_s: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (stored in ``run.json`` for ``armbench report``)."""
        return asdict(self)


@dataclass(frozen=True)
class _Panel:
    """One controller's stored first-seed episode, in the renderer's units."""

    name: str
    t: npt.NDArray[np.float64]  # (m,) s
    q: npt.NDArray[np.float64]  # (m, n) rad or m
    q_ref: npt.NDArray[np.float64]  # (m, n)
    u: npt.NDArray[np.float64]  # (m, n) input units
    u_max: npt.NDArray[np.float64]  # (n,)
    lost: bool


def _panel(name: str, trace: dict[str, Any], output_gain: float, lost: bool) -> _Panel:
    t = np.asarray(trace["t"], dtype=np.float64)
    m = t.size
    y = np.asarray(trace["y"], dtype=np.float64).reshape(m, -1)
    return _Panel(
        name,
        t,
        y / output_gain,
        np.asarray(trace["r"], dtype=np.float64).reshape(m, -1) / output_gain,
        np.asarray(trace["u"], dtype=np.float64).reshape(m, -1),
        np.asarray(trace["u_max"], dtype=np.float64).reshape(-1),
        lost,
    )


def _lost(result: UnitResult, seed: int) -> bool:
    """Whether the episode of ``seed`` was lost (left the safe region, or diverged)."""
    return any(
        r["metric"] == "diverged" and r["seed"] == seed and r["value"] == 1.0 for r in result.rows
    )


def _draw(
    renderer: ArmRenderer, panel: _Panel, time_s: float
) -> npt.NDArray[np.uint8]:  # one panel's frame at time_s
    j = max(0, int(np.searchsorted(panel.t, time_s + 1e-9, side="right")) - 1)
    caption = panel.name
    if panel.lost and time_s > panel.t[-1] + 1e-9:
        caption += f" (lost at {panel.t[-1]:.2f} s)"
    frame = renderer.draw(panel.q[j], panel.q_ref[j], panel.u[j], panel.u_max, time_s, caption)
    if frame is None:  # an rgb_array renderer always returns a frame
        raise RuntimeError("the video renderer returned no frame")
    return frame


def _grid(frames: list[npt.NDArray[np.uint8]], columns: int, px: int) -> npt.NDArray[np.uint8]:
    cols = min(columns, len(frames))
    rows = -(-len(frames) // cols)
    out = np.full((rows * px, cols * px, 3), 255, dtype=np.uint8)
    for k, frame in enumerate(frames):
        r, c = divmod(k, cols)
        out[r * px : (r + 1) * px, c * px : (c + 1) * px] = frame
    out[px::px, :] = _BORDER  # one-pixel lines between the panels
    out[:, px::px] = _BORDER
    return out


def file_name(label: str) -> str:
    """A file-name-safe name for a scenario label (``name/case`` -> ``name__case.mp4``)."""
    readable = label.replace("/", "__").replace(" ", "_")
    return "".join(c if c.isalnum() or c in "._-+" else "_" for c in readable) + ".mp4"


def require_video_dependencies() -> None:
    """Raise ``DependencyNotInstalled`` unless pygame and moviepy (``armbench[render]``) import.

    :func:`armbench.evaluate.evaluate` calls it before any unit runs when videos are asked for.
    """
    for module in ("pygame", "moviepy"):
        try:
            __import__(module)
        except ImportError as e:
            raise DependencyNotInstalled(
                f"{module} is not installed and videos need it; run "
                '`pip install "armbench[render]"`'
            ) from e


def write_case_video(
    path: Path,
    unit: Unit,
    entries: Sequence[tuple[str, dict[str, Any], bool]],
    options: VideoOptions = VideoOptions(),
) -> tuple[int, float]:
    """Write the video of one case: ``entries`` are ``(controller, trace, lost)``.

    Returns ``(frames, duration_s)``.
    """
    try:
        from moviepy.video.VideoClip import VideoClip
    except ImportError as e:
        raise DependencyNotInstalled(
            'moviepy is not installed, run `pip install "armbench[render]"`'
        ) from e
    config = unit.scenario.config(unit.case)
    gain = make_model(config.plant, **config.params).output_gain
    panels = [_panel(name, trace, gain, lost) for name, trace, lost in entries]
    renderer = plant_renderer(config, "rgb_array", options.fps, screen_size=options.panel_px)
    # the whole episode when one was played to the end (the trace's last sample may be a few
    # steps short of it), else the last lost episode's end
    played = config.max_episode_steps * config.dt
    t_end = played if not all(p.lost for p in panels) else max(float(p.t[-1]) for p in panels)
    fps = options.fps
    frames = max(1, math.floor(t_end * fps + 1e-9))  # at t = 0, 1/fps, ... < t_end

    def frame_at(t: float) -> npt.NDArray[np.uint8]:
        i = min(frames - 1, round(t * fps))  # moviepy asks for t = i / fps
        tiles = [_draw(renderer, p, i / fps) for p in panels]
        return _grid(tiles, options.columns, options.panel_px)

    # moviepy writes int(duration * fps) frames: the half frame keeps rounding off that count
    clip = VideoClip(frame_at, duration=(frames + 0.5) / fps)
    try:
        clip.write_videofile(
            str(path), fps=fps, codec="libx264", audio=False, logger=None, preset="faster"
        )
    finally:
        clip.close()
        renderer.close()
    return frames, frames / fps


def write_videos(
    out_dir: Path,
    units: Sequence[Unit],
    results: Sequence[UnitResult],
    options: VideoOptions = VideoOptions(),
    jobs: int = 1,
) -> list[Video]:
    """Write one video per episode case of a finished run into ``out_dir/videos``.

    Parameters
    ----------
    out_dir : Path
        The results directory.
    units, results : sequence
        The run's units and their results, in the same order (what
        :func:`armbench.evaluate.run.runner.run_units` returns).
    options : VideoOptions, optional
        Frame rate and panel layout.
    jobs : int, optional
        Worker processes drawing the cases in parallel (default 1: in this process).

    Returns
    -------
    list of Video
        The written videos, in the order of the cases.
    """
    if len(units) != len(results):
        raise ValueError(f"got {len(units)} units but {len(results)} results; pass both of a run")
    cases: dict[str, list[tuple[Unit, UnitResult]]] = {}
    for unit, result in zip(units, results, strict=True):
        if unit.scenario.kind == "episode":
            cases.setdefault(unit.label, []).append((unit, result))
    folder = out_dir / VIDEO_DIR
    todo = []
    for label, pairs in cases.items():
        ok = [(u, r) for u, r in pairs if r.trace]
        if ok:
            entries = [(u.controller.name, r.trace or {}, _lost(r, u.seeds[0])) for u, r in ok]
            todo.append((label, pairs, ok, folder / file_name(label), entries))
    if not todo:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    args = [(path, ok[0][0], entries, options) for _, _, ok, path, entries in todo]
    if jobs > 1 and len(todo) > 1:
        pool = make_executor(jobs, len(todo))
        try:
            written = list(pool.map(write_case_video, *zip(*args, strict=True)))
        finally:
            pool.shutdown()
    else:
        written = [write_case_video(*a) for a in args]
    return [
        Video(
            label,
            f"{VIDEO_DIR}/{path.name}",
            tuple(u.controller.name for u, _ in ok),
            tuple(u.controller.name for u, r in pairs if not r.trace),
            tuple(u.key for u, _ in ok),
            frames,
            options.fps,
            duration,
        )
        for (label, pairs, ok, path, _), (frames, duration) in zip(todo, written, strict=True)
    ]


def videos_markdown(videos: Sequence[dict[str, Any]]) -> list[str]:
    """The report's lines linking the videos (``Video.to_json`` dicts from ``run.json``)."""
    if not videos:
        return []
    lines = [
        "## Videos",
        "",
        "The first seed of each case, every controller side by side on one time axis (real "
        "time; the reference drawn light, inputs in orange, red when saturated).",
        "",
    ]
    for v in videos:
        missing = f"; no trace (error): {', '.join(v['missing'])}" if v.get("missing") else ""
        lines.append(
            f"- [{v['scenario']}]({v['path']}) ({v['duration_s']:.1f} s: "
            f"{', '.join(v['controllers'])}{missing})"
        )
    return [*lines, ""]
