"""Compiled RK4 kernel for the equations of :mod:`uuvctl.sim.dynamics`.

The same equations as :func:`uuvctl.sim.dynamics.derivative`, written out per
component and compiled with numba, because a 13-element state is far too
small for numpy's per-call overhead (about 600 RK4 steps/s with array calls
against the 20,000 steps/s a gain sweep needs). :func:`rk4_hold` is a numpy
generalised ufunc: it broadcasts over any leading batch axes of the state,
wrench, vehicle parameters and current, so one vehicle and a batch of 1024
vehicles or gain sets go through the same compiled code.

Vehicle parameters travel as one flat vector (see :func:`params`), so that a
batch of different vehicles is just a stacked array.
"""

from __future__ import annotations

import numpy as np
from numba import guvectorize, njit

from uuvctl.model.hull import box_below, extent
from uuvctl.model.vehicle import Vehicle

# Layout of the flat parameter vector; _HULL: box size [L, W, H], zeros for none.
_M_INV, _M, _W, _B, _RG, _RB, _DL, _DQ, _HULL = 0, 36, 72, 73, 74, 77, 80, 86, 92
N_PARAMS = 95


def params(vehicle: Vehicle) -> np.ndarray:
    """Flat parameter vector of a vehicle for the kernel."""
    return np.concatenate(
        [
            vehicle.M_inv.ravel(),
            vehicle.M.ravel(),
            [vehicle.W, vehicle.B],
            vehicle.r_g,
            vehicle.r_b,
            vehicle.D_lin,
            vehicle.D_quad,
            vehicle.hull if vehicle.hull is not None else np.zeros(3),
        ]
    )


@njit(cache=True)
def _row(P, b, a0, a1, a2, a3, a4, a5):  # pragma: no cover - compiled
    """Row ``P[b:b+6]`` of a 6x6 matrix times a 6-vector. Scalars, not
    arrays: an np.empty per call was a third of the step's time."""
    return P[b] * a0 + P[b + 1] * a1 + P[b + 2] * a2 + P[b + 3] * a3 + P[b + 4] * a4 + P[b + 5] * a5


# Inlined into each RK4 stage: as a call, passing its five arrays cost a
# quarter of the step.
@njit(cache=True, fastmath=False, inline="always")
def _derivative(s, tau, P, c, out):  # pragma: no cover - compiled
    qw, qx, qy, qz = s[3], s[4], s[5], s[6]
    # g(z, q), eq. 2.9-2.10, with k = R^T e3 (the third row of R) and the
    # buoyancy B_s = B V_s / V of the hull's submerged part at its centroid
    # r_s, in closed form (model.hull). The box's centre is z - z_surface +
    # k.r_b deep; deeper than its extent, all of B acts at r_b, at the cost
    # of one comparison (no hull, or no surface: z_surface = -inf, the same).
    kx = 2.0 * (qx * qz - qw * qy)
    ky = 2.0 * (qy * qz + qw * qx)
    kz = qw * qw + qz * qz - qx * qx - qy * qy
    bx, by, bz = P[_RB], P[_RB + 1], P[_RB + 2]
    ax, ay, az = 0.5 * P[_HULL], 0.5 * P[_HULL + 1], 0.5 * P[_HULL + 2]
    d = s[2] - c[3] + kx * bx + ky * by + kz * bz
    frac, sx, sy, sz = 1.0, 0.0, 0.0, 0.0
    if ax > 0.0 and d < extent(kx, ky, kz, ax, ay, az):
        frac, sx, sy, sz = box_below(d, kx, ky, kz, ax, ay, az)
    u, v, w, p, q, r = s[7], s[8], s[9], s[10], s[11], s[12]
    W, B = P[_W], P[_B]
    B_s = B * frac
    sx, sy, sz = B_s * bx + B * sx, B_s * by + B * sy, B_s * bz + B * sz  # B_s r_s
    # R(q), eq. A.1
    ww, xx, yy, zz = qw * qw, qx * qx, qy * qy, qz * qz
    r00 = ww + xx - yy - zz
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = ww + yy - xx - zz
    r12 = 2.0 * (qy * qz - qw * qx)
    r20, r21, r22 = kx, ky, kz
    # Current in body axes, v_c = R^T V_c, and the relative velocity nu_r.
    vcx = r00 * c[0] + r10 * c[1] + r20 * c[2]
    vcy = r01 * c[0] + r11 * c[1] + r21 * c[2]
    vcz = r02 * c[0] + r12 * c[1] + r22 * c[2]
    n0, n1, n2 = u - vcx, v - vcy, w - vcz
    # Generalised momentum m = M nu_r (Thm 3.2 form of C).
    m0 = _row(P, _M, n0, n1, n2, p, q, r)
    m1 = _row(P, _M + 6, n0, n1, n2, p, q, r)
    m2 = _row(P, _M + 12, n0, n1, n2, p, q, r)
    m3 = _row(P, _M + 18, n0, n1, n2, p, q, r)
    m4 = _row(P, _M + 24, n0, n1, n2, p, q, r)
    m5 = _row(P, _M + 30, n0, n1, n2, p, q, r)
    gx = (sy * kz - sz * ky) - W * (P[_RG + 1] * kz - P[_RG + 2] * ky)
    gy = (sz * kx - sx * kz) - W * (P[_RG + 2] * kx - P[_RG] * kz)
    gz = (sx * ky - sy * kx) - W * (P[_RG] * ky - P[_RG + 1] * kx)
    BW = B_s - W
    # tau - C(nu_r) nu_r - g(q) - D(nu_r) nu_r; C nu = [w x p1; v x p1 + w x p2],
    # D(nu_r) nu_r = -(D_l + D_q |nu_r|) nu_r (eq. 2.8)
    f0 = tau[0] - (q * m2 - r * m1) - BW * kx + (P[_DL] + P[_DQ] * abs(n0)) * n0
    f1 = tau[1] - (r * m0 - p * m2) - BW * ky + (P[_DL + 1] + P[_DQ + 1] * abs(n1)) * n1
    f2 = tau[2] - (p * m1 - q * m0) - BW * kz + (P[_DL + 2] + P[_DQ + 2] * abs(n2)) * n2
    f3 = tau[3] - (n1 * m2 - n2 * m1 + q * m5 - r * m4) - gx + (P[_DL + 3] + P[_DQ + 3] * abs(p)) * p
    f4 = tau[4] - (n2 * m0 - n0 * m2 + r * m3 - p * m5) - gy + (P[_DL + 4] + P[_DQ + 4] * abs(q)) * q
    f5 = tau[5] - (n0 * m1 - n1 * m0 + p * m4 - q * m3) - gz + (P[_DL + 5] + P[_DQ + 5] * abs(r)) * r
    # x_dot = R v, q_dot = T(q) omega (eq. 2.4)
    out[0] = r00 * u + r01 * v + r02 * w
    out[1] = r10 * u + r11 * v + r12 * w
    out[2] = r20 * u + r21 * v + r22 * w
    out[3] = 0.5 * (-qx * p - qy * q - qz * r)
    out[4] = 0.5 * (qw * p - qz * q + qy * r)
    out[5] = 0.5 * (qz * p + qw * q - qx * r)
    out[6] = 0.5 * (-qy * p + qx * q + qw * r)
    # nu_dot = M^-1 rhs + [-omega x v_c; 0]
    out[7] = _row(P, _M_INV, f0, f1, f2, f3, f4, f5) - (q * vcz - r * vcy)
    out[8] = _row(P, _M_INV + 6, f0, f1, f2, f3, f4, f5) - (r * vcx - p * vcz)
    out[9] = _row(P, _M_INV + 12, f0, f1, f2, f3, f4, f5) - (p * vcy - q * vcx)
    out[10] = _row(P, _M_INV + 18, f0, f1, f2, f3, f4, f5)
    out[11] = _row(P, _M_INV + 24, f0, f1, f2, f3, f4, f5)
    out[12] = _row(P, _M_INV + 30, f0, f1, f2, f3, f4, f5)


