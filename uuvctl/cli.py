"""uuvctl: quaternion PD control of 6-DOF underwater vehicles.

``uuvctl step``        simulate a step response (or a named scenario) and write
                       response.csv, metrics.json and response.png
``uuvctl tune``        pick gains by simulated step responses over a grid
``uuvctl controller``  the ROS 2 controller node (``--ros-args ...``)
``uuvctl simulator``   the ROS 2 simulated vehicle node
``uuvctl ardusub``     the ROS 2 bridge to ArduSub (a BlueROV2) over MAVLink
``uuvctl demo``        simulator + controller, driven through the thesis' results
``uuvctl record``      a rosbag2 (MCAP) bag of the controller's topics
``uuvctl arm``         arm (or ``--off`` disarm) a running controller
``uuvctl status``      what a running controller is doing (armed, mode, freshness)
``uuvctl param``       get or set a running node's parameter (without the ros2 CLI)
``uuvctl joy``         gamepad driver (SDL2), publishing Joy as joy_node does
``uuvctl keyboard``    keyboard teleop in the terminal, the same Joy layout
``uuvctl view``        live view in Foxglove (WebSocket server), or a bag played back
``uuvctl fly``         fly the simulated ROV: simulator, controller, pad, live view
``uuvctl plot``        thesis-style figures of a log
``uuvctl compare``     replay a logged step in the simulator (realism test)
``uuvctl vehicles``    list the shipped vehicle profiles
``uuvctl thrusters``   a profile's thruster matrix and attainable wrench
``uuvctl allocate``    allocate wrenches from a CSV file to thrusts and PWM

Exit codes: 0 done, 1 failed or refused, 2 bad arguments or input (with a
one-line reason), 3 nothing answered (no node, no message).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

CSV_COLUMNS = (
    "t,x,y,z,qw,qx,qy,qz,u,v,w,p,q,r,tau_x,tau_y,tau_z,tau_k,tau_m,tau_n".split(",")
)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return value


def _gain(text: str):
    """A scalar gain, or comma-separated per-axis values."""
    parts = [_finite_float(p) for p in text.split(",")]
    return parts[0] if len(parts) == 1 else parts


def _range(text: str) -> tuple[float, ...]:
    from uuvctl.sim.tuning import parse_range

    try:
        return parse_range(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _positive(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uuvctl", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def step_arguments(cmd, gains: bool) -> None:
        """The vehicle, the step's target and the simulation (step and tune)."""
        cmd.add_argument("--vehicle", default="bluerov2_heavy", help="profile name or YAML path [%(default)s]")
        cmd.add_argument("--roll", type=_finite_float, default=0.0, help="target roll, deg")
        cmd.add_argument("--pitch", type=_finite_float, default=0.0, help="target pitch, deg")
        cmd.add_argument("--yaw", type=_finite_float, default=None, help="target yaw, deg [90 if no other target]")
        cmd.add_argument("--x", type=_finite_float, default=0.0, help="target north, m")
        cmd.add_argument("--y", type=_finite_float, default=0.0, help="target east, m")
        cmd.add_argument("--z", type=_finite_float, default=0.0, help="target depth, m")
        if gains:
            # Defaults: the thesis' table 4.1 for attitude steps, its path following (4.2) for position steps.
            cmd.add_argument("--kx", type=_gain, help="position gain Kx, N/m (or kx,ky,kz) "
                                                      "[0; 20 for a position step]")
            cmd.add_argument("--c", type=_gain, help="attitude gain c, N m [20]")
            cmd.add_argument("--kd", type=_gain, help="damping gain Kd (or 6 values) "
                                                      "[5; 20,20,20,5,5,5 for a position step]")
        cmd.add_argument(
            "--mode", choices=("auto", "attitude", "depth", "position"), default="auto",
            help="closed-loop DOFs (thesis 3.1.3); auto: attitude for attitude steps, "
            "position when a position target is given",
        )
        cmd.add_argument("--duration", type=_positive, default=10.0, help="simulated time, s [%(default)s]")
        cmd.add_argument("--dt", type=_positive, default=1e-3, help="RK4 step, s [%(default)s]")
        cmd.add_argument("--rate", type=_positive, default=40.0, help="control rate, Hz [%(default)s]")
        thr = cmd.add_argument_group("flying on thrusters")
        thr.add_argument("--actuation", choices=("wrench", "thrusters"), default="wrench",
                         help="wrench: the plant gets the law's wrench exactly; thrusters: it is allocated, sent "
                         "as PWM and turned back into thrust by the T200 model [%(default)s]")
        thr.add_argument("--voltage", type=_positive, help="battery voltage, V [the profile's, 16]")
        thr.add_argument("--allocation", choices=("direction", "priority", "clip"),
                         help="direction (keep the wrench's direction), priority (K, M first) or clip "
                         "(per-thruster clipping, the naive baseline) [direction]")
        thr.add_argument("--failed", help="failed thrusters, motor numbers (3,7)")
        thr.add_argument("--thruster-lag", type=_finite_float,
                         help="first-order thruster time constant, s [0: none]")

    step = sub.add_parser(
        "step",
        help="simulate a step response on a vehicle model",
        description="Simulate a step from rest (level, at the origin) to a target attitude "
        "and/or position under the quaternion PD law, and write response.csv, "
        "metrics.json and response.png.",
    )
    step_arguments(step, gains=True)
    step.add_argument("--attitude-noise", type=_finite_float, default=0.0,
                      help="measurement noise on attitude, deg (1 sigma)")
    step.add_argument("--scenario", choices=("table3.2", "table4.2"),
                      help="run a named set of steps instead (table4.2: the realism test's own gains, flown "
                      "on the ideal wrench and on thrusters)")
    step.add_argument("--out", type=Path, help="output directory [runs/step-<timestamp>]")
    step.set_defaults(func=cmd_step)

    tune = sub.add_parser(
        "tune",
        help="pick gains by simulated step responses over a grid",
        description="Fly one step with every combination of Kx, c and Kd (each a value, a list "
        "a,b,c or a range lo:hi:n) in one batch, and pick the soonest-settling response "
        "within the overshoot bound. Give the vehicle's thrust limits: without them the "
        "largest gains always win. A step with a position target is judged by its position "
        "response, an attitude step by its attitude. Writes tune.csv, tune.json, tune.png "
        "(settling over c and Kd) and response.png (the pick).",
    )
    step_arguments(tune, gains=False)
    tune.add_argument("--c", type=_range, default=None,
                      help="c values [5:40:8 for attitude steps, 20 for position steps]")
    tune.add_argument("--kd", type=_range, default=_range("1:15:8"), help="Kd values [1:15:8]")
    tune.add_argument("--kx", type=_range, default=None,
                      help="Kx values [0 for attitude steps, 5:40:8 for position steps]")
    tune.add_argument("--max-overshoot", type=_finite_float, default=2.0, help="bound, %% of the step [%(default)s]")
    tune.add_argument("--max-force", type=_positive, help="thrust limit: largest |(X, Y, Z)|, N")
    tune.add_argument("--max-torque", type=_positive, help="thrust limit: largest |(K, M, N)|, N m")
    tune.add_argument("--out", type=Path, help="output directory [runs/tune-<timestamp>]")
    tune.set_defaults(func=cmd_tune)

    for verb, (_, text) in ROS_VERBS.items():
        sub.add_parser(verb, help=f"run {text} [--ros-args ...]", add_help=False)

    sub.add_parser("demo", help="the closed-loop demo on the simulated BlueROV2 Heavy (see uuvctl demo -h)",
                   add_help=False)
    sub.add_parser("record", help="record topics to a rosbag2 MCAP bag (see uuvctl record -h)", add_help=False)
    sub.add_parser("arm", help="arm or disarm a running controller (see uuvctl arm -h)", add_help=False)
    sub.add_parser("status", help="a running controller's status (see uuvctl status -h)", add_help=False)
    sub.add_parser("param", help="get or set a running node's parameter (see uuvctl param -h)", add_help=False)
    for verb, text in PILOT_TOOLS.items():
        sub.add_parser(verb, help=f"{text} (see uuvctl {verb} -h)", add_help=False)

    def log_command(name: str, text: str, func):
        cmd = sub.add_parser(name, help=text)
        cmd.add_argument("log", type=Path, help=".xlsx workbook, journal, rosbag2 bag or demo output directory")
        cmd.add_argument("--out", type=Path, help="output directory [beside the log]")
        cmd.add_argument("--pdf", action="store_true", help="write PDF instead of PNG")
        cmd.add_argument("--frames", choices=("ned", "enu"), default="ned",
                         help="frame convention of recorded topics (bags, demo output) [%(default)s]")
        cmd.add_argument("--ns", help="the vehicle, in a bag or demo output of several (e.g. /rov2)")
        cmd.set_defaults(func=func)
        return cmd

    log_command("plot", "thesis-style figures of a log", cmd_plot)
    cmp_ = log_command("compare", "replay a logged step in the simulator and compare (thesis 4.3)", cmd_compare)
    cmp_.add_argument("--vehicle", default="bluerov2_heavy", help="profile to simulate [%(default)s]")
    cmp_.add_argument("--kx", type=_gain, help="Kx [from the log's session.meta.json]")
    cmp_.add_argument("--c", type=_gain, help="c [from the log]")
    cmp_.add_argument("--kd", type=_gain, help="Kd [from the log]")

    veh = sub.add_parser("vehicles", help="list the shipped vehicle profiles")
    veh.set_defaults(func=cmd_vehicles)

    def thruster_options(cmd):
        cmd.add_argument("--failed", metavar="LIST", help="failed thrusters, motor numbers (e.g. 3,7)")
        cmd.add_argument("--voltage", type=_positive, help="battery voltage, V [the profile's]")

    thr = sub.add_parser("thrusters", help="a profile's thruster matrix, rank and attainable wrench")
    thr.add_argument("profile", help="profile name or YAML path")
    thr.add_argument("--json", action="store_true", help="print JSON instead of a table")
    thr.add_argument("--plot", nargs="?", const="attainable.png", type=Path, metavar="PNG",
                     help="draw the attainable set (slices) [attainable.png]")
    thruster_options(thr)
    thr.set_defaults(func=cmd_thrusters)

    alc = sub.add_parser("allocate", help="allocate wrenches (CSV X,Y,Z,K,M,N) to thrusts and PWM")
    alc.add_argument("--vehicle", default="bluerov2_heavy", help="profile [%(default)s]")
    alc.add_argument("--wrenches", type=Path, required=True, help="input CSV with the columns X,Y,Z,K,M,N")
    alc.add_argument("--out", type=Path, required=True, help="output CSV")
    alc.add_argument("--mode", choices=("direction", "priority"), default="direction",
                     help="beyond the attainable set: keep the direction, or attitude first [%(default)s]")
    thruster_options(alc)
    alc.set_defaults(func=cmd_allocate)
    return parser


