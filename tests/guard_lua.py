"""The guard script (uuvctl/mavlink/data/uuvctl_guard.lua) on Lua 5.3, the
Lua of ArduPilot's scripting, with stand-ins for the bindings it uses.

The messages are packed by pymavlink and framed as ArduPilot hands them to
a script (its ``mavlink_message_t``), so the script's offsets are checked
against an independent encoder. The autopilot's side is a small model: it
is armed or not, in a mode with a reason, and each servo output follows the
script's last write until that write's timeout, else ArduSub's own mix
(``None``).
"""

from __future__ import annotations

import struct

import pytest

from uuvctl.mavlink import guard

lupa = pytest.importorskip("lupa.lua53", reason="lupa (Lua 5.3 for Python) is a test dependency")

BINDINGS = """
local py = ...
function millis() local t = py.now; return {toint = function(self) return t end} end
arming = {is_armed = function(self) return py.armed end}
vehicle = {get_mode = function(self) return py.mode end,
           get_control_mode_reason = function(self) return py.reason end}
SRV_Channels = {set_output_pwm_chan_timeout = function(self, ch, pwm, ms) py:write(ch, pwm, ms) end}
gcs = {send_text = function(self, sev, text) py:text(sev, text) end,
       send_named_float = function(self, name, value) py:named(name, value) end}
mavlink = {init = function(self, q, n) py:init(q, n) end,
           register_rx_msgid = function(self, id) py:register(id) return true end,
           receive_chan = function(self)
             local msg, t = py:pop()
             if msg == nil then return nil end
             return msg, 0, {toint = function(self) return t end}
           end}
"""


def frame(sys_id: int, comp: int, msg) -> bytes:
    """ArduPilot's mavlink_message_t as a script receives it: checksum,
    magic, len, flags, seq, sysid, compid, 24-bit msgid, then the payload,
    zero-filled where MAVLink 2 truncated it."""
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=sys_id, srcComponent=comp)
    payload = msg.pack(mav)[10:-2]  # MAVLink 2 header of 10 bytes, the CRC
    return struct.pack("<HBBBBBBB", 0, 0xFD, len(payload), 0, 0, 0, sys_id, comp) + \
        msg.get_msgId().to_bytes(3, "little") + payload.ljust(255, b"\0")


class Autopilot:
    """The guard running on a model autopilot; ``step(ms)`` runs its update
    every 10 ms of the model's clock."""

    def __init__(self, armed: bool = False, mode: int = 19):
        self.now = 1000
        self.armed, self.mode, self.reason = armed, mode, 0
        self.queue: list[tuple[bytes, int]] = []
        self.outputs: dict[int, tuple[int, int]] = {}  # channel -> (pwm, until ms)
        self.writes = 0  # drives written (a hand-back is not one)
        self.last_write = None  # ms of the latest drive
        self.texts: list[str] = []
        self.floats: list[tuple[int, str, float]] = []
        self.ids: set[int] = set()
        self.lua = lupa.LuaRuntime(encoding=None, unpack_returned_tuples=True)
        self.lua.execute(BINDINGS.encode(), self)
        chunk = self.lua.eval(b"function(src) return load(src, 'uuvctl_guard')() end")
        self.update, self.period = chunk(guard.SCRIPT.read_bytes())

    # -- bindings (called from Lua) ----------------------------------------------
    def write(self, ch, pwm, ms):
        self.outputs[int(ch)] = (int(pwm), self.now + int(ms))
        if ms > 0:  # a drive; timeout 0 hands the output back to ArduSub
            self.writes += 1
            self.last_write = self.now

    def text(self, sev, text):
        self.texts.append(text.decode())

    def named(self, name, value):
        self.floats.append((self.now, name.decode(), float(value)))

    def init(self, q, n):
        assert q <= 25 and n <= 25  # ArduPilot's limits

    def register(self, msg_id):
        self.ids.add(int(msg_id))

    def pop(self):
        if not self.queue:
            return None, None
        return self.queue.pop(0)

    # -- the test's side ---------------------------------------------------------
    def send(self, sys_id: int, comp: int, msg) -> None:
        if msg.get_msgId() in self.ids:
            self.queue.append((frame(sys_id, comp, msg), self.now))

    def step(self, ms: int = 10) -> None:
        end = self.now + ms
        while self.now < end:
            self.now += 10
            self.update, _ = self.update()

    def output(self, ch: int) -> int | None:
        """Servo output ``ch`` (0-based) now: the script's PWM, or None for ArduSub's own."""
        got = self.outputs.get(ch)
        return got[0] if got is not None and self.now < got[1] else None

    def report(self) -> dict[str, float]:
        """The latest value of each report name."""
        return {name: value for _, name, value in self.floats}


class Sender:
    """A bridge (or an impostor) speaking the guard's protocol."""

    def __init__(self, ap: Autopilot, sys_id: int = 1, comp: int = 191, session: int = 4321):
        from pymavlink.dialects.v20 import common

        self.ap, self.sys, self.comp, self.session, self.seq = ap, sys_id, comp, session, 0
        self.common = common
        self.sent: list = []

    def command(self, pwm, drive: bool = True, seq: int | None = None, session: int | None = None):
        self.seq = self.seq + 1 if seq is None else seq
        t, controls, mode = guard.command(self.session if session is None else session, self.seq, pwm, drive)
        msg = self.common.MAVLink_actuator_control_target_message(t, mode, controls)
        self.sent.append(msg)
        self.ap.send(self.sys, self.comp, msg)

    def arm(self, mode: int = 19, session: int | None = None) -> None:
        if session is not None:
            self.session = session
        p3, p4 = guard.arm_params(self.session, mode)
        self.ap.send(self.sys, self.comp, self.common.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, p3, p4,
                                                                                     0, 0, 0))

    def disarm(self) -> None:
        self.ap.send(self.sys, self.comp, self.common.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0,
                                                                                     0, 0, 0))

    def set_mode(self, mode: int) -> None:
        self.ap.send(self.sys, self.comp, self.common.MAVLink_command_long_message(1, 1, 176, 0, 1, mode, 0, 0,
                                                                                     0, 0, 0))
