"""``armbench reproduce``: each source document's published numbers next to armbench's.

:func:`reproduce` measures every entry of :mod:`armbench.evaluate.papers.published` (plant
linearisations, design gains and coefficients, step responses, margins, simulated outcomes)
and returns one :class:`ReproRow` per published number: ``match`` when the measurement is
within the printed precision (or on the stated side of a bound), ``differs`` with the
documented reason otherwise. :func:`to_markdown` renders the tables; :func:`write` stores
them (markdown and JSON) with the documents' figures re-created next to a description of the
originals.
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import control
import gymnasium as gym
import numpy as np
import numpy.typing as npt

from armbench._names import unknown_name
from armbench.analysis.loops import (
    make_loop,
    robust_stability_input_multiplicative,
    singular_values,
    step_metrics,
)
from armbench.analysis.plotting import subplots
from armbench.analysis.psm import (
    PSMResult,
    characteristic_basis,
    fragility_check,
    parametric_stability_margin,
    psm_sweep,
)
from armbench.baselines import make
from armbench.baselines.design import ServoLQR
from armbench.baselines.loopshaping import khan_weights, loop_shaping_synthesis
from armbench.baselines.lqg import design_lqg_ltr
from armbench.baselines.marques import (
    PERTURBED_SCALES,
    continuous_controller,
    marques_controller,
)
from armbench.envs import Disturbance, SensorNoise, Step, make_model
from armbench.envs.params import MARQUES_INTERVAL, MARQUES_POT_GAIN_V_PER_RAD
from armbench.envs.tasks import TASKS
from armbench.evaluate.papers.published import (
    DOCUMENTS,
    KEEL_EXAMPLE_1,
    MARQUES_PSM_LOOP,
    MARQUES_PSM_LOOP_SECOND_PRINTING,
    PUBLISHED,
    Published,
    PublishedLoop,
    of_document,
)
from armbench.evaluate.spec.scenarios import get_scenario

Status = Literal["match", "differs"]
DEG = math.pi / 180.0
#: the keys of one ``--json`` row (``reason`` is added to ``differs`` rows)
ROW_KEYS = ("document", "quantity", "published", "measured", "rel_error", "status", "source")


def _id(task: str) -> str:
    """The registered (``-v0``, task-cost) id of ``task`` (the documents' experiments)."""
    env_id = TASKS[task].env_id
    if env_id is None:
        raise ValueError(f"task {task!r} has no registered id")
    return env_id


@dataclass(frozen=True)
class ReproRow:
    """One published number against armbench's measurement.

    Attributes
    ----------
    document : str
        Short name of the document (``bhadra``, ``khan``, ``marques``, ``cs223a``, ``keel``).
    quantity : str
        What the number is, with its unit.
    published : float
        The printed value (a bound's limit; 1/0 for a stated yes/no outcome).
    measured : float
        What armbench computes.
    rel_error : float or None
        ``|measured - published| / |published|`` (None if either is not finite or the
        published value is 0).
    status : {"match", "differs"}
        ``match``: within the printed precision (or on the bound's side).
    source : str
        Where the document prints the number.
    precision : str
        The printed precision in words.
    reason : str or None
        For ``differs``: the documented reason.
    key : str
        The entry's key in :data:`armbench.evaluate.papers.published.PUBLISHED`.
    """

    document: str
    quantity: str
    published: float
    measured: float
    rel_error: float | None
    status: Status
    source: str
    precision: str
    reason: str | None
    key: str

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` row: :data:`ROW_KEYS`, plus ``reason`` for a ``differs`` row."""
        out: dict[str, Any] = {
            "document": self.document,
            "quantity": self.quantity,
            "published": self.published,
            "measured": self.measured if math.isfinite(self.measured) else None,
            "rel_error": self.rel_error,
            "status": self.status,
            "source": self.source,
        }
        if self.status == "differs":
            out["reason"] = self.reason
        return out


def row(entry: Published, measured: float) -> ReproRow:
    """Compare one measurement with its published entry."""
    measured = float(measured)
    p = entry.value
    rel = abs(measured - p) / abs(p) if p != 0 and math.isfinite(measured) else None
    ok = entry.agrees(measured)
    reason = None
    if not ok:
        reason = entry.reason or "no documented reason (a regression?)"
    return ReproRow(
        entry.document,
        entry.quantity,
        p,
        measured,
        rel,
        "match" if ok else "differs",
        entry.source,
        entry.precision,
        reason,
        entry.key,
    )


# ------------------------------------------------------------------------------ figures
@dataclass(frozen=True)
class Figure:
    """A re-created figure: its file and what the original shows."""

    path: Path
    original: str


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


# ------------------------------------------------------------------------------ simulation
def _rollout(
    env: gym.Env, policy: Any, steps: int, **options: object
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], bool]:
    """States and applied inputs of one closed-loop episode (seed 0)."""
    obs, _ = env.reset(seed=0, options=options or None)
    state, xs, us, term = None, [], [], False
    for _ in range(steps):
        action, state = policy.predict(obs, state)
        obs, _, term, _, info = env.step(action)
        xs.append(info["state"])
        us.append(info["u_applied"])
        if term:
            break
    return np.asarray(xs), np.asarray(us), bool(term)


# ------------------------------------------------------------------------------ [Bhadra]
def _bhadra_lqr_design(design: ServoLQR) -> dict[str, float]:
    """[Bhadra]'s LQR design (eq. 20, 21, Table 3) recomputed with python-control.

    ``design`` is the ``lqr`` baseline's design for ``bhadra``: armbench's linearisation,
    augmented with the output integrals, state ``(z1, z2, theta1, theta2, theta1dot,
    theta2dot)`` in deg s, deg and deg/s, input in N m, ``Q = diag(1, 1, 1, 1, 0, 0)``,
    ``R = 1e-4 I``. ``control.lqr`` gives ``G`` (N m per state unit), ``control.care`` the
    stabilising CARE solution ``K`` (``G = R^-1 B^T K``); the closed-loop poles ``eig(A - B G)``
    (1/s) with ``control.damp``'s damping ratio and natural frequency (rad/s), and the time
    constant ``tau = 1/(zeta omega_n)`` (s).
    """
    m: dict[str, float] = {}
    a, b, q, r = design.a_aug, design.b_aug, design.q, design.r
    gain, _, _ = control.lqr(a, b, q, r)
    care, _, care_gain = control.care(a, b, q, r)
    gain, care = np.asarray(gain), np.asarray(care)
    for other in (np.asarray(care_gain), design.gain):  # the baseline simulates this design
        if not np.allclose(other, gain, rtol=1e-8, atol=1e-8):
            raise RuntimeError("control.lqr, control.care and the lqr baseline disagree on G")
    for (i, j), v in np.ndenumerate(gain):
        m[f"bhadra/lqr_G[{i},{j}]"] = v
    for i, j in zip(*np.triu_indices(care.shape[0]), strict=True):
        m[f"bhadra/lqr_K[{i},{j}]"] = care[i, j]
    closed = control.ss(a - b @ gain, b, np.eye(a.shape[0]), 0)
    wn, zeta, poles = control.damp(closed, doprint=False)
    pairs = sorted((k for k, p in enumerate(poles) if p.imag > 0), key=lambda k: -wn[k])
    reals = sorted((k for k, p in enumerate(poles) if p.imag == 0), key=lambda k: wn[k])
    for name, k in zip(("fast_pair", "slow_pair", "real_slow", "real_fast"), pairs + reals,
                       strict=True):  # fmt: skip
        m[f"bhadra/lqr_pole_{name}.re"] = poles[k].real
        if poles[k].imag > 0:
            m[f"bhadra/lqr_pole_{name}.im"] = poles[k].imag
        m[f"bhadra/lqr_pole_{name}.zeta"] = zeta[k]
        m[f"bhadra/lqr_pole_{name}.wn"] = wn[k]
        m[f"bhadra/lqr_pole_{name}.tau"] = 1.0 / (zeta[k] * wn[k])
    return m


def _bhadra_ltr_target(target_poles: npt.ArrayLike, target_loop: control.StateSpace
                       ) -> dict[str, float]:  # fmt: skip
    """The LQG/LTR target loop's closed-loop poles ``eig(A - H_f C)`` (eq. 24) and its
    transmission zeros (eq. 25), each real (1/s) and in ascending order."""
    m: dict[str, float] = {}
    for k, p in enumerate(np.sort(np.real(np.asarray(target_poles)))):
        m[f"bhadra/ltr_target_pole_{k + 1}"] = p
    for k, z in enumerate(np.sort(np.real(control.zeros(target_loop)))):
        m[f"bhadra/ltr_target_zero_{k + 1}"] = z
    return m


def _bhadra(out: Path | None) -> tuple[dict[str, float], list[Figure]]:
    m: dict[str, float] = {}
    lin = make_model("bhadra").linearize([90 * DEG, 0.0])
    a, b = np.asarray(lin.A), np.asarray(lin.B)
    for i, j in ((2, 0), (2, 1), (3, 0), (3, 1)):
        m[f"bhadra/A[{i},{j}]"] = a[i, j]
        m[f"bhadra/B[{i},{j}]"] = b[i, j]
        m[f"bhadra/B_deg[{i},{j}]"] = b[i, j] / DEG
    poles = np.sort(np.abs(np.linalg.eigvals(a).real))
    m["bhadra/pole_slow"], m["bhadra/pole_fast"] = poles[0], poles[-1]
    b_deg = b / DEG
    dc = np.asarray(lin.C) @ np.linalg.solve(-a, b_deg)  # C is unchanged by the degree scaling
    for i in range(2):
        for j in range(2):
            m[f"bhadra/dc_gain[{i},{j}]"] = dc[i, j]
    sv = np.linalg.svd(dc, compute_uv=False)
    m["bhadra/dc_sv_max"], m["bhadra/dc_sv_min"] = sv[0], sv[1]
    m["bhadra/gravity_q1"], m["bhadra/gravity_q2"] = make_model("bhadra").equilibrium_input(
        [0.0, 0.0]
    )

    # LQR with integral action on the nonlinear arm, no noise, 1 deg steps
    env = gym.make(_id("bhadra-upright"), noise=SensorNoise(), max_episode_steps=1000)
    pol = make("lqr", env)
    m |= _bhadra_lqr_design(pol.design)
    op = np.array([90 * DEG, 0.0])
    dt = float(env.unwrapped.dt)  # type: ignore[attr-defined]
    responses = []
    for joint in (0, 1):
        final = op.copy()
        final[joint] += DEG
        xs, _, _ = _rollout(
            env, pol, 1000, initial_state=[*op, 0.0, 0.0],
            reference=Step(final=tuple(final), initial=tuple(op)),
        )  # fmt: skip
        y = (xs[:, :2] - op) / DEG
        t = np.arange(1, len(y) + 1) * dt
        info = control.step_info(y[:, joint], T=t, SettlingTimeThreshold=0.02)
        m[f"bhadra/lqr_overshoot_q{joint + 1}"] = info["Overshoot"]
        m[f"bhadra/lqr_settling_q{joint + 1}"] = info["SettlingTime"]
        responses.append((t, y))

    # LQG/LTR target loop, mu = 0.1, on the degree-scaled plant
    plant_deg = control.ss(lin.A, b_deg, lin.C, lin.D)
    design = design_lqg_ltr(plant_deg, mu=0.1)
    tl = design.target_loop
    m |= _bhadra_ltr_target(design.target_poles, tl)
    target = make_loop(control.ss(tl.A, tl.B, tl.C, 0), np.eye(2))
    s1, s2 = step_metrics(target, 0, 10.0), step_metrics(target, 1, 10.0)
    m["bhadra/ltr_overshoot_q1"] = s1.overshoot_pct
    m["bhadra/ltr_settling_q1"] = s1.settling_time_s
    m["bhadra/ltr_settling_q2"] = s2.settling_time_s

    figures: list[Figure] = []
    if out is not None:
        fig, axes = subplots(1, 2, figsize=(10, 3.6))
        for ax, (t, y), name in zip(axes, responses, ("theta1", "theta2"), strict=True):
            ax.plot(t, y[:, 0], label="theta1")
            ax.plot(t, y[:, 1], label="theta2")
            ax.axhline(1.0, color="k", lw=0.5, ls="--")
            ax.set(title=f"LQR, 1 deg step on {name}", xlabel="t (s)", ylabel="deg")
            ax.legend()
        figures.append(Figure(
            _save(fig, out / "bhadra-lqr-steps.png"),
            "[Bhadra]'s LQR step responses: a 1 deg step on theta1 with about 30 % overshoot "
            "and 3 s settling, on theta2 about 20 % and 2.5 s, little coupling.",
        ))  # fmt: skip
        w = np.logspace(-2, 3, 400)
        loop = make_loop(plant_deg, design.controller)
        fig, ax = subplots(figsize=(6, 4))
        for sys, label in ((tl, "target loop (Kalman filter)"), (loop.loop_output, "recovered")):
            svs = singular_values(sys, w)
            ax.loglog(w, svs[:, 0], label=f"{label}, max")
            ax.loglog(w, svs[:, -1], ls="--", label=f"{label}, min")
        ax.set(title="LQG/LTR, mu = 0.1: singular values", xlabel="rad/s", ylabel="gain")
        ax.legend(fontsize=7)
        figures.append(Figure(
            _save(fig, out / "bhadra-ltr-singular-values.png"),
            "[Bhadra]'s LQG/LTR singular-value plots: the target loop's singular values, "
            "matched at low and high frequency, and the recovered loop approaching them.",
        ))  # fmt: skip
    return m, figures


# ------------------------------------------------------------------------------ [Khan]
def _khan_recovery(plant: control.StateSpace, controller: control.StateSpace) -> tuple[Any, ...]:
    """Linear response to 100 N m at both joints: (t, |e|, time to 1 % of the peak [s])."""
    t = np.linspace(0.0, 120.0, 12001)
    y = control.forced_response(
        control.feedback(plant, controller), t, np.full((2, t.size), 100.0)
    ).outputs
    e = np.abs(np.asarray(y)).max(axis=0)
    return t, e, float(t[np.nonzero(e > 0.01 * e.max())[0][-1]])


def _khan(out: Path | None) -> tuple[dict[str, float], list[Figure]]:
    m: dict[str, float] = {}
    model = make_model("khan")
    lin = model.linearize([0.0, 0.0])
    a, b = np.asarray(lin.A), np.asarray(lin.B)
    for i, j in ((2, 2), (2, 3), (3, 2), (3, 3)):
        m[f"khan/A[{i},{j}]"] = a[i, j]
    for i, j in ((2, 0), (2, 1), (3, 0), (3, 1)):
        m[f"khan/B[{i},{j}]"] = b[i, j]
    w1, w2 = khan_weights()
    for ch in range(2):
        tf = control.tf(control.ss(w1.A, w1.B[:, ch], w1.C[ch, :], w1.D[ch, ch]))
        num = np.trim_zeros(np.ravel(tf.num[0][0]), "f")
        den = np.ravel(tf.den[0][0])
        scale = den[-2]  # den = tau s^2 + s (+ 0): make the s coefficient 1
        m[f"khan/W1[{ch},{ch}].a1"], m[f"khan/W1[{ch},{ch}].a0"] = num / scale
        m[f"khan/W1[{ch},{ch}].tau"] = den[0] / scale
    m["khan/W2"] = float(np.asarray(w2.D)[0, 0])
    design = loop_shaping_synthesis(lin, w1, w2)
    m["khan/epsilon_ok"] = design.epsilon_max
    # without the decoupling compensators U, V (their placement is not stated): [Khan]'s weights
    # on the plant itself
    m["khan/gamma_min"], m["khan/epsilon_max"] = design.gamma_min, design.epsilon_max
    m["khan/gravity_q1"], m["khan/gravity_q2"] = model.equilibrium_input([0.0, 0.0])
    (b1, b0), (_, a0) = get_scenario("khan-tracking-linear").input_uncertainty  # type: ignore[misc]
    m["khan/w_delta_b1"], m["khan/w_delta_b0"], m["khan/w_delta_a0"] = b1, b0, a0
    weight = control.tf([b1, b0], [1.0, a0]) * np.eye(2)
    rs = robust_stability_input_multiplicative(make_loop(lin, design.controller), weight)
    m["khan/robust_mu"] = rs.mu_upper_bound
    t, e, recovery = _khan_recovery(control.ss(lin), design.controller)
    m["khan/recovery_constant"] = recovery

    figures: list[Figure] = []
    if out is not None:
        fig, ax = subplots(figsize=(6, 3.6))
        ax.plot(t, e)
        ax.axvline(recovery, color="k", lw=0.5, ls="--", label=f"1 % of peak: {recovery:.0f} s")
        ax.set(title="[Khan] design, 100 N m at both joints (linear model)", xlabel="t (s)",
               ylabel="max |error| (rad)")  # fmt: skip
        ax.legend()
        figures.append(Figure(
            _save(fig, out / "khan-constant-disturbance.png"),
            "[Khan]'s constant-disturbance response: a persistent 100 N m at both joints, the "
            "tracking error back to zero after about 30 s.",
        ))  # fmt: skip
    return m, figures


# ------------------------------------------------------------------------------ [Marques]
A_POT = MARQUES_POT_GAIN_V_PER_RAD


def _marques_step(
    task: str, step_v: float, seconds: float = 3.0, dt: float | None = None, **design: Any
) -> tuple[bool, npt.NDArray[np.float64]]:
    """Step of ``step_v`` V from the operating point: (held, y [V] relative to it)."""
    kwargs: dict[str, Any] = {} if dt is None else {"dt": dt}
    env = gym.make(task, max_episode_steps=100_000, **kwargs)
    pol = make("marques-hinf", env, **design)
    op = float(env.unwrapped.sim.q_op[0])  # type: ignore[attr-defined]
    steps = round(seconds / env.unwrapped.dt)  # type: ignore[attr-defined]
    xs, _, lost = _rollout(
        env, pol, steps, initial_state=[op],
        reference=Step(final=A_POT * op + step_v, initial=A_POT * op),
    )  # fmt: skip
    y = A_POT * (xs[:, 0] - op)
    held = not lost and abs(y[-1] - step_v) < 0.05 * max(step_v, 1.0)
    return held, y


def _normalised(tf: control.TransferFunction) -> tuple[npt.NDArray[np.float64], ...]:
    num, den = np.ravel(tf.num[0][0]).astype(float), np.ravel(tf.den[0][0]).astype(float)
    return num / den[0], den / den[0]


def _marques_plant() -> dict[str, float]:
    """The identified plant's coefficients and poles, and the potentiometer gain."""
    m: dict[str, float] = {}
    model = make_model("marques")
    for theta, suffix in ((0.0, ""), (math.pi, "_inverted")):
        tf = control.ss2tf(model.linearize([theta]))
        num, den = np.ravel(tf.num[0][0]).astype(float), np.ravel(tf.den[0][0]).astype(float)
        den = np.trim_zeros(den, "f")
        scale = abs(den[-1])  # the document's form: constant term +-1
        m[f"marques/plant_s2{suffix}"] = den[0] / scale
        m[f"marques/plant_s1{suffix}"] = den[1] / scale
        if suffix:
            m["marques/plant_s0_inverted"] = den[2] / scale
            p = np.sort(np.roots(den).real)
            m["marques/pole_inverted_stable"], m["marques/pole_inverted_unstable"] = p
        else:
            m["marques/plant_gain"] = num[-1] / scale
            p = np.roots(den)
            m["marques/pole_hanging_re"] = float(p[0].real)
            m["marques/pole_hanging_im"] = float(abs(p[0].imag))
    m["marques/pot_gain"] = A_POT
    return m


def _marques_coefficients() -> dict[str, float]:
    """The continuous, 1 ms (Tustin of the continuous one) and 20 ms controllers' coefficients."""
    m: dict[str, float] = {}
    tables = {
        "continuous": _normalised(continuous_controller()),
        # the printed 1 ms controller is reproduced as the Tustin transform of the continuous one
        "1ms": _normalised(control.c2d(continuous_controller(), 0.001, method="tustin")),
        "20ms": _normalised(marques_controller("discrete-20ms", dt=0.02).transfer_function),
    }
    for variant, (num, den) in tables.items():
        for letter, coeffs in (("q", num), ("p", den)):
            for k, c in enumerate(coeffs):
                m[f"marques/{variant}_{letter}{len(coeffs) - 1 - k}"] = c
    return m


#: [Marques]' sweep grids (rad/s): uniform, the step is its printed frequencies' last digit
#: (14.21 and 173.85 rad/s for the arm, 117.7 rad/s for the second test loop)
PSM_GRID_STEP = {"arm": 0.01, "second-loop": 0.1}
#: the sweeps' upper ends (rad/s): the document's two sweeps of the arm's loop
PSM_SWEEP_TO = {"first": 20.0, "full": 500.0}


def _document_sweep(
    plant: control.TransferFunction, controller: control.TransferFunction, step: float,
    omega_max: float,
) -> PSMResult:  # fmt: skip
    """[Marques]' margin: the jw-axis sweep on ``step, 2 step, ..., omega_max`` and its grid
    point of least norm, not refined (the document's procedure).

    Parameters
    ----------
    plant, controller : control.TransferFunction
        The continuous-time SISO loop (unity negative feedback).
    step, omega_max : float
        Grid step and upper end (rad/s).

    Returns
    -------
    PSMResult
        ``rho`` in coefficient units at ``omega`` (rad/s), a grid point. The degree-drop
        boundary, which the document does not examine, is nearer for both of its loops
        (``p_n -> 0``, a norm of ``|p_n|``).
    """
    w = step * np.arange(1, round(omega_max / step) + 1)
    return parametric_stability_margin(
        plant, controller, omega=w, refine=False, boundaries=("j-omega",)
    )


def _loop(loop: PublishedLoop) -> tuple[control.TransferFunction, control.TransferFunction]:
    """A published loop's plant and controller (continuous time, V/V for [Marques])."""
    return control.tf(loop.plant_num, loop.plant_den), control.tf(
        loop.controller_num, loop.controller_den
    )


def _stable_below(
    plant: control.TransferFunction, controller: control.TransferFunction, fraction: float,
    n_random: int = 2000,
) -> bool:  # fmt: skip
    """Whether the loop stays stable with every controller coefficient perturbed by at most
    ``fraction`` of itself, checked on samples (a necessary condition only).

    Parameters
    ----------
    plant, controller : control.TransferFunction
        The continuous-time SISO loop (unity negative feedback).
    fraction : float
        Largest relative change of each coefficient (0.99 = 99 %).
    n_random : int
        Uniform random points of the box (seed 0), besides its ``2^m`` vertices.

    Returns
    -------
    bool
        True if every sampled perturbed characteristic polynomial has all its roots in the
        open left half plane.
    """
    gn, gd = (np.ravel(x).astype(float) for x in (plant.num[0][0], plant.den[0][0]))
    kn, kd = (np.ravel(x).astype(float) for x in (controller.num[0][0], controller.den[0][0]))
    basis, c0 = characteristic_basis(gn, gd, kn.size, kd.size), np.concatenate([kn, kd])
    vertices = np.array(list(itertools.product((-fraction, fraction), repeat=c0.size)))
    inside = np.random.default_rng(0).uniform(-fraction, fraction, (n_random, c0.size))
    for f in np.vstack([vertices, inside]):
        if np.max(np.roots(basis.T @ (c0 * (1.0 + f))).real) >= 0.0:
            return False
    return True


def _marques_tf(sign: float) -> control.TransferFunction:
    """[Marques]'s nominal model ``Km / (J s² + B s + sign)`` in V/V (``sign`` +1 hanging, -1
    inverted), from :data:`~armbench.envs.params.MARQUES_INTERVAL`."""
    (km, _), (j, _), (b, _) = (MARQUES_INTERVAL[n] for n in ("Km", "J", "B"))
    return control.tf([km], [j, b, sign])


def _marques_psm() -> dict[str, float]:
    """[Marques]' parametric stability margins: the design-2 controller on the inverted and
    the hanging models, and the second test loop (both of its printed controller tables)."""
    m: dict[str, float] = {}
    ctrl = continuous_controller()
    for sign, suffix in ((-1.0, ""), (1.0, "_hanging")):
        plant = _marques_tf(sign)
        first = _document_sweep(plant, ctrl, PSM_GRID_STEP["arm"], PSM_SWEEP_TO["first"])
        full = _document_sweep(plant, ctrl, PSM_GRID_STEP["arm"], PSM_SWEEP_TO["full"])
        m[f"marques/psm_rho_20{suffix}"], m[f"marques/psm_rho{suffix}"] = first.rho, full.rho
        if not suffix:
            m["marques/psm_omega_20"], m["marques/psm_omega"] = first.omega, full.omega
            m["marques/psm_c0_norm"] = float(np.linalg.norm(full.coefficients))
            m["marques/psm_rho_relative"] = full.rho_relative
            scales = [np.asarray(PERTURBED_SCALES[k]) - 1.0 for k in PERTURBED_SCALES]
            m["marques/psm_perturbed_norm"] = fragility_check(
                plant, ctrl, *scales, relative=True
            ).perturbation_norm
    plant, ctrl = _loop(MARQUES_PSM_LOOP)
    step = control.step_info(control.feedback(ctrl * plant, 1), SettlingTimeThreshold=0.02)
    m["marques/psm2_overshoot"] = step["Overshoot"]
    m["marques/psm2_settling"] = step["SettlingTime"]
    res = _document_sweep(plant, ctrl, PSM_GRID_STEP["second-loop"], PSM_SWEEP_TO["full"])
    q5, p5 = 0, res.numerator_size  # the leading coefficients' indices
    m["marques/psm2_rho"], m["marques/psm2_omega"] = res.rho, res.omega
    m["marques/psm2_c0_norm"] = float(np.linalg.norm(res.coefficients))
    m["marques/psm2_rho_relative"] = res.rho_relative
    m["marques/psm2_dq5"], m["marques/psm2_dp5"] = res.perturbation[q5], res.perturbation[p5]
    m["marques/psm2_dq5_pct"] = 100.0 * abs(res.relative_perturbation[q5])
    m["marques/psm2_dp5_pct"] = 100.0 * abs(res.relative_perturbation[p5])
    m["marques/psm2_below_100pct_stable"] = float(_stable_below(plant, ctrl, 0.99))
    m["marques/psm2_rho_second_printing"] = _document_sweep(
        *_loop(MARQUES_PSM_LOOP_SECOND_PRINTING), PSM_GRID_STEP["second-loop"],
        PSM_SWEEP_TO["full"],
    ).rho  # fmt: skip
    return m


def _marques(out: Path | None) -> tuple[dict[str, float], list[Figure]]:
    m = _marques_plant() | _marques_coefficients() | _marques_psm()
    curves: dict[str, list[tuple[float, npt.NDArray[np.float64]]]] = {}
    for region, task, steps in (
        ("stable", _id("marques-stable"), (1.0, 2.0, 3.0, 4.0)),
        ("inverted", _id("marques-inverted"), (1.0, 1.5, 1.7)),
    ):
        for v in steps:
            held, y = _marques_step(task, v)
            m[f"marques/holds_{region}_{v:g}V"] = float(held)
            curves.setdefault(region, []).append((v, y))
    limit = 1.7
    for v in np.arange(1.8, 3.05, 0.1):  # the largest inverted step held, 0.1 V grid
        if not _marques_step(_id("marques-inverted"), float(v))[0]:
            break
        limit = float(round(v, 1))
    m["marques/inverted_limit_v"] = limit
    held_20ms, y_20ms = _marques_step(
        _id("marques-stable"), 0.0, seconds=2.0, dt=0.02, variant="discrete-20ms"
    )
    m["marques/20ms_holds_stable"] = float(held_20ms)
    perturbed = [
        _marques_step(task, 1.0, 3.0, None, variant="continuous", **PERTURBED_SCALES)[0]
        for task in (_id("marques-stable"), _id("marques-inverted"))
    ]
    m["marques/perturbed_holds"] = float(all(perturbed))
    stable = []
    for sign in (1.0, -1.0):
        plant = _marques_tf(sign)
        ctrl = continuous_controller()
        rho = parametric_stability_margin(plant, ctrl).rho
        frag = fragility_check(plant, ctrl, [2, 2, 0, 0, 0, 0, 0], [3, 0, 0, 0, 0, 0, 0],
                               relative=True)  # fmt: skip
        stable.append(frag.stable and frag.perturbation_norm > rho)
    m["marques/perturbed_stable_beyond_rho"] = float(all(stable))

    figures: list[Figure] = []
    if out is not None:
        fig, axes = subplots(1, 3, figsize=(13, 3.6))
        for ax, region in zip(axes[:2], ("stable", "inverted"), strict=False):
            for v, y in curves[region]:
                ax.plot(np.arange(1, y.size + 1) * 1e-3, y, label=f"{v:g} V")
            ax.set(title=f"1 ms controller, {region} region", xlabel="t (s)", ylabel="V")
            ax.legend(fontsize=7)
        axes[2].plot(np.arange(1, y_20ms.size + 1) * 0.02, y_20ms)
        axes[2].set(title="20 ms controller as printed (hold)", xlabel="t (s)", ylabel="V")
        figures.append(Figure(
            _save(fig, out / "marques-steps.png"),
            "[Marques]' simulated steps: 1-4 V in the stable region and 1, 1.5, 1.7 V about the "
            "inverted pose held within +-10 V (larger inverted steps lost); the 20 ms "
            "controller stabilised the real arm in the stable region only.",
        ))  # fmt: skip
    return m, figures


# ------------------------------------------------------------------------------ [CS223A]
def _cs223a(out: Path | None) -> tuple[dict[str, float], list[Figure]]:
    m: dict[str, float] = {}
    pd = make("pd", gym.make(_id("cs223a-block")))
    m["cs223a/pd_kp"], m["cs223a/pd_kv"] = pd.gains.kp[0], pd.gains.kd[0]
    block_env = gym.make(_id("cs223a-block-coulomb"), noise=SensorNoise())
    block = make("computed-torque", block_env)
    m["cs223a/block_kp"], m["cs223a/block_kv"] = block.kp[0], block.kv[0]
    rr_env = gym.make(_id("textbook-rr"), noise=SensorNoise(), max_episode_steps=2000)
    rr = make("computed-torque", rr_env)
    (m["cs223a/rr_kp1"], m["cs223a/rr_kp2"]) = rr.kp
    (m["cs223a/rr_kv1"], m["cs223a/rr_kv2"]) = rr.kv
    mass = make_model("textbook-rr").mass_matrix
    m["cs223a/rr_m11_q2_0"] = mass([0.0, 0.0])[0, 0]
    m180 = mass([0.0, math.pi])
    m["cs223a/rr_m11_q2_180"], m["cs223a/rr_m22_q2_180"] = m180[0, 0], m180[1, 1]
    xs_rr, _, _ = _rollout(
        rr_env, rr, 600, initial_state=[0.0, math.pi], disturbance=Disturbance(constant=(2.0, 4.0))
    )
    m["cs223a/rr_sse1"], m["cs223a/rr_sse2"] = xs_rr[-1, :2] - [0.0, math.pi]
    xs_b, _, _ = _rollout(
        block_env, block, 3000, initial_state=[0.0], disturbance=Disturbance(constant=4.0)
    )
    m["cs223a/block_sse"] = xs_b[-1, 0]

    figures: list[Figure] = []
    if out is not None:
        fig, axes = subplots(1, 2, figsize=(10, 3.6))
        dt_rr = float(rr_env.unwrapped.dt)  # type: ignore[attr-defined]
        t = np.arange(1, len(xs_rr) + 1) * dt_rr
        axes[0].plot(t, xs_rr[:, 0], label="e1")
        axes[0].plot(t, xs_rr[:, 1] - math.pi, label="e2")
        for v in (2 / 300, 4 / 400):
            axes[0].axhline(v, color="k", lw=0.5, ls="--")
        axes[0].set(title="RR, computed torque, tau = (2, 4) N m", xlabel="t (s)", ylabel="rad")
        axes[0].legend()
        dt_b = float(block_env.unwrapped.dt)  # type: ignore[attr-defined]
        axes[1].plot(np.arange(1, len(xs_b) + 1) * dt_b, xs_b[:, 0])
        axes[1].axhline(4 / 36, color="k", lw=0.5, ls="--")
        axes[1].set(title="block with Coulomb friction, force 4", xlabel="t (s)", ylabel="m")
        figures.append(Figure(
            _save(fig, out / "cs223a-disturbance.png"),
            "[CS223A]'s worked answers: the steady-state errors M(q) Kp e = tau_dist of the RR "
            "arm at q2 = 180 deg and 4 / (4 * 9) = 0.111 of the block (no figure printed).",
        ))  # fmt: skip
    return m, figures


# ------------------------------------------------------------------------------ Keel-Bhattacharyya
def _keel(out: Path | None) -> tuple[dict[str, float], list[Figure]]:
    loop = KEEL_EXAMPLE_1
    plant = control.tf(loop.plant_num, loop.plant_den)
    ctrl = control.tf(loop.controller_num, loop.controller_den)
    res = parametric_stability_margin(plant, ctrl)
    m = {"keel/rho": res.rho, "keel/omega": res.omega}
    figures: list[Figure] = []
    if out is not None:
        basis = characteristic_basis(
            loop.plant_num, loop.plant_den, len(loop.controller_num), len(loop.controller_den)
        )
        w = np.logspace(-2, 4, 4000)
        norms = psm_sweep(basis, res.coefficients, w)
        fig, ax = subplots(figsize=(6, 3.6))
        ax.loglog(w, norms)
        ax.plot([res.omega], [res.rho], "o", label=f"rho = {res.rho:.9f} at {res.omega:.4f} rad/s")
        ax.set(title="Keel-Bhattacharyya example 1: PSM sweep", xlabel="omega (rad/s)",
               ylabel="min ||dc|| putting a root at j omega")  # fmt: skip
        ax.legend(fontsize=8)
        figures.append(Figure(
            _save(fig, out / "keel-psm-sweep.png"),
            "Keel & Bhattacharyya's (and [Marques]') frequency sweep of the smallest "
            "destabilising coefficient perturbation, minimum rho = 0.158139031 at about "
            "14.2717 rad/s.",
        ))  # fmt: skip
    return m, figures


_MEASURE: dict[str, Callable[[Path | None], tuple[dict[str, float], list[Figure]]]] = {
    "bhadra": _bhadra,
    "khan": _khan,
    "marques": _marques,
    "cs223a": _cs223a,
    "keel": _keel,
}


def document_names(names: Iterable[str] | None = None) -> list[str]:
    """Validated document names (all five if ``names`` is None or empty)."""
    chosen = list(names or DOCUMENTS)
    for name in chosen:
        if name not in DOCUMENTS:
            raise ValueError(unknown_name("document", name, DOCUMENTS))
    return list(dict.fromkeys(chosen))


def _rows(document: str, out: Path | None) -> tuple[list[ReproRow], list[Figure]]:
    with warnings.catch_warnings():
        # the documents' experiments run on the -v0 (design) ids on purpose
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        measured, figures = _MEASURE[document](out)
    entries = of_document(document)
    missing = [e.key for e in entries if e.key not in measured]
    extra = sorted(set(measured) - {e.key for e in entries})
    if missing or extra:
        raise RuntimeError(f"{document}: unmeasured {missing}, not published {extra}")
    return [row(e, measured[e.key]) for e in entries], figures


def reproduce(documents: Sequence[str] | None = None) -> list[ReproRow]:
    """One :class:`ReproRow` per published number of each document (all by default).

    Parameters
    ----------
    documents : sequence of str, optional
        Short names (``bhadra``, ``khan``, ``marques``, ``cs223a``, ``keel``); an unknown name
        raises ``ValueError`` listing the valid ones.
    """
    return [r for d in document_names(documents) for r in _rows(d, None)[0]]


def _digits(r: ReproRow) -> int:
    """Significant digits that show a row's printed precision: 10, more for a finer one (a
    16-digit printout compared to 1e-14 relative shows 16)."""
    entry = PUBLISHED.get(r.key)
    if entry is None or entry.tolerance <= 0 or r.published == 0:
        return 10
    return min(17, max(10, math.ceil(-math.log10(entry.tolerance / abs(r.published))) + 1))


def to_markdown(rows: Sequence[ReproRow]) -> str:
    """One markdown table per document (in the rows' order), ``differs`` reasons below each."""
    parts: list[str] = []
    for doc in dict.fromkeys(r.document for r in rows):
        mine = [r for r in rows if r.document == doc]
        n_match = sum(r.status == "match" for r in mine)
        parts += [f"## {DOCUMENTS[doc]}", "", f"{n_match} of {len(mine)} published numbers match.",
                  "", "| quantity | published | measured | rel. error | verdict | printed where |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        notes: list[str] = []
        for r in mine:
            rel = "" if r.rel_error is None else f"{r.rel_error:.2g}"
            n = _digits(r)
            verdict: str = r.status
            if r.status == "differs":
                notes.append(f"{len(notes) + 1}. {r.quantity}: {r.reason}")
                verdict = f"differs ({len(notes)})"
            parts.append(
                f"| {r.quantity} | {r.published:.{n}g} ({r.precision}) | {r.measured:.{n}g} | "
                f"{rel} | {verdict} | {r.source} |"
            )
        if notes:
            parts += ["", "Differences:", "", *notes]
        parts.append("")
    return "\n".join(parts)


def write(out_dir: str | Path, documents: Sequence[str] | None = None) -> list[ReproRow]:
    """Measure, then write ``reproduce.md``, ``reproduce.json`` and the figures to ``out_dir``.

    The markdown has each document's table followed by its re-created figures, each next to a
    description of the original.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[ReproRow] = []
    text = ["# Published numbers and armbench's reproduction", ""]
    for doc in document_names(documents):
        mine, figures = _rows(doc, out / "figures")
        rows += mine
        text.append(to_markdown(mine))
        for fig in figures:
            rel = fig.path.relative_to(out).as_posix()
            text += [f"![{fig.path.stem}]({rel})", "", f"*Original:* {fig.original}", ""]
    (out / "reproduce.md").write_text("\n".join(text))
    (out / "reproduce.json").write_text(
        json.dumps([r.to_dict() for r in rows], indent=2, allow_nan=False) + "\n"
    )
    return rows


__all__ = ["PUBLISHED", "ROW_KEYS", "ReproRow", "reproduce", "to_markdown", "write"]
