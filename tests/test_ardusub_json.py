"""The SITL demo on uuvctl's physics: ``uuvctl demo --backend ardusub-sitl
--sitl-physics uuvctl`` flies the real ArduSub firmware (SITL, ``--model
JSON``) on ``uuvctl sitl-physics`` in lock step, through the bridge and the
guard, with every node on SITL's clock (the bridge's ``publish_clock``),
at SPEEDUP times real time: 1. Unpaced, the ROS side's latency (wall time)
was multiplied by the speed-up in SITL's time (at 2 the steps settled in
9-12 s, not 2.2 s); the demo paces now (SITL stands just past each
telemetry until the controller's answer is out), and paced x2 gave the
built-in's settling too, but no faster flight: SITL waits for every round
trip through ROS.

Judged against an independent run of the built-in simulator with the same
profile and gains (the demo's own ``builtin`` part, the Fossen model with
no autopilot, no estimator and no telemetry in the loop):

- the 90 deg yaw step settles within 15 % of the built-in settling time
  (issue: ArduSub on our physics), and every step of table 4.1 ends within
  1.5 deg of its target on SITL's ground truth;
- the lawnmower mission through the guidance node finishes, with a
  cross-track error RMS within 25 % of the built-in run's (it starts where
  the steps left the vehicle, the built-in run at rest on its first
  waypoint) and 0.1 m at most.

Nothing that decides here runs on the wall clock: the steps and the mission
are timed on SITL's clock, and so are the bridge's failsafes, so a busy
machine slows the flight down without changing it, up to a point: beside a
process that held a core busy, or beside the rest of the suite, the
guard's reports lagged SITL's own time by more than a second (ArduPilot
runs its scripts in a thread of their own, which lock step does not hold
back), and the bridge rightly latched."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import sitl

# A long flight (four and a half minutes): beside the suite's other system tests
# on two cores, ArduSub's scripting thread falls behind SITL's lock-step
# clock, the guard's reports lag more than a second of SITL's time and the
# bridge rightly latches. So, like the SIM_Submarine flights, it runs only
# with UUVCTL_SITL_LONG=1, in a group of its own.
pytestmark = [pytest.mark.sitl, pytest.mark.sitl_long, pytest.mark.xdist_group("ardusub-json")]

SPEEDUP = 1


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    sitl.require_sitl()
    out = tmp_path_factory.mktemp("ardusub_json") / "run"
    run = subprocess.run([sys.executable, "-m", "uuvctl.cli", "demo", "--backend", "ardusub-sitl",
                          "--sitl-physics", "uuvctl", "--speedup", str(SPEEDUP), "--out", str(out)],
                         capture_output=True, text=True, timeout=720, env=os.environ.copy())
    print(run.stdout[-4000:])
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    return json.loads((out / "summary.json").read_text()), out


def test_the_demo_says_which_physics_flew(demo):
    doc, out = demo
    assert doc["physics"] == "uuvctl" and doc["speedup"] == SPEEDUP
    assert "uuvctl sitl-physics" in (out / "summary.md").read_text()
    # The physics really answered SITL: its log names the peer and the step.
    log = (out / "sitl" / "sitl-physics.log").read_text()
    assert "SITL at 127.0.0.1" in log and "steps of 1/" in log, log


def test_yaw_90_settles_within_15_percent_of_the_builtin_simulator(demo):
    doc, _ = demo
    ours, builtin = doc["ardusub_sitl"]["steps"]["yaw 90"], doc["builtin"]["steps"]["yaw 90"]
    print(f"yaw 90: settles in {ours['settling_time_s']} s on SITL, {builtin['settling_time_s']:.2f} s built-in")
    assert ours["settling_time_s"] is not None, ours
    assert abs(ours["settling_time_s"] - builtin["settling_time_s"]) <= 0.15 * builtin["settling_time_s"], ours


def test_every_step_ends_on_its_target(demo):
    doc, _ = demo
    for name, step in doc["ardusub_sitl"]["steps"].items():
        print(f"{name}: final error {step['final_error_deg']:.2f} deg, overshoot {step['overshoot_pct']:.1f} %")
        assert step["final_error_deg"] <= 1.5, (name, step)


def test_the_mission_finishes_as_on_the_builtin_simulator(demo):
    doc, _ = demo
    ours, builtin = doc["ardusub_sitl"]["mission"], doc["builtin"]["mission"]
    a, b = ours["overall"]["cross_track_rms_m"], builtin["overall"]["cross_track_rms_m"]
    print(f"lawnmower_small: cross-track RMS {a * 100:.1f} cm on SITL, {b * 100:.1f} cm built-in")
    assert ours["finished"], ours
    assert a <= 0.1 and abs(a - b) <= 0.25 * b, (a, b)
