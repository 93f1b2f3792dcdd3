"""Pure MAVLink logic for the ArduSub bridge: no sockets, no ROS, no clock of
its own (every function takes ``now``, a monotonic time in seconds).

* :class:`StateTracker` turns ArduSub telemetry into the controller's state
  (NED world, FRD body, SI units) and says which parts of it are known;
* :class:`ThrusterOutput` and :func:`manual_control` turn a body wrench tau
  into what goes on the wire (RC_CHANNELS_OVERRIDE PWM or MANUAL_CONTROL);
* :class:`SavedParams` keeps the autopilot parameters the bridge changes on
  disk (locked while a bridge runs), so a bridge killed with ``kill -9``
  can put them back; :func:`originals` never takes pass-through values for
  ArduSub's own;
* :func:`check_wrench` refuses NaN and absurd wrenches.

Message fields are read by name (``msg.q1``), so anything with those
attributes works: pymavlink messages or plain test doubles.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import math
import os
from pathlib import Path

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.base.validate import InputError, check_quaternion, check_state

# MAVLink and ArduPilot constants (common.xml, ardupilotmega.xml, ArduSub)
MAV_TYPE_GCS = 6
MAV_TYPE_SUBMARINE = 12
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_COMP_ID_MISSIONPLANNER = 190
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
FORCE_DISARM = 21196  # param2 of ARM_DISARM: disarm whatever the autopilot thinks
SERVO_FUNCTION_RCIN1 = 51  # SERVOn_FUNCTION = 50 + k: output n follows RC input k
SERVO_FUNCTION_RCIN16 = 66
SERVO_FUNCTION_MOTOR1 = 33  # ArduSub's default: output n drives motor n (SERVOn_FUNCTION = 32 + n)
RC_OVERRIDE_TIME_DEFAULT = 3.0  # s, ArduSub's default
PWM_NEUTRAL = 1500
PWM_MIN, PWM_MAX = 1100, 1900  # the T200's ESC range
UINT16_MAX = 65535  # RC_CHANNELS_OVERRIDE: "ignore this channel"

MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_VFR_HUD = 74
MSG_SYS_STATUS = 1
MSG_BATTERY_STATUS = 147

SUB_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE", 9: "SURFACE",
             16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT", 21: "SURFTRAK"}

#: Variance that marks a component of the published state as unknown. A
#: variance cannot be negative, so no consumer can mistake it for a real one
#: (the convention of sensor_msgs for "no estimate").
UNKNOWN = -1.0

MAX_WRENCH = 1e4  # N, N m: beyond any thruster set a bridge drives; larger is garbage


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The vehicle state in the controller's conventions.

    ``x`` NED position [m], ``q`` body->NED quaternion [eta, e1, e2, e3],
    ``nu`` body FRD velocity [u, v, w, p, q, r]; ``known_x`` (3) and
    ``known_nu`` (6) flag which components come from a measurement.
    Unknown components are 0, never NaN, and must not close a loop.
    """

    x: np.ndarray
    q: np.ndarray
    nu: np.ndarray
    known_x: tuple[bool, bool, bool]
    known_nu: tuple[bool, bool, bool, bool, bool, bool]

    @property
    def has_position(self) -> bool:
        return all(self.known_x)

    def pose_variance(self) -> list[float]:
        """Diagonal of the 6x6 pose covariance (x, y, z, rot x, y, z)."""
        return [0.0 if k else UNKNOWN for k in self.known_x] + [0.0, 0.0, 0.0]

    def twist_variance(self) -> list[float]:
        return [0.0 if k else UNKNOWN for k in self.known_nu]


