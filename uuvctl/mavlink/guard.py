"""The guard on the autopilot (``data/uuvctl_guard.lua``): its protocol, its
reports and its installation.

The guard is an ArduPilot Lua script. It writes each thruster's PWM with a
short timeout, only while ArduSub is armed, and only for one bridge at a
time, so that a dead bridge, link or companion computer gives the outputs
back to ArduSub by itself and a disarm from anyone stops it at once. The
script's header states its promises and its protocol; the constants below
are read from the script, which is their one source.

Everything here but :func:`install` is pure: no sockets, no clock of its own.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

SCRIPT = Path(__file__).with_name("data") / "uuvctl_guard.lua"
SCRIPT_NAME = SCRIPT.name
#: Where scripts live: ChibiOS boards (Pixhawk) read the SD card's
#: APM/scripts; Linux boards (Navigator) and SITL read scripts/ beside
#: their working directory.
SCRIPT_DIRS = ("APM/scripts", "scripts")
MAV_CMD_SCRIPTING = 42701
SCRIPTING_CMD_STOP_AND_RESTART = 3
REPORT_NAMES = ("UVG_VER", "UVG_OWN", "UVG_TOK", "UVG_DSQ", "UVG_DIS")


def _constant(name: str) -> int:
    match = re.search(rf"^local {name} = (0x[0-9A-Fa-f]+|\d+)", SCRIPT.read_text(), re.M)
    if match is None:
        raise RuntimeError(f"{SCRIPT} has no constant {name}")
    return int(match.group(1), 0)


VERSION = _constant("VERSION")
MAGIC = _constant("MAGIC")
HOLD = _constant("HOLD_MS") / 1000.0  # s: a write lapses this long after its command
OWNER_TIMEOUT = _constant("OWNER_MS") / 1000.0  # s: a silent owner is released
REPORT_PERIOD = _constant("REPORT_MS") / 1000.0  # s


def command(token: int, pwm_by_output, drive: bool) -> tuple[int, list[float], int]:
    """ACTUATOR_CONTROL_TARGET's (time_usec, controls[8], group_mlx) for the
    guard: ``pwm_by_output`` is 8 values for servo outputs 1..8, 0 where the
    guard must leave the output to ArduSub."""
    if not 1 <= token <= 0xFFFF:
        raise ValueError(f"session token must be in 1..65535, got {token}")
    controls = [float(v) for v in pwm_by_output]
    if len(controls) != 8:
        raise ValueError(f"the guard takes 8 outputs, got {len(controls)}")
    return token | (MAGIC << 16), controls, 1 if drive else 0


def heartbeat_mode(token: int) -> int:
    """The custom_mode of a bridge's GCS heartbeat: MAGIC and its token, so
    other bridges on the same autopilot can tell it from a ground station."""
    return (MAGIC << 16) | token


def bridge_token(msg) -> int | None:
    """The session token of another uuvctl bridge's heartbeat, else None."""
    mode = getattr(msg, "custom_mode", 0)
    if getattr(msg, "type", None) != 6 or (mode >> 16) != MAGIC or not mode & 0xFFFF:  # MAV_TYPE_GCS
        return None
    return mode & 0xFFFF


def ident(sys_comp: int) -> str:
    """'255/190' for system * 256 + component."""
    return f"{sys_comp // 256}/{sys_comp % 256}"


@dataclasses.dataclass
class Report:
    """The guard's latest report, assembled from its NAMED_VALUE_FLOATs
    (each ``time`` is the receipt of the last UVG_VER)."""

    version: int | None = None
    owner: int = 0  # system * 256 + component, 0 = none
    token: int = 0
    disarms: int = 0
    disarmed_by: int = 0  # system * 256 + component of the last disarm command, 0 = none
    time: float | None = None

    def take(self, name: str, value: float, now: float) -> bool:
        """One NAMED_VALUE_FLOAT; True if it was the guard's. Values that
        are not small whole numbers are ignored (not the guard's)."""
        name = name.rstrip("\x00")
        if name not in REPORT_NAMES or not math.isfinite(value) or value != int(value) or not 0 <= value < 2**24:
            return False
        v = int(value)
        if name == "UVG_VER":
            self.version, self.time = v, now
        elif name == "UVG_OWN":
            self.owner = v
        elif name == "UVG_TOK":
            self.token = v
        elif name == "UVG_DSQ":
            self.disarms = v
        else:
            self.disarmed_by = v
        return True

    def fresh(self, now: float, within: float = 3 * REPORT_PERIOD) -> bool:
        return self.time is not None and now - self.time <= within

    def follows(self) -> tuple[int, int] | None:
        """(owner, token) the guard follows, or None."""
        return (self.owner, self.token) if self.token else None


