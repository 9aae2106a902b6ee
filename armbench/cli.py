"""The ``armbench`` command line (a thin layer: parse, call one library function, print)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any


def _cmd_envs(args: argparse.Namespace) -> int:
    from armbench.envs.registration import env_entries

    entries = env_entries()
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "id": e.id,
                        "description": e.description,
                        "family": e.family,
                        "max_episode_steps": e.max_episode_steps,
                    }
                    for e in entries
                ],
                indent=2,
            )
        )
    else:
        width = max(len(e.id) for e in entries)
        for e in entries:
            print(f"{e.id:<{width}}  {e.description}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from armbench.evaluate.spec.scenarios import SCENARIOS, SUITES

    if args.json:
        print(
            json.dumps(
                [
                    {
                        "name": s.name,
                        "version": s.version,
                        "task": s.task,
                        "kind": s.kind,
                        "cases": [c.label for c in s.cases if c.label],
                        "tags": list(s.tags),
                        "description": s.description,
                        "source": s.source,
                        "suites": [k for k, (names, _) in SUITES.items() if _in_suite(s, names)],
                    }
                    for s in SCENARIOS.values()
                ],
                indent=2,
            )
        )
        return 0
    width = max(len(n) for n in SCENARIOS)
    for s in SCENARIOS.values():
        cases = [c.label for c in s.cases if c.label]
        extra = f" [cases: {', '.join(cases)}]" if cases else ""
        print(f"{s.name:<{width}}  {s.description}{extra}")
        print(f"{'':<{width}}  source: {s.source}")
    for name, (names, seeds) in SUITES.items():
        print(f"suite {name}: {len(names)} entries, {seeds} seeds")
    return 0


def _in_suite(scenario: object, names: tuple[str, ...]) -> bool:
    name = getattr(scenario, "name", "")
    return any(n.partition("/")[0] == name for n in names)


def _progress_printer(enabled: bool) -> Callable[[int, int, Any], None] | None:
    """A tqdm bar over units (on stderr), opened at the first finished unit."""
    if not enabled:
        return None
    from tqdm import tqdm

    bars: list[tqdm[Any]] = []

    def show(done: int, total: int, result: Any) -> None:
        if not bars:
            bars.append(tqdm(total=total, initial=done - 1, unit="unit", file=sys.stderr))
        bars[0].update(1)
        bars[0].set_postfix_str(str(getattr(result, "key", ""))[:40])
        if done == total:
            bars[0].close()

    return show


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from armbench.evaluate.api import evaluate
    from armbench.evaluate.reporting.report import leaderboards_by_task
    from armbench.evaluate.run.results import to_csv, to_json_list

    result = evaluate(
        suite_name=args.suite,
        scenarios=_split(args.scenarios),
        controllers=_split(args.controllers),
        seeds=args.seeds,
        out_dir=args.out,
        jobs=args.jobs,
        scheduler=args.scheduler,
        progress=_progress_printer(not args.no_progress),
        command=args.command_line,
        video=args.video,
        figures=not args.no_figures,
    )
    if args.format == "json":
        print(json.dumps(to_json_list(result.rows)))
    elif args.format == "csv":
        print(to_csv(result.rows), end="")
    else:
        print(leaderboards_by_task(result.rows, result.tables))
        print(
            f"\nreport: {result.out_dir / 'report.md'} ({len(result.rows)} rows, "
            f"{result.wall_time_s:.1f} s)"
        )
    errors = sum(u.status == "error" for u in result.units)
    if errors:  # scripts must notice: the table holds rows with error = 1
        print(
            f"armbench: {errors} of {len(result.units)} unit(s) ended in an error (listed "
            f"under Errors in {result.out_dir / 'report.md'}); rerunning the command retries them",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_submit(args: argparse.Namespace) -> int:
    from armbench.evaluate.bundles.bundle import make_bundle

    made = make_bundle(
        args.out,
        controllers=_split(args.controllers),
        suite_name=args.suite,
        scenarios=_split(args.scenarios),
        seeds=args.seeds,
        results_dir=args.results,
        jobs=args.jobs,
        scheduler=args.scheduler,
        video=args.video,
        traces=not args.no_traces,
        archive=args.zip,
        command=args.command_line,
        progress=_progress_printer(not args.no_progress),
    )
    print(
        f"bundle: {made.bundle} ({made.files} files, {made.size_bytes / 1e6:.2f} MB, "
        f"{made.units} units)" + (f"; archive: {made.archive}" if made.archive else "")
    )
    print(f"verify it with: armbench verify {made.archive or made.bundle}")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from armbench.evaluate.bundles.verify import verify_bundle

    verdict = verify_bundle(
        args.bundle,
        sample=args.sample,
        sample_seed=args.sample_seed,
        jobs=args.jobs,
        scheduler=args.scheduler,
        trust=args.trust,
    )
    print(json.dumps(verdict.to_json(), indent=1) if args.json else verdict.summary())
    return 0 if verdict.verified else 1


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    from armbench.evaluate.bundles.site import build_site

    site = build_site(args.bundles, args.html, verify_status=args.verified)
    print(f"site: {site.index} ({site.pages} pages, {len(site.entries)} entries)")
    return 0


def _split(text: str | None) -> list[str] | None:
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise ValueError("an empty list was given; name at least one entry, comma-separated")
    return items


def _cmd_report(args: argparse.Namespace) -> int:
    from armbench.evaluate.api import report_document

    document = report_document(args.dir, command=args.command_line)
    print(document.text if args.full else document.summary)
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import armbench  # noqa: F401  (registers the ids)
    from armbench.baselines import make
    from armbench.baselines.summary import design_summary, linear_loop
    from armbench.envs.arm_env import plant_family

    family = "TwoLinkArm-v0" if plant_family(args.arm) == "two-link" else "OneLinkArm-v0"
    kwargs = {"task": args.task} if args.task else {"arm": args.arm}
    env = gym.make(f"armbench/{family}", **kwargs)
    policy = make(args.name, env)
    if args.loop == "evaluator":  # the loop armbench evaluate's *-linear scenarios analyse
        from armbench.evaluate.linear.closedloop import EVALUATOR_LOOP, linearize_loop

        loop = linearize_loop(policy, env).loop
        summary = design_summary(policy, env, loop, EVALUATOR_LOOP)
    else:
        loop = linear_loop(policy, env)
        summary = design_summary(policy, env, loop)
    if args.plot:
        from armbench.analysis.plots import save_standard_figures

        paths = save_standard_figures(loop, args.plot, f"{args.name} / {args.arm}")
        summary["figures"] = [str(p) for p in paths]
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(_format_design(summary))
    return 0


def _format_design(summary: dict[str, object]) -> str:
    lines = [
        f"{summary['controller']} on {summary['plant']} (task {summary['task']}, "
        f"T = {summary['control_period_s']} s)",
        f"  loop: {summary['loop']}",
    ]
    for key in ("gamma_min", "epsilon_max", "gamma", "mu"):
        if key in summary:
            lines.append(f"  {key}: {summary[key]}")
    gain = summary.get("gain", {})
    if isinstance(gain, dict):
        for k, v in gain.items():
            if k != "realisation":
                lines.append(f"  gain.{k}: {v}")
    lines.append("  closed-loop poles (s-plane):")
    for real, im in summary["closed_loop_poles"]:  # type: ignore[attr-defined]
        lines.append(f"    {real:+.5g} {im:+.5g}j")
    lines.append("  margins at the plant input (channel: GM dB, lower GM dB, PM deg, disk):")
    for m in summary["margins_at_plant_input"]:  # type: ignore[attr-defined]
        lines.append(
            f"    {m['channel']}: {m['gain_margin_db']}, {m['gain_margin_lower_db']}, "
            f"{m['phase_margin_deg']}, {m['disk_margin']}"
        )
    return "\n".join(lines)


def parse_tf(text: str, what: str) -> tuple[list[float], list[float]]:
    """``"1,-1/1,-1,-2"`` -> numerator and denominator coefficients (highest power first)."""
    parts = text.split("/")
    if len(parts) != 2:
        raise ValueError(
            f"{what} must be NUM/DEN with comma-separated coefficients, highest power "
            f"first (e.g. 1,-1/1,-1,-2), got {text!r}"
        )
    out = []
    for part, side in zip(parts, ("numerator", "denominator"), strict=True):
        items = part.split(",")
        if any(not c.strip() for c in items) and part.strip():
            raise ValueError(
                f"{what} {side} {part!r} has an empty entry; give every coefficient, "
                "e.g. 1,0,2 for s^2 + 2"
            )
        try:
            coeffs = [float(c) for c in items if c.strip()]
        except ValueError as e:
            raise ValueError(f"{what} {side} {part!r} is not a list of numbers") from e
        if not coeffs:
            raise ValueError(f"{what} {side} is empty")
        if not all(math.isfinite(c) for c in coeffs):
            raise ValueError(f"{what} {side} {part!r} has a non-finite coefficient")
        out.append(coeffs)
    return out[0], out[1]


def _cmd_psm(args: argparse.Namespace) -> int:
    import control

    from armbench.analysis.psm import fragility_check, parametric_stability_margin

    plant = control.tf(*_proper(parse_tf(args.plant, "--plant"), "--plant"))
    controller = control.tf(*_proper(parse_tf(args.controller, "--controller"), "--controller"))
    result = parametric_stability_margin(plant, controller, n_omega=args.n_omega)
    data = result.to_dict()
    if args.fragility:
        num, den = parse_tf(args.fragility, "--fragility")
        frag = fragility_check(plant, controller, num, den, relative=True)
        data["fragility"] = {
            "stable": frag.stable,
            "perturbation_norm": frag.perturbation_norm,
            "exceeds_rho": frag.exceeds_rho,
            "max_real_pole": frag.max_real_pole,
        }
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(
            f"rho = {result.rho:.9g} at omega = {result.omega:.6g} rad/s ({result.boundary}); "
            f"rho/||c0|| = {result.rho_relative:.4g}"
        )
        labels = _coefficient_labels(len(controller.num[0][0]), len(controller.den[0][0]))
        for lab, d, rel in zip(
            labels, result.perturbation, result.relative_perturbation, strict=True
        ):
            print(f"  {lab:>4}: delta = {d:+.6g}  ({100 * rel:+.4g} %)")
        if "fragility" in data:
            print(f"fragility: {data['fragility']}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from armbench.evaluate.papers.reproduce import reproduce, to_markdown, write

    names = args.documents or None
    rows = write(args.out, names) if args.out else reproduce(names)
    if args.json:
        print(json.dumps([r.to_dict() for r in rows], indent=2, allow_nan=False))
    else:
        print(to_markdown(rows))
        if args.out:
            print(f"wrote {args.out}/reproduce.md, reproduce.json and figures/")
    return 0


def _proper(tf: tuple[list[float], list[float]], what: str) -> tuple[list[float], list[float]]:
    """Refuse an improper transfer function (numerator degree above the denominator's)."""
    num, den = tf
    if den[0] == 0.0:
        raise ValueError(f"{what}: the leading denominator coefficient is zero")
    significant = num[next((i for i, c in enumerate(num) if c != 0.0), len(num)) :]
    if len(significant) > len(den):
        raise ValueError(
            f"{what} is improper (numerator degree {len(significant) - 1} > denominator degree "
            f"{len(den) - 1}); the margin is defined for proper loops"
        )
    return num, den


def _coefficient_labels(n_num: int, n_den: int) -> list[str]:
    return [f"q{n_num - 1 - k}" for k in range(n_num)] + [f"p{n_den - 1 - k}" for k in range(n_den)]


def parse_kwargs(items: list[str] | None) -> dict[str, object]:
    """``["dt=0.005", "randomization=default"]`` -> ``{"dt": 0.005, "randomization": "default"}``.

    Values are parsed as JSON where they can be (numbers, true/false, lists), else kept as
    strings; nothing is evaluated.
    """
    out: dict[str, object] = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _cmd_train(args: argparse.Namespace) -> int:
    from armbench.agents import TrainConfig, train

    cfg = TrainConfig(
        algo=args.algo,
        task=args.task,
        env_kwargs=parse_kwargs(args.env_kwargs),
        reward=args.reward,
        randomize=not args.no_randomize,
        action_repeat=args.action_repeat,
        timesteps=args.timesteps,
        seed=args.seed,
        n_envs=args.n_envs,
        out=args.out,
        eval_freq=args.eval_freq,
        progress_bar=not args.no_progress,
        hyperparameters=args.conf_file,
        overrides=parse_kwargs(args.hyperparams),
        resume=args.resume,
        action_mode=args.action_mode,
        imitation=_imitation(args),
        residual=_residual(args),
    )
    run = train(
        cfg,
        expert=_expert(args.imitate) if args.imitate else None,
        base=_expert(args.residual) if args.residual else None,
    )
    print(f"trained {cfg.algo} on {cfg.task}: {run} (agent in {run / 'agent'})")
    return 0


def _imitation(args: argparse.Namespace) -> Any:
    """The ``Imitation`` of ``--imitate`` and its options (the dataclass's defaults for those
    not given); an option without ``--imitate`` is an error."""
    from armbench.agents.imitation import Imitation

    options = {
        "steps": args.imitate_steps,
        "noise": args.imitate_noise,
        "epochs": args.imitate_epochs,
        "critic_warmup": args.critic_warmup,
        "bc_weight": args.bc_weight,
    }
    flag = {"critic_warmup": "--critic-warmup", "bc_weight": "--bc-weight"}
    given = {k: v for k, v in options.items() if v is not None}
    if not args.imitate:
        if given:
            flags = ", ".join(flag.get(k, f"--imitate-{k}") for k in given)
            raise ValueError(f"{flags} need(s) --imitate CONTROLLER (the controller to clone)")
        return None
    return Imitation(expert=args.imitate, **given)


def _residual(args: argparse.Namespace) -> Any:
    """The ``Residual`` of ``--residual BASE`` (None without it; ``--residual-fraction``
    alone is an error)."""
    from armbench.agents.residual import DEFAULT_FRACTION
    from armbench.evaluate.run.residual import training_residual

    if not args.residual:
        for flag, value in (("--residual-fraction", args.residual_fraction),
                            ("--residual-mask", args.residual_mask)):  # fmt: skip
            if value is not None:
                raise ValueError(f"{flag} needs --residual BASE (the controller to fix)")
        return None
    fraction = DEFAULT_FRACTION if args.residual_fraction is None else args.residual_fraction
    mask = (
        None if args.residual_mask is None else tuple(filter(None, args.residual_mask.split(",")))
    )
    return training_residual(args.task, args.residual, fraction, mask)


def _expert(name: str) -> Any:
    """``env -> controller`` for ``--imitate NAME`` (a registered controller)."""
    from armbench.baselines import make

    def build(env: Any) -> Any:
        return make(name, env)

    return build


def _cmd_controllers(args: argparse.Namespace) -> int:
    from armbench.agents import agent_groups
    from armbench.evaluate.run.listing import controller_listing

    entries = controller_listing()
    if args.json:
        print(json.dumps([e.to_dict() for e in entries], indent=2))
        return 0
    width = max(len("name"), *(len(e.name) for e in entries))
    print(f"{'name':<{width}}  {'kind':<10}  source")
    for e in entries:
        tasks = ", ".join(e.tasks) if e.tasks else "(none of the registered tasks)"
        print(f"{e.name:<{width}}  {e.kind:<10}  {e.source}")
        print(f"{'':<{width}}  tasks: {tasks}")
        if e.options:
            print(f"{'':<{width}}  options: {', '.join(e.options)}")
    groups = agent_groups()
    print(f"\nagent groups (--controllers GROUP): {', '.join(sorted(groups))}")
    print("  the default runs `agents`, the newest generation; `agents-v0` are the first,")
    print("  cost-reward agents, kept to show what naive RL does on these plants")
    return 0


def _cmd_agents_import(args: argparse.Namespace) -> int:
    from armbench.agents.zoo import import_agent

    path = import_agent(
        args.path,
        args.out,
        trust=args.trust,
        vecnormalize=args.vecnormalize,
        task=args.task,
        env_id=args.env_id,
        env_kwargs=parse_kwargs(args.env_kwargs),
        algo=args.algo,
        model=args.model,
        name=args.name,
        force=args.force,
    )
    meta = json.loads((path / "agent.json").read_text())
    check = meta["import_check"]
    print(
        f"imported {meta['algo']} on {meta['task']} into {path} (actions match model.predict "
        f"to {check['max_abs_diff_of_half_range']:.2g} of the action range on "
        f"{check['observations']} observations); evaluate it with: armbench evaluate "
        f"--controllers {path}"
    )
    return 0


def _cmd_agents_hyperparams(args: argparse.Namespace) -> int:
    from armbench.agents.config import hyperparameter_file

    print(hyperparameter_file(args.algo))
    return 0


def _cmd_agents_list(args: argparse.Namespace) -> int:
    from armbench.agents import load, shipped_agents

    for name in shipped_agents():
        meta = load(name).meta
        print(f"{name:<22}  {meta.get('algo')} on {meta.get('env_id')}")
    return 0


def _add_agents_parser(sub: Any) -> None:
    p_agents = sub.add_parser("agents", help="learned agents: list, import, hyperparameters")
    agents = p_agents.add_subparsers(dest="agents_command", required=True)
    p_list = agents.add_parser("list", help="the shipped agents")
    p_list.set_defaults(func=_cmd_agents_list)
    p_imp = agents.add_parser(
        "import",
        help="import an SB3 model.zip or an rl_zoo3 experiment into the safe agent format",
        description="Reads an SB3 model.zip (PPO, A2C, SAC, TD3, DDPG with MLP policies) or an "
        "rl_zoo3 experiment folder (its best or last model, vecnormalize.pkl, env id and env "
        "kwargs) and writes the pickle-free agent format that `armbench evaluate` loads. The "
        "exported actions are checked against model.predict on 1,000 observations (within 1e-6 "
        "of the action range) before anything is written. SB3 .zip and .pkl files are pickles: "
        "loading one runs code from the file, so the import needs --trust; only import files "
        "you made or whose origin you trust. The imported agent is evaluated without "
        "unpickling.",
    )
    p_imp.add_argument("path", help="an SB3 .zip or an rl_zoo3 folder logs/<algo>/<env>_<n>")
    p_imp.add_argument("--out", required=True, help="agent directory to write")
    p_imp.add_argument(
        "--trust",
        action="store_true",
        help="allow unpickling the model and statistics files (required; see above)",
    )
    p_imp.add_argument("--vecnormalize", metavar="PKL", help="vecnormalize.pkl of a plain zip")
    target = p_imp.add_mutually_exclusive_group()
    target.add_argument("--task", help="task the model was trained on (e.g. khan-tracking)")
    target.add_argument("--env-id", help="env id it was trained on (armbench/KhanTracking-v0)")
    p_imp.add_argument("--env-kwargs", nargs="*", metavar="KEY=VALUE", help="training env kwargs")
    p_imp.add_argument("--algo", help="algorithm, when it cannot be read from the zip")
    p_imp.add_argument(
        "--model", choices=("best", "last"), default="best", help="which model of an rl_zoo3 run"
    )
    p_imp.add_argument("--name", help="agent name (default: the --out directory's name)")
    p_imp.add_argument(
        "--force", action="store_true", help="replace an agent already in --out (else refused)"
    )
    p_imp.set_defaults(func=_cmd_agents_import)
    p_hp = agents.add_parser(
        "hyperparams",
        help="print the path of the installed hyperparameter file of ALGO (for rl_zoo3 "
        "--conf-file)",
    )
    p_hp.add_argument("algo", help="ppo, sac or td3")
    p_hp.set_defaults(func=_cmd_agents_hyperparams)


def _add_bundle_parsers(sub: Any) -> None:
    """``armbench submit``, ``verify`` and ``leaderboard`` (docs/guide/bundles.md)."""
    p_sub = sub.add_parser(
        "submit",
        help="evaluate controllers and write a self-contained submission bundle",
        description="Runs the evaluation (reusing the finished units of --results OUT) and "
        "writes BUNDLE/: the entries (agents in the pickle-free format, code entries' source "
        "files), the command and seeds, the scenarios' definitions and digests, results.csv, "
        "the unit files, the decision-time table, the provenance and a SHA-256 manifest.",
    )
    p_sub.add_argument("--controllers", help="comma-separated entries, as for evaluate")
    p_sub.add_argument("--suite", help="quick, standard or robustness")
    p_sub.add_argument("--scenarios", help="comma-separated scenario names or name/case entries")
    p_sub.add_argument("--seeds", type=int, help="seeds per case, 1000 onwards")
    p_sub.add_argument("--out", required=True, help="the bundle folder to write (new or empty)")
    p_sub.add_argument(
        "--results", metavar="OUT", help="evaluate into this results folder (reuses its units)"
    )
    p_sub.add_argument("--zip", action="store_true", help="also write BUNDLE.zip")
    p_sub.add_argument(
        "--no-traces", action="store_true", help="leave the units' first-seed traces out"
    )
    p_sub.add_argument("--video", action="store_true", help="include videos (armbench[render])")
    p_sub.add_argument("--jobs", type=int, help="worker processes (default: CPU count)")
    p_sub.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run on")
    p_sub.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_sub.set_defaults(func=_cmd_submit)
    p_ver = sub.add_parser(
        "verify",
        help="check a bundle's checksums and re-execute its units",
        description="Refuses a bundle whose files do not match its manifest (naming the file), "
        "then reruns every unit (or --sample K of them) with the bundle's entries and seeds "
        "and compares the rows: bit-identical on the same platform and versions, else within "
        "the documented tolerances. Exit status 1 when a value differs.",
    )
    p_ver.add_argument("bundle", help="a bundle folder or .zip")
    p_ver.add_argument("--sample", type=int, metavar="K", help="rerun a random sample of K units")
    p_ver.add_argument("--sample-seed", type=int, default=0, help="seed of the sample")
    p_ver.add_argument("--jobs", type=int, help="worker processes (default: CPU count)")
    p_ver.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run on")
    p_ver.add_argument(
        "--trust", action="store_true", help="allow running the bundle's code entries"
    )
    p_ver.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p_ver.set_defaults(func=_cmd_verify)
    p_lb = sub.add_parser(
        "leaderboard",
        help="merge bundles into one leaderboard and write a static site",
        description="Merges bundles of compatible scenario definitions (refusing others, "
        "naming what differs) and writes a static site that opens from file:// offline.",
    )
    p_lb.add_argument("bundles", nargs="+", metavar="BUNDLE", help="bundle folders or .zip")
    p_lb.add_argument("--html", required=True, metavar="SITE", help="the site folder to write")
    p_lb.add_argument(
        "--verified",
        nargs="*",
        default=(),
        metavar="VERDICT.json",
        help="`armbench verify --json` outputs whose status the entry pages show",
    )
    p_lb.set_defaults(func=_cmd_leaderboard)


class _DesignHelp(argparse.Action):
    """``armbench design [NAME] --help``: the command's help and, after a shipped baseline's
    name, that baseline's design options with their defaults."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.pop("default", None)
        super().__init__(
            option_strings, argparse.SUPPRESS, nargs=0, default=argparse.SUPPRESS, **kwargs
        )

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        from armbench.baselines import registry
        from armbench.baselines.options import describe_options

        parser.print_help()
        name = getattr(namespace, "name", None)
        if name in registry.OPTIONS:
            print(f"\n{describe_options(name, registry.OPTIONS[name], registry.PLANT_DEFAULTS)}")
        elif name is not None:
            print(
                f"\n{name!r} has no typed design options here (`armbench controllers` lists them)"
            )
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``armbench``."""
    parser = argparse.ArgumentParser(
        prog="armbench",
        description="Robot-arm benchmark: classical controllers and learned agents.",
    )
    from armbench import __version__

    parser.add_argument("--version", action="version", version=f"armbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_controllers_parser(sub)
    _add_agents_parser(sub)
    _add_envs_parser(sub)
    _add_scenarios_parser(sub)
    _add_evaluate_parser(sub)
    _add_bundle_parsers(sub)
    _add_report_parser(sub)
    _add_design_parser(sub)
    _add_train_parser(sub)
    _add_reproduce_parser(sub)
    _add_analyze_parser(sub)
    return parser


def _add_controllers_parser(sub: Any) -> None:
    """The ``armbench controllers`` subcommand."""
    p_ctrl = sub.add_parser(
        "controllers",
        help="list every controller name: shipped, registered and plugin (entry points)",
    )
    p_ctrl.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_ctrl.set_defaults(func=_cmd_controllers)


def _add_envs_parser(sub: Any) -> None:
    """The ``armbench envs`` subcommand."""
    p_envs = sub.add_parser("envs", help="list the registered environment ids")
    p_envs.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_envs.set_defaults(func=_cmd_envs)


def _add_scenarios_parser(sub: Any) -> None:
    """The ``armbench scenarios`` subcommand."""
    p_sc = sub.add_parser("scenarios", help="list the evaluation scenarios and suites")
    p_sc.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p_sc.set_defaults(func=_cmd_scenarios)


def _add_evaluate_parser(sub: Any) -> None:
    """The ``armbench evaluate`` subcommand."""
    p_ev = sub.add_parser(
        "evaluate",
        help="compare controllers and agents on a scenario suite (the main job)",
        description="Runs every applicable controller on every selected scenario case and "
        "seed, writes results.csv/json, report.md and figures to --out, and prints the "
        "leaderboard. Re-running the same command reuses finished units.",
    )
    p_ev.add_argument(
        "--suite", help="quick (the default without --scenarios), standard or robustness"
    )
    p_ev.add_argument("--scenarios", help="comma-separated scenario names or name/case entries")
    p_ev.add_argument(
        "--controllers",
        help="comma-separated entries: registry names and aliases (shipped, registered and "
        "plugin controllers; see `armbench controllers`), shipped agents, agent directories "
        "(`armbench agents import` makes one from an SB3 zip or rl_zoo3 run), or import paths "
        "module:attr / path/file.py:attr of a factory env -> controller, a class taking the env, "
        "or a controller object; NAME=ENTRY sets the display name (my-mpc=mylab.mpc:make). "
        "Default: every classical baseline (nmpc only when named), plugin and shipped agent, "
        "each where it applies",
    )
    p_ev.add_argument(
        "--seeds",
        type=int,
        help="seeds per case, 1000 onwards (default: the suite's; 10 with --scenarios)",
    )
    p_ev.add_argument(
        "--out",
        default="armbench-results",
        help="results directory (default: armbench-results/ in the current directory)",
    )
    p_ev.add_argument("--jobs", type=int, help="worker processes (default: CPU count)")
    p_ev.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the units on an existing Dask cluster, e.g. tcp://host:8786 (armbench[dist])",
    )
    p_ev.add_argument(
        "--format", choices=("table", "json", "csv"), default="table", help="what to print"
    )
    p_ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_ev.add_argument(
        "--no-figures",
        action="store_true",
        help="write report.md without its PNG figures (`armbench report OUT` draws them later)",
    )
    p_ev.add_argument(
        "--video",
        action="store_true",
        help="also write videos/<case>.mp4 (first seed, controllers side by side), linked "
        "from report.md (armbench[render])",
    )
    p_ev.set_defaults(func=_cmd_evaluate)


def _add_report_parser(sub: Any) -> None:
    """The ``armbench report`` subcommand."""
    p_rep = sub.add_parser("report", help="rebuild report.md and figures from stored results")
    p_rep.add_argument("dir", help="a results directory of armbench evaluate")
    p_rep.add_argument("--full", action="store_true", help="print the whole report")
    p_rep.set_defaults(func=_cmd_report)


def _add_design_parser(sub: Any) -> None:
    """The ``armbench design`` subcommand."""
    p_design = sub.add_parser(
        "design", help="design a classical controller and analyse its loop", add_help=False
    )
    p_design.add_argument(
        "-h",
        "--help",
        action=_DesignHelp,
        help="show this help and exit (after NAME: also NAME's design options and defaults)",
    )
    p_design.add_argument("name", help="controller name (pd, pid, computed-torque, lqr, ...)")
    p_design.add_argument(
        "--arm", required=True, help="plant: bhadra, khan, textbook-rr, marques, ..."
    )
    p_design.add_argument("--task", help="task name (default: the arm's default task)")
    p_design.add_argument("--json", action="store_true", help="print the design as JSON")
    p_design.add_argument(
        "--loop",
        choices=("design", "evaluator"),
        default="design",
        help="which linear loop the poles and margins are of: the design's own (default; "
        "continuous-time for the state-feedback designs, as the documents print them) or the "
        "evaluator's (discrete-time at the control period, linearised about the closed loop's "
        "equilibrium: what armbench evaluate's *-linear scenarios report)",
    )
    p_design.add_argument("--plot", metavar="DIR", help="save the standard figures to DIR")
    p_design.set_defaults(func=_cmd_design)


def _add_train_parser(sub: Any) -> None:
    """The ``armbench train`` subcommand."""
    p_train = sub.add_parser("train", help="train an SB3 agent on a task (native vector env)")
    p_train.add_argument("--algo", required=True, help="ppo, sac or td3")
    p_train.add_argument(
        "--task",
        required=True,
        help="bhadra-upright, khan-tracking, marques-stable, marques-inverted or "
        "an armbench/... env id",
    )
    p_train.add_argument(
        "--reward",
        choices=("score", "cost"),
        default="score",
        help="headline task: train on its -v1 id (the benchmark score, default) or -v0 (task cost)",
    )
    p_train.add_argument(
        "--no-randomize",
        action="store_true",
        help="headline task: train on the nominal plant only (default: domain randomisation "
        "over the task's documented ranges)",
    )
    p_train.add_argument(
        "--action-repeat",
        type=int,
        help="headline task: decide every K control periods (default: the task's)",
    )
    p_train.add_argument("--timesteps", type=int, help="total env steps (default: the YAML's)")
    p_train.add_argument("--seed", type=int, default=0)
    p_train.add_argument("--n-envs", type=int, help="parallel envs (default: the YAML's)")
    p_train.add_argument("--out", default="runs", help="output directory (default runs/)")
    p_train.add_argument("--eval-freq", type=int, default=50_000, help="env steps between evals")
    p_train.add_argument("--conf-file", help="hyperparameter YAML (rl-zoo format)")
    p_train.add_argument("--env-kwargs", nargs="*", metavar="KEY=VALUE", help="env options")
    p_train.add_argument(
        "--hyperparams", nargs="*", metavar="KEY=VALUE", help="hyperparameter overrides"
    )
    p_train.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_train.add_argument(
        "--action-mode",
        choices=("input", "rate"),
        default="input",
        help="rate: the action moves the input at up to the actuator's full-scale slew rate, "
        "the agent observes its previous input (default: the action is the input)",
    )
    p_train.add_argument(
        "--residual",
        metavar="BASE",
        help="train a residual agent: a bounded correction added to this controller's input "
        "(e.g. computed-torque, lqr); it starts as BASE and trains over the task's robustness "
        "ranges (plant sweeps and delays)",
    )
    p_train.add_argument(
        "--residual-fraction",
        type=float,
        help="with --residual: the correction's bound, a fraction of the actuator limit "
        "(default 0.2)",
    )
    p_train.add_argument(
        "--residual-mask",
        metavar="ENTRIES",
        help="with --residual: comma-separated observation entries the correction does not "
        "read, e.g. q1,q2,r1,r2 for a correction that sees the errors only (default: the env's "
        "error integral ie* when BASE has an integrator of its own, else none)",
    )
    p_train.add_argument(
        "--imitate",
        metavar="CONTROLLER",
        help="start from a behaviour clone of this controller (e.g. lqr; DART: the controller "
        "drives the randomised training envs with perturbed actions, the agent's actor is fitted "
        "to its actions), then train on the reward",
    )
    p_train.add_argument(
        "--imitate-steps", type=int, help="env steps of demonstrations (default 200000)"
    )
    p_train.add_argument(
        "--imitate-noise",
        type=float,
        help="std of the perturbation of the demonstrated actions (normalised units; default 0.1)",
    )
    p_train.add_argument("--imitate-epochs", type=int, help="passes of the fit (default 30)")
    p_train.add_argument(
        "--critic-warmup",
        type=int,
        metavar="STEPS",
        help="with --imitate: env steps of RL during which the clone's actor is frozen and only "
        "the critic / value function learns",
    )
    p_train.add_argument(
        "--bc-weight",
        type=float,
        metavar="W",
        help="with --imitate, SAC/TD3: keep a behaviour-cloning term on the demonstrations in "
        "every actor update, W x mean|Q| x squared action error (TD3+BC; 0.4 is its alpha=2.5)",
    )
    p_train.add_argument(
        "--resume",
        action="store_true",
        help="continue the run's last complete checkpoint (written every --eval-freq steps; "
        "the same options, --timesteps may be raised)",
    )
    p_train.set_defaults(func=_cmd_train)


def _add_reproduce_parser(sub: Any) -> None:
    """The ``armbench reproduce`` subcommand."""
    p_repro = sub.add_parser(
        "reproduce",
        help="the source documents' published numbers next to armbench's",
        description="One row per published number: the printed value and where, the value "
        "armbench computes, the relative error and a verdict (match within the printed "
        "precision, or differs with the documented reason).",
    )
    p_repro.add_argument(
        "documents",
        nargs="*",
        metavar="DOCUMENT",
        help="bhadra, khan, marques, cs223a, keel (default: all)",
    )
    p_repro.add_argument("--json", action="store_true", help="print the rows as JSON")
    p_repro.add_argument(
        "--out", metavar="DIR", help="write reproduce.md, reproduce.json and the figures here"
    )
    p_repro.set_defaults(func=_cmd_reproduce)


def _add_analyze_parser(sub: Any) -> None:
    """The ``armbench analyze`` subcommand."""
    p_analyze = sub.add_parser("analyze", help="analysis tools on user-supplied loops")
    analyze = p_analyze.add_subparsers(dest="tool", required=True)
    p_psm = analyze.add_parser(
        "psm",
        help="parametric stability margin of a SISO unity-feedback loop",
        description="Coefficients comma-separated, highest power first, NUM/DEN. Use the "
        "--controller=-0.1,2/1,3 form when the first coefficient is negative.",
    )
    p_psm.add_argument("--plant", required=True, help="plant NUM/DEN, e.g. 1,-1/1,-1,-2")
    p_psm.add_argument("--controller", required=True, help="controller NUM/DEN")
    p_psm.add_argument(
        "--fragility",
        metavar="DNUM/DDEN",
        help="relative coefficient perturbation to test (e.g. 2,2,0/3,0,0)",
    )
    p_psm.add_argument(
        "--n-omega", type=int, default=20000, help="frequency grid size (3 to 1,000,000)"
    )
    p_psm.add_argument("--json", action="store_true", help="print JSON")
    p_psm.set_defaults(func=_cmd_psm)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armbench`` console script.

    Bad input (``ValueError`` and its subclasses, a missing file or optional dependency) is
    reported in one line with exit status 2, a failing file system (``OSError``: a full disk,
    a directory where a file goes) in one line naming the path with status 1; anything else is
    an internal error and keeps its traceback. Output into a closed pipe (``armbench ... |
    head``) ends quietly.
    """
    from gymnasium.error import DependencyNotInstalled

    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(words)
    # the command as recorded in run.json and bundles: the words this call was given, quoted
    # so that a shell gives them back (not sys.argv: main() may be called with its own argv)
    args.command_line = shlex.join(["armbench", *words])
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_notice
            return int(args.func(args))
    except BrokenPipeError:
        # the reader went away (| head): no traceback; stop writing to the closed pipe
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (ValueError, FileNotFoundError, FileExistsError, DependencyNotInstalled) as e:
        print(f"armbench: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # the file system failed us (a full disk, a directory in the way)
        print(f"armbench: error: {e}", file=sys.stderr)
        return 1


def _show_notice(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Warnings as one line on stderr (``armbench: notice: ...``); terminal escape codes (the
    colours Gymnasium's logger puts into its messages) only where stderr is a terminal."""
    label = "notice" if issubclass(category, UserWarning) else category.__name__
    text = str(message)
    if not sys.stderr.isatty():
        text = _ANSI_ESCAPE.sub("", text)
    print(f"armbench: {label}: {text}", file=sys.stderr)


#: A terminal control sequence (colours: ``ESC [ 33 m``).
_ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
