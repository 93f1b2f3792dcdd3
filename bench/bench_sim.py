"""Simulator throughput: RK4 steps per second for one vehicle and
vehicle-steps per second in batch mode.

    python bench/bench_sim.py [--json bench/results/sim.json] [--batch 1024]

Targets on a 2-core machine: >= 20,000 steps/s for one vehicle and
>= 1,000,000 vehicle-steps/s in batch (N = 1024). Compilation is excluded
(one warm-up call first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core.control import Gains
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim import kernel
from uuvctl.sim.dynamics import pack
from uuvctl.sim.simulator import Simulator, batch_pd_controller, pd_controller


def best_rate(fn, work: float, repeats: int = 3) -> float:
    """Work units per second, best of ``repeats`` timed runs."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return work / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "sim.json")
    ap.add_argument("--batch", type=int, default=1024)
    args = ap.parse_args()

    rov = load_vehicle("bluerov2_heavy")
    P = kernel.params(rov)
    # 50 m down: the whole hull stays submerged (the water surface is at z = 0)
    # through the 200 s of the longest case, rising on 1 N of net buoyancy.
    s0 = pack([0.0, 0.0, 50.0], quat.from_euler(0.1, 0.2, 0.3), [0.2, 0.1, 0.0, 0.1, 0.0, 0.3])
    tau = np.array([5.0, 0.0, 1.0, 0.0, 0.2, 0.5])
    kernel.rk4_hold(s0, tau, P, 1e-3, 1)  # compile / load cache

    n = 20_000

    def one_call_per_step():
        s = s0
        for _ in range(n):
            s = kernel.rk4_hold(s, tau, P, 1e-3, 1)

    single_step_calls = best_rate(one_call_per_step, n)
    single_held = best_rate(lambda: kernel.rk4_hold(s0, tau, P, 1e-3, 200_000), 200_000)
    # Breaching: the submerged part of the hull is summed over its cells at every evaluation.
    s_surface = pack([0.0, 0.0, 0.05], quat.from_euler(0.1, 0.2, 0.3), np.zeros(6))
    surface_held = best_rate(lambda: kernel.rk4_hold(s_surface, np.zeros(6), P, 1e-3, 50_000), 50_000)

    # Closed loop: PD law at 40 Hz, plant at 1 kHz, every step recorded.
    q_d = quat.from_euler(0, 0, np.radians(90))
    sim = Simulator(rov)
    ctl = pd_controller(rov, Gains(), np.zeros(3), q_d)
    closed_loop = best_rate(lambda: sim.run(ctl, s0, 10.0), 10_000)

    N = args.batch
    S0 = np.tile(s0, (N, 1))
    T = np.tile(tau, (N, 1))
    kernel.rk4_hold(S0, T, P, 1e-3, 1)
    batch_raw = best_rate(lambda: kernel.rk4_hold(S0, T, P, 1e-3, 500), 500 * N)
    rng = np.random.default_rng(0)
    gains = Gains(Kx=0.0, c=rng.uniform(5, 80, (N, 3)), Kd=rng.uniform(1, 20, (N, 6)))
    bsim = Simulator(rov)
    bctl = batch_pd_controller(rov, gains, np.zeros(3), q_d)
    batch_closed = best_rate(lambda: bsim.run(bctl, S0, 2.0, record_every_step=False), 2000 * N, repeats=2)

    result = {
        "benchmark": "simulator throughput",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "single_vehicle_steps_per_s": round(single_step_calls),
        "single_vehicle_steps_per_s_held_tau": round(single_held),
        "single_vehicle_at_the_surface_steps_per_s_held_tau": round(surface_held),
        "single_vehicle_closed_loop_steps_per_s": round(closed_loop),
        "batch_size": N,
        "batch_vehicle_steps_per_s": round(batch_raw),
        "batch_closed_loop_vehicle_steps_per_s": round(batch_closed),
        "targets": {"single_vehicle_steps_per_s": 20_000, "batch_vehicle_steps_per_s": 1_000_000},
    }
    rows = [
        ("one vehicle, one call per RK4 step", single_step_calls, "steps/s"),
        ("one vehicle, wrench held (ZOH) in the kernel", single_held, "steps/s"),
        ("one vehicle at the surface (hull breaching), wrench held", surface_held, "steps/s"),
        ("one vehicle, closed loop 40 Hz PD, 1 kHz RK4, recorded", closed_loop, "steps/s"),
        (f"batch N={N}, open loop", batch_raw, "vehicle-steps/s"),
        (f"batch N={N}, closed loop 40 Hz PD (numpy law)", batch_closed, "vehicle-steps/s"),
    ]
    for name, value, unit in rows:
        print(f"{name:58s} {value:14,.0f} {unit}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
