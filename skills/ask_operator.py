"""``ask_operator``: ask the onshore operator a question and wait for the answer.

The question goes to ``ctx.operator`` (published on ``eva/<robot>/mission/question``);
the operator answers with ``eva answer TEXT`` (or over Zenoh). Past ``timeout`` sim
seconds the ``default`` answer is taken. The answer is written to the blackboard
variable ``output`` (default ``answer``) so that a mission can branch on it.
"""

from __future__ import annotations

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.nodes.base import ensure_operator
from eva_missions.operator import OperatorChannel
from skills.base import Skill


def _word(value: object) -> str:
    """An answer as text; YAML 1.1 reads unquoted yes/no as booleans."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value).strip().lower()


class AskOperator(Skill):
    # The open question kept while suspended: (qid, when it was held, its deadline).
    _held: tuple[str, float, float] | None

    @staticmethod
    def check_args(args: dict[str, object]) -> tuple[str, str] | None:
        """At validation: ``(argument, problem)`` when the default is not one of the options.

        Called by the compiler with the literal arguments (the defaults for those not
        written); values holding ``$refs`` are checked when the node starts instead.
        """
        options, default = args.get("options"), args.get("default")
        if not isinstance(options, list) or isinstance(default, (list, dict)):
            return None
        words = [_word(o) for o in options]
        if not words:
            return "options", "'options' must name at least one answer"
        if _word(default) not in words:
            return "default", (
                f"default '{_word(default)}' is not one of the options ({', '.join(words)})"
            )
        return None

    def on_start(self) -> None:
        options = [_word(o) for o in self.args["options"]]
        default = _word(self.args["default"])
        if not options or default not in options:
            self.fail("invalid_argument", f"default '{default}' is not one of the options")
            return
        channel = ensure_operator(self.ctx)
        held = getattr(self, "_held", None)
        self._held = None
        if held is not None and channel.poll(held[0]) is None and held[0] in _open_ids(channel):
            # Started again after a suspension (a guard, a pause, teleop): the same question
            # stays open, its timeout not counting the time suspended.
            self.qid, self._deadline = held[0], held[2] + (self.ctx.now() - held[1])
            channel.poll(self.qid, self.ctx.now(), self._deadline)
            return
        self.qid = channel.ask(
            str(self.args["question"]),
            tuple(options),
            float(self.args["timeout"]),
            default,
            self.name,
        )
        self._deadline = self.started_at + float(self.args["timeout"])
        channel.poll(self.qid, self.ctx.now(), self._deadline)  # listened to from now on
        self.ctx.record(
            "operator_question",
            self.name,
            qid=self.qid,
            question=self.args["question"],
            options=options,
            default=default,
        )

    def on_tick(self) -> Status:
        channel = ensure_operator(self.ctx)
        answer = channel.poll(self.qid, self.ctx.now(), self._deadline)
        how = "operator"
        if answer is None and self.ctx.now() >= self._deadline - 1e-9:
            answer, how = _word(self.args["default"]), "timeout"
            channel.close(self.qid, answer, how)
        if answer is None:
            self.feedback(waiting_s=round(self.elapsed(), 1), qid=self.qid)
            return Status.RUNNING
        self.ctx.blackboard[str(self.args["output"] or "answer")] = answer
        self.ctx.record("operator_answer", self.name, qid=self.qid, answer=answer, how=how)
        return Status.SUCCESS

    def on_suspend(self) -> None:
        """The mission is suspended: keep the question open for when this node runs again."""
        if self.status == Status.RUNNING and getattr(self, "qid", None) is not None:
            self._held = (self.qid, self.ctx.now(), self._deadline)

    def on_halted(self) -> None:
        if getattr(self, "_held", None) is None:
            ensure_operator(self.ctx).close(self.qid, None, "cancelled")


def _open_ids(channel: OperatorChannel) -> set[str]:
    return {q.qid for q in channel.questions()}


AskOperator.manifest = Manifest(
    name="ask_operator",
    doc="Ask the operator a question (eva answer); take the default after a timeout.",
    args=(
        Arg("question", "str", doc="what to ask"),
        Arg("options", "list", ["yes", "no"], "the answers allowed"),
        Arg("timeout", "float", 120.0, "take the default after this long", "s", 0.0, 86400.0),
        Arg("default", "any", "no", "the answer taken on timeout (one of the options)"),
        Arg("output", "str", "answer", "blackboard variable for the answer"),
    ),
    outputs=("answer",),
    failure_reasons=("invalid_argument",),
    factory=AskOperator,
)
