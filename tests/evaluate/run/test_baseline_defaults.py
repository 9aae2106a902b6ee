"""The generic (non-document) classical designs are tuned well enough to do their task.

The thresholds are the evaluator's own success criteria (the task's band over the scenario's
final window), not numbers from the code: with the earlier defaults (LQG/LTR ``mu = 0.1`` with
the singular plant matched at 1e-3 rad/s; loop-shaping crossover 5-10 rad/s; the S/KS design's
integrators shifted by 1 % of its bandwidth) every case below failed: the RR arm drifted
2.6 rad (LQG/LTR) and 0.06 rad (loop shaping) under its 2/4 N m disturbance, the hanging
``marques`` loop-shaping design fell over the top on the 2 V step, and the S/KS design ended
the Khan move 0.11 rad off. The last case guards the other direction: a faster LQG/LTR on
``marques`` (mu = 1e-4) lost the 1 V hanging step that [Bhadra]'s mu = 0.1 holds.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from armbench.evaluate import evaluate as draw_and_evaluate

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

CASES = [
    ("lqg-ltr", "rr-hold-disturbance"),
    ("lqg-ltr", "khan-quintic"),
    ("lqg-ltr", "khan-constant-disturbance"),
    ("hinf-loopshaping", "rr-hold-disturbance"),
    ("hinf-loopshaping", "marques-steps-stable/2V"),
    ("hinf-loopshaping", "marques-steps-inverted/1V"),
    ("hinf-mixsyn", "khan-quintic"),
    ("hinf-mixsyn", "khan-sine-disturbance"),
    # not lost by the retuning: LQG/LTR at mu = 1e-4 on marques failed this one
    ("lqg-ltr", "marques-steps-stable/1V"),
]


@pytest.mark.parametrize(("controller", "scenario"), CASES)
def test_default_design_succeeds(controller: str, scenario: str, tmp_path: Path) -> None:
    result = evaluate(scenarios=[scenario], controllers=[controller], seeds=1, out_dir=tmp_path)
    success = [r["value"] for r in result.rows if r["metric"] == "success"]
    assert success == [1.0], (controller, scenario)
