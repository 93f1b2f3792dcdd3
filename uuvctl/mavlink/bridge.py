"""The ArduSub bridge's MAVLink side (pymavlink), without ROS.

One thread owns the link: it reads every message, keeps the bridge's
heartbeat (2 Hz), streams the output at ``rate`` Hz and runs the failsafes
on the monotonic clock, so they act even if the caller (the ROS node)
stalls.

Who the bridge is on MAVLink: with the guard, a companion computer (the
vehicle's system id, component 191, MAV_COMP_ID_ONBOARD_COMPUTER), so the
pilot's station stays ArduSub's GCS (MAV_GCS_SYSID) and ArduSub's GCS
failsafe watches the pilot's link. ArduSub takes RC_CHANNELS_OVERRIDE and
MANUAL_CONTROL only from its GCS, so pass-through and manual control speak
as the GCS, and say so.

Other threads call :meth:`Bridge.command`, :meth:`Bridge.arm` and
:meth:`Bridge.stop`. Arming follows :mod:`uuvctl.mavlink.authority`: the
pilot's disarm wins, from any source, and latches. The bridge's state
(connecting, checking, ready, neutral, driving, latched, ...) and its
transitions are :mod:`uuvctl.mavlink.machine`; the state alone says whether
a non-neutral output may go out. Every timeout runs on the clock the
bridge is handed.

The three outputs are :mod:`uuvctl.mavlink.outputs`. Direct thruster
control has two ways in:

* ``output="thrusters"`` (the default): through the guard, a Lua script on
  the autopilot (:mod:`uuvctl.mavlink.guard`). The bridge streams each
  thruster's PWM in ACTUATOR_CONTROL_TARGET; the guard writes it with a
  short timeout, only within an arming this bridge commanded and in the
  mode it asked for, for one bridge at a time. No parameter is changed, so
  a dead bridge leaves nothing to undo. At start the bridge checks that the
  guard runs, is the very script this package ships (its SHA-256, read back
  by MAVLink FTP) and follows nobody else, and refuses to drive otherwise;
  while it runs, a silent, restarted or foreign-following guard latches.
* ``output="passthrough"``, the fallback for autopilots without scripting:
  ArduSub's RC input pass-through. At start the bridge saves
  SERVOn_FUNCTION and RC_OVERRIDE_TIME to disk
  (:class:`~uuvctl.mavlink.protocol.SavedParams`, locked while it runs), sets
  SERVOn_FUNCTION = RCINn and a short RC_OVERRIDE_TIME, and then streams
  RC_CHANNELS_OVERRIDE with the PWM of each thruster. At stop it sends
  neutral, disarms and puts the saved values back; after a ``kill -9`` its
  watchdog process does (:mod:`uuvctl.mavlink.watchdog`).
* ``output="manual_control"``: MANUAL_CONTROL through ArduSub's own mixer.

A second bridge on the same autopilot (seen by its heartbeat or by the
guard) refuses to start, so two bridges never flap the outputs.
"""

from __future__ import annotations

import array
import contextlib
import dataclasses
import os
import secrets
import threading
import time
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")  # RC_CHANNELS_OVERRIDE's 18 channels, MAVLink 2 framing

from pymavlink import mavutil  # noqa: E402

from uuvctl.mavlink import authority as auth  # noqa: E402
from uuvctl.mavlink import guard, machine, outputs  # noqa: E402
from uuvctl.mavlink import protocol as mav  # noqa: E402
from uuvctl.mavlink.outputs import BridgeError  # noqa: E402 - also its old import path

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"  # the BlueOS topside endpoint
DEFAULT_SAVED_PARAMS = "~/.local/state/uuvctl/ardusub_params.json"
HEARTBEAT_PERIOD = 0.5  # s (2 Hz)
MIN_SEND_GAP = 0.004  # s: a wrench is sent at once unless the last send was this recent
PARAM_TIMEOUT = 1.0  # s per attempt
PARAM_RETRIES = 4
ARM_RETRY = 1.0  # s
LISTEN = 1.1  # s at start: two heartbeats of another bridge (2 Hz), two reports of the guard (2 Hz)
TELEMETRY_GAP = 1.0  # s without attitude (heartbeat alive): the telemetry is asked for again
OUTPUTS = outputs.NAMES
#: The modes the bridge may arm and drive in (where the outputs go when the guard hands them back).
ARM_MODES = ("MANUAL", "STABILIZE", "ALT_HOLD")
DEFAULT_GCS_SYSID = 255  # ArduSub's MAV_GCS_SYSID unless set
RECHECK_GAP = 1.0  # s between checks of a guard that failed one
MODE_NUMBERS = {name: number for number, name in mav.SUB_MODES.items()}


def _new_session(old: int) -> int:
    """A guard session in 1..65535, not ``old``."""
    while True:
        session = secrets.randbelow(0xFFFF) + 1
        if session != old:
            return session


def load_key(path: str) -> bytes:
    """The 32-byte MAVLink 2 signing key from a file of 64 hex digits;
    raises ConfigError naming the problem (missing, unreadable, malformed,
    readable by others)."""
    from uuvctl.core.config import ConfigError

    p = os.path.expanduser(path)
    try:
        with open(p) as f:
            text = f.read().strip()
        mode = os.stat(p).st_mode
    except OSError as exc:
        raise ConfigError("signing_key", f"cannot read {p}: {exc.strerror}") from None
    if mode & 0o077:
        raise ConfigError("signing_key", f"{p} is readable by others (mode {mode & 0o777:o}): chmod 600 {p}")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ConfigError("signing_key", f"{p} must hold 64 hex digits (a 32-byte key)")
    return key