@njit(cache=True)
def _rk4(s, tau, P, h, nsteps, c, out):  # pragma: no cover - compiled
    y = out
    y[:] = s
    work = np.empty((5, 13))  # one allocation per call: k1..k4 and the stage state
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    for _ in range(nsteps):
        _derivative(y, tau, P, c, k1)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        _derivative(tmp, tau, P, c, k2)
        for i in range(13):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        _derivative(tmp, tau, P, c, k3)
        for i in range(13):
            tmp[i] = y[i] + h * k3[i]
        _derivative(tmp, tau, P, c, k4)
        for i in range(13):
            y[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        # Renormalise q: RK4 does not preserve |q| = 1.
        nq = np.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6])
        for i in range(3, 7):
            y[i] /= nq


@guvectorize(
    ["void(float64[:], float64[:], float64[:], float64, int64, float64[:], float64[:])"],
    "(n),(m),(p),(),(),(k)->(n)",
    nopython=True,
    cache=True,
)
def _rk4_gufunc(s, tau, P, h, nsteps, c, out):  # pragma: no cover - compiled
    _rk4(s, tau, P, h, nsteps, c, out)


def environment(current=None, surface: float | None = 0.0) -> np.ndarray:
    """The kernel's environment vector(s): [V_c (3, NED m/s), z of the water
    surface (-inf: none)]."""
    c = np.zeros(3) if current is None else np.asarray(current, dtype=float)
    z_s = np.full(c.shape[:-1] + (1,), -np.inf if surface is None else float(surface))
    return np.concatenate([c, z_s], axis=-1)


def rk4_hold(s, tau, P, h: float, nsteps: int = 1, current=None, surface: float | None = 0.0) -> np.ndarray:
    """``nsteps`` RK4 steps of length ``h`` with ``tau`` held (zero-order hold).

    ``s`` (..., 13), ``tau`` (..., 6), ``P`` (..., 95) from :func:`params`,
    ``current`` (..., 3) a constant world (NED) current in m/s, or None;
    ``surface`` the z of the water surface (None: open water).
    Leading axes broadcast: this is the batch mode.
    """
    c = environment(current, surface)
    return _rk4_gufunc(
        np.asarray(s, dtype=float), np.asarray(tau, dtype=float), np.asarray(P, dtype=float),
        float(h), int(nsteps), c,
    )
