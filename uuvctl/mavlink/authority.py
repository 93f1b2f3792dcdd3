"""Who may arm ArduSub: the ArduSub bridge's arming decisions, without a
link or a clock of their own (every call takes ``now``, monotonic seconds).

The rules (the pilot's disarm wins, from any source):

1. The bridge arms ArduSub only for an explicit request (the
   ``ardusub/arm`` service, ``uuvctl arm`` through the controller), and
   retries at most ``tries`` times, ``retry`` seconds apart.
2. A disarm the bridge did not ask for (another ground station, an RC
   switch, a failsafe) *latches*: the bridge drops its wish to be armed,
   says who disarmed, and sends no arm command until a new explicit
   request made after that disarm.
3. A restart of the autopilot (its boot clock going back), or its heartbeat
   lost and back, latches too: neutral, no arming, and the bridge checks
   the guard and the parameters again (``recheck``).
4. The bridge's own disarm is repeated until the autopilot reports it; the
   bridge never disarms a vehicle that someone else armed later.
5. ArduSub's mode wins. The bridge asks for one mode (``mode``) when it
   arms; once ArduSub has confirmed it, any other mode (a station, an RC
   switch, a failsafe: SURFACE on a leak or a low battery) latches as a
   disarm does. The guard's report names the cause (:meth:`guard_yield`).
   A mode change while the bridge does not drive is only reported.
6. A fault of the guard (silent, restarted, following someone else)
   latches and asks for the guard to be checked again (:meth:`fault`).

:class:`Authority` is driven by the bridge's link thread and by a
stateful property test alike.
"""

from __future__ import annotations

import math

from uuvctl.mavlink.guard import who as sender

BOOT_STEP_BACK = 1.0  # s: the boot clock going back by more than this is a restart
OWN_DISARM_WINDOW = 3.0  # s: a disarm this soon after our own request is ours
OWN_MODE_WINDOW = 3.0  # s: the asked mode this soon after we asked for it is our change
MODE_LATCH = "mode changed to "  # a mode latch the guard's report has not yet explained
UNKNOWN_DISARM = "disarmed by another source (a ground station, an RC switch or a failsafe)"


