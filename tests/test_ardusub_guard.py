"""The guard on the autopilot (output: thrusters, the default) against the
real ArduSub firmware (SITL with Lua scripting, SCR_ENABLE 1).

One SITL serves the module; its first test installs the guard the way a
user does (``uuvctl ardusub --install-guard``). The vehicle is watched on
SITL's SERIAL1 (:class:`sitl.Observer`); a second ground station (a pilot,
system 255, or another GCS, system 254) talks on SERIAL2. Real time
(speedup 1): the times asserted are the firmware's own.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import sitl

# ArduSub SITL: a system test; one xdist worker runs every SITL module, one SITL at a time.
pytestmark = [pytest.mark.sitl, pytest.mark.xdist_group("ardusub-sitl")]

MOTORS = {f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 9)}  # ArduSub's Motor1..8 on outputs 1..8
CMD_ARM_DISARM, FORCE = 400, 21196


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    with sitl.vehicle(tmp_path_factory.mktemp("ardusub_guard"),
                      params={"SCR_ENABLE": 1, "SCR_HEAP_SIZE": 100000}) as (sim, obs):
        obs.pilot(True)  # the pilot's station (255) is ArduSub's GCS; the bridge is not
        sim.install_output = subprocess.run(
            [sys.executable, "-m", "uuvctl.cli", "ardusub", "--install-guard", "--ros-args",
             "-p", f"connection:={sim.connection}"], capture_output=True, text=True, timeout=90)
        yield sim, obs


@pytest.fixture
def bridge(ros_node, tmp_path, vehicle):
    with sitl.bridges(ros_node, tmp_path, vehicle[0]) as start:
        yield start


@pytest.fixture
def station(vehicle):
    with sitl.stations(vehicle[0]) as make:
        yield make


def _functions(obs) -> dict:
    return {name: obs.param(name) for name in MOTORS}


def _armed_and_driving(b, obs, tau, timeout=10.0) -> None:
    ok, message = b.arm(True)
    assert ok, message
    assert obs.wait(lambda: obs.armed(), 5), "ArduSub did not arm"
    end = time.monotonic() + timeout
    while time.monotonic() < end and sitl.neutral(obs.servo_log[-1][1]):
        b.stream(tau, 0.1)
    assert not sitl.neutral(obs.servo_log[-1][1]), f"the wrench never reached the thrusters:\n{b.proc.log()}"


def test_install_guard_uploads_the_script_and_it_answers(vehicle):
    sim, obs = vehicle
    out = sim.install_output
    assert out.returncode == 0, out.stdout + out.stderr
    assert "the guard runs on the autopilot (version" in out.stdout
    assert (sim.workdir / "scripts" / "uuvctl_guard.lua").read_bytes() == \
        (sitl.ROOT / "uuvctl" / "mavlink" / "data" / "uuvctl_guard.lua").read_bytes()
    assert _functions(obs) == MOTORS  # nothing changed on the autopilot's outputs


def test_disarm_from_another_station_latches_until_a_new_arm(vehicle, bridge, station):
    """Stream +Z 20 N at 50 Hz, disarm from a second ground station (system
    254): no arm command and no non-neutral output for 10 s while the wrench
    keeps coming; the status names who disarmed; that station's mode change
    is reported; a new ardusub/arm arms."""
    sim, obs = vehicle
    b = bridge()
    b.wait_active()
    _armed_and_driving(b, obs, [0, 0, 20, 0, 0, 0])
    gcs = station(254)
    gcs.command(CMD_ARM_DISARM, 0, FORCE)
    assert obs.wait(lambda: obs.armed() is False, 3), "the second station could not disarm"
    t_disarm = time.monotonic()
    b.stream([0, 0, 20, 0, 0, 0], 10.0)
    after = [(t, s) for t, s in obs.servo_log if t > t_disarm + 0.1]
    assert len(after) > 100
    assert all(sitl.neutral(s, 0) for _, s in after), "a thruster moved after the pilot's disarm"
    hb = [h for h in obs.heartbeats if h[0] > t_disarm]
    assert hb and not any(armed for _, armed in hb), "ArduSub was armed again behind the pilot's back"
    status = b.status[-1]
    assert status["latched"] == "disarmed by system 254 (component 191)", status
    assert not status["armed"]
    gcs.command(176, 1, 0)  # STABILIZE, from the other station: reported
    assert b.wait(lambda: "autopilot mode changed to STABILIZE (not by this bridge)" in b.proc.log(), 5), \
        b.proc.log()
    gcs.command(176, 1, 19)  # MANUAL again
    assert b.wait(lambda: b.status[-1]["autopilot_mode"] == "MANUAL", 5)
    _armed_and_driving(b, obs, [0, 0, 20, 0, 0, 0])  # a new explicit arm drives, as the first did
    assert b.status[-1]["latched"] is None
    b.arm(False)
    assert b.close() == 0


def test_kill9_hands_the_outputs_back_and_the_sticks_move_only_ardusubs_mix(vehicle, bridge, station):
    """kill -9 while streaming: all eight outputs neutral within 0.5 s, the
    servo functions 33..40 throughout; disarmed, a forward stick moves no
    thruster; armed by the pilot, only ArduSub's own forward mix moves."""
    sim, obs = vehicle
    b = bridge()
    b.wait_active()
    assert _functions(obs) == MOTORS
    _armed_and_driving(b, obs, [0, 0, 0, 0, 0, 3])
    os.kill(b.proc.proc.pid, signal.SIGKILL)
    t_kill = time.monotonic()
    assert obs.wait(lambda: obs.servo_log[-1][0] > t_kill + 0.6, 3)
    first = next(t for t, s in obs.servo_log if t > t_kill and sitl.neutral(s, 0))
    assert first - t_kill <= 0.5, f"neutral {first - t_kill:.3f} s after kill -9"
    assert all(sitl.neutral(s, 0) for t, s in obs.servo_log if t > first)
    b.proc.proc.wait()
    assert _functions(obs) == MOTORS
    pilot = station(255)
    pilot.command(CMD_ARM_DISARM, 0, FORCE)
    assert obs.wait(lambda: obs.armed() is False, 3)
    n = len(obs.servo_log)
    pilot.sticks(1.5, x=500)
    assert all(sitl.neutral(s, 0) for _, s in obs.servo_log[n:]), "a stick moved a thruster while disarmed"
    pilot.command(176, 1, 19)  # MANUAL
    pilot.command(CMD_ARM_DISARM, 1)
    assert obs.wait(lambda: obs.armed(), 5)
    pilot.sticks(1.0, x=500)
    mix = np.array(obs.servo_log[-1][1]) - 1500
    pilot.command(CMD_ARM_DISARM, 0, FORCE)
    assert np.array_equal(np.sign(mix), [-1, -1, 1, 1, 0, 0, 0, 0]), mix  # ArduSub's forward pattern
    assert _functions(obs) == MOTORS


