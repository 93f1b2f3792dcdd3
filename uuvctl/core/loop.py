"""The controller's tick without ROS: inputs, watchdogs, arming and live
parameter changes around the operator and the PD law.

Two clocks, given by the caller on every call:

* ``mono``: a steady clock [s] (``time.monotonic``). Every timeout is
  measured on it (odometry, joystick), so a jump of the ROS clock (a
  simulator restart under ``use_sim_time``, ``/clock`` stopping, an NTP step)
  never makes an old input look fresh.
* ``ros``: the node's ROS clock [ns] (simulated time under ``use_sim_time``).
  It orders and checks message stamps, and gives the law's dt (the
  integrator integrates in the vehicle's time). A step back is a clock jump:
  the stamp ordering starts again (with a warning) and that tick has dt = 0.

The node (:mod:`uuvctl.ros.controller_node`) converts messages and
publishes; everything it decides is here, down to the thrusts and the PWM
of a vehicle on thrusters (:class:`LoopResult`).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.base.validate import all_finite
from uuvctl.core.allocation import Allocation
from uuvctl.core.config import ConfigError, ControllerConfig
from uuvctl.core.control import Mode
from uuvctl.core.operator import Operator, TickResult

#: Arming refused for a stale state (the node adds where and what to do).
STALE_REFUSAL = "refused: the controller is enabled and the odometry is stale"

#: A forward step of the ROS clock longer than this between two ticks [s] is
#: a jump, not elapsed time: the law's dt is 0 for that tick.
MAX_DT = 1.0


@dataclasses.dataclass(frozen=True)
class _Reference:
    """The last reference taken, its rates in the world frame."""

    seq: int  # the topic setpoint it gave
    stamp: int  # ns
    mono: float  # s, when it came
    v: np.ndarray  # m/s, world
    w: np.ndarray  # rad/s, world
    a: np.ndarray  # m/s^2, world: from the previous reference's velocity
    alpha: np.ndarray  # rad/s^2, world


@dataclasses.dataclass
class LoopResult:
    tau: np.ndarray  # the wrench to publish (zero when disarmed), NED/FRD
    res: TickResult  # the operator's tick
    state_fresh: bool
    joy_fresh: bool
    events: set  # the operator's, plus "armed", "disarmed", "arm_refused" (the pad's), "clock_jump"
    refused: tuple = ()  # linear DOFs ("xy", "z") configured closed but left open: their position is unknown
    # On thrusters (the config has a drive): tau allocated and sent, as plain floats (core.drive.Drive.command_floats).
    thrust: list | None = None  # N per thruster
    pwm: list | None = None  # us per thruster
    allocation: Allocation | None = None


class ControlLoop:
    """The controller's state between ticks. ``report(key, message)`` takes
    warnings (the node throttles them per key)."""

    def __init__(self, config: ControllerConfig, armed: bool,
                 report: Callable[[str, str], None] = lambda key, message: None):
        self.config = config
        self.controller = config.make_controller()
        self.decoder = config.make_decoder()
        self.operator = Operator()
        self.armed = armed
        self.report = report
        self.state = None  # (x, q, nu), NED/FRD
        self.state_time: float | None = None  # mono
        self.frames: tuple[str, str] | None = None  # (frame_id, child_frame_id) of the stream
        self.known = (True, True)  # (x and y, z) measured by the odometry (not marked unknown)
        self._open_loop = None  # (config, run config, controller) with the unknown DOFs left open
        self.last_stamp = 0  # ns of the last accepted stamp; 0: none
        self.action = np.zeros(6)
        self.joy_time: float | None = None  # mono
        self.edges: set = set()
        self.topic_setpoint = None  # (seq, x_d, q_d)
        self._reference: _Reference | None = None
        self.last_tick: float | None = None  # mono
        self._last_ros: int | None = None  # ns, the ROS clock at the last call
        self._ros_dt = 0.0  # s of ROS time since the last tick (0 across a jump)
        self._tick_ros = 0  # ns, the ROS clock at the last tick
        self._tick_joy_fresh = False  # the pad was fresh at the last tick
        self._jumped = False

    # -- the clocks ---------------------------------------------------------------
    def _clock(self, ros: int) -> None:
        """Follow the ROS clock; a step back is a jump: stamps order afresh."""
        if self._last_ros is not None and ros < self._last_ros:
            self.report("clock-jump", f"ROS time jumped back by {(self._last_ros - ros) * 1e-9:.3f} s; "
                                      "odometry stamps are ordered afresh")
            self.last_stamp = 0
            self._jumped = True
        elif self._last_ros is not None:
            self._ros_dt += (ros - self._last_ros) * 1e-9
        self._last_ros = ros

    def timer_due(self, mono: float, ros: int) -> bool:
        """The node's timer ticks when no tick came for 0.9 control periods
        (its jitter must not halve the rate) of the steady clock, and

        - of the ROS clock too: the odometry is late in the vehicle's time
          (on the wall clock, the same thing); or
        - the state is not fresh: the failsafe (zero, or the sticks alone)
          ticks at the rate; or
        - the pad's dead-man changes: a silent pad is released on time.

        Under simulated time, a lock-step simulator holds its clock until
        the controller answers each odometry; a timer tick then would send
        the last state's command as the answer to the next odometry, and
        leave the plant a period behind for the rest of the run."""
        if self.last_tick is None:
            return True
        period = 0.9 / self.config.rate
        if mono - self.last_tick < period:
            return False
        return ((ros - self._tick_ros) * 1e-9 >= period or not self.state_fresh(mono)
                or self.joy_fresh(mono) != self._tick_joy_fresh)

    def state_fresh(self, mono: float) -> bool:
        return self.state is not None and mono - self.state_time <= self.config.odometry_timeout

    def joy_fresh(self, mono: float) -> bool:
        return self.joy_time is not None and mono - self.joy_time <= self.config.joy_timeout

    # -- inputs ---------------------------------------------------------------------
    def odometry(self, state, stamp: int, frames: tuple[str, str], mono: float, ros: int,
                 known: tuple[bool, bool] = (True, True)) -> bool:
        """Take a converted state estimate stamped ``stamp`` [ns; 0 = unknown];
        ``known`` says whether its (x, y) and its z are measured: no loop
        closes on a position marked unknown. False (and a warning) if it is refused: older than the last accepted
        stamp, stamped beyond the tolerance ahead of the ROS clock, or from
        other frames than the stream's."""
        self._clock(ros)
        cfg = self.config
        if stamp != 0 and stamp > ros + cfg.odometry_stamp_tolerance * 1e9:
            self.report("odom-future", f"rejected odometry stamped {(stamp - ros) * 1e-9:.3f} s ahead of the "
                                       f"node's clock (odometry_stamp_tolerance {cfg.odometry_stamp_tolerance} s"
                                       f"{'; no /clock yet?' if ros == 0 else ''})")
            return False
        if stamp != 0 and stamp < self.last_stamp:
            self.report("odom-order", "dropped odometry older than the last accepted one")
            return False
        if self.frames is not None and frames != self.frames:
            if not cfg.odometry_frame_switch:
                self.report("odom-frames", f"refused odometry in frames {frames[0]!r}/{frames[1]!r}: the stream "
                                           f"is in {self.frames[0]!r}/{self.frames[1]!r} (a second source on the "
                                           "topic?); odometry_frame_switch: true accepts a switch")
                return False
            self.report("odom-frames", f"odometry switched to frames {frames[0]!r}/{frames[1]!r} from "
                                       f"{self.frames[0]!r}/{self.frames[1]!r}")
        self.frames = frames
        if stamp != 0:
            self.last_stamp = stamp
        self.state, self.state_time, self.known = state, mono, tuple(known)
        return True

    def _measured(self):
        """(operator settings, controller, refused DOFs): the configured ones,
        or with the linear DOFs whose position is unknown left open (x_d
        follows x there, as without their linear control, thesis 3.1.3)."""
        cfg = self.config
        xy, z = self.known
        refused = tuple(n for n, on in (("xy", cfg.mode.control_xy and not xy),
                                        ("z", cfg.mode.control_z and not z)) if on)
        if not refused:  # nothing closed is unknown: the configured loop
            self._open_loop = None
            return cfg.operator, self.controller, ()
        want = Mode(control_z=cfg.mode.control_z and z, control_xy=cfg.mode.control_xy and xy)
        if self._open_loop is None or self._open_loop[0] is not cfg or self._open_loop[1].mode != want:
            run = dataclasses.replace(cfg, mode=want, operator=dataclasses.replace(cfg.operator, mode=want))
            self._open_loop = (cfg, run, run.make_controller())
            self.report("refused-unknown", f"refusing to close {' and '.join(refused)}: the odometry marks the "
                                           "position unknown (negative covariance); holding attitude"
                                           + (" and depth" if want.control_z else ""))
        return self._open_loop[1].operator, self._open_loop[2], refused

    def joy(self, axes, buttons, mono: float) -> None:
        """Take a Joy message; raises ValueError if it cannot drive the pad."""
        action = self.decoder.action(axes, buttons)
        if self.joy_time is not None and not self.joy_fresh(mono):
            self.decoder.forget_buttons()  # back from a dropout: held buttons are not presses
        self.action, self.joy_time = action, mono
        self.edges |= self.decoder.edges(buttons)

    def setpoint(self, x_d, q_d) -> None:
        seq = self.topic_setpoint[0] + 1 if self.topic_setpoint else 0
        self.topic_setpoint = (seq, np.asarray(x_d, dtype=float), np.asarray(q_d, dtype=float))

    def reference(self, x_d, q_d, nu_d, stamp: int, mono: float) -> None:
        """Take a checked reference: the pose (x_d, q_d) and its body
        velocity ``nu_d`` (in the reference's own body frame), stamped
        ``stamp`` [ns]. Its pose is the topic's setpoint; its velocity, and
        the acceleration from the previous reference's velocity over their
        stamps, are the law's feed-forward while it is fresh (within
        odometry_timeout) and the latest setpoint on the topic."""
        R_d = quat.R(np.asarray(q_d, dtype=float))
        nu_d = np.asarray(nu_d, dtype=float)
        v, w = R_d @ nu_d[:3], R_d @ nu_d[3:]  # the world frame: the difference between two needs one frame
        a = alpha = np.zeros(3)
        prev = self._reference
        if prev is not None and stamp > prev.stamp > 0 and (stamp - prev.stamp) * 1e-9 <= MAX_DT:
            dt = (stamp - prev.stamp) * 1e-9
            a, alpha = (v - prev.v) / dt, (w - prev.w) / dt
        self.setpoint(x_d, q_d)
        self._reference = _Reference(self.topic_setpoint[0], stamp, mono, v, w, a, alpha)

    def feedforward(self, mono: float):
        """(nu_d, M nu_dot_d) in the vehicle's body frame for the law, from
        a fresh reference that is the topic's latest setpoint; else None.
        The acceleration's Coriolis and damping terms are left to the PD, as
        in eq. 2.11."""
        ref = self._reference
        if (ref is None or self.state is None or self.topic_setpoint is None or ref.seq != self.topic_setpoint[0]
                or mono - ref.mono > self.config.odometry_timeout):
            return None
        Rt = quat.R(self.state[1]).T
        nu_d = np.concatenate([Rt @ ref.v, Rt @ ref.w])
        nu_dot_d = np.concatenate([Rt @ ref.a, Rt @ ref.alpha])
        return nu_d, self.config.vehicle.M @ nu_dot_d

    # -- arming and parameters -------------------------------------------------------
    def arm(self, want: bool, mono: float) -> tuple[bool, str]:
        """Disarming is immediate and always allowed. Arming is refused while
        the controller is enabled and the state estimate is stale, and for
        thrusters whose failures cost rank unless ``allow_rank_loss``."""
        if not want:
            self.armed = False
            return True, "disarmed"
        why = self.arm_refusal(mono)
        if why is not None:
            return False, why
        self.armed = True
        return True, "armed"

    def arm_refusal(self, mono: float) -> str | None:
        """Why arming would be refused now, or None."""
        if self.config.operator.enabled and not self.state_fresh(mono):
            return STALE_REFUSAL
        drive = self.config.drive
        if drive is not None and drive.allocator.rank < 6 and not self.config.values["allow_rank_loss"]:
            return (f"refused: with thrusters {', '.join(map(str, drive.failed))} failed the allocation has rank "
                    f"{drive.allocator.rank} of 6 (some wrench directions are out of reach); set "
                    "allow_rank_loss to fly it anyway")
        return None

    def reconfigure(self, config: ControllerConfig) -> None:
        """Swap in a validated configuration without a kick. Raises
        ConfigError (nothing changed) for a frame-convention change while
        armed: the messages in flight are in the old convention, so the
        next odometry would be read wrongly and the wrench would jump."""
        old = self.config
        if config.frame_convention != old.frame_convention:
            if self.armed:
                raise ConfigError("frame_convention", "refused while armed: disarm, change it together with "
                                                      "the estimator's and the thrusters' convention, re-arm")
            # Everything held was read in the old convention.
            self.state = self.topic_setpoint = self.frames = None
            self.last_stamp = 0
        if config.law_changed(old):
            self.controller = config.make_controller().carry_over(self.controller)
        if (config.pad, config.deadzone, config.expo) != (old.pad, old.deadzone, old.expo):
            self.decoder = config.make_decoder()  # its buttons count once seen released
        self.config = config

    # -- the tick ---------------------------------------------------------------------
    def tick(self, mono: float, ros: int) -> LoopResult:
        self._clock(ros)
        cfg = self.config
        events = {"clock_jump"} if self._jumped else set()
        state_fresh = self.state_fresh(mono)
        if not state_fresh:
            self.last_stamp = 0  # an estimator that restarted (stamps going back) is heard again
        joy_fresh = self.joy_fresh(mono)
        if not joy_fresh and self.joy_time is not None:
            self.decoder.forget_buttons()  # dead-man: a silent pad is a released pad
        action = self.action if joy_fresh else np.zeros(6)
        edges, self.edges = self.edges, set()
        if "arm" in edges:  # the pad's arm combination toggles
            ok, message = self.arm(not self.armed, mono)
            events.add(message if ok else "arm_refused")
        # Disarmed: the operator sees the controller as off (so arming
        # captures the pose bumplessly), and the wrench is zero.
        dt = self._ros_dt if not self._jumped and self._ros_dt <= MAX_DT else 0.0  # a jump is not elapsed time
        self._ros_dt, self._jumped = 0.0, False
        self.last_tick, self._tick_ros, self._tick_joy_fresh = mono, ros, joy_fresh
        operator, controller, refused = self._measured()
        res = self.operator.tick(
            operator if self.armed else cfg.operator_off, controller,
            self.state if state_fresh else None, action, edges, self.topic_setpoint, dt,
            self.feedforward(mono) if state_fresh else None,
        )
        tau = res.tau if self.armed else np.zeros(6)
        if not all_finite(tau.tolist()):  # the last line of defence: never command garbage thrust
            self.report("tau-bad", f"computed a non-finite wrench {tau}; publishing zero")
            tau = np.zeros(6)
        return LoopResult(tau, res, state_fresh, joy_fresh, events | res.events, refused, *self.command(tau))

    def command(self, tau) -> tuple:
        """(thrust, pwm, allocation) of ``tau`` on the configured thrusters,
        or (None, None, None) without them. The output stage allocated this
        wrench already (its anti-windup hears the saturation); the drive
        keeps that allocation, so it is not computed twice. A failure never
        leaves the ESCs on a stale command: zero thrust goes out instead."""
        drive = self.config.drive
        if drive is None:
            return None, None, None
        try:
            return drive.command_floats(tau)  # the T200 lookup refuses a non-finite thrust
        except Exception as exc:  # noqa: BLE001 - see above
            self.report("alloc-bad", f"allocation failed ({exc}); commanding zero thrust")
            return drive.command_floats(np.zeros(6))
