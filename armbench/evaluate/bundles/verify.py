"""``armbench verify BUNDLE``: re-execute a submission bundle's units and compare the rows.

The checksums (:func:`armbench.evaluate.bundles.bundle.open_bundle`) only catch tampering early; the
verdict rests on re-execution. Every unit (or a seeded random sample of ``K``) is run again in
a fresh folder with the bundle's entries and seeds, and its rows are compared with the stored
ones:

* **bit-identical**, when the bundle's provenance has this machine's armbench version and
  source digest, Python, OS and architecture and the same versions of numpy, scipy, numba,
  torch, SB3, gymnasium, python-control and slycot (every unit is a pure function of its
  definition: the runner uses one BLAS thread and seeded noise);
* **within tolerance** otherwise (:data:`TOLERANCE_RULE`): 0/1 flags (``success``,
  ``diverged``, ...) equal; event times (``*_time_s``) within two control periods; every
  other metric within ``rtol = 1e-6`` and ``atol = 1e-9`` (floating point reassociation
  across compilers and libraries moves the last digits of a simulated episode; a metric that
  moves more means the dynamics differ). ``nan`` equals ``nan``, ``inf`` equals ``inf``.

User code in a bundle is run only with ``trust=True`` (``--trust``): rerunning it runs it.
"""

from __future__ import annotations

import contextlib
import math
import random
import tempfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from armbench.evaluate.bundles.bundle import Bundle, open_bundle
from armbench.evaluate.bundles.bundlefiles import BundleError
from armbench.evaluate.run.controllers import ControllerSpec, resolve
from armbench.evaluate.spec.metrics import FLAG_METRICS
from armbench.evaluate.spec.scenarios import SCENARIOS, select

RTOL = 1e-6
ATOL = 1e-9
#: Event times may move by this many control periods.
EVENT_PERIODS = 2.0
TOLERANCE_RULE = (
    f"tolerance: flags equal; *_time_s within {EVENT_PERIODS:g} control periods; other "
    f"metrics |a - b| <= {ATOL:g} + {RTOL:g} |a|"
)
EXACT_RULE = "bit-identical: same platform and versions"


class BundleTrustError(BundleError):
    """A bundle holds code entries and ``trust`` was not given."""


@dataclass(frozen=True)
class Mismatch:
    """One stored value the re-execution did not reproduce."""

    controller: str
    scenario: str
    seed: int | None
    metric: str
    joint: int | None
    stored: float | None
    recomputed: float | None
    difference: float | None

    def describe(self) -> str:
        """One line: where, what, by how much."""
        at = f"seed {self.seed}" if self.seed is not None else "loop"
        joint = f" joint {self.joint}" if self.joint is not None else ""
        by = f" (difference {self.difference:.3g})" if self.difference is not None else ""
        return (
            f"{self.controller} on {self.scenario}, {at}, {self.metric}{joint}: stored "
            f"{self.stored!r}, recomputed {self.recomputed!r}{by}"
        )


