"""Thrust allocation: per-thruster thrust f for a body wrench tau, tau = T f.

The method (exact, no per-thruster clipping, never a zero output):

1. ``f = T^+ tau`` (minimum-norm, precomputed pseudo-inverse). If it lies
   within the bounds it is the answer: exact and of least 2-norm.
2. Otherwise every solution is ``f = lambda T^+ tau + N z`` with N an
   orthonormal basis of the null space of T (n - 6 dimensions, 2 for the
   BlueROV2 Heavy). A small linear programme in (lambda, z) finds the largest
   ``lambda <= 1`` whose wrench ``lambda tau`` fits in the bounds (the
   direction-keeping scaling of direct allocation, Durham 1993): lambda = 1
   means tau is attainable.
3. With lambda fixed, a primal active-set QP (Nocedal & Wright, alg. 16.3)
   picks the z of least ``|f|^2 = lambda^2 |T^+ tau|^2 + |z|^2``.

The LP is a dense simplex on the dictionary with Bland's rule: lambda and z
are free variables that enter first, the slacks of ``f_min <= f <= f_max``
and ``0 <= lambda <= 1`` are the basis at the start (f = 0 is strictly
feasible because f_min < 0 < f_max). Both solvers are compiled (numba) and
sized by the geometry, so one call costs microseconds (bench_allocation.py).

A wrench the thrusters cannot reach at all (failures that cost rank: with
the BlueROV2 Heavy's verticals failed, each remaining column has
K = -h Y and M = h X, h their common lever arm in z) is first projected:
T^+ tau is the least-squares solution, so step 2 keeps the direction of
tau's projection onto the range of T, P tau, and ``tau - T f`` is the
part that cannot be given (:meth:`Allocator.residual`). The lost
directions (``lost_directions``, an orthonormal basis of what T cannot
give) are the left singular vectors beyond its rank.

A huge tau (a component beyond ``reach``, a thousand times what the
thrusters could ever give) is scaled down before it is solved, per
priority group, by its largest component (no overflow): that
group is out of reach either way, so only its direction matters, and the
simplex then works on numbers of the thrusters' size (at 1e16 N its
direction error was 94 degrees).

Priority mode splits tau into groups, attitude (K, M), then Z, then (X, Y, N),
and solves the LP once per group in that order: each group's multiple is
maximised with the earlier groups' multiples held, so attitude is kept first
and each group keeps its own direction. Failed thrusters are removed from T;
the allocator re-solves on the rest.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

AXES = ("X", "Y", "Z", "K", "M", "N")
MODES = ("direction", "priority")
# Priority groups of tau's components, highest first.
PRIORITY = ((3, 4), (2,), (0, 1, 5))
_EXACT = 1e-9  # relative wrench error below which tau counts as delivered


class Allocation(NamedTuple):
    """Result of one allocation: thrust per thruster (N, zero for failed
    ones), the wrench they deliver (T f) and whether it falls short of tau."""

    f: np.ndarray
    achieved: np.ndarray
    saturated: bool


class Allocator:
    """Allocate wrenches to thrusters within ``f_min <= f <= f_max``.

    ``T`` is the 6 x n allocation matrix (``Vehicle.T``); ``failed`` lists
    0-based thruster indices (column numbers). Everything that depends only
    on T, the bounds and the failures is computed here, once.
    """

    def __init__(self, T, f_min, f_max, mode: str = "direction", failed: Sequence[int] = ()):
        T = np.array(T, dtype=float)
        if T.ndim != 2 or T.shape[0] != 6 or T.shape[1] < 1:
            raise ValueError(f"T must be 6 x n with n >= 1, got shape {T.shape}")
        n = T.shape[1]
        f_min = _vector(f_min, n, "f_min")
        f_max = _vector(f_max, n, "f_max")
        if not np.all(np.isfinite(T)):
            raise ValueError("T must be finite")
        if not (np.all(f_min < 0) and np.all(f_max > 0)):
            raise ValueError("thrust limits must be f_min < 0 < f_max for every thruster")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        failed = _failed(failed, n)
        self.T, self.f_min, self.f_max, self.mode, self.failed = T, f_min, f_max, mode, failed
        self.n = n
        alive = np.setdiff1d(np.arange(n), failed)
        self._alive = alive
        Ta = T[:, alive]
        self._Ta = np.ascontiguousarray(Ta)
        U, s, Vt = np.linalg.svd(Ta)
        rank = int(np.sum(s > s[0] * 1e-10)) if s.size else 0
        self.rank = rank
        #: Unit wrenches the remaining thrusters cannot give at all (rows; none at full rank).
        self.lost_directions = U[:, rank:].T.copy()
        # T^+ and an orthonormal null-space basis, from one SVD.
        self._P = np.ascontiguousarray((Vt[:rank].T / s[:rank]) @ U[:, :rank].T)
        self._N = np.ascontiguousarray(Vt[rank:].T)
        self._lo = np.ascontiguousarray(f_min[alive])
        self._hi = np.ascontiguousarray(f_max[alive])
        groups = PRIORITY if mode == "priority" else (tuple(range(6)),)
        self._masks = np.zeros((len(groups), 6))
        for g, axes in enumerate(groups):
            self._masks[g, list(axes)] = 1.0
        # |T f| <= sum_i |column i| max|f_i|: far beyond it, only the direction matters.
        bound = float(np.sum(np.linalg.norm(Ta, axis=0) * np.maximum(-self._lo, self._hi)))
        self.reach = 1e3 * bound
        self._kernel_args = (self._Ta, self._P, self._N, self._lo, self._hi, self._masks, alive, self.reach)
        self._max_wrench = None

    @classmethod
    def from_vehicle(cls, vehicle, voltage: float | None = None, mode: str = "direction",
                     failed: Sequence[int] = ()) -> "Allocator":
        """The allocator of a ``Vehicle``'s thrusters, with their limits at a
        battery voltage (default: the profile's ``thruster_voltage``)."""
        if not vehicle.thrusters:
            raise ValueError(f"vehicle {vehicle.name!r} has no thrusters in its profile")
        f_min, f_max = vehicle.thruster_limits(voltage)
        return cls(vehicle.T, f_min, f_max, mode=mode, failed=failed)

    # -- solving ---------------------------------------------------------------
    def allocate(self, tau) -> Allocation:
        """Thrusts for one wrench tau = [X, Y, Z, K, M, N] (N, N m)."""
        # A fresh C-contiguous, writable float array: the one type the compiled
        # kernel is built for (a read-only or strided view would recompile it).
        tau = np.array(tau, dtype=float)
        if tau.shape != (6,):
            raise ValueError(f"tau must have 6 elements, got shape {tau.shape}")
        f, achieved = np.empty(self.n), np.empty(6)
        status = _allocate(tau, *self._kernel_args, f, achieved)
        if status < 0:
            raise ValueError("tau must be finite")
        return Allocation(f, achieved, status == 1)

    def allocate_many(self, taus) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Allocate a batch of wrenches (k x 6) in one compiled loop.

        Returns (f k x n, achieved k x 6, saturated k bools).
        """
        taus = np.array(taus, dtype=float, order="C")
        if taus.ndim != 2 or taus.shape[1] != 6:
            raise ValueError(f"taus must be k x 6, got shape {taus.shape}")
        if not np.all(np.isfinite(taus)):
            raise ValueError("taus must be finite")
        k = taus.shape[0]
        f, achieved, status = np.empty((k, self.n)), np.empty((k, 6)), np.empty(k, dtype=np.int64)
        _allocate_many(taus, *self._kernel_args, f, achieved, status)
        return f, achieved, status == 1

    # -- re-solving and authority ---------------------------------------------
    def with_failed(self, failed: Sequence[int]) -> "Allocator":
        """The same vehicle with these thrusters failed (0-based indices)."""
        return Allocator(self.T, self.f_min, self.f_max, self.mode, failed)

    def with_limits(self, f_min, f_max) -> "Allocator":
        """The same allocator with other thrust limits (e.g. another battery voltage)."""
        return Allocator(self.T, f_min, f_max, self.mode, self.failed)

    def max_wrench(self) -> np.ndarray:
        """Per-axis attainable [min, max] (6 x 2): the largest pure force or
        torque along each axis, the other five components zero."""
        if self._max_wrench is None:
            big = 1e3 * float(np.abs(self.T).sum() * max(np.abs(self.f_min).max(), self.f_max.max()))
            out = np.zeros((6, 2))
            single = np.ones((1, 6))
            fa = np.empty(len(self._alive))
            for i in range(6):
                for j, sign in enumerate((-1.0, 1.0)):
                    tau = np.zeros(6)
                    tau[i] = sign * big
                    _solve(tau, self._Ta, self._P, self._N, self._lo, self._hi, single, fa)
                    achieved = self._Ta @ fa
                    pure = abs(achieved[i]) > 1e-9 * big and (
                        np.linalg.norm(np.delete(achieved, i)) <= _EXACT * abs(achieved[i])
                    )
                    # An axis outside the range of T (failures) has no pure authority.
                    out[i, j] = achieved[i] if pure else 0.0
            self._max_wrench = out
        return self._max_wrench.copy()

    @staticmethod
    def residual(tau, achieved) -> np.ndarray:
        """The part of tau that is not given: tau - T f (per axis)."""
        return np.asarray(tau, dtype=float) - np.asarray(achieved, dtype=float)

    def lost_authority(self) -> dict:
        """Per-axis attainable [min, max] of the intact vehicle and with the
        failed thrusters, by axis name: {"X": {"before": [..], "after": [..]}}."""
        intact = self if not len(self.failed) else self.with_failed(())
        before, after = intact.max_wrench(), self.max_wrench()
        return {a: {"before": before[i].tolist(), "after": after[i].tolist()} for i, a in enumerate(AXES)}


def _vector(x, n: int, what: str) -> np.ndarray:
    a = np.array(x, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(n, a[0])
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be {n} finite numbers")
    return a


def _failed(failed, n: int) -> np.ndarray:
    out = []
    for i in failed:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise ValueError(f"failed thrusters are 0-based indices, got {i!r}")
        if not 0 <= i < n:
            raise ValueError(f"failed thruster index {i} is outside 0..{n - 1}")
        out.append(int(i))
    if len(set(out)) == n:
        raise ValueError("every thruster is marked failed")
    return np.array(sorted(set(out)), dtype=np.int64)


# -- compiled solvers -------------------------------------------------------------


@njit(cache=True)
def _allocate(tau, T, P, N, lo, hi, masks, alive, reach, f, achieved):  # pragma: no cover - compiled
    """Allocate tau into f (all n thrusters, 0 for failed ones) and achieved = T f.

    Returns -1 for a non-finite tau, 1 when T f misses tau (saturated), else 0.
    """
    amax = 0.0
    for a in range(6):
        if not np.isfinite(tau[a]):
            return -1
        amax = max(amax, abs(tau[a]))
    if amax > reach:  # out of reach: each group beyond it down to it (by its largest part: no overflow)
        tau = tau.copy()
        for g in range(masks.shape[0]):
            mg = 0.0
            for a in range(6):
                if masks[g, a] != 0.0:
                    mg = max(mg, abs(tau[a]))
            if mg > reach:
                for a in range(6):
                    if masks[g, a] != 0.0:
                        tau[a] *= reach / mg
    norm = 0.0
    for a in range(6):
        norm += tau[a] * tau[a]
    fa = np.empty(alive.shape[0])
    _solve(tau, T, P, N, lo, hi, masks, fa)
    f[:] = 0.0
    for i in range(alive.shape[0]):
        f[alive[i]] = fa[i]
    err = 0.0
    for a in range(6):
        acc = 0.0
        for i in range(alive.shape[0]):
            acc += T[a, i] * fa[i]
        achieved[a] = acc
        err += (acc - tau[a]) ** 2
    return 1 if np.sqrt(err) > _EXACT * max(np.sqrt(norm), 1e-12) else 0


@njit(cache=True)
def _allocate_many(taus, T, P, N, lo, hi, masks, alive, reach, f, achieved, status):  # pragma: no cover
    for i in range(taus.shape[0]):
        status[i] = _allocate(taus[i], T, P, N, lo, hi, masks, alive, reach, f[i], achieved[i])


@njit(cache=True)
def _solve(tau, T, P, N, lo, hi, masks, f):  # pragma: no cover - compiled
    """f = the allocation of tau (see the module docstring); writes f in place."""
    n, k, G = P.shape[0], N.shape[1], masks.shape[0]
    scale = 0.0
    for i in range(n):
        scale = max(scale, hi[i], -lo[i])
    tol = 1e-12 * scale
    # g_g = T^+ (tau masked to group g); f_p = sum_g g_g = T^+ tau.
    gs = np.zeros((n, G))
    for g in range(G):
        for i in range(n):
            acc = 0.0
            for a in range(6):
                acc += P[i, a] * tau[a] * masks[g, a]
            gs[i, g] = acc
    # Entries at round-off level (a group T^+ maps to nothing on a thruster)
    # are zero; left in, they become tiny simplex pivots.
    big = 0.0
    for i in range(n):
        for g in range(G):
            big = max(big, abs(gs[i, g]))
    for i in range(n):
        for g in range(G):
            if abs(gs[i, g]) < 1e-13 * big:
                gs[i, g] = 0.0
    inside = True
    for i in range(n):
        f[i] = 0.0
        for g in range(G):
            f[i] += gs[i, g]
        if f[i] < lo[i] or f[i] > hi[i]:
            inside = False
    if inside:
        return
    # LP in x = (lambda_1..lambda_G, z): A x <= b.
    p, m = G + k, 2 * n + 2 * G
    A = np.zeros((m, p))
    b = np.zeros(m)
    for i in range(n):
        for g in range(G):
            A[i, g] = gs[i, g]
            A[n + i, g] = -gs[i, g]
        for j in range(k):
            A[i, G + j] = N[i, j]
            A[n + i, G + j] = -N[i, j]
        b[i] = hi[i]
        b[n + i] = -lo[i]
    for g in range(G):
        A[2 * n + g, g] = 1.0
        b[2 * n + g] = 1.0
        A[2 * n + G + g, g] = -1.0
    x = np.zeros(p)
    c = np.zeros(p)
    slack = np.empty(m)
    for g in range(G):
        c[:] = 0.0
        c[g] = 1.0
        for i in range(m):
            acc = b[i]
            for j in range(p):
                acc -= A[i, j] * x[j]
            slack[i] = max(acc, 0.0)
        dx = _simplex(A, slack, c, tol)
        for j in range(p):
            x[j] += dx[j]
        lam = min(max(x[g], 0.0), 1.0)
        x[g] = lam
        b[2 * n + g] = lam  # hold this group's multiple for the next ones
        b[2 * n + G + g] = -lam
    # f_g = sum_g lambda_g g_g; then min |z| with lo <= f_g + N z <= hi.
    fg = np.zeros(n)
    for i in range(n):
        for g in range(G):
            fg[i] += gs[i, g] * x[g]
    z = x[G:].copy()
    if k > 0:
        Gq = np.empty((2 * n, k))
        hq = np.empty(2 * n)
        for i in range(n):
            for j in range(k):
                Gq[i, j] = N[i, j]
                Gq[n + i, j] = -N[i, j]
            hq[i] = hi[i] - fg[i]
            hq[n + i] = fg[i] - lo[i]
        z = _min_norm(Gq, hq, z, tol)
    for i in range(n):
        acc = fg[i]
        for j in range(k):
            acc += N[i, j] * z[j]
        f[i] = min(max(acc, lo[i]), hi[i])  # round-off only: the LP keeps f in bounds


@njit(cache=True)
def _simplex(A, b, c, tol):  # pragma: no cover - compiled
    """max c.x s.t. A x <= b with b >= 0 (x = 0 feasible), x free.

    Dictionary simplex: basic_i = beta_i + sum_j D_ij nonbasic_j. Variables
    0..p-1 are x (free: they may enter in either direction and never leave),
    p..p+m-1 the slacks (>= 0). Bland's rule (smallest index) prevents cycling.
    """
    m, p = A.shape
    D = -A.copy()
    beta = b.copy()
    r = c.copy()
    nb = np.arange(p)
    bs = np.arange(p, p + m)
    row_new = np.empty(p)
    for _ in range(20 * (m + p)):
        j, best, sigma = -1, p + m, 0.0
        for col in range(p):
            v = nb[col]
            if v < best:
                if v < p and abs(r[col]) > tol:
                    j, best, sigma = col, v, (1.0 if r[col] > 0 else -1.0)
                elif v >= p and r[col] > tol:
                    j, best, sigma = col, v, 1.0
        if j < 0:
            break
        # Pivots smaller than 1e-9 of the column's largest entry are round-off
        # (they would blow the dictionary up), not blocking constraints.
        colmax = 0.0
        for i in range(m):
            colmax = max(colmax, abs(D[i, j]))
        row, tmin, leave = -1, np.inf, p + m
        for i in range(m):
            if bs[i] < p:
                continue
            rate = D[i, j] * sigma
            if rate < -1e-9 * colmax:
                t = beta[i] / -rate
                if t < tmin - 1e-15 or (t <= tmin + 1e-15 and bs[i] < leave):
                    row, tmin, leave = i, min(t, tmin), bs[i]
        if row < 0:
            break  # unbounded: cannot happen with finite bounds on f
        piv = D[row, j]
        beta_r = -beta[row] / piv
        for col in range(p):
            row_new[col] = -D[row, col] / piv
        row_new[j] = 1.0 / piv
        for i in range(m):
            if i == row:
                continue
            a = D[i, j]
            if a != 0.0:
                beta[i] += a * beta_r
                for col in range(p):
                    D[i, col] += a * row_new[col]
                D[i, j] = a * row_new[j]
        beta[row] = beta_r
        for col in range(p):
            D[row, col] = row_new[col]
        a = r[j]
        for col in range(p):
            r[col] += a * row_new[col]
        r[j] = a * row_new[j]
        bs[row], nb[j] = nb[j], bs[row]
    x = np.zeros(p)
    for i in range(m):
        if bs[i] < p:
            x[bs[i]] = beta[i]
    return x


@njit(cache=True)
def _min_norm(G, h, z, tol):  # pragma: no cover - compiled
    """min |z|^2 s.t. G z <= h from a feasible z: primal active set.

    The working set W is kept linearly independent (a blocking constraint
    always has G_i p != 0 for a step p in the null space of G_W).
    """
    m, k = G.shape
    W = np.empty(k, dtype=np.int64)
    nw = 0
    Q = np.zeros((k, k))  # orthonormal rows spanning G_W: G_W = R Q
    R = np.zeros((k, k))
    step = np.empty(k)
    lam = np.empty(k)
    for _ in range(10 * (m + k)):
        # Gram-Schmidt of the working rows.
        for a in range(nw):
            for j in range(k):
                Q[a, j] = G[W[a], j]
            for c in range(a):
                dot = 0.0
                for j in range(k):
                    dot += G[W[a], j] * Q[c, j]
                R[a, c] = dot
                for j in range(k):
                    Q[a, j] -= dot * Q[c, j]
            nrm = 0.0
            for j in range(k):
                nrm += Q[a, j] * Q[a, j]
            nrm = np.sqrt(nrm)
            R[a, a] = nrm
            for j in range(k):
                Q[a, j] /= nrm
        # Step to the least-norm point of the working face: p = -(I - Q^T Q) z.
        for j in range(k):
            step[j] = -z[j]
        for a in range(nw):
            dot = 0.0
            for j in range(k):
                dot += Q[a, j] * z[j]
            for j in range(k):
                step[j] += dot * Q[a, j]
        size = 0.0
        for j in range(k):
            size += step[j] * step[j]
        if np.sqrt(size) <= 1e-12 * (1.0 + tol):
            # Multipliers: G_W^T lam = -z, i.e. R^T lam = -Q z (back substitution).
            for a in range(nw - 1, -1, -1):
                acc = 0.0
                for j in range(k):
                    acc -= Q[a, j] * z[j]
                for c in range(a + 1, nw):
                    acc -= R[c, a] * lam[c]
                lam[a] = acc / R[a, a]
            worst, drop = -1e-12, -1
            for a in range(nw):
                if lam[a] < worst:
                    worst, drop = lam[a], a
            if drop < 0:
                return z
            for a in range(drop, nw - 1):
                W[a] = W[a + 1]
            nw -= 1
            continue
        alpha, block = 1.0, -1
        for i in range(m):
            used = False
            for a in range(nw):
                if W[a] == i:
                    used = True
            if used:
                continue
            gp, gz, gg = 0.0, 0.0, 0.0
            for j in range(k):
                gp += G[i, j] * step[j]
                gz += G[i, j] * z[j]
                gg += G[i, j] * G[i, j]
            # A row (anti)parallel to a working one has gp = 0 up to round-off:
            # it cannot block, and adding it would make W dependent.
            if gp > 1e-9 * np.sqrt(gg * size):
                s = max((h[i] - gz) / gp, 0.0)
                if s < alpha:
                    alpha, block = s, i
        for j in range(k):
            z[j] += alpha * step[j]
        if block >= 0 and nw < k:
            W[nw] = block
            nw += 1
    return z