def problem(report: Report, now: float, own: tuple[int, int]) -> str | None:
    """Why the bridge must not drive through this guard, or None.
    ``own`` is the bridge's (system * 256 + component, token)."""
    if not report.fresh(now):
        return "the guard does not answer"
    if report.version != VERSION:
        return (f"the guard on the autopilot is version {report.version}, this uuvctl ships version {VERSION}: "
                "run uuvctl ardusub --install-guard")
    follows = report.follows()
    if follows is not None and follows != own:
        return (f"another bridge drives this vehicle: the guard follows {ident(follows[0])} "
                f"(session {follows[1]}); stop it first")
    return None


def scripting_off_hint(scr_enable: float | None) -> str:
    if scr_enable is None:
        return "the autopilot did not report SCR_ENABLE; is this ArduSub 4.1 or newer with scripting?"
    if scr_enable == 0:
        return ("scripting is off on the autopilot (SCR_ENABLE 0): set SCR_ENABLE 1 (QGroundControl, "
                "Parameters), reboot the autopilot, then run uuvctl ardusub --install-guard; or fly "
                "with output:=passthrough (see the safety table in docs/safety.md)")
    return "scripting is on but the guard does not run: uuvctl ardusub --install-guard"


def install(conn, system: int, component: int, on_event, wait_report, timeout: float = 20.0) -> bool:
    """Upload the guard by MAVLink FTP, restart scripting, and check that
    it answers with this package's version. ``conn`` is a pymavlink
    connection that nothing else reads meanwhile; ``wait_report(timeout)``
    returns the guard's fresh Report or None. True on success."""
    from pymavlink import mavftp

    # MAVFTP ends an operation without a positive reply after this long
    # without traffic; its 3.7 s made an install take 16 s on a quiet link.
    settings = mavftp.MAVFTPSettings([
        ("debug", int, 0), ("pkt_loss_tx", int, 0), ("pkt_loss_rx", int, 0), ("max_backlog", int, 5),
        ("burst_read_size", int, 80), ("write_size", int, 80), ("write_qsize", int, 5),
        ("idle_detection_time", float, 1.2), ("read_retry_time", float, 1.0), ("retry_time", float, 0.5)])
    ftp = mavftp.MAVFTP(conn, system, component, settings=settings)
    target = None
    for folder in SCRIPT_DIRS:
        ftp.cmd_list([folder])
        if ftp.process_ftp_reply("ListDirectory", timeout=timeout).return_code == 0:
            target = f"{folder}/{SCRIPT_NAME}"
            break
    if target is None:
        ftp.cmd_mkdir([SCRIPT_DIRS[-1]])
        ftp.process_ftp_reply("CreateDirectory", timeout=timeout)
        target = f"{SCRIPT_DIRS[-1]}/{SCRIPT_NAME}"
    ftp.cmd_put([str(SCRIPT), target])
    ret = ftp.process_ftp_reply("CreateFile", timeout=timeout)
    if ret.return_code != 0:
        on_event("error", f"upload of {target} failed (MAVLink FTP: {ret.error_code!r})")
        return False
    on_event("info", f"uploaded {target} ({SCRIPT.stat().st_size} bytes)")
    conn.mav.command_long_send(system, component, MAV_CMD_SCRIPTING, 0, SCRIPTING_CMD_STOP_AND_RESTART,
                               0, 0, 0, 0, 0, 0)
    report = wait_report(timeout)
    if report is None:
        on_event("error", "scripting restarted but the guard did not answer")
        return False
    if report.version != VERSION:
        on_event("error", f"the guard answers as version {report.version}, expected {VERSION}")
        return False
    on_event("info", f"the guard runs on the autopilot (version {VERSION})")
    return True
