"""The bridge's pure MAVLink logic, without a link: telemetry to state,
wrench checks, the PWM and MANUAL_CONTROL mappings, the saved parameters,
the node's parameter validation; and its UDP link's datagram framing, on
this host's loopback."""

import json
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uuvctl.base.validate import InputError
from uuvctl.core.config import ConfigError
from uuvctl.mavlink import bridge as ardusub
from uuvctl.mavlink import protocol as mav
from uuvctl.model.thruster_model import T200
from uuvctl.model.vehicle import load_vehicle
from uuvctl.ros import ardusub_params


def msg(kind, **fields):
    return SimpleNamespace(get_type=lambda: kind, **fields)


def attitude(q_wxyz, rates=(0.0, 0.0, 0.0)):
    w, x, y, z = q_wxyz
    return msg("ATTITUDE_QUATERNION", q1=w, q2=x, q3=y, q4=z, rollspeed=rates[0], pitchspeed=rates[1],
               yawspeed=rates[2])


def test_state_from_attitude_and_local_position_is_ned_frd():
    rot = Rotation.from_euler("ZYX", [1.0, 0.2, -0.3])  # yaw, pitch, roll: body -> NED
    x, y, z, w = rot.as_quat()
    tr = mav.StateTracker()
    assert tr.estimate(0.0) is None  # nothing before the attitude
    tr.update(attitude([w, x, y, z], (0.1, -0.2, 0.3)), 0.0)
    tr.update(msg("LOCAL_POSITION_NED", x=3.0, y=-4.0, z=2.5, vx=1.0, vy=0.5, vz=-0.2), 0.0)
    tr.update(msg("GLOBAL_POSITION_INT", relative_alt=-2600, vz=-20), 0.0)
    est = tr.estimate(0.1)
    v_body = rot.inv().apply([1.0, 0.5, -0.2])  # independent: scipy's rotation
    assert np.allclose(est.q, [w, x, y, z])
    assert np.allclose(est.nu, [*v_body, 0.1, -0.2, 0.3])
    # North and east from the filter, depth below the surface from the pressure
    assert np.allclose(est.x, [3.0, -4.0, 2.6])
    assert est.has_position and all(est.known_nu)
    assert est.pose_variance()[:3] == [0.0, 0.0, 0.0]


def test_before_a_position_only_depth_is_known_and_the_rest_is_marked():
    tr = mav.StateTracker(position_timeout=0.5)
    tr.update(attitude([1, 0, 0, 0]), 0.0)
    tr.update(msg("GLOBAL_POSITION_INT", relative_alt=-1500, vz=30), 0.0)  # 1.5 m deep, sinking 0.3 m/s
    est = tr.estimate(0.1)
    assert est.known_x == (False, False, True)
    assert np.allclose(est.x, [0, 0, 1.5]) and np.allclose(est.nu[:3], [0, 0, 0.3])
    assert est.pose_variance()[:3] == [mav.UNKNOWN, mav.UNKNOWN, 0.0]
    assert est.twist_variance()[:3] == [mav.UNKNOWN, mav.UNKNOWN, 0.0]
    # A stale position does not count: back to depth only
    tr.update(msg("LOCAL_POSITION_NED", x=1.0, y=1.0, z=1.0, vx=0, vy=0, vz=0), 0.2)
    tr.update(msg("GLOBAL_POSITION_INT", relative_alt=-1500, vz=0), 1.0)
    assert tr.estimate(1.0).known_x == (False, False, True)
    # VFR_HUD when nothing better is fresh; no depth at all once that is stale too
    tr2 = mav.StateTracker()
    tr2.update(attitude([1, 0, 0, 0]), 0.0)
    tr2.update(msg("VFR_HUD", alt=-0.7, climb=0.1), 0.0)
    assert np.isclose(tr2.estimate(0.0).x[2], 0.7) and np.isclose(tr2.estimate(0.0).nu[2], -0.1)
    assert tr2.estimate(2.0).known_x == (False, False, False)


def test_implausible_telemetry_changes_nothing():
    tr = mav.StateTracker()
    tr.update(attitude([1, 0, 0, 0]), 0.0)
    for bad in (attitude([math.nan, 0, 0, 0]), attitude([0, 0, 0, 0]), attitude([1, 0, 0, 0], (99, 0, 0)),
                msg("LOCAL_POSITION_NED", x=math.inf, y=0, z=0, vx=0, vy=0, vz=0),
                msg("GLOBAL_POSITION_INT", relative_alt=None, vz=0)):
        tr.update(bad, 0.0)
    assert tr.rejected == 5
    est = tr.estimate(0.0)
    assert np.allclose(est.q, [1, 0, 0, 0]) and np.all(np.isfinite(est.nu)) and not est.known_x[2]


