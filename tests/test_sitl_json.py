"""The JSON physics backend for ArduPilot SITL (``uuvctl.sim.sitl_json`` and
``uuvctl sitl-physics``), without SITL: the frame codec, the JSON SITL's
parser reads, the accelerometer's specific force, lock step and refusals."""

from __future__ import annotations

import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from uuvctl.base import quaternion as quat
from uuvctl.model.thruster_model import G0
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim.sitl_json import FrameError, Physics, decode, encode, port
from uuvctl.sim.thruster_plant import ThrusterPlant

NEUTRAL = (1500,) * 8 + (0,) * 8


def sitl_bytes(magic=18458, rate=400, count=0, pwm=NEUTRAL) -> bytes:
    """A servo frame as SITL's C struct lays it out: little-endian uint16
    magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]."""
    return struct.pack("<HHI" + "H" * 16, magic, rate, count, *pwm)


def physics(vehicle=None, x0=(0.0, 0.0, 5.0), rpy_deg=(0.0, 0.0, 0.0), surface=None, **kw) -> Physics:
    vehicle = vehicle or load_vehicle("bluerov2_heavy")
    q0 = quat.from_euler(*np.radians(rpy_deg))
    return Physics(vehicle, ThrusterPlant(vehicle), x0, q0, surface=surface, **kw)


def answer_of(line: bytes) -> dict:
    return json.loads(line)


def neutral_vehicle():
    """W = B with both at the origin: no net force, no torque, at any attitude."""
    v = load_vehicle("bluerov2_heavy")
    return v.with_overrides(buoyancy=v.W, center_of_gravity=[0.0, 0.0, 0.0], center_of_buoyancy=[0.0, 0.0, 0.0])


def test_a_frame_decodes_as_sitls_struct_lays_it_out():
    pwm = tuple(range(1100, 1900, 50))
    frame = decode(sitl_bytes(rate=1200, count=70000, pwm=pwm))
    assert (frame.frame_rate, frame.frame_count, frame.pwm) == (1200, 70000, pwm)
    assert port(0) == 9002 and port(7) == 9072  # SITL's JSON port: 9002 + 10 per instance


@pytest.mark.parametrize("data, reason", [
    (sitl_bytes(magic=29569), "wrong magic"),  # the 32-channel frame
    (sitl_bytes(magic=1), "wrong magic"),
    (sitl_bytes()[:-2], "40 bytes"),
    (sitl_bytes() + b"\0", "40 bytes"),
    (sitl_bytes(rate=0), "frame_rate 0"),
])
def test_a_malformed_frame_is_refused_and_changes_nothing(data, reason):
    """Refused with its reason; the next good frame then gets the answer a
    twin that never saw the bad one gives (the vehicle moving, 1700 us)."""
    pwm = (1700,) * 8 + (0,) * 8
    p, twin = physics(), physics()
    for k in range(5):
        p.answer(decode(sitl_bytes(count=k, pwm=pwm)))
        twin.answer(decode(sitl_bytes(count=k, pwm=pwm)))
    with pytest.raises(FrameError, match=reason):
        p.answer(decode(data))
    assert p.answer(decode(sitl_bytes(count=5, pwm=pwm))) == twin.answer(decode(sitl_bytes(count=5, pwm=pwm)))
    assert p.t == pytest.approx(6 / 400) and np.any(p.s[7:13] != 0.0)


def test_the_json_is_compact_with_every_number_a_float():
    """SITL reads each vector with sscanf("[%f, %f, %f]") right after
    '"key":', and a bare integer fails its parser: no space after a colon,
    every number written with a decimal point or an exponent."""
    line = encode(2.0, [0, 0, 0], [0, 0, -9.80665], [1, 2, 3], [0, 0, 0], [1, 0, 0, 0])
    text = line.decode()
    assert text.startswith("\n{") and text.endswith("}\n")  # SITL parses between two newlines
    assert ": " not in text and ":[" in text
    numbers = re.findall(r"(?<![\w\"])-?\d[\d.eE+-]*", text)
    assert len(numbers) == 17 and all(re.search(r"[.eE]", n) for n in numbers), numbers
    got = json.loads(text)
    assert got == {"timestamp": 2.0, "imu": {"gyro": [0.0, 0.0, 0.0], "accel_body": [0.0, 0.0, -9.80665]},
                   "position": [1.0, 2.0, 3.0], "velocity": [0.0, 0.0, 0.0], "quaternion": [1.0, 0.0, 0.0, 0.0]}
    with pytest.raises(FrameError, match="non-finite"):
        encode(2.0, [0, 0, float("nan")], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0, 0])