class Authority:
    def __init__(self, retry: float = 1.0, tries: int = 3, mode: str = "MANUAL"):
        self.retry = retry
        self.tries = tries
        self.wanted_mode = mode  # the mode the bridge arms and drives in
        self.mode_confirmed = False  # ArduSub armed in wanted_mode since the request
        self.want_armed = False  # the operator's explicit wish, as far as it still holds
        self.latch: str | None = None  # why the bridge will not arm until asked again
        self.latches = 0  # how many times it latched: a new latch for the controller
        self.autopilot_armed: bool | None = None
        self.mode: str | None = None
        self.recheck = False  # the guard and parameters must be checked again
        self._disarm_asked: float | None = None  # our own disarm, until the autopilot follows
        self._last_try = -math.inf
        self._tried = 0
        self._boot: float | None = None
        self._mode_asked = -math.inf

    # -- the operator -------------------------------------------------------------
    def request(self, arm: bool, now: float, command: bool = True) -> None:
        """An explicit request (a service call, the controller arming). An arm
        request clears the latch: it was made after the disarm. A disarm with
        ``command`` false only drops the wish (the bridge had not armed the
        vehicle): no disarm goes out."""
        self.mode_confirmed = False
        if arm:
            self.want_armed, self.latch = True, None
            self._tried, self._last_try = 0, -math.inf
            self._disarm_asked = None
        else:
            self.want_armed = False
            self._disarm_asked = now if command else None
            self._tried, self._last_try = 0, -math.inf

    def refused(self) -> None:
        """The autopilot refused to arm: drop the wish."""
        self.want_armed = False

    # -- the autopilot -------------------------------------------------------------
    def heartbeat(self, armed: bool, mode: str, now: float) -> list[tuple[str, str]]:
        """The autopilot's heartbeat; events (level, text) to report."""
        events = []
        before, self.autopilot_armed = self.autopilot_armed, armed
        if before and not armed:
            if self._ours(now):
                self._disarm_asked = None
            elif self.want_armed:
                self._latch(UNKNOWN_DISARM)
                events.append(("warn", f"ArduSub {self.latch}: no arming until a new arm request"))
        if before is False and armed and not self.want_armed:
            events.append(("warn", "ArduSub armed by another source: this bridge stays neutral"))
        if self.mode is not None and mode != self.mode:
            if mode == self.wanted_mode and now - self._mode_asked <= OWN_MODE_WINDOW:
                events.append(("info", f"autopilot mode set to {mode} for arming"))
            else:
                events.append(("warn", f"autopilot mode changed to {mode} (not by this bridge)"))
        self.mode = mode
        if self.want_armed and armed and mode == self.wanted_mode:
            self.mode_confirmed = True
        elif self.want_armed and self.mode_confirmed and mode != self.wanted_mode:
            self._latch(MODE_LATCH + mode)
            events.append(("warn", f"ArduSub {self.latch}: no drive until a new arm request"))
        return events

    def mode_asked(self, now: float) -> None:
        """The bridge sent DO_SET_MODE for its wanted mode."""
        self._mode_asked = now

    def guard_yield(self, why: str) -> list[tuple[str, str]]:
        """The guard handed the outputs back for a mode; ``why`` names the
        cause ("failsafe: leak (mode SURFACE)"). It may come before or after
        the heartbeat that shows the mode."""
        if self.want_armed:
            self._latch(why)
            return [("warn", f"ArduSub {why}: no drive until a new arm request")]
        if self.latch is not None and self.latch.startswith(MODE_LATCH):
            self.latch = why
        return []

    def fault(self, why: str, recheck: bool = True) -> list[tuple[str, str]]:
        """Something the bridge drives through failed (the guard went silent,
        restarted, or follows another sender): latch, and check it again."""
        was = self.want_armed
        self._latch(why, recheck=recheck)
        return [("warn", f"{why}: neutral" + (", no drive until a new arm request" if was else ""))]

    def guard_disarm(self, by: int, now: float) -> list[tuple[str, str]]:
        """The guard saw a disarm; ``by`` is the sender of the disarm command
        (system * 256 + component), 0 if none (the autopilot itself). It may
        come before or after the heartbeat that shows the disarm."""
        who = (sender(by) if by
               else "the autopilot itself (a failsafe, an RC switch or a button)")
        if self._ours(now):
            return []
        if self.want_armed:
            self._latch(f"disarmed by {who}")
            return [("warn", f"ArduSub {self.latch}: no arming until a new arm request")]
        if self.latch == UNKNOWN_DISARM:
            self.latch = f"disarmed by {who}"
        return []

    def _ours(self, now: float) -> bool:
        return self._disarm_asked is not None and now - self._disarm_asked <= OWN_DISARM_WINDOW

    def boot_time(self, seconds: float) -> list[tuple[str, str]]:
        """The autopilot's time since boot (from its telemetry)."""
        before, self._boot = self._boot, seconds
        if before is not None and seconds < before - BOOT_STEP_BACK:
            self._latch("the autopilot restarted", recheck=True)
            return [("warn", "the autopilot restarted: neutral, no arming until a new arm request; "
                             "checking the guard and parameters again")]
        return []

    def link_lost(self) -> None:
        """The heartbeat timed out: what comes back may be another boot."""
        self._latch("the autopilot's heartbeat was lost", recheck=True)
        self.autopilot_armed = None
        self._boot = None

    def _latch(self, why: str, recheck: bool = False) -> None:
        self.want_armed, self.latch = False, why
        self.mode_confirmed = False
        self.latches += 1
        self.recheck = self.recheck or recheck
        self._tried = self.tries  # no arming retries

    # -- what to send ----------------------------------------------------------------
    def action(self, now: float) -> str | None:
        """'arm', 'disarm' or None: the command to send now (retries paced)."""
        if now - self._last_try < self.retry or self.autopilot_armed is None:
            return None
        if self.want_armed and not self.autopilot_armed and self._tried < self.tries:
            self._tried += 1
            self._last_try = now
            return "arm"
        if (not self.want_armed and self.autopilot_armed and self._disarm_asked is not None
                and self._tried < self.tries):
            self._tried += 1
            self._last_try = now
            return "disarm"
        return None

    def sent(self, arm: bool, now: float) -> None:
        """A command was sent outside :meth:`action` (the first, at once)."""
        self._last_try = now
        self._tried += 1
