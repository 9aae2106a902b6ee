"""H-infinity mixed-sensitivity synthesis [Marques] with pre-checks and a bounded solver.

``control.mixsyn``/``hinfsyn`` call slycot's ``sb10ad``, which raises on jω-axis poles/zeros of
the generalized plant and *hangs* on ``D12 = 0`` (python-control #152, #973; with slycot 0.7.1 it
also hangs on an unstabilisable or undetectable plant).  The design functions therefore

1. check the assumptions on the augmented plant ``P`` first — D12 full column rank, D21 full row
   rank, (A, B2) stabilisable and (C2, A) detectable (PBH on eigenvalues with Re ≥ 0), the two
   jω-axis rank conditions — and, for mixsyn, stable weights and no jω-axis plant poles/zeros;
   each failure raises :class:`SynthesisError` naming the condition and the fix;
2. run slycot in a child process (``fork`` on Linux: cheap, inherits the imports; ``spawn``
   elsewhere, which needs this module importable in the child) that is killed after
   ``timeout_s`` (:class:`SynthesisTimeout`); slycot errors are translated;
3. rebuild the controller in the parent and check internal stability of the closed loop.

Sign convention (verified in the tests): ``augw`` feeds the controller ``v = w − G u = r − y`` and
``sb10ad`` returns ``u = K v``, so the controller is used as ``u = K (r − y)``: ordinary unity
*negative* feedback, ``S = (I + G K)⁻¹`` (the "u = −k y" in the mixsyn docstring is misleading).
"""

from __future__ import annotations

import copy
import functools
import multiprocessing as mp
import pickle
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from multiprocessing.connection import Connection
from types import MappingProxyType
from typing import Any, Literal, TypeAlias

import control as ct
import numpy as np
from numpy.typing import NDArray
from scipy import linalg

from armbench.errors import DesignError, SynthesisError, SynthesisTimeout

Array = NDArray[np.float64]
Weight: TypeAlias = "float | ct.TransferFunction | ct.StateSpace | None"
START_METHOD = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
RANK_RTOL = 1e-8  # relative tolerance of every rank test
_AXIS_TOL = 1e-6  # |Re λ| ≤ _AXIS_TOL · max(1, |λ|) counts as "on the jω axis"
_SHIFT_ADVICE = "shift the pole slightly into the LHP, e.g. 1/(s + 1e-4) instead of 1/s"
_SB10AD_INFO = {
    1: "jω-axis zero condition: [[A − jωI, B2], [C1, D12]] lost column rank",
    2: "jω-axis zero condition: [[A − jωI, B1], [C2, D21]] lost row rank",
    3: "D12 is not of full column rank",
    4: "D21 is not of full row rank",
    5: "an SVD did not converge",
    6: "the controller is not admissible (gamma too small)",
    7: "the X-Riccati equation was not solved (not admissible or numerical difficulties)",
    8: "the Y-Riccati equation was not solved (not admissible or numerical difficulties)",
    9: "det(I + Tu·D11hat·Ty·D22) = 0",
    10: "numerical problems estimating singular values of D11 blocks",
    11: "I − D22·DK or I − DK·D22 is singular",
    12: "a stabilising controller cannot be found",
}


@dataclass(frozen=True)
class HinfDesign:
    """Result of an H-infinity design: ``u = K (r − y)`` for mixsyn, ``u = K y`` for ``P``."""

    K: ct.StateSpace
    closed_loop: ct.StateSpace  # w → z with the controller in place
    gamma: float
    P: ct.StateSpace
    weights: tuple[ct.StateSpace | None, ...] = ()
    report: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class _Job:
    """Picklable description of one slycot call (numpy arrays only)."""

    P: tuple[Array, Array, Array, Array]
    nmeas: int
    ncon: int
    mixsyn: tuple[Any, ...] | None  # (G, W1, W2, W3) as (A, B, C, D) tuples or None
    gamma_factor: float


# ----------------------------------------------------------------------------- weights


