"""System identification: the profile parameters a log pins down, fitted by
output error over many short windows (multiple shooting).

The model is eq. 2.5 as the simulator flies it, in open water without
current. The log is cut into windows (``window_s``, 2 s by default); each
starts at its measured state and is predicted by the RK4 kernel under the
logged wrench, held between samples. Its residuals are the predicted minus
the measured position, attitude (the rotation vector of
conj(q_measured) q_predicted) and velocities, each over its measurement
noise (estimated from the log, :func:`noise_levels`). Starting every window
anew at a measured state keeps a long simulation's drift out of the fit;
the noise of that first state is projected out (:class:`_Problem`). All
windows, and every column of the finite-difference Jacobian, integrate as
one batch through :func:`uuvctl.sim.kernel.rk4_hold`;
``scipy.optimize.least_squares`` (trust-region reflective) minimises the
sum of squares within bounds that keep damping and added mass physical.

The parameters (SNAME names, :func:`candidates`): linear and quadratic
damping and added mass per DOF, the net weight W - B, the CG-CB offset
r_g - r_b (r_b stays the base's; with W - B they give the restoring
forces and the righting moments, eq. 2.9-2.10) and a thrust scale on the
logged wrench (one gain, or one per thruster on the logged thrusts). The
rigid-body mass and inertia stay the base profile's. With every added mass
free, an overall thrust gain cannot be told from M, D and g scaled
together: the fitted values are in the unit of force of the log.

Excitation (:func:`_screen`): a parameter is fitted when the data pin it,
that is when its posterior standard deviation, with every other parameter
estimated too within a prior of PRIOR_REL (30 %) of its scale, is at most
``max_rel_std`` (2 %) of its size (the larger of its value's magnitude and
its scale: its base value's magnitude, or a floor of its kind). The others
are held at the base's values and reported unexcited. The first round fits
every parameter the log informs at all (the base may be far from the
vehicle); each round's optimum is tested with the bar, and what fails it is
held for the next round. A thrust gain must meet the bar from the start.

Standard deviations: cov = s^2 (J^T J)^-1 of the fitted parameters at the
optimum, with s^2 = SSR / (N - p) the variance of the weighted residuals
(N - p: the residuals less the parameters and the windows' initial
states). Beside it, the deviation the held parameters pass on if they are
off by their prior (``Fit.std_held``).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core.teleop import DOF_NAMES
from uuvctl.model.vehicle import Vehicle
from uuvctl.sim import kernel
from uuvctl.sim.dynamics import NU, STATE_SIZE, Q, X

LINEAR = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")
QUADRATIC = ("X_|u|u", "Y_|v|v", "Z_|w|w", "K_|p|p", "M_|q|q", "N_|r|r")
ADDED = ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")
OFFSET = ("x_g-x_b", "y_g-y_b", "z_g-z_b")
THRUST_SCALES = ("single", "per-thruster", "none")
#: Residual channels: position (m), attitude (rad), linear (m/s) and angular (rad/s) velocity.
CHANNELS = {"position_m": slice(0, 3), "attitude_rad": slice(3, 6), "linear_velocity_m_s": slice(6, 9),
             "angular_velocity_rad_s": slice(9, 12)}
NOISE_FLOOR = 1e-4  # per channel, in its unit: a noise-free log is weighted as if this noisy
MAX_STEP = 0.0125  # s, the longest RK4 step of a prediction (the log's period is cut into as many)
GAP = 1.5  # a gap longer than this many sample periods splits the log
OFFSET_FLOOR = 0.01  # m, scale of a CG-CB offset component
THRUST_SCALE_SCALE = 0.1  # scale of a thrust gain: the T200 data hold it within about 10 %
DZ = 1e-4  # finite-difference step, in units of each parameter's scale
PRIOR_REL = 0.3  # a parameter held at the base's value may be off by this much of its scale (1 sigma)
INFORMED = 0.9  # a log informs a parameter when its posterior is at most this much of the prior
DIVERGED = 1e3  # noise units: the residual of a prediction that blew up, and the largest one counted
SCAN_NFEV = 8  # evaluations of each fit in the delay scan (fit_delay)
TIE = 1e4  # weight of the mean of per-thruster gains away from 1, per unit (residuals are in noise units)


class IdentifyError(ValueError):
    """A log that cannot be fitted: the message is one line naming the log and why."""


@dataclasses.dataclass(frozen=True)
class Record:
    """A log ready to fit: uniform samples ``t`` (K,), measured states ``s``
    (K, 13), the wrench ``tau`` (K, 6, body FRD) applied from t[k] to t[k+1]
    and, where known, the thrusts ``thrust`` (K, n, N); ``segment`` (K,)
    numbers the contiguous pieces (a window never spans two)."""

    t: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    thrust: np.ndarray | None
    segment: np.ndarray
    dt: float
    source: str = "log"

    @property
    def duration(self) -> float:
        """Seconds of usable data (the segments' lengths summed)."""
        return float(len(self.t) - len(np.unique(self.segment))) * self.dt


def make_record(t, s, tau, thrust=None, source: str = "log") -> Record:
    """Check a log and put it on a uniform time base.

    Rows with a non-finite value are dropped and split the log, as do gaps
    of more than GAP periods; an irregular piece is resampled at the median
    period (states interpolated, the quaternion normalised, the wrench and
    the thrusts held). Raises :class:`IdentifyError`."""
    t = np.asarray(t, dtype=float)
    s = np.asarray(s, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if t.ndim != 1 or s.shape != (len(t), STATE_SIZE) or tau.shape != (len(t), 6):
        raise IdentifyError(f"{source}: needs time (K), state (K x 13) and wrench (K x 6) of one length")
    if thrust is not None:
        thrust = np.asarray(thrust, dtype=float)
        if thrust.ndim != 2 or thrust.shape[0] != len(t):
            raise IdentifyError(f"{source}: the thrusts must be one row per sample")
    rows = np.isfinite(t) & np.all(np.isfinite(s), axis=1) & np.all(np.isfinite(tau), axis=1)
    if thrust is not None:
        rows &= np.all(np.isfinite(thrust), axis=1)
    rows &= np.linalg.norm(s[:, Q], axis=1) > 0.5  # a zero quaternion is no attitude
    if np.count_nonzero(rows) < 3:
        missing = "state" if not np.any(np.all(np.isfinite(s), axis=1)) else "wrench"
        raise IdentifyError(f"{source}: no rows with both a state and an applied wrench (the {missing} is missing)")
    idx = np.flatnonzero(rows)
    steps = np.diff(t[idx])
    if np.any(steps <= 0):
        raise IdentifyError(f"{source}: the time does not increase (row {idx[np.argmax(steps <= 0) + 1]})")
    dt = float(np.median(steps))
    # Pieces: runs of good rows without a dropped row or a gap between them.
    breaks = np.flatnonzero((np.diff(idx) > 1) | (steps > GAP * dt)) + 1
    out_t, out_s, out_tau, out_f, out_seg = [], [], [], [], []
    for n, piece in enumerate(np.split(idx, breaks)):
        if len(piece) < 2:
            continue
        tp = t[piece]
        if np.max(np.abs(np.diff(tp) - dt)) <= 0.01 * dt:
            grid, pick = tp, None
        else:
            grid = tp[0] + dt * np.arange(int(np.floor((tp[-1] - tp[0]) / dt + 1e-9)) + 1)
            pick = np.clip(np.searchsorted(tp, grid, side="right") - 1, 0, len(tp) - 1)
        out_t.append(grid)
        out_s.append(s[piece] if pick is None else _interpolate_states(tp, s[piece], grid))
        out_tau.append(tau[piece] if pick is None else tau[piece][pick])
        if thrust is not None:
            out_f.append(thrust[piece] if pick is None else thrust[piece][pick])
        out_seg.append(np.full(len(grid), n))
    if not out_t:
        raise IdentifyError(f"{source}: no two consecutive rows with a state and a wrench")
    states = np.concatenate(out_s)
    states[:, Q] = quat.normalize(states[:, Q])
    return Record(np.concatenate(out_t), states, np.concatenate(out_tau),
                  np.concatenate(out_f) if thrust is not None else None, np.concatenate(out_seg), dt, source)


def merge(records) -> Record:
    """Several logs as one record, each its own segments; their periods must agree within 1 %."""
    records = list(records)
    dt = records[0].dt
    for r in records[1:]:
        if abs(r.dt - dt) > 0.01 * dt:
            raise IdentifyError(f"{r.source}: sampled every {r.dt * 1e3:.1f} ms, {records[0].source} every "
                                f"{dt * 1e3:.1f} ms: identify needs one period")
    if len(records) == 1:
        return records[0]
    widths = {None if r.thrust is None else r.thrust.shape[1] for r in records}
    thrust = np.concatenate([r.thrust for r in records]) if len(widths) == 1 and None not in widths else None
    offset, segments = 0, []
    for r in records:
        segments.append(r.segment + offset)
        offset += int(r.segment.max()) + 1
    return Record(np.concatenate([r.t for r in records]), np.concatenate([r.s for r in records]),
                  np.concatenate([r.tau for r in records]), thrust, np.concatenate(segments), dt,
                  " + ".join(r.source for r in records))


def delayed(record: Record, delay: float, skip: int | None = None) -> Record:
    """``record`` with its wrench (and thrusts) applied ``delay`` seconds
    after the row that logged it: the dead time between a command and the
    thrust it makes (telemetry, the ROS hops, the autopilot's loop). Over
    each sample the delayed, held wrench averages to (1 - f) tau[k - m] +
    f tau[k - m - 1] with delay = (m + f) dt; the first m + 1 rows of each
    segment (``skip``, if more), whose wrench came before the log, are left out."""
    if not (isinstance(delay, (int, float)) and np.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay: must be a finite number of seconds >= 0, got {delay!r}")
    if delay == 0 and skip is None:
        return record  # no dead time: every row stays
    m, f = divmod(delay / record.dt, 1.0)
    m = int(m)
    skip = m + 1 if skip is None else max(int(skip), m + 1)
    keep, tau, thrust = [], [], []
    for seg in np.unique(record.segment):
        idx = np.flatnonzero(record.segment == seg)
        if len(idx) <= skip + 1:
            continue
        now, before = idx[skip:] - m, idx[skip:] - m - 1  # the rows whose wrench acts over each kept row
        keep.append(idx[skip:])
        tau.append((1 - f) * record.tau[now] + f * record.tau[before])
        if record.thrust is not None:
            thrust.append((1 - f) * record.thrust[now] + f * record.thrust[before])
    if not keep:
        raise IdentifyError(f"{record.source}: no segment is longer than the delay of {delay:g} s")
    rows = np.concatenate(keep)
    return Record(record.t[rows], record.s[rows], np.concatenate(tau),
                  np.concatenate(thrust) if record.thrust is not None else None, record.segment[rows], record.dt,
                  record.source)


def _interpolate_states(t, s, grid) -> np.ndarray:
    """States at ``grid``: linear in position and velocity, normalised linear
    in the quaternion (after aligning the signs of neighbours)."""
    q = s[:, Q].copy()
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    out = np.column_stack([np.interp(grid, t, s[:, i]) for i in range(STATE_SIZE)])
    out[:, Q] = quat.normalize(np.column_stack([np.interp(grid, t, q[:, i]) for i in range(4)]))
    return out


def noise_levels(record: Record) -> np.ndarray:
    """Measurement noise (1 sigma) of the 12 residual channels, from the
    log itself: the fourth difference x[k-2] - 4x[k-1] + 6x[k] - 4x[k+1] +
    x[k+2] removes any cubic trend, and of white noise it has the variance
    70 sigma^2; its median absolute deviation (1.4826 MAD = sigma of a
    Gaussian) ignores the few samples where the wrench jumped. The attitude
    uses the rotation vectors of the neighbours seen from each sample."""
    c = np.array([1.0, -4.0, 6.0, -4.0, 1.0])
    found = []
    for seg in np.unique(record.segment):
        s = record.s[record.segment == seg]
        if len(s) < 5:
            continue
        k = np.arange(2, len(s) - 2)
        lin = sum(c[j] * np.concatenate([s[k + j - 2, X], s[k + j - 2, NU]], axis=1) for j in range(5))
        att = sum(c[j] * quat.rotation_vector(quat.error(s[k, Q], s[k + j - 2, Q])) for j in range(5))
        found.append(np.column_stack([lin[:, :3], att, lin[:, 3:]]))
    if not found:
        return np.full(12, NOISE_FLOOR)
    d = np.concatenate(found)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return np.maximum(1.4826 * mad / np.sqrt(70.0), NOISE_FLOOR)


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One parameter the fit may free: its SNAME ``name``, the profile
    ``field`` it lands in and the ``index`` there (-1: a scalar), the base
    profile's value, its scale and its bounds (SI units)."""

    name: str
    field: str
    index: int
    base: float
    scale: float
    lower: float = -np.inf
    upper: float = np.inf

    @property
    def anchor(self) -> bool:
        """A thrust gain: the unit of force of everything else, taken as
        exact while the others are tested (see :func:`_screen`)."""
        return self.field == "thrust_scale"


def candidates(vehicle: Vehicle, thrust_scale: str = "single") -> tuple[Parameter, ...]:
    """The parameters of :mod:`uuvctl.sim.identify`'s model, at ``vehicle``'s
    values. Damping and added mass are <= 0 (SNAME signs); the CG-CB offset
    stays within half the radius of gyration, where M_RB is far from
    singular; a thrust gain within [0.2, 5]."""
    if thrust_scale not in THRUST_SCALES:
        raise ValueError(f"thrust_scale: one of {', '.join(THRUST_SCALES)}, got {thrust_scale!r}")
    out = []
    added = -np.diag(vehicle.M_A)
    for field, names, values in (("linear_damping", LINEAR, vehicle.D_lin),
                                 ("quadratic_damping", QUADRATIC, vehicle.D_quad),
                                 ("added_mass", ADDED, added)):
        for group in (range(3), range(3, 6)):  # a floor per kind: 5 % of the group's largest, or 1 (0.1) SI
            floor = 0.05 * float(np.max(np.abs(values[list(group)]))) or (1.0 if group[0] == 0 else 0.1)
            for i in group:
                b = float(values[i])
                out.append(Parameter(names[i], field, i, b, max(abs(b), floor), upper=max(0.0, b)))
    net = float(vehicle.W - vehicle.B)
    out.append(Parameter("W-B", "buoyancy", -1, net, max(abs(net), 0.01 * vehicle.W)))
    gyration = 0.5 * float(np.sqrt(np.min(np.linalg.eigvalsh(vehicle.I_b)) / vehicle.m))
    delta = vehicle.r_g - vehicle.r_b
    for i in range(3):
        out.append(Parameter(OFFSET[i], "center_of_gravity", i, float(delta[i]), max(abs(delta[i]), OFFSET_FLOOR),
                             -gyration, gyration))
    n = len(vehicle.thrusters)
    if n and thrust_scale == "single":
        out.append(Parameter("thrust_scale", "thrust_scale", -1, 1.0, THRUST_SCALE_SCALE, 0.2, 5.0))
    elif n and thrust_scale == "per-thruster":
        out += [Parameter(f"thrust_scale[{t.name}]", "thrust_scale", i, 1.0, THRUST_SCALE_SCALE, 0.2, 5.0)
                for i, t in enumerate(vehicle.thrusters)]
    return tuple(out)


def matches(param: Parameter, pattern: str) -> bool:
    """``--fix`` patterns: a parameter's name (``N_r``), its field
    (``added_mass``) or a DOF (``yaw``: its damping and added mass)."""
    if pattern in (param.name, param.field):
        return True
    return pattern in DOF_NAMES and param.field in ("linear_damping", "quadratic_damping", "added_mass") \
        and param.index == DOF_NAMES.index(pattern)


def apply(base: Vehicle, params, values) -> tuple[Vehicle, np.ndarray]:
    """The vehicle with ``values`` of ``params`` (the rest the base's), and
    the thrust gains (one per thruster, on the logged thrusts; ones if
    none). Rebuilt with dataclasses.replace, so M and M^-1 follow."""
    D_lin, D_quad, M_A = base.D_lin.copy(), base.D_quad.copy(), np.array(base.M_A)
    B, r_g = base.B, base.r_g.copy()
    gains = np.ones(max(len(base.thrusters), 1))
    for p, v in zip(params, values):
        if p.field == "linear_damping":
            D_lin[p.index] = v
        elif p.field == "quadratic_damping":
            D_quad[p.index] = v
        elif p.field == "added_mass":
            M_A[p.index, p.index] = -v
        elif p.field == "buoyancy":
            B = base.W - v
        elif p.field == "center_of_gravity":
            r_g[p.index] = base.r_b[p.index] + v
        elif p.index < 0:
            gains[:] = v
        else:
            gains[p.index] = v
    return dataclasses.replace(base, D_lin=D_lin, D_quad=D_quad, M_A=M_A, B=B, r_g=r_g), gains


def steps_per_sample(dt: float) -> int:
    """RK4 steps per log period: the fewest that keep a step <= MAX_STEP."""
    return max(1, int(np.ceil(dt / MAX_STEP - 1e-9)))


def predict(P, s0, tau, dt: float) -> np.ndarray:
    """Windows flown from their first states: ``P`` (B, 95) kernel
    parameters, ``s0`` ((B,) W, 13), ``tau`` (B or 1, W, L, 6) held per sample.
    Returns the states after each sample, (B, W, L, 13): one kernel call
    per sample for every window and parameter set."""
    P = np.asarray(P, dtype=float)
    n = steps_per_sample(dt)
    L = tau.shape[2]
    s = np.broadcast_to(s0, (P.shape[0],) + s0.shape[-2:]).copy()
    out = np.empty((P.shape[0],) + s0.shape[-2:-1] + (L, STATE_SIZE))
    for j in range(L):
        s = kernel.rk4_hold(s, tau[:, :, j], P[:, None, :], dt / n, n, None, None)
        out[:, :, j] = s
    return out


def residuals(pred, measured) -> np.ndarray:
    """Predicted minus measured, per channel (..., 12), unweighted."""
    return np.concatenate([pred[..., X] - measured[..., X],
                           quat.rotation_vector(quat.error(measured[..., Q], pred[..., Q])),
                           pred[..., NU] - measured[..., NU]], axis=-1)


@dataclasses.dataclass(frozen=True)
class Windows:
    """Windows of ``length`` samples starting at ``start`` (indices into the record)."""

    start: np.ndarray
    length: int

    def states(self, record: Record) -> np.ndarray:
        """(W, L, 13) the measured states after each sample of each window."""
        return record.s[self.start[:, None] + 1 + np.arange(self.length)]

    def taus(self, record: Record, gains: np.ndarray, T: np.ndarray | None) -> np.ndarray:
        """(B, W, L, 6) the wrench of each window for each row of thrust
        ``gains`` (B, n): the logged thrusts through the allocation matrix
        ``T`` (tau = T diag(gains) f) when the gains differ between
        thrusters, else the logged wrench times the one gain."""
        k = self.start[:, None] + np.arange(self.length)
        if record.thrust is not None and T is not None and np.any(gains != gains[:, :1]):
            return np.einsum("wln,bn,jn->bwlj", record.thrust[k], gains, T)
        return record.tau[k][None] * gains[:, :1, None, None]


def windows(record: Record, length_s: float, held_out: bool, block_s: float, every: int) -> Windows:
    """Non-overlapping windows of ``length_s``, each inside one contiguous
    segment and one block of ``block_s``; every ``every``-th block (the
    last of each ``every``) is held out: ``held_out`` picks those blocks,
    else the others."""
    L = max(1, int(round(length_s / record.dt)))
    block = np.arange(len(record.t)) // max(1, int(round(block_s / record.dt)))  # by sample: merged logs restart t
    out_block = (block % every) == every - 1 if every > 1 else np.zeros(len(block), dtype=bool)
    starts = []
    # A run: consecutive samples of one segment and one block.
    key = record.segment * 1_000_000 + block
    edges = np.flatnonzero(np.diff(key)) + 1
    for run in np.split(np.arange(len(record.t)), edges):
        if out_block[run[0]] != held_out:
            continue
        # The window's last sample may be the next run's first (its state ends the last hold).
        stop = run[-1] + (1 if run[-1] + 1 < len(record.t) and record.segment[run[-1] + 1] == record.segment[run[0]]
                          else 0)
        starts += list(range(run[0], stop - L + 1, L))
    return Windows(np.array(starts, dtype=int), L)


@dataclasses.dataclass
class Fit:
    """What :func:`fit` found. ``values`` are the fitted parameters (the base's
    where unexcited), ``std`` their standard deviations (NaN: not fitted),
    ``rel_std`` each one's posterior deviation in units of its scale when
    it was last tested (:func:`_screen`), ``fitted`` which were."""

    parameters: tuple[Parameter, ...]
    values: np.ndarray
    std: np.ndarray
    std_held: np.ndarray  # the part of the uncertainty the held parameters pass on (see _deviations)
    rel_std: np.ndarray
    fitted: np.ndarray
    noise: np.ndarray  # 12 channels
    vehicle: Vehicle  # the base with the fitted values (thrust gains aside)
    gains: np.ndarray  # thrust gains on the logged thrusts
    stats: dict
    holdout: dict
    traces: dict


class _Problem:
    """The weighted residuals of the training windows as a function of the
    free parameters' scaled offsets z (theta = start + scale z), with the
    finite-difference Jacobian computed in the same batch.

    Each window's initial state is unknown too: the measured one plus a
    small offset d_w (12: position, rotation vector, velocities). At the
    noise's size the residuals depend on d_w linearly, so d_w is projected
    out (variable projection, linearised): with Q_w an orthonormal basis of
    window w's sensitivities to d_w (its residual at the first sample is d_w
    itself), the fit minimises |(I - Q_w Q_w^T) r_w|^2. Q_w is computed at
    the start values and held (:meth:`basis`; :func:`fit` recomputes it
    between rounds), so that the residuals and their Jacobian are those of
    one function. Without this the noise of each window's first state
    biases the damping (errors in variables)."""

    def __init__(self, record, base, params, start_values, free, win, weight):
        self.record, self.base, self.params = record, base, params
        self.start_values, self.free, self.win, self.weight = np.array(start_values), list(free), win, weight
        self.s0 = record.s[win.start]
        self.measured = np.concatenate([self.s0[:, None], win.states(record)], axis=1)  # samples 0..L
        self.scale = np.array([params[i].scale for i in self.free])
        self.T = np.array(base.T) if base.thrusters else None
        # Gains per thruster: their mean is the unit of force (as one gain is),
        # held at 1 by a stiff residual; the fit finds them relative to each other.
        self.tie = [i for i, p in enumerate(params) if p.anchor and p.index >= 0]
        self.tie_row = np.array([self.scale[j] / len(self.tie) if i in self.tie else 0.0
                                 for j, i in enumerate(self.free)])
        self.evaluations = 0
        self._last = None
        self.Q = self.basis()

    def theta(self, z) -> np.ndarray:
        values = self.start_values.copy()
        values[self.free] = self.start_values[self.free] + self.scale * z
        return values

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([self.params[i].lower for i in self.free])
        hi = np.array([self.params[i].upper for i in self.free])
        x0 = self.start_values[self.free]
        return (lo - x0) / self.scale, (hi - x0) / self.scale

    def _batch(self, thetas, s0=None) -> np.ndarray:
        """Weighted residuals (B, W, (L + 1) 12) for rows of full parameter
        values, from the initial states ``s0`` ((B,) W, 13; the measured ones)."""
        P, gains = [], []
        for values in thetas:
            vehicle, g = apply(self.base, self.params, values)
            P.append(kernel.params(vehicle))
            gains.append(g)
        s0 = self.s0 if s0 is None else s0
        taus = self.win.taus(self.record, np.array(gains), self.T)
        pred = predict(np.array(P), s0, taus, self.record.dt)
        first = np.broadcast_to(s0, (len(thetas),) + self.s0.shape)[:, :, None]  # sample 0: the initial state
        r = residuals(np.concatenate([first, pred], axis=2), self.measured[None]) * self.weight
        self.evaluations += len(thetas)
        r = r.reshape(len(thetas), r.shape[1], -1)
        # A diverged window (a trial value that makes the model blow up): a
        # large residual, neither NaN nor one that overflows the normal matrix.
        return np.clip(np.nan_to_num(r, nan=DIVERGED, posinf=DIVERGED, neginf=-DIVERGED), -DIVERGED, DIVERGED)

    def basis(self) -> np.ndarray:
        """Q (W, M, 12): per window, an orthonormal basis of the residuals'
        sensitivities to its initial state, at the start values (finite
        differences of 1 % of the noise, in noise units)."""
        theta = self.start_values
        r0 = self._batch([theta])[0]
        d0 = 0.01 / self.weight
        shifted = np.repeat(self.s0[None], 12, axis=0)
        for c in range(12):
            if 3 <= c < 6:  # a rotation about body axis c - 3
                axis = np.zeros(3)
                axis[c - 3] = 1.0
                shifted[c, :, Q] = quat.multiply(self.s0[:, Q], quat.from_axis_angle(axis, d0[c]))
            else:
                shifted[c, :, c if c < 3 else c + 1] += d0[c]
        return _orthonormal(np.moveaxis((self._batch([theta] * 12, shifted) - r0) / 0.01, 0, -1))

    def _project(self, r) -> np.ndarray:
        """(I - Q Q^T) r per window, for r (B, W, M)."""
        return r - np.einsum("wmc,bwc->bwm", self.Q, np.einsum("wmc,bwm->bwc", self.Q, r))

    def point(self, z) -> dict:
        """At offsets ``z``: the projected residuals ``r`` (N), their
        Jacobian's normal matrix ``G`` = J^T J, and what least_squares is
        given (see below)."""
        key = np.asarray(z, dtype=float).tobytes()
        if self._last is not None and self._last["key"] == key:
            return self._last
        z = np.asarray(z, dtype=float)
        _, hi = self.bounds()
        thetas, signs = [self.theta(z)], []
        for j in range(len(self.free)):
            sign = -1.0 if z[j] + DZ > hi[j] else 1.0  # step into the bounds
            dz = z.copy()
            dz[j] += sign * DZ
            thetas.append(self.theta(dz))
            signs.append(sign)
        R = self._project(self._batch(thetas)).reshape(len(thetas), -1)
        r = R[0]
        J = ((R[1:] - r) / np.array(signs).reshape(-1, 1) / DZ).T if signs else np.zeros((r.size, 0))
        A = np.column_stack([J, r])
        N = A.T @ A  # [J r]^T [J r]: one product for J^T J, J^T r and r^T r
        G, b, c = N[:-1, :-1], N[:-1, -1], float(N[-1, -1])
        if self.tie:
            rt = TIE * (float(np.mean(thetas[0][self.tie])) - 1.0)
            jt = TIE * self.tie_row
            G, b, c = G + np.outer(jt, jt), b + jt * rt, c + rt * rt
        # least_squares is given the residuals in J's column space and the
        # norm of the rest: its cost and its local model |r + J dz|^2 stay
        # the same, and it never factors the tall J. With G = L L^T:
        # [L^-1 J^T r; |rest|] and [L^T; 0].
        n = G.shape[0]
        L = np.linalg.cholesky(G + np.eye(n) * 1e-12 * max(np.trace(G), 1e-300)) if n else np.zeros((0, 0))
        rho = np.linalg.solve(L, b) if n else np.zeros(0)
        rest = np.sqrt(max(c - float(rho @ rho), 0.0))
        self._last = {"key": key, "r": r, "G": G, "f": np.append(rho, rest), "jac": np.vstack([L.T, np.zeros((1, n))])}
        return self._last

    def fun(self, z) -> np.ndarray:
        return self.point(z)["f"]

    def jac(self, z) -> np.ndarray:
        return self.point(z)["jac"]

    @property
    def dof(self) -> int:
        """Residuals less the unknowns: free parameters and 12 per window."""
        W, M = self.Q.shape[:2]
        return W * M - len(self.free) - 12 * W


def _orthonormal(A: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the columns of each A (W, M, c), by the
    Cholesky factor of A^T A: small batched LAPACK calls, where numpy's
    batched QR of tall matrices is slow."""
    G = np.einsum("wmc,wmd->wcd", A, A)
    G += np.eye(G.shape[-1]) * (1e-12 * np.trace(G, axis1=1, axis2=2)[:, None, None] + 1e-300)
    Linv = np.linalg.inv(np.linalg.cholesky(G))
    return np.einsum("wmc,wdc->wmd", A, Linv)


def _deviations(G: np.ndarray, free: list, held: list, s2: float, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative deviations of the ``free`` parameters (indices into the
    normal matrix G of every parameter's scaled column) when the ``held``
    ones stay at the base: the statistical one, sqrt(diag(s^2 G_ff^-1)),
    and the one the held parameters pass on, sqrt(diag(A S A^T)) with A =
    G_ff^-1 G_fh (how a held parameter's error moves the fitted ones) and S
    their prior variances (``prior``, in units of the scales, squared)."""
    if not free:
        return np.zeros(0), np.zeros(0)
    inv = np.linalg.inv(G[np.ix_(free, free)])
    passed = np.zeros(len(free))
    if held:
        A = inv @ G[np.ix_(free, held)]
        passed = (A ** 2) @ (prior[held] ** 2)
    return np.sqrt(s2 * np.diag(inv)), np.sqrt(passed)


def _screen(G: np.ndarray, free: list, s2: float, params, values, bar: float, rel_std: np.ndarray,
            gain_bar: float | None = None) -> list:
    """The free parameters the data pin: those whose posterior deviation,
    with every other free parameter estimated too within its prior (PRIOR_REL
    of its scale, 1 sigma), is at most ``bar`` of the larger of their scale
    and their value's magnitude. The posterior of the scaled parameters is
    (G / s^2 + I / PRIOR_REL^2)^-1. While the others are tested the thrust
    gains are exact (each is degenerate with the added masses and the
    damping: the unit of force); a gain is tested with everything free.
    Writes each one's relative deviation into rel_std. A thrust gain must
    meet ``gain_bar`` (default ``bar``) from the start: fitted beside every
    added mass it is all but degenerate, and would drag them along."""
    def posterior(cols):
        H = G[np.ix_(cols, cols)] / s2 + np.eye(len(cols)) / PRIOR_REL ** 2
        return np.sqrt(np.diag(np.linalg.inv(H)))

    scale = np.array([p.scale for p in params])
    size = np.maximum(scale, np.abs(values))  # a value far from a small base is judged by its own size
    plain = [i for i in free if not params[i].anchor]
    if plain:
        rel_std[plain] = posterior(plain) * scale[plain] / size[plain]
    gains = [i for i in free if params[i].anchor]
    if gains:  # a gain is near 1 by nature: judged by its scale alone, and by gain_bar (default: bar)
        rel_std[gains] = posterior(free)[[free.index(i) for i in gains]]
    gain_bar = bar if gain_bar is None else gain_bar
    return [i for i in free if rel_std[i] <= (gain_bar if params[i].anchor else bar)]


def fit(record: Record, base: Vehicle, params=None, fix=(), window_s: float = 2.0, holdout_window_s: float = 5.0,
        block_s: float = 10.0, holdout_every: int = 5, max_rel_std: float = 0.02, max_nfev: int = 40,
        thrust_scale: str = "single") -> Fit:
    """Fit ``base``'s parameters to ``record``; see the module's docstring.

    ``fix`` names parameters, fields or DOFs held at the base (:func:`matches`).
    Every ``holdout_every``-th block of ``block_s`` is held out of the fit
    and predicted over ``holdout_window_s`` windows, with the base profile
    and with the fit, for ``holdout``. Raises :class:`IdentifyError` for a
    log too short, and ValueError for a bad option."""
    from scipy.optimize import least_squares

    started = time.perf_counter()
    if not (window_s > 0 and holdout_window_s > 0 and block_s >= window_s and holdout_every >= 2):
        raise ValueError("windows: need window_s > 0, block_s >= window_s, holdout_every >= 2")
    if not 0 < max_rel_std < 1:
        raise ValueError(f"max_rel_std: must be in (0, 1), got {max_rel_std}")
    params = tuple(params if params is not None else candidates(base, thrust_scale))
    if any(p.field == "thrust_scale" and p.index >= 0 for p in params) and record.thrust is None:
        raise IdentifyError(f"{record.source}: a thrust scale per thruster needs the logged thrusts "
                            "(columns t1..tn); use one gain instead")
    if record.thrust is not None and record.thrust.shape[1] != len(base.thrusters):
        raise IdentifyError(f"{record.source}: the log has {record.thrust.shape[1]} thrusts, the profile "
                            f"{base.name!r} {len(base.thrusters)} thrusters")
    train = windows(record, window_s, False, block_s, holdout_every)
    check = windows(record, holdout_window_s, True, block_s, holdout_every)
    need = 10
    if len(train.start) < need or len(check.start) < 1:
        least = max(holdout_every * block_s, need * window_s * holdout_every / (holdout_every - 1))
        raise IdentifyError(
            f"{record.source}: {record.duration:.1f} s of usable data is too short: the fit needs at least {need} "
            f"windows of {window_s:g} s and one held-out window of {holdout_window_s:g} s (every "
            f"{holdout_every}th block of {block_s:g} s is held out); log at least {least:.0f} s")
    noise = noise_levels(record)
    weight = 1.0 / noise
    base_values = np.array([p.base for p in params])
    free = [i for i, p in enumerate(params) if not any(matches(p, f) for f in fix)]
    rel_std = np.full(len(params), np.nan)

    def sensitivities(values):
        """Every free parameter's column at ``values`` (G indexed as params),
        the weighted residuals there."""
        problem = _Problem(record, base, params, values, free, train, weight)
        at = dict(problem.point(np.zeros(len(free))))
        G = np.zeros((len(params), len(params)))
        G[np.ix_(free, free)] = at["G"]
        at["G"] = G
        return at, problem.evaluations

    at, nfev = sensitivities(base_values)
    cost_base = float(np.mean(at["r"] ** 2))
    # First fit everything the log informs at all (the posterior at least
    # INFORMED of the prior): the base may be far from the vehicle, and its
    # sensitivities with it. At the optimum the bar is max_rel_std.
    keep = _screen(at["G"], free, 1.0, params, base_values, INFORMED * PRIOR_REL, rel_std, max_rel_std)
    # The prior deviation a held parameter passes on to the fitted ones; the
    # thrust gains are the unit of force, and --fix says a value is known.
    prior = np.array([0.0 if (p.anchor or i not in free) else PRIOR_REL for i, p in enumerate(params)])
    values, rounds = base_values.copy(), 0
    # Rounds: fit, then test the excitation again at the optimum and fit
    # again from there (with the initial-state basis at the new values),
    # until no parameter is dropped and none moved by a fifth of its sigma.
    while True:
        rounds += 1
        problem = _Problem(record, base, params, values, keep, train, weight)
        z = np.zeros(len(keep))
        if keep:
            lo, hi = problem.bounds()
            z = least_squares(problem.fun, np.clip(z, lo, hi), jac=problem.jac, bounds=(lo, hi), method="trf",
                              x_scale=1.0, max_nfev=max_nfev, ftol=1e-8, xtol=1e-8, gtol=1e-10).x
        values = problem.theta(z)
        at, n = sensitivities(values)
        nfev += problem.evaluations + n
        s2 = float(at["r"] @ at["r"]) / max(1, problem.dof)
        held = [i for i in free if i not in keep]
        stat, _ = _deviations(at["G"], keep, held, s2, prior)
        kept = [i for i in _screen(at["G"], free, s2, params, values, max_rel_std, rel_std) if i in keep]
        if (kept == keep and np.all(np.abs(z) < 0.2 * stat)) or rounds >= 4:
            break
        dropped = [i for i in keep if i not in kept]
        values[dropped] = base_values[dropped]
        keep = kept
    fitted = np.zeros(len(params), dtype=bool)
    fitted[keep] = True
    std, std_held = np.full(len(params), np.nan), np.full(len(params), np.nan)
    stat, passed = _deviations(at["G"], keep, [i for i in free if i not in keep], s2, prior)
    scales = np.array([p.scale for p in params])
    std[keep], std_held[keep] = stat * scales[keep], passed * scales[keep]
    r = at["r"]
    vehicle, gains = apply(base, params, values)
    stats = {"windows": int(len(train.start)), "window_s": window_s, "samples": int(r.size // 12),
             "period_s": record.dt, "residual_rms_base": float(np.sqrt(cost_base)),
             "residual_rms_fit": float(np.sqrt(np.mean(r ** 2))), "residual_variance": s2,
             "evaluations": int(nfev), "rounds": rounds, "fit_time_s": time.perf_counter() - started}
    holdout, traces = _holdout(record, check, base, params, base_values, values)
    return Fit(params, values, std, std_held, rel_std, fitted, noise, vehicle, gains, stats, holdout, traces)


def fit_delay(record: Record, base: Vehicle, max_delay: float, params=None, fix=(), **options) -> tuple[Fit, dict]:
    """:func:`fit` with the wrench's dead time found too: the delay in
    [0, ``max_delay``] whose fit leaves the smallest residual. A grid of
    whole sample periods is scanned with short fits (SCAN_NFEV evaluations:
    far from the dead time a fit only wanders, and the ranking holds); about
    the best, the full fit at it and half a period either side, and at the
    vertex of the parabola through those three. Every candidate is fitted on
    the same rows (those the longest delay leaves). Returns the best full
    fit and ``{"delay_s", "scan": [[delay, residual RMS], ...], "tried":
    [[delay, residual RMS], ...]}``, the scan's and the full fits'."""
    if not (isinstance(max_delay, (int, float)) and np.isfinite(max_delay) and 0 <= max_delay <= 1.0):
        raise ValueError(f"max_delay: must be within 0..1 s, got {max_delay!r}")
    skip = int(max_delay / record.dt) + 1
    scan: dict[float, float] = {}
    tried: dict[float, tuple[float, Fit]] = {}

    def clip(d: float) -> float:
        return float(round(min(max(d, 0.0), max_delay), 9))

    def attempt(d: float) -> float:
        d = clip(d)
        if d not in tried:
            result = fit(delayed(record, d, skip), base, params, fix, **options)
            tried[d] = (result.stats["residual_rms_fit"], result)
        return tried[d][0]

    short = {**options, "max_nfev": min(SCAN_NFEV, options.get("max_nfev", SCAN_NFEV))}
    for d in np.arange(0.0, max_delay + 1e-9, record.dt):
        d = clip(d)
        scan[d] = fit(delayed(record, d, skip), base, params, fix, **short).stats["residual_rms_fit"]
    d1, h = min(scan, key=scan.get), record.dt / 2
    c0, c1, c2 = attempt(d1 - h), attempt(d1), attempt(d1 + h)
    if h <= d1 <= max_delay - h and c0 - 2 * c1 + c2 > 0 and c1 <= min(c0, c2):
        attempt(d1 + 0.5 * h * (c0 - c2) / (c0 - 2 * c1 + c2))  # the vertex, within d1 +- h/2
    best = min(tried, key=lambda d: tried[d][0])
    return tried[best][1], {"delay_s": best, "scan": [[d, scan[d]] for d in sorted(scan)],
                            "tried": [[d, tried[d][0]] for d in sorted(tried)]}


def _holdout(record, win, base, params, base_values, values) -> tuple[dict, dict]:
    """RMS prediction error per channel group on the held-out windows, with
    the base profile and with the fit, and the first held-out block's
    traces (measured, base, fit)."""
    P, gains = [], []
    for v in (base_values, values):
        vehicle, g = apply(base, params, v)
        P.append(kernel.params(vehicle))
        gains.append(g)
    T = np.array(base.T) if base.thrusters else None
    pred = predict(np.array(P), record.s[win.start], win.taus(record, np.array(gains), T), record.dt)
    measured = win.states(record)
    err = residuals(pred, measured[None])
    out = {"windows": int(len(win.start)), "window_s": win.length * record.dt}
    for name, sl in CHANNELS.items():
        rms = np.sqrt(np.mean(np.sum(err[..., sl] ** 2, axis=-1), axis=(1, 2)))
        out[name] = {"base": float(rms[0]), "fit": float(rms[1])}
    first = win.start < win.start[0] + 3 * win.length  # the first few windows, for the figure
    k = win.start[first][:, None] + 1 + np.arange(win.length)
    traces = {"t": record.t[k].ravel(), "measured": measured[first].reshape(-1, STATE_SIZE),
              "base": pred[0][first].reshape(-1, STATE_SIZE), "fit": pred[1][first].reshape(-1, STATE_SIZE),
              "window_starts": record.t[win.start[first]]}
    return out, traces


def fitted_profile(data: dict, base: Vehicle, result: Fit) -> dict:
    """The base profile's mapping with the fitted values (6 significant
    digits) and their ``std_dev`` (3; null where not fitted), in the base's
    order: damping and the added-mass diagonal per DOF, the buoyancy (the
    weight stays), the centre of gravity (r_b stays), the thrust scale (the
    base's times the fitted gain)."""
    values = {p.name: v for p, v in zip(result.parameters, result.values)}
    std = {p.name: (s if f else None) for p, s, f in zip(result.parameters, result.std, result.fitted)}
    new, dev = {}, {}
    for field, names, base_vals in (("linear_damping", LINEAR, base.D_lin),
                                    ("quadratic_damping", QUADRATIC, base.D_quad)):
        new[field] = [_sig(values.get(n, b), 6) for n, b in zip(names, base_vals)]
        dev[field] = [_sd(std.get(n)) for n in names]
    added = [_sig(values.get(n, b), 6) for n, b in zip(ADDED, -np.diag(base.M_A))]
    matrix = np.asarray(data.get("added_mass"), dtype=float)
    if matrix.shape == (6, 6):
        matrix = matrix.copy()
        matrix[np.diag_indices(6)] = added
        added = matrix.tolist()
    new["added_mass"] = added
    dev["added_mass"] = [_sd(std.get(n)) for n in ADDED]
    new["weight"] = float(base.W)  # given as gravity * mass, it may also have served the buoyancy's volume
    new["buoyancy"] = _sig(base.W - values.get("W-B", base.W - base.B), 7)
    dev["buoyancy"] = _sd(std.get("W-B"))
    new["center_of_gravity"] = [_sig(base.r_b[i] + values.get(OFFSET[i], base.r_g[i] - base.r_b[i]), 6)
                                for i in range(3)]
    dev["center_of_gravity"] = [_sd(std.get(n)) for n in OFFSET]
    if base.thrusters:
        scales = base.thrust_scale * result.gains[: len(base.thrusters)]
        gains = [p for p in result.parameters if p.field == "thrust_scale"]
        if any(p.index >= 0 for p in gains):
            dev["thrust_scale"] = [None if std.get(p.name) is None else _sd(base.thrust_scale[p.index] * std[p.name])
                                   for p in gains]
        elif gains and std.get(gains[0].name) is not None:
            sd = base.thrust_scale * std[gains[0].name]
            dev["thrust_scale"] = _sd(sd[0]) if np.all(sd == sd[0]) else [_sd(x) for x in sd]
        if np.any(scales != 1.0) or "thrust_scale" in dev:
            new["thrust_scale"] = _sig(scales[0], 6) if np.all(scales == scales[0]) else [_sig(x, 6) for x in scales]
    out = {}
    for key, value in data.items():  # the base's fields in its order, the fitted ones in their place
        if key in ("displaced_volume", "fluid_density", "thrust_scale", "std_dev", "weight"):
            continue
        if key == "gravity":
            continue  # the weight is given in N below
        if key == "mass":
            out[key] = value
            out["weight"], out["buoyancy"] = new.pop("weight"), new.pop("buoyancy")
            continue
        if key == "buoyancy":
            continue
        out[key] = new.pop(key, value)
    out.update(new)  # fields the base left out (e.g. thrust_scale)
    out["std_dev"] = dev
    return out


def _sig(value, digits: int) -> float:
    """A float to ``digits`` significant digits, for a readable profile."""
    return float(f"{float(value):.{digits}g}")


def _sd(value):
    return None if value is None else _sig(value, 3)
