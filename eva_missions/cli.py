"""The ``eva`` command.

Exit status: 0 success, 1 mission failure, 2 bad input, 130 interrupted. Every error is
one line naming the file, line or argument at fault; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import yaml

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    """Bad command-line input; the message is the one line to print."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def parse_param(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` with VALUE parsed as YAML (``goal=[1.0,-2.3,0]``)."""
    name, sep, raw = text.partition("=")
    if not sep or not name.isidentifier():
        raise UsageError(f"--param '{text}': expected NAME=VALUE")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        raise UsageError(f"--param {name}: value '{raw}' is not valid YAML") from None
    return name, value


def build_parser() -> argparse.ArgumentParser:
    from eva_missions.remote import DEFAULT_CONTROL_ENDPOINT, add_remote_arguments
    from sim_backend.main import add_sim_arguments, parse_speed

    parser = _Parser(
        prog="eva", description="Eva Missions: mission executive for inspection robots."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a mission (on the embedded simulator unless --connect)")
    run.add_argument("mission", help="mission YAML file")
    run.add_argument("--world", default=None, help="world file for the embedded simulator")
    run.add_argument("--report", default="report", help="report directory (default: ./report)")
    run.add_argument("--connect", default=None, help="zenoh endpoint of a running backend")
    run.add_argument("--robot", default="eva", help="robot name")
    run.add_argument(
        "--speed", type=parse_speed, default=None, help="real-time factor or 'max' (default)"
    )
    run.add_argument("--seed", type=int, default=0, help="random seed of the embedded simulator")
    run.add_argument("--param", action="append", default=[], help="NAME=VALUE (YAML), repeatable")
    run.add_argument("--tick", type=float, default=0.1, help="tick period in sim seconds")
    run.add_argument(
        "--max-time", type=float, default=None, help="fail after this many sim seconds"
    )
    run.add_argument(
        "--control",
        default=DEFAULT_CONTROL_ENDPOINT,
        help="endpoint on which `eva pause|resume|cancel|status|answer|goto` reach this run",
    )

    sim = sub.add_parser("sim", help="run the simulator backend alone")
    add_sim_arguments(sim)

    validate = sub.add_parser("validate", help="check mission files without running them")
    validate.add_argument("files", nargs="+")

    show = sub.add_parser("show", help="print the compiled tree")
    show.add_argument("file")

    sub.add_parser("skills", help="list the skills and their arguments")

    report = sub.add_parser(
        "report", help="re-render report.html and the pictures from DIR/report.json"
    )
    report.add_argument("dir")

    for name, text in (
        ("pause", "pause the running mission in place"),
        ("resume", "resume a paused mission"),
        ("cancel", "cancel the running mission"),
        ("status", "print the running mission's status"),
        ("answer", "answer the operator question a mission asks"),
        ("goto", "send a goal to a running mission (gas survey)"),
    ):
        remote = sub.add_parser(name, help=text)
        if name == "answer":
            remote.add_argument("text", help="the answer, e.g. retry, skip, abort")
            remote.add_argument(
                "--qid", default=None, help="question id (default: the oldest open one)"
            )
        if name == "goto":
            remote.add_argument("x", type=float)
            remote.add_argument("y", type=float)
            remote.add_argument("yaw", type=float, nargs="?", default=None)
        add_remote_arguments(remote)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return _dispatch(args)
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("eva: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        from eva_missions.runner import run_command

        params = dict(parse_param(p) for p in args.param)
        return run_command(args, params)
    if args.command == "sim":
        from sim_backend.main import run

        return run(args)
    if args.command == "validate":
        return _validate(args.files)
    if args.command == "show":
        return _show(args.file)
    if args.command == "skills":
        return _skills()
    if args.command == "report":
        from pathlib import Path

        from eva_missions.report.commands import report_command

        return report_command(Path(args.dir))
    from eva_missions.remote import REMOTE_COMMANDS, remote_command

    if args.command in REMOTE_COMMANDS:
        return remote_command(args)
    raise UsageError(f"eva: unknown command '{args.command}'")


def _validate(files: list[str]) -> int:
    from eva_missions.language.compiler import compile_mission
    from eva_missions.language.errors import MissionError

    status = EXIT_OK
    for file in files:
        try:
            compile_mission(file)
        except MissionError as exc:
            print(str(exc), file=sys.stderr)
            status = EXIT_BAD_INPUT
        else:
            print(f"{file}: ok")
    return status


def _show(file: str) -> int:
    import py_trees

    from eva_missions.language.compiler import compile_mission
    from eva_missions.language.errors import MissionError

    try:
        compiled = compile_mission(file)
    except MissionError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    print(py_trees.display.unicode_tree(compiled.root))
    return EXIT_OK


def _skills() -> int:
    from eva_missions.manifest import skill_registry

    for name, manifest in sorted(skill_registry().items()):
        print(f"{name}: {manifest.doc}")
        for arg in manifest.args:
            default = "required" if arg.required else f"default {arg.default!r}"
            unit = f" [{arg.unit}]" if arg.unit else ""
            print(f"    {arg.name}: {arg.type}{unit}, {default}. {arg.doc}")
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
