"""The small harness every benchmark in ``benchmarks/`` uses.

:func:`measure` times the entries of one comparison with warm-up calls and interleaved
round-robin repeats (``a, b, a, b, ...``, so clock drift and background load hit every entry
alike) into frozen :class:`Measurement` objects; a :class:`Run` collects them, forms ratios
against anchors measured in the same run (the project's rule: performance claims are such
ratios, never absolute numbers), prints :class:`Target` lines (PASS/MISS) and writes everything
to ``--json PATH``. Scripts import it as ``harness`` (a script's directory is on ``sys.path``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from importlib import metadata
from typing import Any


class MissingAnchorError(LookupError):
    """A ratio names a measurement that this run did not measure."""


@dataclass(frozen=True)
class Measurement:
    """The timed repeats of one entry.

    Attributes
    ----------
    name : str
        Display name, unique within a run (ratios look anchors up by it).
    unit : str
        ``"s"`` (seconds per call, lower is better) or a rate such as ``"steps/s"`` (work per
        wall-clock second, higher is better).
    samples : tuple of float
        One value per timed repeat [``unit``].
    wall_s, cpu_s : tuple of float
        Wall-clock and process CPU time (all threads) of each repeat [s].
    warmup_s : float
        Time of the untimed warm-up calls [s] (includes numba compilation on first use).
    """

    name: str
    unit: str
    samples: tuple[float, ...]
    wall_s: tuple[float, ...]
    cpu_s: tuple[float, ...]
    warmup_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.samples or not len(self.samples) == len(self.wall_s) == len(self.cpu_s):
            lengths = [len(self.samples), len(self.wall_s), len(self.cpu_s)]
            msg = f"needs >= 1 sample and one wall and cpu time each, got {lengths}"
            raise ValueError(f"Measurement {self.name!r} {msg}")

    @property
    def best(self) -> float:
        """Best sample [``unit``]: the shortest time or the largest rate."""
        return min(self.samples) if self.unit == "s" else max(self.samples)

    @property
    def median(self) -> float:
        """Median sample [``unit``]."""
        return statistics.median(self.samples)

    @property
    def repeats(self) -> int:
        """Number of timed repeats."""
        return len(self.samples)

    @property
    def cpu_per_wall(self) -> float:
        """Process CPU time / wall time over all repeats [1]; below 1 when load took the core."""
        wall = sum(self.wall_s)
        return sum(self.cpu_s) / wall if wall > 0 else math.nan


def measure(
    calls: Mapping[str, Callable[[], Any]],
    unit: str,
    repeats: int,
    warmup: int = 1,
    clock: Callable[[], float] = time.perf_counter,
    cpu_clock: Callable[[], float] = time.process_time,
) -> list[Measurement]:
    """Call each entry ``warmup`` times untimed, then time ``repeats`` round-robin rounds.

    Parameters
    ----------
    calls : mapping of str to callable
        The entries of one comparison, keyed by measurement name, called in this order.
    unit : str
        ``"s"``: a sample is the wall time of one call [s]. Any other unit (a rate, e.g.
        ``"steps/s"``): each call returns the work it did and a sample is work / wall time.
    repeats : int
        Timed rounds (>= 1); every round calls every entry once.
    warmup : int
        Untimed calls of each entry before the first round (>= 0).
    clock, cpu_clock : callable
        Wall-clock and process CPU clocks [s] (replaceable in tests).

    Returns
    -------
    list of Measurement
        One per entry, in the order of ``calls``.

    Examples
    --------
    >>> [m] = measure({"squares": lambda: len([i * i for i in range(1000)])}, "ops/s", 3)
    >>> (m.unit, m.repeats, m.best >= m.median > 0)
    ('ops/s', 3, True)
    """
    for label, n, low in (("repeats", repeats, 1), ("warmup", warmup, 0)):
        if isinstance(n, bool) or not isinstance(n, int) or n < low:
            raise ValueError(f"{label} must be an int >= {low}, got {n!r}")
    warm: dict[str, float] = {}
    for name, fn in calls.items():
        t0 = clock()
        for _ in range(warmup):
            fn()
        warm[name] = clock() - t0
    timed: dict[str, list[tuple[float, float, float]]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, fn in calls.items():
            c0, t0 = cpu_clock(), clock()
            work = fn()
            wall, cpu = clock() - t0, cpu_clock() - c0
            if unit != "s" and (isinstance(work, bool) or not isinstance(work, int | float)):
                raise TypeError(f"{name!r} must return the work it did for {unit!r}, not {work!r}")
            value = wall if unit == "s" else (work / wall if wall > 0 else math.nan)
            timed[name].append((value, wall, cpu))
    out = []
    for name, rows in timed.items():
        values, walls, cpus = (tuple(col) for col in zip(*rows, strict=True))
        out.append(Measurement(name, unit, values, walls, cpus, warm[name]))
    return out


def ratio(a: Measurement, b: Measurement) -> float:
    """``a.best / b.best`` [1], NaN when ``b.best`` is not positive; the units must agree.

    For rates a ratio above 1 means ``a`` is faster than the anchor ``b``; for times (unit
    ``"s"``) it means ``a`` takes longer.
    """
    if a.unit != b.unit:
        raise ValueError(f"cannot divide {a.name!r} [{a.unit}] by {b.name!r} [{b.unit}]")
    return a.best / b.best if b.best > 0 else math.nan


@dataclass(frozen=True)
class Target:
    """A required ratio and its outcome.

    Attributes
    ----------
    description : str
        What is required, e.g. ``"vector env N=4096 >= 40x SyncVectorEnv(16)"``.
    value : float or None
        The measured ratio [1]; None when a measurement it needs was not run (``SKIP``).
    minimum : float
        The required ratio [1]; ``value >= minimum`` passes (NaN misses).
    detail : str
        The measured numbers behind the status.
    stretch : bool
        Informational only: never fails ``--check``.
    """

    description: str
    value: float | None
    minimum: float
    detail: str = ""
    stretch: bool = False

    def __post_init__(self) -> None:
        if not math.isfinite(self.minimum):
            raise ValueError(f"Target {self.description!r}: minimum must be finite")

    @property
    def status(self) -> str:
        """``"PASS"``, ``"MISS"`` or ``"SKIP"``."""
        if self.value is None:
            return "SKIP"
        return "PASS" if self.value >= self.minimum else "MISS"

    def line(self) -> str:
        """The report line, e.g. ``  [    PASS    ] description: detail`` (without a detail:
        the measured and the required ratio)."""
        tag = f"{self.status} stretch" if self.stretch else self.status
        detail = self.detail
        if not detail:
            measured = "not measured" if self.value is None else f"{self.value:.3g}x"
            detail = f"{measured}, needs >= {self.minimum:g}x"
        return f"  [{tag:^12s}] {self.description}: {detail}"


def evaluate_policy_call(
    env_id: str, episodes: int, controller: str = "lqr"
) -> Callable[[], float]:
    """An anchor entry: SB3's ``evaluate_policy`` of the classical ``controller`` on one
    ``env_id`` env over ``episodes`` (what a user would write by hand); returns the env steps."""
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    import armbench  # noqa: F401  (registers the env ids)
    from armbench.baselines import make

    env = Monitor(gym.make(env_id))
    policy = make(controller, env)

    def call() -> float:
        _, lengths = evaluate_policy(policy, env, episodes, return_episode_rewards=True)
        return float(sum(lengths))  # type: ignore[arg-type]

    return call


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A padded Markdown table: the first ``left`` columns left-aligned, the others right."""
    if any(len(r) != len(header) for r in rows):
        raise ValueError(f"every row needs {len(header)} cells, like the header {list(header)}")
    widths = [max([len(c), *(len(r[i]) for r in rows)]) for i, c in enumerate(header)]

    def line(cells: Sequence[str]) -> str:
        padded = (
            c.ljust(w) if i < left else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )
        return "| " + " | ".join(padded) + " |"

    rule = "|".join(
        "-" * (w + 2) if i < left else "-" * (w + 1) + ":" for i, w in enumerate(widths)
    )
    return "\n".join([line(header), f"|{rule}|", *map(line, rows)])


