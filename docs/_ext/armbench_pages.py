"""Generate the site's registry pages (environments, scenarios, baselines, agents).

Plain Python, no Sphinx: ``conf.py`` calls :func:`generate` before the build, and the tests
call it directly (``tests/test_docs.py``) to check that every registered env id, scenario and
classical baseline has its page. Every fact on these pages is read from the registries
(:mod:`armbench.envs.registration`, :mod:`armbench.envs.tasks`,
:mod:`armbench.evaluate.spec.scenarios`, :mod:`armbench.baselines`), so the pages cannot drift from
the code.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np

import armbench
from armbench.envs.params import KIND_SINGLE_AXIS, get_params, plant_quantities
from armbench.envs.registration import EnvEntry, env_entries
from armbench.envs.tasks import DEFAULT_TASK_OF_PLANT, TASKS, TaskConfig

#: The plants each generic id accepts (``arm=...``), in the order the family page lists them.
FAMILY_PLANTS = {
    "two-link": ("bhadra", "khan", "textbook-rr"),
    "single-axis": ("marques", "cs223a-block", "cs223a-block-coulomb"),
}

#: Which source document each plant comes from (cited on every page).
PLANT_SOURCE = {
    "bhadra": "[Bhadra]",
    "khan": "[Khan]",
    "textbook-rr": "[CS223A]",
    "marques": "[Marques]",
    "cs223a-block": "[CS223A]",
    "cs223a-block-coulomb": "[CS223A]",
}

#: Where each document's plant is written out in the reference pages.
PLANT_REFERENCE = {
    "bhadra": "../../reference/plants.md#the-two-link-arm",
    "khan": "../../reference/plants.md#the-two-link-arm",
    "textbook-rr": "../../reference/plants.md#the-textbook-rr-manipulator",
    "marques": "../../reference/plants.md#the-one-link-arm",
    "cs223a-block": "../../reference/plants.md#the-1-dof-block",
    "cs223a-block-coulomb": "../../reference/plants.md#the-1-dof-block",
}

#: The classical baselines' design sources (the page per baseline cites them).
BASELINE_SOURCE = {
    "pd": "per-joint PD with gravity compensation; [CS223A]'s gains on the block",
    "pid": "per-joint PID with gravity compensation and conditional-integration anti-windup",
    "computed-torque": "[CS223A] computed torque (partitioned control)",
    "lqr": "[Bhadra] LQR with integral action",
    "lqg-ltr": "[Bhadra] LQG/LTR with input integrators",
    "hinf-mixsyn": "[Marques] H-infinity mixed sensitivity (S/KS on the two-link arms)",
    "hinf-loopshaping": "[Khan] McFarlane–Glover H-infinity loop shaping",
    "marques-hinf": "[Marques] the published design-2 controller",
    "mpc": "linear MPC with the lqr weights (armbench; OSQP)",
    "nmpc": "nonlinear MPC on the plant model (armbench; casadi + IPOPT)",
}

#: Baselines whose design is too slow, or needs a solver, to redo at every docs build: their
#: page says so instead of listing margins (their loop is the ``lqr`` weights' in any case).
NO_MARGINS = {
    "mpc": "a receding-horizon optimiser has no fixed linear loop; see the lqr page",
    "nmpc": "a nonlinear program solved each step has no fixed linear loop",
}

PAGE_DIRS = ("envs", "scenarios", "baselines", "agents")


def env_page_name(entry: EnvEntry) -> str:
    """The page an env id is documented on: its task's page, or its family's."""
    return f"envs/{entry.task}" if entry.task else f"envs/{entry.family}"


def n_joints(plant: str) -> int:
    """Number of joints (inputs, outputs) of a parameter set."""
    return 1 if get_params(plant).kind == KIND_SINGLE_AXIS else 2


def slug(text: str) -> str:
    """A page or anchor name: lower case, ``/`` and spaces as ``-``."""
    return text.lower().replace("/", "-").replace(" ", "-").replace(":", "-")


# --------------------------------------------------------------------------- formatting


def _fmt(value: Any) -> str:
    """A default value as it reads in a table (floats to 6 significant digits)."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple | list):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = [
            f"{f.name}={_fmt(getattr(value, f.name))}"
            for f in dataclasses.fields(value)
            if getattr(value, f.name) != f.default
        ]
        return f"{type(value).__name__}({', '.join(fields)})"
    return repr(value) if isinstance(value, str) else str(value)