@dataclasses.dataclass(frozen=True)
class BridgeSettings:
    connection: str = DEFAULT_CONNECTION
    output: str = "thrusters"  # (the guard), "passthrough" or "manual_control"
    wrench_timeout: float = 0.5  # s without a wrench: neutral
    heartbeat_timeout: float = 2.0  # s without the vehicle's heartbeat: no state
    rate: float = 50.0  # Hz, the output stream
    telemetry_rate: float = 50.0  # Hz, requested of ATTITUDE_QUATERNION and the position messages
    rc_override_time: float = 0.5  # s, RC_OVERRIDE_TIME while the bridge runs
    voltage: float = 16.0  # V, until the autopilot reports its battery
    target_system: int = 0  # 0: the first submarine heard
    saved_params: str = DEFAULT_SAVED_PARAMS
    # 0: the vehicle's own system id with the guard (a companion computer),
    # ArduSub's MAV_GCS_SYSID for pass-through and manual control
    source_system: int = 0
    source_component: int = 0  # 0: 191 (onboard computer) with the guard, 190 as the GCS
    mode: str = "MANUAL"  # the ArduSub mode the bridge arms and drives in
    signing_key: str = ""  # a file with the MAVLink 2 signing key (64 hex digits); "" = unsigned


class AutopilotClock:
    """The bridge's clock on ArduSub SITL in lock step (``publish_clock``):
    it advances as the autopilot's time does (the ``time_boot_ms`` that
    :meth:`feed` is given), so a SITL slowed down by a loaded machine, or by
    its physics, does not look like a silent one to the failsafes. A link
    silent for more than ``grace`` s of wall time (GRACE; longer where the
    bridge paces SITL and holds it itself) advances it at the wall's rate,
    so an autopilot that stopped is still seen to stop. It is
    continuous and never goes back: a feed after a silence, or after a
    reboot (time_boot_ms going back), goes on from where it was."""

    GRACE = 0.5  # wall s: the telemetry comes every 10-20 ms of SITL's time

    def __init__(self, wall: Callable[[], float] = time.monotonic, grace: float = GRACE):
        self.wall, self.grace = wall, grace
        self._lock = threading.Lock()
        self._base = 0.0  # our time at the last feed
        self._fed = wall()  # the wall clock then
        self._boot = None  # the autopilot's time then
        self._last = 0.0

    def _now(self) -> float:
        self._last = max(self._last, self._base + max(0.0, self.wall() - self._fed - self.grace))
        return self._last

    def feed(self, t_boot: float) -> None:
        with self._lock:
            now = self._now()
            step = 0.0 if self._boot is None or t_boot < self._boot else t_boot - self._boot
            self._base = max(self._base + step, now)  # what a silence already counted is not counted twice
            self._boot, self._fed = t_boot, self.wall()

    def __call__(self) -> float:
        with self._lock:
            return self._now()


