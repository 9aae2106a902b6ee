"""Issue 3/6, finding 1: a crafted agent file must not score, let alone top the leaderboard.

The attack: the shipped ``ppo-khan-tracking-v2`` with ``u_max = [1e300, 1e300]`` and a
re-hashed manifest. Every action then overflows float32 to ``inf``; ``env.step`` rejects such
an action, but the compiled episode loop simulated it and scored the unit 0.0 (perfect).
Two defences, each tested on its own: the loader refuses absurd scales, and the compiled loop
raises on a non-finite action as ``env.step`` does (the oracle: the step-by-step loop,
``simulate(..., compiled=False)``).

Fuzzing: ``FUZZ_EXAMPLES`` examples per property by default, ``FUZZ_EXAMPLES_SLOW`` under the
``slow`` marker; every example runs under a ``EXAMPLE_TIMEOUT_S`` alarm (a hang is a failure).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armbench.agents import AgentFileError, load, pretrained_dir
from armbench.agents.artifact import read_verified, sha256
from armbench.agents.policy import LearnedPolicy, policy_from_file
from armbench.evaluate.run.episodes import Episodes, design_env, simulate
from armbench.evaluate.spec.scenarios import get_scenario

SHIPPED = "ppo-khan-tracking-v2"  # rate agent, 16 inputs, u_max (200, 200)
FUZZ_EXAMPLES = 15
FUZZ_EXAMPLES_SLOW = 300
EXAMPLE_TIMEOUT_S = 60
SEEDS = (3, 4)
STEPS = 25  # a short episode: the fuzzing is about the first actions


@contextlib.contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    """Fail an example that runs longer than ``seconds`` (SIGALRM, main thread only)."""

    def expired(signum: int, frame: Any) -> None:
        raise TimeoutError(f"example ran longer than {seconds} s (a hang)")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def copy_agent(tmp_path: Path) -> Path:
    dst = tmp_path / SHIPPED
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(pretrained_dir() / SHIPPED, dst)
    return dst


def write_meta(agent: Path, meta: Any) -> None:
    (agent / "agent.json").write_text(json.dumps(meta))
    manifest = {f: sha256(agent / f) for f in ("agent.json", "weights.npz")}
    (agent / "manifest.json").write_text(json.dumps(manifest))


def quintic_case() -> tuple[Any, Any, Any]:
    sc = get_scenario("khan-quintic")
    case = sc.cases[0]
    return sc, case, sc.config(case).replace(max_episode_steps=STEPS)


def run(policy: LearnedPolicy, compiled: bool) -> Episodes | ValueError:
    """The episodes, or the ValueError the loop raised on a non-finite action."""
    _, case, cfg = quintic_case()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # predict's float32 overflow
        try:
            return simulate(policy, cfg, SEEDS, case.delay_steps, compiled=compiled)
        except ValueError as e:
            if "not finite" not in str(e):
                raise
            return e


def crafted_policy(**fields: Any) -> LearnedPolicy:
    """The shipped agent with ``fields`` changed, past the loader (the compiled loop's test)."""
    meta, layers = read_verified(pretrained_dir() / SHIPPED)
    meta = {**meta, **fields}
    sc, case, _ = quintic_case()
    return policy_from_file(meta, layers).for_env(design_env(sc.design_config(case)))


def test_the_loader_refuses_the_crafted_u_max(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    meta = json.loads((agent / "agent.json").read_text())
    meta["u_max"] = [1e300, 1e300]
    write_meta(agent, meta)
    with pytest.raises(AgentFileError, match=r"'u_max' entries must be finite and between"):
        load(agent)


def test_the_compiled_loop_raises_on_the_crafted_agent_as_env_step_does() -> None:
    policy = crafted_policy(u_max=[1e300, 1e300])
    fast, step = run(policy, compiled=True), run(policy, compiled=False)
    assert isinstance(fast, ValueError), "the compiled loop scored a non-finite action"
    assert "row 0 at step 0 is not finite" in str(fast)
    assert isinstance(step, ValueError)  # env.step: "action of environment 0 is not finite"


def test_a_crafted_agent_is_an_error_unit_not_a_score() -> None:
    from armbench.evaluate.run.episodes import run_case

    sc, case, _ = quintic_case()
    policy = crafted_policy(u_max=[1e300, 1e300])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(ValueError, match="is not finite"):
            run_case(policy, sc, case, SEEDS)


def same(a: Episodes | ValueError, b: Episodes | ValueError) -> None:
    if isinstance(a, ValueError) or isinstance(b, ValueError):
        assert isinstance(a, ValueError) and isinstance(b, ValueError), (a, b)
        return
    assert a.steps == b.steps
    np.testing.assert_array_equal(a.cost, b.cost)  # bit-identical by construction
    for ta, tb in zip(a.trajectories, b.trajectories, strict=True):
        assert ta.diverged == tb.diverged
        np.testing.assert_array_equal(ta.u, tb.u)
        assert np.all(np.isfinite(ta.u))


scales = st.one_of(
    st.floats(min_value=1e-300, max_value=1e300),
    st.sampled_from([1e38, 3.5e38, 1e300, 1.7e308, 1e-300]),
)


@st.composite
def adversarial_fields(draw: st.DrawFn) -> dict[str, Any]:
    meta, _ = read_verified(pretrained_dir() / SHIPPED)
    norm = dict(meta["obs_normalization"])
    fields: dict[str, Any] = {}
    if draw(st.booleans()):
        fields["u_max"] = [draw(scales), draw(scales)]
    if draw(st.booleans()):
        norm["clip"] = draw(scales)
        norm["epsilon"] = draw(st.sampled_from([1e-300, 1e-8, 1.0]))
        norm["var"] = [draw(st.sampled_from([0.0, 1.0, 1e300]))] * len(norm["var"])
        fields["obs_normalization"] = norm
    if draw(st.booleans()):
        fields["rate_step"] = [draw(st.floats(1e-6, 1e6)), draw(st.floats(1e-6, 1e6))]
    return fields


def _fuzz_compiled_loop(fields: dict[str, Any]) -> None:
    with time_limit(EXAMPLE_TIMEOUT_S):
        policy = crafted_policy(**fields)
        same(run(policy, compiled=True), run(policy, compiled=False))


FUZZ = settings(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@settings(FUZZ, max_examples=FUZZ_EXAMPLES)
@given(adversarial_fields())
def test_fuzz_the_compiled_loop_agrees_with_the_step_by_step_loop(fields: dict[str, Any]) -> None:
    _fuzz_compiled_loop(fields)


@pytest.mark.slow
@settings(FUZZ, max_examples=FUZZ_EXAMPLES_SLOW)
@given(adversarial_fields())
def test_fuzz_the_compiled_loop_many(fields: dict[str, Any]) -> None:
    _fuzz_compiled_loop(fields)


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)
FIELDS = (
    "u_max",
    "rate_step",
    "squash",
    "action_repeat",
    "action_mode",
    "task",
    "obs_names",
    "format_version",
    "layers",
    "obs_normalization",
    "obs_normalization.mean",
    "obs_normalization.var",
    "obs_normalization.clip",
    "obs_normalization.epsilon",
)


@st.composite
def field_edits(draw: st.DrawFn) -> tuple[str, Any]:
    key = draw(st.sampled_from(FIELDS))
    value = draw(
        json_values
        | st.lists(scales, min_size=2, max_size=2)
        | st.lists(st.floats(), min_size=16, max_size=16)
        | scales
    )
    return key, value


def _fuzz_loader(tmp_path: Path, edit: tuple[str, Any]) -> None:
    key, value = edit
    agent = copy_agent(tmp_path)
    meta = json.loads((agent / "agent.json").read_text())
    if key.startswith("obs_normalization."):
        meta["obs_normalization"][key.split(".", 1)[1]] = value
    else:
        meta[key] = value
    write_meta(agent, meta)
    with time_limit(EXAMPLE_TIMEOUT_S):
        try:
            policy = load(agent)
        except AgentFileError:
            return  # refused with the file's own error: fine
        sc, case, cfg = quintic_case()
        policy.for_env(design_env(sc.design_config(case)))
        episodes = simulate(policy, cfg, SEEDS, case.delay_steps)  # must not raise
        for t in episodes.trajectories:
            assert np.all(np.isfinite(t.u))


@settings(FUZZ, max_examples=FUZZ_EXAMPLES * 2)
@given(edit=field_edits())
def test_fuzz_an_agent_file_loads_and_runs_or_is_refused(
    tmp_path: Path, edit: tuple[str, Any]
) -> None:
    _fuzz_loader(tmp_path, edit)


@pytest.mark.slow
@settings(FUZZ, max_examples=FUZZ_EXAMPLES_SLOW)
@given(edit=field_edits())
def test_fuzz_agent_files_many(tmp_path: Path, edit: tuple[str, Any]) -> None:
    _fuzz_loader(tmp_path, edit)


def _devzero(agent: Path, name: str) -> None:
    (agent / name).unlink()
    (agent / name).symlink_to("/dev/zero")


def _fifo(agent: Path, name: str) -> None:
    (agent / name).unlink()
    os.mkfifo(agent / name)


def _outside(agent: Path, name: str) -> None:
    outside = agent.parent / f"outside-{name}"
    shutil.copy(agent / name, outside)
    (agent / name).unlink()
    (agent / name).symlink_to(outside)


def _directory(agent: Path, name: str) -> None:
    (agent / name).unlink()
    (agent / name).mkdir()


def _dangling(agent: Path, name: str) -> None:
    (agent / name).unlink()
    (agent / name).symlink_to(agent / "nowhere")


FILE_KINDS = {
    "devzero": (_devzero, "is a symlink to /dev/zero, outside the agent directory"),
    "fifo": (_fifo, "not a regular file"),
    "outside": (_outside, "outside the agent directory"),
    "directory": (_directory, "not a regular file"),
    "dangling": (_dangling, "is missing"),
}


@pytest.mark.parametrize("name", ["manifest.json", "agent.json", "weights.npz"])
@pytest.mark.parametrize("kind", sorted(FILE_KINDS))
def test_agent_files_that_are_not_regular_files_inside_the_folder(
    tmp_path: Path, name: str, kind: str
) -> None:
    # before: a symlink to /dev/zero read until MemoryError; a FIFO hung
    agent = copy_agent(tmp_path)
    make, match = FILE_KINDS[kind]
    make(agent, name)
    with time_limit(10), pytest.raises(AgentFileError, match=match):
        load(agent)


def test_a_symlink_within_the_agent_folder_is_followed(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    (agent / "weights.npz").rename(agent / "weights-v1.npz")
    (agent / "weights.npz").symlink_to(agent / "weights-v1.npz")
    load(agent)
