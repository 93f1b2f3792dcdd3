"""The ArduSub bridge's MAVLink side (pymavlink), without ROS.

One thread owns the link: it reads every message, keeps the GCS heartbeat
(system id 255, 2 Hz), streams the output at ``rate`` Hz and runs the
failsafes on the monotonic clock, so they act even if the caller (the ROS
node) stalls. Other threads call :meth:`Bridge.command`, :meth:`Bridge.arm`
and :meth:`Bridge.stop`.

Direct thruster control (``output="thrusters"``) goes through ArduSub's RC
input pass-through: at start the bridge saves SERVOn_FUNCTION and
RC_OVERRIDE_TIME to disk (:class:`~uuvctl.io.mavlink.SavedParams`), sets
SERVOn_FUNCTION = RCINn and a short RC_OVERRIDE_TIME, and then streams
RC_CHANNELS_OVERRIDE with the PWM of each thruster. At stop it sends
neutral, disarms and puts the saved values back. After a ``kill -9`` the
autopilot drops the overrides by itself after RC_OVERRIDE_TIME, and the next
start (or :func:`restore`) puts the saved values back.
"""

from __future__ import annotations

import array
import dataclasses
import os
import threading
import time
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")  # RC_CHANNELS_OVERRIDE's 18 channels, MAVLink 2 framing

from pymavlink import mavutil  # noqa: E402

from . import mavlink as mav  # noqa: E402

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"  # the BlueOS topside endpoint
DEFAULT_SAVED_PARAMS = "~/.local/state/uuvctl/ardusub_params.json"
HEARTBEAT_PERIOD = 0.5  # s (2 Hz)
MIN_SEND_GAP = 0.004  # s: a wrench is sent at once unless the last send was this recent
PARAM_TIMEOUT = 1.0  # s per attempt
PARAM_RETRIES = 4
ARM_RETRY = 1.0  # s


class BridgeError(RuntimeError):
    pass


@dataclasses.dataclass(frozen=True)
class BridgeSettings:
    connection: str = DEFAULT_CONNECTION
    output: str = "thrusters"  # or "manual_control"
    wrench_timeout: float = 0.5  # s without a wrench: neutral
    heartbeat_timeout: float = 2.0  # s without the vehicle's heartbeat: no state
    rate: float = 50.0  # Hz, the output stream
    telemetry_rate: float = 50.0  # Hz, requested of ATTITUDE_QUATERNION and the position messages
    rc_override_time: float = 0.5  # s, RC_OVERRIDE_TIME while the bridge runs
    voltage: float = 16.0  # V, until the autopilot reports its battery
    target_system: int = 0  # 0: the first submarine heard
    saved_params: str = DEFAULT_SAVED_PARAMS
    source_system: int = 255
    source_component: int = 190  # MAV_COMP_ID_MISSIONPLANNER


