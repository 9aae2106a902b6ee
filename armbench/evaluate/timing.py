"""Decision time of the controllers: how long ``predict`` takes per step, against the period.

Each episode unit records the wall time of every ``predict`` call divided by the number of
episodes it decided for (the seeds of a unit run as one batch where the controller accepts
batches; a controller that takes one observation at a time is called once per seed and step),
and stores its median and 99th percentile in microseconds. A controller whose p99 exceeds the
control period could not run in real time at that period on this machine; the simulation still
holds the plant while it decides, so its tracking is reported as if it could, and flagged
"not real-time" (with the median when even a typical step overruns the period).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class DecisionTime:
    """Decision time of one controller on one task (over its units)."""

    controller: str
    task: str
    median_us: float  # median over the units' medians
    p99_us: float  # largest p99 over the units
    period_us: float  # the task's control period (the shortest over its units)
    units: int

    @property
    def real_time(self) -> bool:
        """Whether the 99th percentile fits in the control period."""
        return self.p99_us <= self.period_us

    def verdict(self) -> str:
        """``yes``, or ``**not real-time**`` with the worst statistic over the period: the
        median when even a typical step does not fit, else the p99."""
        if self.real_time:
            return "yes"
        if self.median_us > self.period_us:
            return f"**not real-time**: median > period ({self.median_us / self.period_us:.1f}x)"
        return f"**not real-time**: p99 > period ({self.p99_us / self.period_us:.1f}x)"


def decision_times(
    units: Iterable[dict[str, Any]], task_of: Callable[[str], str]
) -> list[DecisionTime]:
    """Aggregate the stored units' timings by (controller, task), in a stable order."""
    groups: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for unit in units:
        timing, rows = unit.get("timing"), unit.get("rows")
        if not timing or not rows:
            continue
        first = rows[0]
        groups[(first["controller"], task_of(first["scenario"]))].append(timing)
    out = []
    for (ctrl, task), timings in sorted(groups.items()):
        medians = sorted(t["decision_time_us_median"] for t in timings)
        out.append(
            DecisionTime(
                ctrl,
                task,
                medians[len(medians) // 2],
                max(t["decision_time_us_p99"] for t in timings),
                min(t["control_period_us"] for t in timings),
                len(timings),
            )
        )
    return out


def decision_time_markdown(times: Iterable[DecisionTime]) -> list[str]:
    """The report's decision-time table (empty when nothing was timed)."""
    entries = list(times)
    if not entries:
        return []
    lines = [
        "| controller | task | median [µs] | p99 [µs] | period [µs] | real time |",
        "|---|---|---:|---:|---:|---|",
    ]
    for t in entries:
        lines.append(
            f"| {t.controller} | {t.task} | {t.median_us:.3g} | {t.p99_us:.3g} | "
            f"{t.period_us:.0f} | {t.verdict()} |"
        )
    return lines