def gen_filter(
    beta: float, alpha: float, omega_c: float, zeta1: float, zeta2: float
) -> ct.TransferFunction:
    """[Marques] second-order weight β (α s² + 2ζ1ωc√α s + ωc²) / (β s² + 2ζ2ωc√β s + ωc²).

    ``beta`` is the DC gain, ``alpha`` the high-frequency gain, ``omega_c`` sets the corners
    (``ωc/√α`` and ``ωc/√β``), ``zeta1``/``zeta2`` the damping of numerator/denominator.
    """
    values = {"beta": beta, "alpha": alpha, "omega_c": omega_c, "zeta1": zeta1, "zeta2": zeta2}
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise DesignError(f"gen_filter needs {name} > 0 and finite (got {value!r})")
    num = [beta * alpha, beta * 2 * zeta1 * omega_c * np.sqrt(alpha), beta * omega_c**2]
    den = [beta, 2 * zeta2 * omega_c * np.sqrt(beta), omega_c**2]
    return ct.tf(num, den)


def _as_ss(w: Weight, size: int, name: str) -> ct.StateSpace | None:
    if w is None or not isinstance(w, ct.TransferFunction | ct.StateSpace):
        return None if w is None else ct.ss([], [], [], float(w) * np.eye(size))
    if ct.ss(w).ninputs != size:  # augw would silently use only part of the signal
        raise DesignError(
            f"weight {name} needs {size} inputs (it has {w.ninputs}): pass a scalar for w·I or "
            "a diagonal weight built with control.append"
        )
    return ct.ss(w)


# ----------------------------------------------------------------------------- pre-checks


def _mats(sys: ct.StateSpace) -> tuple[Array, Array, Array, Array]:
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sys.A, sys.B, sys.C, sys.D))
    return A, B, C, D


def _rank(M: NDArray[Any], scale: float) -> int:
    s = np.linalg.svd(M, compute_uv=False) if M.size else np.zeros(0)
    return int(np.sum(s > RANK_RTOL * max(1.0, scale)))


def _fmt(z: complex) -> str:
    re, im = float(np.real(z)) + 0.0, float(np.imag(z))
    return f"{re:.4g}" if im == 0 else f"{re:.4g}{im:+.4g}j"


def _on_axis(lam: complex) -> bool:
    return abs(lam.real) <= _AXIS_TOL * max(1.0, abs(lam))


def _check_feedthrough(D: Array, nmeas: int, ncon: int) -> None:
    p1, m1 = D.shape[0] - nmeas, D.shape[1] - ncon
    D12, D21 = D[:p1, m1:], D[p1:, :m1]
    scale = float(np.linalg.norm(D, 2)) if D.size else 1.0
    r12, r21 = _rank(D12, scale), _rank(D21, scale)
    if r12 < ncon:
        raise SynthesisError(
            f"D12 is rank deficient (rank {r12} < {ncon} inputs): add a control-effort weight W2 "
            "with a nonzero feedthrough, or give the plant a nonzero D term (the [Marques] "
            "design set D = |G(j100)|); sb10ad hangs on D12 = 0 (python-control #152, #973)"
        )
    if r21 < nmeas:
        raise SynthesisError(
            f"D21 is rank deficient (rank {r21} < {nmeas} measurements): every measurement "
            "needs direct noise/reference feedthrough from w (add a sensor-noise input)"
        )


def _pbh(A: Array, B: Array, condition: str, failure: str) -> None:
    """PBH test: rank [A − λI, B] = n for every eigenvalue with Re λ ≥ 0 (up to tolerance)."""
    n = A.shape[0]
    scale = float(np.linalg.norm(np.hstack([A, B]), 2)) if n else 1.0
    for lam in np.linalg.eigvals(A) if n else []:
        if lam.real < -_AXIS_TOL * max(1.0, abs(lam)):
            continue
        if _rank(np.hstack([A - lam * np.eye(n), B]), scale) < n:
            where, advice = (
                ("on the jω axis", _SHIFT_ADVICE)
                if _on_axis(lam)
                else ("in the right half-plane", "make that mode reachable and visible")
            )
            raise SynthesisError(
                f"{condition}: the generalized plant's mode at s = {_fmt(lam)} {where} is {failure}"
                f" (typically a weight or plant pole there): {advice}"
            )


