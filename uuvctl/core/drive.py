"""From the controller's wrench to thruster commands: what a vehicle's ESCs get.

    tau --(allocation, Allocator)--> f (N per thruster) --(T200 inverse at the battery voltage)--> PWM (us)

:class:`Drive` is this chain for one vehicle profile, with its battery
voltage, allocation mode and failed thrusters. The controller node and the
simulator's thruster flights use it, so both command the thrusters alike.
Thrusters are numbered from 1 in the profile's (motor) order, as ArduSub does.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from uuvctl.core.allocation import AXES, Allocation, Allocator
from uuvctl.model.thruster_model import t200, thrust_to_command
from uuvctl.model.vehicle import Vehicle


@dataclasses.dataclass(frozen=True)
class Command:
    """One allocation: thrust f (N, along each thruster's direction), the ESC
    PWM (us), the wrench those thrusts give (``achieved``, body FRD) and
    whether the wrench asked for was out of reach (``saturated``)."""

    f: np.ndarray
    pwm: np.ndarray
    achieved: np.ndarray
    saturated: bool


def check_failed(failed, n: int) -> tuple[int, ...]:
    """Failed thrusters as sorted motor numbers 1..n; raises ValueError."""
    out = []
    for k in failed:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= int(k) <= n:
            raise ValueError(f"thruster numbers are 1 to {n}, got {k!r}")
        out.append(int(k))
    if len(set(out)) != len(out):
        raise ValueError(f"a thruster is listed twice: {list(failed)!r}")
    if len(out) >= n:
        raise ValueError("every thruster failed: nothing left to allocate on")
    return tuple(sorted(out))


#: N: a smaller thrust is the allocator's rounding noise (1e-15 N), not a
#: command: the T200 inverse would jump it over the dead band to its edge.
ZERO_THRUST = 1e-6


class Drive:
    """The thruster chain of ``vehicle`` (a profile with thrusters).

    ``voltage`` sets the T200 curve for the PWM and for the limits the
    profile takes from the curve; ``failed`` are motor numbers (1-based) the
    allocator leaves at zero thrust and whose ESCs get neutral.
    """

    def __init__(self, vehicle: Vehicle, voltage: float | None = None, mode: str = "direction",
                 failed=()):
        if not vehicle.thrusters:
            raise ValueError(f"vehicle {vehicle.name!r} has no thrusters in its profile")
        self.vehicle = vehicle
        self.n = len(vehicle.thrusters)
        self.voltage = float(vehicle.thruster_voltage if voltage is None else voltage)
        self.mode = mode
        self.failed = check_failed(failed, self.n)
        self.working = np.ones(self.n, dtype=bool)
        self.working[[k - 1 for k in self.failed]] = False
        self.reversed = np.array([t.reversed for t in vehicle.thrusters])
        # A thruster with thrust_scale k gives k times the curve's thrust: it
        # is sent the curve's PWM for f / k.
        self.scale = vehicle.thrust_scale
        # The same as lists of floats, for command_floats.
        self._signs = [(-1.0 if t.reversed else 1.0) / t.scale for t in vehicle.thrusters]
        self._working = self.working.tolist()
        self.allocator = Allocator.from_vehicle(vehicle, self.voltage, mode, [k - 1 for k in self.failed])
        self.f_min, self.f_max = self.allocator.f_min, self.allocator.f_max  # N, at this voltage
        self.model = t200()
        self.model.thrust_to_pwm(0.0, self.voltage)  # a voltage outside the curve's data fails here
        self._last = None  # (the bytes of tau, Allocation) of the last allocation
        # Compile (or load) the allocator's solvers now, not on the first
        # tick that needs them: a wrench out of reach takes the LP path.
        self.allocator.allocate(np.zeros(6))
        self.allocator.allocate(np.full(6, 1e6))

    def allocate(self, tau):
        """The allocation of one wrench (thrust, achieved wrench, saturation).
        The last one is kept: the controller's anti-windup and the node (or
        the simulated ESCs) ask for the same wrench in one tick, and get one
        allocation."""
        tau = np.array(tau, dtype=float)
        key = tau.tobytes()  # the same bits, the same allocation (cheaper than np.array_equal)
        if self._last is None or key != self._last[0]:
            a = self.allocator.allocate(tau)
            a.f.setflags(write=False)  # shared by the callers of one tick (and the Command's f): read-only
            a.achieved.setflags(write=False)
            self._last = (key, a)
        return self._last[1]

    def command(self, tau) -> Command:
        """Allocate one wrench and turn the thrusts into PWM."""
        f, pwm, a = self.command_floats(tau)
        return Command(np.array(f), np.array(pwm), a.achieved, bool(a.saturated))

    def command_floats(self, tau) -> tuple[list[float], list[float], Allocation]:
        """:meth:`command` as lists of floats (the thrusts sent, N, and the
        PWM, us) and the allocation: what the controller node sends on every
        tick, in plain Python (for 8 values numpy's per-call cost, with cold
        caches, was most of the time)."""
        a = self.allocate(tau)
        # As _sent: zero for a failed thruster and for rounding noise.
        f = [x if w and not abs(x) < ZERO_THRUST else 0.0 for x, w in zip(a.f.tolist(), self._working)]
        pwm = self.model.thrust_to_pwm_floats([s * x for s, x in zip(self._signs, f)], self.voltage)
        return f, pwm, a

    def allocate_many(self, taus) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f k x n, achieved k x 6, saturated k) for k wrenches (k x 6)."""
        return self.allocator.allocate_many(taus)

    def command_many(self, taus) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(f, pwm, achieved, saturated) for k wrenches (k x 6): :meth:`command`
        on each, in the allocator's compiled batch loop."""
        f, achieved, saturated = self.allocate_many(taus)
        f = self._sent(f)
        return f, thrust_to_command(self.model, f / self.scale, self.voltage, self.reversed), achieved, saturated

    def _sent(self, f) -> np.ndarray:
        """The thrusts (k x n) the ESCs are sent: zero, so neutral, for a
        failed thruster and for the allocator's rounding noise (not a
        command); a NaN stays, for the T200 lookup to refuse."""
        return np.where(self.working & ~(np.abs(f) < ZERO_THRUST), f, 0.0)

    @functools.cached_property
    def max_wrench(self) -> dict:
        """Per-axis attainable [min, max] (N, N m, body FRD) with the failed
        thrusters left out."""
        return _axes(self.allocator.max_wrench())

    @functools.cached_property
    def max_wrench_intact(self) -> dict:
        """The same with every thruster working (the authority a failure cost)."""
        return self.max_wrench if not self.failed else _axes(self.allocator.with_failed(()).max_wrench())


def _axes(bounds) -> dict:
    """{"X": [min, max], ...} from the allocator's per-axis maxima (6 x 2)."""
    return {axis: [float(lo), float(hi)] for axis, (lo, hi) in zip(AXES, np.asarray(bounds, dtype=float))}
