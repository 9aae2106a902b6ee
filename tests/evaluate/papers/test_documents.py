"""The document scenarios reproduce the documents' results for their own controllers.

Each test runs a registered scenario through the evaluator's unit path (the numbers the
leaderboard shows) and compares with the figure the source document reports, read from
:mod:`armbench.evaluate.papers.published` (the table ``armbench reproduce`` reads too).
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from armbench.evaluate.papers.published import published, value
from armbench.evaluate.run.controllers import resolve
from armbench.evaluate.run.episodes import design_env, simulate
from armbench.evaluate.run.runner import Unit, run_unit
from armbench.evaluate.spec.scenarios import get_scenario, select


def metrics(controller: str, label: str, seeds: tuple[int, ...] = (0, 1)) -> dict:
    ((scenario, case),) = select([label])
    result = run_unit(Unit(resolve(controller), scenario, case, seeds))
    assert result.status == "ok", result.message
    out: dict = {}
    for r in result.rows:
        out.setdefault((r["metric"], r["joint"]), []).append(r["value"])
    return {k: np.asarray(v) for k, v in out.items()}


def test_cs223a_rr_steady_state_error_under_constant_disturbance() -> None:
    # [CS223A]: M(q) Kp e = tau_dist; at q2 = 180 deg M = diag(3, 1),
    # Kp = diag(100, 400): e = r - y = -(2 / 300, 4 / 400) rad (sensor noise: rtol 5 %)
    m = metrics("computed-torque", "rr-hold-disturbance")
    np.testing.assert_allclose(m[("steady_state_error", 1)], -value("cs223a/rr_sse1"), rtol=0.05)
    np.testing.assert_allclose(m[("steady_state_error", 2)], -value("cs223a/rr_sse2"), rtol=0.05)
    assert m[("success", None)].all()


def test_cs223a_block_steady_state_error_is_0_111() -> None:
    # [CS223A]: force 4 under model-based control with Coulomb friction: e about 0.111
    m = metrics("computed-torque", "block-coulomb-disturbance")
    np.testing.assert_allclose(m[("steady_state_error", 1)], -value("cs223a/block_sse"), rtol=0.01)


@pytest.mark.parametrize(
    ("label", "joint", "overshoot", "settling"),
    [
        ("bhadra-step-q1", 1, "bhadra/lqr_overshoot_q1", "bhadra/lqr_settling_q1"),
        ("bhadra-step-q2", 2, "bhadra/lqr_overshoot_q2", "bhadra/lqr_settling_q2"),
    ],
)
def test_bhadra_lqr_step_responses(label: str, joint: int, overshoot: str, settling: str) -> None:
    # [Bhadra]: about 30 % overshoot and 3 s settling on theta1, about 20 % and 2.5 s on theta2
    # ("about": the table reads +-25 % for the overshoot and +-30 % for the 2 %-band settling
    # time, which the 0.01 deg sensor noise moves by about 0.4 s per seed)
    m = metrics("lqr", label)
    assert m[("success", None)].all()
    assert published(overshoot).agrees(np.mean(m[("overshoot_pct", joint)]))
    assert published(settling).agrees(np.mean(m[("settling_time_s", joint)]))


def test_marques_controller_holds_the_documents_steps() -> None:
    # [Marques]: steps of 1-4 V hanging and 1, 1.5, 1.7 V inverted are held within 10 V.
    # The applied input is clipped to +-10 V by construction, so "max |u| <= 10" cannot fail;
    # what can: the controller's own output exceeds 10 V at each step (about 39 V per volt of
    # step, see tests/baselines/test_marques.py), so the applied peak is exactly the limit, the
    # saturation is brief (under 5 % of the episode: the loop is not pinned at the limit) and
    # lasts longer for a larger step; and the step is held (success).
    for label in ["marques-steps-stable", "marques-steps-inverted"]:
        fractions = []
        for scenario, case in select([label]):
            result = run_unit(Unit(resolve("marques-hinf"), scenario, case, (0,)))
            values = {r["metric"]: r["value"] for r in result.rows if r["joint"] in (None, 1)}
            assert values["diverged"] == 0.0, scenario.label(case)
            assert values["success"] == 1.0, scenario.label(case)
            assert values["peak_input"] == 10.0, scenario.label(case)
            assert 0.0 < values["saturated_fraction"] < 0.05, scenario.label(case)
            fractions.append(values["saturated_fraction"])
        assert fractions == sorted(fractions) and fractions[0] < fractions[-1], fractions


def test_marques_perturbed_controller_behaves_like_the_nominal_one() -> None:
    # [Marques]: q6, q5 +200 % and p6 +300 %, on the random waveform: like the nominal one
    sc = get_scenario("marques-random-steps")
    case = sc.cases[0]
    env = design_env(sc.design_config(case))
    runs = {}
    for name in ("marques-hinf", "marques-hinf-perturbed"):
        runs[name] = simulate(resolve(name).build(env), sc.config(case), [0])
    nominal, perturbed = (runs[k].trajectories[0] for k in runs)
    assert not nominal.diverged and not perturbed.diverged
    assert np.max(np.abs(perturbed.y - nominal.y)) < 0.1  # V, over the whole 24 s
    rms = [np.sqrt(np.mean(t.error**2)) for t in (nominal, perturbed)]
    assert rms[1] == pytest.approx(rms[0], rel=0.05)


def test_khan_design_recovers_from_the_constant_disturbance_in_tens_of_seconds() -> None:
    # [Khan]'s loop-shaping controller brings the error back to zero about 30 s
    # after a persistent 100 N m at both joints. (The paper's sinusoidal case is not asserted:
    # at 100 rad/s, far above any of these loops' bandwidth, the steady error is the open-loop
    # response |G(j100)| 100 N m, 0.004 / 0.014 rad, whatever the controller.) On the
    # linearisation the scenario's design env uses, the reproduced controller (the document's
    # weights) does the same within the same order: 1 % of the peak by 5-45 s, against about
    # 1 s for lqg-ltr. The peak excursion (about 9 rad) is why the nonlinear
    # khan-constant-disturbance episode leaves the safe region for this controller.
    sc = get_scenario("khan-constant-disturbance")
    env = design_env(sc.design_config(sc.cases[0]))
    base = env.unwrapped
    lin = base.sim.model.linearize(np.asarray(base.sim.q_op))
    plant = ct.ss(lin.A, lin.B, lin.C, lin.D)
    t = np.linspace(0.0, 120.0, 24001)

    def recovery_s(name: str) -> tuple[float, float]:
        K = resolve(name).build(env).design.controller
        y = ct.forced_response(ct.feedback(plant, K), t, np.full((2, t.size), 100.0)).outputs
        e = np.abs(y).max(axis=0)
        return float(t[np.nonzero(e > 0.01 * e.max())[0][-1]]), float(e.max())

    khan_s, khan_peak = recovery_s("hinf-loopshaping")
    assert 5.0 < khan_s < 45.0
    # the same order as "about 30 s", but not within +-25 % of it: armbench reports it as
    # differing, with the reason the table documents
    entry = published("khan/recovery_constant")
    assert not entry.agrees(khan_s) and entry.reason
    assert khan_peak > 1.0  # rad: far outside the task's band
    assert recovery_s("lqg-ltr")[0] < 0.2 * khan_s
