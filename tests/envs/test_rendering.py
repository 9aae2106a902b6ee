"""Tests for :mod:`armbench.envs.rendering`."""

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"

import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from armbench.envs import rendering
from armbench.envs.rendering import ArmRenderer

SIZE = 200
LENGTHS = {"two-link": (1.0, 1.0), "single-axis": (1.0,)}
N = {"two-link": 2, "single-axis": 1}


def _renderer(geometry: str, **kwargs: object) -> ArmRenderer:
    return ArmRenderer(geometry, LENGTHS[geometry], "rgb_array", screen_size=SIZE, **kwargs)  # type: ignore[arg-type]


def _frame(
    r: ArmRenderer,
    q: list[float],
    q_ref: list[float] | None = None,
    u: list[float] | None = None,
    t: float = 0.0,
) -> np.ndarray:
    n = len(q)
    img = r.draw(
        np.asarray(q, dtype=np.float64),
        None if q_ref is None else np.asarray(q_ref, dtype=np.float64),
        np.zeros(n) if u is None else np.asarray(u, dtype=np.float64),
        np.ones(n),
        t,
    )
    assert img is not None
    return img


@pytest.mark.parametrize("geometry", ["two-link", "single-axis"])
def test_rgb_array_shape_and_dtype(geometry: str) -> None:
    r = _renderer(geometry)
    img = _frame(r, [0.3] * N[geometry], u=[0.5] * N[geometry], t=1.25)
    assert img.shape == (SIZE, SIZE, 3)
    assert img.dtype == np.uint8
    assert img.flags["C_CONTIGUOUS"]
    r.close()


@pytest.mark.parametrize("geometry", ["two-link", "single-axis"])
def test_image_changes_with_q_ref_and_u(geometry: str) -> None:
    r = _renderer(geometry)
    n = N[geometry]
    base = _frame(r, [0.3] * n)
    assert not np.array_equal(base, _frame(r, [1.3] * n))
    assert not np.array_equal(base, _frame(r, [0.3] * n, q_ref=[2.0] * n))
    assert not np.array_equal(base, _frame(r, [0.3] * n, u=[0.4] * n))
    # Removing the ghost again restores the original picture exactly.
    assert np.array_equal(base, _frame(r, [0.3] * n))
    # Saturated input is drawn in a different colour than a slightly smaller one.
    assert not np.array_equal(_frame(r, [0.3] * n, u=[0.99] * n), _frame(r, [0.3] * n, u=[5.0] * n))


def _pixel_along_vertical(fraction: float, up: bool) -> tuple[int, int]:
    """(row, col) of the pixel ``fraction`` of the arm length above/below the centre."""
    centre = SIZE / 2
    reach = rendering._REACH_FRACTION * SIZE / 2
    offset = fraction * reach
    row = round(centre - offset) if up else round(centre + offset)
    return row, round(centre)


def test_two_link_pixel_geometry() -> None:
    r = _renderer("two-link")
    row, col = _pixel_along_vertical(0.75, up=True)
    up = _frame(r, [np.pi / 2, 0.0])
    flat = _frame(r, [0.0, 0.0])
    assert tuple(up[row, col]) == rendering._LINK_COLOR
    assert tuple(flat[row, col]) == rendering._BACKGROUND_COLOR
    # Unwrapped angles give the same picture.
    assert np.array_equal(up, _frame(r, [np.pi / 2 + 6 * np.pi, -4 * np.pi]))


def test_single_axis_pixel_geometry() -> None:
    r = _renderer("single-axis")
    below = _pixel_along_vertical(0.75, up=False)
    above = _pixel_along_vertical(0.75, up=True)
    down = _frame(r, [0.0])
    upright = _frame(r, [np.pi])
    assert tuple(down[below]) == rendering._LINK_COLOR
    assert tuple(down[above]) == rendering._BACKGROUND_COLOR
    assert tuple(upright[above]) == rendering._LINK_COLOR
    assert tuple(upright[below]) == rendering._BACKGROUND_COLOR


@pytest.mark.parametrize("geometry", ["two-link", "single-axis"])
def test_large_finite_values(geometry: str) -> None:
    r = _renderer(geometry)
    n = N[geometry]
    img = r.draw(np.full(n, 1e12), np.full(n, -1e15), np.full(n, 1e300), np.full(n, 1e-300), 1e9)
    assert img is not None and img.shape == (SIZE, SIZE, 3)
    img = r.draw(np.zeros(n), None, np.full(n, -3.0), np.zeros(n))
    assert img is not None


def test_human_mode_with_dummy_driver() -> None:
    r = ArmRenderer("two-link", (0.5, 0.4), "human", fps=1000, screen_size=SIZE)
    for k in range(3):
        assert (
            r.draw(np.array([0.1 * k, 0.2]), np.array([0.0, 0.0]), np.ones(2), np.ones(2)) is None
        )
    r.close()
    r.close()


def test_close_before_draw() -> None:
    r = ArmRenderer("single-axis", (1.0,), "human")
    r.close()
    r.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"geometry": "three-link"}, r"geometry.*'three-link'"),
        ({"render_mode": "ansi"}, r"render_mode.*'ansi'"),
        ({"link_lengths": (1.0,)}, r"link_lengths must have 2 entries.*got 1"),
        ({"geometry": "single-axis"}, r"link_lengths must have 1 entries.*got 2"),
        ({"link_lengths": (1.0, 0.0)}, r"link_lengths must be finite and > 0.*0\.0"),
        ({"link_lengths": (-1.0, 1.0)}, r"link_lengths must be finite and > 0.*-1\.0"),
    ],
)
def test_constructor_validation(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {
        "geometry": "two-link",
        "link_lengths": (1.0, 1.0),
        "render_mode": "rgb_array",
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ArmRenderer(**args)  # type: ignore[arg-type]


def test_draw_validates_shapes() -> None:
    r = _renderer("two-link")
    with pytest.raises(ValueError, match=r"q must have 2 entries"):
        r.draw(np.zeros(3), None, np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match=r"u_max must have 2 entries"):
        r.draw(np.zeros(2), None, np.zeros(2), np.ones(1))


def test_font_unavailable(monkeypatch: pytest.MonkeyPatch) -> None:
    import pygame

    def _fail() -> None:
        raise pygame.error("no fonts")

    monkeypatch.setattr(pygame.font, "init", _fail)
    r = _renderer("two-link")
    assert _frame(r, [0.0, 0.0], t=3.0).shape == (SIZE, SIZE, 3)


def test_missing_pygame(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(DependencyNotInstalled, match="pip install"):
        ArmRenderer("two-link", (1.0, 1.0), "rgb_array")


@pytest.mark.parametrize("size", [200, 201, 203])
def test_frame_is_the_surface_in_rgb_whatever_the_row_padding(size: int) -> None:
    import pygame

    r = ArmRenderer("two-link", (1.0, 1.0), "rgb_array", screen_size=size)
    img = r.draw(np.array([0.4, 0.9]), np.array([0.0, 0.5]), np.array([0.5, -2.0]), np.ones(2))
    assert img is not None and img.shape == (size, size, 3)
    expected = np.frombuffer(pygame.image.tobytes(r._surf, "RGB"), np.uint8)  # pygame's own
    assert np.array_equal(img, expected.reshape(size, size, 3))
    assert len({tuple(p) for p in img.reshape(-1, 3)}) > 5  # a real picture, not one colour
