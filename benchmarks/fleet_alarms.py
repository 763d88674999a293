"""Mounted detectors at scale: 1000 detectors reporting at 1 Hz through one router, and
the alarm latency of the watcher (target: p99 at most 200 ms on these two cores).

Three processes on loopback: a zenoh router (the role ``eva router`` plays between
machines), a publisher that is the platform's detector network (1000 detectors, one
sample each per second, spread evenly: 1000 messages a second, each stamped with its
wall-clock send time), and the watcher (this process): a client of the router that does
what ``eva watch`` does with detector samples: the subscriber callback only enqueues,
and a loop that ticks every 0.1 s (``--tick`` at real time) drains the queue into the
alarm debouncers (``DetectorWatch``, threshold 20, the default 5 s hold). Each second
some detectors step from about 5 to about 30 and stay there; an alarm's latency is from
the send time of the sample that completed its hold to the watcher raising it. The
tick's wait is part of the latency, as it is in ``eva watch``.
"""

from __future__ import annotations

import argparse
import json
import queue
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from eva_missions import protocol  # noqa: E402
from eva_missions.alarms import DetectorWatch, triggers_of  # noqa: E402
from eva_missions.transport.session import free_loopback_endpoint, open_session  # noqa: E402

METHOD = "one run: every alarm of the run"
TARGET_P99_MS = 200.0
TICK_S = 0.1
THRESHOLD = 20.0

ROUTER = """
import signal, sys, time
sys.path.insert(0, {root!r})
from eva_missions.transport.session import open_session
session = open_session(listen=[{endpoint!r}], mode="router")
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
print("ready", flush=True)
try:
    while True:
        time.sleep(1)
finally:
    session.close()
"""

PUBLISHER = """
import json, math, random, sys, time
sys.path.insert(0, {root!r})
from eva_missions import protocol
from eva_missions.transport.session import open_session
count, duration, rising = {count}, {duration}, {rising}
random.seed(7)
session = open_session(connect=[{endpoint!r}], mode="client")
pubs = [session.declare_publisher(f"eva/site/gas/d-{{i:04d}}") for i in range(count)]
# detector i steps up at second step_at[i] (some never do)
order = list(range(count)); random.shuffle(order)
step_at = {{}}
for k, i in enumerate(order[: rising * int(duration - 10)]):
    step_at[i] = 2.0 + k / rising
time.sleep(1.0)  # the watcher's subscription reaches the router
start = time.time()
n = 0
while True:
    now = time.time() - start
    if now >= duration:
        break
    due = int(now * count)  # samples that should have gone by now
    while n < due:
        i = n % count
        t = n / count
        level = (30.0 if t >= step_at.get(i, 1e9) else 5.0) + random.gauss(0, 0.5)
        pubs[i].put(protocol.encode({{"id": f"d-{{i:04d}}", "position": [i % 50, i // 50],
                                      "t": t, "level": level, "sent": time.time()}}))
        n += 1
    time.sleep(0.001)
print(json.dumps({{"published": n, "stepped": len(step_at)}}), flush=True)
for p in pubs:
    p.undeclare()
session.close()
"""


def run(smoke: bool = False) -> dict[str, Any]:
    count, duration, rising = (50, 14.0, 2) if smoke else (1000, 40.0, 8)
    endpoint = free_loopback_endpoint()
    router = subprocess.Popen(
        [sys.executable, "-c", ROUTER.format(root=str(ROOT), endpoint=endpoint)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert router.stdout is not None and router.stdout.readline().strip() == "ready"
        return _measure(endpoint, count, duration, rising)
    finally:
        router.terminate()
        router.wait(10)


def _measure(endpoint: str, count: int, duration: float, rising: int) -> dict[str, Any]:
    samples: queue.Queue[tuple[dict[str, Any], float]] = queue.Queue()
    watch = DetectorWatch(
        triggers_of([{"gas_alarm": {"detectors": ["*"], "threshold": THRESHOLD}}])
    )
    latencies: list[float] = []
    received = 0
    with open_session(connect=[endpoint], mode="client") as session:
        subscriber = session.declare_subscriber(
            protocol.SITE_GAS_ALL,
            lambda s: samples.put((protocol.decode(s.payload.to_bytes()), time.time())),
        )
        publisher = subprocess.Popen(
            [
                sys.executable,
                "-c",
                PUBLISHER.format(
                    root=str(ROOT), endpoint=endpoint, count=count, duration=duration, rising=rising
                ),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        cpu_start = resource.getrusage(resource.RUSAGE_SELF)
        wall_start = time.monotonic()
        try:
            while publisher.poll() is None or not samples.empty():
                time.sleep(TICK_S)
                while True:
                    try:
                        sample, _ = samples.get_nowait()
                    except queue.Empty:
                        break
                    received += 1
                    alarms = watch.sample(
                        str(sample["id"]),
                        list(sample["position"]),
                        float(sample["t"]),
                        float(sample["level"]),
                    )
                    for _alarm in alarms:
                        latencies.append((time.time() - float(sample["sent"])) * 1000.0)
        finally:
            subscriber.undeclare()
        cpu_end = resource.getrusage(resource.RUSAGE_SELF)
        wall = time.monotonic() - wall_start
        out, _ = publisher.communicate(timeout=30)
    sent = json.loads(out.strip().splitlines()[-1])
    cpu = (cpu_end.ru_utime - cpu_start.ru_utime) + (cpu_end.ru_stime - cpu_start.ru_stime)
    ordered = sorted(latencies)
    return {
        "detectors": count,
        "rate_hz_each": 1.0,
        "published": sent["published"],
        "received": received,
        "alarms_expected": sent["stepped"],
        "alarms": len(latencies),
        "latency_ms": {
            "p50": round(statistics.median(ordered), 1) if ordered else None,
            "p99": round(_quantile(ordered, 0.99), 1) if ordered else None,
            "max": round(ordered[-1], 1) if ordered else None,
        },
        "watcher_cpu_percent": round(100.0 * cpu / wall, 1),
        "tick_s": TICK_S,
    }


def _quantile(ordered: list[float], q: float) -> float:
    index = min(len(ordered) - 1, max(0, int(round(q * (len(ordered) - 1)))))
    return ordered[index]


def tables(figures: dict[str, Any]) -> dict[str, str]:
    lat = figures["latency_ms"]
    rows = [
        "| detectors | samples sent / received | alarms raised / expected | latency p50 "
        "| p99 | max | watcher CPU |",
        "|---|---|---|---|---|---|---|",
        f"| {figures['detectors']} at {figures['rate_hz_each']:g} Hz | {figures['published']} / "
        f"{figures['received']} | {figures['alarms']} / {figures['alarms_expected']} | "
        f"{lat['p50']} ms | {lat['p99']} ms | {lat['max']} ms | "
        f"{figures['watcher_cpu_percent']} % of a core |",
    ]
    return {"latency": "\n".join(rows)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    p99 = figures["latency_ms"]["p99"]
    met = (
        p99 is not None and p99 <= TARGET_P99_MS and figures["alarms"] == figures["alarms_expected"]
    )
    return [
        (
            f"1000 detectors at 1 Hz through one router: alarm latency p99 <= {TARGET_P99_MS:g} ms",
            f"p99 {p99} ms ({figures['alarms']} alarms)",
            "yes" if met else "no",
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="50 detectors, 14 s")
    args = parser.parse_args()
    print(json.dumps(run(args.smoke), indent=1))


if __name__ == "__main__":
    main()