class StateTracker:
    """Keeps the latest attitude, position and depth from ArduSub's telemetry.

    Attitude and body rates: ATTITUDE_QUATERNION (ArduPilot's q is body FRD
    -> NED, scalar first, the same convention as ours). Position and velocity:
    LOCAL_POSITION_NED once the navigation filter has an origin, the velocity
    rotated into the body frame (nu = R(q)^T v_ned). Depth always from
    GLOBAL_POSITION_INT (relative_alt, negative below the surface; vz) or
    VFR_HUD (alt, climb); before the position arrives, or once it is older
    than ``position_timeout``, depth is all that is known.
    """

    def __init__(self, position_timeout: float = 0.5):
        self.position_timeout = position_timeout
        self.q = None
        self.omega = None
        self.attitude_time = None
        self.position = None  # (x_ned, v_ned, time)
        self.depth = None  # (z, vz or None, time)
        self.rejected = 0

    def update(self, msg, now: float) -> bool:
        """Take one message; True if it is the attitude (a new state is due).
        Implausible values are counted in ``rejected`` and change nothing."""
        kind = msg.get_type()
        try:
            if kind == "ATTITUDE_QUATERNION":
                q = check_quaternion([msg.q1, msg.q2, msg.q3, msg.q4])
                omega = [float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)]
                check_state([0, 0, 0], q, [0, 0, 0, *omega])
                self.q, self.omega, self.attitude_time = q, np.array(omega), now
                return True
            if kind == "LOCAL_POSITION_NED":
                x, _, v = check_state([msg.x, msg.y, msg.z], [1, 0, 0, 0], [msg.vx, msg.vy, msg.vz, 0, 0, 0])
                self.position = (x, v[:3], now)
            elif kind == "GLOBAL_POSITION_INT":
                z, vz = -msg.relative_alt / 1000.0, msg.vz / 100.0  # mm up -> m down; cm/s NED
                check_state([0, 0, z], [1, 0, 0, 0], [0, 0, vz, 0, 0, 0])
                self.depth = (z, vz, now)
            elif kind == "VFR_HUD":
                z, vz = -float(msg.alt), -float(msg.climb)
                check_state([0, 0, z], [1, 0, 0, 0], [0, 0, vz, 0, 0, 0])
                if self.depth is None or now - self.depth[2] > self.position_timeout:
                    self.depth = (z, vz, now)  # GLOBAL_POSITION_INT, when it comes, is preferred
        except (InputError, TypeError, ValueError):
            self.rejected += 1
        return False

    def estimate(self, now: float) -> Estimate | None:
        """The current state, or None before the first attitude."""
        if self.q is None:
            return None
        q, R = self.q, quat.R(self.q)
        fresh = self.position_timeout
        depth = self.depth if self.depth is not None and now - self.depth[2] <= fresh else None
        if self.position is not None and now - self.position[2] <= fresh:
            x, v_ned, _ = self.position
            x = np.array(x)
            if depth is not None:
                # Depth below the surface, not below the filter's origin (set
                # wherever the vehicle was when it got one): no jump when the
                # position arrives, and the depth a pilot reads.
                x[2] = depth[0]
            return Estimate(x, q, np.concatenate([R.T @ v_ned, self.omega]), (True, True, True), (True,) * 6)
        x = np.zeros(3)
        v_ned = np.zeros(3)
        known_nu = (False, False, False, True, True, True)
        if depth is not None:
            x[2], v_ned[2] = depth[0], depth[1]
            # Only the vertical speed is measured; with no horizontal motion
            # assumed, w = (R^T v)_z is good near level, u and v are unknown.
            known_nu = (False, False, True, True, True, True)
        return Estimate(x, q, np.concatenate([R.T @ v_ned, self.omega]), (False, False, depth is not None), known_nu)


def check_wrench(tau) -> np.ndarray:
    """tau as 6 floats; raises InputError for NaN, infinity or absurd size."""
    try:
        tau = np.asarray(tau, dtype=float).reshape(6)
    except (TypeError, ValueError) as exc:
        raise InputError(f"wrench must be 6 numbers: {exc}") from None
    if not np.all(np.isfinite(tau)):
        raise InputError("wrench has NaN or infinite values")
    if np.max(np.abs(tau)) > MAX_WRENCH:
        raise InputError(f"wrench component {np.max(np.abs(tau)):.3g} beyond {MAX_WRENCH:g} N / N m")
    return tau