def test_level_at_rest_the_accelerometer_reads_minus_g_on_z():
    p = physics(neutral_vehicle())
    got = answer_of(p.answer(decode(sitl_bytes())))
    assert got["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -G0], abs=1e-9)
    assert got["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert got["velocity"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert got["position"] == pytest.approx([0.0, 0.0, 5.0], abs=1e-12)  # NED: 5 m deep


@pytest.mark.parametrize("rpy_deg, expected", [
    # f = -g R^T e3: rolled right, the body's right axis dips, the support has a -y part
    ((30.0, 0.0, 0.0), (0.0, -G0 * math.sin(math.radians(30)), -G0 * math.cos(math.radians(30)))),
    # nose up: the support has a +x part
    ((0.0, 20.0, 0.0), (G0 * math.sin(math.radians(20)), 0.0, -G0 * math.cos(math.radians(20)))),
    ((0.0, 0.0, 90.0), (0.0, 0.0, -G0)),  # heading changes nothing
])
def test_a_known_attitude_gives_gravity_in_body_axes(rpy_deg, expected):
    p = physics(neutral_vehicle(), rpy_deg=rpy_deg)
    got = answer_of(p.answer(decode(sitl_bytes())))
    assert got["imu"]["accel_body"] == pytest.approx(expected, abs=1e-9)
    assert got["quaternion"] == pytest.approx(quat.from_euler(*np.radians(rpy_deg)).tolist(), abs=1e-12)


def test_servo_outputs_5_to_8_drive_the_verticals_with_t200_thrust():
    """BlueROV2 Heavy (ArduSub's vectored 6-DOF frame): outputs 5-8 are the
    verticals, above 1500 us pushing down. From rest, 4 x the T200's 1.82
    kgf (Blue Robotics' data at 1700 us, 16 V) and W - B accelerate the
    vehicle down through its mass and heave added mass (heave is decoupled
    from the other DOFs in this profile)."""
    v = load_vehicle("bluerov2_heavy")
    p = physics(v)
    a_z = (v.W - v.B + 4 * 1.82 * G0) / (v.m + 14.57)  # Z_wdot = -14.57 kg
    got = answer_of(p.answer(decode(sitl_bytes(pwm=(1500,) * 4 + (1700,) * 4 + (0,) * 8))))
    ax, ay, az = got["imu"]["accel_body"]
    assert az == pytest.approx(a_z - G0, rel=2e-3)
    assert abs(ax) < 1e-6 and abs(ay) < 1e-6
    assert got["velocity"][2] == pytest.approx(a_z / 400, rel=2e-3)  # one step of 1/400 s
    # The same PWM on the horizontals (1-4) moves nothing vertically.
    p = physics(v)
    got = answer_of(p.answer(decode(sitl_bytes(pwm=(1700,) * 4 + (1500,) * 4 + (0,) * 8))))
    assert got["imu"]["accel_body"][2] == pytest.approx((v.W - v.B) / (v.m + 14.57) - G0, rel=2e-3)


def test_lock_step_one_step_per_frame_a_resend_is_answered_again_a_restart_starts_over():
    p = physics()
    first = p.answer(decode(sitl_bytes(rate=400, count=0)))
    assert answer_of(first)["timestamp"] == pytest.approx(1 / 400)
    for count in range(1, 400):
        p.answer(decode(sitl_bytes(rate=400, count=count)))
    assert p.t == pytest.approx(1.0, abs=1e-12) and p.steps == 400
    s, last = p.s.copy(), p._answer
    again = p.answer(decode(sitl_bytes(rate=400, count=399)))  # SITL resent its frame: our answer was lost
    assert again == last and p.steps == 400 and np.array_equal(p.s, s)
    p.answer(decode(sitl_bytes(rate=1200, count=400)))  # SITL's rate moved: the step follows it
    assert p.t == pytest.approx(1.0 + 1 / 1200, abs=1e-12)
    # The vehicle has risen (B > W); SITL restarts: frame_count 0 again, back to the start pose.
    assert p.s[2] < 5.0 - 1e-3
    restarted = answer_of(p.answer(decode(sitl_bytes(rate=400, count=0))))
    assert p.restarts == 1 and restarted["timestamp"] == pytest.approx(1 / 400)
    assert restarted["position"][2] == pytest.approx(5.0, abs=1e-4)


@pytest.mark.parametrize("pwm, reason", [
    ((1500,) * 7 + (2500,) + (0,) * 8, "output 8 is 2500"),
    ((999,) + (1500,) * 7 + (0,) * 8, "output 1 is 999"),
])
def test_a_frame_with_pwm_out_of_range_is_refused_and_changes_nothing(pwm, reason):
    p = physics()
    p.answer(decode(sitl_bytes(count=0)))
    s, t, reply = p.s.copy(), p.t, p._answer
    with pytest.raises(ValueError, match=reason):
        p.answer(decode(sitl_bytes(count=1, pwm=pwm)))
    assert np.array_equal(p.s, s) and p.t == t and p._answer == reply


def test_unused_outputs_and_outputs_off_are_not_refused():
    """Outputs 9-16 (no thruster) may carry anything; 0 (no pulse, ArduSub
    before its motors start) is a thruster at rest."""
    p, q = physics(), physics()
    a = p.answer(decode(sitl_bytes(pwm=(1500,) * 8 + (65535,) * 8)))
    b = q.answer(decode(sitl_bytes(pwm=(0,) * 16)))
    assert a == b


def test_nan_pwm_and_a_bad_time_step_are_refused_and_change_nothing():
    p = physics()
    s = p.s.copy()
    with pytest.raises(ValueError, match="output 5 is nan"):
        p.step([1500.0] * 4 + [float("nan")] + [1500.0] * 11, 0.0025)
    with pytest.raises(ValueError, match="time step"):
        p.step([1500.0] * 16, float("inf"))
    with pytest.raises(ValueError, match="16 outputs"):
        p.step([1500.0] * 8, 0.0025)
    assert np.array_equal(p.s, s) and p.t == 0.0 and p.steps == 0


def test_a_profile_with_channels_beyond_16_is_refused():
    v = load_vehicle("bluerov2_heavy")
    data = v.to_dict()
    data["thrusters"][0]["channel"] = 17
    odd = type(v).from_dict(data, name="odd")
    with pytest.raises(ValueError, match="outputs 1..16"):
        Physics(odd, ThrusterPlant(odd), [0, 0, 1], [1, 0, 0, 0])


@pytest.mark.parametrize("args, message", [
    (["--noise-position", "-1"], "--noise-position: must be >= 0"),
    (["--current", "20", "0", "0"], "--current: each component must be within -10..10 m/s"),
    (["--initial-rpy-deg", "nan", "0", "0"], "--initial-rpy-deg: must be finite"),
    (["--thrusters-voltage", "30"], "--thrusters-voltage: must be <= 20"),
    (["--thrusters-failed", "9"], "thrusters: thruster numbers are 1 to 8"),
    (["-I", "300"], "instance: must be a whole number 0..255"),
    (["--vehicle", "no_such_profile"], "--vehicle"),
])
def test_bad_options_exit_2_with_the_simulators_check(args, message, capsys):
    from uuvctl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["sitl-physics", *args])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_the_verb_answers_a_frame_on_sitls_port_and_stops_on_ctrl_c(tmp_path):
    """``uuvctl sitl-physics -I N`` listens on UDP 9002 + 10 N and answers a
    frame as SITL would read it; a wrong-magic frame gets no answer."""
    from uuvctl.sim.sitl_json import port
    from uuvctl.sitl.ardusub import free_instance

    n = free_instance()  # not a fixed one: two runs on one machine side by side
    address = ("127.0.0.1", port(n))
    log = open(tmp_path / "out.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "sitl-physics", "-I", str(n), "--initial-position",
                             "0", "0", "2"], stdout=log, stderr=subprocess.STDOUT)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.5)
    try:
        end = time.monotonic() + 60
        while "listening" not in (tmp_path / "out.log").read_text():
            assert proc.poll() is None and time.monotonic() < end, (tmp_path / "out.log").read_text()
            time.sleep(0.1)
        sock.sendto(sitl_bytes(magic=7), address)
        with pytest.raises(socket.timeout):
            sock.recvfrom(65536)
        sock.sendto(sitl_bytes(rate=400, count=0), address)
        got = json.loads(sock.recvfrom(65536)[0])
        assert got["timestamp"] == pytest.approx(1 / 400)
        assert got["position"][2] == pytest.approx(2.0, abs=1e-3)
    finally:
        sock.close()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(20)
        log.close()
    out = (tmp_path / "out.log").read_text()
    assert code == 130 and "refused a frame" in out and "wrong magic 7" in out, out


