"""``uuvctl arm``: arm or disarm a running controller through its ``arm``
service (std_srvs/SetBool), for installs without the ``ros2`` command line.

    uuvctl arm [--off] [--wait SECONDS] [--ros-args -r __ns:=/rov1]

The controller starts disarmed (zero wrench). Arming is refused while the
controller is enabled and its odometry is stale; ``--wait`` retries until
the estimate arrives. Exit codes: 0 done, 1 refused, 3 no controller
answered, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time

RETRY_PERIOD = 0.2  # s between refused attempts while waiting


class ArmError(RuntimeError):
    """No controller offered or answered the service in time."""


def call_arm(node, want: bool, timeout: float = 10.0, wait: float = 0.0, service: str = "arm",
             spin_once=None) -> tuple[bool, str]:
    """Ask the controller behind ``service`` (resolved in ``node``'s
    namespace) to arm (``want``) or disarm. A refusal is retried for
    ``wait`` seconds. Returns (success, the controller's message).
    ``spin_once`` replaces ``rclpy.spin_once(node)`` for callers that spin
    their own executor or check their own processes while waiting."""
    import rclpy
    from std_srvs.srv import SetBool

    spin_once = spin_once or (lambda: rclpy.spin_once(node, timeout_sec=0.05))
    client = node.create_client(SetBool, service)
    try:
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > end:
                ns = node.get_namespace()
                raise ArmError(f"no controller offers {node.resolve_service_name(service)} (looked in namespace "
                               f"{ns!r} for {timeout:g} s); a controller in another namespace needs "
                               f"--ros-args -r __ns:=/rov1, and one must be running "
                               f"(uuvctl controller, or the demo)")
            spin_once()
        give_up = time.monotonic() + wait
        while True:
            future = client.call_async(SetBool.Request(data=bool(want)))
            end = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > end:
                    raise ArmError(f"{node.resolve_service_name(service)} did not answer")
                spin_once()
            result = future.result()
            if result.success or time.monotonic() >= give_up:
                return bool(result.success), str(result.message)
            pause = time.monotonic() + RETRY_PERIOD
            while time.monotonic() < pause:
                spin_once()
    finally:
        node.destroy_client(client)


def main(argv: list[str] | None = None) -> int:
    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    ap = argparse.ArgumentParser(prog="uuvctl arm", description=__doc__.split("\n\n")[0],
                                 epilog=runtime.NAMESPACE_EPILOG)
    ap.add_argument("--off", action="store_true", help="disarm (always allowed, immediate)")
    ap.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="retry a refused arming for this long, e.g. until odometry arrives [%(default)s]")
    ap.add_argument("--timeout", type=float, default=10.0, metavar="S",
                    help="how long to look for the controller [%(default)s]")
    args = ap.parse_args(own)
    if not (args.wait >= 0 and args.timeout > 0):
        ap.error("--wait must be >= 0 and --timeout > 0")
    with runtime.tool_node(["uuvctl arm", *ros_args], "uuvctl_arm") as node:
        try:
            ok, message = call_arm(node, not args.off, args.timeout, args.wait)
        except ArmError as exc:
            print(f"uuvctl arm: {exc}", file=sys.stderr)
            return 3
    print(message)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