def _zero_candidates(M: Array, n: int) -> Array:
    """Finite zeros of the pencil [[A − sI, B], [C, D]] squared down by a fixed random map."""
    rows, cols = M.shape
    rng = np.random.default_rng(0)
    if rows > cols:
        M = np.vstack([M[:n], rng.standard_normal((cols - n, rows - n)) @ M[n:]])
    elif cols > rows:
        M = np.hstack([M[:, :n], M[:, n:] @ rng.standard_normal((cols - n, rows - n))])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    z = linalg.eigvals(M, N) if M.size else np.zeros(0)
    return np.asarray(z[np.isfinite(z)])


def _jw_rank_drop(A: Array, B: Array, C: Array, D: Array) -> tuple[float, float] | None:
    """First ω ≥ 0 where [[A − jωI, B], [C, D]] loses rank min(shape), with its deficiency.

    Exact test (σ_min ≤ tol · ‖[[A, B], [C, D]]‖) at ω = 0, at the eigenvalues' and candidate
    zeros' imaginary parts; on a log grid the scale-free test σ_min/σ_max(D + C(jωI − A)⁻¹B)
    (which roll-off of a strictly proper map cannot trip) catches directional rank loss.
    """
    n = A.shape[0]
    M = np.block([[A, B], [C, D]])
    scale = max(1.0, float(np.linalg.norm(M, 2)))
    eig = np.linalg.eigvals(A) if n else np.zeros(0)
    z = _zero_candidates(M, n)
    exact = np.concatenate([[0.0], np.abs(eig.imag), np.abs(z[[_on_axis(c) for c in z]].imag)])
    for w in np.unique(exact):
        Mw = M.astype(complex)
        Mw[:n, :n] -= 1j * w * np.eye(n)
        s = np.linalg.svd(Mw, compute_uv=False)
        if s[-1] <= RANK_RTOL * scale:
            return float(w), float(s[-1] / scale)
    for w in np.logspace(-3, 4, 120):
        if np.any(np.abs(1j * w - eig) <= _AXIS_TOL * w):
            continue
        H = D + C @ np.linalg.solve(1j * w * np.eye(n) - A, B) if n else D.astype(complex)
        s = np.linalg.svd(H, compute_uv=False)
        if s[-1] <= RANK_RTOL * s[0]:
            return float(w), float(s[-1] / max(s[0], 1e-300))
    return None


def _check_jw_conditions(mats: tuple[Array, ...], nmeas: int, ncon: int) -> None:
    A, B, C, D = mats
    p1, m1 = C.shape[0] - nmeas, B.shape[1] - ncon
    hit = _jw_rank_drop(A, B[:, m1:], C[:p1], D[:p1, m1:])
    if hit is not None:
        raise SynthesisError(
            f"jω-axis zero condition fails: rank [[A − jωI, B2], [C1, D12]] < n + m2 at "
            f"ω = {hit[0]:.4g} rad/s (σ_min/scale = {hit[1]:.1e}); P12 (control → performance) "
            "has a zero on the jω axis, typically a plant zero there: move it off the axis"
        )
    hit = _jw_rank_drop(A.T, C[p1:].T, B[:, :m1].T, D[p1:, :m1].T)
    if hit is not None:
        raise SynthesisError(
            f"jω-axis zero condition fails: rank [[A − jωI, B1], [C2, D21]] < n + p2 at "
            f"ω = {hit[0]:.4g} rad/s (σ_min/scale = {hit[1]:.1e}); P21 (w → measurement) has a "
            f"zero on the jω axis, typically a plant or weight pole on the jω axis: {_SHIFT_ADVICE}"
        )