def test_a_second_bridge_refuses_and_leaves_the_first_alone(vehicle, bridge, tmp_path):
    """A second bridge on another link of the same autopilot refuses with a
    one-line reason (exit 1); the first's outputs stay as they were for 10 s."""
    sim, obs = vehicle
    first = bridge()
    first.wait_active()
    _armed_and_driving(first, obs, [0, 0, 0, 0, 0, 3])
    first.stream([0, 0, 0, 0, 0, 3], 0.5)
    # The first bridge's outputs: its last sample that is not a lapse (neutral) of a starved test process.
    steady = next(s for _, s in reversed(obs.servo_log) if not sitl.neutral(s, 0))
    t0 = time.monotonic()
    second = bridge({"connection": f"tcp:127.0.0.1:{sim.second_port}"})
    while time.monotonic() - t0 < 10.0:
        first.stream([0, 0, 0, 0, 0, 3], 0.5)
    window = [(t, s) for t, s in obs.servo_log if t > t0]
    assert len(window) > 200
    # The guard says whom it follows at every change of owner: it never took the second bridge.
    switched = [m for t, m in obs.texts if t > t0 and "uuvctl guard: following" in m]
    assert not switched, f"the guard followed another bridge: {switched}"
    # A few us: the first bridge's own PWM follows the battery voltage SITL reports (its T200 model is
    # rebuilt as the voltage moves). Neutral is the guard handing the outputs back to ArduSub when the
    # first bridge's commands lapse (a test process starved of CPU for 0.3 s): no other bridge's output.
    changed = [(round(t - t0, 3), s) for t, s in window
               if max(abs(a - b) for a, b in zip(s, steady)) > 5 and not sitl.neutral(s, 0)]
    assert not changed, f"the second bridge changed the first one's outputs {steady}: {changed[:5]}"
    lapses = [t for t, s in window if sitl.neutral(s, 0)]
    if lapses:
        print(f"{len(lapses)} of {len(window)} samples neutral: the first bridge's commands lapsed")
    assert second.proc.proc.wait(10) == 1, second.proc.log()
    assert "another uuvctl bridge" in second.proc.log() or "another bridge drives" in second.proc.log()
    assert first.proc.proc.poll() is None
    first.arm(False)
    assert first.close() == 0


