"""The ROS 2 workspace path, run for real: `colcon build` of this package into
a temporary workspace, then `ros2 launch`, `ros2 run`, `ros2 service` and
`ros2 param` from its install, as the docs page "In a ROS 2 workspace"
(docs/ros-workspace.md) runs them.

The launch system and the ros2 command line are not on PyPI: they come as
wheels built from the official ROS 2 Jazzy sources, a test peer found at
``../shared/ros2-launch-wheels`` next to the repository or at
``$UUVCTL_ROS2_LAUNCH_WHEELS``, and installed here into a temporary folder
(``--no-deps``; their PyPI dependencies come with the ``test`` extra). Where
they are absent these tests skip and say why. colcon comes from PyPI (the
``test`` extra).

Every command runs in a process group of its own and is stopped as a
terminal's Ctrl-C stops it (SIGINT to the group); each test checks by that
group's id that no process is left behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

# A colcon workspace and the ros2 launch system: a slow system test.
pytestmark = pytest.mark.workspace

ROOT = Path(__file__).resolve().parents[1]
WHEELS_ENV = "UUVCTL_ROS2_LAUNCH_WHEELS"

#: Exactly the commands of docs/ros-workspace.md ("In a ROS 2 workspace"); each is run below.
COMMANDS = {
    "build": "colcon build --packages-select uuvctl",
    "build_symlink": "colcon build --symlink-install --packages-select uuvctl",
    "source": "source install/setup.bash",
    "executables": "ros2 pkg executables uuvctl",
    "show_args_simulation": "ros2 launch uuvctl simulation.launch.py --show-args",
    "show_args_controller": "ros2 launch uuvctl controller.launch.py --show-args",
    "show_args_ardusub": "ros2 launch uuvctl ardusub.launch.py --show-args",
    "show_args_bluerov2": "ros2 launch uuvctl bluerov2.launch.py --show-args",
    "ardusub_launch": "ros2 launch uuvctl ardusub.launch.py connection:=udpin:0.0.0.0:14551 namespace:=/rov1",
    "bluerov2": "ros2 launch uuvctl bluerov2.launch.py connection:=udpin:0.0.0.0:14551 namespace:=/rov1 "
                "with_joy:=true",
    "simulation": "ros2 launch uuvctl simulation.launch.py with_joy:=true",
    "arm_rov1": 'ros2 service call /rov1/arm std_srvs/srv/SetBool "{data: true}"',
    "show_args_mission": "ros2 launch uuvctl mission.launch.py --show-args",
    "mission": "ros2 launch uuvctl mission.launch.py mission:=lawnmower real_time_factor:=2.0",
    "controller_launch": "ros2 launch uuvctl controller.launch.py odometry:=/CSEI/observer/odom with_joy:=true",
    "run": "ros2 run uuvctl controller --ros-args --params-file "
           "$(ros2 pkg prefix --share uuvctl)/config/controller.yaml -r odometry:=/CSEI/observer/odom",
    "uuvctl_arm": "ros2 run uuvctl uuvctl arm",
    "arm": 'ros2 service call /arm std_srvs/srv/SetBool "{data: true}"',
    "param_set": "ros2 param set --no-daemon --spin-time 4 /controller gains.attitude -5.0",
    "param_get": "ros2 param get --no-daemon --spin-time 4 /controller gains.attitude",
    "enable": "ros2 param set --no-daemon --spin-time 4 /controller enable_controller true",
}
LAUNCH_WITH_JOY = {"controller.launch.py": COMMANDS["controller_launch"],
                   "simulation.launch.py": COMMANDS["simulation"],
                   "mission.launch.py": COMMANDS["mission"] + " with_joy:=true",
                   "bluerov2.launch.py": COMMANDS["bluerov2"]}
#: The launch files with the ArduSub bridge, and the argument naming its parameter file.
BRIDGE_FILE_ARGUMENT = {"ardusub.launch.py": "params_file", "bluerov2.launch.py": "ardusub_params_file"}

START_TIMEOUT = 120.0  # s: a first start compiles the simulator's kernel; generous on a loaded 2-core machine


# -- process groups ---------------------------------------------------------------
def group_members(pgid: int) -> list[int]:
    """Live processes (zombies are dead) whose process group is ``pgid``,
    from /proc/<pid>/stat (fields after the command: state, ppid, pgrp)."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path("/proc", entry, "stat").read_text()
        except OSError:
            continue
        state, _ppid, pgrp = stat.rsplit(")", 1)[1].split()[:3]
        if int(pgrp) == pgid and state != "Z":
            members.append(int(entry))
    return members