def _precheck_generalized(P: ct.StateSpace, nmeas: int, ncon: int) -> list[str]:
    A, B, C, D = mats = _mats(P)
    p1, m1 = C.shape[0] - nmeas, B.shape[1] - ncon
    if not (0 < nmeas <= C.shape[0] and 0 < ncon <= B.shape[1]) or p1 < ncon or m1 < nmeas:
        raise DesignError(
            f"P has {B.shape[1]} inputs and {C.shape[0]} outputs: need 0 < ncon ({ncon}) ≤ "
            f"outputs − nmeas and 0 < nmeas ({nmeas}) ≤ inputs − ncon"
        )
    _check_feedthrough(D, nmeas, ncon)
    _pbh(A, B[:, m1:], "(A, B2) is not stabilisable", "not reachable from the control input")
    _pbh(A.T, C[p1:].T, "(C2, A) is not detectable", "not seen by the measurement")
    _check_jw_conditions(mats, nmeas, ncon)
    return ["D12 rank", "D21 rank", "(A, B2) stabilisable", "(C2, A) detectable", "A3", "A4"]


def _precheck_mixsyn(G: ct.StateSpace, weights: Sequence[ct.StateSpace | None]) -> list[str]:
    for name, W in zip(("W1", "W2", "W3"), weights, strict=True):
        for p in W.poles() if W is not None and W.nstates else []:
            if _on_axis(p) or p.real > 0:
                where = "on the jω axis" if _on_axis(p) else "in the right half-plane"
                raise SynthesisError(
                    f"weight {name} has a pole at s = {_fmt(p)} {where}; mixsyn weights must be "
                    f"stable (their states are invisible to the measurement): {_SHIFT_ADVICE}"
                )
    for p in G.poles() if G.nstates else []:
        if _on_axis(p):
            raise SynthesisError(
                f"plant G has a pole at s = {_fmt(p)} on the jω axis, which becomes a jω-axis zero "
                "of P21 = [I, −G]: design on a shifted plant (A − εI, e.g. ε = 1e-3; arm_mixsyn "
                "does this) and check the loop on the true plant"
            )
    hit = _jw_rank_drop(*_mats(G))
    if hit is not None:
        raise SynthesisError(
            f"jω-axis zero condition: plant G has a transmission zero on the jω axis at "
            f"ω = {hit[0]:.4g} rad/s; S is pinned to 1 there and the Riccati solutions become "
            "singular: move the zero slightly into the LHP (e.g. s → s + 1e-3)"
        )
    return ["weights stable", "no jω-axis plant poles", "no jω-axis plant zeros"]


def _checked_once(
    kind: Literal["generalized", "mixsyn"],
    mats: tuple[tuple[Array, Array, Array, Array] | None, ...],
    nmeas: int,
    ncon: int,
) -> list[str]:
    """The pre-checks of a problem given by its matrices (``generalized``: ``(P,)``;
    ``mixsyn``: ``(G, W1, W2, W3)``, None for no weight), run once per process: they are
    pure functions of the matrices, and the evaluator designs a controller for every case of a
    scenario on the same nominal plant."""
    return list(_checked(kind, pickle.dumps(mats, protocol=5), nmeas, ncon))


@functools.lru_cache(maxsize=64)  # bounded: 64 problems (their pickled matrices, check names)
def _checked(kind: str, problem: bytes, nmeas: int, ncon: int) -> tuple[str, ...]:
    """:func:`_checked_once` of the pickled matrices (a failed check raises and is not kept)."""
    systems = [None if m is None else ct.ss(*m) for m in pickle.loads(problem)]
    if kind == "generalized":
        return tuple(_precheck_generalized(systems[0], nmeas, ncon))
    return tuple(_precheck_mixsyn(systems[0], systems[1:]))


# ----------------------------------------------------------------------------- bounded solver


