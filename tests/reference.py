"""Independent reference computations shared by tests: eq. 2.11 with explicit
matrices (scipy rotations, scalar-last), the ENU/FLU frame change written
as matrices, and a track's distance from a planned polyline."""

import numpy as np
from scipy.linalg import block_diag
from scipy.spatial.transform import Rotation

P_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # NED -> ENU
B_FLU = np.diag([1.0, -1.0, -1.0])  # FRD -> FLU


def rot(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def wxyz(r):
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def reference_tau(x, q, nu, x_d, q_d, Kx, c, Kd, g_q, control_xy=False, control_z=False):
    """tau = -Kd nu - Kp z + g(q) with the thesis 3.1.3 masks."""
    e = (rot(q_d).inv() * rot(q)).as_quat()  # q~ = conj(q_d) q
    s = 1.0 if e[3] >= 0 else -1.0
    keep = np.array([control_xy, control_xy, control_z], dtype=float)
    z = np.concatenate([keep * (np.asarray(x) - x_d), s * e[:3]])
    nu_l = np.concatenate([keep * np.asarray(nu)[:3], np.asarray(nu)[3:]])
    Kp = block_diag(rot(q).as_matrix().T @ np.diag(np.broadcast_to(Kx, 3)), np.diag(np.broadcast_to(c, 3)))
    return -np.diag(np.broadcast_to(Kd, 6)) @ nu_l - Kp @ z + g_q, z


def ned_pose_to_enu(x, q):
    """The same physical pose in ENU/FLU: R_enu = P R_ned B."""
    R = P_ENU @ rot(q).as_matrix() @ B_FLU
    return P_ENU @ np.asarray(x, dtype=float), wxyz(Rotation.from_matrix(R))


def small_lawnmower(north, east, depth=1.5):
    """lawnmower_small's lane ends from its description: three lanes of 6 m
    along north, 2 m apart, turning east first, about (north, east)."""
    return np.array([[north + dn, east + de, depth] for dn, de in ((0, 0), (6, 0), (6, 2), (0, 2), (0, 4), (6, 4))])


def distance_to_polyline(x, plan):
    """Per point of ``x`` (k x 3): the distance to the nearest segment of
    ``plan`` (a polyline), and the horizontal part of that offset."""
    x = np.asarray(x, dtype=float)
    nearest = np.full(len(x), np.inf)
    across = np.zeros(len(x))
    for p, q in zip(plan[:-1], plan[1:]):
        s = np.clip((x - p) @ (q - p) / ((q - p) @ (q - p)), 0.0, 1.0)
        e = x - (p + s[:, None] * (q - p))
        d = np.linalg.norm(e, axis=1)
        across = np.where(d < nearest, np.hypot(e[:, 0], e[:, 1]), across)
        nearest = np.minimum(nearest, d)
    return nearest, across