def battery_voltage(msg) -> float | None:
    """Battery voltage [V] from BATTERY_STATUS or SYS_STATUS; None if unknown."""
    kind = msg.get_type()
    if kind == "BATTERY_STATUS":
        mv = msg.voltages[0] if len(msg.voltages) else UINT16_MAX
    elif kind == "SYS_STATUS":
        mv = msg.voltage_battery
    else:
        return None
    if mv in (0, UINT16_MAX, -1) or not 1000 <= mv <= 60000:
        return None
    return mv / 1000.0


def neutral_channels(channels) -> list[int]:
    """RC_CHANNELS_OVERRIDE chan1..8: neutral on the given (1-based) channels,
    ignore on the others."""
    out = [UINT16_MAX] * 8
    for ch in channels:
        out[ch - 1] = PWM_NEUTRAL
    return out


class ThrusterOutput:
    """tau -> the vehicle's thruster chain (:class:`uuvctl.core.drive.Drive`,
    as the controller's: the allocation within the limits at the battery
    voltage, the T200 PWM, reversed thrusters) -> RC_CHANNELS_OVERRIDE
    chan1..8.

    ``make_drive(voltage)`` returns the Drive at that battery voltage; it is
    built again when the voltage moves by more than ``VOLTAGE_STEP``, so
    saturation keeps the wrench's direction instead of clipping at the PWM
    limits of a sagging battery.
    """

    VOLTAGE_STEP = 0.2  # V

    def __init__(self, channels, make_drive):
        self.channels = [int(c) for c in channels]
        if len(set(self.channels)) != len(self.channels) or not all(1 <= c <= 8 for c in self.channels):
            raise ValueError(f"thruster channels must be distinct and within 1..8, got {self.channels}")
        self.make_drive = make_drive
        self.neutral = neutral_channels(self.channels)
        self._drive = None
        self._drive_voltage = None

    def drive(self, voltage: float):
        if self._drive is None or abs(voltage - self._drive_voltage) > self.VOLTAGE_STEP:
            self._drive, self._drive_voltage = self.make_drive(voltage), voltage
        return self._drive

    def pwm(self, tau, voltage: float):
        """(chan1..8 for RC_CHANNELS_OVERRIDE, the drive's Command: thrust,
        PWM, achieved wrench, saturation). A non-finite tau raises."""
        cmd = self.drive(voltage).command(np.asarray(tau, dtype=float))
        pwm = np.clip(np.rint(cmd.pwm), PWM_MIN, PWM_MAX).astype(int)
        out = list(self.neutral)
        for ch, value in zip(self.channels, pwm):
            out[ch - 1] = int(value)
        return out, cmd


def manual_control(tau, max_wrench) -> tuple[int, int, int, int]:
    """MANUAL_CONTROL (x, y, z, r) for ArduSub's own mixer, each axis scaled
    by the vehicle's attainable maximum in that direction. ``max_wrench`` is
    6 (min, max) pairs. x forward, y right, r yaw right in +-1000; z is
    throttle, 0..1000 with 500 neutral and above 500 up, so +Z (down) is
    below 500. Roll and pitch torques have no stick here (ArduSub's modes
    own them)."""
    tau = np.asarray(tau, dtype=float)

    def axis(i: int) -> float:
        lo, hi = max_wrench[i]
        ref = hi if tau[i] >= 0 else -lo
        return float(np.clip(tau[i] / ref, -1.0, 1.0)) if ref > 0 else 0.0

    return (int(round(1000 * axis(0))), int(round(1000 * axis(1))),
            int(round(500 - 500 * axis(2))), int(round(1000 * axis(5))))


class LockedError(RuntimeError):
    """Another live bridge holds the saved-parameter file."""