@pytest.mark.parametrize("tau", [[math.nan] + [0] * 5, [0, math.inf, 0, 0, 0, 0], [2e4, 0, 0, 0, 0, 0], [1, 2]])
def test_bad_wrenches_are_refused(tau):
    with pytest.raises(InputError):
        mav.check_wrench(tau)


def test_pwm_out_reproduces_the_wrench_through_the_forward_thruster_model():
    """Allocation, T200 inverse and the channel map, checked with the T200
    forward model and the allocation matrix: T f(pwm) = tau."""
    out, _ = ardusub.vehicle_output("bluerov2_heavy", "thrusters")
    vehicle, t200 = load_vehicle("bluerov2_heavy"), T200()
    rng = np.random.default_rng(1)
    for _ in range(20):
        tau = rng.normal(0, [15, 15, 15, 2, 2, 2])
        chans, alloc = out.pwm(tau, 14.8)
        assert not alloc.saturated
        f = t200.pwm_to_thrust(np.array(chans, dtype=float), 14.8)
        # 1 us of rounding is at most ~0.15 N per thruster at 14.8 V
        assert np.allclose(vehicle.T @ f, tau, atol=0.6), (vehicle.T @ f, tau)
    chans, alloc = out.pwm([5000, -3000, 4000, 800, -900, 700], 12.0)  # far beyond the thrusters
    assert alloc.saturated and all(1100 <= c <= 1900 for c in chans)
    assert out.pwm(np.zeros(6), 16.0)[0] == [1500] * 8
    assert out.neutral == [1500] * 8


def test_manual_control_scales_by_the_attainable_maxima():
    mw = np.array([[-100, 120], [-100, 100], [-150, 160], [-30, 30], [-20, 20], [-30, 40]], dtype=float)
    assert mav.manual_control([60, 0, 0, 0, 0, 0], mw) == (500, 0, 500, 0)
    assert mav.manual_control([-50, 0, 0, 0, 0, 0], mw) == (-500, 0, 500, 0)
    assert mav.manual_control([0, 0, 160, 0, 0, 0], mw) == (0, 0, 0, 0)  # full down: throttle 0
    assert mav.manual_control([0, 0, -75, 0, 0, -15], mw) == (0, 0, 750, -500)
    assert mav.manual_control([1e4, -1e4, 0, 0, 0, 1e4], mw) == (1000, -1000, 500, 1000)


def test_saved_parameters_round_trip_and_refuse_another_autopilot(tmp_path):
    store = mav.SavedParams(tmp_path / "state" / "saved.json")
    assert store.load(1) is None
    values = mav.passthrough_params([1, 2], 0.5) | {"SERVO1_FUNCTION": 33.0}
    store.save(1, values)
    assert store.load(1) == values
    with pytest.raises(ValueError, match="system 1"):
        store.load(2)
    store.path.write_text("{not json")
    with pytest.raises(ValueError):
        store.load(1)
    store.clear()
    assert store.load(1) is None


def test_a_failed_save_leaves_the_old_file(tmp_path, monkeypatch):
    store = mav.SavedParams(tmp_path / "saved.json")
    store.save(1, {"SERVO1_FUNCTION": 33.0})

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError):
        store.save(1, {"SERVO1_FUNCTION": 51.0})
    assert json.loads(store.path.read_text())["params"] == {"SERVO1_FUNCTION": 33.0}
    assert [p.name for p in tmp_path.iterdir()] == ["saved.json"]


def test_passthrough_parameters():
    assert mav.passthrough_params([1, 8], 0.5) == {"SERVO1_FUNCTION": 51.0, "SERVO8_FUNCTION": 58.0,
                                                   "RC_OVERRIDE_TIME": 0.5}


def test_deadline_on_a_monotonic_clock():
    d = mav.Deadline(0.5)
    assert d.expired(0.0)
    d.feed(10.0)
    assert not d.expired(10.5) and d.expired(10.51)


def test_battery_voltage():
    assert mav.battery_voltage(msg("BATTERY_STATUS", voltages=[12600, 65535])) == 12.6
    assert mav.battery_voltage(msg("SYS_STATUS", voltage_battery=65535)) is None
    assert mav.battery_voltage(msg("SYS_STATUS", voltage_battery=15800)) == 15.8


@pytest.mark.parametrize("name,value", [
    ("output", "pwm"), ("wrench_timeout", 0.0), ("wrench_timeout", math.nan), ("rc_override_time", 0.0),
    ("target_system", 300), ("target_system", True), ("connection", ""), ("rate", 1e6), ("voltage", -1.0),
    ("follow_controller", "yes"), ("pace_port", -1), ("pace_port", 70000), ("pace_port", 1.5),
    ("pace_port", 9000),  # a pace port needs SITL's clock: publish_clock is false by default
])
def test_bad_node_parameters_are_refused(name, value):
    values = {k: v for k, (v, _) in ardusub_params.PARAMETERS.items()}
    values[name] = value
    with pytest.raises(ConfigError, match=name):
        ardusub_params.build_settings(values)


