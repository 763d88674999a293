"""Executive overhead per tick beyond the tree's own tick (target: at most 0.2 ms).

A compiled mission of ``--leaves`` leaves that stay RUNNING (a parallel of ``running``
leaves, so every tick visits every node) is ticked by the Executive against an
in-memory backend; the time of ``Executive.tick()`` minus that of the bare
``tree.tick()`` on the same tree, medians over many ticks, is the executive's own cost
(status-change recording, path sampling, progress). ``--json`` prints the figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from eva_missions.context import MissionContext  # noqa: E402
from eva_missions.executive import Executive  # noqa: E402
from eva_missions.language.compiler import compile_mission  # noqa: E402
from eva_missions.nodes.testing import FakeBackend  # noqa: E402


class Backend(FakeBackend):
    pose = (0.0, 0.0, 0.0)


def mission_text(leaves: int) -> str:
    lines = ["mission: overhead", "root:", "  parallel:", "    policy: all", "    children:"]
    lines += ["      - running: {}"] * leaves
    return "\n".join(lines) + "\n"


def measure(leaves: int, ticks: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "overhead.yaml"
        path.write_text(mission_text(leaves))
        compiled = compile_mission(path)
    backend = Backend()
    executive = Executive(compiled, backend, MissionContext(backend))  # type: ignore[arg-type]
    executive.setup()
    executive.begin()
    bare, full = [], []
    for _ in range(ticks):
        backend.advance(0.1)
        start = time.perf_counter()
        executive.tree.tick()
        bare.append(time.perf_counter() - start)
        backend.advance(0.1)
        start = time.perf_counter()
        executive.tick()
        full.append(time.perf_counter() - start)
    tree_ms = statistics.median(bare) * 1e3
    exec_ms = statistics.median(full) * 1e3
    return {
        "leaves": leaves,
        "tree_tick_ms": round(tree_ms, 4),
        "executive_tick_ms": round(exec_ms, 4),
        "overhead_ms": round(exec_ms - tree_ms, 4),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaves", type=int, default=1000)
    parser.add_argument("--ticks", type=int, default=300)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures = measure(args.leaves, args.ticks)
    print(
        json.dumps(figures)
        if args.json
        else f"{figures['leaves']} running leaves: tree tick {figures['tree_tick_ms']} ms, "
        f"executive tick {figures['executive_tick_ms']} ms, overhead {figures['overhead_ms']} ms"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
