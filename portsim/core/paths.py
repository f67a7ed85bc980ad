"""Reference paths from lane geometry: arc length, heading, curvature, speed profiles.

Pure numpy. A `Path` is a densely resampled polyline; positions stay on the lane centre lines,
heading and curvature are smoothed over a short window so the references a controller sees are
continuous (netconvert's junction curves are polylines with corners every metre or so).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_SPACING_M = 0.25  # [m] resampling step
DEFAULT_SMOOTHING_M = 3.0  # [m] window of the heading / curvature moving average


@dataclass(frozen=True)
class Path:
    s_m: np.ndarray  # arc length of each sample from the start
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray  # unwrapped
    curvature_per_m: np.ndarray  # signed, + = left turn

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def pose_at(self, s_m):
        """(x, y, heading, curvature) at arc length s (clamped to the path), vectorised."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return (np.interp(s, self.s_m, self.x_m), np.interp(s, self.s_m, self.y_m),
                np.interp(s, self.s_m, self.heading_rad), np.interp(s, self.s_m, self.curvature_per_m))

    def project(self, x_m, y_m, s_min_m: float = 0.0, s_max_m: float | None = None):
        """Arc length and signed lateral offset (+ left) of points, nearest over [s_min, s_max]."""
        s_max = self.length_m if s_max_m is None else s_max_m
        i0 = max(int(np.searchsorted(self.s_m, s_min_m)) - 1, 0)
        i1 = min(int(np.searchsorted(self.s_m, s_max)) + 1, len(self.s_m) - 1)
        ax, ay = self.x_m[i0:i1], self.y_m[i0:i1]
        bx, by = self.x_m[i0 + 1:i1 + 1], self.y_m[i0 + 1:i1 + 1]
        px = np.asarray(x_m, dtype=float)[..., None]
        py = np.asarray(y_m, dtype=float)[..., None]
        dx, dy = bx - ax, by - ay
        seg2 = np.maximum(dx * dx + dy * dy, 1e-18)
        t = np.clip(((px - ax) * dx + (py - ay) * dy) / seg2, 0.0, 1.0)
        cx, cy = ax + t * dx, ay + t * dy
        d2 = (px - cx) ** 2 + (py - cy) ** 2
        k = np.argmin(d2, axis=-1)
        pick = lambda a: np.take_along_axis(a, k[..., None], axis=-1)[..., 0]  # noqa: E731  per point
        s = self.s_m[i0:i1][k] + pick(t) * np.sqrt(seg2[k])
        cross = dx[k] * (np.asarray(y_m) - pick(cy)) - dy[k] * (np.asarray(x_m) - pick(cx))
        lateral = np.sign(cross) * np.sqrt(pick(d2))
        return s, lateral


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return values
    pad = window // 2
    padded = np.concatenate([np.full(pad, values[0]), values, np.full(pad, values[-1])])
    kernel = np.ones(2 * pad + 1) / (2 * pad + 1)
    return np.convolve(padded, kernel, mode="valid")


def path_from_polyline(points_xy, spacing_m: float = DEFAULT_SPACING_M, smoothing_m: float = DEFAULT_SMOOTHING_M) -> Path:
    """Resample a polyline (K, 2) at `spacing_m`; heading from the resampled chords, smoothed."""
    pts = np.asarray(points_xy, dtype=float)
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
    pts = pts[keep]
    if len(pts) < 2:
        raise ValueError("a path needs two distinct points")
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s_knots[-1] / spacing_m)), 1)
    s = np.linspace(0.0, s_knots[-1], n + 1)
    x = np.interp(s, s_knots, pts[:, 0])
    y = np.interp(s, s_knots, pts[:, 1])
    chord = np.unwrap(np.arctan2(np.diff(y), np.diff(x)))
    heading = np.concatenate([chord[:1], 0.5 * (chord[:-1] + chord[1:]), chord[-1:]])
    window = int(round(smoothing_m / (s[1] - s[0]))) if len(s) > 1 else 1
    heading = _moving_average(heading, window)
    curvature = _moving_average(np.gradient(heading, s), window)
    return Path(s, x, y, heading, curvature)