def test_vehicle_without_thrusters_is_refused(tmp_path):
    import yaml

    doc = yaml.safe_load((load_vehicle.__globals__["resources"].files("uuvctl.model") / "profiles" /
                          "bluerov2_heavy.yaml").read_text())
    for key in ("thrusters", "thruster_model", "thruster_voltage"):
        doc.pop(key, None)
    path = tmp_path / "rov.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="no thrusters"):
        ardusub.vehicle_output(str(path), "thrusters")


def test_a_failed_thruster_stays_neutral_and_the_others_make_up_for_it():
    """Motor 5 (front-right vertical) failed: +Z still comes out exactly
    (checked through the forward T200 model) on the other three verticals."""
    out, _ = ardusub.vehicle_output("bluerov2_heavy", "thrusters", failed=[5])
    vehicle, t200 = load_vehicle("bluerov2_heavy"), T200()
    tau = np.array([0, 0, 20.0, 0, 0, 0])
    chans, alloc = out.pwm(tau, 16.0)
    assert chans[4] == 1500 and not alloc.saturated
    assert np.allclose(vehicle.T @ t200.pwm_to_thrust(np.array(chans, dtype=float), 16.0), tau, atol=0.6)
    import array

    for given in (5, array.array("q", [5])):  # a plain integer, and rclpy's integer array
        assert ardusub.vehicle_output("bluerov2_heavy", "thrusters", failed=given)[0].pwm(tau, 16.0)[0][4] == 1500
    for bad in ([9], [-1], ["5"], [True], "5", 2.5, [5, 5], [1, 2, 3, 4, 5, 6, 7, 8]):  # as the controller refuses
        with pytest.raises(ConfigError, match="thrusters.failed"):
            ardusub.vehicle_output("bluerov2_heavy", "thrusters", failed=bad)


@pytest.mark.parametrize("bridge_side", ["udpin", "udpout"])
def test_a_stray_datagram_never_swallows_the_vehicles_next_one(tmp_path, bridge_side):
    """A MAVLink frame never spans two UDP datagrams. A stray datagram that
    holds the head of a frame (a start byte, a length of 255) must not eat
    the vehicle's next datagram, which pymavlink's one parse buffer would
    append to it; a datagram holding two frames still gives both. The bridge
    listening (udpin) or sending first (udpout)."""
    import socket
    import time

    from pymavlink import mavutil

    from uuvctl.sitl.ardusub import free_udp_port

    port = free_udp_port()
    settings = ardusub.BridgeSettings(connection=f"{bridge_side}:127.0.0.1:{port}",
                                      saved_params=str(tmp_path / "s.json"))
    bridge = ardusub.Bridge(settings, output=object())
    bridge.open()
    other = "udpout" if bridge_side == "udpin" else "udpin"
    vehicle = mavutil.mavlink_connection(f"{other}:127.0.0.1:{port}", source_system=1, source_component=1)
    stray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if bridge_side == "udpin":
        bridge_addr = ("127.0.0.1", port)
    else:  # the vehicle learns the bridge's address from its first datagram
        bridge.conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        assert vehicle.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
        bridge_addr = bridge.conn.port.getsockname()
    heartbeat = lambda n: vehicle.mav.heartbeat_encode(12, 3, 0, 0, n).pack(vehicle.mav)  # noqa: E731
    heard = []
    try:
        for n in range(40):
            stray.sendto(b"\xfd\xff\x00" + bytes(range(40)), bridge_addr)  # 40 of 267 bytes
            vehicle.write(heartbeat(n) + heartbeat(100 + n) if n % 4 == 0 else heartbeat(n))
            end = time.monotonic() + 2.0
            while len(heard) < n + 1 + n // 4 + 1 and time.monotonic() < end:
                m = bridge.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
                if m is not None:
                    heard.append(m.system_status)
    finally:
        stray.close()
        vehicle.close()
        bridge.conn.close()
    assert sorted(heard) == sorted([*range(40), *range(100, 140, 4)])
    assert bridge.bad_data > 0  # the stray heads were dropped, and counted