def wait_group_empty(pgid: int, timeout: float) -> list[int]:
    end = time.monotonic() + timeout
    while (left := group_members(pgid)) and time.monotonic() < end:
        time.sleep(0.1)
    return left


class Shell:
    """A command run by bash in the workspace root after sourcing its
    install, in a new session: its process group id is its pid, and every
    process it starts (launch's nodes, ros2 run's executable) inherits it."""

    def __init__(self, ws: Path, env: dict, command: str, log: Path):
        self.command, self.log_path = command, log
        self._log = open(log, "w")
        self.proc = subprocess.Popen(
            ["bash", "-c", f"{COMMANDS['source']} && exec {command}"], cwd=ws, env=env,
            stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)
        self.pgid = self.proc.pid

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"`{self.command}` still running after {timeout} s:\n{self.output()}") from None

    def interrupt(self, timeout: float = 30.0) -> int:
        """Ctrl-C: SIGINT to the whole group, as a terminal sends it."""
        if self.proc.poll() is None:
            os.killpg(self.pgid, signal.SIGINT)
        return self.wait(timeout)

    def close(self) -> list[int]:
        """Stop whatever is still running; return the processes that had to
        be killed (none if the command cleaned up after itself)."""
        if self.proc.poll() is None:
            try:
                self.interrupt()
            except AssertionError:
                pass
        left = wait_group_empty(self.pgid, 10.0)
        if left:
            os.killpg(self.pgid, signal.SIGKILL)
            self.proc.poll()
        self._log.close()
        return left


@pytest.fixture
def shell(workspace, launch_system, tmp_path):
    """Factory: ``shell(key_or_command, prefixes=())`` starts a command (a
    key of COMMANDS or a command line) in the built workspace, with more
    packages installed in ``prefixes``. At the end every group is stopped,
    and a group that still had processes after its command ended fails the
    test."""
    started: list[Shell] = []

    def start(command: str, prefixes=()) -> Shell:
        command = COMMANDS.get(command, command)
        s = Shell(workspace.root, workspace.env(launch_system, prefixes), command,
                  tmp_path / f"cmd{len(started)}.log")
        started.append(s)
        return s

    yield start
    leftovers = {s.command: s.close() for s in started}
    leftovers = {c: pids for c, pids in leftovers.items() if pids}
    assert not leftovers, f"processes left behind (killed): {leftovers}"


def run(shell, command: str, timeout: float = 60.0) -> tuple[int, str]:
    """Run a command to its end; its group must be empty once it has ended."""
    s = shell(command)
    rc = s.wait(timeout)
    left = wait_group_empty(s.pgid, 2.0)
    assert not left, f"`{s.command}` exited but left {left} running"
    return rc, s.output()


# -- the workspace --------------------------------------------------------------------
def find_wheels() -> Path | None:
    for candidate in (os.environ.get(WHEELS_ENV), ROOT.parent / "shared" / "ros2-launch-wheels"):
        if candidate and list(Path(candidate).glob("launch-*.whl")):
            return Path(candidate)
    return None


@pytest.fixture(scope="session")
def colcon():
    exe = shutil.which("colcon", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    if exe is None:
        pytest.skip("colcon is not installed (it comes with the test extra: pip install -e '.[test]')")
    return exe


@pytest.fixture(scope="session")
def launch_system(tmp_path_factory):
    """The ros2-launch wheels installed into a temporary folder."""
    wheels = find_wheels()
    if wheels is None:
        pytest.skip(f"the ROS 2 launch wheels are absent: neither ${WHEELS_ENV} nor "
                    f"{ROOT.parent / 'shared' / 'ros2-launch-wheels'} holds them")
    target = tmp_path_factory.mktemp("ros2-launch")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    "--no-deps", "--no-index", "--target", str(target), *map(str, sorted(wheels.glob("*.whl")))],
                   check=True, capture_output=True)
    return target