class Bridge:
    """``output``: a :class:`~uuvctl.mavlink.protocol.ThrusterOutput` (thrusters,
    passthrough) or ``None``; ``max_wrench``: 6 (min, max) pairs for
    manual_control. ``on_state(Estimate)`` is called on the link thread at
    the attitude rate while the vehicle's heartbeat is fresh;
    ``on_event(level, text)`` for things a pilot must know, every change of
    :attr:`state` among them."""

    def __init__(self, settings: BridgeSettings, output=None, max_wrench=None,
                 on_state: Callable | None = None, on_event: Callable | None = None,
                 clock: Callable[[], float] = time.monotonic, connect=None):
        self.settings = settings
        self.out = outputs.make_output(settings.output, self, output, max_wrench)  # raises ValueError
        self.on_state = on_state or (lambda est: None)
        self.on_event = on_event or (lambda level, text: None)
        self.clock = clock
        # The identity is taken once the vehicle is known (_take_identity); until then nothing is sent.
        self._connect = connect or (lambda dev: mavutil.mavlink_connection(
            dev, source_system=settings.source_system or 1,
            source_component=settings.source_component or mav.MAV_COMP_ID_ONBOARD_COMPUTER,
            robust_parsing=True, autoreconnect=True))
        self.key = load_key(settings.signing_key) if settings.signing_key else None
        self.conn = None
        self.tracker = mav.StateTracker()
        self.saved = mav.SavedParams(settings.saved_params)
        self.token = secrets.randbelow(0xFFFF) + 1  # this run, in the heartbeat: other bridges know it
        self.identity: int | None = None  # system * 256 + component, once taken
        self._heartbeat_type = mav.MAV_TYPE_ONBOARD_CONTROLLER
        self.session = _new_session(0)  # the guard's session, renewed at each arm request
        self._arm_session = self.session
        self.authority = auth.Authority(retry=ARM_RETRY, mode=settings.mode)
        self.state = machine.State.CONNECTING  # changed by _transition only
        self._said: tuple | None = None  # the last state and reason logged
        self.report = guard.GuardReport()
        self._next_check = -1e9
        self._disarms_seen: int | None = None  # the guard's disarm count already taken
        self._yields_seen: int | None = None
        self.others: dict[tuple[int, int, int], float] = {}  # other bridges (system, component, token): last seen
        self.conflict: str | None = None  # another bridge or sender seen (reported; the other one refuses)
        self.texts: list[tuple[float, str]] = []  # the autopilot's latest STATUSTEXTs (receipt, text)
        self._listeners: list[Callable] = []
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._arm_lock = threading.RLock()  # the authority and the state, shared by the link thread and arm()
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
        self.autopilot_time = None  # s: the latest ATTITUDE_QUATERNION's time_boot_ms
        self.tau = None
        self.sent = None  # the last chan1..8 (or manual control) put on the wire
        self.rejected_wrenches = 0
        self.foreign = 0
        self.bad_data = 0
        self.error: str | None = None
        self._params: dict[str, tuple[float, float]] = {}  # name -> (value, receipt time)
        self._acks: dict[int, tuple[int, float]] = {}
        self._last_hb_sent = -1e9
        self._last_out = -1e9
        self._streams_requested = -1e9
        self._arm_result = threading.Event()

    # -- the caller's side ------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ardusub-link", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 15.0) -> None:
        """Neutral, disarm, restore the saved parameters, close (on the link
        thread); returns when that is done, or after ``timeout`` on the clock."""
        self._stop.set()
        end = self.clock() + timeout
        while self.running and self.clock() < end:
            self._thread.join(0.05)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def active(self) -> bool:
        """The output streams (the guard checked, or pass-through set)."""
        return machine.streams(self.state)

    def command(self, tau, at_once: bool = False) -> None:
        """A new wrench (body FRD, N and N m). NaN, infinities and absurd
        values raise InputError and change nothing. Sent now unless the last
        send was MIN_SEND_GAP ago (a 1 kHz controller), or ``at_once``."""
        tau = mav.check_wrench(tau)
        now = self.clock()
        with self.out.lock:
            self.tau = tau
            self.out.compute(tau, self._voltage())
            self.wrench.feed(now)
        if at_once or now - self._last_out >= MIN_SEND_GAP:
            self._send_output(now)

    @property
    def want_armed(self) -> bool:
        return self.authority.want_armed

    def arm(self, want: bool, timeout: float = 3.0, only_ours: bool = False) -> tuple[bool, str]:
        """An explicit request. Disarm: neutral at once, then ArduSub
        force-disarmed (``only_ours``: only if this bridge had armed it, as
        when the controller disarms; a vehicle a pilot armed stays armed).
        Arm: ask ArduSub and wait for its answer (``timeout`` on the clock);
        this also clears a latched disarm (the request comes after it)."""
        now = self.clock()
        if not want:
            command = self.want_armed or not only_ours
            self._request(False, now, command)
            self._send_output(now)
            if self.system is not None and command:
                self._send_arm(False)
            return True, "disarmed"
        if not self.link_ok:
            return False, "refused: no heartbeat from the autopilot"
        if self.out.problem() is not None:
            return False, f"refused: {self.out.problem()}"
        if not machine.allowed(self.state, machine.Event.ARM):
            return False, f"refused: the bridge is {self.state.value}"
        if not machine.streams(self.state):
            # Before the start checks (another bridge, the identity, the
            # guard) nothing goes to the autopilot: the request is noted,
            # and its arm command goes out once the output streams.
            self._request(True, now)
            return True, f"arming once the bridge has checked the autopilot (now {self.state.value})"
        if self.out.needs_disarm_first():
            # The operator asked for an arming of this bridge, so disarm, then arm.
            self.on_event("warn", "ArduSub is armed but the guard follows nobody: disarming, then arming")
            self._request(False, now)
            self._send_arm(False)
            end = self.clock() + timeout
            while self.clock() < end and not self.out.disarmed_for_arming():
                self._arm_result.wait(0.05)
            if not self.out.disarmed_for_arming():
                return False, "refused: ArduSub did not disarm, or the guard did not follow this bridge"
            now = self.clock()
        self._arm_result.clear()
        self._request(True, now)
        self._arm_session = _new_session(self.session)  # a new arm, a new session: older commands are stale
        self._send_arm(True)
        deadline = self.clock() + timeout
        while self.clock() < deadline and not self.vehicle_armed:
            if self._arm_result.wait(0.05) and not self.want_armed:
                return False, "refused by the autopilot"
        if self.vehicle_armed:
            return True, "armed"
        return (False, "the autopilot did not confirm arming") if not self.want_armed else (True, "arming")

    def status(self) -> dict:
        now = self.clock()
        est = self.tracker.estimate(now)
        age = self.heartbeat.age(now)
        alloc = self.out.allocation
        return {
            "connected": self.link_ok,
            "system_id": self.system,
            "autopilot_armed": self.vehicle_armed,
            "autopilot_mode": self.mode,
            "armed": self.want_armed,
            "latched": self.authority.latch,  # why it will not arm until asked again
            "latches": self.authority.latches,
            "state": self.state.value,
            "output": self.settings.output,
            "mode": self.settings.mode,
            "source": None if self.identity is None else guard.ident(self.identity),
            "signing": self.key is not None,
            "guard": self.out.status(now),
            "conflict": self.conflict,
            "active": self.active,
            "neutral": self.neutral_reason(now),
            "heartbeat_age": None if age is None else round(age, 3),
            "position_known": bool(est is not None and est.has_position),
            "depth_known": bool(est is not None and est.known_x[2]),
            "voltage": self.voltage,
            "sent": list(self.sent) if self.sent is not None else None,
            "achieved_wrench": None if alloc is None else [round(float(v), 3) for v in alloc.achieved],
            "saturated": None if alloc is None else bool(alloc.saturated),
            "params_changed": self.out.changed_params,
            "rejected_wrenches": self.rejected_wrenches,
            "rejected_telemetry": self.tracker.rejected,
            "foreign_messages": self.foreign,
            "bad_data": self.bad_data,
            "error": self.error,
        }

    def neutral_reason(self, now: float) -> str | None:
        """Why the output is neutral now, None while it drives."""
        state = self.state
        if state in (machine.State.CONNECTING, machine.State.CHECKING):
            return "starting"
        if machine.drives(state):
            return None
        if not self.want_armed:
            return self.authority.latch or "disarmed"
        return self._hold_reason(now) or self.out.problem() or f"the bridge is {state.value}"

    # -- the state ---------------------------------------------------------------
    def _transition(self, event: machine.Event, reason: str) -> None:
        """The one place the state changes (under the arming lock); each
        change is logged with its reason."""
        with self._arm_lock:
            before = self.state
            try:
                self.state = machine.step(before, event)
            except machine.InvalidTransition as exc:
                # A sequence the table does not foresee is a bug here: fail
                # safe (never drive, a new arm request needed), and say so.
                keep = (machine.State.CONNECTING, machine.State.CHECKING, machine.State.RECHECKING,
                        machine.State.STOPPED)  # none of these drives, and a check is not skipped
                self.state = before if before in keep else machine.State.LATCHED
                self.authority.fault(f"bridge: {exc}", recheck=False)  # the arm request ends too
                self.on_event("error", f"bridge: {exc} ({reason}); {self.state.value}")
                return
            said = (self.state, reason if self.state is machine.State.NEUTRAL else None)
            if self.state is not before or said != self._said:
                self._said = said
                level = "warn" if self.state in (machine.State.NEUTRAL, machine.State.LATCHED,
                                                 machine.State.RECHECKING) else "info"
                self.on_event(level, f"bridge {before.value} -> {self.state.value} ({event.value}: {reason})")

    def _decide(self, call, *args) -> None:
        """Ask the arming authority (``call``, one of its methods); a latch or
        a refusal it decides becomes the state's event; its events are said."""
        with self._arm_lock:
            latches, wanted = self.authority.latches, self.authority.want_armed
            events = call(*args) or []
            if self.authority.latches != latches:
                self._transition(machine.Event.LATCH, self.authority.latch)
            elif wanted and not self.authority.want_armed:
                self._transition(machine.Event.REFUSED, "the autopilot refused to arm")
        for level, text in events:
            self.on_event(level, text)

    def _request(self, arm: bool, now: float, command: bool = True) -> None:
        with self._arm_lock:
            self.authority.request(arm, now, command)
            self._transition(machine.Event.ARM if arm else machine.Event.DISARM,
                             "an explicit arm request" if arm else "an explicit disarm request")

    def _replay_arm(self) -> None:
        """An arm request made while the output was checked: it stands now."""
        with self._arm_lock:
            if self.want_armed:
                self._transition(machine.Event.ARM, "the arm request made during the check")

    def latch(self, why: str) -> None:
        """Something the output drives through failed: neutral at once,
        latched, and the output checked again before anything drives."""
        self._decide(self.authority.fault, why)
        self._send_output(self.clock())

    # -- the link thread ---------------------------------------------------------
    def _run(self) -> None:
        try:
            self.open()
            if self._wait(lambda: self.system is not None, None, "the autopilot's heartbeat"):
                self._one_bridge()
                self._take_identity(drives=True)
                self._transition(machine.Event.LINKED, f"system {self.system} as {guard.ident(self.identity)}")
                self._request_streams(self.clock())
                self.out.prepare(again=False)
                self._transition(machine.Event.CHECKED, f"streaming {self.settings.output}")
                self.on_event("info", f"streaming {self.settings.output} to system {self.system} as "
                                      f"{guard.ident(self.identity)}")
                self._replay_arm()
                while not self._stop.is_set():
                    if self.authority.recheck and self.link_ok and self.clock() >= self._next_check:
                        self.authority.recheck = False
                        self._recheck()
                    self._poll(self._idle_time())
        except BridgeError as exc:
            self.error = str(exc)
            self.on_event("error", str(exc))
        except Exception as exc:  # noqa: BLE001 - the link thread must always reach the shutdown
            self.error = f"{type(exc).__name__}: {exc}"
            self.on_event("error", f"link failed: {self.error}")
        finally:
            self._shutdown()

    def _recheck(self) -> None:
        """The output checked again (after a restart, a lost link, a guard
        problem); a failure is tried again after RECHECK_GAP."""
        self._transition(machine.Event.RECHECK, self.authority.latch or "a check again")
        why = self.out.prepare(again=True)
        if why is not None:
            self.authority.recheck = True  # the run loop calls again after RECHECK_GAP
            self._next_check = self.clock() + RECHECK_GAP
            self._transition(machine.Event.CHECK_FAILED, why)
            return
        self._transition(machine.Event.CHECKED, "the output checked again")
        self._replay_arm()

    def open(self) -> None:
        """Open the link (retried until it opens or the bridge stops)."""
        while not self._stop.is_set():
            try:
                self.conn = self._connect(self.settings.connection)
                break
            except OSError as exc:
                self.on_event("warn", f"cannot open {self.settings.connection}: {exc}; retrying")
                self._stop.wait(1.0)
        if self.conn is None:
            return
        if self.key is not None:
            self.conn.setup_signing(self.key, sign_outgoing=True)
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

    def reach(self, timeout: float) -> bool:
        """The offline tools' start: open the link and wait for the
        autopilot's heartbeat; False, said, if there is none (the caller
        closes the link)."""
        self.open()
        if self.conn is None:
            return False
        try:
            self._wait(lambda: self.system is not None, timeout, "the autopilot's heartbeat")
        except BridgeError as exc:
            self.on_event("error", str(exc))
            return False
        self._take_identity(drives=False)
        return True

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()

    def _one_bridge(self) -> None:
        """One bridge per vehicle: hear other bridges' heartbeats before this
        one sends anything. Two bridges speak with one identity (the
        vehicle's id, component 191), and ArduPilot stops forwarding the
        first one's heartbeat to a link where it has heard that identity."""
        self.listen(lambda: False, LISTEN)
        now = self.clock()
        alive = [k for k, t in self.others.items() if now - t <= 2 * LISTEN]
        if alive:
            s, c, token = alive[0]
            self.conflict = f"another uuvctl bridge ({s}/{c}, session {token}) is on this autopilot"
            raise BridgeError(f"{self.conflict}: one bridge per vehicle; this one does not drive")

    def _take_identity(self, drives: bool) -> None:
        """Who the bridge is, once the vehicle is known. With the guard (and
        for the offline tools): a companion computer on the vehicle, so the
        pilot's station stays ArduSub's GCS. Pass-through and manual control
        must be the GCS: ArduSub takes their messages from nobody else."""
        out, s, message = self.settings.output, self.settings, self.out.gcs_message
        if drives and message is not None:
            gcs = self.read_param("MAV_GCS_SYSID")
            if gcs is None:
                gcs = self.read_param("SYSID_MYGCS")  # its name before ArduSub 4.7
            gcs = DEFAULT_GCS_SYSID if gcs is None else int(gcs)
            sysid = s.source_system or gcs
            if sysid != gcs:
                raise BridgeError(f"output {out}: ArduSub takes {message} only from its ground station "
                                  f"(MAV_GCS_SYSID {gcs}), and this bridge would be system {sysid}: set "
                                  f"source_system:={gcs} (or 0), or fly through the guard (output:=thrusters)")
            comp, kind = s.source_component or mav.MAV_COMP_ID_MISSIONPLANNER, mav.MAV_TYPE_GCS
            self.on_event("warn", f"output {out}: ArduSub takes {message} only from its GCS, so this bridge "
                                  f"speaks as {sysid}/{comp}: ArduSub's GCS failsafe (FS_GCS_ENABLE) watches this "
                                  "bridge, not the pilot's station")
        else:
            sysid, comp = s.source_system or self.system, s.source_component or mav.MAV_COMP_ID_ONBOARD_COMPUTER
            kind = mav.MAV_TYPE_ONBOARD_CONTROLLER
        self.identity, self._heartbeat_type = sysid * 256 + comp, kind
        self.conn.source_system, self.conn.source_component = sysid, comp
        self.conn.mav.srcSystem, self.conn.mav.srcComponent = sysid, comp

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

    def listen(self, done: Callable[[], bool], timeout: float) -> None:
        """Read the link until ``done()`` or ``timeout`` seconds on the clock."""
        end = self.clock() + timeout
        while not done() and self.clock() < end:
            self._poll(0.02)

    def add_listener(self, fn: Callable) -> None:
        """``fn(msg, now)`` for every message read, before the bridge takes it."""
        self._listeners.append(fn)

    def link_was_read(self) -> None:
        """MAVFTP read the link meanwhile: the heartbeats went to it."""
        self.heartbeat.feed(self.clock())

    def note_guard_counts(self) -> None:
        """The guard's disarms and mode yields so far are known: only later ones latch."""
        self._disarms_seen, self._yields_seen = self.report.disarms, self.report.yields

    def _poll(self, timeout: float) -> None:
        msg = None
        if self.conn is not None:
            try:
                msg = self.conn.recv_match(blocking=True, timeout=timeout)
            except (OSError, ValueError, TypeError, IndexError, KeyError, UnicodeError):
                self.bad_data += 1  # a broken frame or socket hiccup: count it and read on
        now = self.clock()
        if msg is not None:
            for fn in self._listeners:
                fn(msg, now)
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
        if kind == "HEARTBEAT" and self._other_bridge(msg, now):
            return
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
            armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = mav.SUB_MODES.get(msg.custom_mode, str(msg.custom_mode))
            self._decide(self.authority.heartbeat, armed, mode, now)
            self.vehicle_armed, self.mode = armed, mode
            if not self.link_ok:
                self.link_ok = True
                if self._streams_requested > 0:
                    self.on_event("info", "vehicle heartbeat back: odometry resumes")
                    self._request_streams(now)
            if self.want_armed and self.vehicle_armed:
                self._arm_result.set()
        elif kind in ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD"):
            if kind == "ATTITUDE_QUATERNION":
                self.autopilot_time = msg.time_boot_ms / 1000.0
                if isinstance(self.clock, AutopilotClock):
                    self.clock.feed(self.autopilot_time)
                self._decide(self.authority.boot_time, self.autopilot_time)
            if self.tracker.update(msg, now) and self.link_ok:
                est = self.tracker.estimate(now)
                if est is not None:
                    self.on_state(est)
        elif kind in ("BATTERY_STATUS", "SYS_STATUS"):
            v = mav.battery_voltage(msg)
            if v is not None:
                self.voltage = v
        elif kind == "STATUSTEXT":
            self.texts.append((now, msg.text))
            del self.texts[:-50]
        elif kind == "NAMED_VALUE_FLOAT":
            if self.report.take(msg.name, msg.value, now):  # a whole report
                self._guard_reported(now)
        elif kind == "PARAM_VALUE":
            self._params[msg.param_id] = (float(msg.param_value), now)
        elif kind == "COMMAND_ACK":
            self._acks[msg.command] = (msg.result, now)
            if msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM and self.want_armed and msg.result not in (0, 5):
                self._decide(self.authority.refused)  # not "accepted" or "in progress"
                self.on_event("warn", f"the autopilot refused to arm (MAV_RESULT {msg.result})")
                self._arm_result.set()

    def _other_bridge(self, msg, now: float) -> bool:
        """Another uuvctl bridge's heartbeat (forwarded by the autopilot):
        noted, and reported once this bridge streams (the other one, which
        hears this one, refuses to start). True if it was one."""
        token = guard.bridge_token(msg)
        if token is None:
            return False
        key = (msg.get_srcSystem(), msg.get_srcComponent(), token)
        if token == self.token and key[0] * 256 + key[1] == self.identity:
            return True  # our own, echoed by a router
        if key not in self.others and self.active:
            self.conflict = f"another uuvctl bridge ({key[0]}/{key[1]}, session {token}) is on this autopilot"
            self.on_event("error", self.conflict)
        self.others[key] = now
        return True

    def _guard_reported(self, now: float) -> None:
        """A whole report from the guard: its disarms and mode yields, then
        the output's own checks (its run, whom it follows)."""
        r = self.report
        if self._disarms_seen is not None and r.disarms > self._disarms_seen:
            self._decide(self.authority.guard_disarm, r.disarmed_by, now)
        if self._yields_seen is not None and r.yields > self._yields_seen:
            mode = mav.SUB_MODES.get(r.yield_mode, str(r.yield_mode))
            self._decide(self.authority.guard_yield, guard.yield_text(mode, r.yield_reason, r.yield_by))
        self.note_guard_counts()
        self.out.reported(now)

    def _duties(self, now: float) -> None:
        """Heartbeat, link watchdog, arming retries, the output stream."""
        if self.identity is not None and now - self._last_hb_sent >= HEARTBEAT_PERIOD:
            self._last_hb_sent = now
            mode = guard.heartbeat_mode(self.token)
            kind = self._heartbeat_type
            self.send(lambda m: m.heartbeat_send(kind, mav.MAV_AUTOPILOT_INVALID, 0, mode, 0))
        self.out.duties(now)
        if self.link_ok and self.heartbeat.expired(now):
            self.link_ok = False
            self._decide(self.authority.link_lost)
            self._peer = None  # the vehicle may come back from another address
            self.on_event("warn", f"vehicle heartbeat lost for > {self.settings.heartbeat_timeout:g} s: "
                                  "odometry stopped, no arming until a new arm request")
        if self.identity is not None and self.link_ok:  # nothing goes out before the identity
            if machine.streams(self.state):  # and no arm command before the start checks passed
                with self._arm_lock:
                    act = self.authority.action(now)
                if act is not None:
                    self._send_arm(act == "arm", counted=True)
            # No attitude yet, or none for a while with the heartbeat alive:
            # an autopilot that rebooted within heartbeat_timeout has
            # forgotten the message intervals we asked for.
            silent = self.tracker.attitude_time is None or now - self.tracker.attitude_time > TELEMETRY_GAP
            if silent and now - self._streams_requested > 2.0:
                self._request_streams(now)
        if self.active and now - self._last_out >= 1.0 / self.settings.rate:
            self._send_output(now)

    def send(self, fn) -> None:
        """``fn(conn.mav)``: one message out (a dead socket is ignored: the
        watchdog and the autopilot's own timeout act)."""
        if self.conn is None:
            return
        with self._send_lock:
            try:
                fn(self.conn.mav)
            except OSError:
                pass

    def _send_arm(self, arm: bool, counted: bool = False) -> None:
        """The arm or disarm command. An arm first asks for the bridge's mode,
        and names its session and mode for the guard (param3, param4)."""
        now = self.clock()
        if not counted:
            with self._arm_lock:
                self.authority.sent(arm, now)
        comp, target = self.component, self.system or 1
        if not arm:
            self.send(lambda m: m.command_long_send(target, comp, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                    0, mav.FORCE_DISARM, 0, 0, 0, 0, 0))
            return
        number = MODE_NUMBERS[self.settings.mode]
        if self.mode != self.settings.mode:
            with self._arm_lock:
                self.authority.mode_asked(now)
            self.send(lambda m: m.command_long_send(target, comp, mav.MAV_CMD_DO_SET_MODE, 0,
                                                    mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number, 0, 0, 0, 0, 0))
        p3, p4 = guard.arm_params(self._arm_session, number)
        self.send(lambda m: m.command_long_send(target, comp, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                1, 0, p3, p4, 0, 0, 0))
        self.session = self._arm_session

    def _request_streams(self, now: float) -> None:
        self._streams_requested = now
        rates = {mav.MSG_ATTITUDE_QUATERNION: self.settings.telemetry_rate,
                 mav.MSG_LOCAL_POSITION_NED: self.settings.telemetry_rate,
                 mav.MSG_GLOBAL_POSITION_INT: self.settings.telemetry_rate,
                 mav.MSG_VFR_HUD: 10.0, mav.MSG_SYS_STATUS: 2.0, mav.MSG_BATTERY_STATUS: 2.0}
        for msg_id, hz in rates.items():
            self.send(lambda m, i=msg_id, h=hz: m.command_long_send(
                self.system, self.component, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, i, 1e6 / h, 0, 0, 0, 0, 0))

    def _voltage(self) -> float:
        return self.voltage if self.voltage is not None else self.settings.voltage

    def _hold_reason(self, now: float) -> str | None:
        """Why an arm request that stands must still send neutral, or None."""
        if not self.vehicle_armed:
            return "autopilot disarmed"
        if self.out.problem() is not None:
            return self.out.problem()
        if self.mode != self.settings.mode:
            return f"ArduSub is in {self.mode}, not {self.settings.mode}"
        if self.wrench.expired(now):
            return f"no desired_wrench for {self.settings.wrench_timeout:g} s"
        return None

    def _send_output(self, now: float) -> None:
        with self._arm_lock:
            if not self.active:
                return
            if machine.holds(self.state):
                hold = self._hold_reason(now)
                self._transition(machine.Event.HOLD if hold else machine.Event.GO,
                                 hold or "ArduSub armed in its mode, a fresh wrench")
            drive, held = machine.drives(self.state), machine.holds(self.state)
            self._last_out = now
            self.sent = self.out.send(drive, held)

    # -- parameters ---------------------------------------------------------------
    def read_params(self, names) -> dict[str, float]:
        """Each parameter's value, read from the autopilot; raises BridgeError
        naming one that does not answer."""
        out = {}
        for name in names:
            for _ in range(PARAM_RETRIES):
                if self._stop.is_set():
                    raise BridgeError("stopped before the parameters were saved; nothing was changed")
                t0 = self.clock()
                self.send(lambda m, n=name: m.param_request_read_send(self.system, self.component, n.encode(), -1))
                self.listen(lambda n=name, t0=t0: n in self._params and self._params[n][1] >= t0, PARAM_TIMEOUT)
                if name in self._params and self._params[name][1] >= t0:
                    out[name] = self._params[name][0]
                    break
            else:
                raise BridgeError(f"cannot read parameter {name}")
        return out

    def read_param(self, name: str) -> float | None:
        """One parameter's value, None if it does not answer."""
        try:
            return self.read_params([name])[name]
        except BridgeError:
            return None

    def set_params(self, values: dict[str, float]) -> list[str]:
        """Set and read back; the names that did not take."""
        pending = dict(values)
        for _ in range(PARAM_RETRIES):
            if not pending:
                break
            t0 = self.clock()
            for name, value in pending.items():
                ptype = (mavutil.mavlink.MAV_PARAM_TYPE_INT16 if name.endswith("_FUNCTION")
                         else mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                self.send(lambda m, n=name, v=value, t=ptype: m.param_set_send(
                    self.system, self.component, n.encode(), v, t))

            def confirmed(name, t0=t0, pending=pending):  # this round's
                got = self._params.get(name)
                return got is not None and got[1] >= t0 and abs(got[0] - pending[name]) <= 1e-4 * max(
                    1.0, abs(pending[name]))

            self.listen(lambda names=tuple(pending): all(confirmed(n) for n in names), PARAM_TIMEOUT)
            pending = {n: v for n, v in pending.items() if not confirmed(n)}
        return sorted(pending)

    def restore_params(self, original: dict[str, float]) -> bool:
        """Put ``original`` back on the autopilot and clear the saved file;
        False, said, if some did not take (the file then stays)."""
        failed = self.set_params(original)
        if failed:
            self.on_event("error", f"could not restore {', '.join(failed)}; the saved values stay in "
                                   f"{self.saved.path} (uuvctl ardusub --restore)")
            return False
        self.saved.clear()
        self.on_event("info", "restored " + ", ".join(f"{k}={v:g}" for k, v in original.items()))
        return True

    def _shutdown(self) -> None:
        """Neutral; disarm if this bridge armed the vehicle (one a pilot
        armed stays armed); put the saved parameters back."""
        try:
            ours = self.want_armed
            self._request(False, self.clock(), command=ours)
            if self.active and self.conn is not None:
                for _ in range(3):  # neutral, a few times: UDP may drop one
                    self._send_output(self.clock())
                    time.sleep(0.01)
            self._transition(machine.Event.STOP, self.error or "stopped")
            linked = self.conn is not None and self.system is not None and self.link_ok
            if linked and ours:
                t0 = self.clock()
                self._send_arm(False)
                self.listen(lambda: self._acks.get(mav.MAV_CMD_COMPONENT_ARM_DISARM, (0, -1e9))[1] >= t0, 1.0)
            self.out.exit(linked)
        finally:
            if self.state is not machine.State.STOPPED:
                self._transition(machine.Event.STOP, self.error or "stopped")
            if self.conn is not None:
                try:
                    self.conn.close()
                except OSError:
                    pass
            self.out.close()
            self.saved.unlock()


def restore(settings: BridgeSettings, on_event: Callable, timeout: float = 30.0, locked: bool = False) -> bool:
    """``uuvctl ardusub --restore``: put back the parameters a bridge saved
    or, with none saved, ArduSub's defaults where pass-through values are
    found. Refused while a live bridge holds the file (unless ``locked``:
    the caller holds it, as the watchdog does)."""
    bridge = _offline_bridge(settings, on_event)
    if not locked:
        try:
            bridge.saved.lock()
        except (mav.LockedError, OSError) as exc:
            on_event("error", str(exc))
            return False
    try:
        return _restore_with(bridge, on_event, timeout)
    finally:
        bridge.saved.unlock()


def install_guard(settings: BridgeSettings, on_event: Callable, timeout: float = 30.0) -> bool:
    """``uuvctl ardusub --install-guard``: upload the guard, restart
    scripting, check that it answers with this package's version."""
    bridge = _offline_bridge(settings, on_event)
    with _offline_link(bridge, on_event):
        if not bridge.reach(timeout):
            return False
        scr = bridge.read_param("SCR_ENABLE")
        if not scr:
            on_event("error", guard.scripting_off_hint(scr))
            return False
        bridge.listen(lambda: False, LISTEN)  # a guard that runs now reports whom it follows
        if bridge.report.fresh(bridge.clock()) and bridge.report.owner:
            on_event("error", f"a bridge drives through the guard now ({guard.ident(bridge.report.owner)}); "
                              "stop it first: restarting scripting would cut its outputs")
            return False

        def wait_report(limit: float):
            t0 = bridge.clock()
            bridge.link_was_read()
            started = lambda: any(t >= t0 and text.startswith("uuvctl guard: version")  # noqa: E731
                                  for t, text in bridge.texts)
            bridge.listen(started, limit)
            if not started():
                return None
            t1 = bridge.clock()
            bridge.listen(lambda: bridge.report.time is not None and bridge.report.time >= t1, limit)
            return bridge.report if bridge.report.time is not None and bridge.report.time >= t1 else None

        return guard.install(bridge.conn, bridge.system, bridge.component, on_event, wait_report)
    return False


def setup_signing(settings: BridgeSettings, on_event: Callable, timeout: float = 30.0, enable: bool = True) -> bool:
    """``uuvctl ardusub --setup-signing`` (``enable``) or ``--clear-signing``:
    give the autopilot the key in ``signing_key`` (made there first, mode
    600, if the file is missing) with SETUP_SIGNING, and check that it signs
    its messages; or take signing off (an all-zero key). ArduPilot then
    refuses unsigned messages on every link but its channel 0 (SERIAL0)."""
    from uuvctl.core.config import ConfigError

    path = settings.signing_key
    if not path:
        on_event("error", "set the key file: --ros-args -p signing_key:=FILE (it is made if missing)")
        return False
    full = os.path.expanduser(path)
    if enable and not os.path.exists(full):
        os.makedirs(os.path.dirname(full) or ".", exist_ok=True)
        fd = os.open(full, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_bytes(32).hex() + "\n")
        on_event("info", f"made a new signing key in {full}")
    try:
        key = load_key(path)
    except ConfigError as exc:
        on_event("error", str(exc))
        return False
    bridge = _offline_bridge(dataclasses.replace(settings, signing_key=""), on_event)
    with _offline_link(bridge, on_event):
        if not bridge.reach(timeout):
            return False
        # Signed from here; unsigned answers are taken: the autopilot may not have the key yet.
        bridge.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True)
        stamp = bridge.conn.mav.signing.timestamp  # 10 us since 2015, as the key's start
        secret, start = (key, stamp) if enable else (bytes(32), 0)
        bridge.send(lambda m: m.setup_signing_send(bridge.system, bridge.component, list(secret), start))
        t0 = bridge.clock()
        signed = []

        def heard_signed(msg, now):
            if msg.get_srcSystem() == bridge.system and msg.get_type() == "HEARTBEAT" and now > t0 + 0.2:
                signed.append(msg.get_signed())

        bridge.add_listener(heard_signed)
        bridge.listen(lambda: len(signed) >= 2, 5.0)
        if not signed:
            on_event("error", "no heartbeat from the autopilot after SETUP_SIGNING")
            return False
        if enable and not signed[-1]:
            on_event("error", "the autopilot does not sign its messages: it did not take the key "
                              "(ArduSub with MAVLink 2 signing is needed)")
            return False
        if not enable and signed[-1]:
            on_event("error", "the autopilot still signs its messages: signing is not off")
            return False
        on_event("info", (f"MAVLink 2 signing is on with the key in {full}: the autopilot now refuses unsigned "
                          "messages on every link but SERIAL0 (its channel 0); give the same key to the pilot's "
                          "station") if enable else "MAVLink 2 signing is off on the autopilot")
        return True
    return False


