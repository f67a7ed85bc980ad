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


def _segment_distance(qx, qy, ax, ay, dx, dy, len2):
    """Distance of points (qx, qy) (..., 1) to segments (a, a + d) (..., S), smallest over S."""
    t = np.clip(((qx - ax) * dx + (qy - ay) * dy) / len2, 0.0, 1.0)
    return np.sqrt(((ax + t * dx - qx) ** 2 + (ay + t * dy - qy) ** 2).min(axis=-1))


def distance_to_polyline(px, py, lx, ly, candidates: int = 16) -> np.ndarray:
    """Distance of each point (px, py) to the polyline through (lx, ly) (1-D arrays), exact.

    A k-d tree (scipy) over the vertices gives each point its `candidates` nearest; the nearest
    point of the polyline lies on a segment with an end within d0 + h of the point (d0: the nearest
    vertex, h: the longest segment), so where those candidates reach that far the segments at them
    decide; elsewhere (and on the first segment, which may be long) every segment is checked."""
    from scipy.spatial import cKDTree

    px, py = np.asarray(px, float), np.asarray(py, float)
    lx, ly = np.asarray(lx, float), np.asarray(ly, float)
    keep = np.concatenate([[True], np.hypot(np.diff(lx), np.diff(ly)) > 0.0])  # a standstill repeats vertices
    lx, ly = lx[keep], ly[keep]
    if len(lx) < 2:
        return np.hypot(px - lx[0], py - ly[0])
    ax, ay = lx[:-1], ly[:-1]
    dx, dy = lx[1:] - ax, ly[1:] - ay
    len2 = np.maximum(dx * dx + dy * dy, 1e-18)
    # the first segment against every point; the rest through the tree over vertices 1..
    out = _segment_distance(px[:, None], py[:, None], ax[:1], ay[:1], dx[:1], dy[:1], len2[:1])
    n_seg = len(ax)
    if n_seg == 1:
        return out
    h_max = float(np.sqrt(len2[1:].max()))
    verts = np.stack([lx[1:], ly[1:]], axis=1)  # vertex j + 1 ends segment j and starts segment j + 1
    k = min(candidates, len(verts))
    dist, near = cKDTree(verts).query(np.stack([px, py], axis=1), k=k)
    dist, near = dist.reshape(len(px), k), near.reshape(len(px), k)
    seg = np.concatenate([near, near + 1], axis=1)  # the segments on either side of each candidate vertex
    seg = np.clip(seg, 1, n_seg - 1)
    d = _segment_distance(px[:, None], py[:, None], ax[seg], ay[seg], dx[seg], dy[seg], len2[seg])
    out = np.minimum(out, d)
    short = (k < len(verts)) & (dist[:, -1] < dist[:, 0] + h_max)  # candidates do not reach d0 + h
    for i in np.flatnonzero(short):
        out[i] = min(out[i], _segment_distance(px[i], py[i], ax[1:], ay[1:], dx[1:], dy[1:], len2[1:]))
    return out