def _mode(name: str, is_attitude: bool):
    from uuvctl.core.control import ATTITUDE, DEPTH, FULL

    if name == "auto":
        return ATTITUDE if is_attitude else FULL
    return {"attitude": ATTITUDE, "depth": DEPTH, "position": FULL}[name]


def _write_step(out: Path, result, gains_args: dict, vehicle_name: str, mode, extra: dict) -> dict:
    from uuvctl.base import quaternion as quat
    from uuvctl.app import plots
    from uuvctl.sim import metrics as met

    traj = result.trajectory
    out.mkdir(parents=True, exist_ok=True)
    columns, table = list(CSV_COLUMNS), [traj.t, traj.s, traj.tau]
    thrusters = {}
    if traj.thrust is not None:  # on thrusters: what was asked, sent and given
        n = traj.thrust.shape[-1]
        columns += [f"tau_d_{a}" for a in "xyzkmn"] + [f"t{i + 1}" for i in range(n)] + \
            [f"pwm{i + 1}" for i in range(n)] + ["saturated"]
        table += [traj.tau_desired, traj.thrust, traj.pwm, traj.saturated]
        thrusters = {"thrusters": met.thruster_summary(traj.t, traj.thrust, traj.tau_desired, traj.tau,
                                                       traj.saturated)}
    with open(out / "response.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows(np.round(np.column_stack(table), 9).tolist())
    figures = result.metrics.as_dict(result.angular)  # the step's own figures, at the top level
    final_att_deg = float(np.degrees(quat.error_angle(result.step.q_d, traj.q[-1])))
    doc = {
        **figures,
        "final_attitude_error_deg": final_att_deg,
        "final_position_error_m": float(np.linalg.norm(traj.x[-1] - result.step.x_d)),
        "gains": gains_args,
        "vehicle": vehicle_name,
        "mode": mode.name,
        "step": {"name": result.step.name, "roll_deg": result.step.roll, "pitch_deg": result.step.pitch,
                 "yaw_deg": result.step.yaw, "position_m": list(result.step.position)},
        "peak_force_N": float(np.linalg.norm(traj.tau[:, :3], axis=1).max()),
        "peak_torque_Nm": float(np.linalg.norm(traj.tau[:, 3:], axis=1).max()),
        **extra,
        **thrusters,
    }
    # Each set of metrics in its own units: a step with both targets has both.
    for key, m, angular in (("position", result.position, False), ("attitude", result.attitude, True)):
        if m is not None:
            doc[key] = m.as_dict(angular)
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    title = f"{vehicle_name}, {result.step.name}"
    if result.position is None:
        plots.save_quaternion_response(out / "response.png", traj.t, traj.q, result.step.q_d,
                                       plots.metrics_title(title, figures))
    else:
        plots.save_position_response(out / "response.png", traj.t, traj.x, result.step.x_d,
                                     plots.metrics_title(title, doc["position"]),
                                     traj.q if result.attitude is not None else None, result.step.q_d,
                                     plots.metrics_title("attitude", doc["attitude"]) if "attitude" in doc else "")
    return doc


def _vehicle(args, parser):
    from uuvctl.model.vehicle import ProfileError, load_vehicle

    try:
        return load_vehicle(args.vehicle)
    except ProfileError as exc:
        parser.error(f"--vehicle: {exc}")


def _target_step(args, parser):
    """The step of --roll/--pitch/--yaw/--x/--y/--z (yaw 90 if none is given).
    A rotation of zero (a whole turn) or below the attitude noise is refused:
    its metrics would measure nothing but the noise."""
    from uuvctl.sim.scenarios import Step

    yaw = args.yaw
    moves = bool(args.x or args.y or args.z)
    if yaw is None:
        yaw = 0.0 if (args.roll or args.pitch or moves) else 90.0
    angles = [f"{n} {v:g}" for n, v in (("roll", args.roll), ("pitch", args.pitch), ("yaw", yaw)) if v]
    name = " ".join(angles + ([f"to ({args.x:g}, {args.y:g}, {args.z:g}) m"] if moves else []))
    step = Step(name, roll=args.roll, pitch=args.pitch, yaw=yaw, position=(args.x, args.y, args.z))
    if not angles and not moves:
        parser.error("the step is empty: give a target attitude (--roll/--pitch/--yaw) or position (--x/--y/--z)")
    if angles and not step.has_rotation:
        parser.error(f"{' '.join(angles)} deg is no rotation (a whole turn ends where it starts); "
                     "give an angle that is not a multiple of 360")
    noise = math.radians(getattr(args, "attitude_noise", 0.0) or 0.0)
    if angles and step.rotation_rad < 3 * noise:
        parser.error(f"a {math.degrees(step.rotation_rad):.3g} deg rotation is within the attitude noise "
                     f"(3 sigma = {math.degrees(3 * noise):.3g} deg); its metrics would measure the noise")
    return step


def cmd_tune(args, parser) -> int:
    from uuvctl.core.control import Limits
    from uuvctl.app import plots
    from uuvctl.sim import tuning

    vehicle = _vehicle(args, parser)
    step = _target_step(args, parser)
    mode = _mode(args.mode, step.is_attitude)
    # The gains the step exercises vary by default; the others stay at the thesis' values.
    kx = args.kx if args.kx is not None else ((0.0,) if step.is_attitude else tuning.parse_range("5:40:8"))
    args.c = args.c if args.c is not None else (tuning.parse_range("5:40:8") if step.is_attitude else (20.0,))
    limits = Limits(args.max_force, args.max_torque)
    thr = _thrusters(args, parser, vehicle)
    if thr is not None and limits.active:
        parser.error("--max-force/--max-torque are for the ideal wrench; on thrusters the thrusters set the limits")
    try:
        result = tuning.sweep(vehicle, step, args.c, args.kd, kx, mode, args.duration, args.dt, args.rate,
                              limits, args.max_overshoot, thrusters=thr)
    except ValueError as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:  # the grid flies as one batch: there is nothing partial to keep
        print("uuvctl tune: interrupted (Ctrl-C) before the sweep ended; nothing was written", file=sys.stderr)
        return 130
    out = args.out or Path("runs") / time.strftime("tune-%Y%m%d-%H%M%S")
    rows = [cand.as_dict(result.angular) for cand in result.candidates]
    pick = None if result.best is None else result.candidates[result.best]
    try:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "tune.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        doc = {"vehicle": vehicle.name, "step": step.name, "mode": mode.name, "control_rate_hz": args.rate,
               "duration_s": args.duration, "max_overshoot_pct": args.max_overshoot,
               "thrust_limits": {"force_N": args.max_force, "torque_Nm": args.max_torque}, **_actuation_doc(thr),
               "combinations": len(rows), "meeting_the_bounds": sum(r["meets_bounds"] for r in rows),
               "pick": None if pick is None else rows[result.best]}
        (out / "tune.json").write_text(json.dumps(doc, indent=2) + "\n")
        # The map: settling over Kd and c, or over Kd and Kx when only Kx varies
        # (a position step); the other gain at the pick's value.
        row_name = "Kx" if len(args.c) == 1 and len(kx) > 1 else "c"
        row_values, fixed_name = (kx, "c") if row_name == "Kx" else (args.c, "Kx")
        ref = pick or result.candidates[0]
        fixed = getattr(ref, fixed_name)
        settle = np.full((len(row_values), len(args.kd)), np.nan)
        for cand in result.candidates:
            if getattr(cand, fixed_name) == fixed and cand.meets:
                settle[row_values.index(getattr(cand, row_name)), args.kd.index(cand.Kd)] = cand.metrics.settling_time_s
        best_cell = None if pick is None else (row_values.index(getattr(pick, row_name)), args.kd.index(pick.Kd))
        limits_txt = "no thrust limits" if not limits.active else (
            f"thrust limits: force {f'{args.max_force:g} N' if args.max_force else 'none'}, "
            f"torque {f'{args.max_torque:g} N m' if args.max_torque else 'none'}")
        if thr is not None:
            limits_txt = f"on thrusters ({thr.drive.mode}, {thr.drive.voltage:g} V)"
        plots.save_gain_map(out / "tune.png", row_values, args.kd, settle, best_cell,
                            f"{vehicle.name}, {step.name}, {fixed_name} = {fixed:g} {plots.GAIN_UNITS[fixed_name]}, "
                            f"overshoot <= {args.max_overshoot:g} %, {limits_txt}", row_name,
                            f"blank: overshoots {args.max_overshoot:g} % or does not settle within "
                            f"{args.duration:g} s")
        if pick is not None:
            traj, title = result.trajectories, f"Kx {pick.Kx:g}, c {pick.c:g}, Kd {pick.Kd:g}"
            if result.angular:
                plots.save_quaternion_response(out / "response.png", traj.t, traj.q[:, result.best], step.q_d,
                                               plots.metrics_title(title, rows[result.best]))
            else:
                plots.save_path(out / "response.png", traj.x[:, result.best],
                                np.broadcast_to(step.x_d, traj.x[:, result.best].shape),
                                plots.metrics_title(title, rows[result.best]))
    except OSError as exc:
        print(f"uuvctl tune: cannot write to {out}: {exc}", file=sys.stderr)
        return 1
    print(f"{len(rows)} combinations, {doc['meeting_the_bounds']} settle within {args.max_overshoot:g} % overshoot")
    if pick is None:
        print("no combination meets the bounds; widen the grid or the bounds")
    else:
        print(f"pick: Kx = {pick.Kx:g}, c = {pick.c:g}, Kd = {pick.Kd:g}: "
              + _summary_line("", rows[result.best]).strip(": ")
              + "; " + _peak_text(pick.peak_force, args.max_force, "force", "N")
              + ", " + _peak_text(pick.peak_torque, args.max_torque, "torque", "N m")
              + (f"; thrusters saturated {pick.time_saturated_s:.3f} s" if thr is not None else ""))
    print(f"wrote {out}")
    return 0


