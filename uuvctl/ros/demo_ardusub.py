"""``uuvctl demo --backend ardusub-sitl``: the thesis' steps on the real
ArduSub firmware (SITL), through the ardusub bridge, compared with the
built-in simulator.

The plant is ArduSub SITL (its own submarine physics, FRAME_CONFIG 2: the
BlueROV2 Heavy) with ``uuvctl ardusub`` and ``uuvctl controller`` as
separate processes in ``/rov1``. The pilot arms the controller (the bridge
arms ArduSub with it) and sends setpoints. The scenario: hold 0.5 m, the
steps of table 4.1 (yaw 90, yaw 180, roll 90, pitch 90, each from level and
relative to the heading at the start), then a 1 m depth change. Depth is held
throughout (Kx = 40 N/m on z: SITL's vehicle floats), which the built-in
simulator run for the comparison does too. The responses are read on SITL's
ground truth (SIM_STATE on the independent SERIAL1 link) against the
autopilot's clock, so a slower-than-asked simulation changes no figure.

Then the mission: the guidance node flies the demo's ``lawnmower_small``
about where the steps were flown (the depth change left the vehicle at its
1.5 m), with the path's Kx = 20 N/m on north and east. On SIM_Submarine it
flies at real time (the guidance node and the bridge run on the wall clock:
SIM_SPEEDUP 1); on uuvctl's physics (``--sitl-physics uuvctl``) the bridge
publishes SITL's clock as /clock and every node runs on it, at the speed-up.
Its
cross-track and depth errors come from the bridge's odometry (the estimate
the guidance flies on) by ``uuvctl mission``'s metrics, beside the same
mission from the same start on the built-in simulator.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from uuvctl.app import mission as missions
from uuvctl.app.args import fmt
from uuvctl.app.demo import MISSION
from uuvctl.base import quaternion as quat
from uuvctl.core.mission import load_mission, moved, path_points
from uuvctl.ros.pilot import Pilot, localhost_discovery
from uuvctl.ros.plants import SitlPlant
from uuvctl.ros.supervisor import run_on_ros
from uuvctl.sim import metrics as met
from uuvctl.sim.experiment import SITL_FLIGHT, StepFlight, step_target

GAINS = SITL_FLIGHT.gains  # table 4.1, plus depth hold
MISSION_GAINS = {**GAINS, "gains.position": [20.0, 20.0, 40.0]}  # the path's Kx on north and east, depth as held
#: s of SITL's clock held at the mission's first waypoint, level and facing
#: north, before it starts: the built-in run starts there at rest
MISSION_HOLD = 10.0
Plant = SitlPlant  # its name before it moved to uuvctl.ros.plants
#: how the nodes keep time, on SITL's clock or not
PACE = {False: "at real time", True: "on SITL's clock, every node on it"}
#: what each of SITL's physics is, for the summary
PHYSICS_TEXT = {"submarine": "its own SIM_Submarine physics",
                "uuvctl": "on uuvctl sitl-physics, the built-in simulator's model in lock step"}


def _truth(rows):
    """(t [s], q [w, x, y, z], depth [m]) from SIM_STATE rows."""
    t = np.array([r[0] for r in rows], dtype=float) / 1000.0
    q = np.array([[r[1].q1, r[1].q2, r[1].q3, r[1].q4] for r in rows])
    return t - t[0], q / np.linalg.norm(q, axis=1, keepdims=True), np.array([-r[1].alt for r in rows])


def _estimate(row) -> np.ndarray:
    """ArduSub's attitude estimate [w, x, y, z] (its ATTITUDE) of a SIM_STATE row."""
    att = row[2]
    return quat.from_euler(att.roll, att.pitch, att.yaw)


def ready(pilot: Pilot, progress) -> tuple[np.ndarray, float]:
    """Wait for ArduSub's position and arm; the estimate's (position, yaw) then."""
    progress("[demo] waiting for ArduSub's navigation filter (about 40 s of simulated time) ...")
    pilot.ready(300.0, "a position from ArduSub")
    return pilot.plant.pose()