@pytest.mark.parametrize("data", [b"", b"abc", b"-5", b"1.5", b"1e3", b"9" * 17])
def test_a_grant_that_is_not_whole_milliseconds_is_refused(data):
    from uuvctl.sim.sitl_json import parse_grant

    with pytest.raises(FrameError):
        parse_grant(data)


def test_with_a_pace_port_sitl_is_held_to_the_grants_and_runs_free_without_them(tmp_path):
    """``--pace-port P``: free until the first grant; then a frame whose step
    would take SITL past the granted time (ms) gets no answer until a grant
    covers it; with no grant for PACE_TIMEOUT the physics runs free."""
    from uuvctl.sim.sitl_json import PACE_TIMEOUT, port
    from uuvctl.sitl.ardusub import free_instance, free_udp_port

    n, pace = free_instance(), free_udp_port()
    address, pacer = ("127.0.0.1", port(n)), ("127.0.0.1", pace)
    log = open(tmp_path / "out.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "uuvctl.cli", "sitl-physics", "-I", str(n), "--pace-port",
                             str(pace)], stdout=log, stderr=subprocess.STDOUT)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    grants = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def step(count: int, timeout: float):
        """Frame ``count`` at 400 Hz (its step ends at (count + 1) * 2.5 ms); the answer's time, or None."""
        sock.settimeout(timeout)
        sock.sendto(sitl_bytes(rate=400, count=count), address)
        try:
            return json.loads(sock.recvfrom(65536)[0])["timestamp"]
        except socket.timeout:
            return None

    try:
        end = time.monotonic() + 60
        while "held to the grants" not in (tmp_path / "out.log").read_text():
            assert proc.poll() is None and time.monotonic() < end, (tmp_path / "out.log").read_text()
            time.sleep(0.1)
        assert step(0, 2.0) == pytest.approx(0.0025)  # no grant yet: free
        grants.sendto(b"5", pacer)
        time.sleep(0.05)
        assert step(1, 2.0) == pytest.approx(0.005)  # to 5 ms: granted
        assert step(2, 0.1) is None  # to 7.5 ms: held
        grants.sendto(b"10", pacer)
        sock.settimeout(2.0)
        assert json.loads(sock.recvfrom(65536)[0])["timestamp"] == pytest.approx(0.0075)  # held, then answered
        assert step(3, 2.0) == pytest.approx(0.010)
        t0 = time.monotonic()
        assert step(4, 3.0) == pytest.approx(0.0125)  # no grant comes: answered after the timeout
        assert time.monotonic() - t0 >= PACE_TIMEOUT * 0.9
        assert step(5, 2.0) == pytest.approx(0.015)  # and free until the next grant
    finally:
        sock.close()
        grants.close()
        proc.send_signal(signal.SIGINT)
        proc.wait(20)
        log.close()
    out = (tmp_path / "out.log").read_text()
    assert "no grant for" in out and "1 waits without one" in out, out


