"""ArduSub SITL (ArduPilot's ArduSub firmware built for software-in-the-loop)
as a plant for ``uuvctl demo --backend ardusub-sitl`` and for the tests.

The binary is given by path, or found at ``$UUVCTL_ARDUSUB_SITL`` (the
binary or its directory) or at ``../shared/ardusub-sitl/ardusub`` beside
the repository. It is a test peer and a demo plant, never needed to fly.

Each :class:`Sitl` runs in its own scratch directory with its own instance
number (``-I N``: every port + 10 N), chosen among the instances whose ports
are free, so tests and developers run side by side. SERIAL0 (the bridge's
link) sends to a UDP port of ours (``udpin:127.0.0.1:PORT`` for the bridge);
SERIAL1 (TCP 5762 + 10 N) is an independent observer's link.

Two physics fly the vehicle (``physics``):

- ``"submarine"``: ArduPilot's own SIM_Submarine (``--model vectored_6dof``),
  a plant we did not write, paced by SITL on the wall clock;
- ``"uuvctl"``: ``uuvctl sitl-physics`` (the built-in simulator's Fossen
  model on the profile's T200s) behind ``--model JSON``, in lock step: SITL's
  clock is the physics' clock, so a loaded machine slows the flight down
  rather than changing it.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = "UUVCTL_ARDUSUB_SITL"
HOME = "33.810313,-118.393867,0,185"  # altitude 0: the water surface
PHYSICS = {"submarine": "vectored_6dof", "uuvctl": "JSON:127.0.0.1"}  # --physics: SITL's --model
JSON_PORT = 9002  # + 10 N: where SITL -I N sends its servo frames to a JSON physics
# One physics step per ArduSub loop (400 Hz) rather than SITL's default
# 1200: each step is a round trip between two processes.
JSON_RATE_HZ = 400


def find_sitl(given: str | None = None) -> tuple[Path | None, Path | None, str]:
    """(binary, params directory, reason when absent)."""
    given = given or os.environ.get(ENV)
    # ../shared beside the repository; ../../shared for a worktree in a subfolder
    cands = [Path(given)] if given else [ROOT.parent / "shared" / "ardusub-sitl",
                                         ROOT.parent.parent / "shared" / "ardusub-sitl"]
    for cand in cands:
        binary = cand / "ardusub" if cand.is_dir() else cand
        if binary.is_file() and os.access(binary, os.X_OK):
            params = binary.parent / "params"
            return binary, params if params.is_dir() else None, ""
    where = f"${ENV}={given}" if given else f"{cands[0]} (or set ${ENV})"
    return None, None, f"ArduSub SITL binary not found at {where}"


def _port_free(port: int, kind=socket.SOCK_STREAM) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_instance() -> int:
    """An instance number whose SITL ports (5500-5503, 5760-5763, 9002, + 10 N) are free."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        n = rng.randint(10, 250)  # SITL keeps the instance in a byte
        ports = [p + 10 * n for p in (5500, 5501, 5502, 5503, 5760, 5761, 5762, 5763, JSON_PORT)]
        if all(_port_free(p) and _port_free(p, socket.SOCK_DGRAM) for p in ports):
            return n
    raise RuntimeError("no free SITL instance number")


