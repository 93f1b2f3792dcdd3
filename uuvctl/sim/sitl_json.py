"""The simulator's vehicle as ArduPilot SITL's JSON physics backend (pure: no ROS, no sockets).

ArduPilot SITL started with ``--model JSON:<address>`` sends, for every
physics step, a binary servo frame to UDP port ``9002 + 10 I`` (``-I I``)
and waits for the answer: lock step, so SITL's clock is the physics' clock.

    SITL -> physics   ``<HHI16H``: magic 18458, frame_rate [Hz], frame_count, pwm[16] [us]
    physics -> SITL   one line of JSON: timestamp [s], imu (gyro [rad/s] and
                      accel_body [m/s^2], body FRD), position and velocity
                      (world NED, m and m/s), quaternion (body -> NED, w x y z)

SITL's parser reads each vector with ``sscanf("[%f, %f, %f]")`` right after
``"key":``, so the line is compact (no space after a colon) and every number
is written as a float. ``accel_body`` is the specific force an accelerometer
measures, gravity included: at rest and level (0, 0, -g). SITL turns
``position`` into its barometer's pressure (depth = z below the surface at
home altitude 0) and GPS, and the attitude into its compass.

:class:`Physics` flies the simulator's model (:mod:`uuvctl.sim.kernel` RK4,
the surface, a current, :class:`~uuvctl.sim.simulator.Noise`) on the
profile's thrusters (:class:`~uuvctl.sim.thruster_plant.ThrusterPlant`, the
T200 curve): SITL's servo output k drives the profile's thruster with
``channel: k`` (the bridge's mapping, one table in the profile).
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.model.thruster_model import G0, PWM_NEUTRAL, PWM_VALID
from uuvctl.model.vehicle import Vehicle
from uuvctl.sim import kernel
from uuvctl.sim.dynamics import NU, Q, X, pack
from uuvctl.sim.parameters import PARAMETERS
from uuvctl.sim.simulator import Noise
from uuvctl.sim.thruster_plant import ThrusterPlant

MAGIC = 18458  # SITL's 16-channel servo frame
FRAME = struct.Struct("<HHI16H")
N_OUTPUTS = 16
BASE_PORT = 9002  # the physics' UDP port for SITL instance 0; + 10 per instance
MAX_STEP = 0.1  # s: SITL paces its frames only on physics steps shorter than this
DEFAULT_DT = PARAMETERS["dt"][0]  # s: the simulator's RK4 step, the longest sub-step here


class FrameError(ValueError):
    """A servo frame (or an answer) that is not what SITL's protocol says."""


def port(instance: int) -> int:
    """The UDP port SITL instance ``-I instance`` sends its servo frames to."""
    if isinstance(instance, bool) or not isinstance(instance, int) or not 0 <= instance <= 255:
        raise ValueError(f"instance: must be a whole number 0..255 (SITL's -I), got {instance!r}")
    return BASE_PORT + 10 * instance


@dataclasses.dataclass(frozen=True)
class ServoFrame:
    frame_rate: int  # Hz: the step SITL asks for is 1 / frame_rate
    frame_count: int  # +1 per answered step; starts again at 0 when SITL restarts
    pwm: tuple  # us, servo outputs 1..16 (0: no pulse)


def decode(data: bytes) -> ServoFrame:
    """A servo frame from SITL's bytes; raises :class:`FrameError`."""
    if len(data) != FRAME.size:
        raise FrameError(f"a servo frame is {FRAME.size} bytes, got {len(data)}")
    magic, rate, count, *pwm = FRAME.unpack(data)
    if magic != MAGIC:
        raise FrameError(f"wrong magic {magic} (SITL's 16-channel frame has {MAGIC}; 32 channels, "
                         "SERVO_32_ENABLE, are not supported)")
    if rate == 0:
        raise FrameError("frame_rate 0: no time step to take")
    return ServoFrame(rate, count, tuple(pwm))


# One template: 17 numbers, each written with %r (a float's repr always reads as one: '0.0', '1e-05').
_LINE = ('\n{"timestamp":%r,"imu":{"gyro":[%r,%r,%r],"accel_body":[%r,%r,%r]},'
         '"position":[%r,%r,%r],"velocity":[%r,%r,%r],"quaternion":[%r,%r,%r,%r]}\n')


def encode(timestamp: float, gyro, accel_body, position, velocity, quaternion) -> bytes:
    """SITL's JSON line: compact, every number a float, framed by newlines
    (SITL parses the text between the last two). Raises FrameError rather
    than write a NaN or an infinity."""
    parts = [[float(timestamp)]] + [x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
                                    for x in (gyro, accel_body, position, velocity, quaternion)]
    if [len(p) for p in parts] != [1, 3, 3, 3, 3, 4]:
        raise FrameError(f"the answer needs 1, 3, 3, 3, 3 and 4 values, got {[len(p) for p in parts]}")
    values = tuple(v for p in parts for v in p)
    if not all(map(math.isfinite, values)):
        raise FrameError(f"a non-finite number in the answer: {values}")
    return (_LINE % values).encode()


