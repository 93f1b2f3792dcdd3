"""How many simulator + controller pairs fit on this machine while every
controller still meets its 40 Hz deadline.

    python bench/bench_fleet.py [--max 32] [--seconds 15] [--json bench/results/fleet.json]

For N = 1, 2, 4, 8, 12, ... the pairs run as separate processes in namespaces
/rov1 ... /rovN on wall-clock time (a simulator per vehicle, where
``uuvctl demo --vehicles N`` runs one simulator for the fleet on simulated
time), each simulator publishing odometry at 50 Hz. Each simulator times, as the
vehicle sees it, how long its controller takes to answer each odometry with a
wrench (no monitor process competes for the CPU). A controller meets its
deadline when 99 % of its answers come within 25 ms (1/40 Hz), at most 1 %
of odometry goes unanswered before the next one, and the simulator kept
real time. The largest N at which every controller meets it is the figure.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path

import smoke  # bench/smoke.py: --smoke, and the JSON each bench writes

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from uuvctl.ros.plants import SimPlant  # noqa: E402

DEADLINE_MS = 1000.0 / 40.0


def measure(n: int, seconds: float) -> dict:
    out = Path(tempfile.mkdtemp(prefix=f"uuvctl-fleet{n}-"))
    # Start-up (imports, compilation from cache, discovery) loads the CPUs:
    # each simulator starts timing SETTLE s after its controller first answers.
    settle = 5.0
    # A simulator per vehicle, paced by the wall clock; no bag; armed from
    # the start (no pilot here to call `arm`).
    plant = SimPlant(out, 1.0, n, wall_clock=True, record_bag=False, start_armed=True, progress=lambda *_: None,
                     sim_extra=lambda ns: {"stats_file": str(out / f"stats{ns.replace('/', '_')}.json"),
                                           "stats_delay": settle + 0.5 * n, "stats_seconds": seconds})
    plant.start()
    try:
        logs = [out / "logs" / f"controller{ns.replace('/', '_')}.log" for ns in plant.namespaces]
        end = time.monotonic() + 180
        while time.monotonic() < end and not all(
                p.exists() and "closed loop on" in p.read_text() for p in logs):
            plant.check()
            time.sleep(0.5)
        time.sleep(settle + 0.5 * n + seconds + 1.0)
        plant.check()
    finally:
        plant.stop()
    per = {}
    for ns in plant.namespaces:
        st = json.loads((out / f"stats{ns.replace('/', '_')}.json").read_text())
        st["meets_deadline"] = bool(
            st["p99_ms"] is not None and st["p99_ms"] <= DEADLINE_MS and st["odometry_sent"] > 0
            and st["unanswered"] <= 0.01 * st["odometry_sent"])
        per[ns] = st
    return {"n": n, "all_meet_deadline": all(p["meets_deadline"] for p in per.values()),
            "worst_p99_ms": max(p["p99_ms"] or float("inf") for p in per.values()), "vehicles": per}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "fleet.json")
    args = smoke.parse(ap, max=1, seconds=3.0)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rows, best, n = [], 0, 1
    while n <= args.max:
        r = measure(n, args.seconds)
        rows.append(r)
        worst = max(r["vehicles"].values(), key=lambda p: p["p99_ms"] or float("inf"))
        verdict = "all meet the 25 ms deadline" if r["all_meet_deadline"] else "deadline missed"
        print(f"N = {n:3d}: worst p99 {r['worst_p99_ms']:7.2f} ms, unanswered {worst['unanswered']}, "
              f"slips {worst['slips']}: {verdict}", flush=True)
        if not r["all_meet_deadline"]:
            break
        best = n
        n = n * 2 if n < 8 else n + 2
    print(f"largest N meeting the 40 Hz deadline: {best} (cpus: {os.cpu_count()})")
    smoke.write(args, {"benchmark": "fleet deadline", "deadline_ms": DEADLINE_MS,
                       "largest_n": best, "rows": rows, "cpus": os.cpu_count()})


if __name__ == "__main__":
    main()
