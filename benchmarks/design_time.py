"""Time of every classical design on every arm, and of the parametric-stability-margin sweep.

Anchors measured in the same run: ``control.lqr`` on the [Bhadra] augmented LQR problem (for the
designs) and a vectorised ``numpy.polyval`` of the characteristic polynomial over the same
frequency grid (for the PSM sweep). Usage: ``python benchmarks/design_time.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Callable

import control
import gymnasium as gym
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


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls [s] (after one warm-up call)."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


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
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    anchor = best_time(lqr_anchor(), max(args.repeats, 5))
    print(f"anchor control.lqr ([Bhadra] 6-state problem): {anchor * 1e3:.3f} ms\n")
    print(f"{'arm':<14}{'design':<18}{'time [ms]':>12}{'x anchor':>12}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for arm, env_id in ARMS.items():
            env = gym.make(env_id)
            for name in available(env):
                t = best_time(lambda env=env, name=name: make(name, env), args.repeats)
                print(f"{arm:<14}{name:<18}{t * 1e3:>12.2f}{t / anchor:>12.1f}")
    plant, ctrl = control.tf(*KB_PLANT), control.tf(*KB_CTRL)
    omega = np.logspace(-3, 5, 100_000)
    basis = characteristic_basis(np.array(KB_PLANT[0]), np.array(KB_PLANT[1]), 7, 7)
    c0 = np.concatenate([KB_CTRL[0], KB_CTRL[1]]).astype(float)
    t_sweep = best_time(lambda: psm_sweep(basis, c0, omega), 5)
    delta = np.polyadd(np.polymul(KB_PLANT[0], KB_CTRL[0]), np.polymul(KB_PLANT[1], KB_CTRL[1]))
    t_poly = best_time(lambda: np.polyval(delta, 1j * omega), 5)
    t_full = best_time(lambda: parametric_stability_margin(plant, ctrl), 5)
    print(
        f"\nPSM sweep, 1e5 frequencies: {t_sweep * 1e3:.2f} ms "
        f"({t_sweep / t_poly:.1f} x numpy.polyval of delta on the same grid, {t_poly * 1e3:.2f} ms)"
    )
    print(f"parametric_stability_margin (default grid + refinement): {t_full * 1e3:.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