def _solve(job: _Job) -> dict[str, Any]:
    from slycot import sb10ad  # type: ignore[import-untyped]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        P = ct.ss(*job.P)
        if job.mixsyn is not None:
            G, *ws = (None if m is None else ct.ss(*m) for m in job.mixsyn)
            K, cl, (gamma, rcond) = ct.mixsyn(G, *ws)
        else:
            K, cl, gamma, rcond = ct.hinfsyn(P, job.nmeas, job.ncon)
        out = {"K": _mats(K), "cl": _mats(cl), "gamma_opt": float(gamma), "rcond": rcond}
        out["gamma"] = job.gamma_factor * float(gamma)
        if job.gamma_factor > 1.0:  # suboptimal central controller: no poles near infinity
            dims = (P.nstates, P.ninputs, P.noutputs, job.ncon, job.nmeas)
            res = sb10ad(*dims, out["gamma"], *job.P, job=4)
            out.update(K=tuple(res[1:5]), cl=tuple(res[5:9]), rcond=res[9])
    return {**out, "rcond": np.asarray(out["rcond"], dtype=float)}


def _child(conn: Connection, job: _Job) -> None:
    from slycot.exceptions import (  # type: ignore[import-untyped]
        SlycotArithmeticError,
        SlycotParameterError,
    )

    try:
        conn.send(("ok", _solve(job)))
    except (SlycotArithmeticError, SlycotParameterError) as exc:
        conn.send(("slycot", int(exc.info), " ".join(str(exc).split())))
    except (ValueError, ArithmeticError) as exc:  # numpy LinAlgError is a ValueError
        conn.send(("error", type(exc).__name__, " ".join(str(exc).split())))
    finally:
        conn.close()


def _stop(proc: mp.process.BaseProcess) -> None:
    """SIGTERM, then SIGKILL if the child is still alive 2 s later; always reap it."""
    for signal in (proc.terminate, proc.kill):
        if proc.is_alive():
            signal()
            proc.join(2.0)
    proc.join()


def _check_options(timeout_s: float, gamma_factor: float) -> None:
    if not (np.isfinite(timeout_s) and timeout_s > 0):
        raise DesignError(f"timeout_s must be a positive finite number of seconds ({timeout_s})")
    if not (np.isfinite(gamma_factor) and gamma_factor >= 1.0):
        raise DesignError(f"gamma_factor must be ≥ 1 (1 = optimal γ; got {gamma_factor})")


class _LocalPipe:
    """Stand-in for a pipe end when the solver runs in this process (see `_run_bounded`)."""

    def __init__(self) -> None:
        self.msg: Any = ("error", "crash", "the solver returned no result")

    def send(self, msg: Any) -> None:
        self.msg = msg

    def close(self) -> None:
        """Nothing to release."""


def _solve_once(job: _Job, timeout_s: float) -> dict[str, Any]:
    """:func:`_run_bounded`, each distinct problem solved once per process (the evaluator
    designs a controller for every case of a scenario, on the same nominal plant)."""
    return copy.deepcopy(_solved(pickle.dumps(job, protocol=5), timeout_s))


@functools.lru_cache(maxsize=64)  # bounded: a few kB per solved problem
def _solved(job_pickle: bytes, timeout_s: float) -> dict[str, Any]:
    """The solution of the pickled job (a failure raises and is not cached)."""
    job: _Job = pickle.loads(job_pickle)
    return _run_bounded(job, timeout_s)


def _run_bounded(job: _Job, timeout_s: float) -> dict[str, Any]:
    if mp.current_process().daemon:
        # a daemonic process (a Dask worker, a multiprocessing.Pool worker) may not start
        # children: solve in-process, without the time bound (the pre-checks still apply)
        local = _LocalPipe()
        _child(local, job)  # type: ignore[arg-type]
        return _interpret(local.msg)
    ctx: Any = mp.get_context(START_METHOD)
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, job), daemon=True)
    proc.start()
    send.close()
    try:
        if not recv.poll(timeout_s):
            raise SynthesisTimeout(
                f"sb10ad did not finish within timeout_s = {timeout_s:g} s and was killed: "
                "raise timeout_s, or check the problem (run with check=True)"
            )
        msg = recv.recv()
    except EOFError:
        msg = ("error", "crash", "the solver process exited without a result")
    finally:
        recv.close()
        _stop(proc)
    return _interpret(msg)


