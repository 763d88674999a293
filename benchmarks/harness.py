"""Every figure in docs/benchmarks.md from a script: run the benchmarks, keep their figures
as JSON, generate the doc's tables from that JSON, and check that the doc matches it.

A benchmark is a module ``benchmarks/<name>.py`` that defines, at top level:

* ``run(smoke: bool = False) -> dict``: measures and returns its figures, JSON-serialisable.
  ``smoke=True`` is a tiny case (seconds) that exercises the same code for CI.
* ``tables(figures: dict) -> dict[str, str]``: Markdown tables (or short paragraphs) by id,
  computed from those figures only.
* optionally ``summary(figures: dict) -> list[tuple[str, str, str]]``: rows of the summary
  table, ``(target, measured, met)``.
* optionally ``METHOD: str``: how the figures are formed ("one run", "median of 15", ...);
  it is printed under every generated block, so a one-off measurement says so.

``run_one`` writes ``<out>/<name>.json``: ``{"benchmark", "date", "machine", "load",
"smoke", "method", "wall_s", "figures"}``. The doc holds generated regions::

    <!-- bench:NAME/TABLE -->  ...  <!-- /bench -->
    <!-- bench:summary -->  ...  <!-- /bench -->
    <!-- v:NAME:dotted.path:FORMAT -->0.021<!-- /v -->   (one figure inside prose)

``render`` rewrites them from ``benchmarks/results/*.json``; ``check`` reports every region
whose text differs from what the JSON gives (the test suite runs it).
"""

from __future__ import annotations

import ast
import datetime as dt
import importlib
import json
import os
import platform
import re
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCH_DIR = ROOT / "benchmarks"
RESULTS = BENCH_DIR / "results"
DOC = ROOT / "docs" / "benchmarks.md"
NOT_BENCHMARKS = {"harness", "__main__", "__init__"}

BLOCK = re.compile(r"(<!-- bench:(?P<ref>[\w./-]+) -->\n)(?P<body>.*?)(<!-- /bench -->)", re.S)
VALUE = re.compile(
    r"(<!-- v:(?P<name>\w+):(?P<path>[\w.\-]+)(?::(?P<fmt>[^ ]*))? -->)"
    r"(?P<body>.*?)(<!-- /v -->)",
    re.S,
)


class BenchError(Exception):
    """A bad benchmark name, a missing result or a doc region that names nothing."""


def discover() -> list[str]:
    """Names of the modules in benchmarks/ that define ``run`` and ``tables`` (by their AST,
    so that discovery imports nothing)."""
    names = []
    for path in sorted(BENCH_DIR.glob("*.py")):
        if path.stem in NOT_BENCHMARKS:
            continue
        tree = ast.parse(path.read_text(), str(path))
        defs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        if {"run", "tables"} <= defs:
            names.append(path.stem)
    return names


def load(name: str) -> Any:
    """Import benchmark ``name``; a clear error if it is not one."""
    if name not in discover():
        raise BenchError(f"no benchmark {name!r} (known: {', '.join(discover())})")
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    return importlib.import_module(f"benchmarks.{name}")


def machine() -> str:
    """One line naming the machine: architecture, CPU model, cores, memory, Python."""
    model = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kib / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return (
        f"{platform.machine()} {model}, {os.cpu_count()} cores{mem}, "
        f"Python {platform.python_version()}"
    )


# The packages whose modules the processes of the tests and the benchmarks import.
PROJECT_PACKAGES = ("eva_missions", "eva_backend", "sim_backend", "skills", "eva_ros1", "eva_isar")


def compile_project() -> None:
    """Bytecode for the project's modules, as any first run leaves behind: where
    PYTHONDONTWRITEBYTECODE is set (this machine sets it) every process a benchmark
    starts would otherwise compile the sources again, and count that as start-up
    (tests/conftest.py runs it once before the suite, for the same reason)."""
    import compileall

    for package in PROJECT_PACKAGES:
        compileall.compile_dir(str(ROOT / package), quiet=1)


def run_one(name: str, smoke: bool, out: Path) -> Path:
    """Run benchmark ``name`` in this process and write ``out/<name>.json``."""
    module = load(name)
    compile_project()
    load_before = round(os.getloadavg()[0], 1)
    start = time.perf_counter()
    figures = module.run(smoke=smoke)
    record = {
        "benchmark": name,
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "load": [load_before, round(os.getloadavg()[0], 1)],
        "smoke": smoke,
        "method": getattr(module, "METHOD", "one run"),
        "wall_s": round(time.perf_counter() - start, 1),
        "figures": figures,
    }
    module.tables(figures)  # a result whose tables cannot be made is not written
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(record, indent=1, allow_nan=True) + "\n")
    return path


