"""Tests of the H-infinity mixed-sensitivity designs (armbench.baselines.hinf)."""

from __future__ import annotations

import multiprocessing as mp
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import control as ct
import numpy as np
import pytest

from armbench.baselines import hinf
from armbench.baselines import marques as mq
from armbench.envs import make_model
from armbench.errors import DesignError, SynthesisError, SynthesisTimeout

PRECHECK_BOUND_S = 3.0  # a pre-check failure must be reported well within this
W1_LEAD = ct.tf([1.0, 10.0], [10.0, 0.1])  # a stable, biproper performance weight


def _augw(G: ct.StateSpace, *ws: object) -> ct.StateSpace:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return ct.augw(G, *ws)


def _db(sys: ct.StateSpace, w: float) -> float:
    return float(20 * np.log10(abs(complex(ct.evalfr(sys, 1j * w)))))


def _no_children() -> bool:
    return not [p for p in mp.active_children() if p.is_alive()]


@pytest.fixture(scope="module")
def hanging() -> ct.StateSpace:
    return ct.ss(make_model("marques").linearize([0.0]))


@pytest.fixture(scope="module")
def inverted() -> ct.StateSpace:
    return ct.ss(make_model("marques").linearize([np.pi]))


@pytest.fixture(scope="module")
def design_plant() -> ct.StateSpace:
    return mq.marques_design_plant()


@pytest.fixture(scope="module")
def marques() -> hinf.HinfDesign:
    return mq.marques_mixsyn()


# ----------------------------------------------------------------------------- gen_filter, plant


def test_gen_filter_gains() -> None:
    W = hinf.gen_filter(0.01, 2.0, 5.0, 0.7, 0.7)
    assert abs(complex(ct.evalfr(W, 0j))) == pytest.approx(0.01)
    assert abs(complex(ct.evalfr(W, 1e6j))) == pytest.approx(2.0, rel=1e-6)
    assert np.all(W.poles().real < 0)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
@pytest.mark.parametrize("position", range(5))
def test_gen_filter_rejects_nonpositive(bad: float, position: int) -> None:
    args = [0.01, 2.0, 5.0, 0.7, 0.7]
    args[position] = bad
    with pytest.raises(DesignError, match="> 0"):
        hinf.gen_filter(*args)


def test_design_plant_d_term(hanging: ct.StateSpace, design_plant: ct.StateSpace) -> None:
    d = float(design_plant.D[0, 0])
    assert d == pytest.approx(abs(complex(ct.evalfr(hanging, 100j))))
    assert d == pytest.approx(0.00301, rel=1e-2)  # the document's "0.0008" is |G(j193)|
    assert np.all(design_plant.zeros().real < 0)  # D > 0 keeps the plant minimum phase


def test_tustin_preprocessing_matches_zoh_model(hanging: ct.StateSpace) -> None:
    T = 0.05
    Gt = mq.marques_design_plant(tustin_preprocess=True, sample_time=T)
    Gz = ct.sample_system(hanging, T, method="zoh")
    for w in (0.1, 3.0, 10.0, 100.0):
        z = (1 + 1j * w * T / 2) / (1 - 1j * w * T / 2)
        assert complex(ct.evalfr(Gt, 1j * w)) == pytest.approx(complex(ct.evalfr(Gz, z)))
    assert np.min(np.abs(Gt.zeros() - 2 / T)) < 1e-4  # the map's RHP zero at 2/T


# ----------------------------------------------------------------------------- [Marques] design


def test_marques_design_passes_prechecks(marques: hinf.HinfDesign) -> None:
    assert len(marques.report["checks"]) == 9
    assert marques.report["start_method"] == hinf.START_METHOD
    assert marques.gamma == pytest.approx(1.1 * marques.report["gamma_opt"])
    assert marques.K.nstates == marques.report["controller_order"] == 7
    # gamma bounds the achieved closed-loop norm
    assert ct.linfnorm(marques.closed_loop)[0] <= marques.gamma * (1 + 1e-6)


