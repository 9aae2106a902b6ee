"""The residual agents' verdicts, on result rows built by hand (known answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armbench.evaluate.shipping.residual_verdicts import TV_BAR, residual_verdict

#: (case label, category): robustness and disturbance cases, and a nominal (tracking) one
CASES = {
    "khan-friction-sweep/x2": "robustness",
    "khan-delay/20ms": "robustness",
    "khan-constant-disturbance": "disturbance",
    "khan-quintic": "nominal",
}


def _rows(controller: str, scores: dict[str, list[float]], tv: float, success: float = 1.0):
    rows = []
    for case, values in scores.items():
        for seed, v in enumerate(values):
            base = {"controller": controller, "scenario": case, "seed": seed}
            rows += [
                {**base, "metric": "score", "joint": None, "value": v},
                {**base, "metric": "success", "joint": None, "value": success},
                {**base, "metric": "input_variation_per_s", "joint": 1, "value": tv},
                {**base, "metric": "input_variation_per_s", "joint": 2, "value": tv},
            ]
    return rows


def _scores(rng: np.random.Generator, scale: dict[str, float], n: int = 12):
    return {c: list(rng.uniform(1.0, 2.0, n) * scale.get(c, 1.0)) for c in CASES}


def test_an_agent_that_halves_the_robustness_scores_is_better_there() -> None:
    rng = np.random.default_rng(0)
    base = _scores(rng, {})
    agent = {
        c: [v * (0.5 if CASES[c] == "robustness" else 1.0) for v in vs] for c, vs in base.items()
    }
    rows = _rows("base", base, 10.0) + _rows("agent", agent, 20.0)
    v = residual_verdict(rows, "agent", "base", "khan-tracking", 0.99, 0.98)
    rob = v.categories["robustness"]
    assert rob.iqm_ratio == pytest.approx(0.5, rel=1e-12) and rob.better
    assert rob.cases == 2 and rob.episodes == 24
    assert not v.categories["disturbance"].better  # identical scores there: no evidence
    assert v.categories["nominal"].p_value == 1.0 and v.nominal_not_worse
    assert v.tv_ratio == pytest.approx(2.0) and v.smooth and v.stable and v.passes


def test_a_worse_nominal_a_rough_input_or_an_unstable_tangent_fails_its_bar() -> None:
    rng = np.random.default_rng(1)
    base = _scores(rng, {})
    agent = {
        c: [v * {"robustness": 0.5, "nominal": 3.0}.get(CASES[c], 1.0) for v in vs]
        for c, vs in base.items()
    }
    rows = _rows("base", base, 10.0) + _rows("agent", agent, 10.0 * (TV_BAR + 0.5))
    v = residual_verdict(rows, "agent", "base", "khan-tracking", 1.02, 0.98)
    assert v.robustness_better
    assert v.categories["nominal"].worse and not v.nominal_not_worse
    assert not v.smooth and not v.stable and not v.passes


def test_success_comes_first() -> None:
    """Lower scores that miss the band do not beat a base that meets it."""
    rng = np.random.default_rng(2)
    base = _scores(rng, {})
    agent = {c: [0.1 * x for x in vs] for c, vs in base.items()}
    rows = _rows("base", base, 10.0) + _rows("agent", agent, 10.0, success=0.0)
    v = residual_verdict(rows, "agent", "base", "khan-tracking", 0.9, 0.9)
    assert v.categories["robustness"].median_difference == math.inf
    assert v.categories["robustness"].worse and not v.robustness_better


def test_too_few_episodes_are_not_testable() -> None:
    rng = np.random.default_rng(3)
    base = _scores(rng, {}, n=1)
    agent = {c: [0.5 * x for x in vs] for c, vs in base.items()}
    rows = _rows("base", base, 1.0) + _rows("agent", agent, 1.0)
    v = residual_verdict(rows, "agent", "base", "khan-tracking", 0.9, 0.9)
    assert not v.categories["disturbance"].testable and not v.categories["disturbance"].better
