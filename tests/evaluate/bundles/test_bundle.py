"""Submission bundles and ``armbench verify``: the round trip, tampering, the tolerance rule,
trust, the bounds on what a bundle may hold."""

from __future__ import annotations

import csv
import io
import json
import shutil
import zipfile
from pathlib import Path

import pytest

from armbench.cli import main
from armbench.evaluate.bundles.bundle import Bundle, make_bundle, open_bundle
from armbench.evaluate.bundles.bundlefiles import (
    BundleError,
    BundleTamperedError,
    unpack_zip,
    write_manifest,
)
from armbench.evaluate.bundles.verify import (
    EXACT_RULE,
    TOLERANCE_RULE,
    BundleTrustError,
    same,
    verify_bundle,
)
from armbench.evaluate.run.results import to_csv
from armbench.evaluate.run.storage import decode_value, rows_digest

AGENT = "sac-khan-tracking-v2"  # the agent of the shared bundle (conftest.py)


def _copy(bundle: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "copy"
    shutil.copytree(bundle, dest)
    return dest


def _unit_path(bundle: Path, controller: str) -> Path:
    meta = json.loads((bundle / "bundle.json").read_text())
    key = next(u["key"] for u in meta["units"] if u["controller"] == controller)
    return bundle / "units" / f"{key}.json"


def _refused(bundle: Path, path: str) -> None:
    with pytest.raises(BundleTamperedError, match="bundle refused") as info, open_bundle(bundle):
        pass
    assert info.value.path == path, str(info.value)


def test_bundle_holds_what_it_says(small_bundle: Path) -> None:
    meta = json.loads((small_bundle / "bundle.json").read_text())
    assert meta["seeds"] == [1000]
    assert {e["name"] for e in meta["entries"]} == {"lqr", "pd", "user_code.py:LQRWrapper", AGENT}
    agent = next(e for e in meta["entries"] if e["name"] == AGENT)
    assert (small_bundle / agent["entry"] / "weights.npz").is_file()
    code = next(e for e in meta["entries"] if e.get("code"))
    assert code["version"] == "test-1" and code["entry"].endswith("user_code.py:LQRWrapper")
    (scenario,) = meta["suite"]["scenarios"]
    assert scenario["name"] == "khan-quintic" and len(scenario["digest"]) == 64
    prov = meta["provenance"]
    assert {
        "numpy",
        "numba",
        "torch",
        "stable-baselines3",
        "gymnasium",
        "control",
        "slycot",
    } <= set(prov["packages"])
    assert prov["cpu_count"] >= 1 and prov["source_digest"] and prov["cpu_model"]
    manifest = json.loads((small_bundle / "manifest.json").read_text())
    on_disk = {p.relative_to(small_bundle).as_posix() for p in small_bundle.rglob("*")}
    assert set(manifest["files"]) == {p for p in on_disk if (small_bundle / p).is_file()} - {
        "manifest.json"
    }
    rows = list(csv.DictReader(io.StringIO((small_bundle / "decision_time.csv").read_text())))
    assert {r["controller"] for r in rows} == {e["name"] for e in meta["entries"]}
    assert not any(p.suffix in (".pkl", ".zip") for p in small_bundle.rglob("*"))


def test_round_trip_is_bit_identical(small_bundle: Path) -> None:
    verdict = verify_bundle(small_bundle, jobs=1, trust=True)
    assert verdict.verified, verdict.summary()
    assert verdict.rule == EXACT_RULE and not verdict.platform_differences
    assert len(verdict.units_checked) == verdict.units_total == 4


def test_cli_verifies_a_sample_of_the_zip(
    small_bundle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    archive = small_bundle.with_suffix(".zip")
    code = main(
        [
            "verify",
            str(archive),
            "--sample",
            "2",
            "--sample-seed",
            "3",
            "--jobs",
            "1",
            "--trust",
            "--json",
        ]
    )
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["verified"] and data["sample_seed"] == 3
    assert len(data["units_checked"]) == 2 and data["units_total"] == 4


def test_code_entry_needs_trust(small_bundle: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(BundleTrustError, match="--trust"):
        verify_bundle(small_bundle, jobs=1)
    assert main(["verify", str(small_bundle)]) == 2
    assert "pass --trust" in capsys.readouterr().err


def test_edited_result_is_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    lines = (b / "results.csv").read_text().splitlines()
    parts = lines[5].split(",")
    parts[-1] = "0.5"
    lines[5] = ",".join(parts)
    (b / "results.csv").write_text("\n".join(lines) + "\n")
    _refused(b, "results.csv")
    write_manifest(b)  # re-hashed: the rows no longer agree with the unit files
    _refused(b, "results.csv")


def test_swapped_agent_weights_are_refused(small_bundle: Path, tmp_path: Path) -> None:
    from armbench.agents import pretrained_dir

    b = _copy(small_bundle, tmp_path)
    weights = b / "entries" / AGENT / "weights.npz"
    shutil.copyfile(pretrained_dir() / "ppo-khan-tracking-v2" / "weights.npz", weights)
    _refused(b, f"entries/{AGENT}/weights.npz")


def test_edited_manifest_is_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    manifest = json.loads((b / "manifest.json").read_text())
    manifest["files"]["results.csv"] = "0" * 64
    (b / "manifest.json").write_text(json.dumps(manifest))
    _refused(b, "manifest.json")


def test_unit_moved_between_controllers_is_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    target = _unit_path(b, "pd")
    shutil.copyfile(_unit_path(b, "lqr"), target)
    rel = target.relative_to(b).as_posix()
    _refused(b, rel)
    write_manifest(b)  # re-hashed: its rows are lqr's, listed as pd's
    with pytest.raises(BundleTamperedError, match="moved between controllers"), open_bundle(b):
        pass


def test_changed_seed_list_is_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    meta = json.loads((b / "bundle.json").read_text())
    meta["seeds"] = [1001]
    (b / "bundle.json").write_text(json.dumps(meta))
    _refused(b, "bundle.json")
    write_manifest(b)  # re-hashed: the units hold other seeds
    with pytest.raises(BundleTamperedError, match="seeds"), open_bundle(b):
        pass


def test_added_file_and_symlink_are_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    (b / "extra.txt").write_text("x")
    _refused(b, "extra.txt")
    (b / "extra.txt").unlink()
    (b / "figures" / "link.png").symlink_to("/etc/passwd")
    with pytest.raises(BundleTamperedError, match="symbolic link"), open_bundle(b):
        pass


@pytest.mark.parametrize("name", ["../evil.txt", "/abs.txt", "a/../../b.txt", "c:\\x.txt"])
def test_zip_slip_is_refused(tmp_path: Path, name: str) -> None:
    archive = tmp_path / "evil.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr(name, "x")
    (tmp_path / "out").mkdir()
    with pytest.raises(BundleTamperedError, match="leaves the bundle"):
        unpack_zip(archive, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


def test_not_a_bundle(tmp_path: Path) -> None:
    with (
        pytest.raises(BundleError, match=r"no manifest\.json: not an armbench bundle"),
        open_bundle(tmp_path),
    ):
        pass
    with pytest.raises(FileNotFoundError, match="armbench submit"), open_bundle(tmp_path / "no"):
        pass


def test_other_version_is_compared_under_the_tolerance_rule(
    small_bundle: Path, tmp_path: Path
) -> None:
    b = _copy(small_bundle, tmp_path)
    meta = json.loads((b / "bundle.json").read_text())
    meta["provenance"]["armbench_version"] = "0.0.1-other"
    (b / "bundle.json").write_text(json.dumps(meta))
    # lqr's cost nudged within the tolerance, pd's beyond it (unit file and table, re-hashed)
    for controller, factor in (("lqr", 1 + 1e-9), ("pd", 1.01)):
        path = _unit_path(b, controller)
        doc = json.loads(path.read_text())
        row = next(r for r in doc["rows"] if r["metric"] == "cost")
        row["value"] *= factor
        doc["rows_sha256"] = rows_digest(
            [{**r, "value": decode_value(r["value"])} for r in doc["rows"]]
        )
        path.write_text(json.dumps(doc))
    units = {
        u["key"]: json.loads((b / "units" / f"{u['key']}.json").read_text()) for u in meta["units"]
    }
    rows = Bundle(b, meta, units).rows()  # results.csv rebuilt from the edited units
    (b / "results.csv").write_text(to_csv(rows))
    write_manifest(b)
    verdict = verify_bundle(b, jobs=1, trust=True)
    assert verdict.rule == TOLERANCE_RULE
    assert any("armbench_version" in d for d in verdict.platform_differences)
    assert not verdict.verified
    (bad,) = verdict.mismatches
    assert (bad.controller, bad.metric) == ("pd", "cost")
    assert bad.difference == pytest.approx(abs(bad.stored) * 0.01 / 1.01, rel=1e-6)
    assert "TOLERANCE" not in verdict.summary() and "pd on khan-quintic" in verdict.summary()


def test_tolerance_rule() -> None:
    assert same("cost", 1.0, 1.0 + 5e-7, exact=False, period_s=0.01)
    assert not same("cost", 1.0, 1.0 + 5e-7, exact=True, period_s=0.01)
    assert not same("success", 1.0, 0.0, exact=False, period_s=0.01)
    assert same("settling_time_s", 1.0, 1.015, exact=False, period_s=0.01)
    assert not same("settling_time_s", 1.0, 1.03, exact=False, period_s=0.01)
    assert same("cost", float("nan"), float("nan"), exact=True, period_s=0.01)
    assert not same("cost", float("inf"), 1e300, exact=False, period_s=0.01)


def test_submit_refuses_a_non_empty_folder(tmp_path: Path) -> None:
    (tmp_path / "x").write_text("x")
    with pytest.raises(BundleError, match="not an empty folder"):
        make_bundle(tmp_path, controllers=["lqr"], scenarios=["khan-quintic"], seeds=1)


def test_entry_outside_the_bundle_is_refused(small_bundle: Path, tmp_path: Path) -> None:
    b = _copy(small_bundle, tmp_path)
    meta = json.loads((b / "bundle.json").read_text())
    agent = next(e for e in meta["entries"] if e["name"] == AGENT)
    agent["entry"] = "entries/../../elsewhere"
    (b / "bundle.json").write_text(json.dumps(meta))
    write_manifest(b)
    with pytest.raises(BundleTamperedError, match="leaves the bundle"), open_bundle(b):
        pass


def test_a_forged_result_with_every_checksum_redone_fails_re_execution(
    small_bundle: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The checksums only catch tampering early: the verdict rests on re-execution."""
    b = _copy(small_bundle, tmp_path)
    meta = json.loads((b / "bundle.json").read_text())
    path = _unit_path(b, "lqr")
    doc = json.loads(path.read_text())
    row = next(r for r in doc["rows"] if r["metric"] == "score")
    row["value"] *= 0.5  # a better score for lqr
    doc["rows_sha256"] = rows_digest(
        [{**r, "value": decode_value(r["value"])} for r in doc["rows"]]
    )
    path.write_text(json.dumps(doc))
    units = {
        u["key"]: json.loads((b / "units" / f"{u['key']}.json").read_text()) for u in meta["units"]
    }
    (b / "results.csv").write_text(to_csv(Bundle(b, meta, units).rows()))
    write_manifest(b)
    with open_bundle(b):  # every check of the files passes
        pass
    assert main(["verify", str(b), "--trust", "--jobs", "1"]) == 1
    out = capsys.readouterr().out
    assert "NOT verified: 1 value(s) differ" in out and "rule: bit-identical" in out
    assert "lqr on khan-quintic, seed 1000, score: stored" in out


@pytest.mark.parametrize(("option", "value"), [("sample", 0), ("jobs", 0)])
def test_verify_options_are_checked(small_bundle: Path, option: str, value: int) -> None:
    with pytest.raises(ValueError, match=f"--{option} must be an integer >= 1"):
        verify_bundle(small_bundle, **{option: value})  # type: ignore[arg-type]


def test_cli_submit_from_a_finished_results_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from armbench.evaluate import evaluate

    out = tmp_path / "out"
    evaluate(scenarios=["khan-quintic"], controllers=["lqr"], seeds=1, out_dir=out, jobs=1)
    args = ["--controllers", "lqr", "--scenarios", "khan-quintic", "--seeds", "1"]
    code = main(
        [
            "submit",
            *args,
            "--results",
            str(out),
            "--out",
            str(tmp_path / "b"),
            "--jobs",
            "1",
            "--no-progress",
            "--no-traces",
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0 and "1 units" in printed and "armbench verify" in printed
    with open_bundle(tmp_path / "b") as bundle:
        assert bundle.meta["command"].startswith("armbench ")
        assert bundle.meta["seeds"] == [1000] and bundle.meta["selection"]["suite"] is None
        (unit,) = bundle.units.values()
        assert unit["trace"] is None


def test_a_zip_of_the_bundle_folder_opens(small_bundle: Path, tmp_path: Path) -> None:
    archive = tmp_path / "folder.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for path in sorted(small_bundle.rglob("*")):
            if path.is_file():
                zf.write(path, f"b/{path.relative_to(small_bundle).as_posix()}")
    with open_bundle(archive) as bundle:
        assert len(bundle.units) == 4


SHIPPED_BUNDLE = Path(__file__).resolve().parents[3] / "docs" / "shipped-bundle.zip"


def test_the_committed_shipped_bundle_is_current_and_whole() -> None:
    """``docs/shipped-bundle.zip`` (``scripts/make_shipped_bundle.py``; the docs' leaderboard)
    passes every check of this armbench's schema and holds every shipped controller on every
    case of the standard suite it applies to, at the suite's seeds: a new controller or
    scenario, or a new bundle schema, fails here until the bundle is made again."""
    from armbench.evaluate.api import plan
    from armbench.evaluate.run.controllers import resolve, shipped_controllers
    from armbench.evaluate.spec.scenarios import suite

    cases, n_seeds = suite("standard")
    names = shipped_controllers()
    units = plan(cases, [resolve(n) for n in names], range(1000, 1000 + n_seeds), explicit=True)
    with open_bundle(SHIPPED_BUNDLE) as bundle:
        assert bundle.meta["suite"]["name"] == "standard"
        assert bundle.seeds == list(range(1000, 1000 + n_seeds))
        assert sorted(e["name"] for e in bundle.meta["entries"]) == sorted(names)
        listed = {(u["controller"], u["scenario"]) for u in bundle.meta["units"]}
        assert listed == {(u.controller.name, u.label) for u in units}
        assert all(u["status"] == "ok" for u in bundle.meta["units"])
        # a reshipped agent (new weights, same name) fails here too: its identity is its files'
        for entry in bundle.meta["entries"]:
            if entry["kind"] == "agent":
                assert entry["digest"] == resolve(entry["name"]).digest, (
                    f"{entry['name']} was reshipped since the bundle was made: run "
                    "scripts/make_shipped_bundle.py"
                )


def test_a_code_entry_of_several_files_travels_with_its_package(tmp_path: Path) -> None:
    """A controller whose module imports its package's other modules (relatively and
    absolutely) is bundled with the whole package, keeping its layout; a fresh process
    verifies the bundle bit for bit after the original package is gone."""
    import subprocess
    import sys
    import textwrap

    pkg = tmp_path / "src" / "mylab"
    (pkg / "control").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "control" / "__init__.py").write_text("")
    (pkg / "gains.py").write_text("PREFILTER_RAD_S = 4.0\n")
    (pkg / "control" / "design.py").write_text(
        textwrap.dedent(
            """
            from armbench.baselines import make

            from ..gains import PREFILTER_RAD_S
            from mylab import gains

            version = "lab-1"


            def make_lqr(env):
                assert gains.PREFILTER_RAD_S == PREFILTER_RAD_S
                return make("lqr", env, prefilter_rad_s=PREFILTER_RAD_S)
            """
        )
    )
    entry = f"mine={pkg / 'control' / 'design.py'}:make_lqr"
    bundle = tmp_path / "bundle"
    made = make_bundle(bundle, controllers=[entry], scenarios=["khan-quintic"], seeds=1, jobs=1)
    assert made.units == 1
    copied = sorted(p.relative_to(bundle).as_posix() for p in (bundle / "entries").rglob("*.py"))
    assert copied == [
        "entries/mine/mylab/__init__.py",
        "entries/mine/mylab/control/__init__.py",
        "entries/mine/mylab/control/design.py",
        "entries/mine/mylab/gains.py",
    ]
    shutil.rmtree(tmp_path / "src")  # only the bundle's copy is left
    run = subprocess.run(
        [sys.executable, "-m", "armbench", "verify", str(bundle), "--trust", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    verdict = json.loads(run.stdout)
    assert verdict["verified"] and verdict["rule"] == EXACT_RULE
