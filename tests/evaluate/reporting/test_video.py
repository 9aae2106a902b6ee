"""``armbench evaluate --video``: real-time videos of the first seeds, drawn from stored traces."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from armbench.cli import main
from armbench.evaluate.reporting.video import (
    VideoOptions,
    file_name,
    videos_markdown,
    write_case_video,
    write_videos,
)
from armbench.evaluate.run.controllers import resolve
from armbench.evaluate.run.runner import Unit, UnitResult
from armbench.evaluate.spec.scenarios import get_scenario

pytest.importorskip("pygame")
pytest.importorskip("moviepy")

FPS = VideoOptions().fps
PANEL = VideoOptions().panel_px


def _read(path: Path) -> tuple[list[np.ndarray], float, float]:
    from moviepy.video.io.VideoFileClip import VideoFileClip

    clip = VideoFileClip(str(path))
    try:
        return list(clip.iter_frames()), float(clip.fps), float(clip.duration)
    finally:
        clip.close()


def _blue_columns(frame: np.ndarray) -> np.ndarray:
    """Columns of the block's fill (40, 90, 170), with a margin for the lossy codec."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return np.nonzero((b > 130) & (r < 90) & (g < 130) & (b - r > 80))[1]


def test_evaluate_video_writes_real_time_videos_linked_from_the_report(tmp_path: Path) -> None:
    args = ["evaluate", "--scenarios", "block-coulomb-disturbance,rr-hold-disturbance"]
    args += [
        "--controllers",
        "pd,lqr",
        "--seeds",
        "1",
        "--jobs",
        "1",
        "--no-progress",
        "--no-figures",
    ]
    assert main([*args, "--out", str(tmp_path)]) == 0
    assert not (tmp_path / "videos").exists()  # off by default
    assert "## Videos" not in (tmp_path / "report.md").read_text()
    csv = (tmp_path / "results.csv").read_bytes()

    assert main([*args, "--out", str(tmp_path), "--video"]) == 0
    assert (tmp_path / "results.csv").read_bytes() == csv  # the same units, reused
    report = (tmp_path / "report.md").read_text()
    meta = json.loads((tmp_path / "run.json").read_text())
    assert len(meta["videos"]) == 2
    for name in ("block-coulomb-disturbance", "rr-hold-disturbance"):
        config = get_scenario(name).config(get_scenario(name).cases[0])
        episode_s = config.max_episode_steps * config.dt  # nobody is lost here
        path = tmp_path / "videos" / file_name(name)
        assert f"](videos/{path.name})" in report
        frames, fps, duration = _read(path)
        assert fps == FPS
        assert len(frames) == math.floor(episode_s * FPS)
        assert duration == pytest.approx(episode_s, abs=1.0 / FPS)
        assert frames[0].shape == (PANEL, 2 * PANEL, 3)  # pd and lqr side by side
    # `armbench report` keeps the links (they live in run.json)
    assert main(["report", str(tmp_path), "--full"]) == 0
    assert "](videos/rr-hold-disturbance.mp4)" in (tmp_path / "report.md").read_text()


def _block_unit() -> Unit:
    sc = get_scenario("block-coulomb-disturbance")
    return Unit(resolve("pd"), sc, sc.cases[0], (0,))


def _ramp_trace(t_end: float) -> dict[str, list[float] | list[list[float]]]:
    t = np.round(np.arange(1, round(t_end / 0.005) + 1) * 0.005, 6)  # 5 ms samples
    x = -0.5 + 0.5 * t  # m: from -0.5 m at t = 0, through 0 at t = 1 s
    return {
        "t": t.tolist(),
        "y": x[:, None].tolist(),
        "r": np.zeros((t.size, 1)).tolist(),
        "u": np.zeros((t.size, 1)).tolist(),
        "u_max": [100.0],
    }


def test_video_frames_show_the_stored_trace(tmp_path: Path) -> None:
    """The block's drawn position in frame i is the trace's x at t = i / fps."""
    path = tmp_path / "ramp.mp4"
    # the scenario's episodes last 3 s; one played to the end, one lost at 1 s
    entries = [("ramp", _ramp_trace(3.0), False), ("short", _ramp_trace(1.0), True)]
    n, duration = write_case_video(path, _block_unit(), entries)
    frames, fps, read_duration = _read(path)
    assert (n, len(frames)) == (75, 75)
    assert duration == read_duration == pytest.approx(3.0)
    px_per_m = 0.75 * (PANEL / 2) / 1.0  # rail half-length 1 m
    for i in (0, 12, 25, 37, 49, 62):
        t = i / fps
        x = -0.5 + 0.5 * max(t, 0.005)  # frame times are on samples; frame 0 shows the first
        cols = _blue_columns(frames[i][:, :PANEL])
        assert cols.mean() == pytest.approx(PANEL / 2 + x * px_per_m, abs=2.0)
        if t > 1.0:  # the short episode keeps its last state (x = 0 at 1 s)
            short = _blue_columns(frames[i][:, PANEL:])
            assert short.mean() == pytest.approx(PANEL / 2, abs=2.0)


def test_write_videos_skips_traceless_units_and_names_them(tmp_path: Path) -> None:
    unit = _block_unit()
    other = Unit(resolve("lqr"), unit.scenario, unit.case, (0,))
    ok = UnitResult(unit.key, "f", "ok", "", [], 0.0, 0, _ramp_trace(0.5))
    failed = UnitResult(other.key, "f", "error", "boom", [], 0.0, 0, None)
    (video,) = write_videos(tmp_path, [unit, other], [ok, failed])
    assert (video.controllers, video.missing, video.frames) == (("pd",), ("lqr",), 75)
    assert (tmp_path / video.path).is_file()
    (line,) = [ln for ln in videos_markdown([video.to_json()]) if ln.startswith("- ")]
    assert "no trace (error): lqr" in line and f"]({video.path})" in line
    assert write_videos(tmp_path / "none", [other], [failed]) == []
    assert videos_markdown([]) == []
    with pytest.raises(ValueError, match=r"got 2 units but 1 results"):
        write_videos(tmp_path, [unit, other], [ok])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": 0.0}, r"fps must be in \[1, 120\] Hz, got 0\.0"),
        ({"panel_px": 301}, r"panel_px must be an even integer >= 64, got 301"),
        ({"columns": 0}, r"columns must be an integer >= 1, got 0"),
    ],
)
def test_video_options_validation(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        VideoOptions(**kwargs)  # type: ignore[arg-type]


def test_video_without_moviepy_fails_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    from gymnasium.error import DependencyNotInstalled

    from armbench.evaluate import evaluate

    monkeypatch.setitem(sys.modules, "moviepy", None)
    with pytest.raises(
        DependencyNotInstalled, match=r"moviepy is not installed.*armbench\[render\]"
    ):
        evaluate(
            scenarios=["block-coulomb-disturbance"],
            controllers=["pd"],
            video=True,
            seeds=1,
            jobs=1,
            out_dir=tmp_path,
        )
    assert not (tmp_path / "units").exists()
