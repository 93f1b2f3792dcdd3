"""``uuvctl demo``: the simulator and the controller as separate ROS 2
processes, driven as a pilot and a path generator would, reproducing the
thesis' results chapter on the simulated BlueROV2 Heavy.

Segments (simulated time):
1. Step responses of table 4.1 / figs. 4.1-4.6 (c = 20, Kd = 5, Kx = 0,
   attitude control, setpoints on ``setpoint``): yaw 90, yaw 180, roll 90,
   pitch 90, each from level, with a return to level in between.
2. Path following of 4.2: dive to 0.4 m, then surge 10 m, with linear XY and
   Z control on (gains in :data:`PATH_GAINS`).
3. Joystick: yaw stick for 2 s, then release; the yaw where the vehicle
   stopped is held (``teleop.release: stopped``, no spring back).
4. Mission: the guidance node flies the shipped ``lawnmower_small`` (a 6 x
   4 m lawnmower at 1.5 m depth) from there, the controller following its
   ``reference``; its cross-track and depth errors against the planned path,
   as ``uuvctl mission`` computes them.

The simulator flies on thrusters by default (``--actuation thrusters``): the
controller allocates each wrench and sends PWM, the simulator turns the PWM
into thrust with the T200 model; ``--actuation wrench`` applies the
controller's wrench exactly instead.

Everything lands in ``runs/<timestamp>/`` (or ``--out``): ``summary.md``,
``summary.json`` (with the thrusters' peaks, the time saturated and the
desired against the delivered wrench, and the mission's errors),
``steps.png``, ``path.png``, ``mission.png`` and the recorded topics in
``logs/`` (CSV per topic).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from uuvctl.app import mission as missions
from uuvctl.app.demo import HOLD_TIME, JOY_STICK, JOY_TIME, MISSION, PATH_DEPTH, PATH_LENGTH, PATH_SPEED, DemoReport
from uuvctl.ros.pilot import Pilot, localhost_discovery
from uuvctl.ros.plants import SimPlant
from uuvctl.ros.supervisor import run_on_ros
from uuvctl.sim.experiment import DEMO_FLIGHT, StepFlight
from uuvctl.sim.scenarios import PATH_GAINS


class Demo:
    """The thesis' script flown by a :class:`Pilot` (setpoints, sticks,
    arming) on the simulator nodes (:class:`SimPlant`); what it records
    goes to a :class:`DemoReport`."""

    def __init__(self, out: Path, rtf: float, n_vehicles: int, progress=print, actuation: str = "thrusters",
                 flight: StepFlight = DEMO_FLIGHT):
        self.out, self.progress, self.flight = out, progress, flight
        self.plant = SimPlant(out, rtf, n_vehicles, actuation, flight, progress=progress)
        self.vehicles = self.plant.vehicles
        self.report = DemoReport(out, self.vehicles, actuation)
        self.results = self.report.results  # filled by the scenario
        self.pilot: Pilot | None = None

    def write_partial(self) -> str:
        return self.report.write_partial(self.plant.rtf_used)

    def write_outputs(self) -> list[dict]:
        return self.report.write_outputs(self.plant.rtf_used)

    # -- ROS side ---------------------------------------------------------------
    def connect(self) -> None:
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Joy

        # Deep: this client records every message and, on a busy machine, can
        # fall behind the nodes; a message dropped from one topic's history
        # would leave a hole in that topic's log.
        self.pilot = Pilot(self.plant, "uuvctl_demo", depth=1000)
        self.joy_pubs = {v.ns: self.pilot.node.create_publisher(Joy, f"{v.ns}/joy", qos_profile_sensor_data)
                         for v in self.vehicles}

    def publish_joy(self, v, axes: list[float], buttons: list[int] | None = None) -> None:
        from sensor_msgs.msg import Joy

        m = Joy()
        m.header.stamp = self.pilot.node.get_clock().now().to_msg()
        m.axes, m.buttons = [float(a) for a in axes], buttons or [0] * 11
        self.joy_pubs[v.ns].publish(m)
        v.joy.append((self.pilot.now(), list(axes)))

    def press_b(self) -> None:
        """The pilot's B: start or end a logging interval (thesis 3.1.4). The
        pad is silent in between, so it is first seen released (a button
        counts only as a press after a release)."""
        for buttons in ([0] * 11, [0, 1] + [0] * 9, [0] * 11):
            for v in self.vehicles:
                self.publish_joy(v, [0.0] * 8, buttons)
            self.pilot.spin(0.02)

    # -- the scenario -----------------------------------------------------------
    def scenario(self) -> None:
        pilot, plant = self.pilot, self.plant
        level = np.array([1.0, 0, 0, 0])
        # Each step holds where the vehicle is, with one interval workbook per
        # step (B at its start and end), as the thesis' pilots did.
        pilot.fly_steps(self.flight, lambda ns: plant.state(ns)[0], level,
                        say=lambda name: self.progress(f"[demo] step {name} (c = 20, Kd = 5, Kx = 0) ..."),
                        before=lambda name, rpy: self.press_b(), after=lambda name, rpy, span: self.press_b(),
                        out=self.results.setdefault("steps", {}))  # an interrupted run keeps the steps flown

        self.progress(f"[demo] path: dive to {PATH_DEPTH} m, then surge {PATH_LENGTH} m "
                      f"(Kx = {PATH_GAINS['gains.position']}, Kd = {PATH_GAINS['gains.damping']}) ...")
        plant.set_params({"linear_control_z": True, "linear_control_xy": True, **PATH_GAINS})
        starts = {ns: plant.state(ns)[0].copy() for ns in plant.namespaces}
        # The mission's guidance, about where the path will end: it starts up while the path flies.
        self.origins = {ns: [float(starts[ns][0] + PATH_LENGTH), float(starts[ns][1]), 0.0]
                        for ns in plant.namespaces}
        for ns in plant.namespaces:
            plant.start_guidance(self.origins[ns], ns)
        t_start = pilot.now()
        dive_time = 4.0
        surge_time = PATH_LENGTH / PATH_SPEED

        def path_point(ns, t):
            p0 = starts[ns]
            s = t - t_start
            z = p0[2] + (PATH_DEPTH - p0[2]) * min(1.0, s / dive_time)
            north = p0[0] + PATH_LENGTH * min(1.0, max(0.0, s - dive_time - 2.0) / surge_time)
            return np.array([north, p0[1], z])

        def each(t):
            for ns in plant.namespaces:
                plant.setpoint(ns, path_point(ns, t), level)

        span = pilot.run_for(dive_time + 2.0 + surge_time + 14.0, each)
        goals = {ns: np.array([starts[ns][0] + PATH_LENGTH, starts[ns][1], PATH_DEPTH]) for ns in plant.namespaces}
        self.results["path"] = (span, goals)

        self.progress(f"[demo] joystick: yaw stick {JOY_STICK} for {JOY_TIME:g} s, then release and hold ...")
        plant.set_params({"setpoint_from_topic": False})
        axes_yaw = [0.0] * 8
        axes_yaw[3] = -JOY_STICK  # right stick to the right: yaw right
        pushed = pilot.run_for(JOY_TIME, lambda t: [self.publish_joy(v, axes_yaw) for v in self.vehicles], 0.05)
        released = pilot.run_for(HOLD_TIME, lambda t: [self.publish_joy(v, [0.0] * 8) for v in self.vehicles], 0.05)
        self.results["joystick"] = (pushed, released)
        self.fly_mission()

    def fly_mission(self) -> None:
        """The guidance node flies MISSION about where the path ended (its
        first leg dives there to the survey's depth), with the path's gains;
        the topic setpoints back on once it started, for the reference."""
        self.progress(f"[demo] mission {MISSION} through the guidance node ...")
        span, starts = self.pilot.fly_mission(self.origins, then={"setpoint_from_topic": True})
        self.results["mission"] = (span, starts, self.origins)


def run_demo(out: Path, rtf: float = 4.0, n_vehicles: int = 1, actuation: str = "thrusters") -> int:
    """Run the whole demo; returns the process exit code."""
    out.mkdir(parents=True, exist_ok=True)
    demo = Demo(out, rtf, n_vehicles, actuation=actuation)
    t_wall = time.monotonic()

    def fly():
        demo.progress(f"[demo] starting the simulator and {n_vehicles} controller(s) (x{rtf:g} real time, "
                      f"{'on thrusters' if actuation == 'thrusters' else 'on the ideal wrench'}) ...")
        demo.plant.start()
        demo.connect()
        demo.pilot.ready(60.0, "the nodes to start")
        demo.scenario()
        demo.plant.stop()
        return demo.write_outputs()

    code, analyses = run_on_ros(fly, demo.plant.stop, demo.write_partial)
    if code:
        return code
    a = analyses[0]
    demo.progress("[demo] results (" + a["vehicle"] + "): " + ", ".join(
        f"{k} settles to {m['final_error_deg']:.2f} deg" for k, m in a["steps"].items())
        + f"; path error {a['path']['final_error_m'] * 100:.1f} cm; yaw held within "
        f"{a['joystick']['max_deviation_after_release_deg']:.2f} deg after release; mission "
        + missions.describe(a["mission"])
        + (f"; thrusters saturated {a['thrusters']['time_saturated_s']:.2f} s"
           if "time_saturated_s" in a["thrusters"] else ""))
    demo.progress(f"[demo] wrote {out} in {time.monotonic() - t_wall:.0f} s of wall time")
    return 0


def _own_domain(domain: int | None) -> None:
    """Run this demo, and every process it starts, in a ROS domain of its
    own: two demos at once share namespaces and /clock otherwise."""
    from uuvctl.ros.runtime import free_domain

    current = os.environ.get("ROS_DOMAIN_ID", "0")
    if domain is None:
        domain = free_domain(avoid=int(current) if current.isdigit() else None)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    print(f"[demo] in ROS domain {domain} of its own (ROS_DOMAIN_ID={domain} to watch it)", flush=True)


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="uuvctl demo", description=__doc__.split("\n\n")[0],
        epilog="The demo runs in a ROS domain of its own (printed at the start; --domain chooses one), so "
               "that two demos never see each other. The vehicles fly in the namespaces /rov1 ... /rovN; "
               "watch one while the demo runs with ROS_DOMAIN_ID=N uuvctl status --follow --ros-args -r "
               "__ns:=/rov1")
    ap.add_argument("--out", type=Path, help="output directory [runs/<timestamp>]")
    ap.add_argument("--rtf", type=float, default=4.0, help="real-time factor of the simulation [%(default)s]")
    ap.add_argument("--vehicles", type=int, default=1,
                    help="vehicles, each with its own controller, in one simulated fleet [%(default)s]")
    ap.add_argument("--actuation", choices=("thrusters", "wrench"), default="thrusters",
                    help="thrusters: the simulator takes the controller's PWM through the T200 model; wrench: "
                    "it applies the controller's wrench exactly [%(default)s]")
    ap.add_argument("--backend", choices=("sim", "ardusub-sitl"), default="sim",
                    help="the plant: the built-in simulator, or the real ArduSub firmware in SITL through "
                         "the ardusub bridge, compared with the built-in simulator [%(default)s]")
    ap.add_argument("--sitl-physics", choices=("submarine", "uuvctl"),
                    help="with --backend ardusub-sitl, the physics behind the firmware: ArduPilot's own "
                         "SIM_Submarine, or uuvctl sitl-physics (the built-in simulator's model, in lock step) "
                         "[submarine]")
    ap.add_argument("--sitl", metavar="PATH",
                    help="ArduSub SITL binary (or its directory) [$UUVCTL_ARDUSUB_SITL, ../shared/ardusub-sitl]")
    ap.add_argument("--speedup", type=float, default=3.0,
                    help="ArduSub SITL's speed-up over real time, 1-5 [%(default)s]")
    ap.add_argument("--domain", type=int, metavar="N",
                    help="ROS domain id to run in [one no other ROS program on this machine uses]")
    args = ap.parse_args(argv)
    if args.domain is not None and not 0 <= args.domain <= 232:
        ap.error("--domain: a ROS domain id is 0..232")
    if args.backend != "ardusub-sitl" and args.sitl_physics is not None:
        ap.error("--sitl-physics: only with --backend ardusub-sitl")
    _own_domain(args.domain)
    if args.backend == "ardusub-sitl":
        if not 1 <= args.speedup <= 5:  # the bridge streams on the wall clock; faster outruns RC_OVERRIDE_TIME
            ap.error("--speedup: must be in [1, 5]")
        if args.vehicles != 1:
            ap.error("--vehicles: the ardusub-sitl backend flies one vehicle")
        from uuvctl.ros import demo_ardusub

        out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S-ardusub")
        return demo_ardusub.run(out, args.speedup, args.sitl, physics=args.sitl_physics or "submarine")
    if not (math.isfinite(args.rtf) and 0 < args.rtf <= 100):
        ap.error("--rtf: must be in (0, 100]")
    if not 1 <= args.vehicles <= 64:
        ap.error("--vehicles: must be between 1 and 64")
    localhost_discovery()
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    return run_demo(out, args.rtf, args.vehicles, args.actuation)
