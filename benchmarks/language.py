"""Mission language benchmarks.

1. Compile time of a generated 1000-node mission (target <= 50 ms), YAML load included,
   median of several runs.
2. Tick time of a compiled 1000-leaf tree against a hand-built py_trees tree of the same
   shape with stock leaves (``py_trees.behaviours.Success``), as a ratio measured in one
   run, interleaved (target <= 1.2). Both trees are a sequence of 50 sequences of 20
   ``succeed`` leaves (the language's own leaf class vs py_trees' stock Success), so every
   leaf is ticked on every tick.

Usage: ``python benchmarks/language.py [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import py_trees

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from eva_missions.context import MissionContext  # noqa: E402
from eva_missions.language.compiler import compile_mission  # noqa: E402

GROUPS, LEAVES = 50, 20  # 50 x 20 = 1000 leaves


def mission_text(groups: int = GROUPS, leaves: int = LEAVES) -> str:
    """A mission of ``groups`` sequences of ``leaves`` leaves (about 1000 nodes)."""
    lines = ["mission: bench", "root:", "  sequence:"]
    for _ in range(groups):
        lines.append("    - sequence:")
        lines += ["        - succeed: {}"] * leaves
    return "\n".join(lines) + "\n"


def stock_tree(groups: int = GROUPS, leaves: int = LEAVES) -> py_trees.behaviour.Behaviour:
    root = py_trees.composites.Sequence("sequence", memory=True)
    for g in range(groups):
        group = py_trees.composites.Sequence(f"sequence_{g}", memory=True)
        group.add_children([py_trees.behaviours.Success(f"s{g}_{i}") for i in range(leaves)])
        root.add_child(group)
    return root


def bench_compile(path: Path, runs: int = 15) -> tuple[float, int]:
    times = []
    nodes = 0
    for _ in range(runs):
        start = time.perf_counter()
        compiled = compile_mission(path)
        times.append(time.perf_counter() - start)
        nodes = sum(1 for _ in compiled.root.iterate())
    return statistics.median(times) * 1000, nodes


def bench_compile_without_yaml(path: Path, runs: int = 15) -> float:
    """The compiler's own share: the marked YAML tree is loaded once and reused."""
    from eva_missions.language import compiler as module

    doc = module.load_yaml(path)
    original = module.load_yaml
    module.load_yaml = lambda _path, **_: doc  # type: ignore[assignment]
    try:
        times = []
        for _ in range(runs):
            start = time.perf_counter()
            compile_mission(path)
            times.append(time.perf_counter() - start)
    finally:
        module.load_yaml = original
    return statistics.median(times) * 1000


def _tick_all(root: py_trees.behaviour.Behaviour, ticks: int) -> float:
    start = time.perf_counter()
    for _ in range(ticks):
        root.tick_once()
    return (time.perf_counter() - start) / ticks * 1000


def bench_ticks(
    path: Path, rounds: int = 7, ticks: int = 20, groups: int = GROUPS
) -> dict[str, float]:
    compiled = compile_mission(path).root
    ctx = MissionContext()
    for node in compiled.iterate():
        node.setup(context=ctx)
    stock = stock_tree(groups)
    ours, theirs = [], []
    for _ in range(rounds):  # interleaved, so both see the same machine state
        ours.append(_tick_all(compiled, ticks))
        theirs.append(_tick_all(stock, ticks))
    ours_ms, stock_ms = statistics.median(ours), statistics.median(theirs)
    return {"compiled_tick_ms": ours_ms, "stock_tick_ms": stock_ms, "ratio": ours_ms / stock_ms}


METHOD = "compile: median of 15 compiles, repeated 3 times; tick: medians of 7 interleaved rounds"
COMPILE_TARGET_MS, RATIO_TARGET = 50.0, 1.2


def run(smoke: bool = False) -> dict[str, Any]:
    """Compile (median of ``runs`` compiles, ``repeats`` times) and tick figures."""
    groups, runs, repeats = (5, 3, 1) if smoke else (GROUPS, 15, 3)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(mission_text(groups))
        compiles = [bench_compile(path, runs) for _ in range(repeats)]
        compiler_only_ms = bench_compile_without_yaml(path, runs)
        ticks = bench_ticks(path, rounds=3 if smoke else 7, groups=groups)
    times = sorted(c[0] for c in compiles)
    return {
        "compile_ms": round(statistics.median(times), 2),
        "compile_ms_repeats": [round(t, 2) for t in times],
        "compile_without_yaml_ms": round(compiler_only_ms, 2),
        "compile_nodes": compiles[0][1],
        "tick_tree": [groups, LEAVES],
        "compile_runs": runs,
        "compile_target_ms": COMPILE_TARGET_MS,
        **{k: round(v, 4) for k, v in ticks.items()},
        "ratio_target": RATIO_TARGET,
    }


def tables(figures: dict[str, Any]) -> dict[str, str]:
    f = figures
    reps = f["compile_ms_repeats"]
    lines = [
        "| figure | value | target |",
        "|---|---|---|",
        f"| compile a generated {f['compile_nodes']}-node mission, YAML loading included | "
        f"{f['compile_ms']:.1f} ms (median of {f['compile_runs']}, {len(reps)} repeats: "
        f"{reps[0]:.1f}-{reps[-1]:.1f}) | <= {f['compile_target_ms']:g} ms |",
        f"| the same, the compiler's own share (YAML parsed once) | "
        f"{f['compile_without_yaml_ms']:.1f} ms | |",
        f"| tick, compiled tree vs hand-built py_trees tree of the same shape "
        f"({f['tick_tree'][0]} x {f['tick_tree'][1]} `succeed`) | {f['compiled_tick_ms']:.1f} vs "
        f"{f['stock_tick_ms']:.1f} ms: ratio {f['ratio']:.2f} | <= {f['ratio_target']:g} |",
    ]
    return {"language": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    f = figures
    return [
        (
            f"compile a 1000-node mission <= {f['compile_target_ms']:g} ms (4)",
            f"{f['compile_ms']:.1f} ms ({f['compile_without_yaml_ms']:.1f} ms of it after "
            "YAML parsing)",
            "yes" if f["compile_ms"] <= f["compile_target_ms"] else "no",
        ),
        (
            f"tick ratio compiled / stock py_trees <= {f['ratio_target']:g} (4)",
            f"{f['ratio']:.2f}",
            "yes" if f["ratio"] <= f["ratio_target"] else "no",
        ),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a tiny case")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    results = run(args.smoke)
    print(tables(results)["language"])
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
