"""``report.html``: one self-contained page that tells a person how a mission went.

Everything is inside the file: the pictures (``map.png``, ``heatmap.png`` and the
obstacle photos) as base64 ``data:`` URIs, the CSS inline, a Content-Security-Policy
that forbids every network fetch. Missing fields are left out (or shown as "n/a").

The page is the Jinja2 template ``templates/report.html`` (with ``report.css`` and
``report.js`` inlined) rendered with autoescaping: every value from ``report.json`` is
data and reaches the page HTML-escaped, in text and in attributes alike. This module
turns the report into the template's view (:func:`page_view`): plain values, already
formatted for display (numbers with their units, "n/a" for what is missing), and no
markup; the markup is all in the templates.

Stable class names and ids (tests and scripts may rely on them):

* ``.status-badge`` with ``.status-success`` / ``.status-failure`` /
  ``.status-cancelled`` / ``.status-unknown``; ``.mission-name``; ``.reason``
* ``.summary`` holding ``.stat`` cards, each with ``data-key`` (``sim_time_s``,
  ``wall_time_s``, ``distance_m``, ``obstacles``, ``checkpoints_visited``,
  ``checkpoints_skipped``, ``alarms``)
* ``img#map-image``, ``img#heatmap-image`` (``.report-image``)
* ``section#obstacles``: one ``div.obstacle[data-id]`` per obstacle, with
  ``img.obstacle-photo`` when it has a photo, or ``.no-photo`` when the file is missing
* ``section#checkpoints``: ``tr.skipped-checkpoint`` rows
* ``section#gas``: ``.gas-source``, ``.ir-leak``, ``tr.detector[data-id]``
* ``section#logs``: the warn and error ``log`` lines, ``li.log.warn`` / ``li.log.error``
* ``section#photos``: every photo (point targets too), ``div.photo-card[data-photo]`` with its
  ``img.target-photo``
* ``section#gas-readings``: every ``gas_check``, ``tr.gas-reading`` (``.above``)
* ``section#alarms``: ``tr.alarm[data-detector]``
* ``section#failures``: ``li.failure``
* ``section#timeline``: ``tr.event[data-type]`` rows, inside a ``<details>`` when long

A tiny inline script marks every ``<img>`` with ``data-loaded="yes"`` or ``"no"`` once the
page has loaded (so a headless browser's DOM dump shows whether pictures decoded).
"""

from __future__ import annotations

import base64
import functools
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jinja2

from eva_missions.report.canvas import RenderInfo
from eva_missions.report.heatmap import render_heatmap
from eva_missions.report.map_image import render_map
from eva_missions.report.model import (
    as_dict,
    as_float,
    as_list,
    as_point,
    detectors,
    ellipse_axes,
    load_map,
    obstacle_id,
    obstacle_point,
)

# Lists longer than this are collapsed in a <details>.
COLLAPSE_AFTER = 15
OBSTACLES_SHOWN = 12
STATUS_CLASSES = {
    "SUCCESS": "status-success",
    "FAILURE": "status-failure",
    "CANCELLED": "status-cancelled",
}
FAILURE_OUTCOMES = {"FAILURE", "FAILED", "ERROR"}
_IMAGE_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "image/png"),
    (b"\xff\xd8\xff", "image/jpeg"),
    (b"GIF87a", "image/gif"),
    (b"GIF89a", "image/gif"),
)

CSP = (
    "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
    "script-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"
)

View = dict[str, Any]
Facts = list[tuple[str, str]]


def _bytecode_cache() -> jinja2.BytecodeCache | None:
    """Jinja2's cache of compiled templates (its per-user private folder under the temp
    directory): compiling the four templates was half of writing a report, every run.
    None where that folder cannot be made safely (the report is then compiled fresh)."""
    try:
        return jinja2.FileSystemBytecodeCache()
    except (OSError, RuntimeError):
        return None