def test_passthrough_values_are_never_originals():
    """A bridge that died left SERVOn_FUNCTION = RCINn and its short
    RC_OVERRIDE_TIME: the originals to restore are ArduSub's defaults for
    the frame (Motor n on output n, 3 s), never those values."""
    left = {f"SERVO{i}_FUNCTION": 50.0 + i for i in range(1, 9)} | {"RC_OVERRIDE_TIME": 0.5}
    assert mav.is_passthrough(left)
    assert mav.originals(left, range(1, 9)) == {f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 9)} | \
        {"RC_OVERRIDE_TIME": 3.0}
    own = {f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 9)} | {"RC_OVERRIDE_TIME": 1.5}
    assert not mav.is_passthrough(own) and mav.originals(own, range(1, 9)) == own  # a user's own values stay


def test_the_saved_parameters_lock_refuses_a_second_holder(tmp_path):
    first, second = mav.SavedParams(tmp_path / "s.json"), mav.SavedParams(tmp_path / "s.json")
    first.lock()
    try:
        with pytest.raises(mav.LockedError, match=f"pid {os.getpid()}"):
            second.lock()
    finally:
        first.unlock()
    second.lock()  # free again once the first lets go (or dies: the kernel drops it)
    second.unlock()


def test_the_bridges_new_parameters_are_checked(tmp_path):
    """mode, source_system and signing_key: a bad value is refused naming
    the parameter; a key file readable by others, or not 64 hex digits, is
    refused with the way out."""
    from uuvctl.core.config import ConfigError
    from uuvctl.mavlink.bridge import load_key
    from uuvctl.ros.ardusub_params import PARAMETERS, build_settings

    values = {name: default for name, (default, _) in PARAMETERS.items()}
    assert build_settings(values).source_system == 0 and build_settings(values).mode == "MANUAL"
    for name, bad in [("mode", "SURFACE"), ("source_system", 256), ("source_system", True), ("signing_key", 3)]:
        with pytest.raises(ConfigError, match=name):
            build_settings({**values, name: bad})
    key = tmp_path / "k"
    key.write_text("ab" * 32)
    key.chmod(0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        load_key(str(key))
    key.chmod(0o600)
    assert load_key(str(key)) == bytes.fromhex("ab" * 32)
    key.write_text("xyz")
    with pytest.raises(ConfigError, match="64 hex digits"):
        load_key(str(key))
    with pytest.raises(ConfigError, match="cannot read"):
        load_key(str(tmp_path / "missing"))


class _Wall:
    """A wall clock the test moves."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_a_paced_autopilot_clock_waits_its_longer_grace_before_a_silence_counts():
    """Paced (the bridge's pace_port), SITL is held for seconds under load:
    a silence shorter than the grace given stops the clock, a longer one
    runs it at the wall's pace from the grace on."""
    from uuvctl.mavlink.bridge import AutopilotClock
    from uuvctl.ros.ardusub_node import PACED_GRACE

    wall = _Wall()
    clock = AutopilotClock(wall, grace=PACED_GRACE)
    clock.feed(1.0)
    clock.feed(1.5)
    t = clock()
    wall.t += PACED_GRACE - 0.5  # held: SITL's time stands still, and so does the bridge's
    assert clock() == pytest.approx(t)
    wall.t += 1.5  # 1 s past the grace: an autopilot that stopped
    assert clock() == pytest.approx(t + 1.0)


def test_autopilot_clock_runs_at_the_autopilots_pace_and_still_sees_a_silence():
    from uuvctl.mavlink.bridge import AutopilotClock

    wall = _Wall()
    clock = AutopilotClock(wall)
    assert clock() == 0.0
    wall.t += 2.0  # connecting, nothing heard: the wall's pace after the grace
    assert clock() == pytest.approx(2.0 - AutopilotClock.GRACE)
    start = clock()
    clock.feed(10.0)  # the first message: no jump to the autopilot's 10 s
    assert clock() == pytest.approx(start)
    # SITL at a fifth of real time: 1 s of wall, 0.2 s of the autopilot's time, fed every 10 ms of wall.
    for k in range(1, 101):
        wall.t += 0.01
        clock.feed(10.0 + 0.002 * k)
    assert clock() == pytest.approx(start + 0.2)  # a 1 s wall-clock timeout has not run out
    # The link goes silent: after the grace it runs at the wall's pace.
    t = clock()
    wall.t += AutopilotClock.GRACE + 1.0
    assert clock() == pytest.approx(t + 1.0)
    # Messages again: on from there, at the autopilot's pace, nothing counted twice.
    t = clock()
    clock.feed(10.3)
    assert clock() == pytest.approx(t)
    clock.feed(10.4)
    assert clock() == pytest.approx(t + 0.1)
    # A reboot (time_boot_ms from 0 again) goes on from where it was.
    clock.feed(0.4)
    assert clock() == pytest.approx(t + 0.1)
    clock.feed(0.9)
    assert clock() == pytest.approx(t + 0.6)
