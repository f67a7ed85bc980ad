"""The paper's sliding-mode controller (Con1), spec section 4; symbols mapped in `portsim.core.controllers`."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from portsim.core.formation import TrackingError


@dataclass(frozen=True)
class SmcGains:
    eps1: float = 0.001
    eps2: float = 0.001
    xi1: float = 0.1
    xi2: float = 0.1
    k1: float = 15.0
    k2: float = 4.5

    def __post_init__(self):
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(f"SMC gain {f.name} must be > 0")


def sliding_surfaces(err: TrackingError, speed_ref_mps):
    """(s1, s2) of Eq. 11."""
    return err.theta_e + np.arctan(speed_ref_mps * err.y_e), err.x_e


def lyapunov(err: TrackingError, speed_ref_mps):
    """V = (s1^2 + s2^2) / 2 (Eq. 18)."""
    s1, s2 = sliding_surfaces(err, speed_ref_mps)
    return 0.5 * (s1 * s1 + s2 * s2)


class SlidingModeController:
    """The paper's SMC (Con1), spec section 4.

        a       = v_vf / (1 + (v_vf y_e)^2)
        omega_f = (omega_vf + a v_vf sin(theta_e) + eps1 s1/(|s1|+xi1) + k1 s1) / (1 + a x_e)
        v_f     = y_e omega_f + v_vf cos(theta_e) + eps2 s2/(|s2|+xi2) + k2 s2

    With these, s' equals the reaching law exactly while no limit is active (v_vf' neglected).
    The one addition: the denominator 1 + a x_e changes sign when the AGV is ahead of its
    reference by more than 1/a (x_e < -1/a), where the law would reverse its steering. It is
    floored at `denominator_floor` (0.1) so the yaw command keeps its sign; the paper does not
    say what it did there.
    """

    name = "smc"

    def __init__(self, gains: SmcGains | None = None, denominator_floor: float = 0.1):
        self.gains = gains or SmcGains()
        self.denominator_floor = denominator_floor

    def reset(self, n_agents: int) -> None:
        pass  # stateless

    def command(self, err: TrackingError, speed_ref_mps, omega_ref_radps, dt_s: float = 0.0):
        g = self.gains
        s1, s2 = sliding_surfaces(err, speed_ref_mps)
        a = speed_ref_mps / (1.0 + (speed_ref_mps * err.y_e) ** 2)
        denominator = np.maximum(1.0 + a * err.x_e, self.denominator_floor)
        omega_cmd = (omega_ref_radps + a * speed_ref_mps * np.sin(err.theta_e) + g.eps1 * s1 / (np.abs(s1) + g.xi1) + g.k1 * s1) / denominator
        speed_cmd = err.y_e * omega_cmd + speed_ref_mps * np.cos(err.theta_e) + g.eps2 * s2 / (np.abs(s2) + g.xi2) + g.k2 * s2
        return speed_cmd, omega_cmd
