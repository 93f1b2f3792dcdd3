"""``uuvctl joy``, the SDL2 gamepad driver, tested through SDL's own virtual
joystick (SDL_JoystickAttachVirtualEx, headless): the real SDL event path,
read back as Joy messages over DDS and checked against the layout of the ROS
2 ``joy`` package's ``joy_node`` on Linux (xpad: axes left X, left Y, LT,
right X, right Y, RT, hat X, hat Y; SDL's "up" and "left" are negative raw
values, ROS's are positive; triggers rest at +1)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("sdl2")

from uuvctl.station import gamepad  # noqa: E402


# -- normalisation (joy_node's rules stated as facts, not its formula) ----------------
def test_axis_value_range_sign_and_deadzone():
    dz = 0.05
    assert gamepad.axis_value(32767, dz) == pytest.approx(-1.0)  # SDL right/down = ROS -1
    assert gamepad.axis_value(-32768, dz) == pytest.approx(1.0)  # SDL left/up (and a released trigger) = +1
    assert gamepad.axis_value(-32767, dz) == gamepad.axis_value(-32768, dz)
    edge = int(32767 * dz)
    assert gamepad.axis_value(edge, dz) == 0.0 and gamepad.axis_value(-edge, dz) == 0.0
    assert abs(gamepad.axis_value(edge + 2, dz)) < 1e-4  # continuous at the deadzone's edge
    raw = np.arange(-32768, 32768, 97)
    vals = np.array([gamepad.axis_value(int(r), dz) for r in raw])
    assert np.all(np.diff(vals) <= 0) and np.all(np.abs(vals) <= 1.0)
    # Halfway between the deadzone's edge and full deflection reads half a stick.
    assert gamepad.axis_value(-int(32767 * (dz + (1 - dz) / 2)), dz) == pytest.approx(0.5, abs=1e-4)
    assert gamepad.axis_value(16384, 0.0) == pytest.approx(-16384 / 32767)


def test_settings_defaults_and_refusals():
    s = gamepad.JoySettings()
    assert (s.deadzone, s.autorepeat_rate, s.coalesce_interval_ms, s.sticky_buttons) == (0.05, 20.0, 1, False)
    assert s.autorepeat_interval_ms == 50
    assert gamepad.JoySettings(autorepeat_rate=0.0).autorepeat_interval_ms == 200  # events only
    for bad in ({"deadzone": -0.1}, {"deadzone": 1.0}, {"autorepeat_rate": -1.0}, {"autorepeat_rate": 2000.0},
                {"coalesce_interval_ms": -1}, {"coalesce_interval_ms": 1.5}):
        with pytest.raises(ValueError):
            gamepad.JoySettings(**bad)


def test_device_selection_by_index_and_name():
    devs = [gamepad.Device(0, "Xbox 360 Controller", 6, 11, 1, ""), gamepad.Device(1, "Sony DualSense", 6, 13, 1, "")]
    assert gamepad.select_device(devs, 1).name == "Sony DualSense"
    assert gamepad.select_device(devs, 2) is None
    assert gamepad.select_device(devs, "Xbox 360 Controller").index == 0
    assert gamepad.select_device(devs, "dualsense").index == 1
    assert gamepad.select_device(devs, "o") is None  # ambiguous


# -- the driver over DDS ---------------------------------------------------------------
class JoyProcess:
    """``uuvctl joy --virtual`` with its commands on stdin."""

    def __init__(self, tmp_path, ns, extra=()):
        self.log_path = tmp_path / f"joy{ns.replace('/', '_')}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uuvctl.cli", "joy", "--virtual", *extra, "--ros-args", "-r", f"__ns:={ns}"],
            stdin=subprocess.PIPE, stdout=self._log, stderr=subprocess.STDOUT, text=True)

    def send(self, *lines):
        self.proc.stdin.write("".join(f"{line}\n" for line in lines))
        self.proc.stdin.flush()

    def log(self):
        self._log.flush()
        return self.log_path.read_text()

    def stop(self):
        from ros_harness import stop_process

        stop_process(self.proc)
        self._log.close()


@pytest.fixture
def joy_proc(tmp_path):
    started = []

    def start(ns, extra=()):
        p = JoyProcess(tmp_path, ns, extra)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


class JoyListener:
    def __init__(self, node, ns):
        from sensor_msgs.msg import Joy

        self.msgs: list[tuple[float, list, list]] = []
        self.sub = node.create_subscription(
            Joy, f"{ns}/joy", lambda m: self.msgs.append((time.monotonic(), list(m.axes), list(m.buttons))), 10)


XBOX_AT_REST = {1: 0, 2: -32768, 5: -32768}  # raw SDL: sticks centred, triggers released


def test_virtual_pad_matches_joy_node_layout(ros_node, joy_proc, tmp_path):
    from ros_harness import Harness, unique_ns

    from uuvctl.core.teleop import JoyDecoder, load_pad

    ns = unique_ns("joy")
    h = Harness(ros_node, ns)
    listen = JoyListener(ros_node, ns)
    jp = joy_proc(ns)
    assert h.wait_for(lambda: len(listen.msgs) > 0, 20), jp.log()
    _, axes, buttons = listen.msgs[-1]
    assert (len(axes), len(buttons)) == (8, 11), "6 axes + 2 per hat, 11 buttons"

    # Left stick full up, right stick full right, RT fully pressed, LT released,
    # A and Start pressed, d-pad left + down.
    jp.send(*(f"axis {i} {v}" for i, v in XBOX_AT_REST.items()),
            "axis 1 -32768", "axis 3 32767", "axis 5 32767", "button 0 1", "button 7 1", "hat 0 12")

    def got():
        _, a, b = listen.msgs[-1]
        return a[1] == 1.0 and a[3] == -1.0 and a[5] == -1.0 and b[7] == 1 and a[7] == -1.0

    assert h.wait_for(got, 10), listen.msgs[-1]
    _, axes, buttons = listen.msgs[-1]
    assert axes == pytest.approx([0.0, 1.0, 1.0, -1.0, 0.0, -1.0, 1.0, -1.0])
    assert buttons == [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]
    # Read through the shipped Xbox layout: forward, turn right, dive (RT).
    action = JoyDecoder(load_pad("xbox")).action(axes, buttons)
    assert action == pytest.approx([1.0, 0.0, 1.0, 0.0, 0.0, 1.0])

    # A stick inside the deadzone reads 0; halfway out reads half.
    jp.send(f"axis 0 {int(32767 * 0.04)}", f"axis 4 {-int(32767 * 0.525)}")
    assert h.wait_for(lambda: listen.msgs[-1][1][4] > 0.4, 10)
    _, axes, _ = listen.msgs[-1]
    assert axes[0] == 0.0 and axes[4] == pytest.approx(0.5, abs=1e-3)

    # Autorepeat: an unchanged pad is republished at about 20 Hz.
    n0, t0 = len(listen.msgs), time.monotonic()
    h.spin(1.0)
    rate = (len(listen.msgs) - n0) / (time.monotonic() - t0)
    assert 10 <= rate <= 30, rate


def test_unplug_stops_publishing_and_the_controller_lets_go(ros_node, joy_proc, controller):
    """Unplugged mid-manoeuvre: no more Joy (nothing stale), the controller's
    dead-man zeroes the wrench within joy_timeout; plugged back in, the pad is
    picked up again."""
    from ros_harness import unique_ns, wrench_array

    ns = unique_ns("joy")
    joy_timeout = 0.5
    proc, h = controller({"enable_controller": False, "joy_timeout": joy_timeout}, ns=ns, wait=False)
    listen = JoyListener(ros_node, ns)
    jp = joy_proc(ns)
    assert h.wait_for(lambda: len(listen.msgs) > 0 and len(h.wrenches) > 0, 20), jp.log() + proc.log()
    jp.send(*(f"axis {i} {v}" for i, v in XBOX_AT_REST.items()), "axis 3 32767")  # yaw right, held
    assert h.wait_for(lambda: len(h.wrenches) and wrench_array(h.wrenches[-1])[5] > 19.0, 10), proc.log()

    stamp_w: list[float] = []
    sub = ros_node.create_subscription(
        type(h.wrenches[-1]), f"{ns}/desired_wrench",
        lambda m: stamp_w.append((time.monotonic(), m.torque.z)), 10)
    jp.send("unplug")
    assert h.wait_for(lambda: "unplugged" in jp.log(), 10), jp.log()
    t_unplug_logged = time.monotonic()
    n_joy = len(listen.msgs)
    h.spin(1.5)
    late = [m for m in listen.msgs[n_joy:] if m[0] > t_unplug_logged + 0.1]
    assert not late, "Joy published after the pad was unplugged"
    last_joy = listen.msgs[-1][0]
    zero_at = next((t for t, n in stamp_w if t > last_joy and n == 0.0), None)
    assert zero_at is not None, "the wrench never went to zero"
    assert zero_at - last_joy <= joy_timeout + 0.3, zero_at - last_joy
    assert all(n == 0.0 for t, n in stamp_w if t > zero_at), "a held stick came back"
    ros_node.destroy_subscription(sub)

    n_joy = len(listen.msgs)
    jp.send("plug")
    assert h.wait_for(lambda: len(listen.msgs) > n_joy + 3, 10), jp.log()
    assert jp.log().count("opened joystick") == 2
    _, axes, _ = listen.msgs[-1]
    assert len(axes) == 8 and axes[3] == 0.0, "a re-plugged pad starts from its own state, not the old one"


def test_list_and_select_by_name_in_process():
    """--list and --device NAME see what SDL sees: a virtual pad attached in
    this process is listed with its counts and opened by (part of) its name."""
    pad = gamepad.VirtualPad(name="Test Pad 360")
    pad.plug()
    logs: list[str] = []
    reader = None
    try:
        devs = [d for d in gamepad.list_devices() if d.name == "Test Pad 360"]
        assert len(devs) == 1 and (devs[0].axes, devs[0].buttons, devs[0].hats) == (6, 11, 1)
        reader = gamepad.Gamepad(gamepad.JoySettings(), device="pad 360", log=logs.append)
        end = time.monotonic() + 5
        while not reader.connected and time.monotonic() < end:
            reader.step()
        assert reader.connected and reader.name == "Test Pad 360", logs
        pad.button(3, 1)
        end = time.monotonic() + 5
        while time.monotonic() < end and not (reader.step() and reader.buttons[3] == 1):
            pass
        assert reader.buttons[3] == 1
    finally:
        pad.unplug()
        if reader is not None:
            reader.close()


@pytest.mark.parametrize("param", ["deadzone:=1.5", "autorepeat_rate:=-1.0", "device_id:=-2", "deadzone:=abc"])
def test_bad_parameters_exit_2_with_the_reason(param):
    r = subprocess.run([sys.executable, "-m", "uuvctl.cli", "joy", "--ros-args", "-p", param],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert param.split(":=")[0] in r.stderr


@pytest.mark.parametrize("coalesce_ms", [0, 500])
def test_axis_changes_are_published_as_joy_node_publishes_them(coalesce_ms):
    """joy_node's loop, whatever coalesce_interval_ms: the axis change that
    opens a coalescing window is published in the same pass (the repeat check
    right after the event reads the window's flag), so every change goes out
    at once with its value; with autorepeat_rate 0 nothing goes out while idle."""
    pad = gamepad.VirtualPad(name="Coalesce Pad")
    pad.plug()
    reader = gamepad.Gamepad(gamepad.JoySettings(autorepeat_rate=0.0, coalesce_interval_ms=coalesce_ms),
                             device="Coalesce Pad", log=lambda _: None)
    try:
        end = time.monotonic() + 5
        while not reader.connected and time.monotonic() < end:
            reader.step()
        assert reader.connected
        end = time.monotonic() + 0.5
        while time.monotonic() < end:  # drain the events the plug-in queued
            reader.step()
        published = []
        for k in range(1, 11):
            pad.axis(0, -3000 * k)
            if reader.step():
                published.append(reader.axes[0])
        assert published == pytest.approx([gamepad.axis_value(-3000 * k, 0.05) for k in range(1, 11)])
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            assert not reader.step(), "published while idle with autorepeat_rate 0"
    finally:
        pad.unplug()
        reader.close()