THRUSTER_OPTIONS = ("voltage", "allocation", "failed", "thruster_lag")


def _thrusters(args, parser, vehicle, always: bool = False):
    """The thruster flight of ``--actuation thrusters`` (or ``always``); None on the ideal wrench."""
    if args.actuation != "thrusters" and not always:
        given = [o for o in THRUSTER_OPTIONS if getattr(args, o) is not None]
        if given:
            parser.error(f"--{given[0].replace('_', '-')} is for flying on thrusters: add --actuation thrusters")
        return None
    from uuvctl.app.thrusters import parse_failed
    from uuvctl.sim.thruster_plant import thrusters

    try:
        failed = [i + 1 for i in parse_failed(args.failed, len(vehicle.thrusters))]
        return thrusters(vehicle, voltage=args.voltage, mode=args.allocation or "direction",
                         failed=failed, time_constant=args.thruster_lag or 0.0)
    except ValueError as exc:
        parser.error(f"thrusters: {exc}")


def _peak_text(peak: float, limit: float | None, what: str, unit: str) -> str:
    """The law's largest demand against the thrust limit: a demand above the
    limit was cut to it, never delivered."""
    if limit is not None and peak > limit:
        return f"peak {what} asked for {peak:.1f} {unit}, limited to {limit:g} {unit}"
    return f"peak {what} {peak:.1f} {unit}"


