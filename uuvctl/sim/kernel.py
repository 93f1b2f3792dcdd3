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


@njit(cache=True, fastmath=False)
def _buoyancy(zs, kx, ky, kz, P):  # pragma: no cover - compiled
    """(V_s / V, V_s / V * r_s): the submerged fraction of the hull box and
    its first moment, in closed form (model.hull); ``zs`` is the body
    origin's depth below the surface."""
    bx, by, bz = P[_RB], P[_RB + 1], P[_RB + 2]
    ax, ay, az = 0.5 * P[_HULL], 0.5 * P[_HULL + 1], 0.5 * P[_HULL + 2]
    d = zs + kx * bx + ky * by + kz * bz  # the box's centre
    # The whole box below the surface, or no hull: all of B at r_b.
    if ax <= 0.0 or d >= extent(kx, ky, kz, ax, ay, az):
        return 1.0, bx, by, bz
    f, mx, my, mz = box_below(d, kx, ky, kz, ax, ay, az)
    return f, f * bx + mx, f * by + my, f * bz + mz


@njit(cache=True, fastmath=False)
def _derivative(s, tau, P, c, out):  # pragma: no cover - compiled
    qw, qx, qy, qz = s[3], s[4], s[5], s[6]
    u, v, w, p, q, r = s[7], s[8], s[9], s[10], s[11], s[12]
    # R(q), eq. A.1
    ww, xx, yy, zz = qw * qw, qx * qx, qy * qy, qz * qz
    r00 = ww + xx - yy - zz
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = ww + yy - xx - zz
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = ww + zz - xx - yy
    # Current in body axes, v_c = R^T V_c, and the relative velocity nu_r.
    vcx = r00 * c[0] + r10 * c[1] + r20 * c[2]
    vcy = r01 * c[0] + r11 * c[1] + r21 * c[2]
    vcz = r02 * c[0] + r12 * c[1] + r22 * c[2]
    n0, n1, n2 = u - vcx, v - vcy, w - vcz
    # Generalised momentum p = M nu_r (Thm 3.2 form of C).
    m = np.empty(6)
    for i in range(6):
        b = _M + 6 * i
        m[i] = P[b] * n0 + P[b + 1] * n1 + P[b + 2] * n2 + P[b + 3] * p + P[b + 4] * q + P[b + 5] * r
    # g(z, q), eq. 2.9-2.10, with k = R^T e3 (the third row of R) and the
    # buoyancy B_s = B V_s / V of the hull's submerged part at its centroid r_s.
    W = P[_W]
    kx, ky, kz = r20, r21, r22
    frac, sx, sy, sz = _buoyancy(s[2] - c[3], kx, ky, kz, P)
    B = P[_B] * frac
    sx, sy, sz = P[_B] * sx, P[_B] * sy, P[_B] * sz  # B_s r_s
    gx = (sy * kz - sz * ky) - W * (P[_RG + 1] * kz - P[_RG + 2] * ky)
    gy = (sz * kx - sx * kz) - W * (P[_RG + 2] * kx - P[_RG] * kz)
    gz = (sx * ky - sy * kx) - W * (P[_RG] * ky - P[_RG + 1] * kx)
    BW = B - W
    nr = (n0, n1, n2, p, q, r)
    rhs = np.empty(6)
    # tau - C(nu_r) nu_r - g(q); C nu = [w x p1; v x p1 + w x p2]
    rhs[0] = tau[0] - (q * m[2] - r * m[1]) - BW * kx
    rhs[1] = tau[1] - (r * m[0] - p * m[2]) - BW * ky
    rhs[2] = tau[2] - (p * m[1] - q * m[0]) - BW * kz
    rhs[3] = tau[3] - (n1 * m[2] - n2 * m[1] + q * m[5] - r * m[4]) - gx
    rhs[4] = tau[4] - (n2 * m[0] - n0 * m[2] + r * m[3] - p * m[5]) - gy
    rhs[5] = tau[5] - (n0 * m[1] - n1 * m[0] + p * m[4] - q * m[3]) - gz
    # - D(nu_r) nu_r, eq. 2.8
    for i in range(6):
        rhs[i] += (P[_DL + i] + P[_DQ + i] * abs(nr[i])) * nr[i]
    # x_dot = R v, q_dot = T(q) omega (eq. 2.4)
    out[0] = r00 * u + r01 * v + r02 * w
    out[1] = r10 * u + r11 * v + r12 * w
    out[2] = r20 * u + r21 * v + r22 * w
    out[3] = 0.5 * (-qx * p - qy * q - qz * r)
    out[4] = 0.5 * (qw * p - qz * q + qy * r)
    out[5] = 0.5 * (qz * p + qw * q - qx * r)
    out[6] = 0.5 * (-qy * p + qx * q + qw * r)
    # nu_dot = M^-1 rhs + [-omega x v_c; 0]
    for i in range(6):
        b = _M_INV + 6 * i
        out[7 + i] = (
            P[b] * rhs[0] + P[b + 1] * rhs[1] + P[b + 2] * rhs[2]
            + P[b + 3] * rhs[3] + P[b + 4] * rhs[4] + P[b + 5] * rhs[5]
        )
    out[7] -= q * vcz - r * vcy
    out[8] -= r * vcx - p * vcz
    out[9] -= p * vcy - q * vcx


@njit(cache=True)
def _rk4(s, tau, P, h, nsteps, c, out):  # pragma: no cover - compiled
    y = s.copy()
    k1, k2, k3, k4, tmp = np.empty(13), np.empty(13), np.empty(13), np.empty(13), np.empty(13)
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
    out[:] = y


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
