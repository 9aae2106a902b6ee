"""Time of every classical design on every arm, and of the parametric-stability-margin sweep.

Anchors measured in the same run: ``control.lqr`` on the [Bhadra] augmented LQR problem (for the
designs) and a vectorised ``numpy.polyval`` of the characteristic polynomial over the same
frequency grid (for the PSM sweep), each in one round-robin comparison with what it anchors
(``harness.measure``). Usage: ``python benchmarks/design_time.py [--repeats N] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import math
import warnings
from collections.abc import Callable
from functools import partial

import control
import gymnasium as gym
import harness
import numpy as np

import armbench
from armbench.analysis.psm import characteristic_basis, parametric_stability_margin, psm_sweep
from armbench.baselines import available, make

ARMS = {
    "bhadra": "armbench/BhadraUpright-v0",
    "khan": "armbench/KhanTracking-v0",
    "textbook-rr": "armbench/TextbookRR-v0",
    "marques": "armbench/MarquesStable-v0",
    "cs223a-block": "armbench/CS223ABlock-v0",
}

KB_PLANT = ([1.0, -1.0], [1.0, -1.0, -2.0])  # Keel & Bhattacharyya example 1 (designs.md)
KB_CTRL = (
    [379, 39383, 192306, 382993, 383284, 192175, 38582],
    [3, -328, -38048, -179760, -314330, -239911, -67626],
)


ANCHOR = "control.lqr ([Bhadra] 6-state problem)"
#: Timed repeats of the PSM comparison, at least (its calls take milliseconds).
PSM_REPEATS = 5


def lqr_anchor() -> Callable[[], object]:
    """``control.lqr`` on [Bhadra]'s 6-state integral-action problem."""
    lin = armbench.make_model("bhadra").linearize([math.pi / 2, 0.0])
    z, i = np.zeros((2, 2)), np.eye(2)
    a = np.block([[z, i, z], [z, z, i], [z, lin.A[2:, :2], z]])
    b = np.vstack([z, z, lin.B[2:] * 180 / math.pi])
    q, r = np.diag([1.0, 1.0, 1.0, 1.0, 0.0, 0.0]), 1e-4 * np.eye(2)
    return lambda: control.lqr(a, b, q, r)


def main(argv: list[str] | None = None) -> int:
    """Print design times against the ``control.lqr`` anchor and the PSM sweep timing."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args = harness.add_common_args(parser, repeats=3).parse_args(argv)
    run = harness.Run("armbench design time", {"repeats": args.repeats})
    run.print_header()
    calls: dict[str, Callable[[], object]] = {ANCHOR: lqr_anchor()}
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for arm, env_id in ARMS.items():
            env = gym.make(env_id)
            for name in available(env):
                calls[f"{arm} {name}"] = partial(make, name, env)
                rows.append((arm, name))
        run.add(harness.measure(calls, "s", args.repeats))
    print(f"\nanchor {ANCHOR}: {run.measurements[ANCHOR].best * 1e3:.3f} ms\n")
    cells = []
    for arm, name in rows:
        key = f"{arm} {name}"
        ms = f"{run.measurements[key].best * 1e3:.2f}"
        cells.append([arm, name, ms, f"{run.ratio(key, ANCHOR):.1f}"])
    print(harness.format_table(["arm", "design", "time [ms]", "x anchor"], cells, left=2))
    plant, ctrl = control.tf(*KB_PLANT), control.tf(*KB_CTRL)
    omega = np.logspace(-3, 5, 100_000)
    basis = characteristic_basis(np.array(KB_PLANT[0]), np.array(KB_PLANT[1]), 7, 7)
    c0 = np.concatenate([KB_CTRL[0], KB_CTRL[1]]).astype(float)
    delta = np.polyadd(np.polymul(KB_PLANT[0], KB_CTRL[0]), np.polymul(KB_PLANT[1], KB_CTRL[1]))
    psm = {
        "PSM sweep": lambda: psm_sweep(basis, c0, omega),
        "numpy.polyval of delta": lambda: np.polyval(delta, 1j * omega),
        "parametric_stability_margin": lambda: parametric_stability_margin(plant, ctrl),
    }
    sweep, poly, full = run.add(harness.measure(psm, "s", max(args.repeats, PSM_REPEATS))).values()
    print(
        f"\nPSM sweep, 1e5 frequencies: {sweep.best * 1e3:.2f} ms "
        f"({run.ratio(sweep.name, poly.name):.1f} x numpy.polyval of delta on the same grid, "
        f"{poly.best * 1e3:.2f} ms)"
    )
    print(f"parametric_stability_margin (default grid + refinement): {full.best * 1e3:.2f} ms")
    return run.finish(args.json)


if __name__ == "__main__":
    raise SystemExit(main())