class Workspace:
    def __init__(self, root: Path):
        self.root = root

    @property
    def install(self) -> Path:
        return self.root / "install" / "uuvctl"

    def env(self, launch_system: Path | None = None, prefixes=()) -> dict:
        """A sourced ROS 2 Jazzy, as far as pip gives one: the runtime wheels
        and colcon in this venv (its ament index is under sys.prefix/share),
        the launch system and the ros2 command line, and ``prefixes`` (other
        packages)."""
        env = dict(os.environ)
        tools = [launch_system] if launch_system else []
        env["PATH"] = os.pathsep.join([*(str(t / "bin") for t in tools), str(Path(sys.executable).parent),
                                       env.get("PATH", "")])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [*map(str, tools), env.get("PYTHONPATH")]))
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*map(str, prefixes), sys.prefix, *map(str, tools)])
        env["ROS_LOG_DIR"] = str(self.root / "ros_log")
        return env


def make_workspace(tmp: Path) -> Workspace:
    """``src/uuvctl``: this repository's files as a clone has them."""
    shutil.copytree(ROOT, tmp / "src" / "uuvctl", ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "install", "log", "runs", "results", "*.egg-info", "__pycache__",
        ".pytest_cache", ".hypothesis"))
    return Workspace(tmp)


def colcon_build(ws: Workspace, command: str) -> subprocess.CompletedProcess:
    return subprocess.run(command.split(), cwd=ws.root, env=ws.env(), capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="session")
def workspace(colcon, tmp_path_factory):
    ws = make_workspace(tmp_path_factory.mktemp("ws"))
    built = colcon_build(ws, COMMANDS["build"])
    assert built.returncode == 0, built.stdout + built.stderr
    return ws


@pytest.fixture(scope="session")
def joy_package(tmp_path_factory):
    """A stand-in for the ROS package ``joy`` (not on PyPI): an install
    prefix with the package's ament index entry and a ``joy_node`` that
    publishes sensor_msgs/Joy on ``joy`` at 20 Hz, the right stick held
    half right (the Xbox layout: yaw right)."""
    prefix = tmp_path_factory.mktemp("joy")
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "joy").write_text("")
    (prefix / "lib" / "joy").mkdir(parents=True)
    node = prefix / "lib" / "joy" / "joy_node"
    node.write_text(f"""#!{sys.executable}
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Joy

rclpy.init(args=sys.argv)
node = rclpy.create_node("joy")
pub = node.create_publisher(Joy, "joy", 10)

def tick():
    msg = Joy()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.axes = [0.0, 0.0, 1.0, -0.5, 0.0, 1.0, 0.0, 0.0]  # triggers released, right stick half right
    msg.buttons = [0] * 11
    pub.publish(msg)

node.create_timer(0.05, tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
""")
    node.chmod(0o755)
    return prefix


# -- helpers on the graph -------------------------------------------------------------
def spin_until(node, predicate, timeout: float, also=None) -> bool:
    import rclpy

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if also is not None:
            also()
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def subscribers(node, topic: str) -> set[str]:
    return {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in node.get_subscriptions_info_by_topic(topic)}


def publishers(node, topic: str) -> set[str]:
    return {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in node.get_publishers_info_by_topic(topic)}


def yaw_deg(q) -> float:
    """ZYX yaw of a (w, x, y, z) quaternion (body to world)."""
    w, x, y, z = q
    return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def shipped(pattern: str) -> set[str]:
    return {p.name for p in ROOT.glob(pattern)}