class Bridge:
    """``output``: a :class:`~uuvctl.io.mavlink.ThrusterOutput` (thrusters)
    or ``None``; ``max_wrench``: 6 (min, max) pairs for manual_control.
    ``on_state(Estimate)`` is called on the link thread at the attitude rate
    while the vehicle's heartbeat is fresh; ``on_event(level, text)`` for
    things a pilot must know."""

    def __init__(self, settings: BridgeSettings, output=None, max_wrench=None,
                 on_state: Callable | None = None, on_event: Callable | None = None,
                 clock: Callable[[], float] = time.monotonic, connect=None):
        if settings.output == "thrusters" and output is None:
            raise ValueError("output 'thrusters' needs the vehicle's thrusters")
        if settings.output == "manual_control" and max_wrench is None:
            raise ValueError("output 'manual_control' needs the vehicle's attainable wrench")
        self.settings = settings
        self.output = output
        self.max_wrench = max_wrench
        self.on_state = on_state or (lambda est: None)
        self.on_event = on_event or (lambda level, text: None)
        self.clock = clock
        self._connect = connect or (lambda dev: mavutil.mavlink_connection(
            dev, source_system=settings.source_system, source_component=settings.source_component,
            robust_parsing=True, autoreconnect=True))
        self.conn = None
        self.tracker = mav.StateTracker()
        self.saved = mav.SavedParams(settings.saved_params)
        self._send_lock = threading.Lock()
        self._lock = threading.Lock()  # the command (tau, channels) shared with command()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._peer = None  # UDP server: the vehicle's address, once heard
        self._last_from = None

        self.system: int | None = None
        self.component = 1
        self.heartbeat = mav.Deadline(settings.heartbeat_timeout)
        self.wrench = mav.Deadline(settings.wrench_timeout)
        self.link_ok = False
        self.vehicle_armed = False
        self.mode = None
        self.voltage = None  # V, reported
        self.want_armed = False
        self.active = False  # streaming output (pass-through set, for thrusters)
        self.changed_params = False  # the autopilot holds our values, the originals are on disk
        self.original: dict[str, float] | None = None
        self.tau = None
        self.channels = None  # the last chan1..8 computed from a wrench
        self.allocation = None  # and its drive Command (thrusts, PWM, achieved wrench, saturated)
        self.manual = (0, 0, 500, 0)
        self.sent = None  # the last chan1..8 (or manual control) put on the wire
        self.neutral_reason = "starting"
        self.rejected_wrenches = 0
        self.foreign = 0
        self.bad_data = 0
        self.error: str | None = None
        self._params: dict[str, tuple[float, float]] = {}  # name -> (value, receipt time)
        self._acks: dict[int, tuple[int, float]] = {}
        self._last_hb_sent = -1e9
        self._last_out = -1e9
        self._last_arm_try = -1e9
        self._arm_tries = 0
        self._streams_requested = -1e9
        self._arm_result = threading.Event()

    # -- the caller's side ------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ardusub-link", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 15.0) -> None:
        """Neutral, disarm, restore the saved parameters, close (on the link
        thread); returns when that is done."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def command(self, tau) -> None:
        """A new wrench (body FRD, N and N m). NaN, infinities and absurd
        values raise InputError and change nothing."""
        tau = mav.check_wrench(tau)
        now = self.clock()
        with self._lock:
            self.tau = tau
            if self.settings.output == "thrusters":
                self.channels, self.allocation = self.output.pwm(tau, self._voltage())
            else:
                self.manual = mav.manual_control(tau, self.max_wrench)
            self.wrench.feed(now)
        if now - self._last_out >= MIN_SEND_GAP:
            self._send_output(now)

    def arm(self, want: bool, timeout: float = 3.0) -> tuple[bool, str]:
        """Disarm: neutral at once, then ArduSub force-disarmed. Arm: ask
        ArduSub and wait for its answer."""
        if not want:
            self.want_armed = False
            self._send_output(self.clock())
            if self.system is not None:
                self._send_arm(False)
            return True, "disarmed"
        if not self.link_ok:
            return False, "refused: no heartbeat from the autopilot"
        self._arm_result.clear()
        self.want_armed = True
        self._arm_tries = 0
        self._send_arm(True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.vehicle_armed:
            if self._arm_result.wait(0.05) and not self.want_armed:
                return False, "refused by the autopilot"
        if self.vehicle_armed:
            return True, "armed"
        return (False, "the autopilot did not confirm arming") if not self.want_armed else (True, "arming")

    def status(self) -> dict:
        now = self.clock()
        est = self.tracker.estimate(now)
        age = self.heartbeat.age(now)
        return {
            "connected": self.link_ok,
            "system_id": self.system,
            "autopilot_armed": self.vehicle_armed,
            "autopilot_mode": self.mode,
            "armed": self.want_armed,
            "output": self.settings.output,
            "active": self.active,
            "neutral": self.neutral_reason,
            "heartbeat_age": None if age is None else round(age, 3),
            "position_known": bool(est is not None and est.has_position),
            "depth_known": bool(est is not None and est.known_x[2]),
            "voltage": self.voltage,
            "sent": list(self.sent) if self.sent is not None else None,
            "achieved_wrench": None if self.allocation is None else [round(float(v), 3)
                                                                      for v in self.allocation.achieved],
            "saturated": None if self.allocation is None else bool(self.allocation.saturated),
            "params_changed": self.changed_params,
            "rejected_wrenches": self.rejected_wrenches,
            "rejected_telemetry": self.tracker.rejected,
            "foreign_messages": self.foreign,
            "bad_data": self.bad_data,
            "error": self.error,
        }

    # -- the link thread ---------------------------------------------------------
    def _run(self) -> None:
        try:
            self._open()
            if self._wait(lambda: self.system is not None, None, "the autopilot's heartbeat"):
                self._request_streams(self.clock())
                if self.settings.output == "thrusters":
                    self._take_over_outputs()
                self.active = True
                self.on_event("info", f"streaming {self.settings.output} to system {self.system}")
                while not self._stop.is_set():
                    self._poll(self._idle_time())
        except BridgeError as exc:
            self.error = str(exc)
            self.on_event("error", str(exc))
        except Exception as exc:  # noqa: BLE001 - the link thread must always reach the shutdown
            self.error = f"{type(exc).__name__}: {exc}"
            self.on_event("error", f"link failed: {self.error}")
        finally:
            self._shutdown()

    def _open(self) -> None:
        while not self._stop.is_set():
            try:
                self.conn = self._connect(self.settings.connection)
                break
            except OSError as exc:
                self.on_event("warn", f"cannot open {self.settings.connection}: {exc}; retrying")
                self._stop.wait(1.0)
        if self.conn is None:
            return
        if isinstance(self.conn, mavutil.mavudp):
            recv, server = self.conn.recv, self.conn.udp_server

            def datagram_recv(n=None):
                # A MAVLink frame never spans two datagrams, but the parser
                # keeps one buffer: a stray datagram holding the head of a
                # frame would take the next datagram (the vehicle's
                # heartbeat, say) into that frame and fail its checksum.
                mav = self.conn.mav
                left = mav.buf_len()
                if left and left >= mav.expected_length:
                    return b""  # a whole frame is still buffered: parse it first
                if left:
                    mav.buf, mav.buf_index = bytearray(), 0
                    mav.expected_length = mavutil.mavlink.HEADER_LEN_V1 + 2
                    self.bad_data += 1
                data = recv(n)
                if server:
                    # pymavlink's UDP server answers whoever sent last: a
                    # stray datagram would steal the link. Answer only the vehicle.
                    self._last_from = self.conn.last_address
                    if self._peer is not None:
                        self.conn.last_address = self._peer
                return data

            self.conn.recv = datagram_recv

    def _wait(self, done: Callable[[], bool], timeout: float | None, what: str) -> bool:
        """Poll the link until ``done()``; False if stopped. A timeout raises."""
        end = None if timeout is None else self.clock() + timeout
        while not done():
            if self._stop.is_set():
                return False
            if end is not None and self.clock() > end:
                raise BridgeError(f"no answer from the autopilot: {what}")
            self._poll(0.02)
        return True

    def _poll(self, timeout: float) -> None:
        msg = None
        if self.conn is not None:
            try:
                msg = self.conn.recv_match(blocking=True, timeout=timeout)
            except (OSError, ValueError, TypeError, IndexError, KeyError, UnicodeError):
                self.bad_data += 1  # a broken frame or socket hiccup: count it and read on
        now = self.clock()
        if msg is not None:
            self._handle(msg, now)
        self._duties(now)

    def _idle_time(self) -> float:
        """How long the link thread may wait for a message: until the next
        output or heartbeat is due (a wrench is sent by its caller at once)."""
        now = self.clock()
        due = min(self._last_out + 1.0 / self.settings.rate, self._last_hb_sent + HEARTBEAT_PERIOD)
        return min(max(due - now, 0.001), 0.05)

    def _handle(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.bad_data += 1
            return
        src = msg.get_srcSystem()
        if self.system is None:
            target = self.settings.target_system
            if kind == "HEARTBEAT" and msg.type == mav.MAV_TYPE_SUBMARINE and (target == 0 or src == target):
                self.system, self.component = src, msg.get_srcComponent() or 1
                self._peer = self._last_from
                self.on_event("info", f"found ArduSub: system {src}, component {self.component}")
            else:
                return
        if src != self.system:
            self.foreign += 1  # another GCS, another vehicle: never state, never a command
            return
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != self.component:
                return  # a camera or companion on the vehicle
            if self._peer is None:
                self._peer = self._last_from
            self.heartbeat.feed(now)
            self.vehicle_armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = mav.SUB_MODES.get(msg.custom_mode, str(msg.custom_mode))
            if not self.link_ok:
                self.link_ok = True
                if self._streams_requested > 0:
                    self.on_event("info", "vehicle heartbeat back: odometry resumes")
                    self._request_streams(now)
            if self.want_armed and self.vehicle_armed:
                self._arm_result.set()
        elif kind in ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD"):
            if self.tracker.update(msg, now) and self.link_ok:
                est = self.tracker.estimate(now)
                if est is not None:
                    self.on_state(est)
        elif kind in ("BATTERY_STATUS", "SYS_STATUS"):
            v = mav.battery_voltage(msg)
            if v is not None:
                self.voltage = v
        elif kind == "PARAM_VALUE":
            self._params[msg.param_id] = (float(msg.param_value), now)
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = (msg.result, now)
            if msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM and self.want_armed and msg.result not in (0, 5):
                self.want_armed = False  # refused (not "accepted" or "in progress")
                self.on_event("warn", f"the autopilot refused to arm (MAV_RESULT {msg.result})")
                self._arm_result.set()

    def _duties(self, now: float) -> None:
        """Heartbeat, link watchdog, arming retries, the output stream."""
        if now - self._last_hb_sent >= HEARTBEAT_PERIOD:
            self._last_hb_sent = now
            self._send(lambda m: m.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        if self.link_ok and self.heartbeat.expired(now):
            self.link_ok = False
            self._peer = None  # the vehicle may come back from another address
            self.on_event("warn", f"vehicle heartbeat lost for > {self.settings.heartbeat_timeout:g} s: "
                                  "odometry stopped")
        if self.system is not None and self.link_ok:
            if self.want_armed and not self.vehicle_armed and now - self._last_arm_try >= ARM_RETRY:
                if self._arm_tries < 3:
                    self._send_arm(True)
            elif not self.want_armed and self.vehicle_armed and now - self._last_arm_try >= ARM_RETRY:
                self._send_arm(False)  # disarmed in uuvctl: the autopilot must follow
            if self.tracker.q is None and now - self._streams_requested > 2.0:
                self._request_streams(now)
        if self.active and now - self._last_out >= 1.0 / self.settings.rate:
            self._send_output(now)

    def _send(self, fn) -> None:
        if self.conn is None:
            return
        with self._send_lock:
            try:
                fn(self.conn.mav)
            except OSError:
                pass  # a dead socket: the watchdog and the autopilot's own timeout act

    def _send_arm(self, arm: bool) -> None:
        self._last_arm_try = self.clock()
        if arm:
            self._arm_tries += 1
        comp = self.component
        self._send(lambda m: m.command_long_send(self.system or 1, comp, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                 1 if arm else 0, 0 if arm else mav.FORCE_DISARM, 0, 0, 0, 0, 0))

    def _request_streams(self, now: float) -> None:
        self._streams_requested = now
        rates = {mav.MSG_ATTITUDE_QUATERNION: self.settings.telemetry_rate,
                 mav.MSG_LOCAL_POSITION_NED: self.settings.telemetry_rate,
                 mav.MSG_GLOBAL_POSITION_INT: self.settings.telemetry_rate,
                 mav.MSG_VFR_HUD: 10.0, mav.MSG_SYS_STATUS: 2.0, mav.MSG_BATTERY_STATUS: 2.0}
        for msg_id, hz in rates.items():
            self._send(lambda m, i=msg_id, h=hz: m.command_long_send(
                self.system, self.component, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, i, 1e6 / h, 0, 0, 0, 0, 0))

    def _voltage(self) -> float:
        return self.voltage if self.voltage is not None else self.settings.voltage

    def _neutral_reason(self, now: float) -> str | None:
        if not self.want_armed:
            return "disarmed"
        if not self.vehicle_armed:
            return "autopilot disarmed"
        if self.wrench.expired(now):
            return f"no desired_wrench for {self.settings.wrench_timeout:g} s"
        return None

    def _send_output(self, now: float) -> None:
        if not self.active:
            return
        reason = self._neutral_reason(now)
        if reason != self.neutral_reason:
            if reason is not None:
                self.on_event("warn", f"neutral: {reason}")
            else:
                self.on_event("info", "output follows desired_wrench")
            self.neutral_reason = reason
        self._last_out = now
        if self.settings.output == "thrusters":
            with self._lock:
                chans = self.output.neutral if reason is not None or self.channels is None else self.channels
            chans = list(chans)
            self._send(lambda m: m.rc_channels_override_send(self.system, self.component, *chans))
            self.sent = chans
        else:
            with self._lock:
                x, y, z, r = (0, 0, 500, 0) if reason is not None else self.manual
            self._send(lambda m: m.manual_control_send(self.system, x, y, z, r, 0))
            self.sent = [x, y, z, r]

    # -- parameters ---------------------------------------------------------------
    def _read_params(self, names) -> dict[str, float]:
        out = {}
        for name in names:
            for _ in range(PARAM_RETRIES):
                if self._stop.is_set():
                    raise BridgeError("stopped before the parameters were saved; nothing was changed")
                t0 = self.clock()
                self._send(lambda m, n=name: m.param_request_read_send(self.system, self.component, n.encode(), -1))
                self._stop_wait(lambda n=name: n in self._params and self._params[n][1] >= t0, PARAM_TIMEOUT)
                if name in self._params and self._params[name][1] >= t0:
                    out[name] = self._params[name][0]
                    break
            else:
                raise BridgeError(f"cannot read parameter {name}")
        return out

    def _set_params(self, values: dict[str, float]) -> list[str]:
        """Set and read back; the names that did not take."""
        pending = dict(values)
        for _ in range(PARAM_RETRIES):
            if not pending:
                break
            t0 = self.clock()
            for name, value in pending.items():
                ptype = (mavutil.mavlink.MAV_PARAM_TYPE_INT16 if name.endswith("_FUNCTION")
                         else mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                self._send(lambda m, n=name, v=value, t=ptype: m.param_set_send(
                    self.system, self.component, n.encode(), v, t))

            def confirmed(name):
                got = self._params.get(name)
                return got is not None and got[1] >= t0 and abs(got[0] - pending[name]) <= 1e-4 * max(
                    1.0, abs(pending[name]))

            end = self.clock() + PARAM_TIMEOUT
            while self.clock() < end and not all(confirmed(n) for n in pending):
                self._poll(0.02)
            pending = {n: v for n, v in pending.items() if not confirmed(n)}
        return sorted(pending)

    def _take_over_outputs(self) -> None:
        """Save the autopilot's values on disk, then set pass-through."""
        want = mav.passthrough_params(self.output.channels, self.settings.rc_override_time)
        try:
            previous = self.saved.load(self.system)
        except ValueError as exc:
            raise BridgeError(f"{exc}; fix or remove it (uuvctl ardusub --restore puts it back)") from None
        if previous is not None and set(previous) >= set(want):
            self.original = previous
            self.on_event("warn", f"found parameters saved by a bridge that did not exit cleanly "
                                  f"({self.saved.path}); they are restored at exit")
        else:
            self.original = self._read_params(sorted(want))
            try:
                self.saved.save(self.system, self.original)
            except OSError as exc:
                raise BridgeError(f"cannot save the autopilot's parameters to {self.saved.path} ({exc}); "
                                  "nothing was changed") from None
        self.changed_params = True
        failed = self._set_params(want)
        if failed:
            raise BridgeError(f"the autopilot did not accept {', '.join(failed)}")
        self.on_event("info", "direct thruster control: " + ", ".join(f"{k}={v:g}" for k, v in want.items())
                      + f" (saved values in {self.saved.path})")

    def _restore(self) -> bool:
        failed = self._set_params(self.original)
        if failed:
            self.on_event("error", f"could not restore {', '.join(failed)}; the saved values stay in "
                                   f"{self.saved.path} (uuvctl ardusub --restore)")
            return False
        self.saved.clear()
        self.changed_params = False
        self.on_event("info", "restored " + ", ".join(f"{k}={v:g}" for k, v in self.original.items()))
        return True

    def _shutdown(self) -> None:
        try:
            self.want_armed = False
            if self.active and self.conn is not None:
                for _ in range(3):  # neutral, a few times: UDP may drop one
                    self._send_output(self.clock())
                    time.sleep(0.01)
            if self.conn is not None and self.system is not None and self.link_ok:
                t0 = self.clock()
                self._send_arm(False)
                self._stop_wait(lambda: self._acks.get(mav.MAV_CMD_COMPONENT_ARM_DISARM, (0, -1e9))[1] >= t0, 1.0)
                if self.changed_params and self.original is not None:
                    self._restore()
            elif self.changed_params:
                self.on_event("error", f"no link at exit: the saved parameters stay in {self.saved.path}; "
                                       "the next start or `uuvctl ardusub --restore` puts them back")
        finally:
            self.active = False
            if self.conn is not None:
                try:
                    self.conn.close()
                except OSError:
                    pass

    def _stop_wait(self, done: Callable[[], bool], timeout: float) -> None:
        end = self.clock() + timeout
        while not done() and self.clock() < end:
            self._poll(0.02)