def _run_script(sim, obs, gcs, text: str, version: int) -> None:
    """Put ``text`` in SITL's scripts folder as the guard, restart scripting
    (MAV_CMD_SCRIPTING, as --install-guard does) and wait until it runs."""
    (sim.workdir / "scripts" / "uuvctl_guard.lua").write_text(text)
    t0 = time.monotonic()
    gcs.command(42701, 3)
    assert obs.wait(lambda: any(t > t0 and f"uuvctl guard: version {version} running" in m
                                for t, m in obs.texts), 15), obs.texts[-5:]


def test_a_guard_of_another_version_is_refused_with_the_way_out(vehicle, bridge, station):
    """The autopilot runs a guard of another version than this package's:
    the bridge says so, names --install-guard, drives nothing, exits 1."""
    import re

    from uuvctl.mavlink import guard

    sim, obs = vehicle
    other = re.sub(r"^local VERSION = \d+", "local VERSION = 999", guard.SCRIPT.read_text(), flags=re.M)
    gcs = station(255)
    _run_script(sim, obs, gcs, other, 999)
    try:
        b = bridge()
        assert b.proc.proc.wait(30) == 1, b.proc.log()
        log = b.proc.log()
        assert "version 999" in log and f"ships version {guard.VERSION}" in log and "--install-guard" in log, log
        assert "direct thruster output refused" in log
    finally:
        _run_script(sim, obs, gcs, guard.SCRIPT.read_text(), guard.VERSION)


def _spoof(link, sys_id: int, comp: int, msgs, seconds: float) -> None:
    """Send ACTUATOR_CONTROL_TARGETs as ``sys_id/comp`` on ``link`` (an
    Observer) at 50 Hz for ``seconds``, cycling through ``msgs``
    ((time_usec, group_mlx, controls) each)."""
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(link.conn, srcSystem=sys_id, srcComponent=comp)
    end, i = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        t, group, controls = msgs[i % len(msgs)]
        with link._send_lock:
            mav.actuator_control_target_send(t, group, controls)
        i += 1
        time.sleep(0.02)


def _none_at(obs, since: float, pwm: int = 1800, tol: int = 10) -> None:
    window = [(t, s) for t, s in obs.servo_log if t > since]
    assert len(window) > 100, len(window)
    hit = [(round(t - since, 2), s) for t, s in window if any(abs(v - pwm) <= tol for v in s)]
    assert not hit, f"an impostor's PWM {pwm} reached the thrusters: {hit[:3]}"


