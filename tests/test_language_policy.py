"""on_failure policies and the operator channel."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.language.errors import MissionError
from eva_missions.nodes.base import ensure_operator
from eva_missions.operator import OperatorChannel


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


def _runner(tmp_path: Path, policy: str) -> Runner:
    return Runner(
        compile_text(
            tmp_path,
            f"""
mission: p
root:
  sequence:
    - fake_action: {{result: failure}}
      on_failure: {policy}
    - set: {{after: true}}
""",
        )
    )


def test_retry_then_skip(tmp_path: Path) -> None:
    r = _runner(tmp_path, "{retry: 2, then: skip}")
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["fake_action.starts"] == 3
    assert len(r.events("retry")) == 2 and r.events("skipped")


def test_abort(tmp_path: Path) -> None:
    r = _runner(tmp_path, "abort")
    assert r.run() == Status.FAILURE
    assert "after" not in r.ctx.blackboard


@pytest.mark.parametrize(
    "answer, expected, starts",
    [
        ("skip", Status.SUCCESS, 1),
        ("abort", Status.FAILURE, 1),
    ],
)
def test_ask_operator_answers(tmp_path: Path, answer: str, expected: Status, starts: int) -> None:
    r = _runner(tmp_path, "{then: ask_operator, question: 'skip it?', timeout: 60}")
    r.tick(3)
    channel = ensure_operator(r.ctx)
    [question] = channel.questions()
    assert question.question == "skip it?" and question.node.startswith("on_failure(")
    channel.answer(None, answer)
    assert r.run() == expected
    assert r.ctx.blackboard["fake_action.starts"] == starts


def test_ask_operator_retry_answer_reruns_the_node(tmp_path: Path) -> None:
    r = _runner(tmp_path, "{then: ask_operator, timeout: 60}")
    r.tick(2)
    ensure_operator(r.ctx).answer(None, "retry")
    r.tick(2)
    assert r.ctx.blackboard["fake_action.starts"] == 2
    assert len(ensure_operator(r.ctx).questions()) == 1  # failed again: asked again
    # the operator's retry counts as one (report.json's handled.retries comes from these)
    assert [e["detail"]["by"] for e in r.events("retry")] == ["operator"]


def test_ask_operator_timeout_takes_default(tmp_path: Path) -> None:
    r = _runner(tmp_path, "{then: ask_operator, timeout: 2, default: skip}")
    assert r.run() == Status.SUCCESS
    assert r.events("operator_answer")[0]["detail"]["how"] == "timeout"
    assert r.backend.time == pytest.approx(2.1)  # asked at 0.1


def test_operator_channel_rejects_bad_answers() -> None:
    channel = OperatorChannel()
    with pytest.raises(KeyError):
        channel.answer(None, "skip")
    qid = channel.ask("go?", ("retry", "skip", "abort"), 10, "abort", "n")
    with pytest.raises(ValueError):
        channel.answer(qid, "maybe")
    assert channel.poll(qid) is None
    channel.answer(qid, "SKIP")
    assert channel.poll(qid) == "skip" and channel.questions() == []


def test_bad_policy_is_a_validation_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="must be one of skip, abort, ask_operator"):
        _runner(tmp_path, "{retry: 1, then: pray}")


def test_a_misspelt_modifier_is_named_with_the_one_meant(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(
            tmp_path, "mission: p\nroot:\n  fake_action: {result: failure}\n  on_failur: skip\n"
        )
    (d,) = info.value.diagnostics
    assert (d.line, d.col) == (4, 3)
    assert d.message.startswith("unknown modifier 'on_failur'; did you mean 'on_failure'?")


def test_a_policy_among_the_skills_arguments_is_told_where_it_goes(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(
            tmp_path, "mission: p\nroot:\n  fake_action: {result: failure, on_failure: skip}\n"
        )
    (d,) = info.value.diagnostics
    assert "'on_failure' is a modifier: it goes beside 'fake_action'" in d.message