def _interpret(msg: Any) -> dict[str, Any]:
    if msg[0] == "slycot":
        meaning = _SB10AD_INFO.get(msg[1], "unknown info code")
        raise SynthesisError(f"slycot sb10ad failed (info = {msg[1]}: {meaning}): {msg[2]}")
    if msg[0] == "error":
        raise SynthesisError(f"H-infinity synthesis failed ({msg[1]}): {msg[2]}")
    return dict(msg[1])


def _synthesize(
    P: ct.StateSpace, job: _Job, timeout_s: float, checks: list[str], t0: float
) -> HinfDesign:
    """Bounded solve, controller rebuild and the internal-stability post-check."""
    res = _solve_once(job, timeout_s)
    K, cl = ct.ss(*res["K"]), ct.ss(*res["cl"])
    A, B, C, D = _mats(P)
    m1, p1 = B.shape[1] - job.ncon, C.shape[0] - job.nmeas
    P22 = ct.ss(A, B[:, m1:], C[p1:], D[p1:, m1:])
    poles = ct.feedback(P22, K, sign=1).poles()  # sb10ad convention: u = K y
    abscissa = float(np.max(poles.real))
    if abscissa >= 0:
        raise SynthesisError(
            f"the synthesized closed loop is unstable (max Re pole = {abscissa:.3g}): "
            "revise the weights (the problem may be numerically ill-posed)"
        )
    report = {
        "checks": tuple(checks),
        "gamma": res["gamma"],
        "gamma_opt": res["gamma_opt"],
        "rcond": tuple(np.asarray(res["rcond"], dtype=float).tolist()),
        "closed_loop_abscissa": abscissa,
        "controller_order": K.nstates,
        "start_method": START_METHOD,
        "elapsed_s": time.monotonic() - t0,
    }
    return HinfDesign(K, cl, float(res["gamma"]), P, report=MappingProxyType(report))


def hinfsyn_design(
    P: ct.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    timeout_s: float = 120.0,
    check: bool = True,
    gamma_factor: float = 1.0,
) -> HinfDesign:
    """H-infinity controller ``u = K y`` for a generalized plant (last ``nmeas`` outputs are
    measurements, last ``ncon`` inputs controls), pre-checked and time-bounded.

    ``gamma_factor > 1`` re-solves at ``gamma_factor · γ_opt`` (suboptimal central controller,
    better conditioned than the near-optimal one whose poles run off towards −∞).
    """
    _check_options(timeout_s, gamma_factor)
    P, t0 = ct.ss(P), time.monotonic()
    checks = _checked_once("generalized", (_mats(P),), nmeas, ncon) if check else []
    return _synthesize(P, _Job(_mats(P), nmeas, ncon, None, gamma_factor), timeout_s, checks, t0)


def mixsyn_design(
    G: ct.StateSpace | ct.TransferFunction,
    W1: Weight = None,
    W2: Weight = None,
    W3: Weight = None,
    *,
    timeout_s: float = 120.0,
    check: bool = True,
    gamma_factor: float = 1.0,
) -> HinfDesign:
    """Mixed-sensitivity design ‖[W1 S; W2 K S; W3 T]‖∞ ≤ γ via ``control.mixsyn``.

    Scalar weights become ``w·I``.  The controller is used as ``u = K (r − y)``.
    """
    _check_options(timeout_s, gamma_factor)
    G, t0 = ct.ss(G), time.monotonic()
    ny, nu = G.noutputs, G.ninputs
    ws = (_as_ss(W1, ny, "W1"), _as_ss(W2, nu, "W2"), _as_ss(W3, ny, "W3"))
    if all(w is None for w in ws):
        raise DesignError("mixsyn needs at least one weight (W1, W2 or W3)")
    packed = tuple(None if w is None else _mats(w) for w in (G, *ws))
    checks = _checked_once("mixsyn", packed, ny, nu) if check else []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # augw uses the deprecated connect()
        P = ct.augw(G, *ws)
    if check:
        checks += _checked_once("generalized", (_mats(P),), ny, nu)
    design = _synthesize(P, _Job(_mats(P), ny, nu, packed, gamma_factor), timeout_s, checks, t0)
    unity = ct.feedback(G * design.K, np.eye(ny)).poles()
    rep = {**design.report, "unity_feedback_poles": tuple(unity.tolist())}
    return replace(design, weights=ws, report=MappingProxyType(rep))