@dataclass(frozen=True)
class Verdict:
    """What :func:`verify_bundle` found."""

    bundle: str
    bundle_digest: str  # the manifest's listing digest: which bundle this verdict is of
    verified: bool
    rule: str
    platform_differences: list[str]
    units_total: int
    units_checked: list[str]  # "controller on scenario"
    sample_seed: int | None  # None: every unit was checked
    mismatches: list[Mismatch] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The verdict as plain data (``--json``)."""
        data = asdict(self)
        data["mismatches"] = [
            {**m, "stored": _num(m["stored"]), "recomputed": _num(m["recomputed"])}
            for m in data["mismatches"]
        ]
        return data

    def summary(self, limit: int = 20) -> str:
        """The verdict as text (stdout of ``armbench verify``)."""
        sampled = (
            f"a random sample of {len(self.units_checked)} of {self.units_total} units "
            f"(seed {self.sample_seed}): {', '.join(self.units_checked)}"
            if self.sample_seed is not None
            else f"all {self.units_total} units"
        )
        lines = [f"re-executed {sampled}", f"rule: {self.rule}"]
        if self.platform_differences:
            lines.append(
                "differs from the bundle's platform: " + "; ".join(self.platform_differences)
            )
        if self.verified:
            lines.append(f"verified: {self.bundle}")
        else:
            lines.append(f"NOT verified: {len(self.mismatches)} value(s) differ in {self.bundle}")
            lines += [f"  {m.describe()}" for m in self.mismatches[:limit]]
            if len(self.mismatches) > limit:
                lines.append(f"  ... and {len(self.mismatches) - limit} more (--json lists all)")
        return "\n".join(lines)


def _num(v: float | None) -> float | str | None:
    if v is None or math.isnan(v):
        return None
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def same(metric: str, a: float, b: float, exact: bool, period_s: float) -> bool:
    """Whether a recomputed value ``b`` reproduces the stored ``a`` under the rule."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if exact or metric in FLAG_METRICS or math.isinf(a) or math.isinf(b):
        return a == b
    if metric.endswith("_time_s"):
        return abs(a - b) <= EVENT_PERIODS * period_s + ATOL
    return abs(a - b) <= ATOL + RTOL * abs(a)


def bundle_specs(bundle: Bundle, names: set[str], trust: bool) -> list[ControllerSpec]:
    """The specs of the bundle's entries named ``names``, resolved from the bundle's own files
    (agents from ``entries/``; code entries only with ``trust``)."""
    specs = []
    for e in bundle.meta["entries"]:
        name = str(e["name"])
        if name not in names:
            continue
        if e.get("code") and not trust:
            raise BundleTrustError(
                f"bundle entry {name!r} is code ({e['entry']}); re-executing it runs that code: "
                "pass --trust if you trust the bundle's origin"
            )
        entry = str(e["entry"])
        if e["kind"] != "classical":
            entry = str(bundle.root / entry)
        spec = replace(resolve(entry), name=name)
        if e["kind"] == "classical" and dict(spec.design_kwargs) != e.get("design_kwargs", {}):
            raise BundleError(
                f"bundle entry {name!r}: its design options {e.get('design_kwargs')} are not "
                f"those of {e['entry']!r} in this armbench ({dict(spec.design_kwargs)})"
            )
        specs.append(spec)
    return specs


def _check_scenarios(bundle: Bundle) -> None:
    from armbench.evaluate.bundles.bundle import scenario_definition

    for s in bundle.meta["suite"]["scenarios"]:
        here = SCENARIOS.get(s["name"])
        if here is None:
            raise BundleError(f"bundle scenario {s['name']!r} does not exist in this armbench")
        mine = scenario_definition(here)
        if mine["digest"] != s["digest"]:
            raise BundleError(
                f"bundle scenario {s['name']!r} v{s['version']} (digest {s['digest'][:12]}) is "
                f"not this armbench's v{mine['version']} (digest {mine['digest'][:12]}); "
                "verify with the armbench the bundle names"
            )


@contextlib.contextmanager
def _executor(scheduler: str | None) -> Iterator[Any]:
    if scheduler is None:
        yield None
        return
    from armbench.evaluate.run.distributed import dask_executor

    with dask_executor(scheduler) as remote:
        yield remote


