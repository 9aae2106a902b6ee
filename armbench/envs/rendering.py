"""Pygame renderer for the armbench plants: each drawn as what it is.

The renderer follows the style of Gymnasium's classic-control environments:
pygame is imported lazily (in :class:`ArmRenderer`'s constructor) so that the
package can be used without it, and the same drawing code serves both the
``"rgb_array"`` (offscreen surface) and ``"human"`` (window) render modes.

Three geometries: a two-link arm (``bhadra``, ``khan``, ``textbook-rr``), a
single rotary link with a weight at its tip (``marques``), and a block sliding
on a rail, tied to ``x = 0`` by a spring (the [CS223A] blocks).
:func:`plant_renderer` picks the geometry, sizes and input unit of a task's
plant (from :data:`armbench.envs.params.PLANT_QUANTITIES`); :func:`render_every`
is the frame-skipping rule the environments use.

Physics coordinates have *y* pointing up; they are flipped to screen
coordinates (y down) only when converting to pixels.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
from gymnasium.error import DependencyNotInstalled

if TYPE_CHECKING:
    from armbench.envs.tasks import TaskConfig

Geometry = Literal["two-link", "single-axis", "rail"]
_GEOMETRIES: dict[str, int] = {"two-link": 2, "single-axis": 1, "rail": 1}
_RENDER_MODES = ("human", "rgb_array")

#: The frame interval the environments aim for when they choose the frames [s]: 20 ms, i.e.
#: 50 frames per simulated second (see :func:`render_every`).
FRAME_INTERVAL_S = 0.02

# Colours (RGB).
_BACKGROUND_COLOR = (255, 255, 255)
_LINK_COLOR = (40, 90, 170)
_GHOST_COLOR = (185, 200, 225)
_JOINT_COLOR = (60, 60, 60)
_WEIGHT_COLOR = (20, 40, 90)
_INPUT_COLOR = (235, 140, 20)
_SATURATED_COLOR = (215, 25, 25)
_TRACK_COLOR = (200, 200, 200)
_TEXT_COLOR = (0, 0, 0)

_REACH_FRACTION = 0.75  # fraction of the half-window covered by the stretched arm / the rail
_ARC_SPAN = 0.75 * np.pi  # arc angle (rad) drawn for |u| = u_max
_RAIL_ROW = 0.55  # rail height as a fraction of the window height (from the top)
_BLOCK_WIDTH = 0.2  # block width as a fraction of the rail half-length
_ARROW_FRACTION = 0.3  # force arrow length for |u| = u_max, fraction of the window width


def render_every(dt: float, frame_interval: float = FRAME_INTERVAL_S) -> int:
    """Control steps per drawn frame: ``max(1, round(frame_interval / dt))``.

    Parameters
    ----------
    dt : float
        Control period [s], > 0.
    frame_interval : float, optional
        Wanted time between frames [s] (default :data:`FRAME_INTERVAL_S`, 20 ms).

    Returns
    -------
    int
        ``k >= 1``: one frame every ``k`` steps, ``1 / (k dt)`` frames per simulated second.

    Examples
    --------
    >>> render_every(0.001), render_every(0.005), render_every(0.01), render_every(0.05)
    (20, 4, 2, 1)
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite control period > 0 (s), got {dt!r}")
    if not (math.isfinite(frame_interval) and frame_interval > 0.0):
        raise ValueError(f"frame_interval must be finite and > 0 (s), got {frame_interval!r}")
    return max(1, round(frame_interval / dt))


def signed(value: float, spec: str = "+.3g") -> str:
    """``format(value, spec)`` without a negative zero (``-0.0`` and ``-0.0001`` at ``.3f``).

    Examples
    --------
    >>> signed(-0.0), signed(-0.0001, "+.3f"), signed(-2.5)
    ('+0', '+0.000', '-2.5')
    """
    text = format(value, spec)
    return format(0.0, spec) if float(text) == 0.0 else text


