"""The observation layout of an armbench env: which entry is where, and what it measures.

One :class:`ObservationLayout` per task configuration, used by the simulator (the names), the
classical controllers (:class:`armbench.baselines.ObservationMap` reads its columns) and the
evaluator's equilibrium and linearisation (:meth:`ObservationLayout.encode`: the noise-free
observation and its Jacobian). Entries, in order (``j = 1..n``; ``y`` for a plant measured in
volts, ``q`` otherwise):

- positions ``q_j`` (or ``sin_q_j, cos_q_j`` with ``angle_encoding="sincos"``);
- velocities ``qd_j`` (absent with ``output_feedback``);
- the reference ``r_j``, its derivatives ``rd_j``, ``rdd_j`` (``reference_derivatives``);
- the error ``e_j = r_j - y_j``;
- the error integral ``ie_j`` (``integral_error``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from armbench.envs.params import plant_quantities

if TYPE_CHECKING:
    from armbench.envs.tasks import TaskConfig

FloatArray = npt.NDArray[np.float64]
Kind = Literal["q", "y", "qd", "yd", "r", "rd", "rdd", "e", "ie"]
_NAME = re.compile(r"^(sin_|cos_)?(q|y|qd|yd|r|rd|rdd|e|ie)(\d)$")


def wrap_angle(a: float) -> float:
    """``a`` wrapped into ``[-pi, pi)`` [rad]."""
    return a - 2 * math.pi * math.floor((a + math.pi) / (2 * math.pi))


@dataclass(frozen=True)
class ObservationEntry:
    """One observation entry: ``trig`` (``""``, ``"sin_"`` or ``"cos_"``), its ``kind`` and
    its 0-based ``joint``."""

    trig: str
    kind: Kind
    joint: int

    @property
    def name(self) -> str:
        """The entry's name (``q1``, ``sin_y1``, ``ie2``, ...)."""
        return f"{self.trig}{self.kind}{self.joint + 1}"


@dataclass(frozen=True)
class ObservationLayout:
    """The ordered entries of an observation.

    Attributes
    ----------
    entries : tuple of ObservationEntry
    n_joints : int
    """

    entries: tuple[ObservationEntry, ...]
    n_joints: int

    @classmethod
    def of_task(cls, task: TaskConfig, n_joints: int) -> ObservationLayout:
        """The layout an env of ``task`` writes (see the module docstring)."""
        y: Kind = "y" if plant_quantities(task.plant).output_unit == "V" else "q"
        yd: Kind = "yd" if y == "y" else "qd"
        joints = range(n_joints)
        out: list[ObservationEntry] = []
        for j in joints:
            if task.angle_encoding == "sincos":
                out += [ObservationEntry("sin_", y, j), ObservationEntry("cos_", y, j)]
            else:
                out.append(ObservationEntry("", y, j))
        blocks: list[Kind] = [] if task.output_feedback else [yd]
        blocks.append("r")
        if task.reference_derivatives >= 1:
            blocks.append("rd")
        if task.reference_derivatives >= 2:
            blocks.append("rdd")
        blocks.append("e")
        if task.integral_error:
            blocks.append("ie")
        for kind in blocks:
            out += [ObservationEntry("", kind, j) for j in joints]
        return cls(tuple(out), n_joints)

    @classmethod
    def from_names(cls, names: tuple[str, ...] | list[str], n_joints: int) -> ObservationLayout:
        """Parse the names an env reports (``env.unwrapped.obs_names``).

        Raises
        ------
        ValueError
            A name that is not an armbench observation entry.
        """
        out = []
        for nm in names:
            m = _NAME.match(nm)
            if m is None:
                raise ValueError(f"unknown observation entry {nm!r} in {tuple(names)}")
            kind: Kind = m.group(2)  # type: ignore[assignment]
            out.append(ObservationEntry(m.group(1) or "", kind, int(m.group(3)) - 1))
        return cls(tuple(out), n_joints)

    @property
    def names(self) -> tuple[str, ...]:
        """The entries' names, in order."""
        return tuple(e.name for e in self.entries)

    def columns(self, *kinds: str) -> list[int] | None:
        """Indices of the untransformed entries of the first of ``kinds`` present for every
        joint, joint by joint (None if none of them is)."""
        for kind in kinds:
            idx = {e.joint: i for i, e in enumerate(self.entries) if e.kind == kind and not e.trig}
            if len(idx) == self.n_joints:
                return [idx[j] for j in range(self.n_joints)]
        return None

    @property
    def integral_joints(self) -> tuple[int, ...]:
        """The joints with an error-integral entry, in order."""
        return tuple(e.joint for e in self.entries if e.kind == "ie")

    def encode(
        self,
        q: FloatArray,
        qd: FloatArray,
        r: FloatArray,
        z: FloatArray,
        gain: float,
        mode: str,
    ) -> tuple[FloatArray, FloatArray]:
        """The noise-free observation at a held reference and its Jacobian.

        Parameters
        ----------
        q, qd : ndarray, shape (n,)
            Joint positions [rad or m] and velocities.
        r : ndarray, shape (n,)
            Reference (output units; its derivatives are zero).
        z : ndarray, shape (len(integral_joints),)
            The error integrals (output units * s).
        gain : float
            Output gain (V/rad for ``marques``, else 1).
        mode : {"raw", "wrapped", "sincos"}
            The task's ``angle_encoding``.

        Returns
        -------
        o : ndarray, shape (d,)
        jac : ndarray, shape (d, 2 n + len(z))
            ``d o / d (q, qd, z)`` (wrapping has slope 1 away from ``+-pi``).
        """
        d, n = len(self.entries), self.n_joints
        integral = self.integral_joints
        o, jac = np.zeros(d), np.zeros((d, 2 * n + len(integral)))
        for i, entry in enumerate(self.entries):
            j, kind = entry.joint, entry.kind
            y = gain * q[j]
            if kind in ("q", "y") and entry.trig:
                sin = entry.trig == "sin_"
                o[i] = math.sin(y) if sin else math.cos(y)
                jac[i, j] = gain * (math.cos(y) if sin else -math.sin(y))
            elif kind in ("q", "y"):
                o[i], jac[i, j] = (wrap_angle(y) if mode == "wrapped" else y), gain
            elif kind in ("qd", "yd"):
                o[i], jac[i, n + j] = gain * qd[j], gain
            elif kind == "r":
                o[i] = r[j]
            elif kind == "e":
                e = r[j] - y
                o[i], jac[i, j] = (e if mode == "raw" else wrap_angle(e)), -gain
            elif kind == "ie":
                k = integral.index(j)
                o[i], jac[i, 2 * n + k] = z[k], 1.0
        return o, jac


__all__ = ["ObservationEntry", "ObservationLayout", "wrap_angle"]
