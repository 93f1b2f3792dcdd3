"""``uuvctl fly`` (and ``./run fly``): the whole simulated pilot station in one command.

It starts, as separate processes in the namespace ``--ns`` (by default the
first of /rov1, /rov2, ... that no other station or controller uses, so
that two stations never see each other):

- ``uuvctl simulator``: the simulated BlueROV2 Heavy on the wall clock,
  level and at rest where it floats (``Vehicle.floating_depth``: its hull
  submerged by W / B of its height), not at z = 0, half out of the water,
  where it dropped and bobbed;
  ``--depth Z`` starts it at another depth instead;
- ``uuvctl controller``, **disarmed**, attitude and depth hold on, the
  session log on (``OUT/session``);
- the pilot: ``uuvctl joy`` (a gamepad), or ``uuvctl keyboard`` in this
  terminal with ``--keyboard``;
- ``uuvctl view``: the live view for Foxglove on ``ws://127.0.0.1:PORT``;

prints what to press, and stops them all on Ctrl-C (or when one of them
exits), so that the controller closes its session log as usual.

    uuvctl fly [--keyboard] [--device INDEX|NAME] [--port 8765] [--depth Z] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from uuvctl.ros.supervisor import Supervisor

# The controller as a pilot wants it: the thesis' attitude gains (table 4.1)
# and a depth hold (Kx, Kd on heave as in the demo's path segment).
CONTROLLER = {
    "enable_controller": True, "linear_control_z": True,
    "gains.position": 20.0, "gains.attitude": 20.0, "gains.damping": [20.0, 20.0, 20.0, 5.0, 5.0, 5.0],
    "arming.required": True, "logging.enabled": True,
}
SIMULATOR = {"real_time_factor": 1.0, "rate": 50.0}
STOP_TIMEOUT = 8.0  # s for a process to stop on SIGINT before it is killed
# The controller writes the session workbook as it stops; a long session
# takes a while, and killing it then would leave only the journal.
LOG_WRITE_TIMEOUT = 300.0

PAD_HELP = """\
Pad (Xbox layout; DualShock: Options + Share, cross, circle):
  Start + Back   arm / disarm (the controller starts disarmed)
  left stick     surge (up = forward), sway        right stick   pitch, yaw
  RT / LT        dive / rise                       RB / LB       roll
  A              level the attitude setpoint       B             start / stop a log interval
  Y / X          stick gain +/- 10 %
Release a stick and the vehicle holds where it stopped."""


def start_depth(vehicle) -> float:
    """z [m, NED] the station's vehicle starts at: where it floats at rest
    (W = B_s, level), so that it neither bobs at the surface nor drifts at the
    start; 0 (the surface) for a vehicle that sinks or has no hull."""
    z = vehicle.floating_depth()
    return 0.0 if z is None else z


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="uuvctl fly", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 1)[1].split("\n\n    uuvctl fly")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--keyboard", action="store_true", help="fly with the keyboard in this terminal instead of a pad")
    ap.add_argument("--device", help="pad: device index or name [0]")
    ap.add_argument("--virtual-pad", action="store_true",
                    help="pad: an SDL virtual pad driven by commands on standard input (see uuvctl joy -h)")
    ap.add_argument("--port", type=int, default=8765, help="live view WebSocket port [%(default)s]; 0 picks one")
    ap.add_argument("--ns", help="vehicle namespace [the first of /rov1, /rov2, ... that is free]")
    ap.add_argument("--vehicle", default="bluerov2_heavy", help="vehicle profile [%(default)s]")
    ap.add_argument("--depth", type=float, metavar="Z",
                    help="start depth [m] (NED z of the body origin, >= 0) [where the vehicle floats at rest; "
                         "the surface for one that sinks]")
    ap.add_argument("--out", type=Path, help="output directory: session log and process logs [runs/fly-<timestamp>]")
    args = ap.parse_args(argv)
    if args.keyboard and (args.device or args.virtual_pad):
        ap.error("--keyboard flies without a pad: drop --device / --virtual-pad")
    if not 0 <= args.port <= 65535:
        ap.error("--port must be in 0..65535")
    from uuvctl.model.vehicle import ProfileError, load_vehicle

    try:
        vehicle = load_vehicle(args.vehicle)
    except ProfileError as exc:
        ap.error(f"--vehicle: {exc}")
    if args.depth is not None and not (math.isfinite(args.depth) and args.depth >= 0):
        ap.error(f"--depth must be a finite depth >= 0 m (NED z, the surface at 0), got {args.depth}")
    args.start_z = start_depth(vehicle) if args.depth is None else args.depth
    if args.ns is not None:
        args.ns = "/" + args.ns.strip("/")
        if args.ns == "/" or not all(p.isidentifier() for p in args.ns.strip("/").split("/")):
            ap.error(f"--ns: not a ROS namespace: {args.ns!r}")
    return args


def free_namespace() -> str:
    """The first of /rov1, /rov2, ... with no simulator or controller in it."""
    from uuvctl.ros import runtime

    with runtime.tool_node(["uuvctl fly"], "uuvctl_fly") as node:
        time.sleep(runtime.DISCOVERY)  # what discovery finds by then
        taken = {ns for name, ns in node.get_node_names_and_namespaces() if name in ("simulator", "controller")}
    k = 1
    while f"/rov{k}" in taken:
        k += 1
    return f"/rov{k}"


def _waiting_for_pad(log: Path) -> str | None:
    """uuvctl joy's 'waiting for joystick ...' line, if it logged one."""
    text = log.read_text(errors="replace") if log.exists() else ""
    for line in text.splitlines():
        if "waiting for joystick" in line:
            return line[line.index("waiting for joystick"):]
    return None