def read_results(results: Path = RESULTS) -> dict[str, dict[str, Any]]:
    """Every ``<name>.json`` in ``results`` by name."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(results.glob("*.json"))}


def provenance(record: dict[str, Any]) -> str:
    """The line under a generated block: where, when, how the figures were made."""
    load_avg = record.get("load", ["?", "?"])
    smoke = " SMOKE RUN, NOT A MEASUREMENT;" if record.get("smoke") else ""
    return (
        f"<sub>Generated from `benchmarks/results/{record['benchmark']}.json`"
        f" (`python -m benchmarks {record['benchmark']}`):{smoke} {record['method']};"
        f" {record['date']}; {record['machine']}; load average {load_avg[0]} at the start,"
        f" {load_avg[1]} at the end; {record['wall_s']} s.</sub>"
    )


def _tables_of(name: str, records: dict[str, dict[str, Any]], cache: dict[str, Any]) -> Any:
    if name not in records:
        raise BenchError(f"no result for benchmark {name!r}: run `python -m benchmarks {name}`")
    if name not in cache:
        cache[name] = load(name)
    return cache[name]


def block_text(ref: str, records: dict[str, dict[str, Any]], cache: dict[str, Any]) -> str:
    """The generated text of region ``ref`` (``NAME/TABLE`` or ``summary``)."""
    if ref == "summary":
        return summary_table(records, cache)
    name, _, table = ref.partition("/")
    module = _tables_of(name, records, cache)
    made = module.tables(records[name]["figures"])
    if table not in made:
        raise BenchError(f"benchmark {name!r} has no table {table!r} (has: {', '.join(made)})")
    return f"{made[table].rstrip()}\n\n{provenance(records[name])}\n"


def summary_table(records: dict[str, dict[str, Any]], cache: dict[str, Any]) -> str:
    """One table of every benchmark's ``summary`` rows, in discovery order."""
    lines = ["| target | measured | met | from |", "|---|---|---|---|"]
    for name in discover():
        if name not in records:
            continue
        module = _tables_of(name, records, cache)
        if not hasattr(module, "summary"):
            continue
        for target, measured, met in module.summary(records[name]["figures"]):
            date = records[name]["date"].split()[0]
            lines.append(f"| {target} | {measured} | {met} | `{name}`, {date} |")
    return "\n".join(lines) + "\n"


def lookup(figures: Any, path: str) -> Any:
    """``figures`` indexed by a dotted path (integers index lists)."""
    value = figures
    for part in path.split("."):
        try:
            value = value[int(part)] if isinstance(value, list) else value[part]
        except (KeyError, IndexError, ValueError, TypeError) as exc:
            raise BenchError(f"no figure {path!r} ({exc})") from None
    return value


def value_text(name: str, path: str, fmt: str | None, records: dict[str, dict[str, Any]]) -> str:
    if name not in records:
        raise BenchError(f"no result for benchmark {name!r}: run `python -m benchmarks {name}`")
    value = lookup(records[name]["figures"], path)
    return format(value, fmt) if fmt else str(value)


def render(text: str, records: dict[str, dict[str, Any]], skipped: list[str] | None = None) -> str:
    """``text`` with every generated region rewritten from ``records``.

    With ``skipped`` (a list), a region whose benchmark has no stored result is left as
    it is and its reference appended there (another engineer's benchmark not yet run
    here); without it, that raises :class:`BenchError`."""
    cache: dict[str, Any] = {}

    def block(m: re.Match) -> str:
        try:
            return m.group(1) + block_text(m["ref"], records, cache) + m.group(4)
        except BenchError:
            if skipped is None or m["ref"].partition("/")[0] in records:
                raise
            skipped.append(f"bench:{m['ref']}")
            return m.group(0)

    def value(m: re.Match) -> str:
        try:
            return m.group(1) + value_text(m["name"], m["path"], m["fmt"], records) + m.group(6)
        except BenchError:
            if skipped is None or m["name"] in records:
                raise
            skipped.append(f"v:{m['name']}:{m['path']}")
            return m.group(0)

    return VALUE.sub(value, BLOCK.sub(block, text))


def stale_regions(text: str, records: dict[str, dict[str, Any]]) -> list[str]:
    """The regions of ``text`` whose content differs from what ``records`` give, and
    those whose benchmark has no stored result (``... (no result)``)."""
    cache: dict[str, Any] = {}
    stale = []
    for m in BLOCK.finditer(text):
        name = m["ref"].partition("/")[0]
        if m["ref"] != "summary" and name not in records:
            stale.append(f"bench:{m['ref']} (no result)")
        elif m["body"] != block_text(m["ref"], records, cache):
            stale.append(f"bench:{m['ref']}")
    for m in VALUE.finditer(text):
        if m["name"] not in records:
            stale.append(f"v:{m['name']}:{m['path']} (no result)")
        elif m["body"] != value_text(m["name"], m["path"], m["fmt"], records):
            stale.append(f"v:{m['name']}:{m['path']}")
    return stale


def smoke_results(records: dict[str, dict[str, Any]]) -> list[str]:
    """Names whose stored result is a smoke run (never a figure for the doc)."""
    return [name for name, r in records.items() if r.get("smoke")]