def verify_bundle(
    path: str | Path,
    sample: int | None = None,
    sample_seed: int = 0,
    jobs: int | None = None,
    scheduler: str | None = None,
    trust: bool = False,
) -> Verdict:
    """Check a bundle's checksums, re-execute its units (or a sample) and compare the rows.

    Parameters
    ----------
    path : path
        A bundle folder or ``.zip`` (``armbench submit``).
    sample : int, optional
        Re-execute a random sample of this many units (default: all).
    sample_seed : int
        Seed of the sample (the verdict names the units).
    jobs : int, optional
        Worker processes (default: the CPU count).
    scheduler : str, optional
        A Dask scheduler's address to run the units on.
    trust : bool
        Allow running the bundle's code entries.

    Raises
    ------
    BundleTamperedError
        A file does not match the manifest, or the bundle is inconsistent.
    BundleTrustError
        The bundle holds code entries and ``trust`` is False.
    BundleError
        A scenario definition differs from this armbench's.
    """
    from armbench.evaluate.api import plan
    from armbench.evaluate.bundles.provenance import differences, provenance
    from armbench.evaluate.run.runner import available_cpus, run_units

    if sample is not None and (isinstance(sample, bool) or sample < 1):
        raise ValueError(f"--sample must be an integer >= 1, got {sample!r}")
    if jobs is not None and (isinstance(jobs, bool) or jobs < 1):
        raise ValueError(f"--jobs must be an integer >= 1, got {jobs!r}")
    with open_bundle(path) as bundle:
        diffs = differences(bundle.meta["provenance"], provenance())
        _check_scenarios(bundle)
        listed = [(str(u["controller"]), str(u["scenario"])) for u in bundle.meta["units"]]
        chosen, sampled = listed, sample is not None and sample < len(listed)
        if sample is not None and sampled:
            picks = sorted(random.Random(sample_seed).sample(range(len(listed)), sample))
            chosen = [listed[i] for i in picks]
        specs = bundle_specs(bundle, {c for c, _ in chosen}, trust)
        labels = list(dict.fromkeys(label for _, label in chosen))
        units = plan(select(labels), specs, bundle.seeds, explicit=True)
        wanted = set(chosen)
        units = [u for u in units if (u.controller.name, u.label) in wanted]
        stored = _stored_rows(bundle)
        with (
            tempfile.TemporaryDirectory(prefix="armbench-verify-") as work,
            _executor(scheduler) as executor,
        ):
            results = run_units(units, Path(work), jobs or available_cpus(), None, executor)
        mismatches: list[Mismatch] = []
        exact = not diffs
        ran = {(u.controller.name, u.label) for u in units}
        for ctrl, label in chosen:
            if (ctrl, label) not in ran:
                mismatches.append(Mismatch(ctrl, label, None, "(unit)", None, None, None, None))
        for unit, result in zip(units, results, strict=True):
            period = unit.scenario.config(unit.case).dt
            mine = {(r["seed"], r["metric"], r["joint"]): float(r["value"]) for r in result.rows}
            theirs = stored.get((unit.controller.name, unit.label), {})
            mismatches += compare(unit.controller.name, unit.label, theirs, mine, exact, period)
        return Verdict(
            str(path),
            bundle.digest,
            not mismatches,
            EXACT_RULE if exact else TOLERANCE_RULE,
            diffs,
            len(listed),
            [f"{c} on {s}" for c, s in chosen],
            sample_seed if sampled else None,
            mismatches,
        )


def _stored_rows(bundle: Bundle) -> dict[tuple[str, str], dict[tuple[Any, str, Any], float]]:
    out: dict[tuple[str, str], dict[tuple[Any, str, Any], float]] = {}
    for r in bundle.rows():
        cell = out.setdefault((r["controller"], r["scenario"]), {})
        cell[(r["seed"], r["metric"], r["joint"])] = float(r["value"])
    return out


def compare(
    controller: str,
    scenario: str,
    stored: dict[tuple[Any, str, Any], float],
    recomputed: dict[tuple[Any, str, Any], float],
    exact: bool,
    period_s: float,
) -> list[Mismatch]:
    """The values of one unit that differ (a row only on one side counts, with ``None``)."""
    out = []
    for key in sorted(set(stored) | set(recomputed), key=lambda k: (str(k[0]), k[1], str(k[2]))):
        seed, metric, joint = key
        a, b = stored.get(key), recomputed.get(key)
        if a is None or b is None:
            out.append(Mismatch(controller, scenario, seed, metric, joint, a, b, None))
        elif not same(metric, a, b, exact, period_s):
            diff = abs(a - b) if math.isfinite(a) and math.isfinite(b) else None
            out.append(Mismatch(controller, scenario, seed, metric, joint, a, b, diff))
    return out