def specific_force(R, v_world_before, v_world_after, h: float) -> np.ndarray:
    """What an accelerometer reads in body axes (``R`` body -> NED at the
    end of the step): the mean acceleration over the step ``h`` less
    gravity, f = R^T (dv/dt - g e3)."""
    a = (np.asarray(v_world_after) - np.asarray(v_world_before)) / h
    a[2] -= G0
    return np.asarray(R).T @ a


def _check_step(h) -> None:
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not (math.isfinite(h) and 0 < h <= MAX_STEP):
        raise ValueError(f"time step: must be within 0..{MAX_STEP} s, got {h!r}")


class Physics:
    """One vehicle behind SITL: :meth:`answer` steps it once per servo frame.

    ``plant`` is the vehicle's thrusters (its voltage, failed thrusters, lag);
    ``x0`` (NED, m) and ``q0`` (body -> NED) the start pose, at rest;
    ``current`` a constant NED current (m/s); ``surface`` the z of the water
    surface (None: open water); ``noise`` on the reported state; ``max_dt``
    the longest RK4 step (a frame is cut into equal sub-steps no longer).
    """

    def __init__(self, vehicle: Vehicle, plant: ThrusterPlant, x0, q0, current=None, surface: float | None = 0.0,
                 noise: Noise | None = None, seed: int = 0, max_dt: float = DEFAULT_DT):
        outputs = [t.channel for t in vehicle.thrusters]
        if not outputs or max(outputs) > N_OUTPUTS:
            raise ValueError(f"thrusters: SITL drives outputs 1..{N_OUTPUTS}; the profile's channels are {outputs}")
        if plant.n != len(outputs):
            raise ValueError(f"thrusters: the plant has {plant.n}, the profile {len(outputs)}")
        if not (math.isfinite(max_dt) and 0 < max_dt <= MAX_STEP):
            raise ValueError(f"max_dt: must be within 0..{MAX_STEP} s, got {max_dt}")
        self.vehicle, self.plant, self.max_dt = vehicle, plant, float(max_dt)
        self.outputs = np.array(outputs) - 1  # servo output index of each thruster
        self.P = kernel.params(vehicle)
        self.current = None if current is None else np.asarray(current, dtype=float)
        self.surface = surface
        self.noise = noise if noise is not None and noise.active else None
        self.seed = seed
        self.s0 = pack(x0, quat.normalize(q0), np.zeros(6))
        if self.s0.shape != (13,) or not np.all(np.isfinite(self.s0)):
            raise ValueError("start pose: must be 3 finite positions and a quaternion")
        self.restarts = 0
        self._pwm_key, self._pwm = None, None  # SITL's outputs, each thruster's PWM
        self._held = (None, None, None)  # (PWM, thrust, wrench) without lag
        self.reset()

    def reset(self) -> None:
        """Back to the start pose, at rest, at t = 0 (SITL restarted)."""
        self.s = self.s0.copy()
        self.t = 0.0
        self.steps = 0
        self.v_world = np.zeros(3)
        self.accel = specific_force(quat.R(self.s[Q]), self.v_world, self.v_world, 1.0)
        self.thrust = np.zeros(self.plant.n)
        self.plant.reset(())
        self.rng = np.random.default_rng(self.seed)
        self._count = None  # frame_count of the last frame answered
        self._answer = b""

    def thruster_pwm(self, pwm) -> np.ndarray:
        """Each thruster's PWM from SITL's 16 outputs; an output at 0 (no
        pulse: ArduSub before its motors start) is neutral. Raises
        ValueError on a value that is not a finite 0 or within PWM_VALID."""
        pwm = np.asarray(pwm, dtype=float)
        if pwm.shape != (N_OUTPUTS,):
            raise ValueError(f"pwm: must be {N_OUTPUTS} outputs, got shape {pwm.shape}")
        p = pwm[self.outputs]
        bad = ~((p == 0) | ((p >= PWM_VALID[0]) & (p <= PWM_VALID[1])))  # NaN is bad too
        if bad.any():
            k = int(self.outputs[np.argmax(bad)]) + 1
            raise ValueError(f"pwm: output {k} is {p[np.argmax(bad)]:g} us, not 0 (off) nor within "
                             f"{PWM_VALID[0]:g}-{PWM_VALID[1]:g} us")
        return np.where(p == 0, PWM_NEUTRAL, p)

    def step(self, pwm, h: float) -> None:
        """Fly ``h`` seconds with SITL's outputs ``pwm`` held. Bad input
        raises ValueError and changes nothing."""
        _check_step(h)
        self._fly(self.thruster_pwm(pwm), h)

    def _fly(self, p, h: float) -> None:
        n = max(1, math.ceil(h / self.max_dt - 1e-9))
        if self.plant.lagged:  # the thrust moves within the step
            s, f, _ = self.plant.advance(self.s, p, self.P, h / n, n, self.current, self.surface)
        else:  # the thrust of the held PWM, read off the curve once per new PWM
            if p is not self._held[0]:
                f = self.plant.thrust(p, h)
                self._held = (p, f, self.plant.wrench(f))
            _, f, tau = self._held
            s = kernel.rk4_hold(self.s, tau, self.P, h / n, n, self.current, self.surface)
        if not np.all(np.isfinite(s)):  # bounded inputs should never get here; never send SITL a NaN
            s = self.s.copy()
            s[NU] = 0.0
        R = quat.R(s[Q])
        v_world = R @ s[7:10]
        self.accel = specific_force(R, self.v_world, v_world, h)
        self.s, self.v_world, self.thrust = s, v_world, f
        self.t += h
        self.steps += 1

    def sensors(self) -> bytes:
        """The JSON line of the state now (noisy if noise is set)."""
        if self.noise is None:
            return encode(self.t, self.s[10:13], self.accel, self.s[X], self.v_world, self.s[Q])
        s = self.noise.apply(self.s, self.rng)
        q = quat.normalize(s[Q])
        return encode(self.t, s[10:13], self.accel, s[X], quat.R(q) @ s[7:10], q)

    def is_resend(self, frame: ServoFrame) -> bool:
        """``frame`` is the last one answered, sent again."""
        return frame.frame_count == self._count

    def is_restart(self, frame: ServoFrame) -> bool:
        """``frame``'s count went back: SITL restarted."""
        return self._count is not None and frame.frame_count < self._count

    def answer(self, frame: ServoFrame) -> bytes:
        """The answer to one servo frame: one step of 1/frame_rate; the same
        answer again for a frame SITL resent (its count unchanged: our
        answer was lost); a count that went back is a restarted SITL: the
        vehicle starts again from the start pose."""
        h = 1.0 / frame.frame_rate
        _check_step(h)  # refuse before anything changes
        if frame.pwm != self._pwm_key:  # the outputs hold for many frames: read them once
            self._pwm = self.thruster_pwm(frame.pwm)
            self._pwm_key = frame.pwm
        if self.is_resend(frame):
            return self._answer
        if self.is_restart(frame):
            self.reset()
            self.restarts += 1
        self._fly(self._pwm, h)
        self._count = frame.frame_count
        self._answer = self.sensors()
        return self._answer