# -- the tests ------------------------------------------------------------------------
def test_the_arm_hint_names_the_command_of_the_install():
    """In a workspace the uuvctl command is lib/uuvctl/uuvctl, off the PATH:
    the controller's log must point to `ros2 run uuvctl uuvctl arm`."""
    from uuvctl.ros.runtime import arm_command, arm_hint

    ws = arm_hint("/rov1", "/home/me/ros2_ws/install/uuvctl/lib/uuvctl/controller")
    assert "`ros2 run uuvctl uuvctl arm --ros-args -r __ns:=/rov1`" in ws
    assert "ros2 service call /rov1/arm std_srvs/srv/SetBool" in ws
    assert "`ros2 run uuvctl uuvctl arm`" in arm_hint("/", "/ws/install/uuvctl/lib/uuvctl/controller")
    pip = arm_hint("/rov1", "/home/me/uuvctl/.venv/bin/uuvctl")
    assert "`uuvctl arm --ros-args -r __ns:=/rov1`" in pip and "ros2" not in pip
    # Options go before --ros-args, which takes the rest of the line.
    assert (arm_command("/rov1", "--wait 10", "/ws/install/uuvctl/lib/uuvctl/controller")
            == "ros2 run uuvctl uuvctl arm --wait 10 --ros-args -r __ns:=/rov1")


def test_the_docs_page_shows_exactly_the_commands_these_tests_run():
    text = (ROOT / "docs" / "ros-workspace.md").read_text()
    section = re.match(r"# In a ROS 2 workspace\n(.*)", text, re.S)
    assert section, "docs/ros-workspace.md is no longer the page 'In a ROS 2 workspace'"
    blocks = re.findall(r"^```\n(.*?)^```", section.group(1), re.S | re.M)
    lines = [line.split("  #")[0].strip() for block in blocks for line in block.splitlines()]
    shown = {line for line in lines if line}
    assert shown == set(COMMANDS.values()), (
        f"on the page only: {shown - set(COMMANDS.values())}; tested only: {set(COMMANDS.values()) - shown}")


def test_colcon_build_installs_the_whole_package(workspace):
    share, lib = workspace.install / "share" / "uuvctl", workspace.install / "lib" / "uuvctl"
    assert {p.name for p in (share / "launch").iterdir()} == shipped("launch/*.launch.py")
    assert {p.name for p in (share / "config").iterdir()} == shipped("config/*")
    assert (share / "package.xml").read_text() == (ROOT / "package.xml").read_text()
    assert (workspace.install / "share" / "ament_index" / "resource_index" / "packages" / "uuvctl").is_file()
    for exe in ("controller", "simulator", "ardusub", "uuvctl"):
        assert os.access(lib / exe, os.X_OK)


def test_ros2_pkg_finds_the_executables(shell):
    rc, out = run(shell, "executables")
    assert rc == 0, out
    assert set(out.split("\n")) >= {"uuvctl controller", "uuvctl simulator", "uuvctl ardusub", "uuvctl uuvctl"}, out


def test_colcon_symlink_install_runs_the_sources(colcon, tmp_path):
    ws = make_workspace(tmp_path / "ws")
    built = colcon_build(ws, COMMANDS["build_symlink"])
    assert built.returncode == 0, built.stdout + built.stderr
    src = ws.root / "src" / "uuvctl"
    config = ws.install / "share" / "uuvctl" / "config" / "controller.yaml"
    assert config.is_symlink() and config.resolve() == src / "config" / "controller.yaml"
    # The installed environment imports the package from the sources, not from a copy.
    found = subprocess.run(["bash", "-c", f"{COMMANDS['source']} && python -c 'import uuvctl.ros.entry as m; "
                            "print(m.__file__)'"], cwd=ws.root, env=ws.env(), capture_output=True, text=True)
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()).resolve() == src / "uuvctl" / "ros" / "entry.py", found.stdout


def show_args(out: str) -> dict[str, tuple[str, str]]:
    """``--show-args`` output -> {name: (description, default)}."""
    return {m[0]: (m[1].strip(), m[2]) for m in
            re.findall(r"^\s+'([\w.]+)':\n(.*?)\n\s+\(default: '(.*?)'\)", out, re.S | re.M)}


