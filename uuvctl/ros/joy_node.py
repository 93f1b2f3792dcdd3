"""``uuvctl joy``: a gamepad driver without the ROS ``joy`` package. It
publishes ``joy`` (sensor_msgs/Joy) as ``joy_node`` does on Linux (the rules
are in :mod:`uuvctl.station.gamepad`), so the pad layouts in
``uuvctl/core/pads`` work with either driver.

    uuvctl joy [--list] [--device INDEX|NAME] [--virtual] [--ros-args ...]

Parameters, as joy_node's (defaults in brackets): ``device_id`` [0],
``device_name`` [""], ``deadzone`` [0.05], ``autorepeat_rate`` [20.0 Hz],
``coalesce_interval_ms`` [1], ``sticky_buttons`` [false]. ``--device``
sets ``device_id`` (a number) or ``device_name`` (anything else).

``--virtual`` attaches an SDL virtual pad (Xbox layout) and plays the
commands read from standard input on it (``axis I RAW``, ``button I 0|1``,
``hat I MASK``, ``unplug``, ``plug``; raw SDL values): a scripted pilot
through the real SDL code path, for tests and demonstrations without a pad.
"""

from __future__ import annotations

import argparse
import sys
import threading

from uuvctl.station import gamepad

PARAMETERS = {"device_id": 0, "device_name": "", "deadzone": gamepad.DEADZONE,
              "autorepeat_rate": gamepad.AUTOREPEAT_RATE, "coalesce_interval_ms": gamepad.COALESCE_INTERVAL_MS,
              "sticky_buttons": False}


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="uuvctl joy", description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="list the connected devices and exit")
    ap.add_argument("--device", help="device index or name (sets device_id or device_name)")
    ap.add_argument("--virtual", action="store_true",
                    help="attach an SDL virtual pad driven by commands on standard input")
    return ap, ap.parse_args(argv)


def print_devices(out=sys.stdout) -> int:
    devices = gamepad.list_devices()
    if not devices:
        print("no joystick connected", file=out)
    for d in devices:
        print(f"{d.index}: {d.name} ({d.axes} axes, {d.hats} hats, {d.buttons} buttons) guid {d.guid}", file=out)
    return 0


def _stdin_commands(pad: gamepad.Gamepad, virtual: gamepad.VirtualPad, log, stop: threading.Event) -> None:
    for line in sys.stdin:
        def apply(line=line):
            reason = virtual.command(line)
            if reason:
                log(f"virtual pad: {reason}")
        pad.run_later(apply)
    stop.wait()  # end of input: keep the pad as it is until stopped


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from sensor_msgs.msg import Joy

    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    ap, args = parse_args(own)
    try:
        if args.list:
            gamepad.init_sdl()
            return print_devices()
    except gamepad.GamepadError as exc:
        print(f"uuvctl joy: {exc}", file=sys.stderr)
        return 1
    overrides = {}
    if args.device is not None:
        overrides = {"device_id": int(args.device)} if args.device.isdigit() else {"device_name": args.device}

    runtime.init(["uuvctl joy", *ros_args])
    try:
        node = Node("joy_node")
        # Any type at declaration (``autorepeat_rate:=20`` is an integer); checked below.
        dynamic = ParameterDescriptor(dynamic_typing=True)
        values = {k: node.declare_parameter(k, overrides.get(k, v), dynamic).value for k, v in PARAMETERS.items()}
        log = node.get_logger().info
        try:
            for k in ("deadzone", "autorepeat_rate", "coalesce_interval_ms", "device_id"):
                if isinstance(values[k], bool) or not isinstance(values[k], (int, float)):
                    raise ValueError(f"{k}: must be a number, got {values[k]!r}")
            if not isinstance(values["sticky_buttons"], bool) or not isinstance(values["device_name"], str):
                raise ValueError("sticky_buttons must be a bool and device_name a string")
            settings = gamepad.JoySettings(float(values["deadzone"]), float(values["autorepeat_rate"]),
                                           values["coalesce_interval_ms"], values["sticky_buttons"])
            if int(values["device_id"]) != values["device_id"]:
                raise ValueError(f"device_id: must be an integer, got {values['device_id']}")
            device = values["device_name"] or int(values["device_id"])
            if isinstance(device, int) and device < 0:
                raise ValueError(f"device_id: must be >= 0, got {device}")
            pad = gamepad.Gamepad(settings, device, log=log)
            virtual = gamepad.VirtualPad() if args.virtual else None
        except (ValueError, TypeError) as exc:
            print(f"uuvctl joy: invalid parameter {exc}", file=sys.stderr)
            return 2
        except gamepad.GamepadError as exc:
            print(f"uuvctl joy: {exc}", file=sys.stderr)
            return 1
        pub = node.create_publisher(Joy, "joy", 10)  # joy_node's QoS: reliable, depth 10
        stop = threading.Event()
        if virtual is not None:
            virtual.plug()
            threading.Thread(target=_stdin_commands, args=(pad, virtual, log, stop), daemon=True).start()

        def sdl_loop():
            msg = Joy()
            msg.header.frame_id = "joy"
            while not stop.is_set():
                if pad.step():
                    msg.header.stamp = node.get_clock().now().to_msg()
                    msg.axes, msg.buttons = pad.axes, pad.buttons
                    pub.publish(msg)

        thread = threading.Thread(target=sdl_loop, name="sdl", daemon=True)
        thread.start()
        runtime.spin(node, stop=stop)
        stop.set()
        pad.wake()
        thread.join(timeout=2.0)
        if virtual is not None:
            virtual.unplug()
        pad.close()
        node.destroy_node()
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
