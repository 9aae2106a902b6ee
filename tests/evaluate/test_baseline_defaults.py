"""The generic (non-document) classical designs are tuned well enough to do their task.

The thresholds are the evaluator's own success criteria (the task's band over the last 0.5 s),
not numbers from the code: with the earlier defaults (LQG/LTR ``mu = 0.1`` with the singular
plant matched at 1e-3 rad/s; loop-shaping crossover 5-10 rad/s) every case below failed, the
RR arm drifting 2.6 rad (LQG/LTR) and 0.06 rad (loop shaping) under its 2/4 N m disturbance
and the hanging ``marques`` loop-shaping design falling over the top on the 2 V step.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from armbench.evaluate import evaluate

CASES = [
    ("lqg-ltr", "rr-hold-disturbance"),
    ("lqg-ltr", "khan-quintic"),
    ("lqg-ltr", "khan-constant-disturbance"),
    ("hinf-loopshaping", "rr-hold-disturbance"),
    ("hinf-loopshaping", "marques-steps-stable/2V"),
    ("hinf-loopshaping", "marques-steps-inverted/1V"),
]


@pytest.mark.parametrize(("controller", "scenario"), CASES)
def test_default_design_succeeds(controller: str, scenario: str, tmp_path: Path) -> None:
    result = evaluate(scenarios=[scenario], controllers=[controller], seeds=1, out_dir=tmp_path)
    success = [r["value"] for r in result.rows if r["metric"] == "success"]
    assert success == [1.0], (controller, scenario)
