"""``docs/skills.md`` from the manifests (``eva skills --markdown``), so it cannot drift."""

from __future__ import annotations

from eva_missions.manifest import Arg, Manifest
from eva_missions.registry import default_registry

INTRO = """# Skills

The leaves of every mission. Each skill is one file in `skills/`, a py_trees behaviour
on the base classes of `skills/base.py`, with a manifest (below) that the validator,
`eva skills` and `eva schema` use. This page is generated from the manifests:
`eva skills --markdown > docs/skills.md` (a test checks that it is up to date).

## The contract every skill keeps

- **Never blocks a tick.** An action skill sends its backend goal on the first tick,
  polls the goal's state in the backend snapshot on later ticks and reads the result
  when it arrives (hooks `make_goal`, `on_wait_for_result`, `on_success`, `on_aborted`,
  `on_cancelled`, `on_timeout`, as in Nav2's BT action nodes).
- **Halted, it stops the robot.** When a higher branch takes over, on pause, cancel,
  teleop takeover or a guard, the skill cancels its backend goal at once; the backend
  zeroes the command on its next step and the executive confirms the robot stands
  still within 0.5 s of sim time (`robot_stopped` event).
- **Started again, it continues.** Progress that makes sense to keep lives on the
  blackboard (`follow_route` keeps `<node>.progress`, so a route resumes at the
  checkpoint it was chasing, also after `eva run --resume`).
- **Failures are named.** `self.fail(reason)` writes the reason to the report's events
  (`skill_failure`) and to the blackboard (`last_failure`, and `<node>.reason` for the
  report and the tools), so a mission can branch on it: `check: "last_failure.reason ==
  'unreachable'"`. Every skill may also fail `backend_lost` (the backend's
  liveliness went, or it stopped answering), `unsupported` (the robot lacks what the
  skill needs: the message names it, e.g. a camera topic that never appeared) and
  `backend_error` (the backend refused the request; the message says why).
- **Feedback is visible.** What a skill reports (checkpoint, distance remaining,
  samples taken) shows in the progress line, `eva status` and `eva monitor`.
- **A `target`** is an obstacle record (`{id, x, y, size, ...}`) or a point `[x, y]`.

## The skills
"""


EVA_DISTRIBUTION = "eva-missions"


def skill_markdown(manifest: Manifest) -> str:
    lines = [f"### `{manifest.name}`", "", manifest.doc, ""]
    if manifest.args:
        lines += [
            "| argument | type | default | unit | range | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for arg in manifest.args:
            default = "required" if arg.required else f"`{arg.default!r}`"
            cells = (f"`{arg.name}`", arg.type, default, arg.unit or "", _range(arg), arg.doc)
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    if manifest.outputs:
        lines.append("Outputs: " + ", ".join(f"`{o}`" for o in manifest.outputs) + ".")
    if manifest.failure_reasons:
        lines.append(
            "Failure reasons: " + ", ".join(f"`{r}`" for r in manifest.failure_reasons) + "."
        )
    return "\n".join(lines).rstrip() + "\n"


def skills_markdown() -> str:
    """Every installed skill; a plugin's skill says which package it comes from."""
    registry = default_registry()
    parts = []
    for name in sorted(registry.skills):
        text = skill_markdown(registry.skills[name])
        origin = registry.origins.get(name, "")
        if origin and not origin.startswith(EVA_DISTRIBUTION + " "):
            package, _, version = origin.partition(" ")
            note = f"\n\nFrom the plugin package `{package}` {version}.\n\n"
            text = text.replace("\n\n", note, 1)
        parts.append(text)
    return INTRO + "\n" + "\n".join(parts)


def _range(arg: Arg) -> str:
    if arg.choices:
        return " \\| ".join(arg.choices)
    if arg.min is None and arg.max is None:
        return ""
    low = "" if arg.min is None else f"{arg.min:g}"
    high = "" if arg.max is None else f"{arg.max:g}"
    return f"{low} .. {high}"