def test_the_bridges_free_grant_is_taken_and_never_holds():
    """The paced bridge sends Grants.FREE while nothing drives: the physics
    must take it (not refuse it as malformed) and then never hold."""
    from uuvctl.mavlink.pacing import Grants
    from uuvctl.sim.sitl_json import Pace, parse_grant

    pace = Pace()
    pace.grant(parse_grant(str(Grants.FREE).encode()))
    assert not pace.holds(10 * 365 * 24 * 3600.0)  # ten years of SITL time


def test_the_bridge_holds_sitl_just_past_each_telemetry_until_its_answer_went_out():
    """Paced at 50 Hz telemetry (ArduSub's stream comes 18-22 ms apart):
    after the answer to an odometry at SITL time t, SITL may run past the
    next telemetry (t + 22 ms at the latest) but stops well before the one
    after it, so it stands there until that answer: the moment an answer
    reaches ArduSub is SITL's, whatever the wall took. Unanswered, nothing
    more is granted until ANSWER_WAIT (wall) has passed."""
    from uuvctl.mavlink.pacing import ANSWER_WAIT, Grants
    from uuvctl.sim.sitl_json import parse_grant

    physics = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    physics.bind(("127.0.0.1", 0))
    physics.settimeout(0.5)
    grants = Grants(physics.getsockname()[1], 50.0, lambda topic: 1, "desired_wrench", lambda: True)

    def granted() -> float:
        return parse_grant(physics.recv(64)) / 1000.0  # ms

    try:
        wall = 100.0
        grants.published(10.0, wall)
        grants.answered(wall + 0.004)
        g = granted()
        assert 10.0 + 0.022 <= g < 10.0 + 0.02 + 0.01, g  # past the next telemetry, short of half a period more
        grants.published(10.02, wall + 0.01)  # the next odometry: not answered yet
        grants.tick(wall + 0.011)
        physics.settimeout(0.05)
        with pytest.raises(TimeoutError):
            granted()  # SITL stands at g
        grants.tick(wall + 0.01 + ANSWER_WAIT)  # the controller never answered: SITL goes on
        assert granted() == pytest.approx(g + 0.02)
    finally:
        physics.close()
        grants.sock.close()