@functools.cache
def environment() -> jinja2.Environment:
    """The templates of ``eva_missions/report/templates``, autoescaped (every template,
    whatever its name), strict about undefined names."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("eva_missions.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        bytecode_cache=_bytecode_cache(),
    )
    env.globals.update(collapse_after=COLLAPSE_AFTER, csp=CSP)
    return env


def fmt_num(value: Any, unit: str = "", digits: int = 2) -> str:
    """A number with its unit, or "n/a" when the value is not a finite number."""
    number = as_float(value)
    if number is None:
        return "n/a"
    return f"{number:.{digits}f}{' ' + unit if unit else ''}"


def fmt_duration(value: Any) -> str:
    """Seconds as "83.2 s" with minutes beside them once over a minute."""
    seconds = as_float(value)
    if seconds is None:
        return "n/a"
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, rest = divmod(seconds, 60)
    return f"{seconds:.0f} s ({int(minutes)} min {rest:.0f} s)"


def fmt_point(value: Any) -> str:
    point = as_point(value)
    return "n/a" if point is None else f"({point[0]:.2f}, {point[1]:.2f})"


def data_uri(data: bytes) -> str | None:
    """A base64 ``data:`` URI for PNG/JPEG/GIF bytes; None for anything else."""
    for magic, mime in _IMAGE_MAGIC:
        if data.startswith(magic):
            return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"
    return None


def file_data_uri(directory: Path, relative: Any) -> str | None:
    """The image at ``directory/relative`` as a data URI; None when the name is not a
    string, leaves ``directory`` (a report must not pull other files into the page),
    is missing, or is not an image."""
    if not isinstance(relative, str) or not relative:
        return None
    root = directory.resolve()
    path = (root / relative).resolve()
    if not path.is_relative_to(root) or not path.is_file():
        return None
    try:
        return data_uri(path.read_bytes())
    except OSError:
        return None


def _css_token(value: Any) -> str:
    """A value reduced to a safe class-name fragment."""
    return re.sub(r"[^a-z0-9_-]+", "-", str(value).lower()).strip("-") or "none"


# --------------------------------------------------------------------------- the view


def _header(report: dict[str, Any]) -> View:
    status = str(report.get("status", "UNKNOWN"))
    reason = report.get("reason")
    return {
        "mission": str(report.get("mission", "unnamed")),
        "status": status,
        "badge": STATUS_CLASSES.get(status, "status-unknown"),
        "reason": None if reason in (None, "") else str(reason),
    }


def _card(key: str, label: str, value: str, sub: str = "", tone: str = "") -> View:
    """A ``.stat`` card of the summary (plain text; ``tone``: a CSS class or "")."""
    return {"key": key, "label": label, "value": value, "sub": sub, "tone": tone}


def _summary(report: dict[str, Any]) -> list[View]:
    world = as_dict(report.get("world"))
    checkpoints = as_dict(report.get("checkpoints"))
    n_obstacles = len(as_list(report.get("obstacles")))
    n_skipped = len(as_list(checkpoints.get("skipped")))
    n_visited = len(as_list(checkpoints.get("visited")))
    alarms = [as_dict(a) for a in _alarm_records(report)]
    confirmed = sum(str(a.get("outcome", "")).lower() == "confirmed" for a in alarms)
    cards = [
        _card("sim_time_s", "Sim time", fmt_duration(report.get("sim_time_s"))),
        _card("wall_time_s", "Wall time", fmt_duration(report.get("wall_time_s"))),
        _card("distance_m", "Distance", fmt_num(report.get("distance_m"), "m")),
        _card("obstacles", "Obstacles found", str(n_obstacles)),
    ]
    if checkpoints:
        cards.append(_card("checkpoints_visited", "Checkpoints visited", str(n_visited)))
    cards.append(
        _card(
            "checkpoints_skipped",
            "Checkpoints skipped",
            str(n_skipped),
            tone="attention" if n_skipped else "",
        )
    )
    if alarms:
        cards.append(
            _card(
                "alarms",
                "Alarms",
                str(len(alarms)),
                f"{confirmed} confirmed",
                "bad" if confirmed else "",
            )
        )
    handled = as_dict(report.get("handled"))
    n_handled = sum(int(v) for v in handled.values() if isinstance(v, int))
    if n_handled:
        text = ", ".join(
            f"{v} {k.replace('_', ' ')}" for k, v in handled.items() if isinstance(v, int) and v
        )
        cards.append(_card("handled", "Failures handled", str(n_handled), text, "attention"))
    logs = [as_dict(x) for x in as_list(report.get("logs"))]
    if logs:
        errors = sum(x.get("level") == "error" for x in logs)
        cards.append(
            _card(
                "logs",
                "Warnings and errors",
                str(len(logs)),
                f"{errors} errors",
                "bad" if errors else "attention",
            )
        )
    photos = as_list(report.get("photos"))
    if photos:
        cards.append(_card("photos", "Photos", str(len(photos))))
    if isinstance(world.get("world"), str):
        cards.append(
            _card(
                "world",
                "World",
                world["world"],
                f"final pose {fmt_point(report.get('final_pose'))}",
            )
        )
    return cards


def _image(info: RenderInfo | None) -> View | None:
    """A rendered picture as a data URI with its size; None when it was not drawn."""
    if info is None:
        return None
    uri = file_data_uri(info.image_path.parent, info.image_path.name)
    if uri is None:
        return None
    width, height = info.size
    return {"uri": uri, "width": width, "height": height, "px_per_m": f"{info.canvas.px_per_m:.0f}"}


def _failures(report: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(t, node, reason) of every failure in the events, plus the mission's own.

    A skill reports a failure twice (``skill_failure`` with reason and message, then
    ``skill_end`` with outcome FAILURE and the same reason): the end is listed only when
    no ``skill_failure`` of that node came since its start.
    """
    found: list[tuple[str, str, str]] = []
    reported: set[str] = set()
    for event in as_list(report.get("events")):
        event = as_dict(event)
        detail, kind = as_dict(event.get("detail")), event.get("type")
        node = str(event.get("node", ""))
        if kind == "skill_start":
            reported.discard(node)
        elif kind == "skill_failure":
            reported.add(node)
            reason = str(detail.get("reason") or "no reason given")
            found.append(
                (
                    fmt_num(event.get("t"), "s", 1),
                    node,
                    f"{reason}: {detail['message']}" if detail.get("message") else reason,
                )
            )
        elif (
            kind == "skill_end"
            and str(detail.get("outcome", "")).upper() in FAILURE_OUTCOMES
            and node not in reported
        ):
            found.append(
                (
                    fmt_num(event.get("t"), "s", 1),
                    node,
                    str(detail.get("reason") or "no reason given"),
                )
            )
    if report.get("status") == "FAILURE" and report.get("reason"):
        found.append(("end", "mission", str(report["reason"])))
    return found