def bridge_help() -> dict[str, object]:
    """`uuvctl ardusub --help`'s parameters: {name: default}."""
    out = subprocess.run([sys.executable, "-m", "uuvctl.cli", "ardusub", "--help"], capture_output=True, text=True,
                         check=True).stdout
    table = out.split("parameters [default]:\n", 1)[1].split("\n\n", 1)[0]
    rows = [line.split(None, 1) for line in table.splitlines()]  # "  name  text [default]"
    return {name: json.loads(rest.rsplit(" [", 1)[1][:-1]) for name, rest in rows}


@pytest.mark.parametrize("launch_file", sorted(shipped("launch/*.launch.py")))
def test_launch_arguments_are_described_with_defaults(launch_file, workspace, shell):
    rc, out = run(shell, f"show_args_{launch_file.split('.')[0]}")
    assert rc == 0, out
    args = show_args(out)
    assert args and "no description given" not in out, out
    assert all(desc for desc, _ in args.values()), args
    if launch_file in LAUNCH_WITH_JOY:
        assert args["with_joy"][1] == "false"
    if launch_file != "ardusub.launch.py":  # the controller's parameter file
        # The parameter file by the package's share path, so the launch works from any folder.
        shipped = "mission.yaml" if launch_file == "mission.launch.py" else "controller.yaml"
        assert args["params_file"][1] == str(workspace.install / "share" / "uuvctl" / "config" / shipped)
        assert Path(args["params_file"][1]).is_file()
    if launch_file in BRIDGE_FILE_ARGUMENT:
        # Every bridge parameter, by the name and with the default `uuvctl ardusub --help` gives.
        expected = bridge_help()
        assert {"connection", "allocation.mode", "thrusters.failed"} <= set(expected) <= set(args), args
        # An empty string is a default of its own (signing_key): YAML would read it as null.
        shown = {name: yaml.safe_load(args[name][1]) if args[name][1] != "" else "" for name in expected}
        assert shown == expected, (shown, expected)
        assert args[BRIDGE_FILE_ARGUMENT[launch_file]][1] == ""  # none: the bridge's own defaults


def test_every_launch_file_with_a_pad_is_checked_without_joy():
    assert set(LAUNCH_WITH_JOY) == {name for name in shipped("launch/*.launch.py")
                                    if "pilot_arguments()" in (ROOT / "launch" / name).read_text()}


@pytest.mark.parametrize("launch_file", sorted(LAUNCH_WITH_JOY))
def test_with_joy_without_joy_fails_before_starting_anything(launch_file, workspace, shell):
    s = shell(LAUNCH_WITH_JOY[launch_file])  # no joy package on AMENT_PREFIX_PATH
    rc = s.wait(60)
    out = s.output()
    assert rc != 0, out
    left = wait_group_empty(s.pgid, 5.0)  # a process on its way out is not left behind; an orphan outlives this
    assert not left, f"left behind: {left}\n{out}"
    assert "process started" not in out, out
    assert "package 'joy' not found" in out and "nothing was started" in out, out


@pytest.mark.parametrize("launch_file", sorted(shipped("launch/*.launch.py")))
def test_a_failing_node_ends_the_launch_with_an_error(launch_file, workspace, shell, tmp_path):
    bad = tmp_path / "bad.yaml"
    if launch_file in BRIDGE_FILE_ARGUMENT:  # the bridge refuses its file; the controller (if any) is stopped
        bad.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"rate": 1.0}}}))
        argument, reason = BRIDGE_FILE_ARGUMENT[launch_file], "invalid parameter rate: must be >= 10.0"
    else:
        bad.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"gains.attitude": -5.0}}}))
        argument, reason = "params_file", "gains.attitude: must be >= 0"
    s = shell(f"ros2 launch uuvctl {launch_file} {argument}:={bad} namespace:=/bad")
    rc = s.wait(START_TIMEOUT)  # before: the launch ran on, the simulator alone
    out = s.output()
    assert rc != 0, out
    assert reason in out and "exited with code 2" in out, out
    assert "Traceback" not in out, out  # the nodes it stopped, even mid start-up, end quietly
    assert not wait_group_empty(s.pgid, 5.0), out