def fly_mission(pilot: Pilot, origin, progress) -> dict:
    """MISSION through the guidance node about ``origin`` (NED; its process
    started with :meth:`SitlPlant.start_guidance`), from its first waypoint
    (held MISSION_HOLD s first), at real time (on SIM_Submarine) or on SITL's clock (on uuvctl's
    physics, with every node on it); flown until it is done, then ``uuvctl mission``'s
    SETTLE more. Its metrics (:func:`uuvctl.app.mission.metrics`) from the
    recorded odometry, with the track and the planned path under
    ``trajectory``."""
    plant = pilot.plant
    mission = moved(load_mission(missions.mission_path(MISSION)), origin)
    plant.wall_paced("the mission")
    plant.set_params({"linear_control_xy": True, **MISSION_GAINS})
    # From where the built-in run starts: at rest at the first waypoint, facing north. After the
    # steps (the position not held) the vehicle had drifted 0.3 m off it, facing the other way.
    progress(f"[demo] to the mission's first waypoint ({MISSION_HOLD:g} s) ...")
    pilot.hold(mission.waypoints[0].position, np.array([1.0, 0.0, 0.0, 0.0]), MISSION_HOLD)
    progress(f"[demo] mission {MISSION} through the guidance node (Kx = {MISSION_GAINS['gains.position']}, "
             f"{PACE[plant.sim_time]}) ...")
    t0 = pilot.now()  # the odometry's stamps are on the pilot's clock
    _, starts = pilot.fly_mission({plant.ns: origin}, start_timeout=30.0)
    start, watch = starts[plant.ns], pilot.watch[plant.ns]
    track = [row for row in plant.track if row[0] >= t0]
    flight = missions.recorded_flight([r[0] for r in track], [r[1] for r in track], [r[2] for r in track],
                                      watch.reference, [g for g in watch.status if g[0] >= t0], start)
    doc = {"mission": MISSION, "origin_m": [float(v) for v in origin], **missions.metrics(mission, flight)}
    doc["trajectory"] = (flight["t"], flight["x"], path_points(mission, start))
    return doc


def closer(plant, pilots: list):
    """The cleanup for :func:`run_on_ros`: the ``pilots`` (made while it
    ran) closed, then the ``plant`` stopped."""
    def cleanup():
        try:
            for pilot in pilots:
                pilot.close()
        finally:  # the processes stop even if a pilot's close fails (a second Ctrl-C)
            plant.stop()
    return cleanup


def truth_steps(pilot: Pilot, x_hold, level, progress, flight: StepFlight = SITL_FLIGHT) -> dict:
    """``flight``'s steps from ``level`` with depth held at ``x_hold``,
    each judged on SITL's truth: its metrics, with the truth (t, q, q_d)
    under ``trajectory`` and its attitude at the step's start under
    ``start``. Commanded from the estimate, judged on the truth: the
    commanded attitude carried into the truth's frame by the estimator's
    error at the step's start (truth times estimate's inverse), so neither
    that error nor a vehicle not yet at level when the step began counts
    as the step's."""
    obs = pilot.plant.observer
    out, marks = {}, {}

    def before(name, rpy):
        row = obs.sim_log[-1]
        marks[name] = (_truth([row])[1][0], _estimate(row), len(obs.sim_log))

    def after(name, rpy, span):
        q_start_truth, q_start_estimate, i0 = marks[name]
        t, q, _ = _truth(obs.sim_log[i0:])
        error = quat.multiply(q_start_truth, quat.conjugate(q_start_estimate))  # the estimator's, world frame
        q_d_truth = quat.normalize(quat.multiply(error, step_target(level, rpy)))
        m = met.attitude_metrics(t, q, q_d_truth).as_dict(True)
        m["final_error_deg"] = float(np.degrees(quat.error_angle(q_d_truth, q[-1])))
        out[name] = {**m, "trajectory": (t, q, q_d_truth), "start": q_start_truth}

    pilot.fly_steps(flight, x_hold, level, before=before, after=after,
                    say=lambda name: progress(f"[demo] step {name} (c = 20, Kd = 5, depth held) ..."))
    return out


def scenario(pilot: Pilot, progress, flight: StepFlight = SITL_FLIGHT) -> dict:
    plant = pilot.plant
    obs = plant.observer
    x, yaw = ready(pilot, progress)
    x_hold = np.array([x[0], x[1], flight.hold_depth])
    plant.start_guidance([x[0], x[1], 0.0])  # it starts up while the steps fly
    progress(f"[demo] armed; diving to {flight.hold_depth} m ...")
    level = quat.from_euler(0, 0, yaw)
    pilot.hold(x_hold, level, flight.level_before)
    results = {"steps": truth_steps(pilot, x_hold, level, progress, flight)}
    for doc in results["steps"].values():
        doc.pop("start")
    progress(f"[demo] depth change {flight.hold_depth} -> {flight.hold_depth + flight.depth_step} m ...")
    pilot.hold(x_hold, level, flight.level_before)
    d0 = _truth(obs.sim_log[-1:])[2][0]
    i0 = len(obs.sim_log)
    pilot.hold(x_hold + [0, 0, flight.depth_step], level, flight.depth_time)
    t, q, depth = _truth(obs.sim_log[i0:])
    m = met.position_metrics(t, depth[:, None], [d0 + flight.depth_step]).as_dict(False)
    m["final_error_m"] = float(depth[-1] - (d0 + flight.depth_step))
    results["depth"] = {**m, "trajectory": (t, depth, d0 + flight.depth_step)}
    results["mission"] = fly_mission(pilot, [x[0], x[1], 0.0], progress)
    return results


def builtin(vehicle_name: str = "bluerov2_heavy", flight: StepFlight = SITL_FLIGHT, depth: bool = True,
            mission: bool = True, trajectories: bool = False, controller: str | None = None) -> dict:
    """``flight``'s steps, its gains and its depth change (``depth``) on the
    built-in simulator (the Fossen model); ``trajectories``: each step's
    (t, q) too, under ``trajectory``; ``controller``: the profile the
    controller compensates with (eq. 2.11's g), if not the plant's."""
    from uuvctl.core.control import Gains
    from uuvctl.model.vehicle import load_vehicle
    from uuvctl.sim.scenarios import Step, run_step

    vehicle = load_vehicle(vehicle_name)
    ctrl = load_vehicle(controller) if controller else None
    gains = Gains(Kx=GAINS["gains.position"], c=GAINS["gains.attitude"], Kd=GAINS["gains.damping"])
    out = {"steps": {}}
    for step in flight.steps:
        name = step.name
        res = run_step(vehicle, step, gains, flight.step_time, flight.mode,
                       control_rate=50.0, controller_vehicle=ctrl)
        m = res.metrics.as_dict(True)
        m["final_error_deg"] = float(np.degrees(quat.error_angle(res.step.q_d, res.trajectory.q[-1])))
        if trajectories:
            m["trajectory"] = (res.trajectory.t, res.trajectory.q)
        out["steps"][name] = m
    if depth:
        res = run_step(vehicle, Step("depth", position=(0.0, 0.0, flight.depth_step)), gains, flight.depth_time,
                       flight.mode, control_rate=50.0)
        m = res.metrics.as_dict(False)
        m["final_error_m"] = float(res.trajectory.x[-1][2] - flight.depth_step)
        out["depth"] = m
    if mission:
        out["mission"] = builtin_mission(vehicle)
    return out


def builtin_mission(vehicle) -> dict:
    """MISSION on the built-in simulator with the SITL run's gains, from
    where SITL starts it: at rest at its first waypoint (the survey's depth)."""
    mission = load_mission(missions.mission_path(MISSION))
    flight = missions.fly_mission(mission, vehicle, gains=MISSION_GAINS, x0=mission.waypoints[0].position)
    return {"mission": MISSION, **missions.metrics(mission, flight)}


def summary_markdown(sitl: dict, sim: dict, speedup: float, flight: StepFlight = SITL_FLIGHT,
                     physics: str = "submarine") -> str:
    lines = [
        "# uuvctl demo on ArduSub SITL",
        "",
        f"ArduSub SITL (the real firmware, {PHYSICS_TEXT[physics]}; x{speedup:g} real time) through the ardusub "
        "bridge, against the built-in simulator (Wu's BlueROV2 Heavy model) with the same gains "
        "(c = 20, Kd = 5; depth held with Kx = 40 N/m, Kd = 20). Attitude error: rotation angle; "
        "settling: 2 % band; ArduSub measured on SITL's ground truth.",
        "",
        "| step | plant | rise 10-90 % [s] | overshoot [%] | 2 % settling [s] | final error |",
        "|---|---|---|---|---|---|",
    ]
    for name in sitl["steps"]:
        for plant, doc in (("ArduSub SITL", sitl["steps"][name]), ("built-in", sim["steps"][name])):
            lines.append(f"| {name} | {plant} | {fmt(doc['rise_time_s'])} | {fmt(doc['overshoot_pct'], '.1f')} | "
                         f"{fmt(doc['settling_time_s'])} | {fmt(doc['final_error_deg'])} deg |")
    for plant, doc in (("ArduSub SITL", sitl["depth"]), ("built-in", sim["depth"])):
        lines.append(f"| depth +{flight.depth_step:g} m | {plant} | {fmt(doc['rise_time_s'])} | "
                     f"{fmt(doc['overshoot_pct'], '.1f')} | {fmt(doc['settling_time_s'])} | "
                     f"{fmt(doc['final_error_m'], '+.3f')} m |")
    lines += ["", f"## Mission `{MISSION}` through the guidance node", "",
              f"From its first waypoint (about where the steps were flown), at rest at the survey's depth and "
              f"facing north, as on the built-in simulator; Kx = "
              f"{MISSION_GAINS['gains.position']} N/m, {PACE[physics == 'uuvctl']} on ArduSub SITL. "
              "Errors against the planned path (cross-track: horizontal distance from the segment being "
              "flown), from the estimate the guidance flies on, as `uuvctl mission` computes them.", ""]
    lines += missions.metrics_table([("ArduSub SITL", sitl["mission"]), ("built-in", sim["mission"])])
    return "\n".join(lines) + "\n"


def run(out: Path, speedup: float, binary: str | None, progress=print, physics: str = "submarine") -> int:
    from uuvctl.app import plots

    localhost_discovery()
    out.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    try:
        plant = SitlPlant(out, speedup, binary, progress, physics=physics, pace=True)
    except FileNotFoundError as exc:
        print(f"uuvctl demo: {exc}. Give the ArduSub SITL binary with --sitl PATH or "
              "$UUVCTL_ARDUSUB_SITL (ArduPilot: ./waf configure --board sitl && ./waf sub).", file=sys.stderr)
        return 2
    pilots = []

    def fly():
        progress(f"[demo] ArduSub SITL instance {plant.sitl.instance} (x{speedup:g}, {PHYSICS_TEXT[physics]}), "
                 "bridge and controller ...")
        plant.start()
        pilots.append(Pilot(plant))
        return scenario(pilots[0], progress)

    code, results = run_on_ros(fly, closer(plant, pilots))
    if code:
        return code
    progress("[demo] the same steps and mission on the built-in simulator ...")
    sim = builtin()
    panels = [(f"{name} (ArduSub SITL)", *results["steps"][name].pop("trajectory")) for name in results["steps"]]
    plots.save_response_grid(out / "steps.png", panels)
    results["depth"].pop("trajectory")
    t, x, planned = results["mission"].pop("trajectory")
    plots.save_track(out / "mission.png", t, x, planned, f"{MISSION} on ArduSub SITL; "
                     + missions.describe(results["mission"]))
    summary = summary_markdown(results, sim, speedup, physics=physics)
    (out / "summary.md").write_text(summary)
    (out / "summary.json").write_text(json.dumps({"backend": "ardusub-sitl", "physics": physics, "speedup": speedup,
                                                  "ardusub_sitl": results, "builtin": sim}, indent=2) + "\n")
    print(summary)
    progress(f"[demo] wrote {out} in {time.monotonic() - t_wall:.0f} s of wall time")
    return 0
