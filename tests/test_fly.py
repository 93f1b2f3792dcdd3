"""``uuvctl fly`` with SDL's virtual pad: the simulated vehicle starts at
rest where it floats; arm with Start + Back, hold the yaw stick for 2 s,
release; it has turned right and then holds its heading. Ctrl-C stops every
process and the session log is written."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

PROFILE = Path(__file__).resolve().parents[1] / "uuvctl" / "model" / "profiles" / "bluerov2_heavy.yaml"

pytest.importorskip("sdl2")
pytest.importorskip("foxglove")


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def net_heave_force(z: float) -> float:
    """Buoyancy minus weight [N] on the level BlueROV2 Heavy with its body
    origin at depth z (NED), from the profile's raw fields: the hull box of
    height H, centred r_b,z below the origin, displaces rho V_s with V_s its
    part below the surface z = 0, and the density follows from B = rho g V of
    the whole box with g = W / m."""
    p = yaml.safe_load(PROFILE.read_text())
    L, Wd, H = p["hull"]["size"]
    g = p["weight"] / p["mass"]
    rho = p["buoyancy"] / (g * L * Wd * H)
    top = z + p["center_of_buoyancy"][2] - H / 2  # depth of the box's top face
    wet = min(max(H - max(-top, 0.0), 0.0), H)  # height of the slab below the surface
    return rho * g * L * Wd * wet - p["mass"] * g


def test_the_start_depth_option_refuses_a_bad_depth(capsys):
    from uuvctl.ros import fly

    for bad in ("nan", "inf", "-0.5"):
        with pytest.raises(SystemExit) as exc:
            fly.parse_args(["--depth", bad])
        assert exc.value.code == 2 and "--depth must be a finite depth >= 0 m" in capsys.readouterr().err
    assert fly.parse_args(["--depth", "2.5"]).start_z == 2.5


def test_fly_with_the_virtual_pad(ros_node, tmp_path):
    import rclpy
    from nav_msgs.msg import Odometry
    from ros_harness import stop_process, unique_ns
    from std_msgs.msg import String

    ns = unique_ns("fly")
    out = tmp_path / "fly"
    stdout = open(tmp_path / "fly.out", "w")
    proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "fly", "--virtual-pad", "--port", "0",
                             "--ns", ns, "--out", str(out)],
                            stdin=subprocess.PIPE, stdout=stdout, stderr=subprocess.STDOUT, text=True)
    yaw: list[tuple[float, float]] = []  # (simulated time, yaw): the simulator may run slower under load
    depth: list[float] = []
    status: list[dict] = []

    def on_odometry(m):
        o = m.pose.pose.orientation
        yaw.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, _yaw((o.w, o.x, o.y, o.z))))
        depth.append(m.pose.pose.position.z)

    subs = [ros_node.create_subscription(Odometry, f"{ns}/odometry", on_odometry, 50),
            ros_node.create_subscription(String, f"{ns}/controller/status",
                                         lambda m: status.append(json.loads(m.data)), 50)]

    def pad(*lines):
        proc.stdin.write("".join(f"{line}\n" for line in lines))
        proc.stdin.flush()

    def spin_until(pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            assert proc.poll() is None, (tmp_path / "fly.out").read_text()
            rclpy.spin_once(ros_node, timeout_sec=0.02)
        return pred()

    def log():
        return (tmp_path / "fly.out").read_text() + "".join(
            f"\n--- {p.name}\n{p.read_text()[-2000:]}" for p in sorted((out / "logs").glob("*.log")))

    try:
        assert spin_until(lambda: status and yaw and "Start + Back" in (tmp_path / "fly.out").read_text(), 60), log()
        assert not status[-1]["armed"], "the controller must start disarmed"
        # It starts where it floats at rest: the submerged hull's buoyancy carries the weight, so it stays there.
        assert abs(net_heave_force(depth[0])) < 0.05, f"start z {depth[0]:.4f} m: {net_heave_force(depth[0]):.2f} N"
        assert np.ptp(depth) < 1e-3, f"the disarmed vehicle bobs: z spans {np.ptp(depth) * 1e3:.1f} mm"
        assert spin_until(lambda: status[-1].get("joy_fresh"), 30), log()
        pad("axis 2 -32768", "axis 5 -32768")  # triggers at rest
        spin_until(lambda: False, 0.3)
        pad("button 7 1", "button 6 1")  # Start + Back
        assert spin_until(lambda: status[-1]["armed"], 10), log()
        pad("button 7 0", "button 6 0")
        spin_until(lambda: False, 1.0)
        t0, yaw0 = yaw[-1]
        pad("axis 3 16000")  # right stick right, about half: turn right
        assert spin_until(lambda: yaw[-1][0] >= t0 + 2.0, 20), log()
        pad("axis 3 0")
        t_release = yaw[-1][0]
        assert spin_until(lambda: yaw[-1][0] >= t_release + 6.0, 40), log()
        spin_until(lambda: False, 0.5)  # the last status
        turned = np.degrees(np.unwrap([yaw0] + [y for _, y in yaw])[-1] - yaw0)
        assert turned > 20, f"the vehicle turned {turned:.1f} deg"
        settled = [y for t, y in yaw if t > t_release + 4.0]
        assert len(settled) > 20
        drift = np.degrees(np.ptp(np.unwrap(settled)))
        assert drift < 1.0, f"the heading is not held: {drift:.2f} deg from 4 s after the release"
        assert status[-1]["armed"] and "yaw" not in status[-1]["override"]
        held = status[-1]["setpoint"]["orientation_wxyz"]
        off = abs(np.degrees(_yaw(held) - settled[-1]))
        assert off < 2.0, f"the held setpoint is {off:.2f} deg from where the vehicle stopped"
    finally:
        for s in subs:
            ros_node.destroy_subscription(s)
        rc = stop_process(proc, timeout=30)  # Ctrl-C: 130, what was kept said
        stdout.close()
    assert rc == 130, log()
    text = (tmp_path / "fly.out").read_text()
    assert "session log" in text and list((out / "session").rglob("*.xlsx")), text
    assert "killed" not in text, text


def test_fly_without_a_pad_says_so_on_the_terminal_and_ctrl_c_exits_130(tmp_path):
    """With no pad, 'waiting for joystick' was only in logs/joy.log: the
    pilot's terminal now says it, with what to do. Ctrl-C stops the station
    with exit code 130, the session log kept, no process left."""
    import os

    from ros_harness import ctrl_c_after, unique_ns

    out = tmp_path / "nopad"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_JOYSTICK_DEVICE": "/dev/null"}
    code, out_text, _ = ctrl_c_after(["fly", "--port", "0", "--ns", unique_ns("nopad"), "--out", str(out)],
                                     "no pad yet", delay=2.0, timeout=60, merge=True, env=env)  # a session under way
    assert any("no pad yet" in ln and "--keyboard" in ln for ln in out_text.splitlines()), out_text
    assert code == 130, out_text
    assert "interrupted (Ctrl-C); kept" in out_text and "Traceback" not in out_text, out_text
    assert list((out / "session").rglob("session.xlsx"))
