"""Standard loop figures saved to files (matplotlib figures drawn by Agg, without pyplot)."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
from matplotlib.figure import Figure

from armbench.analysis.loops import Loop, Side, frequency_grid, pole_info, singular_values
from armbench.analysis.plotting import subplots


def save_standard_figures(loop: Loop, out_dir: str | Path, title: str) -> list[Path]:
    """Singular values of ``L``, ``S``, ``T`` (input and output), Bode and Nyquist of each input
    channel's loop, the linear step response and the closed-loop pole map; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w = frequency_grid(loop, 800)
    paths: list[Path] = []

    fig, axes = subplots(1, 2, figsize=(11, 4))
    sides: tuple[Side, Side] = ("input", "output")
    for ax, side in zip(axes, sides, strict=True):
        lp = loop.loop_input if side == "input" else loop.loop_output
        for sys, label in (
            (lp, "L"),
            (loop.sensitivity(side), "S"),
            (loop.complementary_sensitivity(side), "T"),
        ):
            sv = np.maximum(singular_values(sys, w), 1e-8)  # floor at -160 dB
            ax.semilogx(w, 20 * np.log10(sv[:, 0]), label=f"σ̄({label})")
            if sv.shape[1] > 1:
                ax.semilogx(w, 20 * np.log10(sv[:, -1]), "--", label=f"σ_min({label})")
        ax.set(title=f"{title}: loop at plant {side}", xlabel="ω [rad/s]", ylabel="dB")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(_save(fig, out / "singular_values.png"))

    fig, (ax_m, ax_p) = subplots(2, 1, figsize=(7, 6), sharex=True)
    li = loop.loop_input
    z = 1j * w if not li.dt else np.exp(1j * w * li.dt)
    resp_all = np.asarray(li(z))
    for ch in range(li.ninputs):
        val = resp_all if resp_all.ndim == 1 else resp_all[ch, ch]
        ax_m.semilogx(w, 20 * np.log10(np.maximum(np.abs(val), 1e-8)), label=f"L_i[{ch},{ch}]")
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(val))), label=f"L_i[{ch},{ch}]")
    ax_m.set(title=f"{title}: Bode (diagonal of the loop at the plant input)", ylabel="dB")
    ax_p.set(xlabel="ω [rad/s]", ylabel="phase [deg]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    paths.append(_save(fig, out / "bode.png"))

    fig, ax = subplots(figsize=(5, 5))
    for ch in range(li.ninputs):
        resp = np.asarray(li(1j * w if not li.dt else np.exp(1j * w * li.dt)))
        val = resp if resp.ndim == 1 else resp[ch, ch]
        ax.plot(val.real, val.imag, label=f"L_i[{ch},{ch}]")
        ax.plot(val.real, -val.imag, ":", color=ax.lines[-1].get_color())
    ax.plot([-1], [0], "r+", markersize=12)
    ax.set(title=f"{title}: Nyquist (diagonal of L_i)", xlim=(-4, 2), ylim=(-3, 3))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "nyquist.png"))

    fig, ax = subplots(figsize=(6, 4))
    t_cl = loop.complementary_sensitivity("output")
    info = pole_info(loop)
    slow = np.max(info.time_constant_s[np.isfinite(info.time_constant_s)], initial=1.0)
    t_end = min(max(8.0 * slow, 1.0), 200.0)
    t = np.arange(0.0, t_end, loop.dt) if loop.dt else np.linspace(0.0, t_end, 2000)
    resp = control.step_response(t_cl, T=t)
    ys = np.asarray(resp.outputs).reshape(t_cl.noutputs, t_cl.ninputs, -1)
    for i in range(t_cl.noutputs):
        for j in range(t_cl.ninputs):
            ax.plot(resp.time, ys[i, j], label=f"r{j + 1} → y{i + 1}")
    ax.set(title=f"{title}: linear step response", xlabel="t [s]", ylabel="output")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "step.png"))

    fig, ax = subplots(figsize=(5, 4))
    poles = info.poles
    s_poles = np.log(poles.astype(complex)) / loop.dt if loop.dt else poles
    ax.plot(s_poles.real, s_poles.imag, "x", label="closed-loop poles (s-plane)")
    zeros = np.asarray(control.zeros(t_cl), dtype=complex)
    zeros = zeros[np.isfinite(zeros)]
    s_zeros = np.log(zeros) / loop.dt if loop.dt else zeros
    if s_zeros.size:
        ax.plot(s_zeros.real, s_zeros.imag, "o", mfc="none", label="zeros of T (s-plane)")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set(title=f"{title}: pole-zero map", xlabel="Re [1/s]", ylabel="Im [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / "poles.png"))
    return paths


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