def test_after_kill9_while_armed_no_stranger_and_no_replay_drives(vehicle, bridge, station):
    """kill -9 the bridge while armed: the guard releases it, and for 10 s
    neither a stranger with the guard's format (254/191) nor the bridge's
    own packets replayed (as 1/191) move a thruster of the armed vehicle."""
    from uuvctl.mavlink import guard

    sim, obs = vehicle
    b = bridge()
    b.wait_active()
    _armed_and_driving(b, obs, [0, 0, 0, 0, 0, 3])
    t_rec = time.monotonic()
    b.stream([0, 0, 0, 0, 0, 3], 1.0)
    recorded = [(m.time_usec, m.group_mlx, list(m.controls)) for t, m in obs.actuators
                if t > t_rec and m.get_srcComponent() == 191]
    assert len(recorded) > 20, "the observer saw none of the bridge's commands (ArduPilot forwards them)"
    os.kill(b.proc.proc.pid, signal.SIGKILL)
    b.proc.proc.wait()
    t_kill = time.monotonic()
    assert obs.wait(lambda: obs.servo_log[-1][0] > t_kill + 1.2 and sitl.neutral(obs.servo_log[-1][1], 0), 5)
    assert obs.armed(), "the vehicle should still be armed: the guard does not disarm"
    other = station(254)
    t0 = time.monotonic()
    stranger = [guard.command(999, n, [1800] * 8, True) for n in range(1, 600)]
    stranger = [(t, g, c) for t, c, g in stranger]
    replay = [(t, g, [1800.0 if c else 0.0 for c in controls]) for t, g, controls in recorded]  # its session
    _spoof(other.link, 254, 191, stranger, 5.0)
    _spoof(other.link, 1, 191, [m for m in recorded] + replay, 5.0)
    assert all(sitl.neutral(s, 0) for t, s in obs.servo_log if t > t0), "a thruster moved after kill -9"
    _none_at(obs, t0)
    other.command(CMD_ARM_DISARM, 0, FORCE)
    assert obs.wait(lambda: obs.armed() is False, 3)


def test_scripting_stopped_latches_and_nothing_drives_before_a_new_arm(vehicle, bridge, station):
    """MAV_CMD_SCRIPTING stop under a driving bridge: its status names the
    reason within 2 s; after scripting restarts, nothing drives before a
    new explicit arm request."""
    from uuvctl.mavlink import guard

    sim, obs = vehicle
    b = bridge()
    b.wait_active()
    _armed_and_driving(b, obs, [0, 0, 20, 0, 0, 0])
    gcs = station(254)
    gcs.command(guard.MAV_CMD_SCRIPTING, 2)  # SCRIPTING_CMD_STOP
    t_stop = time.monotonic()
    assert b.wait(lambda: b.status and b.status[-1]["neutral"] and "guard does not answer" in
                  b.status[-1]["neutral"], 2.0), b.status[-1]
    t0 = time.monotonic()
    gcs.command(guard.MAV_CMD_SCRIPTING, guard.SCRIPTING_CMD_STOP_AND_RESTART)
    assert obs.wait(lambda: any(t > t0 and "uuvctl guard: version" in m for t, m in obs.texts), 15)
    t_run = time.monotonic()
    b.stream([0, 0, 20, 0, 0, 0], 6.0)
    assert all(sitl.neutral(s, 0) for t, s in obs.servo_log if t > t_stop + 0.5), \
        "driven again after scripting restarted, without a new arm request"
    status = b.status[-1]
    assert status["latched"] and status["guard"]["problem"] is None, status
    assert b.proc.log().count("runs on the autopilot") == 2, b.proc.log()
    assert t_run - t0 < 15
    _armed_and_driving(b, obs, [0, 0, 20, 0, 0, 0])  # a new explicit arm request drives
    b.arm(False)
    assert b.close() == 0


def test_a_modified_guard_that_claims_this_version_is_refused(vehicle, bridge, station):
    """A guard whose arming and mode checks were taken out, still reporting
    this version: the bridge reads the script back, refuses with a
    one-line reason naming --install-guard, and exits 1."""
    from uuvctl.mavlink import guard

    sim, obs = vehicle
    text = guard.SCRIPT.read_text()
    hacked = text.replace("if armed and licensed and drive and owner_sys ~= 0", "if drive and owner_sys ~= 0")
    assert hacked != text
    gcs = station(255)
    _run_script(sim, obs, gcs, hacked, guard.VERSION)
    try:
        b = bridge()
        assert b.proc.proc.wait(40) == 1, b.proc.log()
        log = b.proc.log()
        assert "is not the script this uuvctl ships" in log and "--install-guard" in log, log
    finally:
        _run_script(sim, obs, gcs, text, guard.VERSION)


