"""What recording costs the control loop: the odometry -> wrench round trip
of two controller nodes, one with ``logging.enabled`` and one without, in the
same run and interleaved (see bench_latency.py for the method).

    python bench/bench_logging.py [--seconds 12] [--json bench/results/logging.json]

Target: logging moves the p99 latency by no more than 10 %.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_latency import KD, R_STEP, interleaved  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--json", type=Path, default=HERE / "results" / "logging.json")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy

    tmp = Path(tempfile.mkdtemp(prefix="uuvctl-logbench-"))
    log = open(tmp / "nodes.log", "w")
    procs = {}
    for name, logging in (("logging off", False), ("logging on", True)):
        ns = "/bench_log" if logging else "/bench_nolog"
        pfile = tmp / f"{ns.strip('/')}.yaml"
        pfile.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
            "enable_controller": True, "gains.damping": KD, "odometry_timeout": 5.0, "arming.required": False,
            "logging.enabled": logging, "logging.directory": str(tmp / "logs")}}}))
        procs[name] = (ns, subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "controller", "--ros-args", "-r",
                                             f"__ns:={ns}", "--params-file", str(pfile)], stdout=log,
                                            stderr=subprocess.STDOUT))
    decode = lambda w: int(round(-w.torque.z / (KD * R_STEP))) or None  # noqa: E731
    rclpy.init()
    node = rclpy.create_node("logging_bench")
    rows = []
    try:
        targets = {name: (ns, decode) for name, (ns, _) in procs.items()}
        for rate in (100.0, 1000.0):
            rows += interleaved(node, targets, rate, args.seconds, args.blocks)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for _, p in procs.values():
            p.send_signal(signal.SIGINT)
        for _, p in procs.values():
            p.wait(timeout=300)  # the logging node builds its session workbook on the way out
    ratios = {}
    for rate in (100.0, 1000.0):
        off = next(r for r in rows if r["node"] == "logging off" and r["rate_hz"] == rate)
        on = next(r for r in rows if r["node"] == "logging on" and r["rate_hz"] == rate)
        ratios[f"{int(rate)}hz_p99_on_over_off"] = on["p99_us"] / off["p99_us"]
        print(f"{int(rate):5d} Hz: p99 with logging / without = x{on['p99_us'] / off['p99_us']:.3f}")
    workbooks = sorted(str(p.relative_to(tmp)) for p in (tmp / "logs").rglob("*.xlsx"))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"benchmark": "logging cost", "rows": rows, "ratios": ratios,
                                     "workbooks": workbooks, "target": "p99 ratio <= 1.10"}, indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