@contextlib.contextmanager
def _offline_link(bridge: Bridge, on_event: Callable):
    """The offline tools' link: a BridgeError is said (the caller then
    returns False), and the link is closed on the way out."""
    try:
        yield
    except BridgeError as exc:
        on_event("error", str(exc))
    finally:
        bridge.close()


def _offline_bridge(settings: BridgeSettings, on_event: Callable) -> Bridge:
    """A bridge for --restore and --install-guard: it talks to the autopilot
    (parameters, files) and drives nothing."""
    return Bridge(dataclasses.replace(settings, output="manual_control"), max_wrench=[(0, 0)] * 6,
                  on_event=on_event)


#: s to wait for the autopilot when nothing is saved (only a check for pass-through values left)
CHECK_TIMEOUT = 5.0


def _restore_with(bridge: Bridge, on_event: Callable, timeout: float) -> bool:
    if not bridge.saved.path.exists():
        timeout = min(timeout, CHECK_TIMEOUT)
        on_event("info", f"no saved parameters in {bridge.saved.path}; looking on the autopilot for pass-through "
                         f"values left by a bridge (up to {timeout:g} s)")
    else:
        on_event("info", f"putting back {bridge.saved.path}: waiting for the autopilot on "
                         f"{bridge.settings.connection} (up to {timeout:g} s)")
    try:
        if not bridge.reach(timeout):
            return False
        try:
            saved = bridge.saved.load(bridge.system)
        except ValueError as exc:
            on_event("error", str(exc))
            return False
        if saved is None:
            names = sorted(mav.passthrough_params(range(1, 9), 0.0))
            try:
                found = bridge.read_params(names)
            except BridgeError as exc:
                on_event("error", str(exc))
                return False
            saved = mav.originals(found, range(1, 9))
            if saved == found:
                on_event("info", f"nothing to restore: no saved parameters in {bridge.saved.path}, "
                                 "and no pass-through values on the autopilot")
                return True
            on_event("warn", "no saved parameters, but pass-through values on the autopilot: "
                             "putting back ArduSub's defaults for the frame")
        return bridge.restore_params(saved)
    finally:
        bridge.close()


def model_voltage(voltage: float) -> float:
    """The reported battery voltage, within the thruster data's 10-20 V."""
    return min(max(voltage, 10.0), 20.0)


def vehicle_output(name: str, output: str, mode: str = "direction", failed=(0,)):
    """(ThrusterOutput or None, the attainable wrench as 6 (min, max) pairs)
    for a vehicle profile, with ``failed`` (1-based motor numbers, 0 = none)
    left out; raises ValueError naming the problem."""
    from uuvctl.core.config import ConfigError
    from uuvctl.core.drive import Drive, check_failed
    from uuvctl.model.vehicle import ProfileError, load_vehicle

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

    if output == "manual_control":
        return None, make_drive(vehicle.thruster_voltage).allocator.max_wrench()
    out = mav.ThrusterOutput([t.channel for t in vehicle.thrusters], make_drive)
    # The drive at the profile's voltage now (its solvers compile or load), not at the first wrench.
    return out, out.drive(vehicle.thruster_voltage).allocator.max_wrench()