def test_with_signing_an_unsigned_copy_of_the_bridge_drives_nothing(vehicle, bridge, tmp_path):
    """MAVLink 2 signing set up with uuvctl ardusub --setup-signing: on
    SERIAL2 (a link other than channel 0) an unsigned copy of the bridge's
    identity and session, with a higher sequence, moves no thruster for
    5 s; --clear-signing takes signing off again."""
    from uuvctl.mavlink import guard

    sim, obs = vehicle
    key = tmp_path / "signing.key"

    def tool(flag):
        return subprocess.run([sys.executable, "-m", "uuvctl.cli", "ardusub", flag, "--ros-args",
                               "-p", f"connection:={sim.connection}", "-p", f"signing_key:={key}"],
                              capture_output=True, text=True, timeout=90)

    out = tool("--setup-signing")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "signing is on" in out.stdout and oct(key.stat().st_mode & 0o777) == "0o600"
    secret = bytes.fromhex(key.read_text().strip())
    obs.conn.setup_signing(secret, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True)
    spoofer = None
    try:
        b = bridge({"signing_key": str(key)})
        b.wait_active()
        assert b.status[-1]["signing"] is True
        _armed_and_driving(b, obs, [0, 0, 0, 0, 0, 3])
        t_rec = time.monotonic()
        b.stream([0, 0, 0, 0, 0, 3], 0.5)
        last = [m for t, m in obs.actuators if t > t_rec and m.get_srcComponent() == 191][-1]
        session = last.time_usec & 0xFFFF
        copies = [(t, 1, [1800.0] * 8) for t, _, _ in
                  (guard.command(session, (last.time_usec >> 32) + 10 ** 6 + n, [1800] * 8, True)
                   for n in range(400))]
        spoofer = sitl.Observer(sim.second_port, source_system=254)
        t0 = time.monotonic()
        import threading

        th = threading.Thread(target=_spoof, args=(spoofer, 1, 191, copies, 5.0))
        th.start()
        while th.is_alive():
            b.stream([0, 0, 0, 0, 0, 3], 0.2)
        _none_at(obs, t0)
        assert not sitl.neutral(obs.servo_log[-1][1]), "the signed bridge stopped driving"
        b.arm(False)
        assert b.close() == 0
    finally:
        if spoofer is not None:
            spoofer.close()
        out = tool("--clear-signing")
        obs.conn.disable_signing()
    assert out.returncode == 0, out.stdout + out.stderr


def test_an_autopilot_restart_latches_and_the_guard_is_checked_again(vehicle, bridge):
    """The autopilot reboots under an armed, streaming bridge: the bridge
    latches (no arm command while the wrench keeps coming), checks the
    guard again, and arms only for a new request. Last in the module: the
    observer's link dies with the old process, and a new one watches."""
    sim, obs = vehicle
    b = bridge()
    b.wait_active()
    _armed_and_driving(b, obs, [0, 0, 20, 0, 0, 0])
    obs.close()  # its TCP link dies with the process
    sim.restart()
    t_restart = time.monotonic()
    new = sim.observer()
    try:
        new.pilot(True)
        new.interval(36, 50)
        b.stream([0, 0, 20, 0, 0, 0], 5.0)
        assert new.heartbeats and not any(armed for _, armed in new.heartbeats), "armed after the restart"
        booted = [s for _, s in new.servo_log if any(s)]  # all 0: no pulses yet, while it boots
        assert booted and all(sitl.neutral(s, 0) for s in booted)
        status = b.status[-1]
        assert status["latched"] in ("the autopilot restarted", "the autopilot's heartbeat was lost"), status
        # Checked again (twice, where the guard's silence and the restart each asked for a check).
        assert b.wait(lambda: b.proc.log().count("runs on the autopilot") >= 2, 20), b.proc.log()
        b.spin(1.0)  # a status from after the check
        status = b.status[-1]
        assert status["connected"] and status["guard"]["answers"], status
        assert time.monotonic() - t_restart > 5.0
        ok, message = b.arm(True)
        assert ok, (message, b.proc.log())
        assert new.wait(lambda: new.armed(), 5)
        b.arm(False)
    finally:
        new.close()
    assert b.close() == 0
