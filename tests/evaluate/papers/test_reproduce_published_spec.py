"""``armbench reproduce`` has a row for every number of the design-results transcription.

The transcription (the documents' own results: [Bhadra]'s LQR gain, CARE solution and
closed-loop poles, its LQG/LTR target loop, [Khan]'s gamma, [Marques]' parametric stability
margins) is typed here once more, as the documents print it, so that these tests are oracles
independent of :mod:`armbench.evaluate.papers.published`: a transcription error there, or a
measurement that drifts, fails here. Tolerances come from the printed digits (half a unit of
the last one); where a number is known to differ, the test asserts the difference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armbench.evaluate.papers.published import PUBLISHED
from armbench.evaluate.papers.reproduce import ReproRow, reproduce, row

STATUSES = {"match", "differs"}

# [Bhadra] eq. 20 and 21 (4 decimals), state (z1, z2, theta1, theta2, theta1dot, theta2dot)
G = [
    [99.9999, 0.1717, 150.4323, 8.7327, 36.1025, 4.9309],
    [-0.1717, 99.9999, 8.2977, 125.1246, 4.8458, 22.9240],
]
K = [
    [1.3245, 0.0424, 0.3609, 0.0489, 0.0436, 0.0084],
    [0.0424, 1.2085, 0.0491, 0.2293, 0.0085, 0.0214],
    [0.3609, 0.0491, 0.4365, 0.0661, 0.0663, 0.0145],
    [0.0489, 0.2293, 0.0661, 0.2578, 0.0144, 0.0275],
    [0.0436, 0.0085, 0.0663, 0.0144, 0.0162, 0.0041],
    [0.0084, 0.0214, 0.0145, 0.0275, 0.0041, 0.0053],
]
# [Bhadra] Table 3: (Re, Im, zeta, omega_n, tau) with the printed decimals of each
TABLE3 = {
    "fast_pair": ((-5.25, 2), (5.14, 2), (0.715, 3), (7.35, 2), (0.190, 3)),
    "slow_pair": ((-3.56, 2), (3.01, 2), (0.764, 3), (4.66, 2), (0.281, 3)),
    "real_slow": ((-0.989, 3), None, (1.00, 2), (0.989, 3), (1.01, 2)),
    "real_fast": ((-1.00, 2), None, (1.00, 2), (1.00, 2), (1.00, 2)),
}
# [Bhadra] eq. 24 and 25, ascending
TARGET_POLES = [-3.1623, -3.1623, -2.0370, -2.0370, -1.2808, -1.2808]
TARGET_ZEROS = [(-2.0370, 4), (-1.2808, 4), (-0.888, 3), (-0.7088, 4)]


def _half_unit(decimals: int) -> float:
    return 0.5 * 10.0**-decimals


def expected_keys() -> dict[str, float]:
    """Every number of the transcription -> its printed value (the oracle)."""
    out: dict[str, float] = {}
    out |= {f"bhadra/lqr_G[{i},{j}]": v for i, r in enumerate(G) for j, v in enumerate(r)}
    out |= {f"bhadra/lqr_K[{i},{j}]": K[i][j] for i in range(6) for j in range(i, 6)}
    for name, fields in TABLE3.items():
        for field, printed in zip(("re", "im", "zeta", "wn", "tau"), fields, strict=True):
            if printed is not None:
                out[f"bhadra/lqr_pole_{name}.{field}"] = printed[0]
    out |= {f"bhadra/ltr_target_pole_{k + 1}": v for k, v in enumerate(TARGET_POLES)}
    out |= {f"bhadra/ltr_target_zero_{k + 1}": v for k, (v, _) in enumerate(TARGET_ZEROS)}
    out |= {"khan/gamma_min": 2.565, "khan/epsilon_max": 0.390}
    out |= {
        "marques/psm_rho_20": 1.549768958908020e4,
        "marques/psm_omega_20": 14.21,
        "marques/psm_rho": 18.73769664,
        "marques/psm_omega": 173.85,
        "marques/psm_c0_norm": 24832734896.0,
        "marques/psm_rho_relative": 7.54556303055615e-10,
        "marques/psm_rho_20_hanging": 1.549768958908020e4,
        "marques/psm_rho_hanging": 18.73769664,
        "marques/psm_perturbed_norm": 907.53448,
        "marques/psm2_overshoot": 20.0,
        "marques/psm2_settling": 0.7,
        "marques/psm2_rho": 147.2265312,
        "marques/psm2_omega": 117.7,
        "marques/psm2_c0_norm": 20522829808.0,
        "marques/psm2_rho_relative": 7.173792921218382e-9,
        "marques/psm2_dq5": -3.0582,
        "marques/psm2_dp5": 147.1632,
        "marques/psm2_dq5_pct": 1911404003.0,
        "marques/psm2_dp5_pct": 14716.0,
        "marques/psm2_below_100pct_stable": 1.0,
        "marques/psm2_rho_second_printing": 147.2265312,
    }
    return out


#: rows known to differ from the document, each with a documented reason (see published.py)
DIFFERS = {
    "bhadra/ltr_target_zero_3",
    "khan/gamma_min",
    "khan/epsilon_max",
    "marques/psm_rho_20_hanging",
    "marques/psm_rho_hanging",
    "marques/psm_perturbed_norm",
    "marques/psm2_settling",
    "marques/psm2_below_100pct_stable",
    "marques/psm2_rho_second_printing",
}


@pytest.fixture(scope="module")
def rows() -> dict[str, ReproRow]:
    return {r.key: r for r in reproduce(["bhadra", "khan", "marques"])}


def test_every_transcribed_number_is_a_row_with_a_finite_measurement(
    rows: dict[str, ReproRow],
) -> None:
    expected = expected_keys()
    assert len(expected) == 84
    for key, printed in expected.items():
        assert key in rows, key
        r = rows[key]
        assert r.published == printed, key  # published.py transcribes the document as printed
        assert math.isfinite(r.measured), key
        assert r.status in STATUSES, key
        assert (r.status == "differs") == (key in DIFFERS), (key, r.measured, r.reason)
        if r.status == "differs":
            assert r.reason and r.reason == PUBLISHED[key].reason, key


def _close(rows: dict[str, ReproRow], key: str, printed: float, tol: float) -> None:
    assert abs(rows[key].measured - printed) <= tol, (key, rows[key].measured, printed, tol)


def test_bhadra_lqr_gain_and_care_solution_to_four_decimals(rows: dict[str, ReproRow]) -> None:
    # every entry printed to 4 decimals: within half a unit of the 4th, 5e-5
    for i, j in np.ndindex(2, 6):
        _close(rows, f"bhadra/lqr_G[{i},{j}]", G[i][j], _half_unit(4))
    for i in range(6):
        for j in range(i, 6):
            _close(rows, f"bhadra/lqr_K[{i},{j}]", K[i][j], _half_unit(4))
    # the printed numbers are one design: K is symmetric and G = R^-1 B^T K (R = 1e-4 I, B's
    # rows 5-6 the printed degree-unit B2) agrees with the printed G to the rounding of K and G
    # (|dG| <= 1e4 max_j sum_i |B2[i, j]| 5e-5 + 5e-5)
    k = np.asarray(K)
    assert np.array_equal(k, k.T)
    b2 = np.array([[0.2482, -0.0983], [-0.0983, 0.5066]])
    g_from_k = 1e4 * b2.T @ k[4:, :]
    bound = 1e4 * np.abs(b2).sum(axis=0).max() * _half_unit(4) + _half_unit(4)
    assert np.max(np.abs(g_from_k - np.asarray(G))) <= bound


def test_bhadra_table3_poles(rows: dict[str, ReproRow]) -> None:
    for name, fields in TABLE3.items():
        for field, printed in zip(("re", "im", "zeta", "wn", "tau"), fields, strict=True):
            if printed is not None:
                value, decimals = printed
                _close(rows, f"bhadra/lqr_pole_{name}.{field}", value, _half_unit(decimals))


def test_bhadra_ltr_target_poles_and_zeros(rows: dict[str, ReproRow]) -> None:
    for k, v in enumerate(TARGET_POLES):
        _close(rows, f"bhadra/ltr_target_pole_{k + 1}", v, _half_unit(4))
    for k, (v, decimals) in enumerate(TARGET_ZEROS):
        if k == 2:  # printed -0.888: armbench's -0.8888 is it truncated, not rounded
            assert abs(rows["bhadra/ltr_target_zero_3"].measured - v) > _half_unit(decimals)
            _close(rows, "bhadra/ltr_target_zero_3", v, 10.0**-decimals)
            continue
        _close(rows, f"bhadra/ltr_target_zero_{k + 1}", v, _half_unit(decimals))


def test_khan_gamma_without_the_decoupling_compensators_is_somewhat_larger(
    rows: dict[str, ReproRow],
) -> None:
    # printed gamma = 2.565 (3 decimals); armbench leaves U, V out and gets a larger value, as
    # the transcription expects of such a design ("somewhat": within 10 %)
    gamma, eps = rows["khan/gamma_min"].measured, rows["khan/epsilon_max"].measured
    assert 2.565 + _half_unit(3) < gamma < 1.1 * 2.565
    assert gamma * eps == pytest.approx(1.0, rel=1e-12)
    assert "decoupling" in (rows["khan/gamma_min"].reason or "")


def test_marques_psm_of_the_design2_controller(rows: dict[str, ReproRow]) -> None:
    # rho printed to 8 decimals, omega to 2, ||p0|| to the unit; the 16-digit first-sweep rho to
    # 1e-14 relative (float64: the same formula evaluated twice agrees to a few tens of ulps)
    _close(rows, "marques/psm_rho", 18.73769664, _half_unit(8))
    _close(rows, "marques/psm_omega", 173.85, _half_unit(2))
    _close(rows, "marques/psm_rho_20", 1.549768958908020e4, 1e-14 * 1.549768958908020e4)
    _close(rows, "marques/psm_omega_20", 14.21, _half_unit(2))
    _close(rows, "marques/psm_c0_norm", 24832734896.0, 0.5)
    # the ratio of two printed numbers: its tolerance is theirs, relative
    rel = _half_unit(8) / 18.73769664 + 0.5 / 24832734896.0
    _close(rows, "marques/psm_rho_relative", 7.54556303055615e-10, rel * 7.54556303055615e-10)
    # the hanging model does not give the printed margins
    assert abs(rows["marques/psm_rho_hanging"].measured - 18.73769664) > 1e-3
    assert abs(rows["marques/psm_rho_20_hanging"].measured - 1.549768958908020e4) > 1e3
    # the stated perturbation's norm: sqrt((2 q5)^2 + (2 q6)^2 + (3 p6)^2), not 907.53448
    q6, q5, p6 = -0.0000448675, 453.7661307045, 1.0
    stated = math.sqrt((2 * q6) ** 2 + (2 * q5) ** 2 + (3 * p6) ** 2)
    assert rows["marques/psm_perturbed_norm"].measured == pytest.approx(stated, rel=1e-12)
    assert abs(stated - 907.53448) > _half_unit(5)


def test_marques_second_loop(rows: dict[str, ReproRow]) -> None:
    _close(rows, "marques/psm2_rho", 147.2265312, _half_unit(7))
    _close(rows, "marques/psm2_omega", 117.7, _half_unit(1))
    _close(rows, "marques/psm2_c0_norm", 20522829808.0, 0.5)
    rel = _half_unit(7) / 147.2265312 + 0.5 / 20522829808.0
    _close(rows, "marques/psm2_rho_relative", 7.173792921218382e-9, rel * 7.173792921218382e-9)
    _close(rows, "marques/psm2_dq5", -3.0582, _half_unit(4))
    _close(rows, "marques/psm2_dp5", 147.1632, _half_unit(4))
    _close(rows, "marques/psm2_dq5_pct", 1911404003.0, 0.5)
    _close(rows, "marques/psm2_dp5_pct", 14716.0, 0.5)
    assert 15.0 <= rows["marques/psm2_overshoot"].measured <= 25.0  # "about 20 %": +-25 %
    # only the first printing reproduces rho: the second one misses it by far more than 5e-8
    assert abs(rows["marques/psm2_rho_second_printing"].measured - 147.2265312) > 0.1
    assert rows["marques/psm2_below_100pct_stable"].measured == 0.0


def test_an_oracle_can_fail() -> None:
    # a gain one unit of the 4th decimal off, or a rho one unit of the 8th, is not a match
    for key, off in (("bhadra/lqr_G[0,2]", 1e-4), ("marques/psm_rho", 1e-8)):
        entry = PUBLISHED[key]
        assert row(entry, entry.value).status == "match"
        assert row(entry, entry.value + off).status == "differs"


# --- the documented reasons' own claims, computed independently of armbench.evaluate --------
def test_khan_reason_every_placement_of_the_decoupling_compensators_gives_a_larger_gamma(
    rows: dict[str, ReproRow],
) -> None:
    import control

    from armbench.baselines.loopshaping import (
        khan_weights,
        max_stability_margin,
        ncf_riccati,
        shape_plant,
    )
    from armbench.envs import make_model

    lin = make_model("khan").linearize([0.0, 0.0])
    g = control.ss(lin.A, lin.B, lin.C, lin.D)
    w1, w2 = khan_weights()
    # [Khan]: f(s) = 1.206e5 s / (s^3 + 119.5 s^2 + 9.978e4 s + 5.482e4), U = [[1, 0], [f, 1]],
    # V = [[1, f], [0, 1]]
    f = control.tf([1.206e5, 0.0], [1.0, 119.5, 9.978e4, 5.482e4])
    u = control.ss(control.combine_tf([[1, 0], [f, 1]]))
    v = control.ss(control.combine_tf([[1, f], [0, 1]]))
    placements = [u * g * v, v * g * u, g * u, g * v, u * g, v * g]
    without = rows["khan/gamma_min"].measured
    for plant in placements:
        x, z = ncf_riccati(shape_plant(control.minreal(plant, verbose=False), w1, w2))
        gamma = 1.0 / max_stability_margin(x, z)
        assert gamma > without > 2.565 + _half_unit(3)
        assert 2.8 - 0.05 < gamma < 3.6 + 0.05  # "2.8 to 3.6" (the reason's 1 decimal)


def _second_loop_poles(fractions: np.ndarray) -> np.ndarray:
    """Largest real part of delta = Kn + (s - 1) Kd per row of relative perturbations."""
    q = np.array([1.59999999997e-7, 425.139016798282, 12759360.3435794, 2177265816.24752,
                  15397169621.0792, 13390582022.4634])  # fmt: skip
    p = np.array([1.0, 10220.025650291, 2223036.53931794, 130015139.095807, 179886508.373335,
                  126912699.221052])  # fmt: skip
    out = []
    for f in np.atleast_2d(fractions):
        delta = np.polyadd(q * (1 + f[:6]), np.polymul([1.0, -1.0], p * (1 + f[6:])))
        out.append(np.max(np.roots(delta).real))
    return np.array(out)


def test_marques_reason_perturbations_below_100_percent_can_destabilise() -> None:
    import itertools

    # one coefficient alone (q5 ... q0, p5 ... p0): q2 -86 %, q1 -95 %, p3 -92 %, p2 -89 %
    # destabilise, one percent less does not
    for index, fraction in ((3, 0.86), (4, 0.95), (8, 0.92), (9, 0.89)):
        single = np.zeros((2, 12))
        single[0, index], single[1, index] = -fraction, -(fraction - 0.01)
        worst = _second_loop_poles(single)
        assert worst[0] > 0.0 > worst[1], (index, fraction, worst)
    assert _second_loop_poles(np.zeros(12))[0] < 0.0
    for frac, n_unstable in ((0.45, 0), (0.5, 64)):
        box = np.array(list(itertools.product((-frac, frac), repeat=12)))
        assert np.sum(_second_loop_poles(box) >= 0.0) == n_unstable, frac