def _logs(report: dict[str, Any]) -> list[View]:
    """The mission's warn and error ``log`` lines, for the summary (not only the timeline)."""
    return [
        {
            "level_class": _css_token(x.get("level")),
            "t": fmt_num(x.get("t"), "s", 1),
            "level": str(x.get("level")),
            "node": str(x.get("node")),
            "message": str(x.get("message")),
        }
        for x in (as_dict(x) for x in as_list(report.get("logs")))
    ]


def _photos(report: dict[str, Any], directory: Path) -> list[View]:
    """Every photo of the run (point targets and obstacles), with its target and time."""
    cards = []
    for photo in (as_dict(p) for p in as_list(report.get("photos"))):
        name = str(photo.get("photo"))
        target = as_point(photo.get("target"))
        where = fmt_point(target) + " m" if target else "n/a"
        facts: Facts = [
            ("target", where),
            ("taken", fmt_num(photo.get("t"), "s", 1)),
            ("node", str(photo.get("node"))),
            ("file", name),
        ]
        cards.append(
            {
                "name": name,
                "uri": file_data_uri(directory, photo.get("photo")),
                "where": where,
                "facts": facts,
            }
        )
    return cards


def _gas_readings(report: dict[str, Any]) -> View | None:
    """Every ``gas_check`` reading: where, mean, spread, samples, against its threshold."""
    readings = [as_dict(r) for r in as_list(report.get("gas_readings"))]
    if not readings:
        return None
    rows = []
    for r in readings:
        unit = str(r.get("unit") or "")
        rows.append(
            {
                "above": bool(r.get("above")),
                "t": fmt_num(r.get("t"), "s", 1),
                "node": str(r.get("node")),
                "at": fmt_point(r.get("at")),
                "mean": fmt_num(r.get("mean"), unit),
                "std": fmt_num(r.get("std")),
                "n": str(r.get("n")),
                "threshold": fmt_num(r.get("threshold"), unit),
            }
        )
    return {"rows": rows, "unit": str(readings[0].get("unit") or "not stated")}