def wait_for_view(log: Path, proc: subprocess.Popen, timeout: float = 30.0) -> str | None:
    import re

    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        m = re.search(r"ws://[\w.]+:\d+", log.read_text() if log.exists() else "")
        if m:
            return m.group(0)
        time.sleep(0.1)
    return None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = args.out or Path("runs") / time.strftime("fly-%Y%m%d-%H%M%S")
    if args.ns is None:
        args.ns = free_namespace()
    station = Supervisor(out / "logs", ns=args.ns, stop_timeout=STOP_TIMEOUT)
    stop = threading.Event()
    interrupted = []

    def on_signal(signum, _frame):
        interrupted.append(signum)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        station.start("simulator", ["simulator"], {**SIMULATOR, "vehicle": args.vehicle,
                                                   "initial_position": [0.0, 0.0, args.start_z]})
        station.start("controller", ["controller"], {**CONTROLLER, "vehicle": args.vehicle,
                                                     "logging.directory": str(out / "session")},
                      stop_timeout=LOG_WRITE_TIMEOUT,
                      stop_note="uuvctl fly: waiting for the controller to write the session log ...")
        view = station.start("view", ["view", "--port", str(args.port), "--vehicle", args.vehicle])
        url = wait_for_view(out / "logs" / "view.log", view)
        print(f"uuvctl fly: simulator (start depth {args.start_z:.3f} m), controller (disarmed) and live view "
              f"running in {args.ns}; logs in {out}")
        print(f"live view: {url or 'not started, see ' + str(out / 'logs' / 'view.log')} -- in Foxglove: "
              "Open connection -> Foxglove WebSocket, then import config/foxglove_layout.json")
        if args.keyboard:
            print("keyboard: arm with m, the keys are shown below; Esc or Ctrl-C stops everything", flush=True)
            station.start("keyboard", ["keyboard"], foreground=True)
        else:
            pad = ["joy"] + (["--device", args.device] if args.device else []) \
                + (["--virtual"] if args.virtual_pad else [])
            station.start("joy", pad, stdin=None if args.virtual_pad else subprocess.DEVNULL)
            print(PAD_HELP)
            print("Ctrl-C stops everything.", flush=True)
        pad_said = args.keyboard
        while not stop.wait(0.2):
            if not pad_said:  # the pad's state belongs on the pilot's terminal, not only in joy.log
                line = _waiting_for_pad(out / "logs" / "joy.log")
                if line:
                    print(f"uuvctl fly: no pad yet ({line}); plug one in (it is picked up when it comes), "
                          "or fly with --keyboard or --virtual-pad", file=sys.stderr, flush=True)
                    pad_said = True
            ended = station.exited()
            if ended is not None:
                name, rc = ended
                if rc != 0 or name != "keyboard":
                    log = out / "logs" / f"{name}.log"
                    lines = log.read_text().strip().splitlines() if log.exists() else []
                    why = f": {lines[-1]}" if rc != 0 and lines else ""
                    print(f"uuvctl fly: {name} exited with code {rc}{why}; see {out / 'logs'}", file=sys.stderr)
                    code = 1
                break
    finally:
        print("uuvctl fly: stopping ...", flush=True)
        station.stop()
        for s, h in previous.items():
            signal.signal(s, h)
    session = out / "session"
    logs = sorted(session.rglob("*.xlsx")) if session.exists() else []
    print(f"uuvctl fly: session log {logs[0] if logs else 'not written (see ' + str(out / 'logs') + ')'}")
    if signal.SIGINT in interrupted and code == 0:
        print(f"uuvctl fly: interrupted (Ctrl-C); kept {out}: the session log and the processes' logs",
              file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
