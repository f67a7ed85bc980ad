"""Path-following formation reference: the follower follows the leader's own travelled path.

The rigid virtual follower of the paper (Eq. 7) trails the leader along the leader's *heading*;
in a turn it sits inside the leader's path (it cuts every corner, and on a lane network leaves
the lane). Here the follower's reference is the point of the leader's travelled path an
arc length `offset_m` behind the leader's current arc length:

    s_ref = s_l - L_lvf,   P_ref = P_l(s_ref),   theta_ref = theta_l(s_ref)
    v_ref = v_l,           omega_ref = v_l kappa(s_ref)

The path is a buffer of the leader's control-point samples (pose, speed, yaw rate, arc length);
between samples the leader drove an exact arc at constant (v, omega), so the reference is
interpolated on that arc (no chord error). Before the buffer's first sample the path is the
straight line behind the leader's first pose (the rigid geometry at the start).

Pure functions of (buffer, leader arc length, offset), vectorised over M pairs: the SUMO
co-simulation can call `path_reference` with its own buffers. `PathBuffer` is the growing store
the pair simulation keeps.
"""
from __future__ import annotations

import numpy as np

from portsim.core.kinematics import integrate_pose


class PathBuffer:
    """Leader samples of M pairs, appended once per step: arrays (capacity, M), `n` filled rows."""

    def __init__(self, capacity: int, n_pairs: int):
        shape = (capacity, n_pairs)
        self.s_m = np.zeros(shape)
        self.x_m = np.zeros(shape)
        self.y_m = np.zeros(shape)
        self.theta_rad = np.zeros(shape)
        self.speed_mps = np.zeros(shape)
        self.omega_radps = np.zeros(shape)
        self.n = 0

    def append(self, s_m, x_m, y_m, theta_rad, speed_mps, omega_radps) -> None:
        """One sample per pair: the pose at arc length s, and the rates held from it to the next."""
        if self.n == self.s_m.shape[0]:  # grow (the simulation sizes it, this is for other users)
            for name in ("s_m", "x_m", "y_m", "theta_rad", "speed_mps", "omega_radps"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
        k = self.n
        self.s_m[k], self.x_m[k], self.y_m[k] = s_m, x_m, y_m
        self.theta_rad[k], self.speed_mps[k], self.omega_radps[k] = theta_rad, speed_mps, omega_radps
        self.n += 1

    def view(self):
        k = self.n
        return (self.s_m[:k], self.x_m[:k], self.y_m[:k], self.theta_rad[:k], self.speed_mps[:k], self.omega_radps[:k])


def _last_at_or_below(s_m: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Per column m, the largest row index i with s_m[i, m] <= query[m] (-1 if none).
    Columns are non-decreasing; vectorised binary search over the pairs."""
    k, m = s_m.shape
    lo = np.full(m, -1)
    hi = np.full(m, k - 1)
    cols = np.arange(m)
    while np.any(lo < hi):
        mid = (lo + hi + 1) // 2
        ok = s_m[np.maximum(mid, 0), cols] <= query
        lo = np.where(ok & (lo < hi), mid, lo)
        hi = np.where(~ok & (lo < hi), mid - 1, hi)
    return lo


def path_reference(buffer, s_leader_m, offset_m):
    """Reference pose and rates on the leader's path an arc length `offset_m` behind `s_leader_m`.

    `buffer`: a `PathBuffer` or a tuple (s, x, y, theta, v, omega) of (K, M) arrays (K >= 1,
    arc length non-decreasing down each column). Returns (x, y, theta, kappa), each (M,):
    the reference pose and the path curvature there (omega_ref = v_leader * kappa).
    """
    s, x, y, th, v, w = buffer.view() if isinstance(buffer, PathBuffer) else buffer
    query = np.asarray(s_leader_m, float) - offset_m
    cols = np.arange(s.shape[1])
    i = _last_at_or_below(s, query)
    before = i < 0
    j = np.maximum(i, 0)
    ds = query - s[j, cols]  # >= 0 unless before the first sample
    vj, wj = v[j, cols], w[j, cols]
    moving = vj > 1e-12
    kappa = np.where(moving, wj / np.where(moving, vj, 1.0), 0.0)
    # on the arc from sample j: advance by ds at curvature kappa (unit speed, time = ds)
    xr, yr, thr = integrate_pose(x[j, cols], y[j, cols], th[j, cols], 1.0, kappa, np.where(before, 0.0, ds))
    # before the first sample: the straight line behind it
    back = np.where(before, query - s[0, cols], 0.0)
    x0, y0, th0 = x[0, cols], y[0, cols], th[0, cols]
    xr = np.where(before, x0 + back * np.cos(th0), xr)
    yr = np.where(before, y0 + back * np.sin(th0), yr)
    thr = np.where(before, th0, thr)
    kappa = np.where(before, 0.0, kappa)
    return xr, yr, thr, kappa


def distance_to_polyline(px, py, lx, ly, chunk: int = 512) -> np.ndarray:
    """Distance of each point (px, py) to the polyline through (lx, ly) (1-D arrays)."""
    ax, ay = lx[:-1], ly[:-1]
    dx, dy = lx[1:] - ax, ly[1:] - ay
    len2 = np.maximum(dx * dx + dy * dy, 1e-18)
    out = np.empty(len(px))
    for k in range(0, len(px), chunk):
        qx, qy = px[k:k + chunk, None], py[k:k + chunk, None]
        t = np.clip(((qx - ax) * dx + (qy - ay) * dy) / len2, 0.0, 1.0)
        out[k:k + chunk] = np.sqrt(((ax + t * dx - qx) ** 2 + (ay + t * dy - qy) ** 2).min(axis=1))
    return out