def _obstacle(obstacle: dict[str, Any], index: int, directory: Path) -> View:
    point = obstacle_point(obstacle)
    photo = obstacle.get("photo")
    outline = as_list(obstacle.get("outline"))
    facts: Facts = [
        ("position", fmt_point(point) + " m" if point else "n/a"),
        ("size", fmt_num(obstacle.get("size"), "m")),
        ("outline", f"{len(outline)} points" if outline else "none"),
    ]
    if obstacle.get("scans") is not None:
        facts.append(("scans", str(obstacle["scans"])))
    if obstacle.get("confidence") is not None:
        facts.append(("confidence", fmt_num(obstacle["confidence"])))
    return {
        "id": obstacle_id(obstacle, index),
        "uri": file_data_uri(directory, photo),
        "photo": str(photo) if photo else None,
        "facts": facts,
    }


def _checkpoints(report: dict[str, Any]) -> View | None:
    checkpoints = as_dict(report.get("checkpoints"))
    if not checkpoints:
        return None
    skipped = [as_dict(s) for s in as_list(checkpoints.get("skipped"))]
    return {
        "visited": [fmt_point(p) for p in as_list(checkpoints.get("visited"))],
        "skipped": [
            {"point": fmt_point(s.get("point")), "reason": str(s.get("reason", ""))}
            for s in skipped
        ],
    }


def _estimate(estimate: dict[str, Any]) -> View | None:
    """A position estimate's centre and 2-sigma semi-axes, formatted; None without one."""
    x, y = as_float(estimate.get("x")), as_float(estimate.get("y"))
    if x is None or y is None:
        return None
    axes = ellipse_axes(estimate)
    return {
        "x": f"{x:.2f}",
        "y": f"{y:.2f}",
        "axes": None
        if axes is None
        else {"major": f"{axes[0]:.2f}", "minor": f"{axes[1]:.2f}", "angle": str(round(axes[2]))},
    }  # an int: never "-0"


def _gas(report: dict[str, Any], heat: RenderInfo | None) -> View | None:
    gas = as_dict(report.get("gas"))
    if not gas:
        return None
    gas_map = as_dict(gas.get("map"))
    source, ir_leak = as_dict(gas_map.get("source")), as_dict(gas.get("ir_leak"))
    facts: Facts = []
    for key, label, unit in (
        ("n_readings", "readings", ""),
        ("max_mean", "peak mean", ""),
        ("kernel_width", "kernel width", "m"),
        ("cell", "cell", "m"),
    ):
        if gas_map.get(key) is not None:
            value = gas_map[key]
            facts.append((label, str(value) if key == "n_readings" else fmt_num(value, unit)))
    return {
        "source": _estimate(source),
        "method": str(source["method"]) if source.get("method") else None,
        "ir_leak": _estimate(ir_leak),
        "ir_views": None if ir_leak.get("n") is None else str(ir_leak["n"]),
        "facts": facts,
        "detectors": [
            {"id": ident, "position": fmt_point(pos), "level": fmt_num(level, "", 1)}
            for ident, pos, level in detectors(report)
        ],
        "image": _image(heat),
    }