class Sitl:
    """One ArduSub SITL process. Stop it with :meth:`stop` (or use ``with``)."""

    def __init__(self, workdir: Path, speedup: float = 1.0, wipe: bool = True, extra=(), binary=None,
                 params: dict | None = None, guard: bool = False, instance: int | None = None,
                 model: str | None = None, physics: str = "submarine", vehicle: str = "bluerov2_heavy",
                 physics_args=()):
        """``params``: parameter defaults on top of the frame's (a defaults
        file of their own), e.g. ``{"SCR_ENABLE": 1}`` for Lua scripting.
        ``guard``: scripting on, with uuvctl's guard in its scripts folder
        (as ``uuvctl ardusub --install-guard`` leaves a vehicle).
        ``instance``: this ``-I`` rather than a free one. ``physics``: a key
        of PHYSICS; with ``"uuvctl"`` a ``uuvctl sitl-physics --vehicle
        VEHICLE -I N [physics_args]`` process is started and stopped with
        SITL. ``model``: SITL's ``--model`` as given (a physics of your
        own), instead of ``physics``."""
        binary, params_dir, reason = find_sitl(binary)
        if binary is None:
            raise FileNotFoundError(reason)
        if physics not in PHYSICS:
            raise ValueError(f"physics: one of {', '.join(PHYSICS)}, got {physics!r}")
        self.physics = physics if model is None else model
        self.physics_proc = None
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        if guard:
            from uuvctl.mavlink.guard import SCRIPT

            params = {"SCR_ENABLE": 1, "SCR_HEAP_SIZE": 100000, **(params or {})}
            (self.workdir / "scripts").mkdir(exist_ok=True)
            shutil.copyfile(SCRIPT, self.workdir / "scripts" / SCRIPT.name)
        self.instance = free_instance() if instance is None else instance
        self.udp_port = free_udp_port()
        self.speedup = speedup
        if model is None and physics == "uuvctl":
            from uuvctl.model.vehicle import load_vehicle

            # SITL's battery is what the bridge turns thrust into PWM at: the
            # voltage the physics' T200s run at (SITL's default is 12.6 V).
            params = {"SIM_RATE_HZ": JSON_RATE_HZ, "SIM_BATT_VOLTAGE": load_vehicle(vehicle).thruster_voltage,
                      **(params or {})}
            self.physics_log_path = self.workdir / "sitl-physics.log"
            self._physics_log = open(self.physics_log_path, "w")
            self.physics_proc = subprocess.Popen(
                [sys.executable, "-m", "uuvctl.cli", "sitl-physics", "--vehicle", vehicle, "-I", str(self.instance),
                 *physics_args], stdout=self._physics_log, stderr=subprocess.STDOUT)
        model = PHYSICS[physics] if model is None else model
        args = [str(binary), "--model", model, "--speedup", f"{speedup:g}", f"-I{self.instance}",
                "--home", HOME, "--serial0", f"udpclient:127.0.0.1:{self.udp_port}"]
        defaults = [str(params_dir / "sub-6dof.parm")] if params_dir is not None else []
        if params:
            extra_parm = self.workdir / "extra.parm"
            extra_parm.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
            defaults.append(str(extra_parm))
        if defaults:
            args += ["--defaults", ",".join(defaults)]
        self._args = [*args, *extra]
        self.log_path = self.workdir / "sitl.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen([*self._args, *(["-w"] if wipe else [])], cwd=self.workdir,
                                     stdout=self._log, stderr=subprocess.STDOUT)

    def restart(self) -> None:
        """Kill the autopilot and boot it again on the same ports, with its
        saved parameters (a reboot, as a power cycle of the vehicle)."""
        self.proc.kill()
        self.proc.wait()
        self.proc = subprocess.Popen(self._args, cwd=self.workdir, stdout=self._log, stderr=subprocess.STDOUT)

    @property
    def connection(self) -> str:
        """The bridge's pymavlink connection string (SERIAL0)."""
        return f"udpin:127.0.0.1:{self.udp_port}"

    @property
    def observer_port(self) -> int:
        return 5762 + 10 * self.instance

    @property
    def second_port(self) -> int:
        """SERIAL2: a second ground station's TCP link."""
        return 5763 + 10 * self.instance

    def observer(self, timeout: float = 30.0) -> "Observer":
        return Observer(self.observer_port, timeout)

    def check(self) -> str | None:
        """Why this plant is gone (SITL or its physics exited), or None."""
        if self.proc.poll() is not None:
            return f"ArduSub SITL exited; see {self.log_path}"
        if self.physics_proc is not None and self.physics_proc.poll() is not None:
            return f"uuvctl sitl-physics exited; see {self.physics_log_path}"
        return None

    def stop(self) -> None:
        """SITL first, then its physics (SIGINT: it reports its steps)."""
        for proc, sig in ((self.proc, signal.SIGTERM), (self.physics_proc, signal.SIGINT)):
            if proc is None or proc.poll() is not None:
                continue
            proc.send_signal(sig)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._log.close()
        if self.physics_proc is not None:
            self._physics_log.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class Observer:
    """An independent MAVLink link on SITL's SERIAL1 (system id 250). One
    thread reads it and keeps, stamped with ``time.monotonic()``: every
    SERVO_OUTPUT_RAW (``servo_log``), the latest heartbeat, attitude and
    depth, and every PARAM_VALUE."""

    def __init__(self, port: int, timeout: float = 30.0, source_system: int = 250):
        import threading

        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        end = time.monotonic() + timeout
        while True:
            try:
                self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=source_system,
                                                       source_component=191, robust_parsing=True)
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.2)
        hb = self.conn.wait_heartbeat(timeout=timeout)
        if hb is None:
            raise RuntimeError("no heartbeat on the observer link")
        self.system = hb.get_srcSystem()
        self.servo_log: list[tuple[float, list[int]]] = []
        self.heartbeats: list[tuple[float, bool]] = []  # the autopilot's: (receipt, armed)
        self.texts: list[tuple[float, str]] = []  # STATUSTEXT
        self.actuators: list[tuple[float, object]] = []  # ACTUATOR_CONTROL_TARGET, from any sender
        self.depths: list[tuple[float, float]] = []  # (receipt, depth [m]) from GLOBAL_POSITION_INT
        self.latest: dict[str, tuple[float, object]] = {}
        self.params: dict[str, tuple[float, float]] = {}
        # (time_boot_ms of the latest ATTITUDE, SIM_STATE: the truth, that ATTITUDE: the estimate)
        self.sim_log: list[tuple[int, object, object]] = []
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._pilot = None
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:
                return
            if msg is None or (msg.get_srcSystem() != self.system and msg.get_type() != "ACTUATOR_CONTROL_TARGET"):
                continue
            now = time.monotonic()
            kind = msg.get_type()
            if kind == "SERVO_OUTPUT_RAW":
                self.servo_log.append((now, [getattr(msg, f"servo{i}_raw") for i in range(1, 9)]))
            elif kind == "PARAM_VALUE":
                self.params[msg.param_id] = (now, float(msg.param_value))
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeats.append((now, bool(msg.base_mode & 128)))
            elif kind == "STATUSTEXT":
                self.texts.append((now, msg.text))
            elif kind == "ACTUATOR_CONTROL_TARGET":  # a bridge's commands to the guard, forwarded
                self.actuators.append((now, msg))
            elif kind == "GLOBAL_POSITION_INT":
                self.depths.append((now, -msg.relative_alt / 1000.0))
            elif kind == "SIM_STATE" and "ATTITUDE" in self.latest:
                att = self.latest["ATTITUDE"][1]
                self.sim_log.append((att.time_boot_ms, msg, att))
            if kind in ("HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "SIMSTATE",
                        "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "COMMAND_ACK"):
                if kind != "HEARTBEAT" or msg.get_srcComponent() == 1:
                    self.latest[kind] = (now, msg)

    def send(self, fn) -> None:
        with self._send_lock:
            fn(self.conn.mav)

    def pilot(self, on: bool, system: int = 255) -> None:
        """Beat as the pilot's ground station (ArduSub's MAV_GCS_SYSID, 1 Hz)
        on this link, as QGroundControl does while a pilot flies; ``False``
        stops it (the pilot's link lost: ArduSub's GCS failsafe)."""
        import threading

        from pymavlink.dialects.v20 import common

        if self._pilot is not None:
            self._pilot.set()
            self._pilot = None
        if not on:
            return
        stop = self._pilot = threading.Event()
        gcs = common.MAVLink(self.conn, srcSystem=system, srcComponent=190)

        def beat():
            while not stop.is_set() and not self._stop.is_set():
                with self._send_lock:
                    gcs.signing = self.conn.mav.signing  # signed where this link signs
                    try:
                        gcs.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
                    except OSError:
                        return
                stop.wait(1.0)

        threading.Thread(target=beat, daemon=True).start()

    def interval(self, msg_id: int, hz: float) -> None:
        self.send(lambda m: m.command_long_send(self.system, 1, 511, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0))

    def wait(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.01)
        return bool(predicate())

    def servos(self, timeout: float = 2.0) -> list[int] | None:
        """servo1..8 of the next SERVO_OUTPUT_RAW."""
        n = len(self.servo_log)
        if not self.wait(lambda: len(self.servo_log) > n, timeout):
            return None
        return self.servo_log[-1][1]

    def param(self, name: str, timeout: float = 3.0) -> float | None:
        """The value the autopilot reports now (a fresh PARAM_VALUE)."""
        for _ in range(3):
            t0 = time.monotonic()
            self.send(lambda m: m.param_request_read_send(self.system, 1, name.encode(), -1))
            if self.wait(lambda t0=t0: name in self.params and self.params[name][0] >= t0, timeout / 3):
                return self.params[name][1]
        return None

    def set_param(self, name: str, value: float, timeout: float = 3.0) -> bool:
        """Set a parameter; True once the autopilot reports the new value."""
        from pymavlink import mavutil

        for _ in range(3):
            t0 = time.monotonic()
            self.send(lambda m: m.param_set_send(self.system, 1, name.encode(), value,
                                                 mavutil.mavlink.MAV_PARAM_TYPE_REAL32))
            if self.wait(lambda t0=t0: name in self.params and self.params[name][0] >= t0
                         and abs(self.params[name][1] - value) <= 1e-6 * max(1.0, abs(value)), timeout / 3):
                return True
        return False

    def armed(self) -> bool | None:
        hb = self.latest.get("HEARTBEAT")
        return None if hb is None else bool(hb[1].base_mode & 128)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()
