"""Backend process start-up: from ``Popen`` to the liveliness token, for the simulator.

Starts ``python -m sim_backend`` (lockstep, vg12) N times on a free loopback endpoint
while a zenoh client that retries its connection every 10 ms watches
``eva/eva/backend/alive``; the figure is the wall time from the start of the child to
the token. A backend declares its token only when it can answer requests (imports, the
world, the simulation and the session are all done), so this is time to "ready". Also
the import cost of the protocol module alone, and whether importing it loads py_trees
or the compiler (it must not).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

METHOD = "median and worst of N cold starts of the simulator process"
TARGET_S = 0.5


def _fast_retry_session(endpoint: str) -> Any:
    import zenoh

    from eva_missions.transport.session import session_config

    config = session_config(connect=[endpoint])
    config.insert_json5(
        "connect/retry",
        json.dumps({"period_init_ms": 10, "period_max_ms": 10, "period_increase_factor": 1.0}),
    )
    return zenoh.open(config)


def time_to_alive(timeout_s: float = 30.0) -> float:
    from eva_missions.transport.liveliness import LivelinessWatch
    from eva_missions.transport.session import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    with _fast_retry_session(endpoint) as session:
        watch = LivelinessWatch(session, "eva/eva/backend/alive")
        started = time.monotonic()
        child = subprocess.Popen(
            [sys.executable, "-m", "sim_backend", "--listen", endpoint, "--speed", "max"],
            cwd=ROOT,
            stderr=subprocess.DEVNULL,
        )
        try:
            if not watch.wait_alive(timeout_s):
                raise RuntimeError(f"the simulator was not alive within {timeout_s} s")
            return time.monotonic() - started
        finally:
            watch.close()
            child.terminate()
            child.wait(10)


def protocol_import() -> dict[str, Any]:
    code = (
        "import sys, time; t = time.perf_counter(); import eva_missions.protocol; "
        "d = time.perf_counter() - t; "
        "print(d, 'py_trees' in sys.modules, 'eva_missions.language.compiler' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return {
        "import_ms": round(float(out[0]) * 1000, 1),
        "loads_py_trees": out[1] == "True",
        "loads_compiler": out[2] == "True",
    }


def run(smoke: bool = False) -> dict[str, Any]:
    n = 2 if smoke else 15
    times = sorted(time_to_alive() for _ in range(n))
    return {
        "starts": n,
        "alive_median_s": round(statistics.median(times), 3),
        "alive_max_s": round(times[-1], 3),
        "target_s": TARGET_S,
        "protocol": protocol_import(),
    }


def tables(figures: dict[str, Any]) -> dict[str, str]:
    p = figures["protocol"]
    return {
        "startup": "\n".join(
            [
                "| figure | value |",
                "|---|---|",
                f"| simulator process, start to alive, median of {figures['starts']} | "
                f"{figures['alive_median_s']:.3f} s |",
                f"| worst start | {figures['alive_max_s']:.3f} s |",
                f"| `import eva_missions.protocol` | {p['import_ms']:.1f} ms |",
                f"| ... loads py_trees / the compiler | {p['loads_py_trees']} / "
                f"{p['loads_compiler']} |",
            ]
        ),
    }


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    met = figures["alive_median_s"] <= TARGET_S
    return [
        (
            f"simulator backend alive within {TARGET_S} s of its start",
            f"{figures['alive_median_s']:.3f} s median",
            "yes" if met else "no",
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true")
    args = parser.parse_args()
    print(json.dumps(run(args.smoke), indent=2))


if __name__ == "__main__":
    main()
