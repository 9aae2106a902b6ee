"""The ``armbench`` command line and the README's commands."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from armbench.cli import main
from armbench.envs import env_entries

ROOT = Path(__file__).resolve().parents[1]


def test_envs_lists_every_id_with_a_description(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(env_entries())
    for line, entry in zip(lines, env_entries(), strict=True):
        assert line.startswith(entry.id) and len(line) > len(entry.id) + 10


def test_envs_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {d["id"] for d in data} == {e.id for e in env_entries()}


def test_evaluate_prints_the_leaderboard_and_writes_the_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["evaluate", "--scenarios", "marques-steps-inverted/1V", "--seeds", "2"]
    run = [*args, "--out", str(tmp_path), "--jobs", "1", "--no-progress", "--no-figures"]
    assert main(run) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("| ") and "controller" not in ln]
    names = {ln.split("|")[1].strip() for ln in lines}
    assert {"marques-hinf", "lqr", "ppo-marques-inverted-v2", "sac-marques-inverted-v2"} <= names
    assert (tmp_path / "report.md").is_file() and (tmp_path / "results.csv").is_file()
    assert not (tmp_path / "figures").exists()
    assert main(["report", str(tmp_path)]) == 0  # draws the figures from the stored results
    assert "## Leaderboard" in capsys.readouterr().out
    assert (tmp_path / "figures" / "leaderboard.png").stat().st_size > 1000
    assert "](figures/leaderboard.png)" in (tmp_path / "report.md").read_text()


def test_evaluate_json_format_is_the_tidy_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["evaluate", "--scenarios", "rr-hold-disturbance", "--controllers", "computed-torque"]
    run = [*args, "--seeds", "1", "--out", str(tmp_path), "--format", "json", "--no-figures"]
    assert main(run) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {tuple(sorted(r)) for r in rows} == {
        ("controller", "joint", "metric", "scenario", "seed", "value")
    }
    sse = {r["joint"]: r["value"] for r in rows if r["metric"] == "steady_state_error"}
    assert sse[1] == pytest.approx(-2 / 300, rel=0.05)  # [CS223A]: M(q) Kp e = tau_dist


def test_scenarios_lists_every_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    from armbench.evaluate.spec.scenarios import SCENARIOS

    assert main(["scenarios", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == list(SCENARIOS)
    assert all(d["description"] and d["source"] for d in data)
    assert main(["scenarios"]) == 0
    assert "marques-steps-stable" in capsys.readouterr().out


def test_unknown_scenario_or_controller_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", "--scenarios", "khan-quintik", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'khan-quintik'" in err and "did you mean 'khan-quintic'" in err
    assert main(["evaluate", "--controllers", "lqq", "--out", str(tmp_path)]) == 2
    assert "unknown controller 'lqq'" in capsys.readouterr().err


def test_readme_test_command_is_what_ci_runs() -> None:
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, flags=re.S)
    test_cmd = next(b for b in blocks if b.rstrip().endswith("pytest"))
    assert test_cmd.strip() in ci
    assert any(b.rstrip().endswith("armbench evaluate") for b in blocks)


def test_design_json_reproduces_bhadra_lqr(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "lqr", "--arm", "bhadra", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    gain = np.asarray(data["gain"]["matrix"])
    assert gain.shape == (2, 6) and "deg" in data["gain"]["units"]
    # [Bhadra]'s Q = diag(1, 1, 1, 1, 0, 0), R = 1e-4 I: the integral gains are 1/sqrt(R) = 100
    np.testing.assert_allclose(np.diag(gain[:, :2]), [100.0, 100.0], rtol=1e-5)
    poles = np.asarray(data["closed_loop_poles"])
    assert poles.shape == (6, 2) and np.all(poles[:, 0] < 0)
    assert {m["channel"] for m in data["margins_at_plant_input"]} == {0, 1, "all"}
    assert data["loop"].startswith("continuous-time, the design's loop")


def test_design_and_evaluate_name_their_loop_and_agree_on_the_same_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """issue 12: the design's continuous loop (the documents' margins) and the evaluator's
    discrete loop differ (64.2 deg against 61.8 deg for LQR on bhadra); each is named, and asked
    for the evaluator's loop, ``design`` gives the ``bhadra-upright-linear`` numbers."""
    from armbench.evaluate.linear.analysis import linear_analysis
    from armbench.evaluate.run.controllers import resolve
    from armbench.evaluate.run.episodes import design_env
    from armbench.evaluate.spec.scenarios import get_scenario

    args = ["design", "lqr", "--arm", "bhadra", "--task", "bhadra-upright", "--json"]
    assert main(args) == 0
    ours = json.loads(capsys.readouterr().out)
    assert main([*args, "--loop", "evaluator"]) == 0
    theirs = json.loads(capsys.readouterr().out)
    sc = get_scenario("bhadra-upright-linear")
    env = design_env(sc.design_config(sc.cases[0]))
    lin = linear_analysis(resolve("lqr").build(env), env)
    assert theirs["loop"] == lin.loop and lin.loop.startswith("discrete-time at T = 0.01 s")
    pm = {m["channel"]: m["phase_margin_deg"] for m in theirs["margins_at_plant_input"]}
    assert pm["all"] == pytest.approx(lin.phase_margin_deg, rel=1e-9)
    for ch in lin.channels:
        assert pm[ch.channel] == pytest.approx(ch.phase_margin_deg, rel=1e-9)
    assert pm[0] == pytest.approx(61.8, abs=0.05)
    design_pm = {m["channel"]: m["phase_margin_deg"] for m in ours["margins_at_plant_input"]}
    assert design_pm[0] == pytest.approx(64.2, abs=0.05)  # the continuous loop: another loop
    # the report names the loop of its linear tables the same way, with each controller's T
    from armbench.evaluate import evaluate
    from armbench.evaluate.linear.closedloop import EVALUATOR_LOOP

    res = evaluate(
        scenarios=["bhadra-upright-linear"], controllers=["lqr"], out_dir=tmp_path, figures=False
    )
    loop = lin.loop.removeprefix("discrete-time at T = 0.01 s, ")
    assert loop == EVALUATOR_LOOP
    assert f"Loop: discrete-time at each controller's decision period T, {loop}" in res.report
    row = next(x for x in res.report.splitlines() if x.startswith("| lqr | "))
    assert row.split("|")[2].strip() == "0.01"