def _cell(value: Any) -> str:
    return _fmt(value).replace("|", "\\|")


def _table(header: Iterable[str], rows: Iterable[Iterable[Any]]) -> str:
    head = list(header)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- environments


def observation_rows(task: TaskConfig) -> list[tuple[str, str, str]]:
    """``(name, meaning, unit)`` of every observation entry of ``task``, in order."""
    from armbench.envs.core import observation_names

    n = n_joints(task.plant)
    out = plant_quantities(task.plant).output_unit
    meanings = {
        "sin_": ("sine of the measured position", "1"),
        "cos_": ("cosine of the measured position", "1"),
        "rdd": ("reference acceleration", f"{out}/s²"),
        "rd": ("reference velocity", f"{out}/s"),
        "r": ("reference", out),
        "ie": (f"integral of the tracking error, clipped to ±{task.integral_clip:g}", f"{out} s"),
        "e": ("measured tracking error r − y", out),
        "qd": ("measured velocity", f"{out}/s"),
        "yd": ("measured output rate", f"{out}/s"),
        "q": ("measured position", out),
        "y": ("measured potentiometer voltage", out),
    }
    rows = []
    for name in observation_names(task, n):
        for prefix, (meaning, unit) in meanings.items():
            if name.startswith(prefix):
                rows.append((f"`{name}`", meaning, unit))
                break
        else:  # a new observation entry must get its meaning here, not a silent blank
            raise ValueError(f"observation entry {name!r} has no documented meaning")
    return rows


def action_rows(task: TaskConfig) -> list[tuple[str, str, str, str]]:
    """``(entry, meaning, unit, limit)`` of every action entry."""
    q = plant_quantities(task.plant)
    n = n_joints(task.plant)
    limits = task.action_limit if isinstance(task.action_limit, tuple) else (task.action_limit,) * n
    what = {"N m": "joint torque", "N": "force", "V": "motor voltage"}[q.input_unit]
    return [(f"`u{j + 1}`", what, q.input_unit, f"±{limits[j]:g}") for j in range(n)]


def defaults_rows(task: TaskConfig) -> list[tuple[str, str]]:
    """Every field of the task's :class:`TaskConfig` with its value."""
    skip = {"name", "description", "env_id", "score_env_id", "agent"}
    return [
        (f"`{f.name}`", f"`{_cell(getattr(task, f.name))}`")
        for f in dataclasses.fields(task)
        if f.name not in skip
    ]


def _reward_section(task: TaskConfig, score_id: str | None) -> str:
    unit = plant_quantities(task.plant).output_unit
    text = (
        "**`-v0` (task cost).** Per step, minus "
        "$\\sum_j (e_j/e_{s,j})^2 + w_u \\sum_j (u_j/u_{\\max,j})^2$ with the true "
        f"(noise-free) tracking error $e$, `error_scale` $e_s$ = {_fmt(task.error_scale)} "
        f"{unit} and `effort_weight` $w_u$ = {task.effort_weight:g}; leaving the safe region "
        f"costs `termination_cost` = {task.termination_cost:g} once.\n\n"
    )
    if score_id:
        text += (
            f"**`-v1` (benchmark score, `{score_id}`).** Per step, minus "
            "$\\sum_j (e_j/b)^2 + \\sum_j (u_j/u_{\\max,j})^2 + \\sum_j |u_{j,k} - u_{j,k-1}| / "
            "(\\omega_{a,j} u_{\\max,j} \\Delta t)$ with the success band $b$ = "
            f"{task.success_band:.4g} {unit} and the actuator bandwidth $\\omega_a$ = "
            f"{_fmt(task.actuator_bandwidth)} rad/s. The return of an episode that runs to its "
            "end is $-N$ times the evaluator's `score`; leaving the safe region also charges "
            "that step's term for every remaining step, so ending early never pays.\n\n"
        )
    return text


