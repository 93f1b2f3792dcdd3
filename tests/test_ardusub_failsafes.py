"""ArduSub's own failsafes win over the bridge, on the real firmware (SITL
with the guard installed, speedup 1).

The bridge streams a dive (+Z 40 N) through the guard; each failure is
made as a pilot would meet it: a second station (254) sets SURFACE, a leak
(``SIM_PIN_MASK``, with ``FS_LEAK_ENABLE 2``), a low battery
(``BATT_FS_LOW_ACT 3``) and the pilot's station going silent
(``FS_GCS_ENABLE 4``, 3 s). ArduSub switches to SURFACE; the guard hands
the thrusters back at once, so the vehicle stops diving; the bridge
latches with the cause. The vehicle is watched on SERIAL1, the pilot's
heartbeat (system 255, ArduSub's GCS) goes there too.
"""

from __future__ import annotations

import time

import pytest
import sitl

pytestmark = [pytest.mark.sitl, pytest.mark.xdist_group("ardusub-sitl")]

DIVE = [0, 0, 40, 0, 0, 0]
GCS_TIMEOUT = 3.0  # s, FS_GCS_TIMEOUT
# PILOT_ACCEL_Z: SURFACE brakes the dive at ArduSub's vertical acceleration limit. At the
# default 100 cm/s^2 a 0.7 m/s dive coasts 0.27-0.41 m past the hand-back; at 250, 0.14-0.24 m
# (the pre-dive checklist of "Run on a BlueROV2" says so).
FAILSAFES = {"FS_LEAK_ENABLE": 2, "LEAK1_PIN": 0, "LEAK1_LOGIC": 0, "BATT_FS_LOW_ACT": 3, "BATT_LOW_TIMER": 1,
             "FS_GCS_ENABLE": 4, "FS_GCS_TIMEOUT": GCS_TIMEOUT, "PILOT_ACCEL_Z": 250}
SURFACE, MANUAL = 9, 19
COAST = 0.3  # m below where the guard handed back: the most the dive may go on


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    with sitl.vehicle(tmp_path_factory.mktemp("ardusub_failsafes"), guard=True, params=FAILSAFES) as (sim, obs):
        obs.interval(33, 10)  # GLOBAL_POSITION_INT: the depth
        obs.pilot(True)
        yield sim, obs


@pytest.fixture
def bridge(ros_node, tmp_path, vehicle):
    with sitl.bridges(ros_node, tmp_path, vehicle[0]) as start:
        b = start()
        b.wait_active(40)
        yield b


def _mode(obs) -> int:
    return obs.latest["HEARTBEAT"][1].custom_mode


def _diving(b, obs, seconds: float = 2.0) -> None:
    ok, message = b.arm(True)
    assert ok, message
    assert obs.wait(lambda: obs.armed() and _mode(obs) == MANUAL, 5), "not armed in MANUAL"
    b.stream(DIVE, seconds)
    assert not sitl.neutral(obs.servo_log[-1][1]), f"the dive never reached the thrusters:\n{b.proc.log()}"


def _stops_and_latches(b, obs, trigger, reason: str, within: float = 8.0) -> None:
    """``trigger()`` while diving: ArduSub in SURFACE, the guard hands the
    thrusters back (and says so), and for ``within``
    seconds of the dive still commanded the vehicle stops within COAST of
    where it was handed back and then rises; the bridge's status latches
    with ``reason``."""
    t_trigger = time.monotonic()
    trigger()
    assert b.wait(lambda: obs.latest["HEARTBEAT"][1].custom_mode == SURFACE, 10), "ArduSub did not go to SURFACE"
    t_mode = time.monotonic()
    while time.monotonic() - t_mode < within:  # the dive still commanded (the bridge is latched)
        b.stream(DIVE, 0.2)
    # Handed back: the guard says so the moment it yields (its STATUSTEXT); ArduSub's SURFACE
    # controller may itself push the verticals down afterwards, to hold its climb rate.
    handed = [t for t, m in obs.texts if t > t_trigger and "uuvctl guard: mode 9" in m and "handed back" in m]
    assert handed, [m for t, m in obs.texts if t > t_trigger]
    t0 = handed[0]
    z0 = [z for t, z in obs.depths if t <= t0][-1]
    after = [(round(t - t0, 1), z) for t, z in obs.depths if t > t0]
    deepest = max(z for _, z in after)
    print(f"{reason}: handed back at {z0:.2f} m, deepest {deepest:.2f} m, after {within:g} s {after[-1][1]:.2f} m")
    assert deepest <= z0 + COAST, f"went on down: {z0:.2f} m to {deepest:.2f} m: {after[::5]}"
    assert after[-1][1] < z0, "not rising after the failsafe"
    status = b.status[-1]
    # The sender of a mode command reaches the guard through ArduSub's
    # 4-message queue for scripts, which drops under load (the SITL peer's
    # README): named when the guard caught it, "a ground station's command"
    # when not; never anyone else.
    options = (reason, reason.replace("by system 254", "by a ground station's command"))
    assert status["latched"] and any(o in status["latched"] for o in options), status
    assert not status["armed"] and status["neutral"], status