def test_sign_convention_is_unity_negative_feedback(
    marques: hinf.HinfDesign, design_plant: ct.StateSpace
) -> None:
    """The synthesized w → z map equals [W1 S; W2 K S; W3 T] with S = 1/(1 + G K)."""
    W1, W2, W3 = marques.weights
    S, T, KS = hinf.loops(design_plant, marques.K)
    for w in (0.1, 3.0, 30.0, 300.0):
        stack = [complex(ct.evalfr(W * X, 1j * w)) for W, X in ((W1, S), (W2, KS), (W3, T))]
        got = np.ravel(ct.evalfr(marques.closed_loop, 1j * w))
        np.testing.assert_allclose(got, stack, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("pose", ["hanging", "inverted"])
def test_marques_controller_stabilises_both_poses(
    marques: hinf.HinfDesign, pose: str, request: pytest.FixtureRequest
) -> None:
    G = request.getfixturevalue(pose)
    S, T, _ = hinf.loops(G, marques.K)
    assert np.max(S.poles().real) < -0.1
    assert np.max(T.poles().real) < -0.1


@pytest.mark.parametrize("pose", ["hanging", "inverted"])
def test_marques_specifications(
    marques: hinf.HinfDesign, pose: str, request: pytest.FixtureRequest
) -> None:
    S, T, _ = hinf.loops(request.getfixturevalue(pose), marques.K)
    # |S| ≤ −30 dB up to 1 rad/s (achieved −32.2 dB hanging, −31.6 dB inverted)
    assert max(_db(S, w) for w in np.logspace(-3, 0, 60)) < -31.0
    # T ≈ 1 within ±1 dB up to 3 rad/s (achieved ±0.22 dB)
    assert max(abs(_db(T, w)) for w in np.logspace(-3, np.log10(3.0), 60)) < 0.5
    # T rolled off above 100 rad/s: −10.8 dB at 100, −46 dB at 300, monotonically falling
    mags = np.array([_db(T, w) for w in np.logspace(2, 4, 60)])
    assert mags[0] < -6.0 and np.all(np.diff(mags) < 0) and mags[-1] < -100.0


def test_marques_input_effort(marques: hinf.HinfDesign, hanging: ct.StateSpace) -> None:
    """|K S| peaks near 132 V/V; a 0.15 V reference step stays inside ±10 V."""
    _, _, KS = hinf.loops(hanging, marques.K)
    peak = max(abs(complex(ct.evalfr(KS, 1j * w))) for w in np.logspace(-2, 5, 300))
    assert peak < 150.0
    u = ct.step_response(0.15 * KS, T=np.linspace(0.0, 2.0, 40001)).outputs
    assert np.max(np.abs(u)) < 10.0


# ----------------------------------------------------------------------------- two-link arm


def test_arm_mixsyn_stabilises_khan() -> None:
    G = ct.ss(make_model("khan").linearize([0.0, 0.0]))
    design = hinf.arm_mixsyn(G, 5.0)
    poles = ct.feedback(G * design.K, np.eye(2)).poles()
    assert np.max(poles.real) < 0
    assert design.report["pole_shift"] == pytest.approx(1.0)  # joint integrators shifted
    S, T, _ = hinf.loops(G, design.K)
    assert np.linalg.norm(ct.evalfr(S, 0.1j), 2) < 0.1
    assert np.linalg.norm(ct.evalfr(T, 0.1j) - np.eye(2), 2) < 0.1


def test_arm_mixsyn_stabilises_upright_bhadra() -> None:
    G = ct.ss(make_model("bhadra").linearize([np.pi / 2, 0.0]))
    design = hinf.arm_mixsyn(G, 5.0, effort=1e-3)
    assert design.report["pole_shift"] == 0.0  # the upright arm has no jω-axis poles
    assert np.max(ct.feedback(G * design.K, np.eye(2)).poles().real) < 0


def test_a_problem_is_solved_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """The evaluator designs every case of a scenario on the same nominal plant: the second
    identical synthesis reuses the first solution (a copy), another problem is solved anew."""
    calls: list[float] = []
    solve = hinf._run_bounded

    def counted(job: Any, timeout_s: float) -> dict[str, Any]:
        calls.append(job.gamma_factor)
        return solve(job, timeout_s)

    monkeypatch.setattr(hinf, "_run_bounded", counted)
    hinf._solved.cache_clear()
    a = mq.marques_mixsyn()
    b = mq.marques_mixsyn()
    assert calls == [1.1]
    for x, y in zip(ct.ssdata(a.K), ct.ssdata(b.K), strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.K is not b.K
    mq.marques_mixsyn(gamma_factor=1.2)
    assert calls == [1.1, 1.2]
    hinf._solved.cache_clear()


def test_a_problem_is_pre_checked_once_per_process(
    monkeypatch: pytest.MonkeyPatch, hanging: ct.StateSpace
) -> None:
    """The pre-checks are pure functions of the matrices: the same design again checks
    nothing, the same checks are reported, another plant is checked anew, and a failing
    check raises every time."""
    calls: list[str] = []
    for name in ("_precheck_mixsyn", "_precheck_generalized"):
        real = getattr(hinf, name)

        def counted(*args: Any, _real: Any = real, _name: str = name) -> list[str]:
            calls.append(_name)
            return list(_real(*args))

        monkeypatch.setattr(hinf, name, counted)
    hinf._checked.cache_clear()
    first = hinf.mixsyn_design(hanging, W1_LEAD, 0.1)
    assert calls == ["_precheck_mixsyn", "_precheck_generalized"]
    again = hinf.mixsyn_design(hanging, W1_LEAD, 0.1)
    assert len(calls) == 2 and again.report["checks"] == first.report["checks"]
    hinf.mixsyn_design(hanging, W1_LEAD, 0.2)  # another W2: another problem
    assert calls[2:] == ["_precheck_mixsyn", "_precheck_generalized"]
    unstable_weight = ct.tf([1.0], [1.0, -1.0])
    for _ in range(2):
        with pytest.raises(SynthesisError, match="right half-plane"):
            hinf.mixsyn_design(hanging, unstable_weight, 0.1)
    assert calls[4:] == ["_precheck_mixsyn", "_precheck_mixsyn"]
    hinf._checked.cache_clear()


# ----------------------------------------------------------------------------- failure modes


Clock = Callable[[], float]


@pytest.fixture
def clock() -> Iterator[Clock]:
    """Elapsed seconds since the test started; afterwards no solver child may be left alive."""
    start = time.monotonic()
    yield lambda: time.monotonic() - start
    assert _no_children()


def test_mixsyn_d12_zero_is_caught_before_slycot(hanging: ct.StateSpace, clock: Clock) -> None:
    with pytest.raises(SynthesisError, match=r"D12 is rank deficient \(rank 0 < 1 inputs\)"):
        hinf.mixsyn_design(hanging, W1_LEAD, None, 1.0)
    assert clock() < PRECHECK_BOUND_S


def test_hinfsyn_d12_zero_is_caught_before_slycot(hanging: ct.StateSpace, clock: Clock) -> None:
    with pytest.raises(SynthesisError, match="D12"):
        hinf.hinfsyn_design(_augw(hanging, ct.ss(W1_LEAD)), 1, 1)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_integrator_weight(design_plant: ct.StateSpace, clock: Clock) -> None:
    with pytest.raises(SynthesisError, match=r"W1 .* jω axis.*1/\(s \+ 1e-4\)"):
        hinf.mixsyn_design(design_plant, ct.tf([1.0], [1.0, 0.0]), 0.1)
    assert clock() < PRECHECK_BOUND_S
    # ... and the advice works
    shifted = hinf.mixsyn_design(design_plant, ct.tf([1.0], [1.0, 1e-4]), 0.1, gamma_factor=1.1)
    assert np.max(ct.feedback(design_plant * shifted.K, 1).poles().real) < 0


def test_hinfsyn_integrator_weight(design_plant: ct.StateSpace, clock: Clock) -> None:
    P = _augw(design_plant, ct.ss(ct.tf([1.0], [1.0, 0.0])), ct.ss([], [], [], [[0.1]]))
    with pytest.raises(SynthesisError, match=r"not detectable.*jω axis"):
        hinf.hinfsyn_design(P, 1, 1)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_plant_on_jw_axis(clock: Clock) -> None:
    G = ct.ss(make_model("khan").linearize([0.0, 0.0]))  # joint-angle integrators
    wp = ct.ss(ct.tf([0.5, 5.0], [1.0, 0.005]))
    with pytest.raises(SynthesisError, match=r"pole at s = 0 on the jω axis.*shifted plant"):
        hinf.mixsyn_design(G, ct.append(wp, wp), 0.01)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_plant_jw_zero(clock: Clock) -> None:
    with pytest.raises(SynthesisError, match="jω-axis zero condition"):
        hinf.mixsyn_design(ct.tf([1.0, 0.0], [1.0, 2.0, 1.0]), W1_LEAD, 0.1)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_plant_imaginary_jw_zero(clock: Clock) -> None:
    """A zero pair at ±2j, off every frequency-grid point, is still found."""
    G = ct.tf([0.1, 0.0, 0.4], [1.0, 3.0, 3.0, 1.0])
    with pytest.raises(SynthesisError, match=r"jω-axis zero condition.*ω = 2 rad/s"):
        hinf.mixsyn_design(G, W1_LEAD, 0.1)
    assert clock() < PRECHECK_BOUND_S


def test_hinfsyn_jw_zero(clock: Clock) -> None:
    P = _augw(ct.ss(ct.tf([1.0, 0.0], [1.0, 1.0])), ct.ss(W1_LEAD))  # P12 = −W1 s/(s + 1)
    with pytest.raises(SynthesisError, match=r"jω-axis zero condition fails.*B2\], \[C1, D12"):
        hinf.hinfsyn_design(P, 1, 1)
    assert clock() < PRECHECK_BOUND_S


def test_hinfsyn_jw_zero_of_p21(clock: Clock) -> None:
    """A plant pole on the jω axis is a zero of P21; the hinfsyn path sees it as A4."""
    G = ct.ss(ct.tf([1.0, 1.0], [1.0, 0.0, 1.0]))  # poles at ±j, D = 0
    P = _augw(G, ct.ss(W1_LEAD), ct.ss([], [], [], [[0.1]]))
    with pytest.raises(SynthesisError, match=r"jω-axis zero condition fails.*B1\], \[C2, D21"):
        hinf.hinfsyn_design(P, 1, 1)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_unstabilisable(clock: Clock) -> None:
    G = ct.ss([[1.0, 0.0], [0.0, -2.0]], [[0.0], [1.0]], [[1.0, 1.0]], [[0.001]])
    with pytest.raises(SynthesisError, match=r"\(A, B2\) is not stabilisable.*s = 1 "):
        hinf.mixsyn_design(G, W1_LEAD, 0.1)
    assert clock() < PRECHECK_BOUND_S


def test_mixsyn_undetectable(clock: Clock) -> None:
    G = ct.ss([[1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[0.0, 1.0]], [[0.001]])
    with pytest.raises(SynthesisError, match=r"\(C2, A\) is not detectable.*s = 1 "):
        hinf.mixsyn_design(G, W1_LEAD, 0.1)
    assert clock() < PRECHECK_BOUND_S


def test_hinfsyn_unstabilisable(clock: Clock) -> None:
    # state 1 is unstable and driven by w only; state 2 by u
    P = ct.ss(np.diag([1.0, -1.0]), np.eye(2), [[1.0, 0.0], [1.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(SynthesisError, match="not stabilisable"):
        hinf.hinfsyn_design(P, 1, 1)
    assert clock() < PRECHECK_BOUND_S


def test_hinfsyn_d21_rank(clock: Clock) -> None:
    P = ct.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [0.0, 0.0]])
    with pytest.raises(SynthesisError, match="D21 is rank deficient"):
        hinf.hinfsyn_design(P, 1, 1)
    assert clock() < PRECHECK_BOUND_S


@pytest.mark.parametrize("tiny", [1e-3, 1e-6])
def test_timeout_kills_the_child(tiny: float, clock: Clock) -> None:
    with pytest.raises(SynthesisTimeout, match="timeout_s") as info:
        mq.marques_mixsyn(timeout_s=tiny)
    assert isinstance(info.value, TimeoutError) and isinstance(info.value, SynthesisError)
    assert clock() < PRECHECK_BOUND_S
    assert _no_children()


# Without the pre-check, slycot 0.7.1's sb10ad HANGS on D12 = 0 (python-control #152, #973):
# determined empirically (no return after 20 s); only the child-process timeout bounds it.
def test_unchecked_d12_zero_hang_is_bounded_mixsyn(hanging: ct.StateSpace, clock: Clock) -> None:
    with pytest.raises(SynthesisTimeout):
        hinf.mixsyn_design(hanging, W1_LEAD, None, 1.0, check=False, timeout_s=2.0)
    assert 2.0 <= clock() < 2.0 + PRECHECK_BOUND_S


def test_unchecked_d12_zero_hang_is_bounded_hinf(hanging: ct.StateSpace, clock: Clock) -> None:
    with pytest.raises(SynthesisTimeout):
        hinf.hinfsyn_design(_augw(hanging, ct.ss(W1_LEAD)), 1, 1, check=False, timeout_s=2.0)
    assert 2.0 <= clock() < 2.0 + PRECHECK_BOUND_S


def test_unchecked_slycot_error_is_translated(design_plant: ct.StateSpace, clock: Clock) -> None:
    """Without the pre-check an integrator weight makes sb10ad raise info = 2 (the A4 test)."""
    with pytest.raises(SynthesisError, match=r"info = 2: jω-axis zero condition"):
        hinf.mixsyn_design(design_plant, ct.tf([1.0], [1.0, 0.0]), 0.1, check=False)
    assert clock() < PRECHECK_BOUND_S


def test_spawn_start_method(design_plant: ct.StateSpace, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hinf, "START_METHOD", "spawn")
    design = hinf.mixsyn_design(design_plant, W1_LEAD, 0.1, timeout_s=60.0)
    assert design.report["start_method"] == "spawn"
    assert np.max(ct.feedback(design_plant * design.K, 1).poles().real) < 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"timeout_s": 0.0}, "timeout_s"),
        ({"timeout_s": np.nan}, "timeout_s"),
        ({"gamma_factor": 0.9}, "gamma_factor"),
    ],
)
def test_option_validation(design_plant: ct.StateSpace, kwargs: dict, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        hinf.mixsyn_design(design_plant, W1_LEAD, 0.1, **kwargs)


def test_argument_validation(design_plant: ct.StateSpace) -> None:
    with pytest.raises(DesignError, match="at least one weight"):
        hinf.mixsyn_design(design_plant)
    with pytest.raises(DesignError, match="nmeas"):
        hinf.hinfsyn_design(_augw(design_plant, ct.ss(W1_LEAD)), 2, 1)
    khan = ct.ss(make_model("khan").linearize([0.0, 0.0]))
    with pytest.raises(DesignError, match="W1 needs 2 inputs"):  # augw would accept it silently
        hinf.mixsyn_design(khan, W1_LEAD, 0.01)
    with pytest.raises(DesignError, match="bandwidth"):
        hinf.arm_mixsyn(ct.ss(make_model("khan").linearize([0.0, 0.0])), -1.0)


def _design_in_daemon(queue: Any) -> None:
    import gymnasium as gym

    from armbench.baselines import make

    queue.put(make("hinf-mixsyn", gym.make("armbench/KhanTracking-v0")).name)


def test_synthesis_runs_in_a_daemonic_process() -> None:
    # Dask workers and multiprocessing.Pool workers are daemonic and may not start the killable
    # child the synthesis normally runs in: there it solves in-process
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_design_in_daemon, args=(queue,), daemon=True)
    proc.start()
    name = queue.get(timeout=120)
    proc.join(30)
    assert name == "hinf-mixsyn" and proc.exitcode == 0