def _alarm_records(report: dict[str, Any]) -> list[Any]:
    """``alarms`` of a watch's record; an alarm response's report holds its one ``alarm``."""
    alarms = as_list(report.get("alarms"))
    return alarms or ([report["alarm"]] if isinstance(report.get("alarm"), dict) else [])


def _alarms(report: dict[str, Any]) -> list[View]:
    rows = []
    for alarm in (as_dict(a) for a in _alarm_records(report)):
        outcome = str(alarm.get("outcome", ""))
        rows.append(
            {
                "detector": str(alarm.get("detector", "")),
                "raised_at": fmt_num(alarm.get("raised_at"), "s", 1),
                "level": fmt_num(alarm.get("level"), "", 1),
                "outcome_class": _css_token(outcome),
                "outcome": outcome or "n/a",
                "measured": fmt_num(alarm.get("measured_level"), "", 1),
                "response": fmt_num(alarm.get("response_time_s"), "s", 1),
            }
        )
    return rows


def _detail_text(detail: Any) -> str:
    """An event's detail as ``key: value`` pairs (values as compact JSON)."""
    if not isinstance(detail, dict):
        return "" if detail is None else json.dumps(detail, default=str)
    return "; ".join(
        f"{k}: {v if isinstance(v, str) else json.dumps(v, default=str)}" for k, v in detail.items()
    )


def _events(report: dict[str, Any]) -> list[View]:
    rows = []
    for event in (as_dict(e) for e in as_list(report.get("events"))):
        kind = str(event.get("type", ""))
        detail = as_dict(event.get("detail"))
        tone = (
            "failure"
            if kind == "skill_failure" or str(detail.get("outcome", "")).upper() in FAILURE_OUTCOMES
            else "alarm"
            if kind == "alarm"
            else ""
        )
        rows.append(
            {
                "tone": tone,
                "type": kind,
                "t": fmt_num(event.get("t"), "", 1),
                "node": str(event.get("node", "")),
                "detail": _detail_text(event.get("detail")),
            }
        )
    return rows


def page_view(
    report: dict[str, Any],
    directory: Path,
    map_info: RenderInfo | None,
    heat_info: RenderInfo | None,
) -> View:
    """What ``templates/report.html`` shows of ``report``: display text, no markup."""
    obstacles = [
        _obstacle(as_dict(o), i, directory) for i, o in enumerate(as_list(report.get("obstacles")))
    ]
    return {
        "title": f"Mission report: {str(report.get('mission', 'unnamed'))}",
        "header": _header(report),
        "cards": _summary(report),
        "map": _image(map_info),
        "failures": [
            {"t": t, "node": node, "reason": reason} for t, node, reason in _failures(report)
        ],
        "logs": _logs(report),
        "photos": _photos(report, directory),
        "gas_readings": _gas_readings(report),
        "obstacles": obstacles[:OBSTACLES_SHOWN],
        "more_obstacles": obstacles[OBSTACLES_SHOWN:],
        "checkpoints": _checkpoints(report),
        "gas": _gas(report, heat_info),
        "alarms": _alarms(report),
        "events": _events(report),
    }


def render_html(
    report: dict[str, Any],
    directory: Path,
    map_info: RenderInfo | None,
    heat_info: RenderInfo | None,
) -> str:
    """The whole page for ``report`` (pictures read from their files in ``directory``)."""
    view = page_view(report, directory, map_info, heat_info)
    return environment().get_template("report.html").render(view)


def write_html_report(directory: Path, report: Mapping[str, Any]) -> Path:
    """Write ``report.html``, ``map.png`` and (with gas data) ``heatmap.png`` into
    ``directory``; return the path of ``report.html``.

    ``report`` is read as untyped data (a ``report.json`` from disk may hold anything).
    """
    report = dict(report)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    gridmap = load_map(report, directory)
    map_info = render_map(report, directory, gridmap)
    heat_info = render_heatmap(report, directory, gridmap)
    path = directory / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(render_html(report, directory, map_info, heat_info), encoding="utf-8")
    tmp.replace(path)
    return path