def test_simulation_launch_flies_the_simulated_vehicle_with_the_pad(workspace, shell, joy_package, ros_node):
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    yaws, status = [], []
    subs = [ros_node.create_subscription(Odometry, "/rov1/odometry", lambda m: yaws.append(yaw_deg(
                (m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                 m.pose.pose.orientation.z))), 10),
            ros_node.create_subscription(String, "/rov1/controller/status", lambda m: status.append(m.data), 10)]
    try:
        launch = shell("simulation", prefixes=[joy_package])
        # The controller hears the pad (the joy node runs in the vehicle's namespace) and the simulator.
        ready = spin_until(ros_node, lambda: len(yaws) > 10 and any(
            '"joy_fresh": true' in s and '"state_fresh": true' in s for s in status[-5:])
            or launch.proc.poll() is not None, START_TIMEOUT)
        assert ready and launch.proc.poll() is None, launch.output()
        # Disarmed: zero wrench whatever the stick, so the heading holds.
        start = len(yaws)
        spin_until(ros_node, lambda: len(yaws) > start + 50, 20)
        assert max(abs(y) for y in yaws[start:]) < 0.5, yaws[start:]

        rc, out = run(shell, "arm_rov1")
        assert rc == 0 and "success=True, message='armed'" in out, out
        # Stick half right: yaw torque N > 0 turns the vehicle clockwise seen from above (NED: yaw grows).
        assert spin_until(ros_node, lambda: yaws[-1] > 20.0, 60), (yaws[-5:], launch.output())
        assert launch.interrupt() == 0, launch.output()
    finally:
        for sub in subs:
            ros_node.destroy_subscription(sub)


def test_mission_launch_flies_the_lawnmower_once_armed(workspace, shell, ros_node):
    """Disarmed, the vehicle stays at the surface whatever the mission asks;
    armed, it dives to the survey's 2 m and flies its first lane north."""
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    xs, status = [], []
    subs = [ros_node.create_subscription(Odometry, "/rov1/odometry", lambda m: xs.append(
                (m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)), 10),
            ros_node.create_subscription(String, "/rov1/guidance/status", lambda m: status.append(json.loads(m.data)),
                                         10)]
    try:
        launch = shell("mission")  # no pad: its stick would pause the mission
        ready = spin_until(ros_node, lambda: len(xs) > 10 and any(s.get("state") == "running" for s in status)
                           or launch.proc.poll() is not None, START_TIMEOUT)
        assert ready and launch.proc.poll() is None, launch.output()
        start = len(xs)
        spin_until(ros_node, lambda: len(xs) > start + 100, 20)
        # Disarmed: it bobs at the surface (the heave settling at its floating depth), it does not dive
        # towards the mission's 2 m or surge.
        x0 = xs[start]
        assert all(math.hypot(x[0] - x0[0], x[1] - x0[1]) < 0.1 and x[2] < 0.5 for x in xs[start:]), \
            (xs[start::20], launch.output())

        rc, out = run(shell, "arm_rov1")
        assert rc == 0 and "success=True, message='armed'" in out, out
        # The first lane: 20 m north at 2 m depth, on the line y = 0.
        assert spin_until(ros_node, lambda: xs[-1][0] > 5.0, 150), (xs[-1], status[-1:], launch.output())
        lane = [x for x in xs if 2.0 < x[0] < 5.0]
        assert lane and all(abs(x[1]) < 0.3 and abs(x[2] - 2.0) < 0.3 for x in lane), lane[::20]
        assert status[-1]["state"] == "running", status[-1]
        assert launch.interrupt() == 0, launch.output()
    finally:
        for sub in subs:
            ros_node.destroy_subscription(sub)