def restore(settings: BridgeSettings, on_event: Callable, timeout: float = 30.0) -> bool:
    """``uuvctl ardusub --restore``: put back the parameters a bridge saved."""
    bridge = Bridge(dataclasses.replace(settings, output="manual_control"), max_wrench=[(0, 0)] * 6,
                    on_event=on_event)
    bridge._open()
    try:
        if bridge.conn is None:
            return False
        try:
            bridge._wait(lambda: bridge.system is not None, timeout, "the autopilot's heartbeat")
            saved = bridge.saved.load(bridge.system)
        except (BridgeError, ValueError) as exc:
            on_event("error", str(exc))
            return False
        if saved is None:
            on_event("info", f"nothing to restore: no saved parameters in {bridge.saved.path}")
            return True
        bridge.original = saved
        return bridge._restore()
    finally:
        if bridge.conn is not None:
            bridge.conn.close()




# -- the node's parameters (validated here, without ROS) -------------------------

#: name: (default, description); the ``ardusub`` node declares exactly these.
PARAMETERS: dict[str, tuple] = {
    "connection": (DEFAULT_CONNECTION, "pymavlink connection string: udpin:0.0.0.0:14550 (the BlueOS "
                                       "endpoint), tcp:HOST:PORT, /dev/ttyACM0,115200, ..."),
    "vehicle": ("bluerov2_heavy", "vehicle profile name or YAML path (thrusters, attainable wrench)"),
    "output": ("thrusters", "thrusters (direct control through RCIN pass-through) or manual_control "
                            "(ArduSub's own mixer, MANUAL_CONTROL)"),
    "wrench_timeout": (0.5, "no desired_wrench for this long [s]: neutral on every thruster"),
    "heartbeat_timeout": (2.0, "no vehicle heartbeat for this long [s]: odometry stops"),
    "rate": (50.0, "output stream [Hz] (RC_CHANNELS_OVERRIDE or MANUAL_CONTROL)"),
    "telemetry_rate": (50.0, "rate requested of ATTITUDE_QUATERNION and the position messages [Hz]"),
    "rc_override_time": (0.5, "RC_OVERRIDE_TIME while the bridge runs [s]: the autopilot's own "
                              "neutral after a dead bridge (restored at exit)"),
    "voltage": (16.0, "battery voltage [V] for the thruster model until the autopilot reports one"),
    "target_system": (0, "MAVLink system id of the vehicle; 0 = the first submarine heard"),
    "saved_params": (DEFAULT_SAVED_PARAMS, "file that keeps the autopilot's original parameters while "
                                           "the bridge runs"),
    "frame_convention": ("ned", "ned (NED/FRD messages) or enu (REP-103 ENU/FLU)"),
    "world_frame": ("world", "header.frame_id of the odometry"),
    "body_frame": ("base_link", "child_frame_id of the odometry"),
    "follow_controller": (True, "arm and disarm with the controller's `controller/status`"),
    "allocation.mode": ("direction", "direction (keep the wrench's direction when it is not attainable) or "
                                     "priority (attitude first, then Z, then X, Y, N)"),
    "thrusters.failed": ([0], "thrusters (motor numbers, 1-based) to leave at neutral and allocate "
                              "around; [0] = none"),
}