def speed_bound(path: Path, speed_max_mps: float, lateral_accel_mps2: float, yaw_accel_radps2: float = np.inf) -> np.ndarray:
    """The envelope's static bound at every path sample, for a vehicle standing there: the speed
    limit, v <= sqrt(a_lat / |kappa|) and v^2 |dkappa/ds| <= yaw_accel_radps2. The fleet loop caps
    every AGV's speed command by it at the AGV's own place on its path (`speed_profile` adds the
    acceleration, braking and a pair's trailing length on top)."""
    s = path.s_m
    kappa = np.abs(path.curvature_per_m)
    v = np.minimum(speed_max_mps, np.sqrt(lateral_accel_mps2 / np.maximum(kappa, 1e-9)))
    if np.isfinite(yaw_accel_radps2) and len(s) > 1:
        dkappa = np.abs(np.gradient(path.curvature_per_m, s))
        v = np.minimum(v, np.sqrt(yaw_accel_radps2 / np.maximum(dkappa, 1e-12)))
    return v


def trailing_min(v: np.ndarray, n: int) -> np.ndarray:
    """The least of each sample of `v` and the n - 1 before it (v[0] standing in before the
    start): a sliding window's minimum, in log2(n) passes of `np.minimum` instead of n per
    sample (a pair's profile: n = 50 at 0.25 m samples). The same numbers: a minimum picks."""
    m = np.concatenate([np.full(n - 1, v[0]), v])  # m[j]: the least of the padded samples j .. j + w - 1
    w = 1
    while 2 * w <= n:
        m = np.minimum(m[:-w], m[w:])
        w *= 2
    return np.minimum(m[:len(v)], m[n - w:n - w + len(v)])  # two windows of w (w <= n < 2w) cover n


def speed_profile(path: Path, s_stop_m: float, speed_max_mps: float, accel_mps2: float, decel_mps2: float,
                  lateral_accel_mps2: float, speed_start_mps: float = 0.0, s_start_m: float = 0.0,
                  backend: str = "numpy", yaw_accel_radps2: float = np.inf, trailing_m: float = 0.0,
                  bound_mps: np.ndarray | None = None) -> np.ndarray:
    """Fastest speed at every path sample within the limits that starts at `speed_start_mps` at
    `s_start_m` and stops at `s_stop_m`: curvature bound v <= sqrt(a_lat / |kappa|), the bound of
    the yaw acceleration a curvature change asks for, v^2 |dkappa/ds| <= yaw_accel_radps2 (a vehicle
    with an angular-acceleration limit cannot follow a curve entered faster), both over the last
    `trailing_m` of path too (a pair's follower drives the curve its leader has left at the pair's
    speed), then a forward (acceleration) and a backward (braking) pass. Zero beyond the stop. `backend`
    "kernel": the two passes compiled (`portsim.core.kernel.speed_profile_passes`), same numbers.
    `bound_mps`: `speed_bound` of this path and these limits when the caller has it already."""
    s = path.s_m
    v = (speed_bound(path, speed_max_mps, lateral_accel_mps2, yaw_accel_radps2) if bound_mps is None
         else np.array(bound_mps, dtype=float))
    if trailing_m > 0 and len(s) > 1:  # the smallest bound over [s - trailing_m, s] (the path's start before it)
        v = trailing_min(v, int(np.ceil(trailing_m / (s[1] - s[0]))) + 1)
    v[s >= s_stop_m] = 0.0
    ds = np.diff(s)
    i_start = int(np.searchsorted(s, s_start_m))
    v[:i_start] = speed_start_mps
    if i_start < len(v):
        v[i_start] = min(v[i_start], speed_start_mps)
    i_stop = int(np.searchsorted(s, s_stop_m))
    if backend == "kernel":
        from portsim.core import kernel

        kernel.speed_profile_passes(v, s, ds, i_start, i_stop, float(s_stop_m), float(accel_mps2), float(decel_mps2))
        return v
    for i in range(i_start, len(v) - 1):  # forward: acceleration limit
        v[i + 1] = min(v[i + 1], np.sqrt(v[i] ** 2 + 2.0 * accel_mps2 * ds[i]))
    for i in range(min(i_stop, len(v) - 1) - 1, -1, -1):  # backward: braking to the stop
        remaining = max(s_stop_m - s[i], 0.0)
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * decel_mps2 * ds[i]), np.sqrt(2.0 * decel_mps2 * remaining))
    return v


def profile_time_s(s_m: np.ndarray, speed_mps: np.ndarray) -> float:
    """Seconds to drive a speed profile sampled at arc lengths `s_m` (from `speed_profile`):
    each sample interval at the mean of its end speeds, dt = 2 ds / (v_i + v_i+1), which is exact
    under constant acceleration; intervals standing still at both ends (before the start, beyond
    the stop) take no time."""
    s = np.asarray(s_m, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    ds, vsum = np.diff(s), v[:-1] + v[1:]
    moving = vsum > 0.0
    return float(np.sum(2.0 * ds[moving] / vsum[moving]))
