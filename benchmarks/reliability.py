"""The fault table of docs/reliability.md: each fault of tests/faults/scenarios.py,
injected into real processes over real Zenoh, measured once (wall seconds)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

METHOD = "one run of each fault scenario (tests/faults/scenarios.py), wall time"

ROWS: list[tuple[str, str, str]] = [
    (
        "executive_killed",
        "SIGKILL of `eva run` mid-drive (`eva sim --speed 1`)",
        "the backend's dead-man cancels the goal and stops the robot; `eva run --resume` finishes",
    ),
    (
        "backend_hung",
        "SIGSTOP of the simulator mid-drive, SIGCONT 2.5 s later",
        "mission ends `backend_lost`; after SIGCONT no stale goal moves the robot",
    ),
    (
        "link_stalled",
        "TCP proxy between executive and backend stops forwarding",
        "mission ends `backend_lost`; the backend's dead-man stops the robot",
    ),
    (
        "link_cut",
        "TCP proxy closes every connection and refuses new ones",
        "mission ends `backend_lost`; the backend's dead-man stops the robot",
    ),
    (
        "link_cut_and_restored",
        "the same cut, restored after 2 s, `--reconnect-s 8`",
        "the robot stops, the goal is resent when the link is back, the mission succeeds",
    ),
    (
        "link_delayed",
        "50 ms added to every chunk each way (`--speed 2`)",
        "the mission succeeds; no false `backend_lost`",
    ),
    (
        "report_folder_unwritable",
        "`--report` under a plain file",
        "one-line error, exit 2, before anything moves",
    ),
    (
        "journal_write_fails",
        "`eva run` under RLIMIT_FSIZE of 900 bytes: the journal write fails mid-route",
        "mission ends `journal_write_failed`, robot stopped, whole lines kept",
    ),
]


def run(smoke: bool = False) -> dict[str, Any]:
    from faults import scenarios

    names = ["report_folder_unwritable"] if smoke else [name for name, _, _ in ROWS]
    out: dict[str, Any] = {}
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                measured = scenarios.SCENARIOS[name](Path(tmp))
            except Exception as exc:  # noqa: BLE001 - a scenario that breaks is a figure too
                measured = {"error": f"{type(exc).__name__}: {exc}"[:200]}
        out[name] = {k: v for k, v in measured.items() if k != "stderr"}
    return out


def _s(value: Any) -> str:
    return "-" if value is None else f"{value:.2f} s"


def _detail(name: str, m: dict[str, Any]) -> tuple[str, str]:
    detect = _s(m.get("detect_s"))
    stop = _s(m.get("stop_s"))
    extra = []
    for key, label in (
        ("moved_while_orphaned_m", "moved after the kill"),
        ("moved_after_wake_m", "moved after SIGCONT"),
        ("final_error_m", "final error"),
        ("moved_m", "moved"),
    ):
        if m.get(key) is not None:
            extra.append(f"{label} {m[key]:.3f} m")
    for key in ("status", "reason"):
        if m.get(key):
            extra.append(str(m[key]))
    if "exit" in m:
        extra.append(f"exit {m['exit']}")
    return f"detected {detect}, stopped {stop}", "; ".join(extra)


def tables(figures: dict[str, Any]) -> dict[str, str]:
    lines = [
        "| fault | injected by | expected | measured | outcome | events lost |",
        "|---|---|---|---|---|---|",
    ]
    for name, how, expected in ROWS:
        m = figures.get(name)
        if m is None:
            continue
        if "error" in m:
            lines.append(
                f"| {name.replace('_', ' ')} | {how} | {expected} | scenario failed: "
                f"{m['error']} | | |"
            )
            continue
        timing, outcome = _detail(name, m)
        lost = m.get("lost_events", 0)
        lines.append(
            f"| {name.replace('_', ' ')} | {how} | {expected} | {timing} | {outcome} | {lost} |"
        )
    return {"table": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    rows = []
    killed = figures.get("executive_killed", {}).get("stop_s")
    if killed is not None:
        rows.append(
            (
                "executive killed: robot stopped within 1 s",
                f"{killed:.2f} s",
                "yes" if killed <= 1.0 else "no",
            )
        )
    worst = max(
        (figures.get(n, {}).get("detect_s") or 0.0)
        for n in ("backend_hung", "link_stalled", "link_cut")
    )
    if worst:
        rows.append(
            (
                "backend hung or link stalled: noticed within 1.5 s",
                f"{worst:.2f} s worst",
                "yes" if worst <= 1.5 else "no",
            )
        )
    lost = sum(m.get("lost_events", 0) for m in figures.values())
    rows.append(("journal events lost across every fault", str(lost), "yes" if lost == 0 else "no"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true")
    print(json.dumps(run(parser.parse_args().smoke), indent=2))


if __name__ == "__main__":
    main()
