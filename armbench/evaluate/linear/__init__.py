"""The linear analysis of any controller: the closed loop's Jacobian about its equilibrium,
margins, sensitivity peaks, poles and coefficient fragility.

Imports nothing else of :mod:`armbench.evaluate`; the names below are importable from the room
itself (``from armbench.evaluate.linear import linear_analysis``).

- :mod:`~armbench.evaluate.linear.jacobian`: a policy's observation-to-action map and its
  Jacobian;
- :mod:`~armbench.evaluate.linear.equilibrium`: the loop's equilibrium at the operating point;
- :mod:`~armbench.evaluate.linear.closedloop`: the linearised closed loop;
- :mod:`~armbench.evaluate.linear.fragility`: perturbing the controller's coefficients;
- :mod:`~armbench.evaluate.linear.analysis`: margins and the rows of the results table.
"""

from armbench.evaluate.linear.analysis import (
    ChannelMargins,
    LinearAnalysis,
    linear_analysis,
    linear_rows,
)
from armbench.evaluate.linear.closedloop import ClosedLoopLinearization, linearize_loop
from armbench.evaluate.linear.equilibrium import Equilibrium, EquilibriumError, find_equilibrium
from armbench.evaluate.linear.fragility import SampledFragility, fragility

__all__ = [
    "ChannelMargins",
    "ClosedLoopLinearization",
    "Equilibrium",
    "EquilibriumError",
    "LinearAnalysis",
    "SampledFragility",
    "find_equilibrium",
    "fragility",
    "linear_analysis",
    "linear_rows",
    "linearize_loop",
]