def test_design_lqg_and_loopshaping_fields(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["design", "lqg-ltr", "--arm", "bhadra", "--json"]) == 0
    lqg = json.loads(capsys.readouterr().out)
    target = np.asarray(lqg["target_poles"])
    assert np.sort(target[:, 0])[:2] == pytest.approx([-1 / np.sqrt(0.1)] * 2, abs=1e-3)
    assert (
        main(["design", "hinf-loopshaping", "--arm", "khan", "--json", "--plot", str(tmp_path)])
        == 0
    )
    ls = json.loads(capsys.readouterr().out)
    assert ls["gamma_min"] == pytest.approx(2.666, abs=1e-3)
    assert ls["epsilon_max"] == pytest.approx(1 / ls["gamma_min"])
    assert {Path(p).name for p in ls["figures"]} == {
        "singular_values.png",
        "nyquist.png",
        "bode.png",
        "step.png",
        "poles.png",
    }
    assert all(Path(p).stat().st_size > 1000 for p in ls["figures"])


def test_design_table_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "pd", "--arm", "cs223a-block"]) == 0
    out = capsys.readouterr().out
    assert "gain.kp: [11.0]" in out and "gain.kd: [4.0]" in out
    assert main(["design", "lqq", "--arm", "khan"]) == 2
    assert "did you mean 'lqr'" in capsys.readouterr().err
    assert main(["design", "lqr", "--arm", "kahn"]) == 2
    assert "did you mean 'khan'" in capsys.readouterr().err