class ArmRenderer:
    """Draw a plant, its reference pose and the applied inputs.

    Parameters
    ----------
    geometry : {"two-link", "single-axis", "rail"}
        ``"two-link"``: joint angles ``q = (q1, q2)`` in rad, ``q1`` measured
        counter-clockwise from the +x axis and ``q2`` relative to link 1, so
        ``q = (pi/2, 0)`` points straight up.  ``"single-axis"``: one angle
        ``theta`` in rad measured counter-clockwise from hanging straight down
        (``theta = pi`` points straight up); a weight is drawn at the tip.
        ``"rail"``: a block at position ``x`` in m on a horizontal rail marked
        in m (``x`` grows to the right), its force drawn as a horizontal arrow.
    link_lengths : tuple of float
        Link lengths in m (2 for ``"two-link"``, 1 for ``"single-axis"``), all
        strictly positive; only their ratios matter for the picture.  For
        ``"rail"``: ``(L,)``, the half-length of the visible rail in m (it
        shows ``-L <= x <= L``; a block beyond is drawn at the rail's end,
        outlined in red).
    render_mode : {"human", "rgb_array"}
        ``"human"`` opens a window on the first :meth:`draw`; ``"rgb_array"``
        draws offscreen and returns the image.
    fps : float, optional
        Frame rate in Hz at which ``"human"`` mode is throttled (default 50).
    title : str, optional
        Window caption in ``"human"`` mode.
    input_unit : str, optional
        Unit of the inputs in the on-screen labels (default ``"N m"``; ``"N"``
        for a force, ``"V"`` for a motor voltage).
    screen_size : int, optional
        Width and height of the square image in pixels (default 500).
    spring : bool, optional
        ``"rail"`` only: draw a spring from the rail's left end to the block
        (a restoring force towards ``x = 0``).  Default False.

    Raises
    ------
    ValueError
        If an argument has an invalid value.
    gymnasium.error.DependencyNotInstalled
        If pygame is not installed.

    See Also
    --------
    plant_renderer : the renderer of a task's plant.
    """

    def __init__(
        self,
        geometry: Geometry,
        link_lengths: tuple[float, ...],
        render_mode: Literal["human", "rgb_array"],
        fps: float = 50.0,
        title: str = "armbench",
        input_unit: str = "N m",
        screen_size: int = 500,
        spring: bool = False,
    ) -> None:
        if geometry not in _GEOMETRIES:
            raise ValueError(f"geometry must be one of {sorted(_GEOMETRIES)}, got {geometry!r}")
        if render_mode not in _RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {list(_RENDER_MODES)}, got {render_mode!r}"
            )
        n_joints = _GEOMETRIES[geometry]
        lengths = tuple(float(a) for a in link_lengths)
        if len(lengths) != n_joints:
            raise ValueError(
                f"link_lengths must have {n_joints} entries for geometry {geometry!r}, "
                f"got {len(lengths)}: {lengths}"
            )
        if not all(np.isfinite(a) and a > 0.0 for a in lengths):
            raise ValueError(f"link_lengths must be finite and > 0 (m), got {lengths}")
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite frame rate > 0 (Hz), got {fps!r}")
        if int(screen_size) < 64:
            raise ValueError(f"screen_size must be an integer >= 64 (px), got {screen_size!r}")
        try:
            import pygame
        except ImportError as e:
            raise DependencyNotInstalled(
                'pygame is not installed, run `pip install "armbench[render]"`'
            ) from e

        self._pg: Any = pygame
        self.geometry = geometry
        self.link_lengths = lengths
        self.render_mode = render_mode
        self.fps = float(fps)
        self.title = title
        self.input_unit = input_unit
        self.screen_size = int(screen_size)
        self.spring = bool(spring)
        self._n = n_joints
        self._scale = _REACH_FRACTION * 0.5 * self.screen_size / sum(lengths)  # px per m
        self._width = max(3, self.screen_size // 60)  # link thickness, px
        # 24-bit with R, G, B in memory order: a frame is a copy of the pixel rows
        self._surf: Any = pygame.Surface(
            (self.screen_size, self.screen_size), 0, 24, (0xFF, 0xFF00, 0xFF0000, 0)
        )
        self._window: Any = None
        self._clock: Any = None
        self._font: Any = None
        try:
            pygame.font.init()
            self._font = pygame.font.Font(None, max(12, self.screen_size // 25))
        except (pygame.error, ImportError, NotImplementedError, AttributeError, OSError):
            self._font = None

    # ------------------------------------------------------------------ geometry
    def _joint_points(self, q: npt.NDArray[np.float64]) -> tuple[list[np.ndarray], list[float]]:
        """Return the joint/tip positions (m, y up) and absolute link angles (rad)."""
        if self.geometry == "two-link":
            a1, a2 = self.link_lengths
            th1 = float(np.mod(q[0], 2 * np.pi))
            th2 = float(np.mod(q[0] + q[1], 2 * np.pi))
            elbow = a1 * np.array([np.cos(th1), np.sin(th1)])
            tip = elbow + a2 * np.array([np.cos(th2), np.sin(th2)])
            return [np.zeros(2), elbow, tip], [th1, th2]
        (length,) = self.link_lengths
        theta = float(np.mod(q[0], 2 * np.pi))
        tip = length * np.array([np.sin(theta), -np.cos(theta)])
        return [np.zeros(2), tip], [theta - 0.5 * np.pi]

    def _to_px(self, p: np.ndarray) -> tuple[int, int]:
        """Convert a physics point (m, y up) to integer screen pixels (y down)."""
        c = 0.5 * self.screen_size
        return (round(float(c + self._scale * p[0])), round(float(c - self._scale * p[1])))

    def rail_column(self, x: float) -> float:
        """Screen column [px] of rail position ``x`` [m] (``"rail"`` geometry; not clipped)."""
        return 0.5 * self.screen_size + self._scale * float(x)

    def _check(self, name: str, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Return ``x`` as a flat float64 array, checking it has one entry per joint."""
        arr = np.asarray(x, dtype=np.float64).reshape(-1)
        if arr.shape != (self._n,):
            raise ValueError(
                f"{name} must have {self._n} entries for geometry {self.geometry!r}, "
                f"got shape {np.shape(x)}"
            )
        return arr

    # ------------------------------------------------------------------- drawing
    def _text(self, text: str, pos: tuple[int, int]) -> None:
        if self._font is not None:
            self._surf.blit(self._font.render(text, True, _TEXT_COLOR), pos)

    def _draw_arm(
        self, q: npt.NDArray[np.float64], color: tuple[int, int, int]
    ) -> tuple[list[tuple[int, int]], list[float]]:
        """Draw links, joints and tip; return joint pixels and link angles (rad)."""
        pg = self._pg
        points, angles = self._joint_points(q)
        px = [self._to_px(p) for p in points]
        for start, end in itertools.pairwise(px):
            pg.draw.line(self._surf, color, start, end, self._width)
        joint_color = _JOINT_COLOR if color == _LINK_COLOR else color
        for p in px[:-1]:
            pg.draw.circle(self._surf, joint_color, p, self._width)
        if self.geometry == "single-axis":
            weight_color = _WEIGHT_COLOR if color == _LINK_COLOR else color
            pg.draw.circle(self._surf, weight_color, px[-1], 2 * self._width)
        else:
            pg.draw.circle(self._surf, color, px[-1], self._width // 2 + 1)
        return px[:-1], angles

    def _draw_inputs(
        self,
        joints: list[tuple[int, int]],
        angles: list[float],
        frac: np.ndarray,
        saturated: np.ndarray,
    ) -> None:
        """Draw an arc at each joint, sweeping ``frac * 135 deg`` from its link."""
        radius = 3.5 * self._width
        for i, (joint, base) in enumerate(zip(joints, angles, strict=True)):
            if abs(frac[i]) < 1e-3:
                continue
            color = _SATURATED_COLOR if saturated[i] else _INPUT_COLOR
            phi = base + np.linspace(0.0, frac[i] * _ARC_SPAN, 24)
            pts = np.column_stack(
                (joint[0] + radius * np.cos(phi), joint[1] - radius * np.sin(phi))
            ).tolist()
            self._pg.draw.lines(self._surf, color, False, pts, max(2, self._width // 2))
            self._pg.draw.circle(self._surf, color, pts[-1], max(3, self._width // 2 + 2))

    def _block_rect(self, x: float) -> tuple[tuple[int, int, int, int], bool]:
        """Pixel rectangle of the block at ``x`` [m] and whether it is off the drawn rail."""
        (half,) = self.link_lengths
        off = not -half <= x <= half
        xc = self.rail_column(min(max(x, -half), half))
        w = _BLOCK_WIDTH * half * self._scale
        h = 0.1 * self.screen_size
        top = _RAIL_ROW * self.screen_size - h
        return (round(xc - w / 2), round(top), round(w), round(h)), off

    def _draw_rail(self) -> None:
        """The rail with tick marks in m, and the wall at its left end."""
        pg, size = self._pg, self.screen_size
        (half,) = self.link_lengths
        row = round(_RAIL_ROW * size)
        left, right = self.rail_column(-half), self.rail_column(half)
        wall = round(left - (_BLOCK_WIDTH * half * self._scale) / 2 - self._width)
        pg.draw.line(self._surf, _JOINT_COLOR, (wall, row), (round(right) + self._width, row), 2)
        pg.draw.line(self._surf, _JOINT_COLOR, (wall, row), (wall, row - size // 6), 3)
        step = _tick_step(half)
        for k in range(-math.floor(half / step), math.floor(half / step) + 1):
            col = round(self.rail_column(k * step))
            pg.draw.line(self._surf, _JOINT_COLOR, (col, row), (col, row + self._width + 2), 1)
            if self._font is not None:
                unit = " m" if k == math.floor(half / step) else ""
                img = self._font.render(f"{signed(k * step, 'g')}{unit}", True, _TEXT_COLOR)
                self._surf.blit(img, (col - img.get_width() // 2, row + self._width + 4))

    def _draw_spring(self, rect: tuple[int, int, int, int]) -> None:
        (half,) = self.link_lengths
        wall = self.rail_column(-half) - (_BLOCK_WIDTH * half * self._scale) / 2 - self._width
        y = rect[1] + rect[3] / 2
        end = rect[0]
        if end - wall < 4:
            return
        n = 16  # zig-zag corners
        xs = np.linspace(wall, end, n + 2)
        amp = rect[3] / 4
        pts = [(xs[0], y)] + [(xs[i], y + (amp if i % 2 else -amp)) for i in range(1, n + 1)]
        pts.append((xs[-1], y))
        self._pg.draw.lines(self._surf, _JOINT_COLOR, False, pts, 2)

    def _draw_block(self, x: float, x_ref: float | None, frac: float, saturated: bool) -> None:
        """The rail scene: reference outline, spring, block, force arrow, position label."""
        pg = self._pg
        self._draw_rail()
        if x_ref is not None:
            ref, _ = self._block_rect(x_ref)
            pg.draw.rect(self._surf, _GHOST_COLOR, ref, max(2, self._width // 2))
        rect, off = self._block_rect(x)
        if self.spring:
            self._draw_spring(rect)
        pg.draw.rect(self._surf, _LINK_COLOR, rect)
        if off:
            pg.draw.rect(self._surf, _SATURATED_COLOR, rect, 3)
        centre = (rect[0] + rect[2] // 2, rect[1] + rect[3] // 2)
        pg.draw.line(  # the index mark that reads the position on the rail's scale
            self._surf, _JOINT_COLOR, (centre[0], rect[1] + rect[3]), (centre[0], rect[1] + 4), 1
        )
        if abs(frac) >= 1e-3:  # an arrow from the block's face, as long as the force
            color = _SATURATED_COLOR if saturated else _INPUT_COLOR
            side = 1 if frac > 0 else -1
            head = 2 * self._width * side
            face = (rect[0] + rect[2] if side > 0 else rect[0], centre[1])
            length = abs(frac) * _ARROW_FRACTION * self.screen_size
            tip = (round(face[0] + side * max(length, abs(head))), centre[1])
            pg.draw.line(self._surf, color, face, tip, max(2, self._width // 2))
            pg.draw.polygon(
                self._surf,
                color,
                [tip, (tip[0] - head, tip[1] - self._width), (tip[0] - head, tip[1] + self._width)],
            )
        label = f"x = {signed(x, '+.3f')} m"
        if x_ref is not None:
            label += f"   r = {signed(x_ref, '+.3f')} m"
        self._text(label, (8, round(0.3 * self.screen_size)))

    def _draw_bars(self, u: np.ndarray, frac: np.ndarray, saturated: np.ndarray) -> None:
        """Draw one horizontal u/u_max bar per joint at the bottom of the screen."""
        pg, size = self._pg, self.screen_size
        h = max(4, size // 60)
        half = size // 4
        cx = size // 2
        for i in range(self._n):
            y = size - (self._n - i) * (h + h // 2 + 2) - 4
            pg.draw.rect(self._surf, _TRACK_COLOR, (cx - half, y, 2 * half, h), 1)
            w = round(float(frac[i]) * half)
            color = _SATURATED_COLOR if saturated[i] else _INPUT_COLOR
            if w != 0:
                pg.draw.rect(self._surf, color, (min(cx, cx + w), y, abs(w), h))
            pg.draw.line(self._surf, _TEXT_COLOR, (cx, y - 1), (cx, y + h), 1)
            if self._font is not None:
                label = f"u{i + 1} = {signed(float(u[i]))} {self.input_unit}"
                img = self._font.render(label, True, _TEXT_COLOR)
                self._surf.blit(img, (cx + half + 6, y + h // 2 - img.get_height() // 2))

    def draw(
        self,
        q: npt.NDArray[np.float64],
        q_ref: npt.NDArray[np.float64] | None,
        u: npt.NDArray[np.float64],
        u_max: npt.NDArray[np.float64],
        t: float = 0.0,
        caption: str = "",
    ) -> npt.NDArray[np.uint8] | None:
        """Render one frame.

        Parameters
        ----------
        q : ndarray of float64
            Joint angles in rad (any real value; unwrapped angles are fine),
            or the block's position in m for ``"rail"``.
        q_ref : ndarray of float64 or None
            Reference positions (same units as ``q``), drawn as a light
            "ghost" arm (an outlined block) under the plant; ``None`` to omit.
        u : ndarray of float64
            Applied inputs, in ``input_unit`` (N m, N or V).
        u_max : ndarray of float64
            Input limits (same unit as ``u``); ``|u| >= u_max`` is shown as
            saturated.  The drawn input magnitude is ``clip(u / u_max, -1, 1)``.
        t : float, optional
            Simulation time in s, shown as text when fonts are available.
        caption : str, optional
            A line of text under the time (e.g. the controller's name).

        Returns
        -------
        ndarray of uint8 or None
            ``(screen_size, screen_size, 3)`` RGB image in ``"rgb_array"``
            mode, ``None`` in ``"human"`` mode.
        """
        pg = self._pg
        q_arr = self._check("q", q)
        u_arr = self._check("u", u)
        u_max_arr = np.abs(self._check("u_max", u_max))
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            ratio = np.where(
                u_max_arr > 0.0, u_arr / np.where(u_max_arr > 0, u_max_arr, 1.0), np.sign(u_arr)
            )
        frac = np.clip(np.nan_to_num(ratio, nan=0.0), -1.0, 1.0)
        saturated = np.abs(u_arr) >= u_max_arr

        self._surf.fill(_BACKGROUND_COLOR)
        if self.geometry == "rail":
            ref = None if q_ref is None else float(self._check("q_ref", q_ref)[0])
            self._draw_block(float(q_arr[0]), ref, float(frac[0]), bool(saturated[0]))
        else:
            if q_ref is not None:
                self._draw_arm(self._check("q_ref", q_ref), _GHOST_COLOR)
            joints, angles = self._draw_arm(q_arr, _LINK_COLOR)
            self._draw_inputs(joints, angles, frac, saturated)
        self._draw_bars(u_arr, frac, saturated)
        line = max(12, self.screen_size // 25)
        self._text(f"t = {float(t):.2f} s", (8, 8))
        if caption:
            self._text(caption, (8, 8 + line))

        if self.render_mode == "rgb_array":
            size = self.screen_size
            raw = self._surf.get_buffer().raw  # the rows of RGB bytes, each padded to the pitch
            rows = np.frombuffer(raw, dtype=np.uint8).reshape(size, self._surf.get_pitch())
            return rows[:, : 3 * size].reshape(size, size, 3).copy()

        if self._window is None:
            pg.display.init()
            pg.display.set_caption(self.title)
            self._window = pg.display.set_mode((self.screen_size, self.screen_size))
            self._clock = pg.time.Clock()
        self._window.blit(self._surf, (0, 0))
        pg.event.pump()
        self._clock.tick(self.fps)
        pg.display.flip()
        return None

    def close(self) -> None:
        """Close the window if one was opened; safe to call repeatedly."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None


def _tick_step(half: float) -> float:
    """A 1-2-5 tick spacing giving 2 to 5 ticks on each side of a rail of half-length ``half``."""
    raw = half / 4
    base = 10.0 ** math.floor(math.log10(raw))
    return next(m * base for m in (1.0, 2.0, 5.0, 10.0) if m * base >= raw)


def rail_half_length(task: TaskConfig) -> float:
    """Half-length [m] of the drawn rail of a linear plant: at least 1 m, and twice the farthest
    initial position, so a starting block is always in view."""
    init = task.initial
    reach = float(np.max(np.abs(np.atleast_1d(init.q)) + np.abs(np.atleast_1d(init.q_spread))))
    return max(1.0, 2.0 * reach)


def plant_renderer(
    task: TaskConfig,
    render_mode: Literal["human", "rgb_array"],
    fps: float = 50.0,
    screen_size: int = 500,
) -> ArmRenderer:
    """The renderer of ``task``'s plant: its geometry, link lengths and input unit.

    Two-link arms are drawn to scale (a1, a2; unit links for ``textbook-rr``, whose lengths
    the lumped model does not give); ``marques`` as a link with a weight at its tip, hanging
    at ``theta = 0``; the [CS223A] blocks as a block on a rail of half-length
    :func:`rail_half_length`, with a spring when the plant has a stiffness.

    Examples
    --------
    >>> from armbench.envs.tasks import get_task
    >>> r = plant_renderer(get_task("cs223a-block"), "rgb_array", screen_size=100)
    >>> r.geometry, r.input_unit, r.link_lengths
    ('rail', 'N', (1.0,))
    """
    from armbench.envs.params import SingleAxisParams, TwoLinkParams, get_params, plant_quantities

    params = get_params(task.plant, **task.params)
    quantities = plant_quantities(task.plant)
    geometry: Geometry
    lengths: tuple[float, ...]
    if quantities.motion == "linear":
        geometry, lengths = "rail", (rail_half_length(task),)
    elif isinstance(params, SingleAxisParams):
        geometry, lengths = "single-axis", (1.0,)
    else:
        geometry = "two-link"
        lengths = (params.a1, params.a2) if isinstance(params, TwoLinkParams) else (1.0, 1.0)
    return ArmRenderer(
        geometry,
        lengths,
        render_mode,
        fps=fps,
        title=f"armbench {task.name}",
        input_unit=quantities.input_unit,
        screen_size=screen_size,
        spring=isinstance(params, SingleAxisParams) and params.k > 0.0,
    )
