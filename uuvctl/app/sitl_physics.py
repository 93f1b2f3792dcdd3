"""``uuvctl sitl-physics``: the simulator's vehicle as ArduPilot SITL's JSON
physics backend (lock step: SITL's clock is the physics' clock). No ROS."""

from __future__ import annotations

import argparse
import select
import socket
import time

from uuvctl.app.args import vehicle_arg
from uuvctl.core.config import number
from uuvctl.sim import parameters as plant_parameters
from uuvctl.sim import sitl_json
from uuvctl.sim.parameters import PARAMETERS

#: ``uuvctl simulator``'s parameters this verb takes, as ``--name-with-dashes``.
SHARED = ("initial_position", "initial_rpy_deg", "current", "surface", "noise.position", "noise.attitude",
          "noise.linear_velocity", "noise.angular_velocity", "seed", "thrusters.voltage", "thrusters.failed",
          "thrusters.time_constant", "thrusters.slew_rate")
REPORT_PERIOD = 5.0  # wall s between two reports of refused frames
RESEND_GUARD = 0.5  # wall s: SITL resends a frame after 1 s without an answer


def flag(name: str) -> str:
    return "--" + name.replace(".", "-").replace("_", "-")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sitl-physics", help="the simulated vehicle as ArduPilot SITL's JSON physics (ardusub --model JSON)",
        description="Answer ArduSub SITL's servo frames (ardusub --model JSON:ADDRESS -I N) with the simulator's "
                    "vehicle: one step of 1/frame_rate per frame, in lock step.",
        epilog="Frames are SITL's: world NED, body FRD; where the simulator's parameter says 'the message "
               "convention', read NED. Options are uuvctl simulator's parameters of the same name, with the same "
               "checks.")
    p.add_argument("--vehicle", default=PARAMETERS["vehicle"][0], help="vehicle profile name or YAML path "
                                                                       "[%(default)s]")
    p.add_argument("-I", "--instance", type=int, default=0,
                   help="SITL's instance number (its -I): listen on UDP 9002 + 10 I [%(default)s]")
    p.add_argument("--address", default="127.0.0.1", help="address to listen on: SITL's --model JSON:ADDRESS "
                                                          "[%(default)s]")
    p.add_argument("--pace-port", type=int, default=0, metavar="PORT",
                   help="also hold SITL's clock to the grants a pacer (the ardusub bridge's pace_port) sends to "
                        "this UDP port on --address, so that the loop through ROS is in lock step too; 0: off "
                        "[%(default)s]")
    for name in SHARED:
        default, text = PARAMETERS[name]
        kw: dict = {"dest": name}
        if isinstance(default, bool):
            kw.update(action=argparse.BooleanOptionalAction, default=default)
        elif isinstance(default, list):  # one vehicle: the fleet's part of the text does not apply
            text = text.split("; for a fleet")[0]
            kw.update(nargs=len(default), type=float, default=default,
                      metavar=("ROLL", "PITCH", "YAW") if "rpy" in name else ("N", "E", "D"))
        elif name == "thrusters.failed":
            kw.update(nargs="+", type=int, default=None, metavar="MOTOR")
        elif name == "thrusters.voltage":
            text = text + "; default: the profile's thruster_voltage"
            kw.update(type=float, default=None, metavar="V")
        else:
            kw.update(type=type(default), default=default, metavar="N" if name == "seed" else "VALUE")
        shown = "" if kw["default"] is None else f" [{kw['default']}]".replace("%", "%%")
        p.add_argument(flag(name), help=text.replace("%", "%%") + shown, **kw)
    p.set_defaults(func=run, parser=p)


def physics_from(args, vehicle) -> sitl_json.Physics:
    """The backend of the options, through the simulator's checks (ValueError naming the option's parameter)."""
    v = {name: getattr(args, name) for name in SHARED}
    v["fleet_spacing"] = PARAMETERS["fleet_spacing"][0]  # one vehicle: unused, but checked
    if v["thrusters.voltage"] is None:
        v["thrusters.voltage"] = vehicle.thruster_voltage
    plant = plant_parameters.thruster_plant(v, vehicle)
    x0, q0 = plant_parameters.start_poses(v, 1)
    noise = plant_parameters.noise(v)
    seed = int(number(v, "seed", 0.0, 2.0**63))
    return sitl_json.Physics(vehicle, plant, x0[0], q0[0], plant_parameters.current(v), plant_parameters.surface(v),
                             noise, seed)


def run(args, parser) -> int:
    vehicle = vehicle_arg(args, parser)
    try:
        physics = physics_from(args, vehicle)
        port = sitl_json.port(args.instance)
    except ValueError as exc:
        name = str(exc).split(":")[0]  # the parameter's name: say the option's
        parser.error(flag(name) + str(exc)[len(name):] if name in SHARED else str(exc))
    if not 0 <= args.pace_port <= 65535:
        parser.error(f"--pace-port: a UDP port 1..65535, or 0 for none, got {args.pace_port}")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pace_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if args.pace_port else None
    try:
        sock.bind((args.address, port))
        if pace_sock is not None:
            pace_sock.bind((args.address, args.pace_port))
    except OSError as exc:
        print(f"uuvctl sitl-physics: cannot listen on {args.address}:{port}"
              f"{f' and {args.pace_port}' if args.pace_port else ''} ({exc}); is another physics there?", flush=True)
        return 1
    plant = physics.plant
    print(f"sitl-physics: {vehicle.name} on {plant.n} thrusters at {plant.voltage:g} V, listening on "
          f"{args.address}:{port} for ardusub --model JSON:{args.address} -I{args.instance}", flush=True)
    if pace_sock is not None:
        print(f"sitl-physics: SITL's clock held to the grants on {args.address}:{args.pace_port}", flush=True)
    pace = None if pace_sock is None else Pacer(pace_sock)
    try:
        serve(sock, physics, pace=pace)
    except KeyboardInterrupt:
        held = "" if pace is None else (f"; held for grants at {pace.pace.holds_seen} steps, "
                                        f"{pace.pace.lapses} waits without one, {pace.refused} grants refused")
        rate = f", 1/{physics.steps / physics.t:.0f} s a step on average" if physics.t > 0 else ""
        print(f"sitl-physics: stopped after {physics.steps} steps ({physics.t:.1f} s simulated{rate}){held}",
              flush=True)
        raise
    finally:
        sock.close()
        if pace_sock is not None:
            pace_sock.close()
    return 0


class Pacer:
    """The grants a pacer sends (:class:`sitl_json.Pace`), read from ``sock``."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock, self.pace, self.refused = sock, sitl_json.Pace(), 0

    def _read(self, timeout: float | None) -> bool:
        """Take the grants waiting (waiting up to ``timeout`` s for one); True if any came."""
        got = False
        if timeout is not None and not select.select([self.sock], [], [], timeout)[0]:
            return False
        while True:
            try:
                data = self.sock.recv(64, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return got
            try:
                self.pace.grant(sitl_json.parse_grant(data))
                got = True
            except ValueError:
                self.refused += 1

    def wait(self, t_next: float, say) -> None:
        """Until SITL may step to ``t_next`` (s): granted, or a lapse."""
        self._read(None)
        if self.pace.holds(t_next):
            self.pace.holds_seen += 1
        while self.pace.holds(t_next):
            if not self._read(sitl_json.PACE_TIMEOUT):
                self.pace.lapse()
                say(f"sitl-physics: no grant for {sitl_json.PACE_TIMEOUT:g} s at SITL time {t_next:.3f} s: "
                    "running free until the next")


def serve(sock: socket.socket, physics: sitl_json.Physics, say=None, pace: Pacer | None = None) -> None:
    """Answer SITL's servo frames on ``sock``, forever, one answer per step.

    SITL waits for one answer and resends its frame after a second without
    one; an answer too many would sit in its socket and keep it a frame
    behind for good. So only the newest datagram waiting is answered, and a
    resent frame only when our answer to it is older than RESEND_GUARD (it
    was lost). A refused frame gets no answer and changes nothing."""
    say = say or (lambda text: print(text, flush=True))
    peer, restarts, refused, said, sent = None, physics.restarts, 0, -REPORT_PERIOD, -RESEND_GUARD
    while True:
        waiting = [sock.recvfrom(4096)]
        while True:
            try:
                waiting.append(sock.recvfrom(4096, socket.MSG_DONTWAIT))
            except BlockingIOError:
                break
        data, addr = waiting[-1]
        try:
            frame = sitl_json.decode(data)
            if physics.is_resend(frame) and time.monotonic() - sent < RESEND_GUARD:
                continue  # sent before our answer reached SITL
            if pace is not None and not physics.is_resend(frame):
                if physics.is_restart(frame):
                    pace.pace.restart()
                else:
                    pace.wait(physics.t + 1.0 / max(frame.frame_rate, 1), say)
            reply = physics.answer(frame)
        except ValueError as exc:
            refused += 1
            if time.monotonic() - said >= REPORT_PERIOD:
                said = time.monotonic()
                say(f"sitl-physics: refused a frame from {addr[0]}:{addr[1]} ({exc}); {refused} so far; "
                    "no answer, nothing changed")
            continue
        if addr != peer:
            peer = addr
            # SITL's first frames ask for its default rate (1200 Hz), then for its SIM_RATE_HZ.
            say(f"sitl-physics: SITL at {addr[0]}:{addr[1]}, steps of 1/{frame.frame_rate} s in its first frame")
        if physics.restarts != restarts:
            restarts = physics.restarts
            say("sitl-physics: SITL restarted (frame_count went back): the vehicle starts again from the start "
                "pose")
        sock.sendto(reply, addr)
        sent = time.monotonic()