def test_analyze_psm_keel_bhattacharyya_example_1(capsys: pytest.CaptureFixture[str]) -> None:
    # designs.md: rho = 0.158139031 at omega ~ 14.2717 rad/s
    ctrl = (
        "379,39383,192306,382993,383284,192175,38582/3,-328,-38048,-179760,-314330,-239911,-67626"
    )
    assert main(["analyze", "psm", "--plant", "1,-1/1,-1,-2", "--controller", ctrl, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rho"] == pytest.approx(0.158139031, rel=1e-8)
    assert data["omega"] == pytest.approx(14.2717, abs=1e-4)
    assert len(data["perturbation"]) == len(data["relative_perturbation"]) == 14


def test_analyze_psm_negative_leading_coefficient_and_errors(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # (-0.1 s + 2) + (s + 1)(s + 3) = s^2 + 3.9 s + 5: a stable loop
    assert main(["analyze", "psm", "--plant", "1/1,1", "--controller=-0.1,2/1,3"]) == 0
    assert "rho =" in capsys.readouterr().out
    assert main(["analyze", "psm", "--plant", "1,x/1,1", "--controller", "1/1"]) == 2
    assert "--plant numerator '1,x' is not a list of numbers" in capsys.readouterr().err
    assert main(["analyze", "psm", "--plant", "1/1,-1", "--controller", "0.5/1"]) == 2
    assert "unstable" in capsys.readouterr().err


def test_design_marques_mixsyn(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "hinf-mixsyn", "--arm", "marques", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert 1.0 < data["gamma"] < 5.0
    assert all(re < 0 for re, _ in data["closed_loop_poles"])


def test_documented_suite_sizes_match_the_registry() -> None:
    from armbench.evaluate.spec.scenarios import SCENARIOS, suite

    # the evaluation guide of the docs site (moved there from the README)
    text = " ".join((ROOT / "docs" / "guide" / "evaluation.md").read_text().split())
    quick, quick_seeds = suite("quick")
    standard, standard_seeds = suite("standard")
    robustness, _ = suite("robustness")
    assert f"`quick` ({len(quick)} cases, {quick_seeds} seeds" in text
    assert (
        f"every scenario: {len(SCENARIOS)} scenarios, {len(standard)} cases, {standard_seeds} seeds"
    ) in text
    assert f"held-out perturbations: {len(robustness)} cases" in text


def test_design_help_after_a_name_lists_its_design_options(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """issue 12 item 5: ``armbench design NAME --help`` shows NAME's typed options and defaults."""
    import dataclasses

    from armbench.baselines.registry import OPTIONS

    for name in ("lqr", "hinf-mixsyn"):
        with pytest.raises(SystemExit) as done:
            main(["design", name, "--help"])
        assert done.value.code == 0
        out = capsys.readouterr().out
        assert "--arm ARM" in out  # the command's own help first
        assert f"design options of {name} ({OPTIONS[name].__module__}." in out
        for f in dataclasses.fields(OPTIONS[name]):
            assert f"  {f.name} = {getattr(OPTIONS[name](), f.name)!r}" in out
    assert "servo LQR with integral action" not in out  # each name its own options
    from armbench.baselines.registry import MIXSYN_BANDWIDTH

    per_plant = ", ".join(f"{p} {v!r}" for p, v in MIXSYN_BANDWIDTH.items())
    assert f"per-plant defaults, registry.MIXSYN_BANDWIDTH: {per_plant}" in out
    with pytest.raises(SystemExit):
        main(["design", "pd", "--help"])
    assert "per-plant defaults, registry.DEFAULT_BANDWIDTH: bhadra 3.0, khan 10.0" in (
        capsys.readouterr().out
    )
    with pytest.raises(SystemExit):
        main(["design", "--help"])
    assert "design options of" not in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["design", "no-such-controller", "--help"])
    assert "'no-such-controller' has no typed design options" in capsys.readouterr().out


def test_warnings_lose_terminal_colours_when_stderr_is_not_a_terminal(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Gymnasium colours its deprecation messages; into a file or pipe they print plain."""
    from armbench.cli import _show_notice

    _show_notice("\x1b[33mWARN: out of date\x1b[0m", DeprecationWarning, "f.py", 1)
    err = capsys.readouterr().err
    assert err == "armbench: DeprecationWarning: WARN: out of date\n"


def test_the_recorded_command_is_the_call_s_own_words_quoted_for_a_shell(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """main(argv) records argv, not the process's sys.argv (pytest's here), and quotes a word
    with a space so that a shell gives the same words back."""
    import shlex

    words = ["evaluate", "--scenarios", "khan-quintic", "--controllers", "pd"]
    words += ["--seeds", "1", "--no-figures", "--no-progress", "--out", str(tmp_path / "a b")]
    assert main(words) == 0
    command = json.loads((tmp_path / "a b" / "run.json").read_text())["command"]
    assert command == "armbench evaluate --scenarios khan-quintic --controllers pd " + (
        f"--seeds 1 --no-figures --no-progress --out '{tmp_path / 'a b'}'"
    )
    assert shlex.split(command)[1:] == words