# wall s held without a grant: the pacer is taken to be gone, and SITL runs free. Below the
# paced bridge's grace (3 s), after which a silent SITL's clock is taken to run on.
PACE_TIMEOUT = 0.3


def parse_grant(data: bytes) -> int:
    """A pacer's grant: SITL's time (``time_boot_ms``) up to which it may
    run, as ASCII digits. FrameError for anything else."""
    text = data.decode("ascii", "replace").strip()
    if not text.isdigit() or len(text) > 16:
        raise FrameError(f"a grant is a whole number of milliseconds, got {text[:20]!r}")
    return int(text)


class Pace:
    """SITL's clock held to what a pacer granted, so that a closed loop
    through the ROS side (the bridge, the controller) is in lock step too:
    its wall-time latency then costs no SITL time. SITL's ``time_boot_ms``
    is the physics' own time (measured within one telemetry period).

    Free (never holding) until the first grant; a held wait of
    PACE_TIMEOUT without a new grant (the pacer stopped) frees it until the
    next grant. A grant replaces the last: the pacer follows SITL's clock,
    which starts again at a restart (:meth:`restart`)."""

    def __init__(self) -> None:
        self.granted_ms: int | None = None
        self.free = True
        self.holds_seen = 0  # steps that waited for a grant
        self.lapses = 0  # waits that ended without one

    def grant(self, ms: int) -> None:
        self.granted_ms, self.free = ms, False

    def holds(self, t_next: float) -> bool:
        """Whether the step to SITL time ``t_next`` (s) must wait for a grant."""
        return not self.free and self.granted_ms is not None and t_next * 1000.0 > self.granted_ms

    def lapse(self) -> None:
        self.free, self.lapses = True, self.lapses + 1

    def restart(self) -> None:
        self.granted_ms, self.free = None, True
