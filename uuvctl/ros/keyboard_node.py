"""``uuvctl keyboard``: terminal teleop in the style of
``teleop_twist_keyboard``, publishing ``joy`` (sensor_msgs/Joy) in a pad's
layout (``--pad``, the Xbox pad by default) so that the controller flies as
with that pad. The keys and the release rule are in
:mod:`uuvctl.station.keyboard`; ``h`` shows the help screen.

    uuvctl keyboard [--pad xbox] [--deflection 0.5] [--ros-args -r __ns:=/rov1]

It publishes on every change and, like joy_node, at ``--rate`` Hz [20]
while nothing changes.
"""

from __future__ import annotations

import argparse
import os
import select
import sys
import termios
import time
import tty

from uuvctl.core.teleop import PadError, load_pad
from uuvctl.station import keyboard as kb

ROLE_PRESS = 0.15  # s a role's buttons stay pressed after its key: long enough for a 40 Hz controller to see it


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="uuvctl keyboard", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pad", default="xbox", help="pad layout to publish: name or YAML path [%(default)s]")
    ap.add_argument("--deflection", type=float, default=0.5, help="stick deflection of a held key, 0-1 [%(default)s]")
    ap.add_argument("--rate", type=float, default=20.0, help="repeat rate while nothing changes, Hz [%(default)s]")
    ap.add_argument("--first-hold", type=float, default=0.6,
                    help="s a key counts as held after its press (the keyboard's repeat delay) [%(default)s]")
    ap.add_argument("--hold", type=float, default=0.1,
                    help="s a key counts as held after each repeat (the repeat interval) [%(default)s]")
    args = ap.parse_args(argv)
    if not (0 < args.deflection <= 1):
        ap.error("--deflection must be in (0, 1]")
    if not (0 < args.rate <= 1000):
        ap.error("--rate must be in (0, 1000] Hz")
    try:
        args.pad = load_pad(args.pad)
        args.keys = kb.KeyHold(args.first_hold, args.hold)
    except (PadError, ValueError) as exc:
        ap.error(str(exc))
    return args


class Terminal:
    """stdin in cbreak mode (keys one by one, no echo; Ctrl-C still signals)."""

    def __init__(self):
        self.fd = sys.stdin.fileno()
        self.saved = termios.tcgetattr(self.fd) if os.isatty(self.fd) else None

    def __enter__(self):
        if self.saved is not None:
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)

    def read(self, timeout: float) -> str:
        ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
        if not ready:
            return ""
        data = os.read(self.fd, 64)
        if not data:
            raise EOFError
        return data.decode(errors="ignore")


def show(text: str) -> None:
    sys.stdout.write(text.replace("\n", "\r\n"))
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import Joy

    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    args = parse_args(own)
    runtime.init(["uuvctl keyboard", *ros_args])
    node = Node("keyboard")
    pub = node.create_publisher(Joy, "joy", 10)
    msg = Joy()
    msg.header.frame_id = "keyboard"
    deflection, roles_until = args.deflection, {}
    last, last_pub, period = None, 0.0, 1.0 / args.rate
    show(kb.HELP.format(deflection=deflection))
    try:
        with Terminal() as term:
            while rclpy.ok():
                now = time.monotonic()
                wake = [last_pub + period, args.keys.next_change(), *roles_until.values()]
                for ch in term.read(min(t for t in wake if t is not None) - now):
                    now = time.monotonic()
                    if ch in kb.QUIT_KEYS:
                        raise KeyboardInterrupt
                    key = ch.lower() if ch.isalpha() else ch
                    if key in kb.DOF_KEYS:
                        args.keys.key(key, now)
                    elif key in kb.ROLE_KEYS:
                        roles_until[kb.ROLE_KEYS[key]] = now + ROLE_PRESS
                    elif key.isdigit():
                        deflection = (int(key) or 10) / 10.0
                        show(f"stick deflection {deflection:.0%}\n")
                    elif key == "h":
                        show(kb.HELP.format(deflection=deflection))
                now = time.monotonic()
                roles_until = {r: t for r, t in roles_until.items() if t >= now}
                command = {dof: sign * deflection for dof, sign in args.keys.held(now).items()}
                axes, buttons = kb.joy_for(args.pad, command, roles_until)
                if (axes, buttons) != last or now - last_pub >= period:
                    msg.header.stamp = node.get_clock().now().to_msg()
                    msg.axes, msg.buttons = axes, buttons
                    pub.publish(msg)
                    if (axes, buttons) != last:
                        held = ", ".join(f"{d} {v:+.1f}" for d, v in command.items()) or "sticks released"
                        show(f"\x1b[2K{held}{' | ' + ', '.join(roles_until) if roles_until else ''}\r")
                    last, last_pub = (axes, buttons), now
    except (KeyboardInterrupt, EOFError):
        pass
    finally:
        show("\n")
        if rclpy.ok():  # let go of every stick and button on the way out
            msg.axes, msg.buttons = kb.joy_for(args.pad, {})
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
