"""Guidance: the reference model's cost per control tick, and a 10 m go-to
through it against the raw 10 m step, both flown in one run on the
simulated BlueROV2 Heavy on thrusters with a 0.1 s thruster lag (gains of
the thesis' path following, 4.2: Kx = 20, c = 20, Kd = 20/5).

    python bench/bench_guidance.py [--json bench/results/guidance.json]

Goals (the guidance issue): the reference model <= 20 us per tick; the
go-to through it overshoots <= 1 %, asks no thruster for more than 60 % of
its limit, and arrives within 10 % of the time its speed limit allows.
The mission figures (lawnmower, ILOS against LOS) come with the mission
runner, which is not built yet.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import timeit
from pathlib import Path

import numpy as np

from uuvctl.core.control import FULL, Gains, PDController
from uuvctl.core.guidance import ReferenceLimits, ReferenceModel, body_feedforward
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim.dynamics import NU, Q, X, pack
from uuvctl.sim.scenarios import PATH_GAINS
from uuvctl.sim.simulator import Simulator
from uuvctl.sim.thruster_plant import thrusters

RATE = 40.0  # Hz, the controller's
DISTANCE, DEPTH, DURATION = 10.0, 2.0, 60.0  # m, m, s
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def reference_cost_us(repeats: int = 7, n: int = 20000) -> float:
    """CPU time of one ReferenceModel.step towards a pose still far away
    (both filters moving), the best of ``repeats`` runs of ``n``."""
    model = ReferenceModel(np.zeros(3), LEVEL)
    target, q_t = [30.0, 10.0, 2.0], [0.9, 0.0, 0.0, 0.4359]
    timer = timeit.Timer(lambda: model.step(target, q_t, 1.0 / RATE), timer=time.process_time)
    return min(timer.repeat(repeats, n)) / n * 1e6


def go_to(vehicle, limits: ReferenceLimits | None):
    """The 10 m go-to north at 2 m depth: through the reference model (with
    its feed-forward) or, with ``limits`` None, as the raw step."""
    gains = Gains(Kx=PATH_GAINS["gains.position"], c=PATH_GAINS["gains.attitude"], Kd=PATH_GAINS["gains.damping"])
    thr = thrusters(vehicle, time_constant=0.1)
    ctl = PDController(vehicle.g, gains, FULL, drive=thr.drive)
    start, goal = np.array([0.0, 0.0, DEPTH]), np.array([DISTANCE, 0.0, DEPTH])
    model = ReferenceModel(start, LEVEL, limits) if limits is not None else None

    def control(t, s):
        x, q, nu = s[X], s[Q], s[NU]
        if model is None:
            return ctl.compute(x, q, nu, goal, LEVEL, 1.0 / RATE).tau
        ref = model.step(goal, LEVEL, 1.0 / RATE)
        nu_d, nu_dot_d = body_feedforward(ref, q)
        return ctl.compute(x, q, nu, np.asarray(ref.x_d), np.asarray(ref.q_d), 1.0 / RATE, nu_d=nu_d,
                           tau_ff=vehicle.M @ nu_dot_d).tau

    sim = Simulator(vehicle, control_rate=RATE, thrusters=thr, surface=None)
    traj = sim.run(control, pack(start, LEVEL, np.zeros(6)), DURATION, record_every_step=False)
    along = traj.x[:, 0]
    off = np.flatnonzero(np.abs(along - DISTANCE) > 0.01 * DISTANCE)
    f = traj.thrust
    use = np.where(f >= 0, f / thr.drive.f_max, f / thr.drive.f_min)  # of each thruster's limit, each way
    return {
        "overshoot_pct": float(max(0.0, along.max() - DISTANCE) / DISTANCE * 100),
        "arrival_s": float(traj.t[off[-1] + 1]) if off.size and off[-1] + 1 < len(traj.t) else None,
        "peak_thruster_command_pct": float(use.max() * 100),
        "time_saturated_s": float(np.count_nonzero(traj.saturated) / RATE),
        "final_error_m": float(np.linalg.norm(traj.x[-1] - goal)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "guidance.json")
    args = ap.parse_args()

    vehicle = load_vehicle("bluerov2_heavy")
    limits = ReferenceLimits()
    cost = reference_cost_us()
    raw, guided = go_to(vehicle, None), go_to(vehicle, limits)
    allowed = DISTANCE / limits.v_max + limits.v_max / limits.a_max
    goals = {
        "reference_model_us_per_tick <= 20": cost <= 20.0,
        "go_to overshoot <= 1 %": guided["overshoot_pct"] <= 1.0,
        "go_to peak thruster command <= 60 %": guided["peak_thruster_command_pct"] <= 60.0,
        "go_to arrival within 10 % of the speed limit's time": guided["arrival_s"] is not None
        and guided["arrival_s"] <= 1.1 * allowed,
    }
    print(f"reference model: {cost:.1f} us per tick (CPU time, best of 7)")
    print(f"10 m go-to on thrusters (0.1 s lag), v_max {limits.v_max:g} m/s, a_max {limits.a_max:g} m/s^2; "
          f"the speed limit allows {allowed:.1f} s")
    for name, doc in (("raw step", raw), ("reference", guided)):
        arrival = "never" if doc["arrival_s"] is None else f"{doc['arrival_s']:.2f} s"
        print(f"  {name:>9}: overshoot {doc['overshoot_pct']:.2f} %, arrival {arrival}, peak thruster "
              f"{doc['peak_thruster_command_pct']:.0f} % of its limit, saturated {doc['time_saturated_s']:.2f} s")
    for name, ok in goals.items():
        print(f"  {'met ' if ok else 'MISSED'} {name}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "reference_model_us_per_tick": cost, "speed_limit_time_s": allowed,
        "limits": {"v_max": limits.v_max, "a_max": limits.a_max, "omega_n": limits.omega_n},
        "go_to_raw_step": raw, "go_to_reference": guided, "goals_met": goals,
    }, indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