def test_controller_launch_remaps_arms_and_refuses_a_bad_parameter(workspace, shell, joy_package, ros_node):
    from nav_msgs.msg import Odometry

    launch = shell("controller_launch", prefixes=[joy_package])
    assert spin_until(ros_node, lambda: "/controller" in subscribers(ros_node, "/CSEI/observer/odom")
                      or launch.proc.poll() is not None, START_TIMEOUT), launch.output()
    assert launch.proc.poll() is None, launch.output()
    assert "/controller" not in subscribers(ros_node, "/odometry")

    rc, out = run(shell, "param_set")
    assert "Setting parameter failed: gains.attitude: must be >= 0" in out, out
    rc, out = run(shell, "param_get")
    default = yaml.safe_load((ROOT / "config" / "controller.yaml").read_text())["/**"]["ros__parameters"]
    assert rc == 0 and out.strip() == f"Double value is: {default['gains.attitude']}", out

    # With the closed loop on, arming needs the estimate: refused, then armed
    # once odometry flows on the remapped topic.
    rc, out = run(shell, "enable")
    assert rc == 0 and "Set parameter successful" in out, out
    rc, out = run(shell, "arm")
    refusal = re.search(r"success=False, message='(.*)'", out)
    assert refusal, out
    assert refusal.group(1).startswith("refused: the controller is enabled and the odometry is stale "
                                       "(none accepted on /CSEI/observer/odom within 0.5 s)"), out
    assert refusal.group(1).endswith(f"arrives with {COMMANDS['uuvctl_arm']} --wait 10"), out  # the workspace's form
    pub = ros_node.create_publisher(Odometry, "/CSEI/observer/odom", 10)
    try:
        arm = shell("arm")

        def publish():
            msg = Odometry()
            msg.header.stamp = ros_node.get_clock().now().to_msg()
            msg.pose.pose.orientation.w = 1.0
            pub.publish(msg)

        assert spin_until(ros_node, lambda: arm.proc.poll() is not None, 60, also=publish), arm.output()
        assert "success=True, message='armed'" in arm.output(), arm.output()
    finally:
        ros_node.destroy_publisher(pub)
    assert launch.interrupt() == 0, launch.output()


def test_ros2_run_with_the_params_file_from_the_share_directory(workspace, shell, ros_node):
    node = shell("run")  # from the workspace root, where config/controller.yaml is not
    hint = None
    end = time.monotonic() + START_TIMEOUT
    while hint is None and node.proc.poll() is None and time.monotonic() < end:
        hint = re.search(r"until armed: `([^`]+)`", node.output())
        time.sleep(0.1)
    assert hint, node.output()
    assert hint.group(1) == COMMANDS["uuvctl_arm"]
    assert spin_until(ros_node, lambda: "/controller" in subscribers(ros_node, "/CSEI/observer/odom"), 30)
    rc, out = run(shell, hint.group(1))  # the command the log points to works
    assert rc == 0 and out.strip().endswith("armed"), out
    assert node.interrupt() == 0, node.output()


def test_uuvctl_joy_and_the_live_view_start_in_the_namespace(workspace, shell, ros_node):
    """joy_driver:=uuvctl (no ROS joy package needed) and with_view:=true."""
    with socket.socket() as s:  # a free port for the view
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    launch = shell(f"ros2 launch uuvctl controller.launch.py namespace:=/pilot with_joy:=true joy_driver:=uuvctl "
                   f"with_view:=true view_port:={port}")

    def view_listens():
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    def up():
        joy = {f"{i.node_namespace}/{i.node_name}" for i in ros_node.get_publishers_info_by_topic("/pilot/joy")}
        return "/pilot/joy" in joy and "/pilot/view" in subscribers(ros_node, "/pilot/odometry") and view_listens()

    # The pad driver offers /pilot/joy (it waits for a pad); the view serves its port and the vehicle's topics.
    assert spin_until(ros_node, lambda: up() or launch.proc.poll() is not None, START_TIMEOUT), launch.output()
    assert launch.proc.poll() is None, launch.output()
    assert launch.interrupt() == 0, launch.output()


@pytest.mark.parametrize("launch_file, argument", [("controller.launch.py", "params_file"),
                                                   ("bluerov2.launch.py", "ardusub_params_file")])
