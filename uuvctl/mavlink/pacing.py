"""The bridge's side of pacing SITL (its ``pace_port``): which SITL time
it grants ``uuvctl sitl-physics --pace-port`` (:class:`uuvctl.sim.sitl_json.Pace`
is the other end), from the odometry it publishes and the controller's
answers. No ROS: the node hands it its callbacks and the graph query."""

from __future__ import annotations

import collections
import socket
import threading

ANSWER_WAIT = 0.2  # wall s a paced SITL waits for the controller's answer to an odometry, then goes on


class Grants:
    """The bridge as SITL's pacer (``pace_port``). While it drives (active,
    a controller on desired_wrench), each odometry published at SITL time t
    lets SITL run to t + one telemetry period + JITTER only once the
    controller's answer to it went out (answers come in order), or
    ANSWER_WAIT s (wall) after it. So SITL stands just past each telemetry
    until its answer is out, and the answer reaches ArduSub at the same SITL
    time however long it took on the wall: the loop's latency is SITL's,
    not the machine's. All answered and no new telemetry for TELEMETRY_GAP
    s (wall: it came late, or ArduSub's stream skipped one), SITL gets one
    period more. Not driving, SITL runs free (FREE). Thread-safe: the
    odometry comes from the link's thread, the wrench and the timer from the
    executor's."""

    FREE = 10**15  # ms: a grant that never holds
    TELEMETRY_GAP = 0.02  # wall s: more than SITL takes to run a period up to its hold
    #: s past the next telemetry's time: ArduSub's 50 Hz stream comes 18-22 ms apart. A
    #: longer lead is fewer gaps (below) and a faster flight, but SITL then runs further
    #: past the telemetry before it holds: an x2 demo with 5 ms settled late (2.3 %
    #: overshoot) where three with 3 ms gave the built-in's figures
    JITTER = 0.003

    def __init__(self, port: int, telemetry_rate: float, count_publishers, wrench_topic: str, driving) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port, self.period = port, 1.0 / telemetry_rate
        self._count, self._topic, self._driving = count_publishers, wrench_topic, driving
        self._lock = threading.Lock()
        self._pending = collections.deque()  # (SITL time [s], wall time) of the odometry not yet answered
        self._answering, self._asked = False, -1e9
        self._granted, self._granted_wall = None, 0.0  # SITL time [s] of the last grant, and when

    def _send(self, ms: int) -> None:
        try:
            self.sock.sendto(str(ms).encode(), ("127.0.0.1", self.port))
        except OSError:
            pass  # the physics is gone: SITL waits for it anyway

    def _grant(self, t: float, wall: float) -> None:
        """Let SITL run to ``t`` (s); called with the lock held."""
        if self._granted is None or t > self._granted:
            self._granted, self._granted_wall = t, wall
            self._send(round(t * 1000.0))

    def _reset(self) -> None:
        self._pending.clear()
        self._granted = None

    def _paced(self, wall: float) -> bool:
        if wall - self._asked >= 1.0:  # a graph query, once a second
            self._asked, self._answering = wall, self._count(self._topic) > 0
        return self._answering and self._driving()

    def published(self, t: float, wall: float) -> None:
        paced = self._paced(wall)
        with self._lock:
            if self._granted is not None and t < self._granted - 1.0:  # SITL restarted: its clock went back
                self._reset()
            if paced:
                self._pending.append((t, wall))
            else:
                self._reset()
        if not paced:
            self._send(self.FREE)

    def _answer_next(self, wall: float) -> None:
        """The oldest odometry is answered (or given up on): SITL to just past the next telemetry."""
        self._grant(self._pending.popleft()[0] + self.period + self.JITTER, wall)

    def answered(self, wall: float) -> None:
        with self._lock:
            if self._pending:
                self._answer_next(wall)

    def tick(self, wall: float) -> None:
        """The timer: an answer ANSWER_WAIT late lets SITL go on; a gap in
        the telemetry gets a period more; not driving, SITL runs free."""
        with self._lock:
            if self._pending:
                if wall - self._pending[0][1] >= ANSWER_WAIT:
                    self._answer_next(wall)
                return
            gap = self._granted is not None and wall - self._granted_wall >= self.TELEMETRY_GAP
            if gap:
                self._grant(self._granted + self.period, wall)
                return
        if self._granted is None and not self._paced(wall):
            self._send(self.FREE)