def build_settings(values) -> BridgeSettings:
    """Validate the node's parameters; raises ConfigError naming the bad one."""
    from ..core.config import ConfigError, boolean, choice, number

    for name in ("connection", "vehicle", "saved_params", "world_frame", "body_frame"):
        if not isinstance(values[name], str) or not values[name].strip():
            raise ConfigError(name, f"must be a non-empty string, got {values[name]!r}")
    choice(values, "output", ("thrusters", "manual_control"))
    choice(values, "frame_convention", ("ned", "enu"))
    boolean(values, "follow_controller")
    sysid = values["target_system"]
    if isinstance(sysid, bool) or not isinstance(sysid, int) or not 0 <= sysid <= 255:
        raise ConfigError("target_system", f"must be an integer in 0..255, got {sysid!r}")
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
    )


def model_voltage(voltage: float) -> float:
    """The reported battery voltage, within the thruster data's 10-20 V."""
    return min(max(voltage, 10.0), 20.0)


def vehicle_output(name: str, output: str, mode: str = "direction", failed=(0,)):
    """(ThrusterOutput or None, the attainable wrench as 6 (min, max) pairs)
    for a vehicle profile, with ``failed`` (1-based motor numbers, 0 = none)
    left out; raises ValueError naming the problem."""
    from ..core.config import ConfigError
    from ..core.drive import Drive, check_failed
    from ..model.vehicle import ProfileError, load_vehicle

    try:
        vehicle = load_vehicle(name)
    except ProfileError as exc:
        raise ConfigError("vehicle", str(exc)) from None
    if not vehicle.thrusters:
        raise ConfigError("vehicle", f"profile {vehicle.name} has no thrusters")
    if vehicle.thruster_model != "T200":
        raise ConfigError("vehicle", f"thruster model {vehicle.thruster_model} is not supported")
    if mode not in ("direction", "priority"):
        raise ConfigError("allocation.mode", f"must be direction or priority, got {mode!r}")
    n = len(vehicle.thrusters)
    if isinstance(failed, int) and not isinstance(failed, bool):
        failed = [failed]
    elif isinstance(failed, array.array):  # how rclpy gives an integer array
        failed = failed.tolist()
    if not isinstance(failed, (list, tuple)) or not all(isinstance(k, int) and not isinstance(k, bool)
                                                   for k in failed):
        raise ConfigError("thrusters.failed", f"must be motor numbers 1..{n} (or [0] for none), got {failed!r}")
    try:  # as the controller's parameter is checked (0: none, as ROS has no empty integer array)
        failed = check_failed([k for k in failed if k != 0], n)
    except ValueError as exc:
        raise ConfigError("thrusters.failed", f"{exc} (or [0] for none)") from None

    def make_drive(voltage: float) -> Drive:
        return Drive(vehicle, model_voltage(voltage), mode, failed)

    if output != "thrusters":
        return None, make_drive(vehicle.thruster_voltage).allocator.max_wrench()
    out = mav.ThrusterOutput([t.channel for t in vehicle.thrusters], make_drive)
    # The drive at the profile's voltage now (its solvers compile or load), not at the first wrench.
    return out, out.drive(vehicle.thruster_voltage).allocator.max_wrench()