def test_a_missing_parameter_file_fails_before_starting_anything(launch_file, argument, workspace, shell, tmp_path):
    """Not launch_ros's warning and a node on its defaults (on a real vehicle:
    the wrong output mode): an error, and nothing started."""
    missing = tmp_path / "missing.yaml"
    rc, out = run(shell, f"ros2 launch uuvctl {launch_file} {argument}:={missing}")
    assert rc != 0, out
    assert f"{argument}: no such file '{missing}': nothing was started" in out, out
    assert "process started" not in out, out


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ardusub_launch_waits_for_its_autopilot_and_stops_on_ctrl_c(workspace, shell, ros_node, tmp_path):
    """No MAVLink peer on the link: the bridge starts in the namespace,
    neutral and disarmed, reports itself not connected, and Ctrl-C stops it
    (the shell fixture checks that its process group is empty)."""
    from std_msgs.msg import String

    port, saved = free_udp_port(), tmp_path / "saved.json"
    status: list[dict] = []
    sub = ros_node.create_subscription(String, "/rov1/ardusub/status", lambda m: status.append(json.loads(m.data)), 10)
    try:
        launch = shell(COMMANDS["ardusub_launch"].replace("udpin:0.0.0.0:14551", f"udpin:127.0.0.1:{port}")
                       + f" saved_params:={saved}")
        assert spin_until(ros_node, lambda: status or launch.proc.poll() is not None,
                          START_TIMEOUT), launch.output()
        assert launch.proc.poll() is None, launch.output()
        last = status[-1]
        assert last["connected"] is False and last["system_id"] is None and last["heartbeat_age"] is None, last
        assert not last["active"] and not last["armed"] and last["sent"] is None and last["neutral"], last
        # A node's name reaches the graph after its endpoints do (ros_discovery_info): wait for it.
        spin_until(ros_node, lambda: "/rov1/ardusub" in subscribers(ros_node, "/rov1/desired_wrench"), 10)
        assert "/rov1/ardusub" in subscribers(ros_node, "/rov1/desired_wrench")
        assert f"ardusub bridge on udpin:127.0.0.1:{port}: output thrusters, vehicle bluerov2_heavy" in launch.output()
        assert launch.interrupt() == 0, launch.output()
    finally:
        ros_node.destroy_subscription(sub)
    assert not saved.exists(), "no autopilot: nothing to save, nothing changed"


def test_bluerov2_launch_puts_the_controller_on_the_bridge(workspace, shell, ros_node, tmp_path):
    """The controller and the bridge in one namespace: the bridge's odometry
    feeds the controller, its wrench and status feed the bridge. `vehicle`
    sets both nodes' profile; an argument wins over the bridge's parameter
    file (its rate 1 Hz alone would be refused), the file's other values
    stay (manual_control)."""
    from std_msgs.msg import String

    port = free_udp_port()
    bridge_file = tmp_path / "bridge.yaml"
    bridge_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"output": "manual_control", "rate": 1.0}}}))
    status: list[dict] = []
    sub = ros_node.create_subscription(String, "/blue/ardusub/status", lambda m: status.append(json.loads(m.data)), 10)

    def wired():
        return ({"/blue/ardusub"} <= publishers(ros_node, "/blue/odometry")
                and "/blue/controller" in subscribers(ros_node, "/blue/odometry")
                and "/blue/ardusub" in subscribers(ros_node, "/blue/desired_wrench")
                and "/blue/ardusub" in subscribers(ros_node, "/blue/controller/status"))

    try:
        launch = shell(f"ros2 launch uuvctl bluerov2.launch.py namespace:=/blue connection:=udpin:127.0.0.1:{port} "
                       f"ardusub_params_file:={bridge_file} rate:=50.0 vehicle:=bluerov2_heavy_vonbenzon "
                       f"saved_params:={tmp_path / 'saved.json'}")
        ready = ("controller ready: vehicle bluerov2_heavy_vonbenzon",
                 f"ardusub bridge on udpin:127.0.0.1:{port}: output manual_control, vehicle bluerov2_heavy_vonbenzon")
        # The nodes log their ready line after their endpoints appear in the graph: wait for both.
        assert spin_until(ros_node, lambda: (wired() and status and all(line in launch.output() for line in ready))
                          or launch.proc.poll() is not None, START_TIMEOUT), launch.output()
        assert launch.proc.poll() is None, launch.output()
        assert status[-1]["connected"] is False and status[-1]["output"] == "manual_control", status[-1]
        assert launch.interrupt() == 0, launch.output()
    finally:
        ros_node.destroy_subscription(sub)
