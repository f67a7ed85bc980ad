"""Leader-follower formation geometry (paper Eq. 7, 9, 10), vectorised over pairs."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from portsim.core.geometry import wrap_angle


@dataclass
class TrackingError:
    """Errors of an AGV's control point against its reference, in the AGV's body frame.

    x_e > 0: the AGV lags its reference; y_e > 0: the reference is to its left [m];
    theta_e = wrap(theta_ref - theta) [rad].
    """

    x_e: np.ndarray
    y_e: np.ndarray
    theta_e: np.ndarray

    @property
    def position_m(self) -> np.ndarray:
        return np.hypot(self.x_e, self.y_e)


def virtual_follower(x_leader_m, y_leader_m, theta_leader_rad, spacing_m):
    """P_vf trails the leader's control point by L_lvf along the leader's heading (Eq. 7)."""
    return (
        x_leader_m - spacing_m * np.cos(theta_leader_rad),
        y_leader_m - spacing_m * np.sin(theta_leader_rad),
        np.asarray(theta_leader_rad, dtype=float),
    )


def tracking_error(x_ref_m, y_ref_m, theta_ref_rad, x_m, y_m, theta_rad) -> TrackingError:
    """Eq. 9: the reference pose expressed in the AGV's body frame."""
    dx = x_ref_m - x_m
    dy = y_ref_m - y_m
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return TrackingError(c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta_ref_rad - theta_rad))


def tracking_error_rates(err: TrackingError, speed_mps, omega_radps, speed_ref_mps, omega_ref_radps):
    """Eq. 10: (x_e', y_e', theta_e') for a unicycle tracking a unicycle reference."""
    return (
        err.y_e * omega_radps - speed_mps + speed_ref_mps * np.cos(err.theta_e),
        -err.x_e * omega_radps + speed_ref_mps * np.sin(err.theta_e),
        omega_ref_radps - omega_radps,
    )