def cmd_step(args, parser) -> int:
    from uuvctl.core.control import Gains
    from uuvctl.sim.scenarios import PATH_GAINS, SCENARIOS, STEP_GAINS, run_step
    from uuvctl.sim.simulator import Noise

    vehicle = _vehicle(args, parser)
    if args.attitude_noise < 0:
        parser.error("--attitude-noise: must be >= 0")
    if args.scenario:
        if args.yaw is not None or args.roll or args.pitch or args.x or args.y or args.z:
            parser.error("--scenario replaces --roll/--pitch/--yaw/--x/--y/--z; give one or the other")
        steps = SCENARIOS[args.scenario]
    else:
        steps = (_target_step(args, parser),)
    defaults = STEP_GAINS if all(s.is_attitude for s in steps) else PATH_GAINS
    for arg, name in (("kx", "gains.position"), ("c", "gains.attitude"), ("kd", "gains.damping")):
        if getattr(args, arg) is None:
            setattr(args, arg, defaults[name])
    try:
        gains = Gains(Kx=args.kx, c=args.c, Kd=args.kd)
    except ValueError as exc:
        parser.error(str(exc))
    # The realism test flies every step on the ideal wrench and on thrusters.
    if args.scenario == "table4.2":
        flights = [("wrench", None), ("thrusters", _thrusters(args, parser, vehicle, always=True))]
    else:
        flights = [(args.actuation, _thrusters(args, parser, vehicle))]
    out = args.out or Path("runs") / time.strftime("step-%Y%m%d-%H%M%S")
    noise = Noise(attitude=math.radians(args.attitude_noise))
    extra = {"duration_s": args.duration, "dt_s": args.dt, "control_rate_hz": args.rate,
             "attitude_noise_deg": args.attitude_noise}
    results = []
    try:
        for step in steps:
            mode = _mode(args.mode, step.is_attitude)
            gains_doc = ({"kx": args.kx, "c": args.c, "kd": args.kd} if step.gains is None
                         else dict(zip(("kx", "c", "kd"), step.gains)))
            for actuation, thr in flights:
                result = run_step(vehicle, step, gains, args.duration, mode, args.dt, args.rate, noise=noise,
                                  thrusters=thr)
                target = out if len(steps) == 1 else out / step.name.replace(" ", "_")
                if len(flights) > 1:
                    target = target / actuation
                doc = _write_step(target, result, gains_doc, vehicle.name, mode, {**extra, **_actuation_doc(thr)})
                results.append((result, doc))
                label = step.name if len(flights) == 1 else f"{step.name}, {actuation}"
                print(_summary_line(label, doc, args.duration), flush=True)
        if len(results) > 1:
            _write_summary(out, args.scenario, results, vehicle.name, [a for a, _ in flights])
    except KeyboardInterrupt:
        if len(results) > 1:
            _write_summary(out, args.scenario, results, vehicle.name, [a for a, _ in flights])
        flown = f"{len(results)} of {len(steps) * len(flights)} flights"
        print(f"uuvctl step: interrupted (Ctrl-C); kept {out if results else 'nothing'} ({flown} written)",
              file=sys.stderr)
        return 130
    except ValueError as exc:  # e.g. a control period that is not a whole number of dt
        parser.error(str(exc))
    except OSError as exc:
        print(f"uuvctl step: cannot write to {out}: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0


def _actuation_doc(thr) -> dict:
    """How a flight reached the plant, for metrics.json."""
    if thr is None:
        return {"actuation": "wrench"}
    return {"actuation": "thrusters", "voltage_V": thr.drive.voltage, "allocation": thr.drive.mode,
            "failed_thrusters": list(thr.drive.failed), "thruster_time_constant_s": thr.plant.lag.time_constant}


def _fmt(value, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def _summary_line(name: str, doc: dict, duration: float | None = None) -> str:
    """One line of figures; a step with both targets gives its position's,
    then its attitude's, each in its own units."""
    sets = [(k, doc[k]) for k in ("position", "attitude") if k in doc] or [("", doc)]
    parts = []
    for label, figures in sets:
        unit = "deg" if "steady_state_error_deg" in figures else "m"
        text = f"{label + ': ' if len(sets) > 1 else ''}"
        if figures["rise_time_s"] is None and duration is not None:
            text += f"did not reach 90 % of the step within {duration:g} s"
        else:
            text += (f"rise {_fmt(figures['rise_time_s'], '6.3f')} s  "
                     f"overshoot {_fmt(figures['overshoot_pct'], '5.2f')} %  ")
            if figures["settling_time_s"] is None and duration is not None:
                text += f"did not settle within {duration:g} s"
            else:
                text += f"settling {_fmt(figures['settling_time_s'], '6.3f')} s"
        text += f"  ss error {_fmt(figures[f'steady_state_error_{unit}'], '.2e')} {unit}"
        parts.append(text)
    return f"{name:>12}: " + "; ".join(parts)


SUMMARY_FIGURES = ("rise_time_s", "overshoot_pct", "settling_time_s", "steady_state_error_deg")


def _write_summary(out: Path, scenario: str, results, vehicle_name: str, flights: list[str]) -> None:
    """summary.csv, summary.png (the table) and responses.png of a scenario.
    Flown on more than one actuation, each figure gets a column per actuation
    (side by side) and the responses a row per actuation."""
    from uuvctl.app import plots

    by_step: dict[str, list] = {}
    for r, doc in results:
        by_step.setdefault(r.step.name, []).append(doc)
    if len(flights) == 1:
        header = ["step", *SUMMARY_FIGURES]
        rows = [[name] + [docs[0][h] for h in SUMMARY_FIGURES] for name, docs in by_step.items()]
    else:
        figures = SUMMARY_FIGURES + ("final_attitude_error_deg", "peak_torque_Nm")
        header = ["step", "kx", "c", "kd"] + [f"{h}_{a}" for h in figures for a in flights] + ["time_saturated_s"]
        rows = [[name] + [docs[0]["gains"][k] for k in ("kx", "c", "kd")] + [d[h] for h in figures for d in docs]
                + [next((d["thrusters"]["time_saturated_s"] for d in docs if "thrusters" in d), None)]
                for name, docs in by_step.items()]
    with open(out / "summary.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    if len(flights) == 1:
        g = results[0][1]["gains"]
        gains_txt = ", ".join(f"{n} = {g[k]} {plots.GAIN_UNITS[n]}" for n, k in (("Kx", "kx"), ("c", "c"), ("Kd", "kd")))
        # The figures as the command line prints them, under human labels with units.
        labels = ["step", "rise 10-90 % [s]", "overshoot [%]", "2 % settling [s]", "steady-state error [deg]"]
        specs = (".3f", ".2f", ".3f", ".1e")
        plots.save_table(
            out / "summary.png", labels,
            [[row[0]] + [_fmt(v, f) for v, f in zip(row[1:], specs)] for row in rows],
            f"{scenario} on {vehicle_name} ({gains_txt}{', on thrusters' if flights[0] == 'thrusters' else ''})",
        )
    else:
        plots.save_table(out / "summary.png", header, [[row[0]] + [_fmt(v, ".3g") for v in row[1:]] for row in rows],
                         f"{scenario} on {vehicle_name}: {' | '.join(flights)}, side by side")
    # One row of panels per actuation.
    order = sorted(range(len(results)), key=lambda i: i % len(flights))
    plots.save_response_grid(
        out / "responses.png",
        [(plots.metrics_title(r.step.name + ("" if len(flights) == 1 else f", {doc['actuation']}"), doc),
          r.trajectory.t, r.trajectory.q, r.step.q_d) for r, doc in (results[i] for i in order)],
    )


def _load_log(args, parser):
    from uuvctl.log.load import load_log

    try:
        return load_log(args.log, args.frames, args.ns)
    except (OSError, ValueError) as exc:
        parser.error(str(exc))


def _out_for(args, suffix: str) -> Path:
    if args.out:
        return args.out
    base = args.log if args.log.is_dir() else args.log.parent
    return base / f"{args.log.stem if not args.log.is_dir() else 'log'}_{suffix}"


def cmd_plot(args, parser) -> int:
    from uuvctl.app.report import describe, plot_log

    log = _load_log(args, parser)
    for line in describe(log):
        print(line)
    for path in plot_log(log, _out_for(args, "plots"), "pdf" if args.pdf else "png", say=print):
        print(f"wrote {path}")
    return 0


def cmd_compare(args, parser) -> int:
    from uuvctl.app.report import compare_log, describe

    vehicle = _vehicle(args, parser)
    log = _load_log(args, parser)
    for line in describe(log):
        print(line)
    gains = {k: v for k, v in (("Kx", args.kx), ("c", args.c), ("Kd", args.kd)) if v is not None}
    out = _out_for(args, "compare")
    try:
        doc = compare_log(log, vehicle, out, gains, "pdf" if args.pdf else "png")
    except ValueError as exc:
        parser.error(str(exc))
    d = doc["difference_simulated_minus_measured"]
    print(f"simulated minus measured: rise {_fmt(d['rise_time_s'], '+.3f')} s, overshoot "
          f"{_fmt(d['overshoot_pct'], '+.2f')} %, settling {_fmt(d['settling_time_s'], '+.3f')} s, "
          f"steady-state error {_fmt(d['steady_state_error_deg'], '+.3f')} deg")
    for name in ("compare.json", f"compare.{'pdf' if args.pdf else 'png'}"):
        print(f"wrote {out / name}")
    return 0


def cmd_vehicles(args, parser) -> int:
    from uuvctl.model.vehicle import load_vehicle, profile_names

    for name in profile_names():
        v = load_vehicle(name)
        print(f"{name:28s} m = {v.m:g} kg, W = {v.W:.2f} N, B = {v.B:.2f} N")
    return 0


def _thruster_setup(args, parser, vehicle):
    from uuvctl.app.thrusters import parse_failed

    if not vehicle.thrusters:
        parser.error(f"vehicle {vehicle.name!r} has no thrusters in its profile")
    try:
        failed = parse_failed(args.failed, len(vehicle.thrusters))
        if args.voltage is not None:
            vehicle.thruster_limits(args.voltage)
    except ValueError as exc:
        parser.error(str(exc))
    return failed


def cmd_thrusters(args, parser) -> int:
    from uuvctl.app import thrusters as thr

    args.vehicle = args.profile
    vehicle = _vehicle(args, parser)
    failed = _thruster_setup(args, parser, vehicle)
    try:
        doc = thr.report(vehicle, args.voltage, failed)
    except ValueError as exc:
        parser.error(str(exc))
    print(json.dumps(doc, indent=2) if args.json else thr.format_report(doc))
    if args.plot:
        path = thr.plot_attainable(vehicle, args.plot, args.voltage, failed)
        print(f"wrote {path}", file=sys.stderr if args.json else sys.stdout)
    return 0


def cmd_allocate(args, parser) -> int:
    from uuvctl.app.thrusters import allocate_file

    vehicle = _vehicle(args, parser)
    failed = _thruster_setup(args, parser, vehicle)
    try:
        done = allocate_file(vehicle, args.wrenches, args.out, failed, args.mode, args.voltage)
    except ValueError as exc:
        parser.error(str(exc))
    print(f"allocated {done['rows']} wrenches ({done['saturated']} saturated, {done['mode']} mode, "
          f"{done['voltage']:g} V); wrote {args.out}")
    if done["rank"] < 6:
        print(f"rank {done['rank']} of 6 with these thrusters failed: each wrench is given as its least-squares "
              "projection onto what is left; the rX..rN columns hold what is not given")
    return 0


#: Verbs that start ROS 2 nodes; their arguments go to rclpy (``--ros-args ...``).
ROS_VERBS = {
    "controller": ("uuvctl.ros.controller_node", "the controller node (topics and parameters: README)"),
    "simulator": ("uuvctl.ros.simulator_node", "the simulated vehicle node (odometry, /clock)"),
    "ardusub": ("uuvctl.ros.ardusub_node", "the ArduSub (BlueROV2) MAVLink bridge node (--install-guard: put "
                                           "the guard on the autopilot; --restore: put back the parameters "
                                           "a crashed pass-through bridge changed)"),
}

#: The few options of its own a node verb takes besides --ros-args.
NODE_OPTIONS = {"ardusub": ("--restore", "--install-guard")}


def node_help(verb: str, module) -> str:
    """``uuvctl controller|simulator --help``: the node's own description
    (topics), its parameters with their defaults, and how to pass them."""
    from uuvctl.ros.runtime import NAMESPACE_EPILOG

    lines = [f"usage: uuvctl {verb} [-h, --help] "
             "[--ros-args -r __ns:=/rov1 -p name:=value --params-file FILE ...]", "",
             module.__doc__.strip().replace("``", ""), "", "parameters [default]:"]
    width = max(len(name) for name in module.PARAMETERS)
    for name, (default, text) in module.PARAMETERS.items():
        shown = "unset" if default is None else json.dumps(default)
        lines.append(f"  {name:<{width}}  {text} [{shown}]")
    lines += ["", NAMESPACE_EPILOG]
    return "\n".join(lines)
#: The pilot station's tools (``uuvctl.ros.<verb>``; each parses its own arguments).
TOOL_MODULES = {"joy": "joy_node", "keyboard": "keyboard_node", "view": "view_node"}
PILOT_TOOLS = {
    "joy": "gamepad driver: sensor_msgs/Joy as joy_node publishes it, on SDL2",
    "keyboard": "terminal teleop: the same Joy layout from the keyboard",
    "view": "live view in Foxglove (WebSocket, port 8765), or a bag played back",
    "fly": "simulator + controller + pad + live view: fly the simulated ROV",
}


def main(argv: list[str] | None = None) -> int:
    """``uuvctl VERB ...``. Ctrl-C anywhere ends with exit code 130 and one
    line (the verbs that keep something say what), never a traceback."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _dispatch(argv)
    except KeyboardInterrupt:
        print(f"uuvctl {argv[0] if argv else ''}: interrupted (Ctrl-C)", file=sys.stderr)
        return 130


def _dispatch(argv: list[str]) -> int:
    ros_tools = ("demo", "record", "arm", "status", "param", *PILOT_TOOLS)
    if argv and (argv[0] in ros_tools or argv[0] in ROS_VERBS):
        try:
            importlib.import_module("rclpy")
            module = importlib.import_module(
                f"uuvctl.ros.{TOOL_MODULES.get(argv[0], argv[0])}" if argv[0] in ros_tools else ROS_VERBS[argv[0]][0])
        except ImportError as exc:
            print(f"uuvctl {argv[0]}: the ROS 2 runtime is not installed ({exc}); "
                  "install it with: pip install -e '.[ros]'", file=sys.stderr)
            return 1
        if argv[0] in ros_tools:
            return module.main(argv[1:])
        own = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
        if own and own[0] in ("-h", "--help"):
            print(node_help(argv[0], module))
            return 0
        if [a for a in own if a not in NODE_OPTIONS.get(argv[0], ())]:
            print(f"uuvctl {argv[0]}: unknown argument(s) {' '.join(own)}; the node takes ROS arguments "
                  f"only, after --ros-args (see uuvctl {argv[0]} --help)", file=sys.stderr)
            return 2
        return module.main([f"uuvctl {argv[0]}"] + argv[1:])
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    sub = parser._subparsers._group_actions[0].choices[args.command]  # the subcommand's parser, for its errors
    if unknown:  # the verb's usage, not the top level's (`step --yaww 90`)
        sub.error(f"unrecognized arguments: {' '.join(unknown)}")
    return args.func(args, sub)


if __name__ == "__main__":
    sys.exit(main())