def _recover(b, obs, station_cmd) -> None:
    """Back to MANUAL and disarmed, for the next test."""
    b.arm(False)
    station_cmd(176, 1, MANUAL)
    assert obs.wait(lambda: _mode(obs) == MANUAL and obs.armed() is False, 10)


@pytest.fixture
def station(vehicle):
    """A second ground station (254) on SERIAL2: ``station(cmd, *params)``."""
    with sitl.stations(vehicle[0]) as make:
        gcs = make(254)
        yield gcs.command


def test_a_surface_set_by_another_station_stops_the_dive(vehicle, bridge, station):
    sim, obs = vehicle
    _diving(bridge, obs)
    _stops_and_latches(bridge, obs, lambda: station(176, 1, SURFACE), "mode changed to SURFACE by system 254")
    _recover(bridge, obs, station)
    assert bridge.close() == 0


def test_the_leak_failsafe_stops_the_dive(vehicle, bridge, station):
    """A leak on the simulated sensor (LEAK1_PIN 0, dry low; SIM_PIN_MASK
    raises the pin). Skipped, with the reason, where the SITL build's leak
    detector reports no leak (no "Leak Detected", no SURFACE)."""
    sim, obs = vehicle
    _diving(bridge, obs)
    t0 = time.monotonic()
    try:
        assert obs.set_param("SIM_PIN_MASK", 1)
        if not obs.wait(lambda: any(t > t0 and "Leak Detected" in m for t, m in obs.texts) or _mode(obs) == SURFACE, 3):
            _recover(bridge, obs, station)
            reason = "this ArduSub SITL build's leak detector reports no leak for SIM_PIN_MASK on LEAK1_PIN 0"
            print(f"SKIP: {reason}")
            pytest.skip(reason)
        _stops_and_latches(bridge, obs, lambda: None, "failsafe: leak")
    finally:
        assert obs.set_param("SIM_PIN_MASK", 0)
    _recover(bridge, obs, station)
    assert bridge.close() == 0


def test_the_pilots_link_loss_fires_ardusubs_gcs_failsafe_while_the_bridge_runs(vehicle, bridge, station):
    """The pilot's station (255) stops beating while the bridge drives:
    ArduSub's GCS failsafe fires within FS_GCS_TIMEOUT + 1 s (the bridge is
    not ArduSub's GCS), SURFACE stops the dive, the bridge latches."""
    sim, obs = vehicle
    _diving(bridge, obs)
    t_lost = []

    def lose():
        obs.pilot(False)
        t_lost.append(time.monotonic())

    try:
        _stops_and_latches(bridge, obs, lose, "failsafe: GCS")
        fired = [t for t, m in obs.texts if t > t_lost[0] and "heartbeat lost" in m]
        assert fired, obs.texts[-5:]
        assert fired[0] - t_lost[0] <= GCS_TIMEOUT + 1.0, f"fired {fired[0] - t_lost[0]:.2f} s after the loss"
    finally:
        obs.pilot(True)
    _recover(bridge, obs, station)
    assert bridge.close() == 0


def test_the_low_battery_failsafe_stops_the_dive(vehicle, bridge, station):
    """Last: ArduSub's battery failsafe does not clear until a reboot."""
    sim, obs = vehicle
    _diving(bridge, obs)
    _stops_and_latches(bridge, obs, lambda: obs.set_param("BATT_LOW_VOLT", 30.0), "failsafe: battery")
    bridge.arm(False)
    assert bridge.close() == 0
