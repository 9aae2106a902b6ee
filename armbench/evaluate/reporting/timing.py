"""Decision time of the controllers: how long ``predict`` takes per decision, against the
decision period.

After a unit's episodes, :func:`armbench.evaluate.run.episodes.time_decisions` calls the
controller's ``predict`` on one observation at a time, as a real controller decides for one
plant (a batched call's time divided by its rows would make a slow controller that accepts
batches look fast), up to 1,000 times or 0.5 s. The unit stores the median and 99th percentile
in microseconds, the number of decisions timed and the share of that time the process waited
on the run queue for a CPU (Linux's schedstat).
The period to compare with is the controller's *decision* period: the env's period times its
``action_repeat`` (an agent that decides every 10th step of a 1 ms task has 10 ms).

The verdict (:meth:`DecisionTime.verdict`): ``yes`` when the p99 fits in the period;
**not real-time** when it does not and the process had the CPU (it waited for one less than
:data:`MAX_WAIT_SHARE` of the time); *no verdict* when it does not fit but the host was too
loaded for the times to be the controller's own. The simulation holds the plant while the controller
decides, so its tracking is reported as if it could keep up either way.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

#: Waiting for a CPU more than this share of the timed calls' wall time, the process had too
#: little of the host for a negative verdict.
MAX_WAIT_SHARE = 0.2
#: A p99 from fewer decisions than this is the largest of a small sample: said so.
STABLE_P99_DECISIONS = 1000


@dataclass(frozen=True)
class DecisionTime:
    """Decision time of one controller on one task (over its units)."""

    controller: str
    task: str
    median_us: float  # median over the units' medians
    p99_us: float  # largest p99 over the units
    period_us: float  # the controller's decision period (the shortest over its units)
    units: int
    decisions: int = 0  # single-observation decisions timed, over the units
    wait_share: float = 0.0  # the largest share of time waiting for a CPU, over the units

    @property
    def real_time(self) -> bool:
        """Whether the 99th percentile fits in the decision period."""
        return self.p99_us <= self.period_us

    @property
    def loaded(self) -> bool:
        """Whether the host was too loaded while timing for a negative verdict."""
        return self.wait_share > MAX_WAIT_SHARE

    def verdict(self) -> str:
        """``yes``; ``**not real-time**`` with the worst statistic over the period (the median
        when even a typical decision does not fit, else the p99); or ``no verdict`` when the
        p99 does not fit but the host was loaded."""
        if self.real_time:
            return "yes"
        if self.loaded:
            return (
                f"no verdict: host loaded (the timing process waited for a CPU "
                f"{100 * self.wait_share:.0f} % of the time)"
            )
        if self.median_us > self.period_us:
            return f"**not real-time**: median > period ({self.median_us / self.period_us:.1f}x)"
        return f"**not real-time**: p99 > period ({self.p99_us / self.period_us:.1f}x)"

    def as_row(self) -> dict[str, Any]:
        """The ``decision_time.csv`` row: one controller on one task."""
        return {
            "controller": self.controller,
            "task": self.task,
            "median_us": self.median_us,
            "p99_us": self.p99_us,
            "decision_period_us": self.period_us,
            "decisions_timed": self.decisions,
            "wait_share": self.wait_share,
            "real_time": "yes" if self.real_time else ("unknown" if self.loaded else "no"),
        }


def _period_us(timing: dict[str, float]) -> float:
    """A stored timing's decision period [us] (units stored before the decision period was
    recorded hold the env's period as ``control_period_us``)."""
    return float(timing.get("decision_period_us", timing.get("control_period_us", 0.0)))


def decision_times(units: Iterable[dict[str, Any]]) -> list[DecisionTime]:
    """Aggregate the stored units' timings by the controller and task each unit file names,
    in a stable order."""
    groups: dict[tuple[str, str], list[dict[str, float]]] = defaultdict(list)
    for unit in units:
        timing = unit.get("timing")
        if timing:
            groups[(str(unit["controller"]), str(unit["task"]))].append(timing)
    out = []
    for (ctrl, task), timings in sorted(groups.items()):
        medians = sorted(t["decision_time_us_median"] for t in timings)
        out.append(
            DecisionTime(
                ctrl,
                task,
                medians[len(medians) // 2],
                max(t["decision_time_us_p99"] for t in timings),
                min(_period_us(t) for t in timings),
                len(timings),
                int(sum(t.get("decisions_timed", 0) for t in timings)),
                max(float(t.get("wait_share", 0.0)) for t in timings),
            )
        )
    return out


def decision_time_markdown(times: Iterable[DecisionTime]) -> list[str]:
    """The report's decision-time table (empty when nothing was timed)."""
    entries = list(times)
    if not entries:
        return []
    lines = [
        "| controller | task | median [µs] | p99 [µs] | decisions timed | decision period [µs] "
        "| real time |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for t in entries:
        few = " (p99 of a small sample)" if t.decisions < STABLE_P99_DECISIONS else ""
        lines.append(
            f"| {t.controller} | {t.task} | {t.median_us:.3g} | {t.p99_us:.3g}{few} | "
            f"{t.decisions} | {t.period_us:.0f} | {t.verdict()} |"
        )
    return lines
