"""``eva report DIR``: re-render a report directory's pictures and page from its JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from eva_missions.report.html import write_html_report

EXIT_OK, EXIT_BAD_INPUT = 0, 2


def report_command(directory: Path) -> int:
    """Re-render ``report.html``, ``map.png`` and ``heatmap.png`` from
    ``directory/report.json``; print the page's path.

    Returns 0 on success, 2 (after one line on stderr) when the directory or its
    ``report.json`` is missing, unreadable, not valid JSON, not a JSON object, or the
    outputs cannot be written.
    """
    directory = Path(directory)
    source = directory / "report.json"
    if not directory.is_dir():
        return _fail(f"{directory}: no such report directory")
    if not source.is_file():
        return _fail(f"{source}: no report.json in this directory")
    try:
        report = json.loads(source.read_text(encoding="utf-8"))
    except OSError as exc:
        return _fail(f"{source}: cannot read ({exc.strerror})")
    except UnicodeDecodeError:
        return _fail(f"{source}: not UTF-8 text")
    except json.JSONDecodeError as exc:
        return _fail(f"{source}: not valid JSON (line {exc.lineno}: {exc.msg})")
    if not isinstance(report, dict):
        return _fail(f"{source}: a report must be a JSON object")
    try:
        page = write_html_report(directory, report)
    except OSError as exc:
        return _fail(f"{directory}: cannot write the report ({exc.strerror or exc})")
    print(page)
    return EXIT_OK


def _fail(message: str) -> int:
    print(f"eva report: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT
