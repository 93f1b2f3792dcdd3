"""``uuvctl demo``'s analysis and report, without ROS: the thesis' script
(its steps, path and joystick segment, then a mission), what the demo
recorded of each vehicle (:class:`Pair`), its metrics, and the files it
writes (``summary.md``, ``summary.json``, ``steps.png``, ``path.png``,
``mission.png``, ``logs/``).
The ROS side that flies the script is :mod:`uuvctl.ros.demo`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np

from uuvctl.app import mission as missions
from uuvctl.app.args import fmt
from uuvctl.base import quaternion as quat
from uuvctl.core.mission import load_mission, moved, path_points
from uuvctl.sim import metrics as met
from uuvctl.sim.experiment import STEPS
from uuvctl.sim.scenarios import PATH_GAINS, STEP_GAINS

# The steps' durations are the flight's: uuvctl.sim.experiment.DEMO_FLIGHT.
PATH_DEPTH, PATH_LENGTH, PATH_SPEED = 0.4, 10.0, 0.5  # m, m, m/s
JOY_STICK = 0.08  # right stick deflection for the yaw segment: a slow, careful turn of about 30 deg/s
JOY_TIME, HOLD_TIME = 2.0, 6.0
# The mission segment: a shipped example flown by the guidance node, the
# same in `demo --backend ardusub-sitl`.
MISSION = "lawnmower_small"


class DemoError(RuntimeError):
    pass


@dataclasses.dataclass
class Pair:
    """The demo's view of one simulator + controller pair (what it recorded of it)."""

    ns: str
    odom: list = dataclasses.field(default_factory=list)  # (t, x, q, nu)
    wrench: list = dataclasses.field(default_factory=list)  # (t, tau)
    setpoints: list = dataclasses.field(default_factory=list)  # (t, x_d, q_d)
    joy: list = dataclasses.field(default_factory=list)  # (t, axes)
    held: list = dataclasses.field(default_factory=list)  # controller/setpoint: (t, x_d, q_d)
    thrust_cmd: list = dataclasses.field(default_factory=list)  # thrusters/thrust: (t, f)
    pwm: list = dataclasses.field(default_factory=list)  # thrusters/pwm: (t, pwm)
    applied: list = dataclasses.field(default_factory=list)  # simulator/wrench: (stamp, tau)
    applied_at: list = dataclasses.field(default_factory=list)  # their receipt times, on the wrench's clock
    thrust: list = dataclasses.field(default_factory=list)  # simulator/thrust: (stamp, f)
    allocation: list = dataclasses.field(default_factory=list)  # controller/status: (t, saturated, time saturated)
    reference: list = dataclasses.field(default_factory=list)  # guidance's reference: (stamp, x_d, q_d)
    guidance: list = dataclasses.field(default_factory=list)  # guidance/status: (t, doc)
    last_odom_wall: float = 0.0
    last_wrench_wall: float = 0.0

    def state(self):
        if not self.odom:
            raise DemoError(f"no odometry on {self.ns}/odometry")
        return self.odom[-1]


def _width(rows) -> int:
    return len(rows[0][1]) if rows else 0


def summary_markdown(analyses: list[dict], rtf: float) -> str:
    lines = ["# uuvctl demo", "",
             f"Simulated BlueROV2 Heavy (`bluerov2_heavy`), simulator and controller as separate ROS 2 "
             f"processes, real-time factor {rtf:g}.", "",
             "## Step responses (thesis table 4.1: c = 20, Kd = 5, Kx = 0, attitude control)", "",
             "| vehicle | step | rise 10-90 % [s] | overshoot [%] | 2 % settling [s] | steady-state error [deg] "
             "| final error [deg] |",
             "|---|---|---|---|---|---|---|"]
    for a in analyses:
        for name, m in a["steps"].items():
            lines.append(f"| {a['vehicle']} | {name} | {fmt(m['rise_time_s'])} | {fmt(m['overshoot_pct'])} | "
                         f"{fmt(m['settling_time_s'])} | {fmt(m['steady_state_error_deg'], '.3f')} | "
                         f"{fmt(m['final_error_deg'], '.3f')} |")
    lines += ["", f"## Path following (thesis 4.2): dive to {PATH_DEPTH} m, then surge {PATH_LENGTH} m", "",
              f"Linear XY and Z control on; Kx = {PATH_GAINS['gains.position']} N/m, c = "
              f"{PATH_GAINS['gains.attitude']} N m, Kd = {PATH_GAINS['gains.damping']}; the setpoint moves at "
              f"{PATH_SPEED} m/s.", "",
              "| vehicle | goal (N, E, D) [m] | final (N, E, D) [m] | final position error [m] |", "|---|---|---|---|"]
    for a in analyses:
        p = a["path"]
        lines.append(f"| {a['vehicle']} | {', '.join(f'{c:.3f}' for c in p['goal_m'])} | "
                     f"{', '.join(f'{c:.3f}' for c in p['final_m'])} | {p['final_error_m']:.4f} |")
    lines += ["", f"## Joystick: yaw stick {JOY_STICK} for {JOY_TIME:g} s, then release", "",
              "| vehicle | turned [deg] | yaw at release [deg] | yaw held [deg] | largest deviation from the held "
              "yaw in the next 5 s [deg] | deviation after 5 s [deg] |", "|---|---|---|---|---|---|"]
    for a in analyses:
        j = a["joystick"]
        lines.append(f"| {a['vehicle']} | {j['turned_deg']:.1f} | {j['yaw_at_release_deg']:.2f} | "
                     f"{j['yaw_held_deg']:.2f} | {j['max_deviation_after_release_deg']:.3f} | "
                     f"{j['final_deviation_deg']:.3f} |")
    lines += ["", f"## Mission: `{MISSION}` through the guidance node", "",
              f"The guidance node flies the shipped mission `{MISSION}` (`uuvctl mission {MISSION}` flies it "
              "offline) about where the path ended (its `origin` parameter): leg 0 dives to the survey's depth, "
              "leg 1 is the lawnmower. The controller follows its `reference` with the path's gains and the "
              "reference's velocity and acceleration as feed-forward. Errors against the planned path, from the "
              "recorded odometry, as `uuvctl mission` computes them (cross-track: horizontal distance from the "
              "segment being flown).", ""]
    lines += missions.metrics_table([(a["vehicle"], a["mission"]) for a in analyses])
    lines += thrusters_markdown(analyses)
    lines += ["", "Recorded topics: `bag/` (rosbag2, MCAP, every vehicle: `ros2 bag play bag`, Foxglove, "
              "PlotJuggler) and `logs/` (CSV per topic and vehicle); node logs beside them. The controller's own "
              "log is in `controller_logs/`: `session.xlsx` and one `interval_<n>.xlsx` per step (B pressed at "
              "its start and end); try `uuvctl compare` on one.", ""]
    return "\n".join(lines)


def thrusters_markdown(analyses: list[dict]) -> list[str]:
    """The summary's thruster part: peaks per motor, time saturated, and the
    wrench asked for against the one delivered."""
    on = analyses[0]["thrusters"]["actuation"] == "thrusters"
    lines = ["", "## Thrusters", "",
             "On thrusters: the controller allocates each wrench and sends the PWM; the simulator turns it "
             "into thrust with the T200 model and applies tau = T f." if on else
             "On the ideal wrench: the simulator applies the controller's wrench exactly; the thrust below is "
             "what the controller commanded.", "",
             "| vehicle | motor | most reverse thrust [N] | most forward thrust [N] |", "|---|---|---|---|"]
    for a in analyses:
        for k, (lo, hi) in enumerate(a["thrusters"].get("peak_thrust_N", [])):
            lines.append(f"| {a['vehicle']} | {k + 1} | {lo:.2f} | {hi:.2f} |")
    lines += ["", "| vehicle | time saturated [s] | in the steps [s] | in the path [s] | in the joystick "
              "segment [s] | in the mission [s] |", "|---|---|---|---|---|---|"]
    for a in analyses:
        t = a["thrusters"]
        seg = t.get("time_saturated_by_segment_s", {})
        lines.append(f"| {a['vehicle']} | {fmt(t.get('time_saturated_s'), '.3f')} | {fmt(seg.get('steps'), '.3f')} | "
                     f"{fmt(seg.get('path'), '.3f')} | {fmt(seg.get('joystick'), '.3f')} | "
                     f"{fmt(seg.get('mission'), '.3f')} |")
    lines += ["", "Desired (the controller's `desired_wrench`) against delivered (what the simulator applied, "
              "`simulator/wrench`), every tick of the run [N, N m]:", "",
              "| vehicle | axis | RMS desired | RMS delivered | peak desired | peak delivered |",
              "|---|---|---|---|---|---|"]
    for a in analyses:
        for axis, w in a["thrusters"].get("wrench", {}).items():
            lines.append(f"| {a['vehicle']} | {axis} | {w['rms_desired']:.3f} | {w['rms_delivered']:.3f} | "
                         f"{w['peak_desired']:.2f} | {w['peak_delivered']:.2f} |")
    return lines


class DemoReport:
    """The demo's results: filled by the scenario as it flies (``results``),
    analysed and written out here."""

    def __init__(self, out: Path, vehicles: list[Pair], actuation: str):
        self.out, self.vehicles, self.actuation = out, vehicles, actuation
        self.results: dict = {}

    # -- outputs ----------------------------------------------------------------
    def analyse(self, v: Pair) -> dict:
        t = np.array([o[0] for o in v.odom])
        x = np.array([o[1] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        out = {"steps": self.step_metrics(v), "vehicle": v.ns}
        (p0, p1), goals = self.results["path"]
        sel = (t >= p0) & (t <= p1)
        out["path"] = {"goal_m": goals[v.ns].tolist(), "final_m": x[sel][-1].tolist(),
                       "final_error_m": float(np.linalg.norm(x[sel][-1] - goals[v.ns]))}
        pushed, (r0, r1) = self.results["joystick"]
        # The controller's held setpoint follows the vehicle while the stick
        # is moved and stops changing at the last capture (at release, or
        # where the vehicle stopped with `teleop.release: stopped`).
        held = [(h[0], quat.to_euler(h[2])[2]) for h in v.held if r0 - 1.0 <= h[0] <= r1]
        if not held:
            raise DemoError(f"{v.ns}/controller published no setpoint around the release")
        yaw_held = held[-1][1]
        t_capture = next(th for th, yh in held if abs(yh - yaw_held) < 1e-9)
        sel = (t >= t_capture) & (t <= t_capture + 5.0)
        dev = np.degrees(np.angle(np.exp(1j * (quat.to_euler(q[sel])[:, 2] - yaw_held))))
        turned = quat.to_euler(q[(t >= pushed[0]) & (t <= pushed[1])])[[0, -1], 2]
        yaw_release = quat.to_euler(q[t <= r0][-1])[2]  # the vehicle's yaw when the stick went back
        out["joystick"] = {"yaw_at_release_deg": float(np.degrees(yaw_release)),
                           "yaw_held_deg": float(np.degrees(yaw_held)),
                           "turned_deg": float(np.degrees(np.angle(np.exp(1j * (turned[1] - turned[0]))))),
                           "max_deviation_after_release_deg": float(np.abs(dev).max()),
                           "final_deviation_deg": float(dev[-1])}
        out["mission"] = {"mission": MISSION, **self.mission_metrics(v)[0]}
        out["thrusters"] = self.analyse_thrusters(v)
        return out

    def mission(self, v: Pair):
        """The mission as ``v``'s guidance node flew it: MISSION about its origin."""
        return moved(load_mission(missions.mission_path(MISSION)), self.results["mission"][2][v.ns])

    def mission_metrics(self, v: Pair) -> tuple[dict, dict]:
        """The mission segment's metrics (:func:`uuvctl.app.mission.metrics`)
        from what was recorded of it, and the flight they were computed on."""
        (m0, m1), starts, _ = self.results["mission"]
        t = np.array([o[0] for o in v.odom])
        sel = (t >= m0) & (t <= m1)
        try:
            flight = missions.recorded_flight(t[sel], [o[1] for o in v.odom if m0 <= o[0] <= m1],
                                              [o[2] for o in v.odom if m0 <= o[0] <= m1],
                                              [r for r in v.reference if r[0] >= m0],
                                              [g for g in v.guidance if g[0] >= m0], starts[v.ns])
        except ValueError as exc:
            raise DemoError(f"{v.ns}: the mission segment: {exc}") from None
        return missions.metrics(self.mission(v), flight), flight

    def segments(self) -> dict:
        """(start, end) of each part of the scenario, simulated time."""
        spans = [span for span, _ in self.results["steps"].values()]
        pushed, released = self.results["joystick"]
        return {"steps": (spans[0][0], spans[-1][1]), "path": self.results["path"][0],
                "joystick": (pushed[0], released[1]), "mission": self.results["mission"][0]}

    def analyse_thrusters(self, v: Pair) -> dict:
        """What the thrusters did: the peak thrust of each (as the simulator
        applied it; the commanded one on the ideal wrench), how long the
        allocation saturated (the controller's status counts it), and the
        wrench the controller asked for against the one the vehicle got."""
        doc = {"actuation": self.actuation}
        source = v.thrust if v.thrust else v.thrust_cmd
        if source:
            doc["peak_thrust_N"] = met.peak_thrust([f for _, f in source])
            doc["peak_thrust_of"] = "simulator/thrust" if v.thrust else "thrusters/thrust (commanded)"
        if v.allocation:
            counted = np.array([a[2] for a in v.allocation])
            times = np.array([a[0] for a in v.allocation])

            def counter(t):  # the controller's running total at time t
                i = np.searchsorted(times, t, side="right") - 1
                return float(counted[i]) if i >= 0 else 0.0

            doc["time_saturated_s"] = float(counted[-1])
            doc["time_saturated_by_segment_s"] = {name: counter(t1) - counter(t0)
                                                  for name, (t0, t1) in self.segments().items()}
        if v.applied and v.wrench:
            # One sample per tick of each, over the time the simulator applied
            # a wrench: the controller's zero wrench while it waited for the
            # first odometry was flown by no one, and a slow start would make
            # more of it. A Wrench carries no stamp, so the two streams are
            # compared as wholes, not sample by sample, and the window is
            # taken on their receipt times (one client's clock: a client that
            # fell behind receives both streams late alike).
            t0, t1 = v.applied_at[0], v.applied_at[-1]
            wanted = [w for t, w in v.wrench if t0 <= t <= t1] or [w for _, w in v.wrench]
            doc["wrench"] = met.wrench_comparison(wanted, [a[1] for a in v.applied], aligned=False)
        return doc

    def write_logs(self, v: Pair) -> None:
        logs = self.out / "logs"
        tag = v.ns.strip("/")
        pose = "t,x,y,z,qw,qx,qy,qz".split(",")
        for topic, header, rows in (
            ("odometry", pose + ["u", "v", "w", "p", "q", "r"], [[o[0], *o[1], *o[2], *o[3]] for o in v.odom]),
            ("desired_wrench", "t,X,Y,Z,K,M,N".split(","), [[t, *tau] for t, tau in v.wrench]),
            ("setpoint", pose, [[t, *x, *q] for t, x, q in v.setpoints]),
            ("controller_setpoint", pose, [[t, *x, *q] for t, x, q in v.held]),
            ("joy", ["t"] + [f"axis{i}" for i in range(8)], [[t, *a] for t, a in v.joy]),
            ("thrusters_thrust", ["t"] + [f"t{i + 1}" for i in range(_width(v.thrust_cmd))],
             [[t, *f] for t, f in v.thrust_cmd]),
            ("thrusters_pwm", ["t"] + [f"pwm{i + 1}" for i in range(_width(v.pwm))], [[t, *p] for t, p in v.pwm]),
            ("simulator_thrust", ["t"] + [f"t{i + 1}" for i in range(_width(v.thrust))],
             [[t, *f] for t, f in v.thrust]),
            ("simulator_wrench", "t,X,Y,Z,K,M,N".split(","), [[t, *tau] for t, tau in v.applied]),
            ("allocation", ["t", "saturated", "saturated_time_s"], [[t, int(s), c] for t, s, c in v.allocation]),
            ("reference", pose, [[t, *x, *q] for t, x, q in v.reference]),
            ("guidance_status", ["t", "state", "waypoint"],
             [[t, doc["state"], doc.get("waypoint", "")] for t, doc in v.guidance]),
        ):
            with open(logs / f"{tag}_{topic}.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(rows)

    def step_metrics(self, v: Pair) -> dict:
        """Each step flown so far: its metrics (JSON-ready) and final error."""
        t = np.array([o[0] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        out = {}
        for name, ((t0, t1), q_d) in self.results.get("steps", {}).items():
            sel = (t >= t0) & (t <= t1)
            if sel.any():
                m = met.attitude_metrics(t[sel], q[sel], q_d).as_dict(True)
                m["final_error_deg"] = float(np.degrees(quat.error_angle(q_d, q[sel][-1])))
                out[name] = m
        return out

    def write_partial(self, rtf: float) -> str:
        """After Ctrl-C: the topic logs, and a summary of the steps flown so
        far (the controllers wrote their session workbooks as they stopped).
        Returns what was kept, in a line."""
        flown: dict = {}
        for v in self.vehicles:
            try:
                self.write_logs(v)
            except Exception:  # noqa: BLE001 - keep what can be kept, never a traceback on the way out
                pass
            flown[v.ns] = self.step_metrics(v)
        names = list(self.results.get("steps", {}))
        (self.out / "summary.json").write_text(json.dumps({"interrupted": True, "steps_flown": flown,
                                                           "real_time_factor": rtf}, indent=2) + "\n")
        lines = ["# uuvctl demo (interrupted)", "",
                 f"Interrupted with Ctrl-C after {len(names)} of {len(STEPS)} steps.", ""]
        if names:
            lines += ["| vehicle | step | rise 10-90 % [s] | overshoot [%] | 2 % settling [s] | final error [deg] |",
                      "|---|---|---|---|---|---|"]
            for ns, steps in flown.items():
                for name, m in steps.items():
                    lines.append(f"| {ns} | {name} | {fmt(m.get('rise_time_s'))} | "
                                 f"{fmt(m.get('overshoot_pct'), '.1f')} | "
                                 f"{fmt(m.get('settling_time_s'))} | {m['final_error_deg']:.2f} |")
        (self.out / "summary.md").write_text("\n".join(lines) + "\n")
        return (f"kept {self.out}: the topic logs, the controllers' session workbooks and a summary of "
                f"{len(names)} of {len(STEPS)} steps")

    def write_outputs(self, rtf: float) -> list[dict]:
        from uuvctl.app import plots

        analyses = []
        for v in self.vehicles:
            self.write_logs(v)
            analyses.append(self.analyse(v))
        v, a = self.vehicles[0], analyses[0]
        t = np.array([o[0] for o in v.odom])
        q = np.array([o[2] for o in v.odom])
        x = np.array([o[1] for o in v.odom])
        panels = []
        for name, ((t0, t1), q_d) in self.results["steps"].items():
            sel = (t >= t0) & (t <= t1)
            panels.append((plots.metrics_title(f"{v.ns} {name}", a["steps"][name]), t[sel] - t0, q[sel], q_d))
        plots.save_response_grid(self.out / "steps.png", panels)
        (p0, p1), goals = self.results["path"]
        sel = (t >= p0) & (t <= p1)
        ts = np.array([s[0] for s in v.setpoints])
        xs = np.array([s[1] for s in v.setpoints])
        ssel = (ts >= p0) & (ts <= p1)
        plots.save_path(self.out / "path.png", x[sel], xs[ssel],
                        f"{v.ns}: dive to {PATH_DEPTH} m, surge {PATH_LENGTH} m; final error "
                        f"{a['path']['final_error_m'] * 100:.1f} cm")
        _, flight = self.mission_metrics(v)
        m = a["mission"]["overall"]
        plots.save_track(self.out / "mission.png", flight["t"], flight["x"],
                         path_points(self.mission(v), flight["start"]),
                         f"{v.ns}: {MISSION} through the guidance node; cross-track RMS "
                         f"{m['cross_track_rms_m'] * 100:.1f} cm (max {m['cross_track_max_m'] * 100:.1f} cm)")
        (self.out / "summary.json").write_text(json.dumps(
            {"vehicles": analyses, "step_gains": STEP_GAINS, "path_gains": PATH_GAINS,
             "real_time_factor": rtf, "actuation": self.actuation}, indent=2) + "\n")
        (self.out / "summary.md").write_text(summary_markdown(analyses, rtf))
        return analyses