def loops(
    G: ct.StateSpace | ct.TransferFunction, K: ct.StateSpace
) -> tuple[ct.StateSpace, ct.StateSpace, ct.StateSpace]:
    """(S, T, K S) of the unity negative-feedback loop ``u = K (r − y)``."""
    G, eye = ct.ss(G), np.eye(ct.ss(G).noutputs)
    S = ct.feedback(ct.ss([], [], [], eye), G * K)
    return S, ct.feedback(G * K, eye), K * S


# ----------------------------------------------------------------------------- [Marques]


# ----------------------------------------------------------------------------- two-link arm


def arm_mixsyn(
    G: ct.StateSpace,
    bandwidth_rad_s: float,
    *,
    peak: float = 2.0,
    steady_state: float = 1e-3,
    effort: float = 0.01,
    W3: Weight = None,
    pole_shift: float | None = None,
    gamma_factor: float = 1.1,
    timeout_s: float = 120.0,
) -> HinfDesign:
    """MIMO mixed-sensitivity design for a two-link arm linearisation (joint angles out).

    W1 = diag((s/M + ωb)/(s + ωb·A)) with M = ``peak``, A = ``steady_state``; W2 = ``effort``·I
    (in 1/(input unit): the effort bound is ``|K S| ≲ γ/effort``).  If G has jω-axis poles (the
    joint-angle integrators), the design uses A − εI with ε = ``pole_shift`` (default 20 % of
    the bandwidth); the controller is then checked on the true G.  Like any S/KS design it
    cancels the (shifted) plant poles, so the true loop keeps a nearly cancelled mode near −ε
    that input disturbances and moves excite: with ε at 1 % of the bandwidth the ``khan`` arm
    was still 0.11 rad off at the end of its 5 s quintic move; at 20 % the nominal-plant
    ``khan`` scenarios (the move, the sinusoidal and constant disturbances, 10x noise) meet
    their 0.03 rad band, with all-channel margins 17 dB / 52 deg (disk margin 0.95) and ``|S|``
    peak 3 dB on the tangent loop (50 %: 31 deg, 6 dB); the friction x2/x4, 2 kg payload and
    25 N m saturation cases still fail.
    """
    if not (bandwidth_rad_s > 0 and peak >= 1 and 0 < steady_state < 1 and effort > 0):
        raise DesignError("need bandwidth_rad_s > 0, peak ≥ 1, 0 < steady_state < 1, effort > 0")
    G = ct.ss(G)
    A, B, C, D = _mats(G)
    eps = 0.0
    if G.nstates and any(_on_axis(p) for p in G.poles()):
        eps = 0.2 * bandwidth_rad_s if pole_shift is None else pole_shift
        if not eps > 0:
            raise DesignError(f"G has jω-axis poles: pole_shift must be > 0 (got {eps})")
        A = A - eps * np.eye(A.shape[0])
    ny = G.noutputs
    wp = ct.tf([1.0 / peak, bandwidth_rad_s], [1.0, bandwidth_rad_s * steady_state])
    W1 = ct.append(*[ct.ss(wp)] * ny) if ny > 1 else ct.ss(wp)
    design = mixsyn_design(
        ct.ss(A, B, C, D), W1, effort, W3, timeout_s=timeout_s, gamma_factor=gamma_factor
    )
    poles = ct.feedback(G * design.K, np.eye(ny)).poles()
    if np.max(poles.real) >= 0:
        raise SynthesisError(
            f"the controller designed on the shifted plant does not stabilise the true plant "
            f"(max Re pole {np.max(poles.real):.3g}): reduce pole_shift or the bandwidth"
        )
    rep = {**design.report, "true_plant_poles": tuple(poles.tolist()), "pole_shift": eps}
    return replace(design, report=MappingProxyType(rep))
