"""The ``ardusub`` node's parameters: their defaults, their meaning and their
validation into :class:`~uuvctl.mavlink.bridge.BridgeSettings`, without ROS
(``uuvctl ardusub --help``, the launch files and the tests read them too).
"""

from __future__ import annotations

from uuvctl.core.config import ConfigError, boolean, choice, number
from uuvctl.mavlink.bridge import ARM_MODES, DEFAULT_CONNECTION, DEFAULT_SAVED_PARAMS, OUTPUTS, BridgeSettings

#: name: (default, description); the ``ardusub`` node declares exactly these.
PARAMETERS: dict[str, tuple] = {
    "connection": (DEFAULT_CONNECTION, "pymavlink connection string: udpin:0.0.0.0:14550 (the BlueOS "
                                       "endpoint), tcp:HOST:PORT, /dev/ttyACM0,115200, ..."),
    "vehicle": ("bluerov2_heavy", "vehicle profile name or YAML path (thrusters, attainable wrench)"),
    "output": ("thrusters", "thrusters (direct control through the guard on the autopilot: "
                            "uuvctl ardusub --install-guard), passthrough (the fallback without Lua "
                            "scripting: RCIN pass-through, see the safety table in docs/safety.md) or manual_control "
                            "(ArduSub's own mixer, MANUAL_CONTROL)"),
    "wrench_timeout": (0.5, "no desired_wrench for this long [s]: neutral on every thruster"),
    "heartbeat_timeout": (2.0, "no vehicle heartbeat for this long [s]: odometry stops"),
    "rate": (50.0, "output stream [Hz] (ACTUATOR_CONTROL_TARGET, RC_CHANNELS_OVERRIDE or MANUAL_CONTROL)"),
    "telemetry_rate": (50.0, "rate requested of ATTITUDE_QUATERNION and the position messages [Hz]"),
    "rc_override_time": (0.5, "passthrough only: RC_OVERRIDE_TIME while the bridge runs [s], the "
                              "autopilot's own neutral after a dead bridge (restored at exit)"),
    "voltage": (16.0, "battery voltage [V] for the thruster model until the autopilot reports one"),
    "mode": ("MANUAL", "the ArduSub mode the bridge sets before it arms and drives in: MANUAL, STABILIZE or "
                       "ALT_HOLD (what ArduSub does with the outputs the guard hands back); any other mode, "
                       "set by a station, a switch or a failsafe, latches neutral"),
    "source_system": (0, "the bridge's MAVLink system id; 0 = the vehicle's own (component 191, a companion "
                         "computer) with the guard, ArduSub's MAV_GCS_SYSID for passthrough and manual_control, "
                         "whose messages ArduSub takes only from its GCS"),
    "signing_key": ("", "file holding the MAVLink 2 signing key (64 hex digits, mode 600); '' = unsigned. "
                        "uuvctl ardusub --setup-signing gives it to the autopilot"),
    "target_system": (0, "MAVLink system id of the vehicle; 0 = the first submarine heard"),
    "saved_params": (DEFAULT_SAVED_PARAMS, "passthrough only: file that keeps the autopilot's original "
                                           "parameters while the bridge runs (locked: one bridge per file)"),
    "frame_convention": ("ned", "ned (NED/FRD messages) or enu (REP-103 ENU/FLU)"),
    "world_frame": ("world", "header.frame_id of the odometry"),
    "body_frame": ("base_link", "child_frame_id of the odometry; a relative name is prefixed with the "
                                "vehicle's namespace (rov1/base_link), a leading / keeps it as it is"),
    "follow_controller": (True, "arm and disarm with the controller's `controller/status`"),
    "publish_clock": (False, "publish /clock from the autopilot's clock (ATTITUDE_QUATERNION's time_boot_ms) and "
                             "stamp the odometry with it, and run the bridge's own timeouts on it (a link silent "
                             "for 0.5 s of wall time advances it): for ArduSub SITL in lock step, so that nodes with "
                             "use_sim_time run on SITL's time and a slowed SITL is not a silent one; never on a "
                             "vehicle"),
    "pace_port": (0, "with publish_clock, on SITL only: the UDP port (localhost) of uuvctl sitl-physics' "
                     "--pace-port; SITL stands just past each telemetry until the controller's answer to its "
                     "odometry went out, so the loop through ROS is in lock step too; 0: off"),
    "allocation.mode": ("direction", "direction (keep the wrench's direction when it is not attainable) or "
                                     "priority (attitude first, then Z, then X, Y, N)"),
    "thrusters.failed": ([0], "thrusters (motor numbers, 1-based) to leave at neutral and allocate "
                              "around; [0] = none"),
}


def build_settings(values) -> BridgeSettings:
    """Validate the node's parameters; raises ConfigError naming the bad one."""
    for name in ("connection", "vehicle", "saved_params", "world_frame", "body_frame"):
        if not isinstance(values[name], str) or not values[name].strip():
            raise ConfigError(name, f"must be a non-empty string, got {values[name]!r}")
    choice(values, "output", OUTPUTS)
    choice(values, "mode", ARM_MODES)
    if not isinstance(values["signing_key"], str):
        raise ConfigError("signing_key", f"must be a file name or '', got {values['signing_key']!r}")
    choice(values, "frame_convention", ("ned", "enu"))
    boolean(values, "follow_controller")
    boolean(values, "publish_clock")
    pace_port(values)
    sysid, source = (_system_id(values, name) for name in ("target_system", "source_system"))
    rc_time = number(values, "rc_override_time", 0.1, 10.0)
    rate = number(values, "rate", 10.0, 400.0)
    if rc_time < 3.0 / rate:
        raise ConfigError("rc_override_time", f"must cover at least 3 output periods ({3.0 / rate:g} s)")
    return BridgeSettings(
        connection=values["connection"].strip(),
        output=values["output"],
        wrench_timeout=number(values, "wrench_timeout", 0.0, 10.0, lo_open=True),
        heartbeat_timeout=number(values, "heartbeat_timeout", 0.0, 60.0, lo_open=True),
        rate=rate,
        telemetry_rate=number(values, "telemetry_rate", 1.0, 400.0),
        rc_override_time=rc_time,
        voltage=number(values, "voltage", 6.0, 60.0),
        target_system=sysid,
        saved_params=values["saved_params"],
        source_system=source,
        mode=values["mode"],
        signing_key=values["signing_key"].strip(),
    )


def pace_port(values) -> int:
    """``pace_port``, checked: 0 (off) or a UDP port, and only on SITL's clock."""
    v = values["pace_port"]
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 65535:
        raise ConfigError("pace_port", f"must be a UDP port 1..65535, or 0 for none, got {v!r}")
    if v and values["publish_clock"] is not True:
        raise ConfigError("pace_port", "paces SITL's clock: it needs publish_clock true")
    return v


def _system_id(values, name: str) -> int:
    v = values[name]
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255:
        raise ConfigError(name, f"must be an integer in 0..255, got {v!r}")
    return v
