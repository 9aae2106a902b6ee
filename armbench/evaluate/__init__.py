"""The evaluator: scenarios, metrics, the runner, results tables and reports.

``armbench.evaluate.evaluate(suite_name="quick")`` (or ``armbench evaluate``) runs every
applicable controller and agent on a suite's scenario cases and seeds and writes the tidy
results, ``report.md`` and figures; see :mod:`armbench.evaluate.api`.
"""

from armbench.evaluate.api import Evaluation, evaluate, plan, report
from armbench.evaluate.spec.scenarios import SCENARIOS, SUITES, Case, Scenario, get_scenario, select

__all__ = [
    "SCENARIOS",
    "SUITES",
    "Case",
    "Evaluation",
    "Scenario",
    "evaluate",
    "get_scenario",
    "plan",
    "report",
    "select",
]