def _termination_section(task: TaskConfig) -> str:
    unit = "m" if plant_quantities(task.plant).motion == "linear" else "rad"
    bounds = ", ".join(f"[{lo:.4g}, {hi:.4g}] {unit}" for lo, hi in task.q_bounds)
    return (
        f"Terminated when a position leaves `q_bounds` ({bounds}), a speed exceeds `qd_max` = "
        f"{_fmt(task.qd_max)} {unit}/s, or the state or observation becomes non-finite "
        '(`info["diverged"]`, `info["nonfinite"]`). Truncated after `max_episode_steps` = '
        f"{task.max_episode_steps} control periods ({task.max_episode_steps * task.dt:g} s at "
        f"`dt` = {task.dt:g} s). Success (the evaluator): no divergence and every joint within "
        f"`success_band` = {task.success_band:.4g} over the final {task.success_window_s:g} s.\n"
    )


def render_picture(env_id: str, kwargs: dict[str, Any], path: Path, seconds: float = 0.6) -> bool:
    """Save one ``rgb_array`` frame of the arm under the ``pd`` baseline; False without pygame."""
    try:
        import pygame  # noqa: F401
        from PIL import Image
    except ImportError:
        return False
    from armbench.baselines import make

    env = gym.make(env_id, render_mode="rgb_array", **kwargs)
    policy = make("pd", env.unwrapped)
    obs, _ = env.reset(seed=0)
    state, start = None, np.ones(1, dtype=bool)
    for _ in range(round(seconds / env.unwrapped.dt)):
        action, state = policy.predict(obs[None], state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, *_ = env.step(np.asarray(action, np.float32).reshape(-1))
    frame = np.asarray(env.render())
    env.close()
    Image.fromarray(frame).save(path, optimize=True)
    return True


def task_page(task_name: str, entries: list[EnvEntry], pictures: bool, out: Path) -> str:
    """The page of one registered task (its ``-v0`` and, if any, ``-v1`` ids)."""
    task = TASKS[task_name]
    ids = [e.id for e in entries]
    score_id = next((e.id for e in entries if e.reward == "score"), None)
    plant = task.plant
    lines = [f"# {task.env_id}\n"]
    for env_id in ids:
        lines.append(f"({slug(env_id)})=\n")
    lines.append(
        f"{task.description}. Task `{task_name}`, plant `{plant}` from {PLANT_SOURCE[plant]} "
        f"(equations: [the reference page]({PLANT_REFERENCE[plant]})).\n"
    )
    lines.append(
        _table(
            ["id", "reward", "episode"],
            [
                (
                    f"`{e.id}`",
                    "minus the task cost" if e.reward == "cost" else "minus the benchmark score",
                    f"{e.max_episode_steps} steps",
                )
                for e in entries
            ],
        )
    )
    lines.append(
        f'```python\nimport gymnasium as gym\nimport armbench\n\nenv = gym.make("{ids[0]}")\n```\n'
    )
    if pictures and render_picture(ids[0], {}, out / "envs" / f"{task_name}.png"):
        lines.append(
            f"```{{figure}} {task_name}.png\n:alt: {task_name} rendered\n\n"
            f"`env.render()` 0.6 s into an episode under the `pd` baseline (seed 0): the "
            "reference as a light ghost, each input as an arc or arrow and a bar in its "
            "unit.\n```\n"
        )
    lines.append("## Observation\n")
    lines.append(
        "`Box(-inf, inf, (d,), float32)`; the names are `env.unwrapped.obs_names` (default "
        f"layout: `angle_encoding={task.angle_encoding!r}`, `output_feedback="
        f"{task.output_feedback}`, `reference_derivatives={task.reference_derivatives}`, "
        f'`integral_error={task.integral_error}`). The true state is `info["state"]`.\n'
    )
    lines.append(_table(["entry", "meaning", "unit"], observation_rows(task)))
    lines.append("## Action\n")
    lines.append(
        "`Box(-limit, limit, (n,), float32)` (`[-1, 1]^n` with `normalize_actions=True`); inputs "
        'beyond the limit are saturated and `info["saturation"]` holds the clipped amount.\n'
    )
    lines.append(_table(["entry", "meaning", "unit", "limit"], action_rows(task)))
    lines.append("## Reward\n")
    lines.append(_reward_section(task, score_id))
    lines.append("## Termination\n")
    lines.append(_termination_section(task))
    lines.append("## Defaults\n")
    lines.append(
        "Every field of `armbench.envs.TaskConfig` can be overridden by keyword in `gym.make`.\n"
    )
    lines.append(_table(["field", "default"], defaults_rows(task)))
    if task.agent is not None:
        lines.append(
            "Shipped agents train on this task with the overrides "
            f"`{_cell(task.agent.train_env_kwargs)}` and `action_repeat` = "
            f"{task.agent.action_repeat} ([learned agents](../../guide/agents.md)).\n"
        )
    return "\n".join(lines)


def family_page(family: str, entry: EnvEntry) -> str:
    """The page of a generic id (``TwoLinkArm-v0``/``OneLinkArm-v0``)."""
    cls = "TwoLinkArmEnv" if family == "two-link" else "OneLinkArmEnv"
    lines = [f"# {entry.id}\n", f"({slug(entry.id)})=\n", f"{entry.description}.\n"]
    rows = []
    for plant in FAMILY_PLANTS[family]:
        task = DEFAULT_TASK_OF_PLANT[plant]
        rows.append(
            (
                f"`{plant}`",
                PLANT_SOURCE[plant],
                f"[`{task}`]({task}.md)",
                plant_quantities(plant).input_unit,
                plant_quantities(plant).output_unit,
            )
        )
    lines.append(
        f'`gym.make("{entry.id}", arm=PLANT)` runs the default task of each plant; every '
        "`TaskConfig` field is a keyword.\n"
    )
    lines.append(_table(["arm", "source", "default task", "input", "output"], rows))
    lines.append(
        f"The environment class, with its full Gymnasium-style description: "
        f"{{class}}`armbench.envs.{cls}`.\n"
    )
    return "\n".join(lines)


def env_pages(out: Path, pictures: bool) -> list[Path]:
    """Every env page and the environments index."""
    entries = env_entries()
    written: list[Path] = []
    names: list[str] = []
    for e in entries:
        if e.task is None:
            name = e.family
            (out / "envs" / f"{name}.md").write_text(family_page(e.family, e))
            names.append(name)
    by_task: dict[str, list[EnvEntry]] = {}
    for e in entries:
        if e.task is not None:
            by_task.setdefault(e.task, []).append(e)
    for task_name, group in by_task.items():
        (out / "envs" / f"{task_name}.md").write_text(task_page(task_name, group, pictures, out))
        names.append(task_name)
    index = ["# Environments\n", "Generated from `armbench.envs.registration.env_entries()`.\n"]
    index.append(
        _table(
            ["id", "page", "what"],
            [
                (
                    f"`{e.id}`",
                    f"[{env_page_name(e).split('/')[1]}]({env_page_name(e).split('/')[1]}.md)",
                    e.description,
                )
                for e in entries
            ],
        )
    )
    index.append("```{toctree}\n:hidden:\n\n" + "\n".join(names) + "\n```\n")
    (out / "envs" / "index.md").write_text("\n".join(index))
    written += [out / "envs" / f"{n}.md" for n in ["index", *names]]
    return written


# --------------------------------------------------------------------------- scenarios


def _case_overrides(overrides: dict[str, Any]) -> str:
    if not overrides:
        return "—"
    return "<br>".join(f"`{k}={_cell(v)}`" for k, v in overrides.items())


def scenario_page(name: str) -> str:
    """The page of one scenario: task, source, tags, overrides and every case."""
    from armbench.evaluate.spec.scenarios import SCENARIOS

    s = SCENARIOS[name]
    lines = [f"# {name}\n", f"({slug('scenario-' + name)})=\n", f"{s.description}.\n"]
    task = TASKS[s.task]
    task_link = f"[`{s.task}`](../envs/{s.task}.md)" if task.env_id else f"`{s.task}`"
    facts = [
        ("task", task_link),
        ("source", s.source),
        ("kind", s.kind),
        ("tags", ", ".join(s.tags) or "—"),
        ("version", s.version),
        ("success band", "the task's" if s.success_band is None else f"{s.success_band:.4g}"),
        ("step time [s]", "—" if s.step_time is None else f"{s.step_time:g}"),
        ("push ends [s]", "—" if s.push_end is None else f"{s.push_end:g}"),
        ("overrides", _case_overrides(dict(s.overrides))),
    ]
    if s.input_uncertainty is not None:
        facts.append(("input uncertainty W(s)", f"`{_cell(s.input_uncertainty)}`"))
    lines.append(_table(["", ""], facts))
    lines.append("## Cases\n")
    rows = [
        (
            f"`{s.label(c)}`",
            _case_overrides(dict(c.overrides)),
            c.delay_steps or "—",
            "—" if c.success_band is None else f"{c.success_band:.4g}",
        )
        for c in s.cases
    ]
    lines.append(_table(["reported as", "overrides", "delay [steps]", "band"], rows))
    lines.append(
        f"Run it: `armbench evaluate --scenarios {name}` (or one case, "
        f"`--scenarios {s.case_names()[0]}`).\n"
    )
    return "\n".join(lines)


def scenario_pages(out: Path) -> list[Path]:
    """A page per scenario, the catalogue and the suites."""
    from armbench.evaluate.spec.scenarios import SCENARIOS, SUITES, select

    for name in SCENARIOS:
        (out / "scenarios" / f"{name}.md").write_text(scenario_page(name))
    index = [
        "# Scenario catalogue\n",
        "Generated from `armbench.evaluate.spec.scenarios.SCENARIOS`: named, versioned "
        "modifications of a registered task. A scenario's cases are reported as `name/case`; "
        "every case runs for every seed (seeds 1000, 1001, ...). Controllers never see a "
        "scenario's perturbation: they are designed (or were trained) on the task's nominal "
        "plant.\n",
    ]
    index.append(
        _table(
            ["scenario", "task", "source", "cases", "tags"],
            [
                (
                    f"[`{n}`]({n}.md)",
                    f"`{s.task}`",
                    s.source,
                    len(s.cases),
                    ", ".join(s.tags) or "—",
                )
                for n, s in SCENARIOS.items()
            ],
        )
    )
    index.append("## Suites\n")
    index.append("(suites)=\n")
    rows = []
    for suite_name, (names, seeds) in SUITES.items():
        cases = select(names)
        rows.append((f"`{suite_name}`", len(cases), seeds, ", ".join(f"`{n}`" for n in names)))
    index.append(_table(["suite", "cases", "seeds", "entries"], rows))
    index.append("```{toctree}\n:hidden:\n\n" + "\n".join(SCENARIOS) + "\n```\n")
    (out / "scenarios" / "index.md").write_text("\n".join(index))
    return [out / "scenarios" / "index.md", *(out / "scenarios" / f"{n}.md" for n in SCENARIOS)]


# --------------------------------------------------------------------------- baselines

_REGISTRY_DEFAULTS = {  # registry constant documented on each page: (constant, what, unit)
    "pd": ("DEFAULT_BANDWIDTH", "closed-loop natural frequency", "rad/s"),
    "pid": ("DEFAULT_BANDWIDTH", "closed-loop natural frequency", "rad/s"),
    "computed-torque": ("DEFAULT_BANDWIDTH", "closed-loop natural frequency", "rad/s"),
    "lqg-ltr": ("LQG_LTR_MU", "filter bandwidth parameter mu", ""),
    "hinf-loopshaping": ("LOOPSHAPING_CROSSOVER", "PI-weight crossover", "rad/s"),
    "hinf-mixsyn": ("MIXSYN_BANDWIDTH", "design bandwidth", "rad/s"),
    "mpc": ("MPC_HORIZON", "horizon", "steps"),
    "nmpc": ("NMPC_HORIZON", "horizon", "steps"),
}


def _margin_text(m: dict[str, Any]) -> str:
    def num(x: Any, spec: str) -> str:
        return format(x, spec) if isinstance(x, float | int) else str(x)

    return (
        f"{num(m['gain_margin_db'], '.3g')} / {num(m['gain_margin_lower_db'], '.3g')} dB, "
        f"{num(m['phase_margin_deg'], '.3g')}°, disk {num(m['disk_margin'], '.3g')}"
    )


def _design(summary: dict) -> str:  # type: ignore[type-arg]
    """The design column: the synthesis' own numbers (gamma, mu) where it has them, else the
    closed loop's slowest pole and its damping (every design has its poles)."""
    import math

    extras = [f"{k} = {summary[k]:.4g}" for k in ("gamma_min", "gamma", "mu") if k in summary]
    poles = [complex(real, imag) for real, imag in summary.get("closed_loop_poles", [])]
    if poles:
        slow = max(poles, key=lambda p: p.real)
        zeta = -slow.real / abs(slow) if abs(slow) > 0 else math.nan
        text = f"{slow.real:.3g}"
        if abs(slow.imag) > 1e-9 * abs(slow):
            text += f" ± {abs(slow.imag):.3g}j"
        extras.append(f"slowest closed-loop pole {text} rad/s (ζ = {zeta:.2f})")
    return ", ".join(extras) or "—"


def design_rows(name: str, plants: Iterable[str]) -> list[tuple[str, ...]]:
    """``(plant, task, loop, margins per channel, extras)`` of the default design on each plant."""
    import warnings

    from armbench.baselines import DesignError, make
    from armbench.baselines.summary import design_summary

    rows = []
    for plant in plants:
        task = DEFAULT_TASK_OF_PLANT[plant]
        env = gym.make(
            "armbench/TwoLinkArm-v0"
            if plant in FAMILY_PLANTS["two-link"]
            else "armbench/OneLinkArm-v0",
            arm=plant,
        )
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                summary = design_summary(make(name, env), env)
        except (DesignError, NotImplementedError, ImportError) as e:
            rows.append((f"`{plant}`", task, "—", f"no design: {e}", ""))
            continue
        margins = "<br>".join(
            f"{m['channel']}: {_margin_text(m)}" for m in summary["margins_at_plant_input"]
        )
        rows.append((f"`{plant}`", task, summary["loop"].split(",")[0], margins, _design(summary)))
    return rows


def baseline_page(name: str, margins: bool) -> str:
    """The page of one classical baseline: design, source, defaults per arm, margins."""
    catalog = importlib.import_module("armbench.baselines.catalog")
    registry = importlib.import_module("armbench.baselines.registry")

    reg = catalog.builtins()[name]
    plants = [
        p
        for p in DEFAULT_TASK_OF_PLANT
        if reg.applies_to is None or catalog.applies(reg.applies_to, _task_env(p))
    ]
    lines = [f"# {name}\n", f"({slug('baseline-' + name)})=\n"]
    lines.append(f"**Source:** {BASELINE_SOURCE.get(name, 'armbench')}.\n")
    lines.append(f"**Design:** {BASELINE_DESIGN[name]}\n")
    lines.append(
        f"`armbench.baselines.make({name!r}, env, **options)` designs it for the env's model, "
        "operating point, actuator limits and control period. "
        + (
            "It is opt-in in the main job (name it in `--controllers`). "
            if name in registry.OPT_IN
            else ""
        )
        + f"Applies to: {', '.join(f'`{p}`' for p in plants)}.\n"
    )
    if name in _REGISTRY_DEFAULTS:
        const, what, unit = _REGISTRY_DEFAULTS[name]
        values = getattr(registry, const)
        lines.append(f"## Defaults per arm\n\n`armbench.baselines.registry.{const}` ({what}):\n")
        lines.append(
            _table(
                ["arm", f"{what} [{unit}]" if unit else what],
                [(f"`{p}`", _fmt(values[p])) for p in plants if p in values],
            )
        )
    lines.append("## Margins\n")
    if not margins:
        lines.append("Margins are computed at full builds (`armbench design`).\n")
    elif name in NO_MARGINS:
        lines.append(f"Not listed: {NO_MARGINS[name]}.\n")
    else:
        lines.append(
            f"Computed at build time by `armbench design {name} --arm ARM` for each arm's "
            "default task: gain margins (upper / lower), phase margin and disk margin at the "
            "plant input, per channel and for all channels at once.\n"
        )
        lines.append(
            _table(["arm", "task", "loop", "margins", "design"], design_rows(name, plants))
        )
    return "\n".join(lines)


def _task_env(plant: str) -> Any:
    family = "TwoLinkArm-v0" if plant in FAMILY_PLANTS["two-link"] else "OneLinkArm-v0"
    return gym.make(f"armbench/{family}", arm=plant).unwrapped


#: What each baseline designs (the site's copy of the design table; one place for this text).
BASELINE_DESIGN = {
    "pd": "per joint, with gravity compensation; on the [CS223A] block `kp = 11, kv = 4` "
    "(closed-loop stiffness 36, critically damped).",
    "pid": "the PD design plus integral action with conditional-integration anti-windup.",
    "computed-torque": "[CS223A]: on the RR manipulator `Kp = diag(100, 400)`, "
    "`Kv = diag(20, 40)` (critically damped at 10 and 20 rad/s); on the Coulomb block "
    "`kp' = 9, kv' = 6`.",
    "lqr": "LQR with integral action of the tracking error; on `bhadra` [Bhadra]'s "
    "degree-unit design, `Q = diag(1, 1, 1, 1, 0, 0)`, `R = 1e-4 I` (31 % overshoot and "
    "3.5 s settling for a 1° θ1 step).",
    "lqg-ltr": "[Bhadra]'s procedure: input integrators, a Kalman-filter target loop and "
    "cheap-control recovery; `mu = 0.1` ([Bhadra]) on `bhadra`, `marques` and the blocks, "
    "`1e-3` on `khan`/`textbook-rr` (faster loops that trade margin for speed).",
    "hinf-mixsyn": "[Marques]'s specifications on `marques` (no integrator: their "
    "`|S| < -30 dB` leaves a 2.4 % steady-state step error, so the published `marques-hinf` "
    "is the reference design there); a MIMO S/KS design on the two-link arms (joint "
    "integrators shifted by 20 % of the bandwidth for the synthesis).",
    "hinf-loopshaping": "McFarlane–Glover from its two Riccati equations; [Khan]'s weights on "
    "`khan` (γ_min 2.666); elsewhere PI weights for the crossover below; "
    '`weights="auto-pd"` for the automatic PD weights.',
    "marques-hinf": 'the published controller: `variant="discrete-1ms"` (default), '
    '`"discrete-20ms"` (a pole at |z| = 1.024: it loses the simulated arm) or '
    '`"continuous"`.',
    "mpc": "linear MPC on the ZOH discretisation of the task's linearisation with the `lqr` "
    "weights and integral action, the actuator limits as hard constraints and the discrete "
    'Riccati solution as terminal cost; OSQP, warm-started (`pip install "armbench[mpc]"`). '
    "With inactive limits and no preview it equals the discrete LQR to 1e-6.",
    "nmpc": "nonlinear MPC on the nominal plant: multiple shooting over one simulated control "
    "period per stage (the kernels' own RK4 on casadi symbols), IPOPT warm-started from the "
    "shifted solution; 10-20 ms per step, not real-time.",
}


def baseline_pages(out: Path, margins: bool) -> list[Path]:
    """A page per shipped classical baseline and the index."""
    catalog = importlib.import_module("armbench.baselines.catalog")

    names = list(catalog.builtins())
    for name in names:
        (out / "baselines" / f"{name}.md").write_text(baseline_page(name, margins))
    index = [
        "# Classical baselines\n",
        "Generated from `armbench.baselines.catalog.builtins()`. Every baseline has SB3's "
        "`predict()`; continuous designs are discretised with Tustin at the env's period "
        "(integrators with forward Euler), dynamic controllers carry their state through "
        "`state` and reset on `episode_start`, and every controller with integral action has "
        "anti-windup.\n",
        _table(
            ["name", "source"],
            [(f"[`{n}`]({n}.md)", BASELINE_SOURCE.get(n, "armbench")) for n in names],
        ),
        "```{toctree}\n:hidden:\n\n" + "\n".join(names) + "\n```\n",
    ]
    (out / "baselines" / "index.md").write_text("\n".join(index))
    return [out / "baselines" / "index.md", *(out / "baselines" / f"{n}.md" for n in names)]


# --------------------------------------------------------------------------- agents


def agent_pages(out: Path) -> list[Path]:
    """The shipped agents' model cards, copied with their learning curves."""
    from armbench.agents import shipped_agents

    root = Path(armbench.__file__).parent / "agents" / "pretrained"
    names = list(shipped_agents())
    for name in names:
        card = (root / name / "card.md").read_text()
        curve = root / name / "curve.png"
        if curve.exists():
            shutil.copy(curve, out / "agents" / f"{name}-curve.png")
            card = card.replace("(curve.png)", f"({name}-curve.png)")
        (out / "agents" / f"{name}.md").write_text(card)
    return [out / "agents" / f"{n}.md" for n in names]


# --------------------------------------------------------------------------- documents

#: The table the "Reproducing the documents" pages are generated from, when it exists
#: (``armbench reproduce``; issue 14, part 2).
REPRODUCE_MODULE = "armbench.evaluate.papers.reproduce"
#: page titles of the documents' short names
DOCUMENT_TITLES = {
    "bhadra": "[Bhadra]",
    "khan": "[Khan]",
    "marques": "[Marques]",
    "cs223a": "[CS223A]",
    "keel": "Keel and Bhattacharyya's example",
}


def reproduce_pages(out: Path) -> list[Path]:
    """A page per source document from :func:`armbench.evaluate.papers.reproduce.write` (its
    table of published against measured numbers, then its re-created figures next to a
    description of the originals), and the toctree that lists them (``reproduce-toc.md``,
    included by ``index.md``)."""
    from armbench.evaluate.papers import reproduce as repro

    base = out / "reproduce"
    base.mkdir(exist_ok=True)
    pages = []
    for doc in repro.document_names(None):
        repro.write(base / doc, [doc])
        source = base / doc / "reproduce.md"
        text = source.read_text()
        source.unlink()  # the page below is its copy (Sphinx would build this one too)
        body = text.split("\n", 1)[1].replace("](figures/", f"]({doc}/figures/")
        page = base / f"{doc}.md"
        page.write_text(
            f"# Reproducing {DOCUMENT_TITLES.get(doc, doc)}\n\nGenerated by "
            f"`armbench reproduce {doc}` (``{REPRODUCE_MODULE}``).\n{body}"
        )
        pages.append(page)
    entries = "\n".join(["guide/reproduce", *(f"generated/reproduce/{p.stem}" for p in pages)])
    (out / "reproduce-toc.md").write_text(
        "```{toctree}\n:caption: Reproducing the documents\n:maxdepth: 1\n\n" + entries + "\n```\n"
    )
    return pages


# --------------------------------------------------------------------------- leaderboard


def leaderboard_page(out: Path, bundle: Path, site: Path) -> list[Path]:
    """``out/leaderboard.md`` and, when ``bundle`` (the shipped controllers' bundle folder,
    ``scripts/make_shipped_bundle.py``) or ``bundle.zip`` exists, its static leaderboard site in
    ``site/leaderboard/`` (``docs/conf.py`` copies ``site`` into the HTML root)."""
    from armbench.evaluate.bundles.site import build_site

    if site.exists():
        shutil.rmtree(site)
    site.mkdir(parents=True)
    lines = [
        "# Leaderboard of the shipped controllers",
        "",
        "Every classical baseline and every shipped agent, all generations, on the standard "
        "suite, from the submission bundle `docs/shipped-bundle.zip` (see "
        "[bundles](../guide/bundles.md); `python scripts/make_shipped_bundle.py` makes it "
        "again, `armbench verify docs/shipped-bundle.zip` re-executes it).",
        "",
    ]
    source = bundle if (bundle / "manifest.json").is_file() else bundle.with_suffix(".zip")
    if source.exists():
        built = build_site([source], site / "leaderboard")
        lines += [
            "```{raw} html",
            '<p><a href="../leaderboard/index.html"><strong>Open the leaderboard</strong></a> '
            f"({len(built.entries)} entries; sortable tables, Pareto plots, a page per entry "
            "and scenario).</p>",
            "```",
        ]
    else:
        lines += [
            "This build has no bundle: run `python scripts/make_shipped_bundle.py` and build "
            "the documentation again."
        ]
    page = out / "leaderboard.md"
    page.write_text("\n".join(lines) + "\n")
    return [page]


# --------------------------------------------------------------------------- entry point


def generate(out: Path, pictures: bool = True, margins: bool = True) -> list[Path]:
    """Write every generated page under ``out`` (wiped first) and return their paths.

    ``pictures`` renders the arm of each task (needs pygame), ``margins`` designs every
    baseline on every arm (a few seconds each for the H-infinity designs).
    """
    if out.exists():
        shutil.rmtree(out)
    for d in PAGE_DIRS:
        (out / d).mkdir(parents=True)
    written = env_pages(out, pictures)
    written += scenario_pages(out)
    written += baseline_pages(out, margins)
    written += agent_pages(out)
    written += reproduce_pages(out)
    (out / "manifest.json").write_text(json.dumps([str(p.relative_to(out)) for p in written]))
    return written