class SavedParams:
    """The autopilot parameters the bridge changes, saved on disk before it
    changes them and removed once they are back.

    The file is JSON, ``{"system_id": 1, "params": {"SERVO1_FUNCTION": 33, ...}}``,
    written to a temporary file, flushed to disk and renamed, so a crash or a
    full disk never leaves a half-written file in its place. A bridge that
    uses it holds an exclusive lock on ``PATH.lock`` (flock: the kernel
    drops it when the process dies, however it dies), so a second bridge
    never mistakes a live bridge's file for one left by a crash.
    """

    def __init__(self, path):
        self.path = Path(os.path.expanduser(str(path)))
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        self.lock_fd: int | None = None

    def lock(self) -> None:
        """Take the lock for this process; raises LockedError naming the
        holder, or OSError if the folder cannot be written."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise LockedError(f"another bridge (pid {holder}, or the watchdog it left putting the parameters "
                              f"back) is using {self.path}: one bridge per vehicle; this one does not drive") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.lock_fd = fd

    def unlock(self) -> None:
        if self.lock_fd is not None:
            os.close(self.lock_fd)
            self.lock_fd = None

    def load(self, system_id: int) -> dict[str, float] | None:
        """The saved values for this autopilot, or None if there are none.
        Raises ValueError for an unreadable file or one of another autopilot."""
        try:
            doc = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot read the saved parameters {self.path}: {exc}") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
            raise ValueError(f"{self.path} is not a saved-parameter file")
        if doc.get("system_id") != system_id:
            raise ValueError(f"{self.path} holds the parameters of system {doc.get('system_id')}, "
                             f"not of system {system_id}")
        params = doc["params"]
        if not all(isinstance(k, str) and isinstance(v, (int, float)) and math.isfinite(v)
                   for k, v in params.items()):
            raise ValueError(f"{self.path} has malformed values")
        return {k: float(v) for k, v in params.items()}

    def save(self, system_id: int, params: dict[str, float]) -> None:
        """Raises OSError (a full disk, no permission); the old file stays."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            with open(tmp, "w") as fh:
                json.dump({"system_id": system_id, "params": params}, fh, indent=1)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        finally:
            if tmp.exists():
                tmp.unlink()

    def clear(self) -> None:
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def is_passthrough(params: dict[str, float]) -> bool:
    """Some SERVOn_FUNCTION follows an RC input (RCIN1..16): what a bridge sets."""
    return any(k.startswith("SERVO") and k.endswith("_FUNCTION")
               and SERVO_FUNCTION_RCIN1 <= v <= SERVO_FUNCTION_RCIN16 for k, v in params.items())


def originals(found: dict[str, float], channels) -> dict[str, float]:
    """The values to put back at exit, from those found on the autopilot.
    Pass-through values are never originals: where they are found (a bridge
    died with them set), ArduSub's defaults for the frame take their place:
    SERVOn_FUNCTION = Motor n and RC_OVERRIDE_TIME 3 s."""
    if not is_passthrough(found):
        return dict(found)
    out = dict(found)
    for ch in channels:
        key = f"SERVO{ch}_FUNCTION"
        if key in out and SERVO_FUNCTION_RCIN1 <= out[key] <= SERVO_FUNCTION_RCIN16:
            out[key] = float(SERVO_FUNCTION_MOTOR1 - 1 + ch)
    if "RC_OVERRIDE_TIME" in out:
        out["RC_OVERRIDE_TIME"] = RC_OVERRIDE_TIME_DEFAULT
    return out


def passthrough_params(channels, rc_override_time: float) -> dict[str, float]:
    """What the bridge sets for direct thruster control: output n follows
    RC input n (SERVOn_FUNCTION = RCINn), and overrides time out after
    ``rc_override_time`` so the autopilot goes neutral by itself when the
    bridge dies."""
    params = {f"SERVO{ch}_FUNCTION": float(SERVO_FUNCTION_RCIN1 - 1 + ch) for ch in channels}
    params["RC_OVERRIDE_TIME"] = float(rc_override_time)
    return params


class Deadline:
    """A timeout on a monotonic clock: ``expired(now)`` once ``timeout``
    seconds have passed since the last ``feed`` (or if never fed)."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.last: float | None = None

    def feed(self, now: float) -> None:
        self.last = now

    def expired(self, now: float) -> bool:
        return self.last is None or now - self.last > self.timeout

    def age(self, now: float) -> float | None:
        return None if self.last is None else now - self.last