def fmt_rate(rate: float) -> str:
    """A rate with thousands separators below 1e6, in scientific notation above."""
    return f"{rate:,.0f}" if rate < 1e6 else f"{rate:.3e}"


def environment_info() -> dict[str, Any]:
    """Python, numpy, numba, gymnasium, torch and armbench versions, CPU model and cores."""
    info: dict[str, Any] = {"python": platform.python_version()}
    for dist in ("numpy", "numba", "gymnasium", "torch", "armbench"):
        try:
            info[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            info[dist] = None
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    info.update(platform=platform.platform(), cpu=cpu, cpu_count=os.cpu_count(), usable=usable)
    return info


def _positive(kind: type[int] | type[float]) -> Callable[[str], Any]:
    """An ``argparse`` type: a finite ``kind`` > 0."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            value = 0
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {kind.__name__} > 0, got {text!r}")
        return value

    return parse


def add_common_args(
    parser: argparse.ArgumentParser,
    repeats: int | None,
    seconds: float | None = None,
    check: bool = False,
) -> argparse.ArgumentParser:
    """Add ``--json PATH``, and ``--repeats N`` [1], ``--seconds S`` [s] and ``--check`` (exit 1
    on a missed non-stretch target) unless their default is None or False."""
    if repeats is not None:
        help_r = f"timed round-robin repeats (default {repeats})"
        parser.add_argument("--repeats", type=_positive(int), default=repeats, help=help_r)
    if seconds is not None:
        help_s = f"time budget per measurement [s], split over the repeats (default {seconds:g})"
        parser.add_argument("--seconds", type=_positive(float), default=seconds, help=help_s)
    if check:
        help_c = "exit 1 if a (non-stretch) target is missed"
        parser.add_argument("--check", action="store_true", help=help_c)
    help_j = "also write every measurement as JSON to PATH"
    parser.add_argument("--json", metavar="PATH", help=help_j)
    return parser


@dataclass
class Run:
    """One benchmark run: its measurements, ratios and targets, printed and written as JSON.

    Attributes
    ----------
    title : str
        The benchmark's name, the first line of :meth:`print_header`.
    settings : dict of str to object
        The settings the numbers depend on (command-line options).
    environment : dict of str to object
        :func:`environment_info`, plus what a benchmark adds.
    measurements : dict of str to Measurement
        Everything :meth:`add` recorded, by name.
    ratios : dict of str to float
        Every :meth:`ratio` taken, keyed ``"name / anchor"`` [1].
    targets : list of Target
        Printed and checked by :meth:`finish`.
    """

    title: str
    settings: dict[str, Any]
    environment: dict[str, Any] = field(default_factory=environment_info)
    measurements: dict[str, Measurement] = field(default_factory=dict)
    ratios: dict[str, float] = field(default_factory=dict)
    targets: list[Target] = field(default_factory=list)

    def print_header(self) -> None:
        """Print the title, the environment block and the settings."""
        e = self.environment
        versions = ("python", "numpy", "numba", "gymnasium", "torch", "armbench")
        print(self.title)
        print("  " + " | ".join(f"{k} {e[k]}" for k in versions))
        print(
            f"  {e['platform']} | cpu: {e['cpu']} | {e['cpu_count']} cores ({e['usable']} usable)"
        )
        print("  settings: " + ", ".join(f"{k} {v}" for k, v in self.settings.items()), flush=True)

    def add(self, measurements: Sequence[Measurement]) -> dict[str, Measurement]:
        """Record ``measurements`` (names unique in the run); return them keyed by name."""
        for m in measurements:
            if m.name in self.measurements:
                raise ValueError(f"measurement {m.name!r} is already in this run")
            self.measurements[m.name] = m
        return {m.name: m for m in measurements}

    def ratio(self, name: str, anchor: str) -> float:
        """:func:`ratio` of measurement ``name`` to ``anchor``, both of this run; recorded."""
        missing = [n for n in (name, anchor) if n not in self.measurements]
        if missing:
            raise MissingAnchorError(
                f"{missing} not measured in this run (ratios are against anchors of the same run);"
                f" measured: {list(self.measurements)}"
            )
        value = ratio(self.measurements[name], self.measurements[anchor])
        self.ratios[f"{name} / {anchor}"] = value
        return value

    def finish(self, json_path: str | None = None, check: bool = False) -> int:
        """Print the targets, write ``json_path``; 1 if ``check`` and a non-stretch target
        missed, else 0 (the exit status)."""
        if self.targets:
            print("\ntargets\n" + "\n".join(t.line() for t in self.targets))
        if json_path:
            with open(json_path, "w", encoding="utf-8") as f:
                json.dump(_finite(self.as_dict()), f, indent=2, default=str)
            print(f"\nresults written to {json_path}")
        missed = [t for t in self.targets if t.status == "MISS" and not t.stretch]
        if check and missed:
            print(f"\n--check: {len(missed)} target(s) missed")
        return int(check and bool(missed))

    def as_dict(self) -> dict[str, Any]:
        """The ``--json`` payload: every field, each measurement with its best, median and
        cpu/wall, each target with its status."""
        out = asdict(self)
        for name, m in self.measurements.items():
            out["measurements"][name].update(
                best=m.best, median=m.median, cpu_per_wall=m.cpu_per_wall
            )
        for t, d in zip(self.targets, out["targets"], strict=True):
            d["status"] = t.status
        return out


def _finite(obj: Any) -> Any:
    """``obj`` with NaN and infinities replaced by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj
