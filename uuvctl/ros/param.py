"""``uuvctl param``: read and change a running node's parameters, for
installs without the ``ros2`` command line (``ros2 param get/set``).

    uuvctl param get NODE NAME [--ros-args -r __ns:=/rov1]
    uuvctl param set NODE NAME VALUE [--ros-args -r __ns:=/rov1]

NODE is the node's name, relative to the namespace (``controller``) or
absolute (``/rov1/controller``). VALUE is read as YAML, as ``ros2 param
set`` reads it: ``25``, ``25.0``, ``true``, ``"[20, 20, 30]"``. The node
validates the change and may refuse it with a reason, leaving its running
values unchanged. Exit codes: 0 done, 1 refused, 2 bad arguments, 3 no
such node answered.
"""

from __future__ import annotations

import argparse
import sys
import time

import yaml


class NodeNotFound(RuntimeError):
    pass


def call_service(node, srv_type, name: str, request, timeout: float, spin_once=None):
    """The answer of service ``name`` to ``request``; NodeNotFound if it is
    not offered, or does not answer, within ``timeout`` each."""
    import rclpy

    spin_once = spin_once or (lambda: rclpy.spin_once(node, timeout_sec=0.05))
    client = node.create_client(srv_type, name)
    try:
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > end:
                raise NodeNotFound(name)
            spin_once()
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > end + timeout:
                raise NodeNotFound(name)
            spin_once()
        return future.result()
    finally:
        node.destroy_client(client)


def set_parameters(node, target: str, params: dict, timeout: float = 10.0, spin_once=None) -> None:
    """Change ``params`` of the node ``target`` (its full name) in one
    request, as a program does what ``uuvctl param set`` does. Raises
    NodeNotFound if it does not answer within ``timeout``, ValueError with
    its reason if it refuses. ``spin_once`` replaces ``rclpy.spin_once``
    for callers that watch their own processes meanwhile."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
    for result in call_service(node, SetParameters, f"{target}/set_parameters", request, timeout, spin_once).results:
        if not result.successful:
            raise ValueError(result.reason or "no reason given")


def parse_value(text: str):
    """A YAML scalar or list, as ``ros2 param set`` takes it; a list of
    numbers is all floats when any is a float (ROS arrays have one type).
    A number YAML 1.1 reads as text (``1e3``, ``1e308``: no dot) is a number."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"not a YAML value: {text!r} ({exc.problem})") from None
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            pass
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 for v in value):
        if any(isinstance(v, float) for v in value):
            value = [float(v) for v in value]
    if value is None or isinstance(value, dict):
        raise ValueError(f"not a parameter value: {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    from uuvctl.ros import runtime

    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = runtime.split_ros_args(argv)
    ap = argparse.ArgumentParser(prog="uuvctl param", description=__doc__.split("\n\n")[0],
                                 epilog=runtime.NAMESPACE_EPILOG)
    sub = ap.add_subparsers(dest="action", required=True)
    get = sub.add_parser("get", help="print a parameter's value", epilog=runtime.NAMESPACE_EPILOG)
    get.add_argument("node", help="node name (controller, or /rov1/controller)")
    get.add_argument("name", help="parameter name (gains.attitude)")
    put = sub.add_parser("set", help="change a parameter (the node may refuse, with its reason)",
                         epilog=runtime.NAMESPACE_EPILOG)
    put.add_argument("node", help="node name (controller, or /rov1/controller)")
    put.add_argument("name", help="parameter name (gains.attitude)")
    put.add_argument("value", help="value, read as YAML (25.0, true, '[20, 20, 30]')")
    for p in (get, put):
        p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                       help="how long to look for the node [%(default)s]")
    args = ap.parse_args(own)
    if not args.timeout > 0:
        ap.error("--timeout must be > 0")
    value = None
    if args.action == "set":
        try:
            value = parse_value(args.value)
        except ValueError as exc:
            ap.error(str(exc))
    with runtime.tool_node(["uuvctl param", *ros_args], "uuvctl_param") as node:
        target = node.resolve_service_name(args.node)  # the node's full name, in our namespace
        try:
            names = call_service(node, ListParameters, f"{target}/list_parameters", ListParameters.Request(),
                          args.timeout).result.names
            if args.name not in names:
                print(f"uuvctl param: {target} has no parameter {args.name!r}{runtime.closest(args.name, names)}",
                      file=sys.stderr)
                return 1
            if args.action == "get":
                res = call_service(node, GetParameters, f"{target}/get_parameters",
                            GetParameters.Request(names=[args.name]), args.timeout)
                if not res.values or res.values[0].type == 0:  # PARAMETER_NOT_SET
                    print(f"uuvctl param: {target} has no parameter {args.name!r}", file=sys.stderr)
                    return 1
                print(parameter_value_to_python(res.values[0]))
                return 0
            msg = Parameter(args.name, value=value).to_parameter_msg()
            res = call_service(node, SetParameters, f"{target}/set_parameters",
                        SetParameters.Request(parameters=[msg]), args.timeout)
        except NodeNotFound:
            print(f"uuvctl param: no node {target} answered within {args.timeout:g} s (looked in namespace "
                  f"{node.get_namespace()!r}; a node in another namespace needs --ros-args -r __ns:=/rov1, "
                  "or give its full name)", file=sys.stderr)
            return 3
        result = res.results[0]
        if not result.successful:
            print(f"refused: {result.reason or 'no reason given'}")
            return 1
        print(f"set {args.name} = {value!r} on {target}")
        return 0


if __name__ == "__main__":
    sys.exit(main())
